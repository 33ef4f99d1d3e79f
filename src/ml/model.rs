//! Regressors of the robot pose from marker features, and their files.
//!
//! Models (one regressor per target, as the paper: x, y, θ; or x, y, sin θ, cos θ):
//! - `baseline`: the training mean;
//! - `rf`: a random forest with scikit-learn's defaults (100 trees, bootstrap, every feature a
//!   split candidate for regression, grown until pure): [`super::forest`], ours, because
//!   smartcore's forest trains one tree at a time and is slower than scikit-learn's (why and by
//!   how much in that module);
//! - `knn`: k = 5, uniform weights, Euclidean distance, exact: [`super::knn`], ours, because
//!   smartcore's KNNRegressor would take hours on the paper's A (why in that module);
//! - `mlp`: [`super::mlp::Mlp`] (smartcore has none);
//! - `gb`: gradient boosting with squared error, 100 stages, learning rate 0.1, depth-3 trees
//!   ([`super::forest::Tree`]); the boosting loop is ours, because smartcore's XGRegressor is
//!   XGBoost (second-order, regularised), not scikit-learn's GradientBoostingRegressor.
//!
//! Beyond the paper's five, fitted by smartcore and kept as plain data ([`super::extra`]):
//! `ridge` and `lasso` (linear), `tree` (one regression tree grown until pure), `svr` (ε-SVR,
//! RBF kernel; at most [`super::extra::SVR_MAX_ROWS`] rows).
//!
//! smartcore stays as the oracle: `tests/oracle.rs` trains our `knn`, `rf` and `gb` and
//! smartcore's KNNRegressor, RandomForestRegressor and XGRegressor (set to the same
//! hyper-parameters) on the same rows and split; held-out MAE agrees within 1 %, 5 % and 10 %
//! (measured: identical for KNN, within 0.7 % for the forest, 2.4 % for boosting).
//!
//! The targets are trained in parallel (rayon, both cores; for `rf` every tree of every target
//! is its own task). A model file is
//! `RAFSIM-MODEL\n`, a JSON header line (format version, approach, model, θ encoding, the level's
//! marker-set hash, feature count, payload length and FNV-1a checksum), then the postcard payload.
//! The checksum covers the header line (its own value blanked) and the payload, so a changed digit
//! anywhere is found. Loading then checks every index and size the payload holds (tree children
//! after their parent and in range, features in range, KNN rows and columns, MLP shapes): a model
//! is either loaded whole and safe to use, or refused with a clear error (another marker set, a
//! truncated, corrupted or unsafe file, another version).

