//! What the window plays ([`Session`]: the scenario, its localizers, the takeover switch) and how
//! it starts again: every restart builds the competition's own `MatchRun`.

use std::path::PathBuf;
use std::sync::Arc;

use bevy::prelude::*;

use super::panels;

use super::{GuiError, PlayError, PlayOptions};
use crate::competition::scenario::{self, Overrides, Prepared};
use crate::competition::takeover::{TakeoverSetup, TakeoverSwitch};
use crate::competition::{self, MatchRun, Record};
use crate::control::ControllerSetup;
use crate::localization::{LocalizerId, LocalizerSpec};

/// The free-play scenario: the level's field, a round, the autopilot (when asked) on the
/// analytic EKF with odometry beside it.
pub fn free_play_text(level: &std::path::Path, round: u8) -> String {
    format!(
        "(name: \"free play\", level: {:?}, round: {round}, driver: \"analytic-ekf\", \
         compare: [\"odometry\"])",
        level.display().to_string()
    )
}

/// What the window plays, and how to start it again.
#[derive(Resource)]
pub struct Session {
    /// The scenario's text and path (free play: generated).
    text: String,
    path: PathBuf,
    overrides: Overrides,
    pub prep: Arc<Prepared>,
    pub specs: Vec<LocalizerSpec>,
    pub replay: Option<Arc<Record>>,
    pub switch: Arc<TakeoverSwitch>,
    /// The localizers the autopilot can steer on, in the roster's order.
    pub steerable: Vec<LocalizerId>,
    /// What drives every attempt instead of the keyboard and the autopilot (`--bridge`).
    controller: Option<ControllerSetup>,
}

impl Session {
    pub(super) fn new(opts: &PlayOptions) -> Result<Self, PlayError> {
        let overrides = opts.overrides();
        let (text, path) = match (&opts.replay, &opts.scenario) {
            (Some(r), _) => (r.scenario_text.clone(), PathBuf::from(&r.scenario_path)),
            (None, Some(p)) => (
                crate::io::files::read_to_string(p)
                    .map_err(|e| PlayError::Input(format!("{}: {e}", p.display())))?,
                p.clone(),
            ),
            (None, None) => {
                let level = opts
                    .level
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("levels/robotatfactory4.ron"));
                // The page has no file system: its levels are found by name.
                #[cfg(not(target_arch = "wasm32"))]
                let level = std::fs::canonicalize(&level)
                    .map_err(|e| PlayError::Input(format!("{}: {e}", level.display())))?;
                (free_play_text(&level, 1), PathBuf::from("free-play.ron"))
            }
        };
        let overrides = match &opts.replay {
            Some(r) => r.overrides.clone(),
            None => overrides,
        };
        let prep = scenario::prepare(&text, &path, &overrides)
            .map_err(|e| PlayError::Input(e.to_string()))?;
        let specs = competition::localizer_specs(&prep, || {
            #[cfg(not(target_arch = "wasm32"))]
            return crate::model_store::ModelStore::user()
                .default_ml2(&prep.level, &|s| eprintln!("{s}"))
                .map(Arc::new);
            #[cfg(target_arch = "wasm32")]
            return super::web::model(&prep.level).map(Arc::new);
        })
        .map_err(|e| PlayError::Failed(e.to_string()))?;
        let steerable = prep.localizers.clone();
        let switch = TakeoverSwitch::new(opts.autopilot, prep.driver);
        Ok(Self {
            text,
            path,
            overrides,
            prep: Arc::new(prep),
            specs,
            replay: opts.replay.clone().map(Arc::new),
            switch,
            steerable,
            controller: opts.controller.clone(),
        })
    }

    /// Plays round `round` from now on (the same scenario otherwise).
    pub(super) fn set_round(&mut self, round: u8) -> Result<(), GuiError> {
        if self.replay.is_some() || self.prep.scenario.round == round {
            return Ok(());
        }
        self.prepare(Overrides {
            round: Some(round),
            ..self.overrides.clone()
        })
    }

    /// Plays with `overrides` from the next restart on, once the scenario accepts them.
    pub(super) fn prepare(&mut self, overrides: Overrides) -> Result<(), GuiError> {
        let prep = scenario::prepare(&self.text, &self.path, &overrides)?;
        self.overrides = overrides;
        self.prep = Arc::new(prep);
        Ok(())
    }

    /// The settings the run is played with (the scenario's unless changed in the window).
    pub fn settings(&self) -> panels::RunSettings {
        let s = &self.prep.scenario;
        panels::RunSettings {
            camera: self.overrides.camera.clone().unwrap_or_default(),
            noise_sigma: s.camera_noise.noise_sigma,
            odometry: self.prep.level.robot.odometry.clone(),
            detector: self.overrides.detector.unwrap_or_default(),
        }
    }

    /// Plays with `settings` from the next restart on (the scenario checks them as it checks
    /// the command line's). The ML localizers keep their model.
    pub(super) fn apply_settings(
        &mut self,
        settings: &panels::RunSettings,
    ) -> Result<(), GuiError> {
        if self.replay.is_some() {
            return Err(GuiError::Replay);
        }
        self.prepare(Overrides {
            camera: (!settings.camera.is_empty()).then(|| settings.camera.clone()),
            noise_sigma: Some(settings.noise_sigma),
            odometry: Some(settings.odometry.clone()),
            detector: Some(settings.detector),
            ..self.overrides.clone()
        })
    }

    /// A fresh match: its judge and its first attempt's setup.
    pub(super) fn start(&self) -> (MatchRun, crate::RunSetup) {
        let (run, mut setup) = MatchRun::new(
            self.prep.clone(),
            self.specs.clone(),
            self.replay.clone(),
            false,
        );
        if self.replay.is_some() {
            return (run, setup);
        }
        if let Some(c) = &self.controller {
            let run = run.with_controller(c.clone(), &mut setup);
            return (run, setup);
        }
        let takeover = TakeoverSetup {
            autopilot: self.prep.autopilot_setup(),
            switch: self.switch.clone(),
            truth: self.steerable.contains(&LocalizerId::Truth),
        };
        let run = run.with_controller(ControllerSetup::Custom(Arc::new(takeover)), &mut setup);
        (run, setup)
    }
}
