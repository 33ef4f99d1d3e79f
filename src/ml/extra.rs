//! Regressors beyond the paper's five, fitted by smartcore and kept as plain data: ridge and
//! lasso linear regression, a single decision tree (CART), ε-SVR with an RBF kernel
//! (`rafsim train --model ridge|lasso|tree|svr`; `rafsim paper`'s "beyond the paper's models"
//! table).
//!
//! smartcore does the fitting: that is the library's job, and these models are here to compare,
//! not to be fast. What a fit leaves is copied out of smartcore's model into our own types
//! (coefficients through its accessors; a tree's nodes and an SVR's support vectors through its
//! `serde` form, which is all it exposes of them), because a model file must be checked whole
//! before use ([`super::model`]: every index and size in range) and smartcore's models, once
//! deserialized, would be walked unchecked. Prediction is ours, over those copies; the tests
//! check it equals smartcore's own `predict` on the same rows.
//!
//! The linear models and the SVR see standardised features (each column's mean and standard
//! deviation on the training rows; a constant column, such as a marker never seen, is only
//! centred) and a standardised target, so that one regularisation strength serves x in metres
//! and θ in degrees alike: ridge α = 1 (scikit-learn's default), lasso α = 0.01 (scikit-learn's
//! α = 1 would zero every coefficient of a standardised target), SVR C = 1, ε = 0.1 with
//! γ = 1 / (features · variance of the standardised rows), scikit-learn's `gamma = "scale"`. The
//! tree sees the raw features, grown until pure, as scikit-learn's `DecisionTreeRegressor`.
//!
//! SVR's training is quadratic in the rows (smartcore's SMO and its kernel cache), so it refuses
//! more than [`SVR_MAX_ROWS`] rows: train it on a subset. It also refuses fewer rows than
//! features: smartcore 0.7's SMO copies each row with the row count as its length, so it would
//! fit on rows cut short (found by the width check below, which stays).

use crate::math::det::DetMath;
use serde::{Deserialize, Serialize};
use smartcore::linalg::basic::matrix::DenseMatrix;

use super::MlError;

/// The most rows [`Kernel::fit`] accepts.
pub const SVR_MAX_ROWS: usize = 4000;

/// Column means and scales of the training rows, and the target's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standard {
    mean: Vec<f64>,
    scale: Vec<f64>,
    y_mean: f64,
    y_scale: f64,
}

/// Mean and standard deviation (1 where there is no spread).
fn moments(v: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = v.clone().count().max(1) as f64;
    let mean = v.clone().sum::<f64>() / n;
    let var = v.map(|a| (a - mean).powi(2)).sum::<f64>() / n;
    let sd = var.sqrt();
    (mean, if sd > 1e-12 { sd } else { 1.0 })
}

impl Standard {
    fn fit(x: &[f64], d: usize, y: &[f64]) -> Self {
        let (mean, scale) = (0..d)
            .map(|j| moments(x.iter().skip(j).step_by(d).copied()))
            .unzip();
        let (y_mean, y_scale) = moments(y.iter().copied());
        Self {
            mean,
            scale,
            y_mean,
            y_scale,
        }
    }

    /// The rows, standardised.
    fn rows(&self, x: &[f64]) -> Vec<f64> {
        let d = self.mean.len();
        x.iter()
            .enumerate()
            .map(|(i, v)| (v - self.mean[i % d]) / self.scale[i % d])
            .collect()
    }

    fn target(&self, y: &[f64]) -> Vec<f64> {
        y.iter().map(|v| (v - self.y_mean) / self.y_scale).collect()
    }

    fn untarget(&self, z: f64) -> f64 {
        self.y_mean + self.y_scale * z
    }

