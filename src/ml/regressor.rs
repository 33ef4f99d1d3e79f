//! One shape for every regressor, linfa's: a regressor's hyper-parameters [`Fit`] a
//! [`TrainSet`] (rows of features and the target columns) into fitted models that [`Predict`].
//! The paper's five (the mean, the random forest, KNN, the MLP, gradient boosting) and
//! smartcore's four (ridge, lasso, one tree, SVR) all stand behind it; `model::Model` trains and
//! files them through it.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
#[cfg(not(target_arch = "wasm32"))]
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::MlError;
use super::extra::{Branches, Kernel, Linear};
use super::forest::{self, Forest, TrainData, Tree};
use super::knn::Knn;
use super::marker_ridge::MarkerRidge;
use super::mlp::Mlp;

/// What every regressor is trained on: `x`, rows of `d` features, and the target columns `ys`
/// (one value a row each).
#[derive(Debug, Clone, Copy)]
pub struct TrainSet<'a> {
    pub x: &'a [f64],
    pub d: usize,
    pub ys: &'a [Vec<f64>],
}

impl<'a> TrainSet<'a> {
    pub fn new(x: &'a [f64], d: usize, ys: &'a [Vec<f64>]) -> Self {
        Self { x, d, ys }
    }
}

/// Hyper-parameters that fit a [`TrainSet`].
pub trait Fit {
    type Object: Predict;
    /// The fitted models of the targets: one a target column, or one for all where the targets
    /// share their work (KNN's neighbours). Target `i`'s random stream is seeded by `seed + i`.
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Self::Object>, MlError>;
}

/// A fitted regressor.
pub trait Predict {
    /// One column of predictions per output, for rows of `d` features.
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>>;
    /// How many targets it predicts.
    fn outputs(&self) -> usize {
        1
    }
    /// Whether it is safe to use on rows of `n_features` (indices and sizes in range, trees
    /// acyclic): a model file is either whole and safe, or refused.
    fn check(&self, n_features: usize) -> Result<(), MlError>;
}

/// `fit` on each target column with its own seed (`seed + i`), in parallel (natively), in the
/// columns' order.
fn per_target<T: Send>(
    data: &TrainSet,
    seed: u64,
    fit: impl Fn(&[f64], u64) -> Result<T, MlError> + Sync + Send,
) -> Result<Vec<T>, MlError> {
    #[cfg(not(target_arch = "wasm32"))]
    let iter = data.ys.par_iter();
    #[cfg(target_arch = "wasm32")]
    let iter = data.ys.iter();
    iter.enumerate()
        .map(|(i, y)| fit(y, seed.wrapping_add(i as u64)))
        .collect()
}

/// The baseline: each target's training mean.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeanFit;

/// A target's mean (in a model file, the bare number: a newtype is its inner value in
/// postcard, so files written before this type existed read the same).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mean(pub f64);

impl Fit for MeanFit {
    type Object = Mean;
    fn fit(&self, data: &TrainSet, _seed: u64) -> Result<Vec<Mean>, MlError> {
        Ok(data.ys.iter().map(|y| Mean(mean(y))).collect())
    }
}

impl Predict for Mean {
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>> {
        vec![vec![self.0; x.len() / d.max(1)]]
    }
    fn check(&self, _n_features: usize) -> Result<(), MlError> {
        if self.0.is_finite() {
            Ok(())
        } else {
            Err(MlError::Corrupt(format!("a mean of {}", self.0)))
        }
    }
}

fn mean(y: &[f64]) -> f64 {
    y.iter().sum::<f64>() / y.len().max(1) as f64
}

/// The random forest ([`super::forest`]): every tree of every target in one parallel batch.
#[derive(Debug, Clone, Default)]
pub struct RfFit(pub forest::Params);

impl Fit for RfFit {
    type Object = Forest;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Forest>, MlError> {
        let train = TrainData::new(data.x, data.d);
        let cols: Vec<&[f64]> = data.ys.iter().map(Vec::as_slice).collect();
        let params = forest::Params { seed, ..self.0 };
        Ok(Forest::fit_many(&train, &cols, &params))
    }
}