use crate::math::det::DetMath;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::MlError;
use super::dataset::Rows;
use super::extra::{Branches, Kernel, Linear};
use super::forest::{self, Forest, TrainData};
use super::knn::Knn;
use super::marker_ridge::MarkerRidge;
use super::mlp::Mlp;
use super::regressor::{
    Boosted, Fit, GbFit, KnnFit, LassoFit, MarkerRidgeFit, Mean, MeanFit, MlpFit, Predict, RfFit,
    RidgeFit, SvrFit, TrainSet, TreeFit,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum ModelKind {
    /// The training mean (the paper's baseline).
    Baseline,
    /// Random forest, scikit-learn's defaults (ours; the paper's best).
    Rf,
    /// k = 5 nearest neighbours (ours).
    Knn,
    /// Multi-layer perceptron (ours).
    Mlp,
    /// Gradient boosting, 100 depth-3 trees (ours).
    Gb,
    /// Beyond the paper: smartcore's ridge regression.
    Ridge,
    /// Beyond the paper: smartcore's lasso.
    Lasso,
    /// Beyond the paper: smartcore's decision tree.
    Tree,
    /// Beyond the paper: smartcore's ε-SVR (RBF kernel).
    Svr,
    /// One ridge regression per marker id on the camera's pose in the marker's frame (ML
    /// approach 2 only; [`super::marker_ridge`]): the default model's.
    MarkerRidge,
}

impl ModelKind {
    /// The paper's five (Table 2's columns).
    pub const PAPER: [ModelKind; 5] = [
        ModelKind::Baseline,
        ModelKind::Gb,
        ModelKind::Knn,
        ModelKind::Mlp,
        ModelKind::Rf,
    ];
    /// smartcore's, beyond the paper ([`super::extra`]).
    pub const EXTRA: [ModelKind; 4] = [
        ModelKind::Ridge,
        ModelKind::Lasso,
        ModelKind::Tree,
        ModelKind::Svr,
    ];

    /// Whether the paper's Table 2 has this model.
    pub fn in_paper(self) -> bool {
        Self::PAPER.contains(&self)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Theta {
    /// θ in degrees in [0, 360), one regressor (the paper).
    Deg,
    /// sin θ and cos θ, two regressors, θ = atan2.
    Sincos,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Approach {
    /// One estimate per image from the 49 × 7 matrix.
    PerImage = 1,
    /// One estimate per detected marker from (id, rvec, tvec).
    PerMarker = 2,
}

#[derive(Debug, Serialize, Deserialize)]
enum Regressor {
    Mean(Mean),
    Rf(Forest),
    Knn(Knn),
    Mlp(Mlp),
    Gb(Boosted),
    // Appended, so that the files of the models above keep their variant numbers.
    Linear(Linear),
    Branches(Branches),
    Kernel(Kernel),
    Markers(MarkerRidge),
}

/// The header line of a model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub format: u32,
    pub approach: Approach,
    pub model: ModelKind,
    pub theta: Theta,
    pub marker_set_hash: String,
    pub n_features: usize,
    pub train_rows: usize,
    pub train_seconds: f64,
    pub payload_len: u64,
    pub checksum: String,
    /// RMS residuals (x m, y m, θ rad) on rows held out from training, when measured
    /// ([`Model::measure_residuals`]): what a filter should take as this model's noise.
    #[serde(default)]
    pub residual_sigma: Option<[f64; 3]>,
    /// The rows held out from training (`rafsim train --holdout`), which `eval` scores.
    #[serde(default)]
    pub holdout: Option<Holdout>,
    /// An approach 2 model's noise by the camera-to-marker distance, measured on held-out rows
    /// ([`Model::measure_noise_by_distance`]): what a filter should take as one view's noise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_by_distance: Option<Vec<NoiseBin>>,
    /// The key of what the model was made from, where a store made it
    /// ([`crate::model_store::key`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<String>,
}

/// The noise of an approach 2 model's predictions from markers up to `up_to` m away (and
/// farther than the bin before): σ of x (m), y (m), θ (rad), robust ([`MAD_TO_SIGMA`] × the median
/// absolute residual), measured on `rows` held-out rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoiseBin {
    /// The bin's farthest distance (m); `None` for the last bin, open.
    pub up_to: Option<f64>,
    pub sigma: [f64; 3],
    /// The held-out rows σ was measured on; 0 for a bin with too few, which took the nearer
    /// bin's σ.
    pub rows: usize,
}

/// The distance bins' upper edges (m); the last bin is open.
/// (The frames' markers are 0.1–1.5 m away; the near bins are where docking happens.)
pub const NOISE_BIN_EDGES: [f64; 9] = [0.2, 0.3, 0.4, 0.5, 0.6, 0.75, 0.9, 1.1, 1.4];
/// Fewest held-out rows a bin is measured on; a bin with fewer takes the nearer bin's noise.
pub const NOISE_BIN_MIN_ROWS: usize = 20;
/// σ of normal noise over its median absolute value.
pub const MAD_TO_SIGMA: f64 = 1.4826;

/// Which rows of which dataset a model was not trained on: the split is
/// `dataset::split_percent(rows, seed, percent)`, its held-out indices hashed to check it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Holdout {
    /// The dataset's `observations_fnv` (its `meta.json`).
    pub dataset: String,
    /// Rows of the approach's view of it.
    pub rows: usize,
    pub seed: u64,
    pub percent: u32,
    pub held_out: usize,
    /// FNV-1a (hex) of the held-out row indices, comma-separated.
    pub index_fnv: String,
}

impl Holdout {
    /// The held-out indices of a split.
    pub fn index_fnv_of(test: &[usize]) -> String {
        let text: Vec<String> = test.iter().map(usize::to_string).collect();
        format!("{:016x}", crate::io::fnv1a(text.join(",").bytes()))
    }
}

/// A trained pose regressor.
#[derive(Debug)]
pub struct Model {
    pub header: Header,
    targets: Vec<Regressor>,
}

const MAGIC: &[u8] = b"RAFSIM-MODEL\n";
/// 2: the forest and boosting trees are [`super::forest`]'s; 3: so is KNN ([`super::knn`]);
/// 4: an MLP records its epochs; 5: the checksum covers the header line too.
const FORMAT: u32 = 5;

/// The checksum's value while it is computed: the header line is hashed with this in its place.
const BLANK_CHECKSUM: &str = "0000000000000000";

/// FNV-1a (64 bit) of the header line (its checksum blanked), a newline and the payload.
fn checksum(header_line: &[u8], payload: &[u8]) -> u64 {
    crate::io::fnv1a(header_line.iter().chain(b"\n").chain(payload).copied())
}

/// The header line with its checksum's value blanked, or `None` unless it is there once.
fn blanked(line: &str, sum: &str) -> Option<String> {
    let field = format!("\"checksum\":\"{sum}\"");
    (line.matches(&field).count() == 1)
        .then(|| line.replacen(&field, &format!("\"checksum\":\"{BLANK_CHECKSUM}\""), 1))
}

/// Whether a prediction (x, y, θ) is an answer: not the NaN a model gives for a row it has no
/// answer for (`marker-ridge` for a marker it never saw).
pub fn answered(p: &(f64, f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && p.2.is_finite()
}

/// A noise-by-distance table a filter can take: an approach 2 model's, at least one bin, each
/// σ finite and positive and never smaller than a nearer bin's, the far edges positive and
/// ascending, only the last bin open. The error names the first bin at fault.
fn check_noise_table(bins: &[NoiseBin], approach: Approach) -> Result<(), MlError> {
    let bad = |i: usize, what: &str| {
        Err(MlError::Corrupt(format!(
            "noise-by-distance table, bin {i}: {what}"
        )))
    };
    if approach != Approach::PerMarker {
        return bad(0, "only ML approach 2's models have one");
    }
    if bins.is_empty() {
        return bad(0, "no bins");
    }
    for (i, b) in bins.iter().enumerate() {
        if !b.sigma.iter().all(|s| s.is_finite() && *s > 0.0) {
            return bad(i, &format!("σ {:?} is not positive and finite", b.sigma));
        }
        match b.up_to {
            None if i + 1 < bins.len() => return bad(i, "open, but not the last"),
            Some(e) if !(e.is_finite() && e > 0.0) => {
                return bad(i, &format!("far edge {e} m"));
            }
            _ => {}
        }
        if i > 0 {
            let a = &bins[i - 1];
            if let (Some(p), Some(e)) = (a.up_to, b.up_to)
                && e <= p
            {
                return bad(
                    i,
                    &format!("far edge {e} m not beyond the bin before's {p} m"),
                );
            }
            if (0..3).any(|k| b.sigma[k] < a.sigma[k]) {
                return bad(i, "σ smaller than the nearer bin's");
            }
        }
    }
    Ok(())
}

/// At least one row, and a whole number of rows of features.
fn check_rows(rows: &Rows) -> Result<(), MlError> {
    if rows.is_empty() {
        return Err(MlError::Shape("no training rows".into()));
    }
    let n = rows.len();
    if rows.width == 0
        || rows.features.len() != n * rows.width
        || rows.y.len() != n
        || rows.theta_deg.len() != n
    {
        return Err(MlError::Shape(format!(
            "{} feature values and {}/{}/{} targets do not make {n} rows of {} features",
            rows.features.len(),
            rows.x.len(),
            rows.y.len(),
            rows.theta_deg.len(),
            rows.width
        )));
    }
    Ok(())
}

/// The target columns: x, y, then θ's ([`theta_columns`]).
fn target_columns(rows: &Rows, theta: Theta) -> Vec<Vec<f64>> {
    let mut cols: Vec<Vec<f64>> = vec![rows.x.clone(), rows.y.clone()];
    cols.extend(theta_columns(rows, theta));
    cols
}

/// θ's target columns: θ in degrees, or sin θ and cos θ.
fn theta_columns(rows: &Rows, theta: Theta) -> Vec<Vec<f64>> {
    match theta {
        Theta::Deg => vec![rows.theta_deg.clone()],
        Theta::Sincos => vec![
            rows.theta_deg
                .iter()
                .map(|d| d.to_radians().det_sin())
                .collect(),
            rows.theta_deg
                .iter()
                .map(|d| d.to_radians().det_cos())
                .collect(),
        ],
    }
}

/// The forest's hyper-parameters: scikit-learn's defaults, seeded.
fn rf_params(seed: u64) -> forest::Params {
    forest::Params {
        seed,
        ..forest::Params::default()
    }
}

impl Regressor {
    /// Fits the targets with `kind`'s regressor ([`super::regressor`]): in parallel, for `rf`
    /// all the trees of all the targets in one parallel batch, for `knn` one regressor for
    /// every column (its neighbours do not depend on the target). Target `i`'s random stream
    /// is seeded by `seed + i`.
    fn fit_all(
        kind: ModelKind,
        x: &[f64],
        d: usize,
        ys: &[Vec<f64>],
        seed: u64,
    ) -> Result<Vec<Self>, MlError> {
        fn each<F: Fit>(
            fit: F,
            data: &TrainSet,
            seed: u64,
            wrap: impl Fn(F::Object) -> Regressor,
        ) -> Result<Vec<Regressor>, MlError> {
            Ok(fit.fit(data, seed)?.into_iter().map(wrap).collect())
        }
        let data = TrainSet::new(x, d, ys);
        match kind {
            ModelKind::Baseline => each(MeanFit, &data, seed, Regressor::Mean),
            ModelKind::Rf => each(RfFit(rf_params(seed)), &data, seed, Regressor::Rf),
            ModelKind::Gb => each(GbFit, &data, seed, Regressor::Gb),
            ModelKind::Knn => each(KnnFit { k: 5 }, &data, seed, Regressor::Knn),
            ModelKind::Mlp => each(MlpFit, &data, seed, Regressor::Mlp),
            ModelKind::Ridge => each(RidgeFit, &data, seed, Regressor::Linear),
            ModelKind::Lasso => each(LassoFit, &data, seed, Regressor::Linear),
            ModelKind::Tree => each(TreeFit, &data, seed, Regressor::Branches),
            ModelKind::Svr => each(SvrFit, &data, seed, Regressor::Kernel),
            ModelKind::MarkerRidge => each(MarkerRidgeFit, &data, seed, Regressor::Markers),
        }
    }

    /// The fitted regressor, as the one interface every kind has.
    fn fitted(&self) -> &dyn Predict {
        match self {
            Regressor::Mean(m) => m,
            Regressor::Rf(r) => r,
            Regressor::Knn(k) => k,
            Regressor::Mlp(m) => m,
            Regressor::Gb(b) => b,
            Regressor::Linear(l) => l,
            Regressor::Branches(t) => t,
            Regressor::Kernel(k) => k,
            Regressor::Markers(m) => m,
        }
    }

    /// How many targets this regressor predicts.
    fn outputs(&self) -> usize {
        self.fitted().outputs()
    }

    /// Whether this regressor is safe to use on rows of `n_features`.
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        self.fitted().check(n_features)
    }

    /// One column of predictions per output.
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>> {
        self.fitted().predict(x, d)
    }
}

/// What to train: the model kind, the approach its features follow, θ's encoding, the marker set
/// it is for, and the seed of its random streams (target `i`'s is `seed + i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainParams {
    pub kind: ModelKind,
    pub approach: Approach,
    pub theta: Theta,
    pub marker_set_hash: u64,
    pub seed: u64,
}

