//! The default ML model: trained at first use and cached, so the ML localizers work on the first
//! run without shipping a model in git (a shipped file would go stale with every change to the
//! renderer, the detector or the level, and the cache key names what it was made from).
//!
//! ML approach 2 (per marker), k-nearest neighbours, θ by (sin, cos), on 85 % of dataset A at
//! 10 cm × 63 headings of the given level (each view's IPPE flip resolved, as the localizers
//! resolve it at run time: [`super::flips`]), its residuals measured on the other 15 % (the fused
//! EKF's noise). About 50 s on 2 cores, nearly all of it rendering the dataset (a progress bar
//! shows it); 3.7 MB, cached under `$RAFSIM_CACHE`, else `$XDG_CACHE_HOME/rafsim`, else
//! `~/.cache/rafsim`, keyed by the level's marker-set hash and the camera.
//!
//! Why these: measured on the README's tour (`rafsim drive … --route levels/routes/tour.ron
//! --localize …`, docs/results/README.md has the table), the heading step matters more than the
//! grid step — 10 cm × 16 headings gave ML approach 2 a 94 mm mean error, 10 cm × 63 gave 29 mm
//! (RF) and 27 mm (KNN), 5 cm × 16 (as many rows as 10 cm × 63) 61 mm — and at 10 cm × 63 the
//! KNN model is a tenth of the forest's size (3.7 against 31 MB) and fuses better (16 against
//! 20 mm mean error in the EKF, both with the EKF's position noise of the time).

use std::path::PathBuf;

use crate::level::LoadedLevel;
use crate::ml::MlError;
use crate::ml::dataset::{Kind, Spec, at_most, generate, per_marker, split};
use crate::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

pub fn cache_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("RAFSIM_CACHE") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(d).join("rafsim");
    }
    std::env::var_os("HOME").map_or_else(
        || PathBuf::from(".rafsim-cache"),
        |h| PathBuf::from(h).join(".cache/rafsim"),
    )
}

/// The cached model for `level` in [`cache_dir`], training it first if needed; `log` tells the
/// user.
pub fn ml2_model(level: &LoadedLevel, log: &dyn Fn(&str)) -> Result<Model, MlError> {
    ml2_model_in(&cache_dir(), level, log)
}

/// [`ml2_model`] with the cache in `dir` (tests keep their own, away from the user's).
pub fn ml2_model_in(
    dir: &std::path::Path,
    level: &LoadedLevel,
    log: &dyn Fn(&str),
) -> Result<Model, MlError> {
    let cam = &level.camera;
    let key = format!(
        "ml2-knn-sincos-v10-{:016x}-{}-{}x{}-{:.1}.model",
        level.marker_set_hash(),
        cam.name,
        cam.width,
        cam.height,
        cam.fx
    );
    let path = dir.join(key);
    if let Ok(m) = Model::load(&path, Some(level.marker_set_hash())) {
        return Ok(m);
    }
    log(&format!(
        "training the default ML model (first use; cached as {})",
        path.display()
    ));
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "default ML model: dataset A [{bar:40}] {percent} %, {eta} left",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let trained = train_ml2(level, &ML2_DEFAULT, &|f| {
        bar.set_position((f * 1000.0) as u64);
    });
    bar.finish_and_clear();
    let (m, rows, train) = trained?;
    let sigma = m.header.residual_sigma.unwrap_or_default();
    log(&format!(
        "default ML model: held-out RMS error {:.1} mm, {:.1} mm, {:.1} deg",
        sigma[0] * 1e3,
        sigma[1] * 1e3,
        sigma[2].to_degrees()
    ));
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    m.save(&path)?;
    log(&format!(
        "default ML model: trained on {train} of {rows} rows in {:.1} s ({:.1} s with its dataset)",
        m.header.train_seconds,
        started.elapsed().as_secs_f64()
    ));
    Model::load(&path, Some(level.marker_set_hash()))
}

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
    let (images, _) = super::flips::resolve_images(&super::Flips::new(level), &ds.images);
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
