//! What the panels share: their own state, the run as they read it, the localizers' colours.

use std::collections::BTreeSet;
use std::sync::Arc;

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::egui::Color32;
use glam::DVec2;

use crate::competition::MatchRun;
use crate::competition::referee::Referee;
use crate::field::Field;
use crate::gui::controls::UiState;
use crate::gui::timeline::Replayed;
use crate::level::PartKind;
use crate::localization::{Estimates, LocalizerId};
use crate::math::Pose2;
use crate::physics::Physics;
use crate::sim::{CameraFrame, Clock, Driver, Robot, RunStatus};
use crate::telemetry::history::History;
use crate::telemetry::{EstimateLog, EstimateRecord, Telemetry, TickRecord};
use crate::vision::perception::{FrameObservations, Perception};

/// Colours of the localizers, in the roster's order (the truth is always white).
const PALETTE: &[[f32; 3]] = &[
    [0.95, 0.45, 0.1],
    [0.2, 0.75, 0.95],
    [0.85, 0.3, 0.85],
    [0.55, 0.85, 0.25],
    [0.95, 0.8, 0.2],
];

/// A localizer's colour: white for the truth, else by its place in the roster.
pub fn colour_of(index: usize, id: LocalizerId) -> [f32; 3] {
    if id == LocalizerId::Truth {
        [1.0, 1.0, 1.0]
    } else {
        PALETTE[index % PALETTE.len()]
    }
}

pub(super) fn egui_colour([r, g, b]: [f32; 3]) -> Color32 {
    Color32::from_rgb((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

pub(super) fn part_egui(kind: PartKind) -> Color32 {
    egui_colour(crate::gui::scene::part_colour(kind))
}

/// The panels' own state.
#[derive(Resource, Default)]
pub struct PanelState {
    /// Localizers switched off in the map, the plots and the 3D view.
    pub hidden: BTreeSet<LocalizerId>,
    /// The frame (and its observations) in the camera panel: the latest, the frozen one or the
    /// timeline's (chosen by `gui::upload_frame`).
    pub frame: Option<Arc<CameraFrame>>,
    pub observations: Option<Arc<FrameObservations>>,
    /// The classroom view: only these two localizers (and the truth) in the map, the plots
    /// and the 3D view, and their conclusions side by side for a frozen frame.
    pub compare: Option<(LocalizerId, LocalizerId)>,
    /// Draw each marker's axes from its rvec/tvec.
    pub no_axes: bool,
    /// Show the robot's eye drawn by the GPU under the CPU frame.
    pub gpu_eye: bool,
    /// Draw the detector's rejected candidates (quads that decoded to no marker).
    pub rejected: bool,
    /// The rejected candidates of the frame of this tick.
    pub(super) rejected_of: Option<(u64, Vec<[DVec2; 4]>)>,
    /// An export asked for by a button, done by `gui::exports`.
    pub export: Option<Export>,
    /// What the last export wrote (or why it failed).
    pub message: String,
    /// The settings being edited (from the session's when first shown).
    pub draft: Option<RunSettings>,
    /// Settings to play with, asked for by the Apply button (done by `gui::apply_ui`).
    pub apply: Option<RunSettings>,
}

/// The settings of a run the window can change (each restarts the run).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// A camera preset (empty: the scenario's camera).
    pub camera: String,
    /// Gaussian pixel noise (grey levels).
    pub noise_sigma: f32,
    pub odometry: crate::robot::OdometryNoise,
    pub detector: crate::vision::Backend,
}

/// One-click exports of the run so far, into `out/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Export {
    /// The match's JSON report as it stands (`rafsim match`'s format).
    Report,
    /// One TUM trajectory per localizer and the truth's.
    Trajectories,
    Screenshot,
}

impl PanelState {
    /// Whether a localizer is drawn.
    pub fn shown(&self, id: LocalizerId) -> bool {
        match self.compare {
            Some((a, b)) => id == a || id == b || id == LocalizerId::Truth,
            None => !self.hidden.contains(&id),
        }
    }
}

/// What the panels read of the run.
#[derive(SystemParam)]
pub struct RunView<'w> {
    pub(super) clock: Option<Res<'w, Clock>>,
    pub(super) physics: Option<Res<'w, Physics>>,
    pub(super) referee: Option<Res<'w, Referee>>,
    pub(super) estimates: Option<Res<'w, Estimates>>,
    pub(super) perception: Option<Res<'w, Perception>>,
    pub(super) telemetry: Option<Res<'w, Telemetry>>,
    pub(super) log: Option<Res<'w, EstimateLog>>,
    pub(super) driver: Option<Res<'w, Driver>>,
    pub(super) robot: Option<Res<'w, Robot>>,
    pub(super) field: Option<Res<'w, Field>>,
    pub(super) run: Option<Res<'w, MatchRun>>,
    pub(super) status: Option<Res<'w, RunStatus>>,
    pub(super) history: Option<Res<'w, History>>,
    pub(super) replayed: Option<Res<'w, Replayed>>,
    pub(super) setup: Option<Res<'w, crate::RunSetup>>,
    pub(super) wait: Option<Res<'w, crate::DriverWait>>,
}