impl TrainParams {
    /// `kind` on `approach`'s features, θ in degrees, seed 0, no marker set.
    pub fn new(kind: ModelKind, approach: Approach) -> Self {
        Self {
            kind,
            approach,
            theta: Theta::Deg,
            marker_set_hash: 0,
            seed: 0,
        }
    }

    pub fn theta(mut self, theta: Theta) -> Self {
        self.theta = theta;
        self
    }

    pub fn marker_set_hash(mut self, hash: u64) -> Self {
        self.marker_set_hash = hash;
        self
    }

    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

impl Model {
    /// Trains one regressor per target, in parallel. The rows are checked first: at least one,
    /// and a whole number of rows of features.
    pub fn train(params: &TrainParams, rows: &Rows) -> Result<Model, MlError> {
        let start = bevy::platform::time::Instant::now();
        check_rows(rows)?;
        let cols = target_columns(rows, params.theta);
        let targets =
            Regressor::fit_all(params.kind, &rows.features, rows.width, &cols, params.seed)?;
        let seconds = start.elapsed().as_secs_f64();
        Ok(Model::assemble(
            params,
            params.theta,
            rows,
            targets,
            seconds,
        ))
    }

    /// The model [`Model::train`] gives with θ in degrees, then the one with θ by (sin, cos)
    /// (`params.theta` is not read), each handed to `each` and dropped before the next is made.
    /// For a random forest they cost three targets' training instead of five: x's and y's
    /// forests are the same in both (target `i`'s random streams are `i`'s either way,
    /// [`Forest::fit_streams`]), so they are grown once and handed on. Each model's
    /// `train_seconds` is the shared training's. Other kinds are trained twice. Both models
    /// are never held at once: at the paper's scale one forest takes gigabytes.
    pub fn train_each_theta(
        params: &TrainParams,
        rows: &Rows,
        each: &mut dyn FnMut(&Model) -> Result<(), MlError>,
    ) -> Result<(), MlError> {
        if params.kind != ModelKind::Rf {
            for theta in [Theta::Deg, Theta::Sincos] {
                each(&Model::train(&params.theta(theta), rows)?)?;
            }
            return Ok(());
        }
        let start = bevy::platform::time::Instant::now();
        check_rows(rows)?;
        // x, y, θ (streams 0, 1, 2 as in the θ-in-degrees model), sin, cos (2, 3 as in the
        // sin/cos model).
        let mut cols = target_columns(rows, Theta::Deg);
        cols.extend(theta_columns(rows, Theta::Sincos));
        let ys: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let data = TrainData::new(&rows.features, rows.width);
        let mut forests =
            Forest::fit_streams(&data, &ys, &[0, 1, 2, 2, 3], &rf_params(params.seed))
                .into_iter()
                .map(Regressor::Rf);
        let seconds = start.elapsed().as_secs_f64();
        let mut targets: Vec<Regressor> = forests.by_ref().take(3).collect();
        let deg = Model::assemble(params, Theta::Deg, rows, targets, seconds);
        each(&deg)?;
        targets = deg.targets;
        targets.truncate(2);
        targets.extend(forests);
        each(&Model::assemble(
            params,
            Theta::Sincos,
            rows,
            targets,
            seconds,
        ))
    }

