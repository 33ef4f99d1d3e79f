//! `marker-ridge`: one ridge regression per marker id, on the camera's pose in that marker's
//! frame instead of the raw (rvec, tvec). ML approach 2's rows (id, rvec, tvec) in, the same
//! targets out; only the features a target is fitted on differ.
//!
//! Why these features: with `R`, `t` the marker's pose in the camera (OpenCV's rvec → `R`),
//! the camera stands at `c = −Rᵀt` in the marker's frame, turned by `Rᵀ`. The robot's position
//! in the world is then `p_wm + R_wm (c + Rᵀ p_cr)` and its heading vector `R_wm Rᵀ R_cr x̂`,
//! with the marker's world pose (`p_wm`, `R_wm`) and the camera's mount (`p_cr`, `R_cr`) fixed
//! for one marker id: every target (x, y, sin θ, cos θ) is *linear* in the 12 numbers (c, Rᵀ).
//! So a linear model per marker can be exact where k-nearest neighbours on the raw features
//! average a grid's worth of poses (10 cm × 5.7° for the default dataset): what it learns is
//! each marker's world pose and the mount, from data, without the marker map.
//!
//! How it is fitted: the views of one marker are anything but equally good — a pose from a
//! square's corners degrades with the square of the distance, and a few far views are IPPE's
//! other solution or worse, metres off — and an ordinary least-squares fit is ruled by them
//! (measured on a held-out route: 4.9 mm median error within 0.3 m of the marker unweighted,
//! 1.3 mm weighted and robust; docs/results/README.md). So the fit is weighted,
//! each view by `1 / (σ₀ + σ₁ d²)²` for its distance `d` (the prior form, [`SIGMA0`],
//! [`SIGMA1`]), and robust: iteratively reweighted least squares with Tukey's bisquare on the
//! residuals scaled by their median absolute deviation ([`IRLS_STEPS`] steps), the textbook
//! M-estimator. On a robot on the floor the 12 numbers span fewer dimensions (the heading turns
//! `Rᵀ` about one axis), so a small ridge penalty ([`ALPHA`], on standardised features) keeps
//! the normal equations solvable and leaves the directions the data does not span at zero.
//! The solves are nalgebra's Cholesky (13 × 13 a target and marker). Why not smartcore's
//! ridge (the first version): it takes no weights.
//!
//! A marker id the training rows never saw has no model: its rows predict NaN, which the
//! localizers drop ([`crate::localization`]); a KNN model would answer with another marker's
//! poses instead.

use glam::DVec3;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::MlError;
use super::features::APPROACH2_LEN;
use crate::math::matrix_from_rodrigues;

/// The features of one marker view: the camera's position in the marker's frame, then `Rᵀ`'s
/// entries.
pub const MARKER_FEATURES: usize = 12;

/// The ridge penalty on standardised features, relative to the rows' total weight.
pub const ALPHA: f64 = 1e-6;
/// The prior noise of a view at distance `d`: `SIGMA0 + SIGMA1 d²` (m); only its shape matters
/// to the weights.
pub const SIGMA0: f64 = 0.002;
pub const SIGMA1: f64 = 0.02;
/// Reweighting steps after the first weighted fit.
pub const IRLS_STEPS: usize = 4;
/// Tukey's bisquare constant (95 % efficiency under normal noise).
pub const TUKEY_C: f64 = 4.685;

/// The camera's pose in the marker's frame from approach 2's row `(id, rvec, tvec)`: `−Rᵀt`,
/// then `Rᵀ` (glam is column-major: `Rᵀ`'s row `i` is `R`'s column `i`).
pub fn camera_in_marker(row: &[f64]) -> [f64; MARKER_FEATURES] {
    let r = matrix_from_rodrigues(DVec3::new(row[1], row[2], row[3]));
    let c = -(r.transpose() * DVec3::new(row[4], row[5], row[6]));
    let (a, b, d) = (r.x_axis, r.y_axis, r.z_axis);
    [c.x, c.y, c.z, a.x, a.y, a.z, b.x, b.y, b.z, d.x, d.y, d.z]
}

/// The camera-to-marker distance of approach 2's row (m).
pub fn distance(row: &[f64]) -> f64 {
    DVec3::new(row[4], row[5], row[6]).length()
}

/// One marker's linear model: the features standardised, then an intercept and a coefficient
/// each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Affine {
    mean: Vec<f64>,
    scale: Vec<f64>,
    coef: Vec<f64>,
}

impl Affine {
    fn eval(&self, f: &[f64; MARKER_FEATURES]) -> f64 {
        self.coef[0]
            + (0..MARKER_FEATURES)
                .map(|j| self.coef[j + 1] * (f[j] - self.mean[j]) / self.scale[j])
                .sum::<f64>()
    }