    fn check(&self, n_features: usize) -> Result<(), MlError> {
        if self.mean.len() != n_features || self.scale.len() != n_features {
            return Err(MlError::Corrupt(format!(
                "standardisation of {} features for a model of {n_features}",
                self.mean.len()
            )));
        }
        let finite = self.mean.iter().chain(&self.scale).all(|v| v.is_finite())
            && self.scale.iter().all(|&s| s > 0.0)
            && self.y_mean.is_finite()
            && self.y_scale.is_finite()
            && self.y_scale > 0.0;
        if finite {
            Ok(())
        } else {
            Err(MlError::Corrupt(
                "a standardisation with a zero, negative or non-finite value".into(),
            ))
        }
    }
}

fn matrix(x: &[f64], d: usize) -> Result<DenseMatrix<f64>, MlError> {
    DenseMatrix::new(x.len() / d.max(1), d, x.to_vec(), false)
        .map_err(|e| MlError::Smartcore(format!("smartcore: {e}")))
}

fn failed(what: &str, e: impl std::fmt::Display) -> MlError {
    MlError::Smartcore(format!("smartcore's {what}: {e}"))
}

/// A linear model on standardised features: ridge or lasso.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Linear {
    standard: Standard,
    coef: Vec<f64>,
    intercept: f64,
}

/// Ridge α on standardised rows and target.
pub const RIDGE_ALPHA: f64 = 1.0;
/// Lasso α on standardised rows and target.
pub const LASSO_ALPHA: f64 = 0.01;

impl Linear {
    /// smartcore's `RidgeRegression` (Cholesky), α = [`RIDGE_ALPHA`].
    pub fn ridge(x: &[f64], d: usize, y: &[f64]) -> Result<Self, MlError> {
        use smartcore::linear::ridge_regression::{RidgeRegression, RidgeRegressionParameters};
        let standard = Standard::fit(x, d, y);
        let m = matrix(&standard.rows(x), d)?;
        let params = RidgeRegressionParameters::default()
            .with_alpha(RIDGE_ALPHA)
            .with_normalize(false);
        let fit: RidgeRegression<f64, f64, DenseMatrix<f64>, Vec<f64>> =
            RidgeRegression::fit(&m, &standard.target(y), params)
                .map_err(|e| failed("ridge regression", e))?;
        Self::from_parts(standard, fit.coefficients(), *fit.intercept(), d)
    }

    /// smartcore's `Lasso` (coordinate descent), α = [`LASSO_ALPHA`].
    pub fn lasso(x: &[f64], d: usize, y: &[f64]) -> Result<Self, MlError> {
        use smartcore::linear::lasso::{Lasso, LassoParameters};
        let standard = Standard::fit(x, d, y);
        let m = matrix(&standard.rows(x), d)?;
        let params = LassoParameters::default()
            .with_alpha(LASSO_ALPHA)
            .with_normalize(false);
        let fit: Lasso<f64, f64, DenseMatrix<f64>, Vec<f64>> =
            Lasso::fit(&m, &standard.target(y), params).map_err(|e| failed("lasso", e))?;
        Self::from_parts(standard, fit.coefficients(), *fit.intercept(), d)
    }

    fn from_parts(
        standard: Standard,
        coef: &DenseMatrix<f64>,
        intercept: f64,
        d: usize,
    ) -> Result<Self, MlError> {
        use smartcore::linalg::basic::arrays::Array;
        let coef: Vec<f64> = (0..d).map(|j| *coef.get((j, 0))).collect();
        let m = Self {
            standard,
            coef,
            intercept,
        };
        m.check(d)?;
        Ok(m)
    }

    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        let d = self.coef.len().max(1);
        self.standard
            .rows(x)
            .chunks(d)
            .map(|r| {
                let z = self.intercept + r.iter().zip(&self.coef).map(|(a, w)| a * w).sum::<f64>();
                self.standard.untarget(z)
            })
            .collect()
    }

    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        self.standard.check(n_features)?;
        if self.coef.len() != n_features {
            return Err(MlError::Corrupt(format!(
                "{} coefficients for {n_features} features",
                self.coef.len()
            )));
        }
        if !(self.intercept.is_finite() && self.coef.iter().all(|c| c.is_finite())) {
            return Err(MlError::Corrupt(
                "a linear model with non-finite coefficients (the fit did not converge)".into(),
            ));
        }
        Ok(())
    }
}

