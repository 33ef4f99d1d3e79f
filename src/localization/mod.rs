//! Localizers: each takes the odometry increment of every tick and the markers seen in each new
//! camera frame, and yields a pose estimate. Independent of the ECS: a [`Roster`] (built from
//! [`LocalizerSpec`]s) runs a set of them side by side; the simulation runs its run's roster in
//! `SimSet::Localization`. No localizer is given the true pose: only [`GroundTruth`] reads it, and it is no
//! [`Localizer`].
//!
//! - [`GroundTruth`]: the reference (the true pose);
//! - [`OdometryOnly`]: dead reckoning from the start pose;
//! - [`Ekf`] with [`MarkerMap`] measurements: the analytic approach of the paper's reference [4]
//!   (known marker map + camera extrinsics → a robot pose per marker, Mahalanobis gating, an EKF
//!   predicting with odometry, measurement noise growing with distance and viewing angle);
//! - [`MlPerImage`]: ML approach 1 (one estimate per frame from the 49 × 7 matrix);
//! - [`MlPerMarker`]: ML approach 2 (one estimate per marker, averaged, weighted by the model's
//!   noise by distance where it has one);
//! - [`Ekf`] with [`MlMarkers`] measurements: ML approach 2 fused into the EKF (the paper's stated
//!   next step), each view's noise the model's at its distance.

// Numeric loops over parallel arrays read better indexed.
#![allow(clippy::needless_range_loop)]

pub mod flips;
pub mod id;
pub mod roster;

pub use flips::{Flips, Verdict};
pub use id::{LocalizerId, UnknownLocalizer};
pub use roster::{Estimates, Estimators, LocalizerSpec, NamedEstimate, Roster};

use crate::math::det::DetMath;
use std::sync::Arc;

use glam::{DMat3, DVec2, DVec3};

use crate::camera::CameraConfig;
use crate::level::LoadedLevel;
use crate::math::{Pose2, matrix_from_rodrigues, wrap_angle, yaw_of};
use crate::ml::dataset::theta_deg;
use crate::ml::features::{Layout, MarkerPose, approach2};
use crate::ml::model::Model;

/// A pose estimate with its uncertainty (x, y in m, θ in rad; covariance in the same units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    pub pose: Pose2,
    pub covariance: [[f64; 3]; 3],
    /// Whether markers corrected the estimate in this tick.
    pub fix: bool,
}

/// How far the odometry says the robot moved in one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Distance along the heading (m).
    pub distance: f64,
    /// Turn (rad, CCW).
    pub turn: f64,
}

impl From<(f64, f64)> for Motion {
    fn from((distance, turn): (f64, f64)) -> Self {
        Self { distance, turn }
    }
}

/// What a localizer gets each tick: what the robot senses, never the truth (only
/// [`GroundTruth`], which is no `Localizer`, is given that).
pub struct TickInput<'a> {
    pub odometry: Motion,
    /// Markers seen in a frame taken this tick, if any.
    pub markers: Option<&'a [MarkerPose]>,
}

/// A pose estimator fed each tick's [`TickInput`].
pub trait Localizer: Send + Sync {
    /// Which localizer this is: its estimates' key.
    fn id(&self) -> LocalizerId;
    fn update(&mut self, input: &TickInput);
    fn estimate(&self) -> Option<PoseEstimate>;
    /// Goes on with `model` (an ML localizer; the others have none to change). The window's
    /// jobs panel swaps a newly trained model in this way without stopping the run.
    fn set_model(&mut self, _model: &Arc<Model>) {}
}

fn diag(a: f64, b: f64, c: f64) -> [[f64; 3]; 3] {
    [[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]]
}

fn dead_reckon(p: &mut Pose2, m: Motion) {
    let (ds, dth) = (m.distance, m.turn);
    let mid = p.theta + dth / 2.0;
    p.x += ds * mid.det_cos();
    p.y += ds * mid.det_sin();
    p.theta = wrap_angle(p.theta + dth);
}

/// The reference: the true pose. Not a [`Localizer`], so that no estimator can be given the truth.
#[derive(Debug, Clone, Default)]
pub struct GroundTruth(Option<Pose2>);

impl GroundTruth {
    pub fn new() -> Self {
        Self(None)
    }

    pub fn id(&self) -> LocalizerId {
        LocalizerId::Truth
    }

