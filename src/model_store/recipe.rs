//! The default ML model's recipe: what [`super::ModelStore`] trains at first use, so the ML
//! localizers work on the first run without shipping a model in git (a shipped file would go
//! stale with every change to the renderer, the detector or the level; the store's file is named
//! by the hash of everything it was made from, [`super::key`]).
//!
//! ML approach 2 (per marker), `marker-ridge` ([`crate::ml::marker_ridge`]: for each marker id, a
//! robust weighted linear model on the camera's pose in that marker's frame), θ by (sin, cos), on
//! 85 % of dataset A at 10 cm × 63 headings of the given level (each view's IPPE flip resolved,
//! as the localizers resolve it at run time: [`crate::localization::flips`]); on the other 15 %
//! its residuals are measured, overall and by the camera-to-marker distance
//! ([`Model::measure_noise_by_distance`]: the noise the fused EKF takes for each view, and the
//! weights of ML approach 2's mean). 7–8 s on 2 cores, nearly all of it rendering the dataset (a
//! progress bar shows it); 60 kB.
//!
//! Why these (docs/results/README.md, "The default model", has the candidates' table, chosen on
//! a held-out route and on match seeds apart from the shipped one): the KNN model of before, on
//! the same dataset, was 30 mm off at the median where the robot docks (it must be within 12 mm)
//! and its autopilot scored 2/4, 2/6, 0/8; the random forest did worse. With `marker-ridge` and
//! its noise by distance the autopilot reaches the maximum of rounds 1–3 on every seed tried,
//! on ML approach 2 alone and fused in the EKF; with one σ for every view the fused EKF lost a
//! part on one seed of round 2. A quarter of the dataset (20 cm × 32 headings) also drives to the
//! maximum; 10 cm × 63 was kept for its smaller errors per view.

use crate::level::LoadedLevel;
use crate::localization::flips::{Flips, resolve_images};
use crate::ml::MlError;
use crate::ml::dataset::{Kind, Spec, at_most, generate, per_marker, split};
use crate::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

/// θ's encoding in the default recipe's models.
pub const THETA: Theta = Theta::Sincos;
/// The seed of the recipe's split into the rows trained on and those held out.
pub const SPLIT_SEED: u64 = 0;

/// How an ML approach 2 model is trained from dataset A: the grid step (m) and the headings at
/// each grid point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ml2Training {
    pub grid: f64,
    pub headings: u32,
    pub kind: ModelKind,
}

impl Ml2Training {
    /// The dataset A it is trained on.
    pub fn spec(&self) -> Spec {
        let mut spec = Spec::new(Kind::A);
        spec.grid = self.grid;
        spec.headings = self.headings;
        spec
    }
}

/// The default model's: 10 cm × 63 headings, `marker-ridge` (see the module's doc).
pub const ML2_DEFAULT: Ml2Training = Ml2Training {
    grid: 0.10,
    headings: 63,
    kind: ModelKind::MarkerRidge,
};

/// Trains an ML approach 2 model on dataset A of `level` as `how` says: 85 % of the rows, its
/// residuals measured on the other 15 % (the fused EKF's noise). `progress` gets the share of
/// the dataset's images done (0 to 1; training follows). Returns the model and how many rows
/// there were and how many it was trained on (the SVR on at most
/// [`crate::ml::extra::SVR_MAX_ROWS`] of the 85 %).
pub fn train_ml2(
    level: &LoadedLevel,
    how: &Ml2Training,
    progress: &(dyn Fn(f32) + Sync),
) -> Result<(Model, usize, usize), MlError> {
    let spec = how.spec();
    let total = crate::ml::dataset::poses(level, &spec).len().max(1) as f32;
    let ds = generate(level, &spec, &|done| progress(done as f32 / total));
    // Trained on the views as the localizers are given them at run time: flips resolved.
    let (images, _) = resolve_images(&Flips::new(level), &ds.images);
    let rows = per_marker(&images, &|_| true);
    let (mut train, test) = split(rows.len(), SPLIT_SEED);
    if how.kind == ModelKind::Svr {
        // Its training is quadratic in the rows: a seeded subset, as the paper's models table.
        train = at_most(&train, crate::ml::extra::SVR_MAX_ROWS, 0);
    }
    let params = TrainParams::new(how.kind, Approach::PerMarker)
        .theta(THETA)
        .marker_set_hash(level.marker_set_hash());
    let mut m = Model::train(&params, &rows.subset(&train))?;
    m.measure_residuals(&rows.subset(&test))?;
    // Its noise by distance, which the fused EKF weighs each view by; a dataset too coarse
    // to measure it (fewer than 20 held-out views in every bin) keeps the one σ above.
    m.measure_noise_by_distance(&rows.subset(&test))?;
    Ok((m, rows.len(), train.len()))
}