/// One node of a [`Branches`] tree.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum Branch {
    Leaf(f64),
    /// `x[feature] <= threshold` goes to `yes`, otherwise (also a NaN threshold) to `no`.
    Split {
        feature: u32,
        threshold: f64,
        yes: u32,
        no: u32,
    },
}

/// A regression tree fitted by smartcore's `DecisionTreeRegressor`, its nodes in breadth-first
/// order (children after their parent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Branches {
    nodes: Vec<Branch>,
}

/// What smartcore's serde form of a fitted tree holds that we read.
#[derive(Deserialize)]
struct ScTree {
    tree_regressor: Option<ScBase>,
}

#[derive(Deserialize)]
struct ScBase {
    nodes: Vec<ScNode>,
}

#[derive(Deserialize)]
struct ScNode {
    output: f64,
    split_feature: usize,
    split_value: Option<f64>,
    true_child: Option<usize>,
    false_child: Option<usize>,
}

impl Branches {
    /// Grown until pure (smartcore's defaults: no depth limit, leaves of one row), every
    /// feature a candidate at every split, ties broken by `seed`.
    pub fn fit(x: &[f64], d: usize, y: &[f64], seed: u64) -> Result<Self, MlError> {
        use smartcore::tree::decision_tree_regressor::{
            DecisionTreeRegressor, DecisionTreeRegressorParameters,
        };
        let m = matrix(x, d)?;
        let params = DecisionTreeRegressorParameters {
            seed: Some(seed),
            ..Default::default()
        };
        let fit: DecisionTreeRegressor<f64, f64, DenseMatrix<f64>, Vec<f64>> =
            DecisionTreeRegressor::fit(&m, &y.to_vec(), params)
                .map_err(|e| failed("decision tree", e))?;
        let json = serde_json::to_value(&fit).map_err(|e| failed("decision tree's form", e))?;
        let tree: ScTree =
            serde_json::from_value(json).map_err(|e| failed("decision tree's form", e))?;
        let nodes = tree
            .tree_regressor
            .ok_or_else(|| MlError::Smartcore("smartcore's decision tree: not fitted".into()))?
            .nodes;
        let b = Self::from_smartcore(&nodes)?;
        b.check(d)?;
        Ok(b)
    }

    /// smartcore's nodes (any order, children by index) laid out breadth-first from the root.
    fn from_smartcore(nodes: &[ScNode]) -> Result<Self, MlError> {
        let mut order = vec![0usize];
        let mut out = Vec::with_capacity(nodes.len());
        let mut k = 0;
        while k < order.len() {
            if order.len() > nodes.len() {
                return Err(MlError::Smartcore(
                    "smartcore's decision tree: a node is reached twice".into(),
                ));
            }
            let n = nodes.get(order[k]).ok_or_else(|| {
                MlError::Smartcore("smartcore's decision tree: a child out of range".into())
            })?;
            out.push(match (n.true_child, n.false_child) {
                (Some(yes), Some(no)) => {
                    let at = order.len() as u32;
                    order.extend([yes, no]);
                    Branch::Split {
                        feature: n.split_feature as u32,
                        threshold: n.split_value.unwrap_or(f64::NAN),
                        yes: at,
                        no: at + 1,
                    }
                }
                _ => Branch::Leaf(n.output),
            });
            k += 1;
        }
        Ok(Self { nodes: out })
    }

    pub fn predict_one(&self, x: &[f64]) -> f64 {
        let mut k = 0usize;
        loop {
            match self.nodes[k] {
                Branch::Leaf(v) => return v,
                Branch::Split {
                    feature,
                    threshold,
                    yes,
                    no,
                } => {
                    k = if x[feature as usize] <= threshold {
                        yes
                    } else {
                        no
                    } as usize
                }
            }
        }
    }