    pub fn update(&mut self, truth: Pose2) {
        self.0 = Some(truth);
    }

    pub fn estimate(&self) -> Option<PoseEstimate> {
        self.0.map(|pose| PoseEstimate {
            pose,
            covariance: diag(0.0, 0.0, 0.0),
            fix: true,
        })
    }
}

pub struct OdometryOnly(Pose2);

impl OdometryOnly {
    pub fn new(start: Pose2) -> Self {
        Self(start)
    }
}

impl Localizer for OdometryOnly {
    fn id(&self) -> LocalizerId {
        LocalizerId::Odometry
    }
    fn update(&mut self, i: &TickInput) {
        dead_reckon(&mut self.0, i.odometry);
    }
    fn estimate(&self) -> Option<PoseEstimate> {
        Some(PoseEstimate {
            pose: self.0,
            covariance: diag(0.0, 0.0, 0.0),
            fix: false,
        })
    }
}

/// A per-marker robot pose measurement with its noise (σ² of x, y, θ), and the pose its other
/// IPPE solution gives where that one is plausible too ([`Flips`]): a filter takes whichever
/// its prediction is nearer.
#[derive(Debug, Clone, Copy)]
pub struct Measurement {
    pub pose: Pose2,
    pub variance: [f64; 3],
    pub alternative: Option<Pose2>,
}

/// Turns one frame's markers into robot pose measurements.
pub trait Measurer: Send + Sync {
    fn measure(&self, markers: &[MarkerPose]) -> Vec<Measurement>;
    /// Measures with `model` from now on (an ML measurement; the analytic one has none).
    fn set_model(&mut self, _model: &Arc<Model>) {}
}

/// The robot pose implied by one marker seen, with what its noise depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerFix {
    pub pose: Pose2,
    /// Camera-to-marker distance (m).
    pub distance: f64,
    /// |cos| of the angle between the marker's normal and the ray to the camera.
    pub cos_view: f64,
}

/// The analytic measurement: the marker's known pose in the world, composed with the observed
/// marker-in-camera pose and the camera's mounting, gives the robot's pose. With `flips` (the
/// default) each view is first checked for IPPE's flip ([`Flips`]): the upright solution is used
/// and implausible views are dropped; without it the detector's solution is taken as it is (the
/// paper's protocol, for its tables).
pub struct MarkerMap {
    markers: std::collections::HashMap<u32, (DVec3, DMat3)>,
    camera: CameraConfig,
    /// Only floor markers (the paper's Table 4 protocol).
    pub floor_only: bool,
    floor_ids: std::collections::HashSet<u32>,
    /// The flip check; `None` takes every view as the detector solved it.
    pub flips: Option<Flips>,
}

impl MarkerMap {
    pub fn new(level: &LoadedLevel) -> Self {
        Self {
            markers: flips::marker_world_poses(level),
            camera: level.camera.clone(),
            floor_only: false,
            floor_ids: level.level.floor_markers.iter().map(|m| m.id).collect(),
            flips: Some(Flips::new(level)),
        }
    }

    /// The same map taking every view as the detector solved it (the paper's protocol).
    pub fn raw(level: &LoadedLevel) -> Self {
        Self {
            flips: None,
            ..Self::new(level)
        }
    }

    /// The robot pose implied by one marker after the flip check (when the map has one): `None`
    /// for an unknown id or an implausible view.
    pub fn checked_robot_pose(&self, o: &MarkerPose) -> Option<MarkerFix> {
        self.robot_pose(&checked_view(&self.flips, o)?.0)
    }

    /// The robot pose implied by one marker, or `None` for an unknown id.
    pub fn robot_pose(&self, o: &MarkerPose) -> Option<MarkerFix> {
        let (c_m, r_wm) = self.markers.get(&o.id)?;
        let r_cm = matrix_from_rodrigues(DVec3::from(o.rvec));
        let t_cm = DVec3::from(o.tvec);
        let r_wc = *r_wm * r_cm.transpose();
        let cam_centre = *c_m - r_wc * t_cm;
        let r_wr = r_wc * self.camera.rotation_in_robot().transpose();
        let m = &self.camera.mount;
        let origin = cam_centre - r_wr * DVec3::new(m.forward, m.left, m.height);
        let distance = t_cm.length();
        // Viewing angle: between the marker's normal and the ray to the camera.
        let cos_view = (r_cm.z_axis.dot(-t_cm.normalize())).abs();
        Some(MarkerFix {
            pose: Pose2::new(origin.x, origin.y, yaw_of(&r_wr)),
            distance,
            cos_view,
        })
    }
}