    /// Weighted ridge on the rows `f` (features), `y`, weights `w`.
    fn solve(
        mean: &[f64],
        scale: &[f64],
        f: &[[f64; MARKER_FEATURES]],
        y: &[f64],
        w: &[f64],
    ) -> Option<Self> {
        const P: usize = MARKER_FEATURES + 1;
        let mut ata = DMatrix::<f64>::zeros(P, P);
        let mut aty = DVector::<f64>::zeros(P);
        let mut row = [0.0; P];
        let mut total = 0.0;
        for ((fi, &yi), &wi) in f.iter().zip(y).zip(w) {
            if wi <= 0.0 {
                continue;
            }
            row[0] = 1.0;
            for j in 0..MARKER_FEATURES {
                row[j + 1] = (fi[j] - mean[j]) / scale[j];
            }
            for a in 0..P {
                aty[a] += wi * row[a] * yi;
                for b in 0..=a {
                    ata[(a, b)] += wi * row[a] * row[b];
                }
            }
            total += wi;
        }
        if total <= 0.0 {
            return None;
        }
        for a in 0..P {
            for b in 0..a {
                ata[(b, a)] = ata[(a, b)];
            }
            if a > 0 {
                ata[(a, a)] += ALPHA * total;
            }
        }
        let coef = ata.cholesky()?.solve(&aty);
        let m = Self {
            mean: mean.to_vec(),
            scale: scale.to_vec(),
            coef: coef.iter().copied().collect(),
        };
        m.coef.iter().all(|c| c.is_finite()).then_some(m)
    }

    /// The robust weighted fit of one marker's rows ([module doc](self)).
    fn fit(f: &[[f64; MARKER_FEATURES]], d: &[f64], y: &[f64]) -> Option<Self> {
        let n = f.len() as f64;
        let (mut mean, mut scale) = (vec![0.0; MARKER_FEATURES], vec![1.0; MARKER_FEATURES]);
        for j in 0..MARKER_FEATURES {
            mean[j] = f.iter().map(|r| r[j]).sum::<f64>() / n;
            let var = f.iter().map(|r| (r[j] - mean[j]).powi(2)).sum::<f64>() / n;
            if var.sqrt() > 1e-12 {
                scale[j] = var.sqrt();
            }
        }
        let prior: Vec<f64> = d
            .iter()
            .map(|&d| (SIGMA0 + SIGMA1 * d * d).powi(-2))
            .collect();
        let mut fit = Self::solve(&mean, &scale, f, y, &prior)?;
        for _ in 0..IRLS_STEPS {
            // Residuals in units of each view's prior noise, their robust scale.
            let u: Vec<f64> = f
                .iter()
                .zip(y)
                .zip(&prior)
                .map(|((fi, &yi), &p)| (yi - fit.eval(fi)) * p.sqrt())
                .collect();
            let mut abs: Vec<f64> = u.iter().map(|v| v.abs()).collect();
            abs.sort_by(f64::total_cmp);
            let mad = 1.4826 * abs[abs.len() / 2];
            if mad.is_nan() || mad <= 1e-12 {
                break;
            }
            let w: Vec<f64> = u
                .iter()
                .zip(&prior)
                .map(|(&ui, &p)| {
                    let r = ui / (TUKEY_C * mad);
                    if r.abs() < 1.0 {
                        p * (1.0 - r * r).powi(2)
                    } else {
                        0.0
                    }
                })
                .collect();
            match Self::solve(&mean, &scale, f, y, &w) {
                Some(next) => fit = next,
                None => break,
            }
        }
        Some(fit)
    }

    fn check(&self) -> Result<(), MlError> {
        let sizes = (self.mean.len(), self.scale.len(), self.coef.len());
        if sizes != (MARKER_FEATURES, MARKER_FEATURES, MARKER_FEATURES + 1) {
            return Err(MlError::Corrupt(format!(
                "a marker-ridge fit of {sizes:?} means, scales and coefficients"
            )));
        }
        let finite = self.mean.iter().chain(&self.coef).all(|v| v.is_finite())
            && self.scale.iter().all(|s| s.is_finite() && *s > 0.0);
        if finite {
            Ok(())
        } else {
            Err(MlError::Corrupt(
                "a marker-ridge fit with a zero, negative or non-finite value".into(),
            ))
        }
    }
}

/// One target's models, a linear model for each marker id seen in training (ids ascending).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerRidge {
    ids: Vec<u32>,
    fits: Vec<Affine>,
}

/// Fewest rows a marker needs for its own model; markers seen less are left without one.
pub const MIN_ROWS: usize = 2 * MARKER_FEATURES;