    fn assemble(
        params: &TrainParams,
        theta: Theta,
        rows: &Rows,
        targets: Vec<Regressor>,
        train_seconds: f64,
    ) -> Model {
        Model {
            header: Header {
                format: FORMAT,
                approach: params.approach,
                model: params.kind,
                theta,
                marker_set_hash: format!("{:016x}", params.marker_set_hash),
                n_features: rows.width,
                train_rows: rows.len(),
                train_seconds,
                payload_len: 0,
                checksum: String::new(),
                residual_sigma: None,
                holdout: None,
                noise_by_distance: None,
                inputs: None,
            },
            targets,
        }
    }

    /// What training did beyond its time, for the user: an MLP's epochs per target ("" for
    /// the other models).
    pub fn training_note(&self) -> String {
        let epochs: Vec<String> = self
            .targets
            .iter()
            .filter_map(|r| match r {
                Regressor::Mlp(m) => Some(m.epochs().to_string()),
                _ => None,
            })
            .collect();
        if epochs.is_empty() {
            String::new()
        } else {
            format!("epochs per target {} (of 200)", epochs.join(", "))
        }
    }

    /// Predicts (x m, y m, θ deg in [0, 360)) for each row of `features`.
    pub fn predict(&self, features: &[f64]) -> Result<Vec<(f64, f64, f64)>, MlError> {
        let d = self.header.n_features;
        if !features.len().is_multiple_of(d) {
            return Err(MlError::Shape(format!(
                "features come in rows of {d}, got {} values",
                features.len()
            )));
        }
        let cols: Vec<Vec<f64>> = self
            .targets
            .iter()
            .flat_map(|r| r.predict(features, d))
            .collect();
        let n = features.len() / d;
        if cols.len()
            < if self.header.theta == Theta::Deg {
                3
            } else {
                4
            }
            || cols.iter().any(|c| c.len() != n)
        {
            return Err(MlError::Corrupt(format!(
                "the model gave {} columns of {:?} predictions for {n} rows",
                cols.len(),
                cols.iter().map(Vec::len).collect::<Vec<_>>()
            )));
        }
        Ok((0..n)
            .map(|i| {
                let theta = match self.header.theta {
                    Theta::Deg => cols[2][i],
                    Theta::Sincos => cols[2][i]
                        .det_atan2(cols[3][i])
                        .to_degrees()
                        .rem_euclid(360.0),
                };
                (cols[0][i], cols[1][i], theta)
            })
            .collect())
    }

