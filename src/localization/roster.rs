//! The localizers of a run, side by side: which ones ([`LocalizerSpec`], data that a run is
//! rebuilt from), the running set ([`Roster`]), and each one's latest estimate ([`Estimates`]).

use std::sync::Arc;

use super::{
    Ekf, GroundTruth, Localizer, MarkerMap, MlMarkers, MlPerImage, MlPerMarker, OdometryOnly,
    PoseEstimate, TickInput,
};
use crate::level::LoadedLevel;
use crate::math::Pose2;
use crate::ml::features::Layout;
use crate::ml::model::Model;

/// One localizer of a run, as data.
#[derive(Debug, Clone)]
pub enum LocalizerSpec {
    /// The reference: the true pose.
    Truth,
    /// Dead reckoning from the start pose.
    Odometry,
    /// The analytic EKF on the level's marker map (`analytic-ekf`).
    AnalyticEkf,
    /// ML approach 1, one estimate per frame (`ml1`).
    MlPerImage(Arc<Model>),
    /// ML approach 2, the mean of the per-marker estimates (`ml2`).
    MlPerMarker(Arc<Model>),
    /// ML approach 2 as the EKF's measurement, its noise the model's held-out error (`ml2-ekf`).
    MlEkf(Arc<Model>),
}

impl LocalizerSpec {
    /// Every kind side by side, as `rafsim drive --localize` runs them: truth, odometry, the
    /// analytic EKF, ML approach 2 and ML approach 2 fused in the EKF, both on `model`.
    pub fn standard(model: Arc<Model>) -> Vec<Self> {
        vec![
            Self::Truth,
            Self::Odometry,
            Self::AnalyticEkf,
            Self::MlPerMarker(model.clone()),
            Self::MlEkf(model),
        ]
    }
}

/// A localizer of a roster: the reference or an estimator.
enum Member {
    Truth(GroundTruth),
    Estimator(Box<dyn Localizer>),
}

/// The localizers of a run, in the order they were given.
#[derive(Default, bevy::prelude::Resource)]
pub struct Roster {
    members: Vec<Member>,
}

impl Roster {
    /// The roster of `specs` for a run on `level` from `start`.
    pub fn new(specs: &[LocalizerSpec], level: &LoadedLevel, start: Pose2) -> Self {
        let members = specs
            .iter()
            .map(|spec| match spec {
                LocalizerSpec::Truth => Member::Truth(GroundTruth::new()),
                LocalizerSpec::Odometry => Member::Estimator(Box::new(OdometryOnly::new(start))),
                LocalizerSpec::AnalyticEkf => Member::Estimator(Box::new(Ekf::new(
                    "analytic-ekf",
                    MarkerMap::new(level),
                    Some(start),
                ))),
                LocalizerSpec::MlPerImage(m) => Member::Estimator(Box::new(MlPerImage::new(
                    m.clone(),
                    Layout::from_level(&level.level),
                ))),
                LocalizerSpec::MlPerMarker(m) => {
                    Member::Estimator(Box::new(MlPerMarker::new(m.clone())))
                }
                LocalizerSpec::MlEkf(m) => Member::Estimator(Box::new(Ekf::new(
                    "ml2-ekf",
                    // The model's own held-out error is its measurement noise.
                    MlMarkers {
                        sigma: m.header.residual_sigma.unwrap_or([0.1, 0.1, 0.26]),
                        model: m.clone(),
                    },
                    Some(start),
                ))),
            })
            .collect();
        Self { members }
    }

    /// Adds an estimator of the caller's own.
    pub fn push(&mut self, localizer: Box<dyn Localizer>) {
        self.members.push(Member::Estimator(localizer));
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// One tick: the estimators get `input`, the reference alone `truth`; `out` gets every
    /// estimate, in the roster's order.
    pub fn update(&mut self, input: &TickInput, truth: Pose2, out: &mut Estimates) {
        out.0.clear();
        for m in &mut self.members {
            let (name, estimate) = match m {
                Member::Truth(t) => {
                    t.update(truth);
                    (t.name(), t.estimate())
                }
                Member::Estimator(l) => {
                    l.update(input);
                    (l.name(), l.estimate())
                }
            };
            out.0.push(NamedEstimate {
                name: name.to_string(),
                estimate,
            });
        }
    }
}

/// One localizer's latest estimate (`None` before its first fix).
#[derive(Debug, Clone, PartialEq)]
pub struct NamedEstimate {
    pub name: String,
    pub estimate: Option<PoseEstimate>,
}

/// Each localizer's latest estimate, in the roster's order.
#[derive(Debug, Clone, Default, PartialEq, bevy::prelude::Resource)]
pub struct Estimates(pub Vec<NamedEstimate>);

impl Estimates {
    /// The estimate of the localizer called `name`.
    pub fn get(&self, name: &str) -> Option<PoseEstimate> {
        self.0.iter().find(|e| e.name == name)?.estimate
    }
}