    pub fn predict(&self, x: &[f64], d: usize) -> Vec<f64> {
        x.chunks(d.max(1)).map(|r| self.predict_one(r)).collect()
    }

    /// At least one node, features in range, every child after its parent and in range (so
    /// every walk ends at a leaf), finite leaves.
    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        if self.nodes.is_empty() {
            return Err(MlError::Corrupt("a tree without nodes".into()));
        }
        for (k, n) in self.nodes.iter().enumerate() {
            match *n {
                Branch::Leaf(v) if !v.is_finite() => {
                    return Err(MlError::Corrupt(format!("tree node {k}: a leaf of {v}")));
                }
                Branch::Leaf(_) => {}
                Branch::Split {
                    feature, yes, no, ..
                } => {
                    if feature as usize >= n_features {
                        return Err(MlError::Corrupt(format!(
                            "tree node {k} splits on feature {feature} of {n_features}"
                        )));
                    }
                    for c in [yes, no] {
                        if c as usize <= k || c as usize >= self.nodes.len() {
                            return Err(MlError::Corrupt(format!(
                                "tree node {k} has child {c} (of {} nodes; children must follow their parent)",
                                self.nodes.len()
                            )));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
}

/// ε-SVR with an RBF kernel, fitted by smartcore on standardised rows and target:
/// `f(x) = b + Σ wᵢ exp(-γ ‖x - sᵢ‖²)` over the support vectors `sᵢ`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Kernel {
    standard: Standard,
    gamma: f64,
    /// The support vectors, standardised, row after row.
    support: Vec<f64>,
    weight: Vec<f64>,
    bias: f64,
}

/// What smartcore's serde form of a fitted SVR holds that we read.
#[derive(Deserialize)]
struct ScSvr {
    instances: Option<Vec<Vec<f64>>>,
    w: Option<Vec<f64>>,
    b: f64,
}

impl Kernel {
    pub fn fit(x: &[f64], d: usize, y: &[f64]) -> Result<Self, MlError> {
        use smartcore::svm::Kernels;
        use smartcore::svm::svr::{SVR, SVRParameters};
        let n = y.len();
        if n > SVR_MAX_ROWS {
            return Err(MlError::Shape(format!(
                "SVR trains in time quadratic in the rows and takes at most {SVR_MAX_ROWS}; \
                 these are {n}: train it on a smaller dataset"
            )));
        }
        // smartcore 0.7's SMO copies each training row with the row count as its length
        // (`Vec::from_iterator(row, n)`), cutting rows wider than there are rows.
        if n <= d {
            return Err(MlError::Shape(format!(
                "smartcore's SVR needs more rows than features ({n} rows of {d}): it cuts each \
                 row to the row count"
            )));
        }
        let standard = Standard::fit(x, d, y);
        let z = standard.rows(x);
        let (_, sd) = moments(z.iter().copied());
        // scikit-learn's gamma = "scale": 1 / (features · variance of X).
        let gamma = 1.0 / (d as f64 * sd * sd);
        let m = matrix(&z, d)?;
        let t = standard.target(y);
        let params = SVRParameters::default().with_kernel(Kernels::rbf().with_gamma(gamma));
        let fit: SVR<f64, DenseMatrix<f64>, Vec<f64>> =
            SVR::fit(&m, &t, &params).map_err(|e| failed("SVR", e))?;
        let json = serde_json::to_value(&fit).map_err(|e| failed("SVR's form", e))?;
        let sc: ScSvr = serde_json::from_value(json).map_err(|e| failed("SVR's form", e))?;
        let (instances, w) = sc
            .instances
            .zip(sc.w)
            .ok_or_else(|| MlError::Smartcore("smartcore's SVR: not fitted".into()))?;
        if instances.iter().any(|s| s.len() != d) {
            return Err(MlError::Smartcore(
                "smartcore's SVR: a support vector of another width".into(),
            ));
        }
        let k = Self {
            standard,
            gamma,
            support: instances.concat(),
            weight: w,
            bias: sc.b,
        };
        k.check(d)?;
        Ok(k)
    }

    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        let d = self.standard.mean.len().max(1);
        self.standard
            .rows(x)
            .chunks(d)
            .map(|r| {
                let f = self
                    .support
                    .chunks(d)
                    .zip(&self.weight)
                    .fold(self.bias, |f, (s, w)| {
                        let dist: f64 = s.iter().zip(r).map(|(a, b)| (a - b) * (a - b)).sum();
                        f + w * (-self.gamma * dist).det_exp()
                    });
                self.standard.untarget(f)
            })
            .collect()
    }

    /// How many support vectors the fit kept.
    pub fn supports(&self) -> usize {
        self.weight.len()
    }

    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        self.standard.check(n_features)?;
        if self.support.len() != self.weight.len() * n_features {
            return Err(MlError::Corrupt(format!(
                "{} support-vector values for {} weights of {n_features} features",
                self.support.len(),
                self.weight.len()
            )));
        }
        let finite = self.gamma.is_finite()
            && self.gamma > 0.0
            && self.bias.is_finite()
            && self
                .support
                .iter()
                .chain(&self.weight)
                .all(|v| v.is_finite());
        if finite {
            Ok(())
        } else {
            Err(MlError::Corrupt(
                "an SVR with a non-finite or non-positive value".into(),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use smartcore::linalg::basic::arrays::Array;

    /// 60 rows of 3 features, one of them constant (a marker never seen), and a target that
    /// is nearly linear in them.
    fn data() -> (Vec<f64>, Vec<f64>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..60 {
            let (a, b) = (f64::from(i) * 0.1, (f64::from(i) * 0.7).det_sin());
            x.extend([a, 0.0, b]);
            y.push(2.0 * a - 3.0 * b + 0.1 * (f64::from(i) * 1.3).det_cos());
        }
        (x, y)
    }

    fn close(a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(b) {
            assert!((p - q).abs() <= tol, "{p} vs {q}");
        }
    }

    #[test]
    fn our_tree_walk_gives_smartcores_predictions() {
        use smartcore::tree::decision_tree_regressor::{
            DecisionTreeRegressor, DecisionTreeRegressorParameters,
        };
        let (x, y) = data();
        let ours = Branches::fit(&x, 3, &y, 7).unwrap();
        let m = matrix(&x, 3).unwrap();
        let params = DecisionTreeRegressorParameters {
            seed: Some(7),
            ..Default::default()
        };
        let theirs: DecisionTreeRegressor<f64, f64, DenseMatrix<f64>, Vec<f64>> =
            DecisionTreeRegressor::fit(&m, &y, params).unwrap();
        // New rows between the training ones, so that the thresholds matter.
        let probe: Vec<f64> = x.iter().map(|v| v + 0.033).collect();
        let p = matrix(&probe, 3).unwrap();
        assert_eq!(ours.predict(&probe, 3), theirs.predict(&p).unwrap());
        // Grown until pure: the training rows come back exactly.
        assert_eq!(ours.predict(&x, 3), y);
        assert!(ours.len() > 60, "{} nodes", ours.len());
    }

    #[test]
    fn our_svr_gives_smartcores_predictions() {
        use smartcore::svm::Kernels;
        use smartcore::svm::svr::{SVR, SVRParameters};
        let (x, y) = data();
        let ours = Kernel::fit(&x, 3, &y).unwrap();
        assert!(ours.supports() > 0 && ours.supports() <= 60);
        let standard = Standard::fit(&x, 3, &y);
        let z = standard.rows(&x);
        let m = matrix(&z, 3).unwrap();
        let t = standard.target(&y);
        let params = SVRParameters::default().with_kernel(Kernels::rbf().with_gamma(ours.gamma));
        let theirs: SVR<f64, DenseMatrix<f64>, Vec<f64>> = SVR::fit(&m, &t, &params).unwrap();
        let probe: Vec<f64> = x.iter().map(|v| v + 0.05).collect();
        let zp = standard.rows(&probe);
        let pm = matrix(&zp, 3).unwrap();
        let theirs: Vec<f64> = theirs
            .predict(&pm)
            .unwrap()
            .into_iter()
            .map(|v| standard.untarget(v))
            .collect();
        close(&ours.predict(&probe), &theirs, 1e-9);
        // And it fits: within a few ε-tubes of the truth on its own rows.
        let fit = ours.predict(&x);
        let mae = fit.iter().zip(&y).map(|(a, b)| (a - b).abs()).sum::<f64>() / 60.0;
        assert!(mae < 0.5, "SVR MAE {mae}");
    }

    #[test]
    fn linear_models_find_the_linear_target() {
        let (x, y) = data();
        for (name, m) in [
            ("ridge", Linear::ridge(&x, 3, &y).unwrap()),
            ("lasso", Linear::lasso(&x, 3, &y).unwrap()),
        ] {
            let p = m.predict(&x);
            let mae = p.iter().zip(&y).map(|(a, b)| (a - b).abs()).sum::<f64>() / 60.0;
            assert!(mae < 0.15, "{name} MAE {mae}");
            // The constant column gets no weight.
            assert!(m.coef[1].abs() < 1e-9, "{name}: {:?}", m.coef);
        }
    }

    #[test]
    fn ridge_equals_smartcores_own_ridge_on_the_standardised_rows() {
        use smartcore::linear::ridge_regression::{RidgeRegression, RidgeRegressionParameters};
        let (x, y) = data();
        let ours = Linear::ridge(&x, 3, &y).unwrap();
        let s = Standard::fit(&x, 3, &y);
        let m = matrix(&s.rows(&x), 3).unwrap();
        let theirs: RidgeRegression<f64, f64, DenseMatrix<f64>, Vec<f64>> = RidgeRegression::fit(
            &m,
            &s.target(&y),
            RidgeRegressionParameters::default()
                .with_alpha(RIDGE_ALPHA)
                .with_normalize(false),
        )
        .unwrap();
        let p: Vec<f64> = theirs
            .predict(&m)
            .unwrap()
            .into_iter()
            .map(|v| s.untarget(v))
            .collect();
        close(&ours.predict(&x), &p, 1e-9);
        assert_eq!(theirs.coefficients().shape(), (3, 1));
    }

    #[test]
    fn svr_refuses_more_rows_than_it_can_train_on() {
        let n = SVR_MAX_ROWS + 1;
        let e = Kernel::fit(&vec![0.0; n], 1, &vec![0.0; n]).unwrap_err();
        assert!(e.to_string().contains("at most"), "{e}");
        // smartcore 0.7 would cut each row of 20 features to the 10 rows' count.
        let e = Kernel::fit(&vec![0.5; 200], 20, &[0.0; 10]).unwrap_err();
        assert!(e.to_string().contains("more rows than features"), "{e}");
    }

    #[test]
    fn a_tree_pointing_back_is_refused() {
        let t = Branches {
            nodes: vec![
                Branch::Split {
                    feature: 0,
                    threshold: 0.5,
                    yes: 1,
                    no: 0,
                },
                Branch::Leaf(1.0),
            ],
        };
        assert!(t.check(1).unwrap_err().to_string().contains("node 0"));
        let far = Branches {
            nodes: vec![Branch::Split {
                feature: 3,
                threshold: 0.5,
                yes: 1,
                no: 2,
            }],
        };
        assert!(far.check(2).is_err());
    }
}