impl Predict for Forest {
    fn predict(&self, x: &[f64], _d: usize) -> Vec<Vec<f64>> {
        vec![Forest::predict(self, x)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Forest::check(self, n_features)
    }
}

/// Gradient boosting with squared error: each of 100 stages fits a depth-3 tree to the
/// residuals, learning rate 0.1.
#[derive(Debug, Clone, Copy, Default)]
pub struct GbFit;

/// A boosted ensemble.
#[derive(Debug, Serialize, Deserialize)]
pub struct Boosted {
    init: f64,
    rate: f64,
    trees: Vec<Tree>,
}

impl Fit for GbFit {
    type Object = Boosted;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Boosted>, MlError> {
        let train = TrainData::new(data.x, data.d);
        per_target(data, seed, |y, s| Ok(boost(&train, y, s)))
    }
}

fn boost(data: &TrainData, y: &[f64], seed: u64) -> Boosted {
    let init = mean(y);
    let mut f = vec![init; y.len()];
    let ones = vec![1u32; y.len()];
    let p = forest::Params {
        n_trees: 1,
        bootstrap: false,
        max_depth: Some(3),
        ..forest::Params::default()
    };
    let mut trees = Vec::with_capacity(100);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut scratch = forest::Scratch::default();
    for _ in 0..100 {
        let r: Vec<f64> = y.iter().zip(&f).map(|(a, b)| a - b).collect();
        let t = Tree::fit(data, &r, &ones, &p, &mut rng, &mut scratch);
        for (fi, s) in f.iter_mut().zip(t.predict_train(data)) {
            *fi += 0.1 * s;
        }
        trees.push(t);
    }
    Boosted {
        init,
        rate: 0.1,
        trees,
    }
}

impl Predict for Boosted {
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>> {
        vec![
            x.chunks(d.max(1))
                .map(|r| {
                    self.init + self.rate * self.trees.iter().map(|t| t.predict_one(r)).sum::<f64>()
                })
                .collect(),
        ]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        if !(self.init.is_finite() && self.rate.is_finite()) {
            return Err(MlError::Corrupt(format!(
                "boosting from {} at rate {}",
                self.init, self.rate
            )));
        }
        self.trees.iter().try_for_each(|t| t.check(n_features))?;
        Ok(())
    }
}

/// k nearest neighbours ([`super::knn`]): one search for every target (the neighbours are the
/// same).
#[derive(Debug, Clone, Copy)]
pub struct KnnFit {
    pub k: usize,
}

impl Fit for KnnFit {
    type Object = Knn;
    fn fit(&self, data: &TrainSet, _seed: u64) -> Result<Vec<Knn>, MlError> {
        Ok(vec![Knn::fit(data.x, data.d, data.ys, self.k)?])
    }
}

impl Predict for Knn {
    fn predict(&self, x: &[f64], _d: usize) -> Vec<Vec<f64>> {
        Knn::predict(self, x)
    }
    fn outputs(&self) -> usize {
        self.n_targets()
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Knn::check(self, n_features)
    }
}

/// The multi-layer perceptron ([`super::mlp`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct MlpFit;

impl Fit for MlpFit {
    type Object = Mlp;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Mlp>, MlError> {
        Ok(Mlp::fit_many(data.x, data.d, data.ys, seed))
    }
}

impl Predict for Mlp {
    fn predict(&self, x: &[f64], _d: usize) -> Vec<Vec<f64>> {
        vec![Mlp::predict(self, x)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Mlp::check(self, n_features)
    }
}

/// Linear least squares with an L2 penalty (smartcore's ridge).
#[derive(Debug, Clone, Copy, Default)]
pub struct RidgeFit;

/// Linear least squares with an L1 penalty (smartcore's lasso).
#[derive(Debug, Clone, Copy, Default)]
pub struct LassoFit;

impl Fit for RidgeFit {
    type Object = Linear;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Linear>, MlError> {
        per_target(data, seed, |y, _| Linear::ridge(data.x, data.d, y))
    }
}

impl Fit for LassoFit {
    type Object = Linear;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Linear>, MlError> {
        per_target(data, seed, |y, _| Linear::lasso(data.x, data.d, y))
    }
}

impl Predict for Linear {
    fn predict(&self, x: &[f64], _d: usize) -> Vec<Vec<f64>> {
        vec![Linear::predict(self, x)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Linear::check(self, n_features)
    }
}

/// One regression tree grown until pure (smartcore's).
#[derive(Debug, Clone, Copy, Default)]
pub struct TreeFit;

impl Fit for TreeFit {
    type Object = Branches;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Branches>, MlError> {
        per_target(data, seed, |y, s| Branches::fit(data.x, data.d, y, s))
    }
}

impl Predict for Branches {
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>> {
        vec![Branches::predict(self, x, d)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Branches::check(self, n_features)
    }
}

/// ε-SVR with an RBF kernel (smartcore's).
#[derive(Debug, Clone, Copy, Default)]
pub struct SvrFit;

impl Fit for SvrFit {
    type Object = Kernel;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<Kernel>, MlError> {
        per_target(data, seed, |y, _| Kernel::fit(data.x, data.d, y))
    }
}

impl Predict for Kernel {
    fn predict(&self, x: &[f64], _d: usize) -> Vec<Vec<f64>> {
        vec![Kernel::predict(self, x)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        Kernel::check(self, n_features)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mean_is_filed_as_its_bare_number() {
        assert_eq!(
            postcard::to_allocvec(&Mean(1.25)).unwrap(),
            postcard::to_allocvec(&1.25f64).unwrap()
        );
    }

    /// Every kind through the one interface: fitted on the same rows, the outputs it says it
    /// has, each target's predictions finite and its check passing.
    #[test]
    fn every_regressor_fits_and_predicts_through_the_one_interface() {
        let x: Vec<f64> = (0..60)
            .map(|i| f64::from(i % 7) + 0.1 * f64::from(i))
            .collect();
        let d = 2;
        let ys = vec![
            x.chunks(d).map(|r| r[0] + 2.0 * r[1]).collect::<Vec<_>>(),
            x.chunks(d).map(|r| r[0] - r[1]).collect::<Vec<_>>(),
        ];
        let data = TrainSet::new(&x, d, &ys);
        fn run<F: Fit>(f: F, data: &TrainSet) -> usize {
            let fitted = f.fit(data, 3).unwrap();
            let mut outputs = 0;
            for m in &fitted {
                m.check(data.d).unwrap();
                let cols = m.predict(data.x, data.d);
                assert_eq!(cols.len(), m.outputs());
                for c in cols {
                    assert_eq!(c.len(), data.x.len() / data.d);
                    assert!(c.iter().all(|v| v.is_finite()));
                }
                outputs += m.outputs();
            }
            outputs
        }
        let kinds = [
            run(MeanFit, &data),
            run(RfFit::default(), &data),
            run(GbFit, &data),
            run(KnnFit { k: 3 }, &data),
            run(MlpFit, &data),
            run(RidgeFit, &data),
            run(LassoFit, &data),
            run(TreeFit, &data),
            run(SvrFit, &data),
        ];
        assert_eq!(kinds, [2; 9], "every kind predicts both targets");
    }
}

/// One ridge regression per marker id, on the camera's pose in its frame
/// ([`super::marker_ridge`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct MarkerRidgeFit;

impl Fit for MarkerRidgeFit {
    type Object = MarkerRidge;
    fn fit(&self, data: &TrainSet, seed: u64) -> Result<Vec<MarkerRidge>, MlError> {
        per_target(data, seed, |y, _| MarkerRidge::fit(data.x, data.d, y))
    }
}

impl Predict for MarkerRidge {
    fn predict(&self, x: &[f64], d: usize) -> Vec<Vec<f64>> {
        vec![MarkerRidge::predict(self, x, d)]
    }
    fn check(&self, n_features: usize) -> Result<(), MlError> {
        MarkerRidge::check(self, n_features)
    }
}
