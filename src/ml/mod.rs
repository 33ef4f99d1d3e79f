//! The learning core the live localizers use: features (approach 1 and 2), datasets made by the
//! real render → detect → pose pipeline and their rows and split, regressors, metrics.
//!
//! Owns learning; knows nothing of the ECS or the localizers (they use it), nor of the paper's
//! tables (those are experiments, in [`crate::lab`]).

pub mod dataset;
pub mod features;
pub mod forest;
pub mod knn;
pub mod metrics;
pub mod mlp;
pub mod model;
