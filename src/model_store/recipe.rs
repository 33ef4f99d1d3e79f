//! The default ML model's recipe: what [`super::ModelStore`] trains at first use, so the ML
//! localizers work on the first run without shipping a model in git (a shipped file would go
//! stale with every change to the renderer, the detector or the level; the store's file name
//! names what it was made from).
//!
//! ML approach 2 (per marker), k-nearest neighbours, θ by (sin, cos), on 85 % of dataset A at
//! 10 cm × 63 headings of the given level (each view's IPPE flip resolved, as the localizers
//! resolve it at run time: [`crate::localization::flips`]), its residuals measured on the other 15 % (the fused
//! EKF's noise). About 50 s on 2 cores, nearly all of it rendering the dataset (a progress bar
//! shows it); 3.7 MB, cached by the store, keyed by the level's marker-set hash and the camera.
//!
//! Why these: measured on the README's tour (`rafsim drive … --route levels/routes/tour.ron
//! --localize …`, docs/results/README.md has the table), the heading step matters more than the
//! grid step — 10 cm × 16 headings gave ML approach 2 a 94 mm mean error, 10 cm × 63 gave 29 mm
//! (RF) and 27 mm (KNN), 5 cm × 16 (as many rows as 10 cm × 63) 61 mm — and at 10 cm × 63 the
//! KNN model is a tenth of the forest's size (3.7 against 31 MB) and fuses better (16 against
//! 20 mm mean error in the EKF, both with the EKF's position noise of the time).

use crate::level::LoadedLevel;
use crate::localization::flips::{Flips, resolve_images};
use crate::ml::MlError;
use crate::ml::dataset::{Kind, Spec, at_most, generate, per_marker, split};
use crate::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

/// How an ML approach 2 model is trained from dataset A: the grid step (m) and the headings at
/// each grid point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ml2Training {
    pub grid: f64,
    pub headings: u32,
    pub kind: ModelKind,
}

/// The default model's: 10 cm × 63 headings, k-nearest neighbours (see the module's doc).
pub const ML2_DEFAULT: Ml2Training = Ml2Training {
    grid: 0.10,
    headings: 63,
    kind: ModelKind::Knn,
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
    let mut spec = Spec::new(Kind::A);
    spec.grid = how.grid;
    spec.headings = how.headings;
    let total = crate::ml::dataset::poses(level, &spec).len().max(1) as f32;
    let ds = generate(level, &spec, &|done| progress(done as f32 / total));
    // Trained on the views as the localizers are given them at run time: flips resolved.
    let (images, _) = resolve_images(&Flips::new(level), &ds.images);
    let rows = per_marker(&images, &|_| true);
    let (mut train, test) = split(rows.len(), 0);
    if how.kind == ModelKind::Svr {
        // Its training is quadratic in the rows: a seeded subset, as the paper's models table.
        train = at_most(&train, crate::ml::extra::SVR_MAX_ROWS, 0);
    }
    let params = TrainParams::new(how.kind, Approach::PerMarker)
        .theta(Theta::Sincos)
        .marker_set_hash(level.marker_set_hash());
    let mut m = Model::train(&params, &rows.subset(&train))?;
    m.measure_residuals(&rows.subset(&test))?;
    Ok((m, rows.len(), train.len()))
}