/// The marker id of approach 2's row, if it is one (a whole, non-negative number).
fn id_of(row: &[f64]) -> Option<u32> {
    let v = row[0];
    (v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0).then_some(v as u32)
}

impl MarkerRidge {
    /// Fits one target `y` on approach 2's rows `x` (`d` = 7 features).
    pub fn fit(x: &[f64], d: usize, y: &[f64]) -> Result<Self, MlError> {
        if d != APPROACH2_LEN {
            return Err(MlError::Shape(format!(
                "marker-ridge takes ML approach 2's rows (id, rvec, tvec: {APPROACH2_LEN} \
                 features), not {d}"
            )));
        }
        let mut by_id: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
        for (i, row) in x.chunks_exact(d).enumerate() {
            let id = id_of(row).ok_or_else(|| {
                MlError::Shape(format!("row {i}: marker id {} is not one", row[0]))
            })?;
            by_id.entry(id).or_default().push(i);
        }
        let mut ids = Vec::new();
        let mut fits = Vec::new();
        for (id, rows) in by_id {
            if rows.len() < MIN_ROWS {
                continue;
            }
            let row = |i: usize| &x[i * d..(i + 1) * d];
            let feats: Vec<[f64; MARKER_FEATURES]> =
                rows.iter().map(|&i| camera_in_marker(row(i))).collect();
            let dist: Vec<f64> = rows.iter().map(|&i| distance(row(i))).collect();
            let ys: Vec<f64> = rows.iter().map(|&i| y[i]).collect();
            if let Some(fit) = Affine::fit(&feats, &dist, &ys) {
                ids.push(id);
                fits.push(fit);
            }
        }
        if ids.is_empty() {
            return Err(MlError::Shape(format!(
                "no marker has the {MIN_ROWS} rows marker-ridge needs for its model"
            )));
        }
        Ok(Self { ids, fits })
    }

    /// Predictions for approach 2's rows: NaN for a marker without a model.
    pub fn predict(&self, x: &[f64], d: usize) -> Vec<f64> {
        x.chunks_exact(d.max(1))
            .map(|row| {
                let fit = id_of(row).and_then(|id| self.ids.binary_search(&id).ok());
                match fit {
                    Some(k) if d == APPROACH2_LEN => self.fits[k].eval(&camera_in_marker(row)),
                    _ => f64::NAN,
                }
            })
            .collect()
    }