/// The record of tick `tick` in records sorted by tick.
pub(super) fn record_at<T>(records: &[T], tick: u64, key: impl Fn(&T) -> u64) -> Option<&T> {
    records
        .binary_search_by_key(&tick, key)
        .ok()
        .map(|i| &records[i])
}

/// The estimates after tick `tick`.
pub fn estimates_at(log: &EstimateLog, tick: u64) -> Option<&EstimateRecord> {
    record_at(&log.records, tick, |r| r.tick)
}

pub(super) fn telemetry_at(t: &Telemetry, tick: u64) -> Option<&TickRecord> {
    record_at(&t.records, tick, |r| r.tick)
}

impl RunView<'_> {
    /// The tick shown: the timeline's, or now.
    pub(super) fn shown_tick(&self, ui: &UiState) -> Option<u64> {
        ui.scrub.or(self.clock.as_ref().map(|c| c.tick))
    }
}

/// The truth and each localizer's estimate (by name) at one tick.
pub(super) type Moment = (
    Pose2,
    Vec<(LocalizerId, Option<crate::localization::PoseEstimate>)>,
);

/// The robot's true pose at the tick shown: the timeline's (from the history), or now.
pub fn truth_shown(scrub: Option<u64>, history: &History, physics: &Physics) -> Pose2 {
    scrub
        .and_then(|t| history.at(t))
        .map_or_else(|| physics.robot_pose(), |r| r.truth)
}

/// Each localizer's estimate, by name, at the tick shown: the timeline's (from the log), or
/// the latest.
pub fn estimates_shown(
    scrub: Option<u64>,
    log: Option<&EstimateLog>,
    live: Option<&Estimates>,
) -> Vec<(LocalizerId, Option<crate::localization::PoseEstimate>)> {
    match (scrub, log, live) {
        (Some(t), Some(log), _) => estimates_at(log, t)
            .map(|r| {
                log.names
                    .iter()
                    .copied()
                    .zip(r.estimates.iter().copied())
                    .collect()
            })
            .unwrap_or_default(),
        (None, _, Some(est)) => est.0.iter().map(|e| (e.id, e.estimate)).collect(),
        _ => Vec::new(),
    }
}

/// Each localizer's estimate and the truth at the tick shown (the timeline's, or now).
pub(super) fn moment(v: &RunView, ui: &UiState) -> Option<Moment> {
    let truth = truth_shown(ui.scrub, v.history.as_deref()?, v.physics.as_deref()?);
    Some((
        truth,
        estimates_shown(ui.scrub, v.log.as_deref(), v.estimates.as_deref()),
    ))
}
