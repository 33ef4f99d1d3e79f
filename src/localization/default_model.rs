//! The default ML model: trained at first use and cached, so the ML localizers work on the first
//! run without shipping a model in git (a random forest for the full field is tens of MB, and a
//! shipped file would go stale with every change to the forest, the renderer or the level).
//!
//! ML approach 2 (per marker), random forest, θ by (sin, cos), on 85 % of dataset A at 10 cm × 16
//! headings of the given level (about 15 s on 2 cores), its residuals measured on the other 15 %, cached under `$RAFSIM_CACHE`, else
//! `$XDG_CACHE_HOME/rafsim`, else `~/.cache/rafsim`, keyed by the level's marker-set hash and the
//! camera.

use std::path::PathBuf;

use crate::level::LoadedLevel;
use crate::ml::MlError;
use crate::ml::dataset::{Kind, Spec, generate, per_marker, split};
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

/// The cached model for `level`, training it first if needed; `log` tells the user.
pub fn ml2_model(level: &LoadedLevel, log: &dyn Fn(&str)) -> Result<Model, MlError> {
    let cam = &level.camera;
    let key = format!(
        "ml2-rf-sincos-v8-{:016x}-{}-{}x{}-{:.1}.model",
        level.marker_set_hash(),
        cam.name,
        cam.width,
        cam.height,
        cam.fx
    );
    let path = cache_dir().join(key);
    if let Ok(m) = Model::load(&path, Some(level.marker_set_hash())) {
        return Ok(m);
    }
    log(&format!(
        "training the default ML model (first use; cached as {})",
        path.display()
    ));
    let (m, rows, train) = train_ml2(level, &ML2_DEFAULT, &|_| {})?;
    let sigma = m.header.residual_sigma.unwrap_or_default();
    log(&format!(
        "default ML model: held-out RMS error {:.1} mm, {:.1} mm, {:.1} deg",
        sigma[0] * 1e3,
        sigma[1] * 1e3,
        sigma[2].to_degrees()
    ));
    std::fs::create_dir_all(cache_dir()).map_err(|e| format!("{}: {e}", cache_dir().display()))?;
    m.save(&path)?;
    log(&format!(
        "default ML model: trained on {train} of {rows} rows in {:.1} s",
        m.header.train_seconds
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

/// The default model's: 10 cm × 16 headings, a random forest.
pub const ML2_DEFAULT: Ml2Training = Ml2Training {
    grid: 0.10,
    headings: 16,
    kind: ModelKind::Rf,
};

/// Trains an ML approach 2 model on dataset A of `level` as `how` says: 85 % of the rows, its
/// residuals measured on the other 15 % (the fused EKF's noise). `progress` gets the share of
/// the dataset's images done (0 to 1; training follows). Returns the model and how many rows
/// there were and how many it was trained on.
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
    let rows = per_marker(&ds.images, &|_| true);
    let (train, test) = split(rows.len(), 0);
    let params = TrainParams::new(how.kind, Approach::PerMarker)
        .theta(Theta::Sincos)
        .marker_set_hash(level.marker_set_hash());
    let mut m = Model::train(&params, &rows.subset(&train))?;
    m.measure_residuals(&rows.subset(&test))?;
    Ok((m, rows.len(), train.len()))
}
