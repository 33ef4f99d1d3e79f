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
pub mod metrics;
pub mod mlp;
pub mod model;
pub mod regressor;

/// Why learning, predicting or reading a model or dataset failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MlError {
    /// Rows, targets, parameters or a file's contents that do not fit together.
    #[error("{0}")]
    Data(String),
    /// A model or dataset file that cannot be used, and why.
    #[error("{path}: {message}")]
    File { path: String, message: String },
    /// An output that could not be written.
    #[error("{path}: cannot write: {message}")]
    Write { path: String, message: String },
}

impl From<String> for MlError {
    fn from(message: String) -> Self {
        Self::Data(message)
    }
}

impl From<&str> for MlError {
    fn from(message: &str) -> Self {
        Self::Data(message.to_string())
    }
}

impl MlError {
    /// This error, about the file at `path`.
    pub fn in_file(self, path: &std::path::Path) -> Self {
        match self {
            Self::Data(message) => Self::File {
                path: path.display().to_string(),
                message,
            },
            other => other,
        }
    }
}
