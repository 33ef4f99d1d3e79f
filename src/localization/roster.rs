//! The localizers of a run, side by side: which ones ([`LocalizerSpec`], data that a run is
//! rebuilt from), the running set ([`Roster`]), and each one's latest estimate ([`Estimates`]).

use std::sync::Arc;

use super::{
    Ekf, EkfTuning, Flips, GroundTruth, Localizer, LocalizerId, MarkerMap, Measurer, MlMarkers,
    MlPerImage, MlPerMarker, OdometryOnly, PoseEstimate, TickInput,
};
use crate::level::LoadedLevel;
use crate::math::Pose2;
use crate::ml::MlError;
use crate::ml::features::Layout;
use crate::ml::features::MarkerPose;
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
    /// The localizer `id`, the ML ones on `model` (`None` for an ML one: an error naming it).
    pub fn of(id: LocalizerId, model: Option<&Arc<Model>>) -> Result<Self, MlError> {
        let model = || {
            model
                .cloned()
                .ok_or_else(|| MlError::NoModel(format!("the localizer `{id}` needs a model")))
        };
        Ok(match id {
            LocalizerId::Truth => Self::Truth,
            LocalizerId::Odometry => Self::Odometry,
            LocalizerId::AnalyticEkf => Self::AnalyticEkf,
            LocalizerId::Ml1 => Self::MlPerImage(model()?),
            LocalizerId::Ml2 => Self::MlPerMarker(model()?),
            LocalizerId::Ml2Ekf => Self::MlEkf(model()?),
        })
    }

    /// Which localizer it is.
    pub fn id(&self) -> LocalizerId {
        match self {
            Self::Truth => LocalizerId::Truth,
            Self::Odometry => LocalizerId::Odometry,
            Self::AnalyticEkf => LocalizerId::AnalyticEkf,
            Self::MlPerImage(_) => LocalizerId::Ml1,
            Self::MlPerMarker(_) => LocalizerId::Ml2,
            Self::MlEkf(_) => LocalizerId::Ml2Ekf,
        }
    }

    /// Its name in reports, logs and scenario files.
    pub fn name(&self) -> &'static str {
        self.id().name()
    }

    /// Its model, for the ML ones.
    pub fn model(&self) -> Option<&Arc<Model>> {
        match self {
            Self::MlPerImage(m) | Self::MlPerMarker(m) | Self::MlEkf(m) => Some(m),
            Self::Truth | Self::Odometry | Self::AnalyticEkf => None,
        }
    }

    /// The same localizer on `model` (the ML ones; the others are unchanged).
    pub fn with_model(&self, model: &Arc<Model>) -> Self {
        match self {
            Self::MlPerImage(_) => Self::MlPerImage(model.clone()),
            Self::MlPerMarker(_) => Self::MlPerMarker(model.clone()),
            Self::MlEkf(_) => Self::MlEkf(model.clone()),
            other => other.clone(),
        }
    }

    /// What this localizer concludes from each marker alone: the per-marker robot poses its
    /// filter (or its mean) is made of, one per marker of `markers` (`None`: that marker gives
    /// none, e.g. an id not on the map). `None` for a localizer that reads no markers one by one
    /// (the truth, odometry, approach 1).
    pub fn per_marker(
        &self,
        level: &LoadedLevel,
        markers: &[MarkerPose],
    ) -> Option<Vec<Option<Pose2>>> {
        let one = |m: &dyn Measurer| -> Vec<Option<Pose2>> {
            markers
                .iter()
                .map(|o| m.measure(std::slice::from_ref(o)).first().map(|x| x.pose))
                .collect()
        };
        match self {
            Self::AnalyticEkf => Some(one(&MarkerMap::new(level))),
            Self::MlPerMarker(model) | Self::MlEkf(model) => Some(one(&MlMarkers {
                model: model.clone(),
                sigma: [1.0; 3],
                flips: Some(Flips::new(level)),
            })),
            Self::Truth | Self::Odometry | Self::MlPerImage(_) => None,
        }
    }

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
        Self::tuned(specs, level, start, &EkfTuning::default())
    }

    /// [`Roster::new`] with every EKF of the roster tuned by `tuning`.
    pub fn tuned(
        specs: &[LocalizerSpec],
        level: &LoadedLevel,
        start: Pose2,
        tuning: &EkfTuning,
    ) -> Self {
        let members = specs
            .iter()
            .map(|spec| match spec {
                LocalizerSpec::Truth => Member::Truth(GroundTruth::new()),
                LocalizerSpec::Odometry => Member::Estimator(Box::new(OdometryOnly::new(start))),
                LocalizerSpec::AnalyticEkf => Member::Estimator(Box::new(Ekf::tuned(
                    LocalizerId::AnalyticEkf,
                    MarkerMap::new(level),
                    Some(start),
                    tuning,
                ))),
                LocalizerSpec::MlPerImage(m) => Member::Estimator(Box::new(MlPerImage::new(
                    m.clone(),
                    Layout::from_level(&level.level),
                ))),
                LocalizerSpec::MlPerMarker(m) => Member::Estimator(Box::new(
                    MlPerMarker::new(m.clone()).with_flips(Flips::new(level)),
                )),
                LocalizerSpec::MlEkf(m) => Member::Estimator(Box::new(Ekf::tuned(
                    LocalizerId::Ml2Ekf,
                    // The model's own held-out error is its measurement noise.
                    MlMarkers::new(m.clone()).with_flips(Flips::new(level)),
                    Some(start),
                    tuning,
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

    /// Every ML localizer goes on with `model` from the next tick, keeping its state.
    pub fn set_model(&mut self, model: &Arc<Model>) {
        for m in &mut self.members {
            if let Member::Estimator(l) = m {
                l.set_model(model);
            }
        }
    }

    /// One tick: the estimators get `input`, the reference alone `truth`; `out` gets every
    /// estimate, in the roster's order.
    pub fn update(&mut self, input: &TickInput, truth: Pose2, out: &mut Estimates) {
        out.0.clear();
        for m in &mut self.members {
            let (id, estimate) = match m {
                Member::Truth(t) => {
                    t.update(truth);
                    (t.id(), t.estimate())
                }
                Member::Estimator(l) => {
                    l.update(input);
                    (l.id(), l.estimate())
                }
            };
            out.0.push(NamedEstimate { id, estimate });
        }
    }
}

/// One localizer's latest estimate (`None` before its first fix).
#[derive(Debug, Clone, PartialEq)]
pub struct NamedEstimate {
    pub id: LocalizerId,
    pub estimate: Option<PoseEstimate>,
}

/// Each localizer's latest estimate, in the roster's order.
#[derive(Debug, Clone, Default, PartialEq, bevy::prelude::Resource)]
pub struct Estimates(pub Vec<NamedEstimate>);

impl Estimates {
    /// The estimate of localizer `id` (the truth's too: the window and the report read it).
    pub fn get(&self, id: LocalizerId) -> Option<PoseEstimate> {
        self.0.iter().find(|e| e.id == id)?.estimate
    }

    /// What a controller may read of them: the estimators', never the truth's.
    pub fn estimators(&self) -> Estimators<'_> {
        Estimators(self)
    }
}

/// The estimators' latest estimates, without the truth: what a controller is given
/// (`control::ControlInput`). A controller that drives on the truth is given it apart, by its
/// setup.
#[derive(Debug, Clone, Copy)]
pub struct Estimators<'a>(&'a Estimates);

impl<'a> Estimators<'a> {
    /// The estimate of estimator `id` (`None` for the truth).
    pub fn get(&self, id: LocalizerId) -> Option<PoseEstimate> {
        if id == LocalizerId::Truth {
            return None;
        }
        self.0.get(id)
    }

    /// Every estimator's estimate, in the roster's order.
    pub fn iter(&self) -> impl Iterator<Item = &'a NamedEstimate> + use<'a> {
        self.0.0.iter().filter(|e| e.id != LocalizerId::Truth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One mapping between ids and specs: every id's spec says it back, and an ML one without a
    /// model is an error naming it (never silently left out of the run).
    #[test]
    fn each_id_makes_its_own_spec_and_an_ml_one_needs_its_model() {
        for id in LocalizerId::ALL {
            match LocalizerSpec::of(id, None) {
                Ok(spec) => {
                    assert!(!id.needs_model());
                    assert_eq!(spec.id(), id);
                    assert_eq!(spec.name(), id.name());
                }
                Err(e) => {
                    assert!(id.needs_model());
                    assert_eq!(e.to_string(), format!("the localizer `{id}` needs a model"));
                }
            }
        }
    }
}
