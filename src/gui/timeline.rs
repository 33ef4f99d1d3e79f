//! Looking back and asking "what if": the timeline's frame rendered again, and the localizers
//! run again over the run's [`History`] with other settings, drawn over the originals.
//!
//! Both are plain calls into `telemetry::history` (tested without a window); here they are only
//! scheduled. The rerun advances a few thousand ticks per frame on the main thread (no thread:
//! the browser build has none) and keeps following the run while it goes on, so the "what if"
//! estimates grow beside the live ones.

use std::sync::Arc;

use bevy::prelude::*;

use super::GuiError;
use super::controls::UiState;
use super::jobs::Background;
use crate::RunSetup;
use crate::field::Field;
use crate::localization::{EkfTuning, LocalizerId, LocalizerSpec, Roster};
use crate::ml::model::Model;
use crate::sim::{CameraFrame, CameraSensor, Clock};
use crate::telemetry::EstimateLog;
use crate::telemetry::history::{FrameRecord, History, Rerun, mean_errors};
use crate::vision::perception::FrameObservations;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<Replayed>()
        .init_resource::<WhatIf>()
        .init_resource::<crate::telemetry::history::History>()
        .add_systems(
            Update,
            (
                rerender.before(super::view::upload_frame),
                what_if.after(super::view::upload_frame),
            )
                .in_set(super::GuiSet::Update),
        );
}

/// The frame the timeline shows, rendered again from the history.
#[derive(Resource, Default)]
pub struct Replayed {
    pub frame: Option<Arc<CameraFrame>>,
    pub observations: Option<Arc<FrameObservations>>,
    /// The parts where they stood then (the 3D view shows them there).
    pub parts: Vec<crate::camera::scene::PartBox>,
}

/// Ticks the rerun runs per frame (the analytic EKF takes about a microsecond a tick, the ML
/// ones tens on a frame's markers: a few milliseconds a frame at most).
const RERUN_TICKS_PER_FRAME: usize = 4000;

/// The "what if" settings and the rerun they started.
#[derive(Resource)]
pub struct WhatIf {
    pub tuning: EkfTuning,
    /// Another model file for the ML localizers (empty: the run's own).
    pub model_path: String,
    /// Asked for by the panel's button.
    pub asked: bool,
    pub status: String,
    rerun: Option<Rerun>,
    /// The localizers' mean position error (m): the run's and the rerun's, by name.
    pub errors: Vec<(crate::localization::LocalizerId, Option<f64>, Option<f64>)>,
    /// The tick the errors were summed to.
    errors_at: u64,
    /// Render and detect every frame again ("what if the camera or the detector...").
    pub frames_again: bool,
    /// Pixel noise σ for the frames rendered again.
    pub noise_sigma: f32,
    /// The detector's sub-pixel corner refinement for the frames detected again.
    pub refine_corners: bool,
    /// The frames being rendered and detected again, on a thread (native only).
    frames_job: Option<Background<History>>,
    /// The history with its frames rendered and detected again (the rerun runs over it, and no
    /// longer follows the run).
    again: Option<Arc<History>>,
    /// The generation of the history the rerun began on (`History::generation`).
    generation: u64,
}

impl Default for WhatIf {
    fn default() -> Self {
        Self {
            tuning: EkfTuning::default(),
            model_path: String::new(),
            asked: false,
            status: String::new(),
            rerun: None,
            errors: Vec::new(),
            errors_at: 0,
            frames_again: false,
            noise_sigma: 0.0,
            refine_corners: true,
            frames_job: None,
            again: None,
            generation: 0,
        }
    }
}

impl WhatIf {
    /// The rerun's estimates so far.
    pub fn log(&self) -> Option<&EstimateLog> {
        self.rerun.as_ref().map(|r| &r.log)
    }

    pub fn clear(&mut self) {
        self.rerun = None;
        self.errors.clear();
        self.status.clear();
        self.frames_job = None;
        self.again = None;
    }

    /// The share of the frames rendered and detected again, while that runs.
    pub fn frames_progress(&self) -> Option<f32> {
        self.frames_job.as_ref().map(Background::progress)
    }