    /// Measures the RMS residuals on held-out rows (those it has an answer for) and records
    /// them in the header.
    pub fn measure_residuals(&mut self, rows: &Rows) -> Result<[f64; 3], MlError> {
        let pred = self.predict(&rows.features)?;
        if pred.len() != rows.len() {
            return Err(MlError::Corrupt(format!(
                "{} predictions for {} rows",
                pred.len(),
                rows.len()
            )));
        }
        // Rows the model has no answer for are left out; the localizers drop them too.
        let n = pred.iter().filter(|p| answered(p)).count();
        if n == 0 && !pred.is_empty() {
            return Err(MlError::Shape(
                "the model answers none of the held-out rows (their markers have no model)".into(),
            ));
        }
        let n = n.max(1) as f64;
        let mut sq = [0.0; 3];
        for (i, p) in pred.iter().enumerate().filter(|(_, p)| answered(p)) {
            sq[0] += (p.0 - rows.x[i]).powi(2);
            sq[1] += (p.1 - rows.y[i]).powi(2);
            let dth = ((p.2 - rows.theta_deg[i] + 180.0).rem_euclid(360.0) - 180.0).to_radians();
            sq[2] += dth * dth;
        }
        let sigma = sq.map(|s| (s / n).sqrt());
        self.header.residual_sigma = Some(sigma);
        Ok(sigma)
    }

    /// Measures an approach 2 model's noise by the camera-to-marker distance on held-out rows
    /// and records it in the header ([`NoiseBin`]): robust σ per bin of [`NOISE_BIN_EDGES`],
    /// never less than a nearer bin's (a farther view is no better), a bin with fewer than
    /// [`NOISE_BIN_MIN_ROWS`] rows taking the nearer bin's. Rows the model has no answer for
    /// (NaN) are left out. `None` (and nothing recorded) when no bin has enough rows.
    pub fn measure_noise_by_distance(
        &mut self,
        rows: &Rows,
    ) -> Result<Option<Vec<NoiseBin>>, MlError> {
        if self.header.approach != Approach::PerMarker {
            return Err(MlError::Shape(
                "noise by distance is measured for ML approach 2's models".into(),
            ));
        }
        let pred = self.predict(&rows.features)?;
        let d = rows.width;
        let mut bins: Vec<[Vec<f64>; 3]> = vec![Default::default(); NOISE_BIN_EDGES.len() + 1];
        for (i, p) in pred.iter().enumerate() {
            if !answered(p) {
                continue;
            }
            let dist = super::marker_ridge::distance(&rows.features[i * d..(i + 1) * d]);
            let b = NOISE_BIN_EDGES.partition_point(|&e| e < dist);
            let dth = ((p.2 - rows.theta_deg[i] + 180.0).rem_euclid(360.0) - 180.0).to_radians();
            for (k, r) in [p.0 - rows.x[i], p.1 - rows.y[i], dth]
                .into_iter()
                .enumerate()
            {
                bins[b][k].push(r.abs());
            }
        }
        let mut out = Vec::with_capacity(bins.len());
        let mut last: Option<[f64; 3]> = None;
        for (b, mut res) in bins.into_iter().enumerate() {
            let n = res[0].len();
            let measured = (n >= NOISE_BIN_MIN_ROWS).then(|| {
                std::array::from_fn(|k| {
                    res[k].sort_by(f64::total_cmp);
                    // Never zero: a filter must not take a view as exact.
                    (MAD_TO_SIGMA * res[k][n / 2]).max(1e-6)
                })
            });
            let rows = if measured.is_some() { n } else { 0 };
            let sigma: [f64; 3] = match (measured, last) {
                (Some(m), Some(l)) => std::array::from_fn(|k| f64::max(m[k], l[k])),
                (Some(m), None) => m,
                (None, Some(l)) => l,
                (None, None) => continue,
            };
            last = Some(sigma);
            out.push(NoiseBin {
                up_to: NOISE_BIN_EDGES.get(b).copied(),
                sigma,
                rows,
            });
        }
        if out.is_empty() {
            return Ok(None);
        }
        // Nearer than the first measured bin: that bin's noise (`noise_at` finds it first).
        self.header.noise_by_distance = Some(out.clone());
        Ok(Some(out))
    }

