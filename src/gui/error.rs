//! Why something asked of the window did not happen, typed so that a panel can tell a setting
//! the scenario refuses from a model that cannot be read or a file that cannot be written. Each
//! is shown to the user as its message (the panels' status lines).

use crate::io::{FileError, WriteError};
use crate::ml::MlError;

#[derive(Debug, thiserror::Error)]
pub enum GuiError {
    /// The scenario refuses these settings, said as it says the command line's.
    #[error(transparent)]
    Settings(#[from] FileError),
    /// A replay's settings are the recorded ones.
    #[error("a replay plays as it was recorded")]
    Replay,
    /// Tuning values out of their range.
    #[error("{0}")]
    Tuning(&'static str),
    /// A model that cannot be read or trained.
    #[error(transparent)]
    Ml(#[from] MlError),
    /// Background work whose thread cannot start.
    #[error("{0}")]
    Thread(String),
    /// What the browser build does not do (threads, files).
    #[error("{0}")]
    NotInBrowser(String),
    /// An export that could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// A download the browser refused.
    #[error("download: {0}")]
    Download(String),
    /// A captured frame that could not be encoded.
    #[error("screenshot: {0}")]
    Screenshot(String),
    /// No X server to open the window on.
    #[error("{0}")]
    NoDisplay(String),
}