impl Measurer for MarkerMap {
    fn measure(&self, markers: &[MarkerPose]) -> Vec<Measurement> {
        markers
            .iter()
            .filter(|o| !self.floor_only || self.floor_ids.contains(&o.id))
            .filter_map(|o| {
                let (chosen, other) = checked_view(&self.flips, o)?;
                let MarkerFix {
                    pose,
                    distance: d,
                    cos_view,
                } = self.robot_pose(&chosen)?;
                // Noise grows as the view grazes the marker, up to 5 × (78° off its normal).
                let cos_view = cos_view.max(0.2);
                let s_pos = (0.004 + 0.02 * d * d) / cos_view;
                let s_th = (1.0f64.to_radians() + 3.0f64.to_radians() * d) / cos_view;
                Some(Measurement {
                    pose,
                    variance: [s_pos * s_pos, s_pos * s_pos, s_th * s_th],
                    alternative: other.and_then(|a| self.robot_pose(&a)).map(|f| f.pose),
                })
            })
            .collect()
    }
}

/// ML approach 2 as a measurement: each marker's predicted robot pose, its noise the model's at
/// that marker's distance where the model measured it by distance, else the model's one
/// held-out σ. With
/// `flips`, each view is first checked for IPPE's flip ([`Flips`]) and the model is given the
/// upright solution (implausible views are dropped).
pub struct MlMarkers {
    pub model: Arc<Model>,
    pub sigma: [f64; 3],
    pub flips: Option<Flips>,
}

impl MlMarkers {
    /// ML approach 2 on `model`, its noise the model's held-out error; no flip check.
    pub fn new(model: Arc<Model>) -> Self {
        Self {
            sigma: model.header.residual_sigma.unwrap_or([0.1, 0.1, 0.26]),
            model,
            flips: None,
        }
    }

    /// The same with the flip check.
    pub fn with_flips(self, flips: Flips) -> Self {
        Self {
            flips: Some(flips),
            ..self
        }
    }
}

/// A model's prediction (x m, y m, θ deg) as a pose; `None` where the model has no answer (a
/// marker `marker-ridge` never saw: [`crate::ml::model::answered`]).
fn predicted_pose(p: &(f64, f64, f64)) -> Option<Pose2> {
    crate::ml::model::answered(p).then(|| Pose2::new(p.0, p.1, wrap_angle(p.2.to_radians())))
}

/// One view as a localizer with `flips` takes it ([`Flips::check`]); without, as detected.
fn checked_view(flips: &Option<Flips>, m: &MarkerPose) -> Option<(MarkerPose, Option<MarkerPose>)> {
    match flips {
        Some(f) => f.check(m),
        None => Some((*m, None)),
    }
}

/// A frame's markers as an ML localizer is given them: after the flip check where it has one.
fn checked<'a>(
    flips: &Option<Flips>,
    markers: &'a [MarkerPose],
) -> std::borrow::Cow<'a, [MarkerPose]> {
    match flips {
        Some(f) => std::borrow::Cow::Owned(f.resolve_all(markers)),
        None => std::borrow::Cow::Borrowed(markers),
    }
}

impl Measurer for MlMarkers {
    fn set_model(&mut self, model: &Arc<Model>) {
        let flips = self.flips.take();
        *self = Self {
            flips,
            ..Self::new(model.clone())
        };
    }

    fn measure(&self, markers: &[MarkerPose]) -> Vec<Measurement> {
        // Each view's chosen solution, and its other one where both are plausible.
        let views: Vec<(MarkerPose, Option<MarkerPose>)> = markers
            .iter()
            .filter_map(|m| checked_view(&self.flips, m))
            .collect();
        let feats: Vec<f64> = views
            .iter()
            .map(|v| &v.0)
            .chain(views.iter().filter_map(|v| v.1.as_ref()))
            .flat_map(approach2)
            .collect();
        let Ok(pred) = self.model.predict(&feats) else {
            return Vec::new();
        };
        let pose = predicted_pose;
        let mut others = pred.get(views.len()..).unwrap_or_default().iter();
        views
            .iter()
            .zip(&pred)
            .filter_map(|(v, p)| {
                let alternative = v.1.and_then(|_| others.next()).and_then(pose);
                // The model's noise at this view's distance where it measured it, else its one
                // held-out σ.
                let sigma = self
                    .model
                    .noise_at(DVec3::from(v.0.tvec).length())
                    .unwrap_or(self.sigma);
                Some(Measurement {
                    pose: pose(p)?,
                    variance: sigma.map(|s| s * s),
                    alternative,
                })
            })
            .collect()
    }
}