    /// Whether this model was made from the inputs whose key is `expected`: an error naming
    /// both keys if it was made from others, or from unknown ones (no key recorded).
    pub fn check_inputs(&self, expected: &str) -> Result<(), MlError> {
        match &self.header.inputs {
            Some(k) if k == expected => Ok(()),
            other => Err(MlError::Inputs {
                model: other.clone().unwrap_or_else(|| "none".into()),
                expected: expected.into(),
            }),
        }
    }

    /// The noise of a prediction from a marker `distance` m away, if measured
    /// ([`Model::measure_noise_by_distance`]).
    pub fn noise_at(&self, distance: f64) -> Option<[f64; 3]> {
        let bins = self.header.noise_by_distance.as_ref()?;
        bins.iter()
            .find(|b| b.up_to.is_none_or(|u| distance <= u))
            .or(bins.last())
            .map(|b| b.sigma)
    }

    /// Writes the model file atomically.
    pub fn save(&self, path: &Path) -> Result<(), MlError> {
        let write_error = |e: String| MlError::write(path, e);
        let payload =
            postcard::to_allocvec(&self.targets).map_err(|e| write_error(e.to_string()))?;
        let mut header = self.header.clone();
        header.payload_len = payload.len() as u64;
        header.checksum = BLANK_CHECKSUM.into();
        let line = serde_json::to_string(&header).map_err(|e| write_error(e.to_string()))?;
        let sum = format!("{:016x}", checksum(line.as_bytes(), &payload));
        let line = line.replacen(
            &format!("\"checksum\":\"{BLANK_CHECKSUM}\""),
            &format!("\"checksum\":\"{sum}\""),
            1,
        );
        let mut bytes = MAGIC.to_vec();
        bytes.extend(line.as_bytes());
        bytes.push(b'\n');
        bytes.extend(payload);
        crate::io::write_atomic(path, &bytes).map_err(|e| write_error(e.to_string()))
    }

    /// Reads a model file; with `expect_hash`, refuses a model of another marker set.
    pub fn load(path: &Path, expect_hash: Option<u64>) -> Result<Model, MlError> {
        let bytes =
            std::fs::read(path).map_err(|e| MlError::io(path, &e, format!("cannot read: {e}")))?;
        Self::from_bytes(&bytes, expect_hash).map_err(|e| e.in_file(path))
    }

    pub fn from_bytes(bytes: &[u8], expect_hash: Option<u64>) -> Result<Model, MlError> {
        let rest = bytes
            .strip_prefix(MAGIC)
            .ok_or_else(|| MlError::Corrupt("not a rafsim model file".into()))?;
        let nl = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| MlError::Corrupt("truncated: the header line is incomplete".into()))?;
        let line = std::str::from_utf8(&rest[..nl])
            .map_err(|e| MlError::Corrupt(format!("bad header: {e}")))?;
        let header: Header =
            serde_json::from_str(line).map_err(|e| MlError::Corrupt(format!("bad header: {e}")))?;
        if header.format != FORMAT {
            return Err(MlError::Format {
                found: header.format,
                supported: FORMAT,
            });
        }
        let payload = &rest[nl + 1..];
        if (payload.len() as u64) < header.payload_len {
            return Err(MlError::Corrupt(format!(
                "truncated: {} of {} bytes of model data",
                payload.len(),
                header.payload_len
            )));
        }
        let sum = blanked(line, &header.checksum)
            .map(|l| format!("{:016x}", checksum(l.as_bytes(), payload)));
        if (payload.len() as u64) != header.payload_len || sum.as_ref() != Some(&header.checksum) {
            return Err(MlError::Corrupt(
                "corrupted: the model file (header or data) does not match its checksum".into(),
            ));
        }
        if let Some(h) = expect_hash
            && format!("{h:016x}") != header.marker_set_hash
        {
            return Err(MlError::MarkerSet {
                model: header.marker_set_hash,
                level: h,
            });
        }
        let targets: Vec<Regressor> = postcard::from_bytes(payload)
            .map_err(|e| MlError::Corrupt(format!("bad model data: {e}")))?;
        if header.n_features == 0 {
            return Err(MlError::Corrupt("a model of 0 features".into()));
        }
        let expected = if header.theta == Theta::Deg { 3 } else { 4 };
        let found: usize = targets.iter().map(Regressor::outputs).sum();
        if found != expected {
            return Err(MlError::Corrupt(format!(
                "expected {expected} targets, found {found}"
            )));
        }
        for r in &targets {
            r.check(header.n_features)?;
        }
        if let Some(bins) = &header.noise_by_distance {
            check_noise_table(bins, header.approach)?;
        }
        Ok(Model { header, targets })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> (Model, Rows) {
        let rows = Rows {
            features: (0..21).map(f64::from).collect(),
            width: 7,
            x: vec![0.1, 0.2, 0.3],
            y: vec![0.0, 0.1, 0.2],
            theta_deg: vec![10.0, 20.0, 30.0],
        };
        let params = TrainParams::new(ModelKind::Baseline, Approach::PerMarker);
        (Model::train(&params, &rows).unwrap(), rows)
    }

