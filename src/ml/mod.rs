//! The paper's machine-learning pipeline: features (approach 1 and 2), datasets made by the real
//! render → detect → pose pipeline, regressors, metrics, and the paper's tables.
//!
//! Owns learning; knows nothing of the ECS (the localizers in [`crate::localization`] use it).

pub mod dataset;
pub mod features;
pub mod forest;
pub mod knn;
pub mod metrics;
pub mod mlp;
pub mod model;
pub mod paper;
