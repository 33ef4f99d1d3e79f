//! The learning core the live localizers use: features (approach 1 and 2), datasets made by the
//! real render → detect → pose pipeline and their rows and split, regressors, metrics.
//!
//! Owns learning; knows nothing of the ECS or the localizers (they use it), nor of the paper's
//! tables (those are experiments, in [`crate::lab`]).

pub mod dataset;
pub mod extra;
pub mod features;
pub mod forest;
pub mod knn;
pub mod marker_ridge;
pub mod metrics;
pub mod mlp;
pub mod model;
pub mod regressor;

/// Why learning, predicting or reading a model or dataset failed: one variant for each thing a
/// caller can do about it (fix its call, make the file again, retrain for this level), the
/// message the user reads in each.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MlError {
    /// Rows, targets or parameters that do not fit together: the caller's data or call.
    #[error("{0}")]
    Shape(String),
    /// A model or dataset whose contents cannot be used (damaged, cut short, or not written by
    /// rafsim): make it again.
    #[error("{0}")]
    Corrupt(String),
    /// A model file of a format this build does not read: train it again.
    #[error("model format {found} is not supported (this build reads {supported})")]
    Format { found: u32, supported: u32 },
    /// A model trained on another level's markers: train it on this level.
    #[error(
        "trained for marker set {model}, but this level's is {level:016x}: retrain on this level"
    )]
    MarkerSet { model: String, level: u64 },
    /// A model made from other inputs than the ones it is asked for (another level, camera,
    /// renderer, detector or recipe: [`crate::model_store::key`]): make it again.
    #[error(
        "made from other inputs (key {model}; this level, camera, renderer, detector and \
         recipe make {expected}): train it again"
    )]
    Inputs { model: String, expected: String },
    /// A dataset whose files do not belong together (another run's, cut short, other shards):
    /// generate it again.
    #[error("{0}")]
    Stale(String),
    /// smartcore refused to fit or predict.
    #[error("{0}")]
    Smartcore(String),
    /// A localizer or job that needs a model was given none.
    #[error("{0}")]
    NoModel(String),
    /// A file or folder that cannot be read or made; `kind` tells a missing one from the rest.
    #[error("{path}: {message}")]
    Io {
        path: String,
        kind: std::io::ErrorKind,
        message: String,
    },
    /// One of the above, about the file at `path`.
    #[error("{path}: {error}")]
    File { path: String, error: Box<MlError> },
    /// An output that could not be written.
    #[error("{path}: cannot write: {message}")]
    Write { path: String, message: String },
}

impl MlError {
    /// This error, about the file at `path` (errors that already name their file stay as they are).
    pub fn in_file(self, path: &std::path::Path) -> Self {
        match self {
            e @ (Self::Io { .. } | Self::File { .. } | Self::Write { .. }) => e,
            e => Self::File {
                path: path.display().to_string(),
                error: Box::new(e),
            },
        }
    }

    /// `e` about `path`, said as `what` (e.g. "cannot read: …").
    pub fn io(path: &std::path::Path, e: &std::io::Error, what: impl std::fmt::Display) -> Self {
        Self::Io {
            path: path.display().to_string(),
            kind: e.kind(),
            message: what.to_string(),
        }
    }

    /// `path` could not be written.
    pub fn write(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self::Write {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// The error itself, without the file it is about.
    pub fn cause(&self) -> &MlError {
        match self {
            Self::File { error, .. } => error.cause(),
            e => e,
        }
    }

    /// Whether making the model or dataset again (not fixing the call) is what mends it.
    pub fn mended_by_making_again(&self) -> bool {
        matches!(
            self.cause(),
            Self::Corrupt(_)
                | Self::Format { .. }
                | Self::MarkerSet { .. }
                | Self::Inputs { .. }
                | Self::Stale(_)
        ) || matches!(
            self,
            Self::Io {
                kind: std::io::ErrorKind::NotFound,
                ..
            }
        )
    }
}