/// An extended Kalman filter on (x, y, θ): predicts with odometry, updates with each measurement
/// that passes a Mahalanobis gate (χ², 3 degrees of freedom, 99 %).
pub struct Ekf<M: Measurer> {
    id: LocalizerId,
    measurer: M,
    state: Option<(Pose2, [[f64; 3]; 3])>,
    fix: bool,
    /// Odometry noise as random walks: position σ² grows by `pos_var_per_m` per metre travelled,
    /// heading σ² by `heading_var_per_m` per metre and `heading_var_per_rad` per radian turned.
    /// Odometry errors are mostly systematic (wheel diameters, track), so these are several
    /// times the default robot's ([`crate::robot::OdometryNoise`]).
    pub pos_var_per_m: f64,
    pub heading_var_per_m: f64,
    pub heading_var_per_rad: f64,
    pub gate: f64,
    /// Frames in a row with measurements of which none passed the gate.
    lost_frames: u32,
    /// After this many such frames the filter is lost and starts again from a frame's
    /// measurements (0: never; default 8, a quarter of a second at 30 Hz). A gate of 0 takes no
    /// measurement and never starts again either.
    pub relocalize_after: u32,
}

/// The EKF's settings a user may change (the window's "what if"): odometry noise as σ per √m
/// and per √rad, and the gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfTuning {
    /// Position σ (m) after one metre travelled.
    pub pos_sigma_per_sqrt_m: f64,
    /// Heading σ (rad) after one metre travelled.
    pub heading_sigma_per_sqrt_m: f64,
    /// Heading σ (rad) after one radian turned.
    pub heading_sigma_per_sqrt_rad: f64,
    /// The Mahalanobis gate (squared distance, 3 degrees of freedom).
    pub gate: f64,
}

impl Default for EkfTuning {
    /// The filter's own: generous odometry noise — 3 cm of position and 0.3 rad of heading after
    /// a metre, 0.1 rad after a radian turned, several times the default robot's systematic
    /// errors (E_d = 1.004 turns it 0.03 rad a metre, E_b = 1.02 adds 2 % to every turn), so
    /// that a robot with a wheel 3 % off is still followed — and the χ² 99 % gate. (Measured on
    /// the README's tour with the default model: position noise 5 cm after a metre gave the
    /// fused ML EKF 16.2 mm, 3 cm 14.5 mm, 2 cm 13.1 mm; with 2 or 3 cm and relocalizing only
    /// after 15 frames the analytic EKF lost a robot with a wheel 3 % off, `tests/ml.rs`.)
    fn default() -> Self {
        Self {
            pos_sigma_per_sqrt_m: 0.03,
            heading_sigma_per_sqrt_m: 0.3,
            heading_sigma_per_sqrt_rad: 0.1,
            gate: 11.34,
        }
    }
}

impl EkfTuning {
    /// Whether every number is finite and not negative.
    pub fn is_valid(&self) -> bool {
        [
            self.pos_sigma_per_sqrt_m,
            self.heading_sigma_per_sqrt_m,
            self.heading_sigma_per_sqrt_rad,
            self.gate,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0)
    }
}

impl<M: Measurer> Ekf<M> {
    /// Starts at `start` when given, else at the first frame's measurements.
    pub fn new(id: LocalizerId, measurer: M, start: Option<Pose2>) -> Self {
        Self::tuned(id, measurer, start, &EkfTuning::default())
    }

    /// [`Ekf::new`] with `tuning`.
    pub fn tuned(id: LocalizerId, measurer: M, start: Option<Pose2>, tuning: &EkfTuning) -> Self {
        Self {
            id,
            measurer,
            state: start.map(|p| {
                (
                    p,
                    diag(0.01f64.powi(2), 0.01f64.powi(2), 2f64.to_radians().powi(2)),
                )
            }),
            fix: false,
            pos_var_per_m: tuning.pos_sigma_per_sqrt_m.powi(2),
            heading_var_per_m: tuning.heading_sigma_per_sqrt_m.powi(2),
            heading_var_per_rad: tuning.heading_sigma_per_sqrt_rad.powi(2),
            gate: tuning.gate,
            lost_frames: 0,
            relocalize_after: 8,
        }
    }
}