    #[test]
    fn a_change_to_the_header_line_breaks_the_checksum() {
        let dir = crate::io::TempDir::new().unwrap();
        let path = dir.path().join("m.model");
        let (m, rows) = tiny();
        m.save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let back = Model::from_bytes(&bytes, None).unwrap();
        assert_eq!(
            back.predict(&rows.features).unwrap(),
            m.predict(&rows.features).unwrap()
        );
        let text = String::from_utf8_lossy(&bytes).into_owned();
        for (from, to) in [
            ("\"n_features\":7", "\"n_features\":1"),
            ("\"train_rows\":3", "\"train_rows\":4"),
            ("\"theta\":\"Deg\"", "\"theta\":\"Sincos\""),
        ] {
            assert!(text.contains(from), "{from}");
            let changed = text.replacen(from, to, 1);
            let e = Model::from_bytes(changed.as_bytes(), None).unwrap_err();
            assert!(e.to_string().contains("corrupted"), "{from}: {e}");
        }
    }

    /// Noise by distance: measured per bin on held-out rows (here the baseline's residuals,
    /// which grow with the rows' distance), never smaller farther out, found by distance, kept
    /// in the file; a table out of order is refused even with a good checksum.
    #[test]
    fn the_noise_by_distance_is_measured_per_bin_and_kept_in_the_file() {
        let mut rows = Rows {
            width: 7,
            ..Rows::default()
        };
        for i in 0..400 {
            let d = 0.15 + 0.003 * f64::from(i);
            // A marker `d` m straight ahead; the truth strays from the mean by up to d².
            let wobble = d * d * if i % 2 == 0 { 1.0 } else { -1.0 };
            rows.features.extend([3.0, 0.0, 0.0, 0.0, 0.0, 0.0, d]);
            rows.x.push(wobble);
            rows.y.push(0.0);
            rows.theta_deg.push(0.0);
        }
        let mut m = Model::train(
            &TrainParams::new(ModelKind::Baseline, Approach::PerMarker),
            &rows,
        )
        .unwrap();
        let bins = m.measure_noise_by_distance(&rows).unwrap().unwrap();
        assert!(bins.len() >= 6, "{bins:?}");
        assert!(
            bins.windows(2).all(|w| w[0].sigma[0] <= w[1].sigma[0]),
            "{bins:?}"
        );
        let near = m.noise_at(0.2).unwrap()[0];
        let far = m.noise_at(1.3).unwrap()[0];
        assert!(far > 10.0 * near, "{near} vs {far}");
        assert_eq!(m.noise_at(9.0), bins.last().map(|b| b.sigma));
        let dir = crate::io::TempDir::new().unwrap();
        let path = dir.path().join("noise.model");
        m.save(&path).unwrap();
        assert_eq!(
            Model::load(&path, None).unwrap().header.noise_by_distance,
            Some(bins.clone())
        );
        // The bin beyond the last edge (1.4 m) had no rows: it took the nearer bin's σ.
        assert_eq!(bins.last().map(|b| (b.up_to, b.rows)), Some((None, 0)));
        let mut swapped = bins.clone();
        swapped.swap(0, 1);
        let mut zero = bins.clone();
        zero[2].sigma[1] = 0.0;
        let mut open = bins.clone();
        open[1].up_to = None;
        for (table, said) in [
            (
                swapped,
                "bin 1: far edge 0.3 m not beyond the bin before's 0.4 m",
            ),
            (zero, "bin 2: σ"),
            (open, "bin 1: open, but not the last"),
        ] {
            m.header.noise_by_distance = Some(table);
            m.save(&path).unwrap();
            let e = Model::load(&path, None).unwrap_err().to_string();
            assert!(
                e.contains("noise-by-distance table") && e.contains(said),
                "{said}: {e}"
            );
        }
        // Too few held-out rows for any bin: nothing measured, nothing recorded.
        let mut few = tiny().0;
        assert_eq!(few.measure_noise_by_distance(&tiny().1).unwrap(), None);
        assert_eq!(few.header.noise_by_distance, None);
    }