    /// The run's localizers with the settings asked for.
    fn roster(&self, setup: &RunSetup) -> Result<Roster, GuiError> {
        if !self.tuning.is_valid() {
            return Err(GuiError::Tuning(
                "the EKF's noise and gate must be finite and not negative",
            ));
        }
        let specs: Vec<LocalizerSpec> = match self.model_path.trim() {
            "" => setup.localizers.clone(),
            path => {
                let model = load_model(path)?;
                setup
                    .localizers
                    .iter()
                    .map(|s| s.with_model(&model))
                    .collect()
            }
        };
        Ok(Roster::tuned(
            &specs,
            &setup.level,
            setup.start_pose(),
            &self.tuning,
        ))
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn load_model(path: &str) -> Result<Arc<Model>, GuiError> {
    // The model's error names its file.
    Ok(Arc::new(Model::load(std::path::Path::new(path), None)?))
}

#[cfg(target_arch = "wasm32")]
fn load_model(path: &str) -> Result<Arc<Model>, GuiError> {
    Err(GuiError::NotInBrowser(format!(
        "{path}: no model files in the browser"
    )))
}

/// Renders the timeline's frame again when the tick it shows moves to another frame.
pub fn rerender(
    ui: Res<UiState>,
    history: Option<Res<History>>,
    camera: Option<ResMut<CameraSensor>>,
    field: Option<Res<Field>>,
    mut shown: ResMut<Replayed>,
) {
    let _cpu = super::dev_tools::span();
    let (Some(at), Some(history), Some(mut camera), Some(field)) =
        (ui.scrub, history, camera, field)
    else {
        if shown.frame.is_some() {
            *shown = Replayed::default();
        }
        return;
    };
    let Some(rec) = history.frame_at(at) else {
        *shown = Replayed::default();
        return;
    };
    if shown.frame.as_ref().is_some_and(|f| f.tick == rec.tick) {
        return;
    }
    *shown = render_again(&mut camera, &field, rec);
}

fn render_again(camera: &mut CameraSensor, field: &Field, rec: &FrameRecord) -> Replayed {
    let frame = camera.render(&field.scene, &rec.parts, &rec.robot_pose, rec.index);
    Replayed {
        frame: Some(Arc::new(CameraFrame {
            tick: rec.tick,
            time: rec.time,
            robot_pose: rec.robot_pose,
            frame,
        })),
        observations: rec.observations.clone(),
        parts: rec.parts.clone(),
    }
}

/// Starts the rerun asked for and advances it (it follows the run as it goes on).
#[allow(clippy::too_many_arguments)]
pub fn what_if(
    mut w: ResMut<WhatIf>,
    live: Option<Res<History>>,
    setup: Option<Res<RunSetup>>,
    log: Option<Res<EstimateLog>>,
    clock: Option<Res<Clock>>,
    field: Option<Res<Field>>,
    camera: Option<Res<CameraSensor>>,
    perception: Option<Res<crate::vision::perception::Perception>>,
) {
    let _cpu = super::dev_tools::span();
    let (Some(live), Some(setup)) = (live, setup) else {
        return;
    };
    if std::mem::take(&mut w.asked) && !ask(&mut w, &live, &setup, field, camera, perception) {
        return;
    }
    if !follow_new_run(&mut w, &live, &setup) || !frames_done(&mut w, &setup) {
        return;
    }
    let again = w.again.clone();
    let history: &History = again.as_deref().unwrap_or(&live);
    let Some(rerun) = &mut w.rerun else { return };
    if rerun.done(history) {
        return;
    }
    let done = rerun.step(history, RERUN_TICKS_PER_FRAME);
    let progress = rerun.progress(history);
    let tick = clock.map_or(0, |c| c.tick);
    // Following the run: the sums again twice a second of simulated time, not every frame.
    if done && !w.errors.is_empty() && tick < w.errors_at + 50 {
        return;
    }
    let Some(rerun) = &w.rerun else { return };
    let errors = errors_beside_the_runs(&rerun.log, log.as_deref(), history);
    w.errors = errors;
    w.errors_at = tick;
    w.status = if done && again.is_some() {
        format!(
            "what if: frames rendered and detected again, to tick {}",
            history.last_tick().unwrap_or(0)
        )
    } else if done {
        format!("what if: ran to tick {tick} (follows the run)")
    } else {
        format!("what if: {:.0} %", 100.0 * progress)
    };
}

/// The what-if asked for: checks its settings and starts it (over frames rendered again, or
/// over the run's own); false when it cannot start.
fn ask(
    w: &mut WhatIf,
    live: &History,
    setup: &RunSetup,
    field: Option<Res<Field>>,
    camera: Option<Res<CameraSensor>>,
    perception: Option<Res<crate::vision::perception::Perception>>,
) -> bool {
    let roster = w.roster(setup);
    w.clear();
    w.generation = live.generation;
    match roster {
        // The roster is built again once the frames are done: built now, it checks the
        // settings before the long job, not after.
        Ok(_) if w.frames_again => {
            match (field, camera, perception.as_ref().and_then(|p| p.vision())) {
                (Some(field), Some(camera), Some(vision)) => {
                    start_frames_job(w, live, &field, &camera, vision);
                }
                _ => w.status = "this run has no camera frames to detect again".into(),
            }
        }
        Ok(roster) => {
            w.rerun = Some(Rerun::new(roster));
            w.status = "running the localizers again...".into();
        }
        Err(e) => {
            w.status = e.to_string();
            return false;
        }
    }
    true
}

/// A restart or the next attempt (the history's next generation): a rerun over the live
/// history starts over on the new run; one over frames rendered again, which are of the
/// last run, ends (false).
fn follow_new_run(w: &mut WhatIf, live: &History, setup: &RunSetup) -> bool {
    if (w.rerun.is_some() || w.frames_job.is_some()) && w.generation != live.generation {
        w.generation = live.generation;
        if w.again.is_some() || w.frames_job.is_some() {
            w.clear();
            w.status = "a new run began: the what-if over the last one's frames ended".into();
            return false;
        }
        if let Ok(roster) = w.roster(setup) {
            w.rerun = Some(Rerun::new(roster));
            w.errors.clear();
        }
    }
    true
}

/// Frames rendered and detected again: the rerun starts on them once they are done (false
/// while they are not).
fn frames_done(w: &mut WhatIf, setup: &RunSetup) -> bool {
    if let Some(job) = &w.frames_job {
        let Some(h) = job.take() else {
            w.status = format!(
                "rendering and detecting every frame again: {:.0} %",
                100.0 * w.frames_progress().unwrap_or(0.0)
            );
            return false;
        };
        w.frames_job = None;
        w.again = Some(Arc::new(h));
        match w.roster(setup) {
            Ok(roster) => w.rerun = Some(Rerun::new(roster)),
            Err(e) => w.status = e.to_string(),
        }
    }
    true
}

/// Each of the rerun's localizers: the run's mean error and the what-if's.
fn errors_beside_the_runs(
    ours: &EstimateLog,
    theirs: Option<&EstimateLog>,
    history: &History,
) -> Vec<(LocalizerId, Option<f64>, Option<f64>)> {
    let names = ours.names.clone();
    let ours = mean_errors(ours, history);
    let theirs = theirs.map(|l| (mean_errors(l, history), l.names.clone()));
    names
        .iter()
        .zip(ours)
        .map(|(n, e)| {
            let run = theirs.as_ref().and_then(|(errs, ns)| {
                ns.iter()
                    .position(|m| m == n)
                    .and_then(|i| errs.get(i).copied().flatten())
            });
            (*n, run, e)
        })
        .collect()
}

/// Renders and detects every frame of the run so far again, with the settings asked for, on a
/// thread (the frames in parallel).
fn start_frames_job(
    w: &mut WhatIf,
    live: &History,
    field: &Field,
    camera: &CameraSensor,
    vision: &crate::vision::Vision,
) {
    let history = live.clone();
    let field = field.clone();
    let options = crate::camera::render::RenderOptions {
        noise_sigma: w.noise_sigma,
        ..camera.options.clone()
    };
    let mut vision = vision.clone();
    vision.params.corner_refinement = w.refine_corners;
    let spawned = Background::spawn("rafsim-what-if", move |share| {
        let total = history.frames.len().max(1) as f32;
        let cam = field.level.camera.clone();
        crate::sim::redetect(&history, &field, &cam, &options, &vision, &|n| {
            share(n as f32 / total);
        })
    });
    match spawned {
        Ok(job) => {
            w.frames_job = Some(job);
            w.status = "rendering and detecting every frame again...".into();
        }
        Err(e) => w.status = format!("could not start: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The what-if's model file, when it cannot be read: said once with its path (the model's
    /// error names the file; the panel said the path twice before the error was typed), and
    /// mended by training one.
    #[test]
    fn a_model_file_that_cannot_be_read_is_said_with_its_path_once() {
        let dir = crate::io::TempDir::new().unwrap();
        let path = dir.path().join("none.model");
        let e = load_model(path.to_str().unwrap()).unwrap_err();
        let said = e.to_string();
        assert!(
            said.starts_with(&format!("{}: cannot read: ", path.display())),
            "{said}"
        );
        assert_eq!(said.matches("none.model").count(), 1, "{said}");
        assert!(
            matches!(e, GuiError::Ml(ref m) if m.mended_by_making_again()),
            "{e:?}"
        );
    }

    /// Settings the EKF cannot take are refused before a rerun starts.
    #[test]
    fn tuning_out_of_range_is_refused() {
        let mut w = WhatIf::default();
        w.tuning.gate = f64::NAN;
        let level = std::sync::Arc::new(
            crate::level::load(std::path::Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/levels/robotatfactory4.ron"
            )))
            .unwrap(),
        );
        let Err(e) = w.roster(&RunSetup::new(level)) else {
            panic!("a NaN gate was taken");
        };
        assert!(matches!(e, GuiError::Tuning(_)), "{e:?}");
        assert_eq!(
            e.to_string(),
            "the EKF's noise and gate must be finite and not negative"
        );
    }
}