fn inv3(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let a = DMat3::from_cols_array_2d(m).transpose();
    (a.determinant().abs() > 1e-300).then(|| a.inverse().transpose().to_cols_array_2d())
}

fn mul3(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

impl<M: Measurer> Localizer for Ekf<M> {
    fn id(&self) -> LocalizerId {
        self.id
    }

    fn set_model(&mut self, model: &Arc<Model>) {
        self.measurer.set_model(model);
    }

    fn update(&mut self, i: &TickInput) {
        self.fix = false;
        if let Some((pose, p)) = &mut self.state {
            let (ds, dth) = (i.odometry.distance, i.odometry.turn);
            let mid = pose.theta + dth / 2.0;
            dead_reckon(pose, i.odometry);
            let f = [
                [1.0, 0.0, -ds * mid.det_sin()],
                [0.0, 1.0, ds * mid.det_cos()],
                [0.0, 0.0, 1.0],
            ];
            let ft = std::array::from_fn(|r| std::array::from_fn(|c| f[c][r]));
            let mut np = mul3(&mul3(&f, p), &ft);
            let q = self.pos_var_per_m * ds.abs();
            np[0][0] += q + 1e-10;
            np[1][1] += q + 1e-10;
            np[2][2] +=
                self.heading_var_per_m * ds.abs() + self.heading_var_per_rad * dth.abs() + 1e-10;
            *p = np;
        }
        let Some(markers) = i.markers else {
            return;
        };
        let ms = self.measurer.measure(markers);
        let lost = self.relocalize_after > 0
            && self.gate > 0.0
            && self.lost_frames >= self.relocalize_after;
        if self.state.is_none() || lost {
            // First fix, or lost: start again from this frame's measurements.
            if let Some(first) = consensus(&ms) {
                self.state = Some(first);
                self.fix = true;
                self.lost_frames = 0;
            }
            return;
        }
        let Some((pose, p)) = &mut self.state else {
            return;
        };
        for m in &ms {
            let mut s = *p;
            for k in 0..3 {
                s[k][k] += m.variance[k];
            }
            let Some(si) = inv3(&s) else {
                continue;
            };
            // The measurement, or its other IPPE solution's where both are plausible: whichever
            // the prediction is nearer (Mahalanobis), if either passes the gate.
            let innovation = |q: &Pose2| {
                let nu = [q.x - pose.x, q.y - pose.y, wrap_angle(q.theta - pose.theta)];
                let d2: f64 = (0..3)
                    .map(|r| (0..3).map(|c| nu[r] * si[r][c] * nu[c]).sum::<f64>())
                    .sum();
                (nu, d2)
            };
            let (nu, d2) = std::iter::once(m.pose)
                .chain(m.alternative)
                .map(|q| innovation(&q))
                .fold(
                    ([0.0; 3], f64::INFINITY),
                    |a, b| if b.1 < a.1 { b } else { a },
                );
            if d2 > self.gate {
                continue;
            }
            let k = mul3(p, &si);
            pose.x += (0..3).map(|c| k[0][c] * nu[c]).sum::<f64>();
            pose.y += (0..3).map(|c| k[1][c] * nu[c]).sum::<f64>();
            pose.theta = wrap_angle(pose.theta + (0..3).map(|c| k[2][c] * nu[c]).sum::<f64>());
            let ik: [[f64; 3]; 3] = std::array::from_fn(|r| {
                std::array::from_fn(|c| f64::from(u8::from(r == c)) - k[r][c])
            });
            *p = mul3(&ik, p);
            self.fix = true;
        }
        // Frames with measurements that all failed the gate: after enough of them in a row the
        // filter is lost (odometry far off, e.g. wheels spinning against a wall) and starts again.
        if !ms.is_empty() {
            self.lost_frames = if self.fix { 0 } else { self.lost_frames + 1 };
        }
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.state.map(|(pose, covariance)| PoseEstimate {
            pose,
            covariance,
            fix: self.fix,
        })
    }
}

/// A starting state from one frame's measurements: the largest group that agrees (each within
/// 10 cm of the group's first), averaged, with the largest of their variances; `None` for none.
fn consensus(ms: &[Measurement]) -> Option<(Pose2, [[f64; 3]; 3])> {
    let near = |a: &Measurement, b: &Measurement| position_error(&a.pose, &b.pose) < 0.1;
    let seed = ms
        .iter()
        .max_by_key(|a| ms.iter().filter(|b| near(a, b)).count())?;
    let group: Vec<&Measurement> = ms.iter().filter(|b| near(seed, b)).collect();
    let pose = average(&group.iter().map(|m| m.pose).collect::<Vec<_>>())?;
    let v = group.iter().map(|m| m.variance).fold([0.0f64; 3], |a, b| {
        [a[0].max(b[0]), a[1].max(b[1]), a[2].max(b[2])]
    });
    Some((pose, diag(v[0], v[1], v[2])))
}

/// Mean of poses (θ by the circular mean).
pub fn average(poses: &[Pose2]) -> Option<Pose2> {
    // Weights of 1 sum and multiply exactly: the same bits as the plain mean's sums.
    weighted_average(&poses.iter().map(|p| (*p, 1.0)).collect::<Vec<_>>())
}

/// Mean of poses weighted by `w` (θ by the weighted circular mean); `None` for none or no
/// weight.
pub fn weighted_average(poses: &[(Pose2, f64)]) -> Option<Pose2> {
    let w: f64 = poses.iter().map(|(_, w)| w).sum();
    if poses.is_empty() || w.is_nan() || w <= 0.0 {
        return None;
    }
    let (sx, sy) = poses
        .iter()
        .fold((0.0, 0.0), |a, (p, k)| (a.0 + k * p.x, a.1 + k * p.y));
    let (ss, sc) = poses.iter().fold((0.0, 0.0), |a, (p, k)| {
        (a.0 + k * p.theta.det_sin(), a.1 + k * p.theta.det_cos())
    });
    Some(Pose2::new(sx / w, sy / w, ss.det_atan2(sc)))
}

/// The last fix of a per-frame estimator, carried forward by dead reckoning between frames.
#[derive(Debug, Clone, Copy, Default)]
struct Held {
    pose: Option<Pose2>,
    fix: bool,
}

impl Held {
    /// Starts a tick: move the held pose by the odometry.
    fn advance(&mut self, odometry: Motion) {
        self.fix = false;
        if let Some(p) = &mut self.pose {
            dead_reckon(p, odometry);
        }
    }

    fn set(&mut self, pose: Pose2) {
        self.pose = Some(pose);
        self.fix = true;
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.pose.map(|pose| PoseEstimate {
            pose,
            covariance: diag(0.0, 0.0, 0.0),
            fix: self.fix,
        })
    }
}

/// ML approach 1: a per-image estimate from the 49 × 7 matrix; dead reckoning in between frames.
pub struct MlPerImage {
    pub model: Arc<Model>,
    pub layout: Layout,
    held: Held,
}

impl MlPerImage {
    pub fn new(model: Arc<Model>, layout: Layout) -> Self {
        Self {
            model,
            layout,
            held: Held::default(),
        }
    }
}

impl Localizer for MlPerImage {
    fn id(&self) -> LocalizerId {
        LocalizerId::Ml1
    }
    fn set_model(&mut self, model: &Arc<Model>) {
        self.model = model.clone();
    }
    fn update(&mut self, i: &TickInput) {
        self.held.advance(i.odometry);
        if let Some(markers) = i.markers.filter(|m| !m.is_empty())
            && let Ok(pred) = self.model.predict(&self.layout.approach1(markers))
            && let Some(&(x, y, th)) = pred.first()
        {
            self.held.set(Pose2::new(x, y, wrap_angle(th.to_radians())));
        }
    }
    fn estimate(&self) -> Option<PoseEstimate> {
        self.held.estimate()
    }
}

/// ML approach 2: one estimate per marker, averaged (weighted by the model's noise at each
/// marker's distance where it has one); dead reckoning in between frames. With
/// `flips`, the model is given each view's upright solution ([`Flips`]).
pub struct MlPerMarker {
    pub model: Arc<Model>,
    pub flips: Option<Flips>,
    held: Held,
}

impl MlPerMarker {
    /// ML approach 2 on `model`, no flip check.
    pub fn new(model: Arc<Model>) -> Self {
        Self {
            model,
            flips: None,
            held: Held::default(),
        }
    }

    /// The same with the flip check.
    pub fn with_flips(self, flips: Flips) -> Self {
        Self {
            flips: Some(flips),
            ..self
        }
    }

    /// The per-marker estimates of one frame.
    pub fn per_marker(model: &Model, markers: &[MarkerPose]) -> Vec<Pose2> {
        Self::answers(model, markers)
            .into_iter()
            .map(|(_, p)| p)
            .collect()
    }

    /// Each marker's estimate with the marker's index in `markers`; a marker the model has no
    /// answer for (NaN: `marker-ridge` never saw it) gives none.
    fn answers(model: &Model, markers: &[MarkerPose]) -> Vec<(usize, Pose2)> {
        let feats: Vec<f64> = markers.iter().flat_map(approach2).collect();
        model
            .predict(&feats)
            .map(|p| {
                p.iter()
                    .enumerate()
                    .filter_map(|(i, p)| Some((i, predicted_pose(p)?)))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// The frame's estimate: the mean of its markers' estimates, each weighted by the inverse
    /// of the model's position variance at that marker's distance where the model measured its
    /// noise by distance (a near marker's estimate counts for more), else all alike.
    fn estimate_of(model: &Model, markers: &[MarkerPose]) -> Option<Pose2> {
        let weighted: Vec<(Pose2, f64)> = Self::answers(model, markers)
            .into_iter()
            .map(|(i, p)| {
                let w = model
                    .noise_at(DVec3::from(markers[i].tvec).length())
                    .map_or(1.0, |s| 1.0 / (s[0] * s[0] + s[1] * s[1]).max(1e-12));
                (p, w)
            })
            .collect();
        weighted_average(&weighted)
    }
}

impl Localizer for MlPerMarker {
    fn id(&self) -> LocalizerId {
        LocalizerId::Ml2
    }
    fn set_model(&mut self, model: &Arc<Model>) {
        self.model = model.clone();
    }
    fn update(&mut self, i: &TickInput) {
        self.held.advance(i.odometry);
        if let Some(markers) = i.markers
            && let Some(avg) = Self::estimate_of(&self.model, &checked(&self.flips, markers))
        {
            self.held.set(avg);
        }
    }
    fn estimate(&self) -> Option<PoseEstimate> {
        self.held.estimate()
    }
}

/// θ in degrees in [0, 360) of a pose (the paper's target convention).
pub fn heading_deg(p: &Pose2) -> f64 {
    theta_deg(p)
}

/// Distance between positions (m).
pub fn position_error(a: &Pose2, b: &Pose2) -> f64 {
    (DVec2::new(a.x, a.y) - DVec2::new(b.x, b.y)).length()
}

/// An estimate's error against the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Distance between the positions (m).
    pub position: f64,
    /// Heading, the estimate's minus the truth's, wrapped to (−180°, 180°] (deg).
    pub heading_deg: f64,
}

/// The error of `estimate` against `truth`: what the report, `rafsim drive`, the history's "what
/// if" sums and the window's table, plot and inspector all measure.
pub fn pose_error(estimate: &Pose2, truth: &Pose2) -> PoseError {
    PoseError {
        position: position_error(estimate, truth),
        heading_deg: wrap_angle(estimate.theta - truth.theta).to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A near marker's estimate counts for more: weights 3 and 1 put the mean a quarter of the
    /// way from the first to the second, in position and heading; equal weights are the plain
    /// mean; nothing, or no weight, is no estimate.
    #[test]
    fn the_weighted_mean_leans_to_the_heavier_estimate() {
        let a = Pose2::new(0.0, 0.0, 0.0);
        let b = Pose2::new(0.4, -0.8, 0.4);
        let m = weighted_average(&[(a, 3.0), (b, 1.0)]).unwrap();
        assert!(
            (m.x - 0.1).abs() < 1e-12 && (m.y + 0.2).abs() < 1e-12,
            "{m:?}"
        );
        assert!(m.theta > 0.05 && m.theta < 0.15, "{m:?}");
        let even = weighted_average(&[(a, 2.0), (b, 2.0)]).unwrap();
        let plain = average(&[a, b]).unwrap();
        assert!((even.x - plain.x).abs() < 1e-15 && (even.theta - plain.theta).abs() < 1e-15);
        assert!(weighted_average(&[]).is_none());
        assert!(weighted_average(&[(a, 0.0)]).is_none());
    }
}