    /// The marker ids it has a model for.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        if n_features != APPROACH2_LEN {
            return Err(MlError::Corrupt(format!(
                "a marker-ridge model for rows of {n_features} features (it takes {APPROACH2_LEN})"
            )));
        }
        if self.ids.len() != self.fits.len() || self.ids.is_empty() {
            return Err(MlError::Corrupt(format!(
                "a marker-ridge model of {} ids and {} fits",
                self.ids.len(),
                self.fits.len()
            )));
        }
        if !self.ids.windows(2).all(|w| w[0] < w[1]) {
            return Err(MlError::Corrupt(
                "a marker-ridge model's ids are not ascending".into(),
            ));
        }
        self.fits.iter().try_for_each(Affine::check)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::det;
    use crate::math::det::DetMath;
    use glam::DMat3;

    /// A robot on the floor at (x, y, θ) seeing a marker at `p_wm`, `r_wm` through a camera
    /// mounted at `p_rc`, `r_rc`: approach 2's row.
    fn view(id: u32, pose: (f64, f64, f64), marker: Pose3, mount: Pose3) -> Vec<f64> {
        let (x, y, th) = pose;
        let r_wr = det::rot_z(th);
        let p_wr = DVec3::new(x, y, 0.0);
        let r_wc = r_wr * mount.1;
        let p_wc = p_wr + r_wr * mount.0;
        // Marker in camera: R = R_wcᵀ R_wm, t = R_wcᵀ (p_wm − p_wc).
        let r = r_wc.transpose() * marker.1;
        let t = r_wc.transpose() * (marker.0 - p_wc);
        let rv = crate::math::rodrigues_from_matrix(&r);
        vec![f64::from(id), rv.x, rv.y, rv.z, t.x, t.y, t.z]
    }

    /// A position and a rotation.
    type Pose3 = (DVec3, DMat3);

    /// A camera looking forward along the robot's x, 0.2 m up (camera z forward, y down), and
    /// two wall markers: 7 facing −x at x = 1.5, 9 facing +y at y = −0.8.
    fn scene() -> (Pose3, [(u32, Pose3); 2]) {
        let mount = (
            DVec3::new(0.05, 0.0, 0.2),
            DMat3::from_cols(
                DVec3::new(0.0, -1.0, 0.0),
                DVec3::new(0.0, 0.0, -1.0),
                DVec3::X,
            ),
        );
        // Marker z out of the wall (towards the robot), y up.
        let facing = |z: DVec3| DMat3::from_cols(DVec3::Z.cross(z), DVec3::Z, z);
        let markers = [
            (7u32, (DVec3::new(1.5, 0.1, 0.1), facing(-DVec3::X))),
            (9u32, (DVec3::new(0.2, -0.8, 0.1), facing(DVec3::Y))),
        ];
        (mount, markers)
    }

    /// Views of each marker from a grid of poses facing it: the rows, and the targets x and
    /// sin θ.
    fn grid(mount: (DVec3, DMat3), markers: &[(u32, (DVec3, DMat3))]) -> (Vec<f64>, [Vec<f64>; 2]) {
        let mut x = Vec::new();
        let mut ys: [Vec<f64>; 2] = Default::default();
        for &(id, m) in markers {
            let th = if id == 7 {
                0.0
            } else {
                -std::f64::consts::FRAC_PI_2
            };
            for i in 0..8 {
                for j in 0..8 {
                    for k in -3..=3 {
                        let pose = (
                            0.1 * f64::from(i),
                            -0.3 + 0.1 * f64::from(j),
                            th + 0.1 * f64::from(k),
                        );
                        x.extend(view(id, pose, m, mount));
                        ys[0].push(pose.0);
                        ys[1].push(pose.2.det_sin());
                    }
                }
            }
        }
        (x, ys)
    }

    /// Noise-free views of two markers from a grid of poses: the per-marker fit is exact where
    /// it was trained and between (to 0.1 mm, and 10⁻⁴ in sin θ, at a pose off the grid); an
    /// id it never saw gives NaN; approach 1's rows are refused.
    #[test]
    fn it_is_exact_on_noise_free_views_and_nan_for_an_unseen_marker() {
        let (mount, markers) = scene();
        let (x, ys) = grid(mount, &markers);
        let fx = MarkerRidge::fit(&x, 7, &ys[0]).unwrap();
        let fs = MarkerRidge::fit(&x, 7, &ys[1]).unwrap();
        assert_eq!(fx.ids(), &[7, 9]);
        fx.check(7).unwrap();
        for &(id, m) in &markers {
            let th = if id == 7 { 0.03 } else { -1.5 };
            let pose = (0.37, -0.12, th);
            let row = view(id, pose, m, mount);
            let px = fx.predict(&row, 7)[0];
            let ps = fs.predict(&row, 7)[0];
            assert!((px - pose.0).abs() < 1e-4, "{id}: x {px} vs {}", pose.0);
            assert!(
                (ps - th.det_sin()).abs() < 1e-4,
                "{id}: sin {ps} vs {}",
                th.det_sin()
            );
        }
        let mut unseen = view(7, (0.3, 0.0, 0.0), markers[0].1, mount);
        unseen[0] = 11.0;
        assert!(fx.predict(&unseen, 7)[0].is_nan());
        assert!(MarkerRidge::fit(&x[..14], 14, &ys[0][..1]).is_err());
    }

    /// One view in ten metres off (as a flipped IPPE solution would put it): the robust fit
    /// sets them aside and stays within a millimetre, where least squares on the same rows
    /// (the first, unweighted fit) is pulled centimetres off.
    #[test]
    fn views_metres_off_do_not_pull_the_fit() {
        let (mount, markers) = scene();
        let (x, mut ys) = grid(mount, &markers[..1]);
        for (i, y) in ys[0].iter_mut().enumerate() {
            if i % 10 == 3 {
                *y += if i % 20 == 3 { 1.5 } else { -0.8 };
            }
        }
        let robust = MarkerRidge::fit(&x, 7, &ys[0]).unwrap();
        let feats: Vec<[f64; MARKER_FEATURES]> = x.chunks(7).map(camera_in_marker).collect();
        let d: Vec<f64> = x.chunks(7).map(distance).collect();
        let mean: Vec<f64> = (0..MARKER_FEATURES)
            .map(|j| feats.iter().map(|f| f[j]).sum::<f64>() / feats.len() as f64)
            .collect();
        let scale = vec![1.0; MARKER_FEATURES];
        let plain = Affine::solve(&mean, &scale, &feats, &ys[0], &vec![1.0; d.len()]).unwrap();
        let pose = (0.37, -0.12, 0.03);
        let row = view(7, pose, markers[0].1, mount);
        let r = robust.predict(&row, 7)[0];
        let p = plain.eval(&camera_in_marker(&row));
        assert!((r - pose.0).abs() < 1e-3, "robust: {r} vs {}", pose.0);
        assert!(
            (p - pose.0).abs() > 1e-2,
            "least squares: {p} vs {}",
            pose.0
        );
    }
}