    /// A model knows the key of what it was made from; asked for another, or made by no store
    /// (no key), it says both keys.
    #[test]
    fn a_model_made_from_other_inputs_is_said_to_be() {
        let (mut m, _) = tiny();
        let e = m.check_inputs("00000000000000aa").unwrap_err();
        assert!(e.to_string().contains("key none;"), "{e}");
        assert!(e.mended_by_making_again());
        m.header.inputs = Some("00000000000000bb".into());
        let e = m.check_inputs("00000000000000aa").unwrap_err().to_string();
        assert!(
            e.contains("key 00000000000000bb;") && e.contains("make 00000000000000aa)"),
            "{e}"
        );
        m.check_inputs("00000000000000bb").unwrap();
    }

    #[test]
    fn a_tree_pointing_back_up_is_refused_even_with_a_good_checksum() {
        let dir = crate::io::TempDir::new().unwrap();
        let path = dir.path().join("cyclic.model");
        let (mut m, _) = tiny();
        m.targets[0] = Regressor::Rf(Forest::cyclic(7));
        // `save` writes a correct checksum: the file is whole, its contents are not safe.
        m.save(&path).unwrap();
        let e = Model::load(&path, None).unwrap_err().to_string();
        assert!(
            e.contains("cyclic.model") && e.contains("tree node 1"),
            "{e}"
        );
    }

    #[test]
    fn training_each_theta_gives_the_two_models_trained_alone() {
        let n = 300;
        let u = |i: usize, k: usize| ((i * 7919 + k * 104_729) % 1000) as f64 / 1000.0;
        let rows = Rows {
            features: (0..n).flat_map(|i| (0..3).map(move |k| u(i, k))).collect(),
            width: 3,
            x: (0..n).map(|i| u(i, 0) + 0.3 * u(i, 1)).collect(),
            y: (0..n).map(|i| u(i, 2) - u(i, 0) * u(i, 1)).collect(),
            theta_deg: (0..n).map(|i| 360.0 * u(i, 1)).collect(),
        };
        let queries: Vec<f64> = (0..60).map(|i| u(i + 5000, i % 3)).collect();
        for kind in [ModelKind::Rf, ModelKind::Gb] {
            let params = TrainParams::new(kind, Approach::PerImage).seed(3);
            let mut got = Vec::new();
            Model::train_each_theta(&params, &rows, &mut |m| {
                got.push((m.header.theta, m.predict(&queries)?));
                Ok(())
            })
            .unwrap();
            let alone: Vec<_> = [Theta::Deg, Theta::Sincos]
                .into_iter()
                .map(|t| {
                    let m = Model::train(&params.theta(t), &rows).unwrap();
                    (t, m.predict(&queries).unwrap())
                })
                .collect();
            assert_eq!(got, alone, "{kind:?}");
        }
    }

    /// What a caller (the model store) acts on: a missing file, another level's model, another
    /// format, a damaged or cut file are mended by training again; a bad call is not.
    #[test]
    fn each_unusable_model_says_what_mends_it() {
        let dir = crate::io::TempDir::new().unwrap();
        let path = dir.path().join("m.model");
        let missing = Model::load(&path, None).unwrap_err();
        assert!(
            matches!(&missing, MlError::Io { kind, .. } if *kind == std::io::ErrorKind::NotFound),
            "{missing:?}"
        );
        assert!(missing.mended_by_making_again());
        assert!(
            missing
                .to_string()
                .starts_with(&format!("{}: cannot read: ", path.display()))
        );
        let (m, rows) = tiny();
        m.save(&path).unwrap();
        let other = Model::load(&path, Some(0xabc)).unwrap_err();
        assert!(
            matches!(other.cause(), MlError::MarkerSet { level: 0xabc, .. }),
            "{other:?}"
        );
        assert!(other.mended_by_making_again());
        assert!(
            other
                .to_string()
                .ends_with("is 0000000000000abc: retrain on this level")
        );
        let bytes = std::fs::read(&path).unwrap();
        let cut = Model::from_bytes(&bytes[..bytes.len() - 3], None).unwrap_err();
        assert!(
            matches!(cut, MlError::Corrupt(ref m) if m.starts_with("truncated: ")),
            "{cut:?}"
        );
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let old = text.replacen(&format!("\"format\":{FORMAT}"), "\"format\":1", 1);
        let old = Model::from_bytes(old.as_bytes(), None).unwrap_err();
        assert_eq!(
            old,
            MlError::Format {
                found: 1,
                supported: FORMAT
            }
        );
        assert!(old.mended_by_making_again());
        let call = m.predict(&rows.features[..5]).unwrap_err();
        assert!(matches!(call, MlError::Shape(_)) && !call.mended_by_making_again());
        // A folder where the file should be: not mended by training, said as such.
        let folder = dir.path().join("a-folder.model");
        std::fs::create_dir(&folder).unwrap();
        let e = Model::load(&folder, None).unwrap_err();
        assert!(!e.mended_by_making_again(), "{e:?}");
    }

    #[test]
    fn rows_of_another_width_are_not_predicted() {
        let (m, _) = tiny();
        assert!(m.predict(&[0.0; 10]).is_err());
        assert!(m.predict(&[0.0; 14]).unwrap().len() == 2);
    }
}
