//! A match: a scenario's attempts in its slot, run through the same `SimPlugin` app as every
//! other run (one app, restarted for each attempt by a new `RunSetup`), judged by the referee,
//! reported ([`super::report`]), recorded and replayed ([`Record`]).

use crate::math::det::DetMath;
use std::sync::Arc;

use bevy::app::{App, Plugin};
use bevy::prelude::{FixedUpdate, IntoScheduleConfigs, Mut, Resource, World, resource_exists};
use serde::{Deserialize, Serialize};

use super::report::{
    AttemptReport, ErrorSums, Expectation, MatchReport, PartFinal, Penalty, ScenarioInfo,
};
use super::scenario::{Overrides, Prepared};
use crate::competition::GameSetup;
use crate::competition::referee::Referee;
use crate::control::{CommandLog, ControllerSetup};
use crate::level::SlotKind;
use crate::localization::{Estimates, LocalizerId, LocalizerSpec, pose_error};
use crate::math::Pose2;
use crate::ml::MlError;
use crate::ml::model::Model;
use crate::physics::Physics;
use crate::sim::plugin::SimSet;
use crate::sim::{CameraSensor, Clock, RunSetup, RunStatus, SimConfig};
use crate::vision::Backend;

/// Ticks an attempt may take beyond its time limit before it is cut (the robot never asks the
/// server, so the clock never starts).
const SLACK_S: f64 = 60.0;

/// How a match is run; nothing here changes its results.
pub struct Options<'a> {
    /// Real-time factor: `Some(1.0)` paces the match at real time; `None` runs flat out.
    pub speed: Option<f64>,
    /// Called every few hundred ticks with (attempt, simulated seconds, score).
    pub progress: &'a dyn Fn(u32, f64, u32),
    /// Keep every localizer's trajectory (for TUM files).
    pub trajectories: bool,
    /// Play these recorded attempts back instead of the autopilot.
    pub replay: Option<&'a Record>,
    /// Every attempt driven by this instead of the scenario's autopilot (a team's program over
    /// the bridge).
    pub controller: Option<crate::control::ControllerSetup>,
}

impl Default for Options<'_> {
    /// Flat out, silent, no trajectories, the scenario's own driving.
    fn default() -> Self {
        Self {
            speed: None,
            progress: &|_, _, _| {},
            trajectories: false,
            replay: None,
            controller: None,
        }
    }
}

/// One localizer's (or the truth's) poses over an attempt: (time, pose).
pub type Trajectory = (LocalizerId, Vec<(f64, Pose2)>);

/// What a match gives: the report, and per attempt its commands and trajectories.
pub struct Outcome {
    pub report: MatchReport,
    pub record: Record,
    pub trajectories: Vec<Vec<Trajectory>>,
}

/// A recorded match: the scenario (text and path), the overrides, and per attempt its seed,
/// clock start and every tick's command. `rafsim replay` turns it back into the same report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub format: String,
    pub version: u32,
    pub scenario_path: String,
    pub scenario_text: String,
    /// FNV-1a (hex) of the level file's bytes: a replay refuses a level changed since.
    pub level_fnv: String,
    pub overrides: Overrides,
    pub attempts: Vec<RecordedAttempt>,
}

/// FNV-1a (hex) of a prepared scenario's level file, as it is on disk now.
pub fn level_fnv(prep: &Prepared) -> String {
    let bytes = crate::io::files::read(&prep.level.path).unwrap_or_default();
    format!("{:016x}", crate::io::fnv1a(bytes))
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedAttempt {
    pub seed: u64,
    pub clock_start: Option<u64>,
    pub commands: CommandLog,
}

pub const RECORD_FORMAT: &str = "rafsim-replay";

/// The localizers of a prepared scenario as specs, the ML ones on the model `model` gives (asked
/// for only when one of them needs it: the application finds it, e.g. in its
/// [`crate::model_store::ModelStore`]).
pub fn localizer_specs(
    prep: &Prepared,
    model: impl FnOnce() -> Result<Arc<Model>, MlError>,
) -> Result<Vec<LocalizerSpec>, MlError> {
    let ids = &prep.localizers;
    let model = if ids.iter().any(|l| l.needs_model()) {
        Some(model()?)
    } else {
        None
    };
    ids.iter()
        .map(|&l| LocalizerSpec::of(l, model.as_ref()))
        .collect()
}

/// The setup of attempt `k` of a prepared scenario.
pub fn attempt_setup(
    prep: &Prepared,
    specs: &[LocalizerSpec],
    k: u32,
    time_limit: f64,
    replay: Option<&RecordedAttempt>,
) -> RunSetup {
    let s = &prep.scenario;
    let seed = replay.map_or(s.seed.wrapping_add(u64::from(k)), |r| r.seed);
    let render = crate::camera::render::RenderOptions {
        gain: s.camera_noise.gain,
        blur_sigma: s.camera_noise.blur_sigma,
        noise_sigma: s.camera_noise.noise_sigma,
        ..Default::default()
    };
    let config = SimConfig {
        seed,
        camera_hz: s.camera_hz,
        render,
        ..SimConfig::default()
    };
    let mut rules = s.rules.clone();
    rules.time_limit = time_limit;
    let game = GameSetup {
        round: s.round,
        rules,
        mix: prep.mix.clone(),
        clock_start: replay.and_then(|r| r.clock_start),
    };
    let mut setup = RunSetup::new(prep.level.clone())
        .with_config(config)
        .with_game(game);
    setup.localizers = specs.to_vec();
    let needs_camera = specs
        .iter()
        .any(|l| !matches!(l, LocalizerSpec::Truth | LocalizerSpec::Odometry));
    setup.vision = needs_camera.then_some(prep.overrides.detector.unwrap_or(Backend::Rust));
    setup.controller = match replay {
        Some(r) => ControllerSetup::Replay(Arc::new(r.commands.clone())),
        None => ControllerSetup::Custom(Arc::new(prep.autopilot_setup())),
    };
    let hz = f64::from(setup.config.tick_hz);
    setup.max_ticks = Some(((time_limit + s.rules.start_delay + SLACK_S) * hz).ceil() as u64);
    setup
}

/// A match in progress in an app: the judge of its attempts. [`MatchPlugin`]'s system runs in
/// `SimSet::Watch` after every tick: it keeps the attempt's error sums and trajectories, and when
/// the attempt ends it reports it and inserts the next attempt's [`RunSetup`] (which restarts the
/// run in the next update, the same path as every restart) or, when the slot is over, the match's
/// [`Outcome`]. The headless loop ([`run`]) and the window drive the very same resource: one
/// update per tick, or as many ticks per frame as the frame's time holds.
#[derive(Resource)]
pub struct MatchRun {
    prep: Arc<Prepared>,
    specs: Vec<LocalizerSpec>,
    replay: Option<Arc<Record>>,
    trajectories: bool,
    count: u32,
    slot_used: f64,
    attempts: Vec<AttemptReport>,
    recorded: Vec<RecordedAttempt>,
    all_trajectories: Vec<Vec<Trajectory>>,
    watch: AttemptWatch,
    outcome: Option<Outcome>,
    /// Every attempt's controller instead of the autopilot (the window's takeover).
    controller: Option<ControllerSetup>,
}

impl MatchRun {
    /// The match and the setup of its first attempt (insert both into the app).
    pub fn new(
        prep: Arc<Prepared>,
        specs: Vec<LocalizerSpec>,
        replay: Option<Arc<Record>>,
        trajectories: bool,
    ) -> (Self, RunSetup) {
        let count = replay
            .as_ref()
            .map_or(prep.scenario.attempts, |r| r.attempts.len() as u32);
        let setup = attempt_setup(
            &prep,
            &specs,
            0,
            prep.scenario.rules.time_limit,
            replay.as_ref().and_then(|r| r.attempts.first()),
        );
        let watch = AttemptWatch::new(0, setup.config.seed);
        let run = Self {
            prep,
            specs,
            replay,
            trajectories,
            count,
            slot_used: 0.0,
            attempts: Vec::new(),
            recorded: Vec::new(),
            all_trajectories: Vec::new(),
            watch,
            outcome: None,
            controller: None,
        };
        (run, setup)
    }

    /// Every attempt driven by `controller` instead of the scenario's autopilot; `setup` (the
    /// first attempt's, from [`Self::new`]) changed to match.
    pub fn with_controller(mut self, controller: ControllerSetup, setup: &mut RunSetup) -> Self {
        setup.controller = controller.clone();
        self.controller = Some(controller);
        self
    }

    /// The attempt being played (0-based).
    pub fn attempt(&self) -> u32 {
        self.watch.k
    }

    /// The attempts reported so far.
    pub fn attempts(&self) -> &[AttemptReport] {
        &self.attempts
    }

    /// Ticks of the attempts reported so far.
    pub fn ticks_reported(&self) -> u64 {
        self.attempts.iter().map(|a| a.ticks).sum()
    }

    /// Ticks the whole match has run: the reported attempts', and the current attempt's once it
    /// has ticked (`clock` is the run's clock; before a new attempt's first tick it is still the
    /// last attempt's, already counted).
    pub fn ticks_run(&self, clock: &Clock) -> u64 {
        let current = if self.watch.first { 0 } else { clock.tick };
        self.ticks_reported() + current
    }

    /// The match's result, once its last attempt has ended.
    pub fn outcome(&self) -> Option<&Outcome> {
        self.outcome.as_ref()
    }

    pub fn take_outcome(&mut self) -> Option<Outcome> {
        self.outcome.take()
    }

    /// After a tick: watch it; at the attempt's end, report it and set up what comes next.
    fn after_tick(&mut self, world: &mut World) {
        if self.outcome.is_some() {
            return;
        }
        self.watch.observe(world, self.trajectories);
        if world.resource::<RunStatus>().ended.is_none() {
            return;
        }
        let (report, rec, traj) =
            std::mem::replace(&mut self.watch, AttemptWatch::new(0, 0)).finish(world);
        let k = report.attempt;
        // Rounds 2 and 3: the next attempt starts at least `attempt_gap` after this one.
        let s = &self.prep.scenario;
        let gap = if s.round >= 2 {
            s.rules.attempt_gap
        } else {
            0.0
        };
        self.slot_used += report.run_time.max(gap);
        let complete = report.score == report.max_score;
        self.recorded.push(rec);
        self.all_trajectories.push(traj);
        self.attempts.push(report);
        let left = s.rules.time_limit - self.slot_used;
        // A complete attempt leaves nothing to improve but time, and the autopilot is
        // deterministic.
        let more = k + 1 < self.count && left > 0.0 && !(complete && self.replay.is_none());
        if more {
            let replay = self
                .replay
                .as_ref()
                .and_then(|r| r.attempts.get(k as usize + 1));
            let mut setup = attempt_setup(&self.prep, &self.specs, k + 1, left, replay);
            if let Some(c) = &self.controller {
                setup.controller = c.clone();
            }
            self.watch = AttemptWatch::new(k + 1, setup.config.seed);
            world.insert_resource(setup);
        } else {
            self.outcome = Some(judge(
                &self.prep,
                self.attempts.clone(),
                std::mem::take(&mut self.recorded),
                std::mem::take(&mut self.all_trajectories),
            ));
        }
    }

    /// The match's report as it stands: the outcome's once it has ended; before, the attempts
    /// so far and the current one cut where it is (its `end` is `none`).
    pub fn report_so_far(&self, world: &World) -> MatchReport {
        if let Some(o) = &self.outcome {
            return o.report.clone();
        }
        let mut attempts = self.attempts.clone();
        // The current attempt, once it has ticked (or, before any, as it stands).
        let started = !self.watch.first && world.contains_resource::<Referee>();
        if started || attempts.is_empty() {
            attempts.push(self.watch.clone().finish(world).0);
        }
        judge(&self.prep, attempts, Vec::new(), Vec::new()).report
    }
}

/// The match's report and record from its attempts.
fn judge(
    prep: &Prepared,
    attempts: Vec<AttemptReport>,
    recorded: Vec<RecordedAttempt>,
    trajectories: Vec<Vec<Trajectory>>,
) -> Outcome {
    let s = &prep.scenario;
    let best = super::report::best_attempt(&attempts);
    let b = &attempts[best];
    let mut expectations = Vec::new();
    if let Some(min) = s.expect.min_score {
        expectations.push(Expectation {
            what: format!("score >= {min}"),
            value: f64::from(b.score),
            held: b.score >= min,
        });
    }
    if let Some(max) = s.expect.max_run_time {
        expectations.push(Expectation {
            what: format!("run time <= {max} s"),
            value: b.total_time,
            held: b.score > 0 && b.total_time <= max,
        });
    }
    for (name, max) in &s.expect.max_mean_position_error {
        let value = b
            .localizers
            .iter()
            .find(|l| l.name.name() == name)
            .map_or(f64::INFINITY, |l| l.mean_position_error_m);
        expectations.push(Expectation {
            what: format!("{name} mean position error <= {max} m"),
            value,
            held: value <= *max,
        });
    }
    let report = MatchReport {
        format: "rafsim-match-report",
        version: 1,
        scenario: ScenarioInfo {
            name: s.name.clone(),
            file: prep.path.display().to_string(),
            level: prep.level.level.name.clone(),
            round: s.round,
            mix: prep.mix.clone(),
            seed: s.seed,
            driver: prep.driver,
            localizers: prep.localizers.clone(),
            camera: prep.level.camera.name.clone(),
            camera_hz: s.camera_hz,
            noise_sigma: s.camera_noise.noise_sigma,
            odometry: prep.level.robot.odometry.clone(),
            detector: prep.overrides.detector.unwrap_or_default(),
            time_limit: s.rules.time_limit,
            processing_delay: s.rules.processing_delay,
        },
        best_attempt: best,
        score: b.score,
        max_score: b.max_score,
        total_time: b.total_time,
        parts_in_outgoing: b.parts_in_outgoing,
        passed: expectations.iter().all(|e| e.held),
        expectations,
        attempts,
    };
    Outcome {
        report,
        record: Record {
            format: RECORD_FORMAT.into(),
            version: 1,
            scenario_path: prep.path.display().to_string(),
            scenario_text: prep.text.clone(),
            level_fnv: level_fnv(prep),
            overrides: prep.overrides.clone(),
            attempts: recorded,
        },
        trajectories,
    }
}

/// Judges matches: add it to an app that plays a [`MatchRun`] (the headless `run` adds it when
/// it is missing; the window adds it at build).
pub struct MatchPlugin;

impl Plugin for MatchPlugin {
    fn build(&self, app: &mut App) {
        install_judge(app);
    }
}

/// Marks an app whose `FixedUpdate` has the judge.
#[derive(Resource)]
struct JudgeInstalled;

/// Adds the judge's system once (plugins cannot be added to a running app; systems can).
fn install_judge(app: &mut App) {
    if app.world().contains_resource::<JudgeInstalled>() {
        return;
    }
    app.insert_resource(JudgeInstalled).add_systems(
        FixedUpdate,
        judge_match
            .run_if(resource_exists::<MatchRun>)
            .in_set(SimSet::Watch),
    );
}

fn judge_match(world: &mut World) {
    world.resource_scope(|world, mut run: Mut<MatchRun>| run.after_tick(world));
}

/// A prepared scenario's match with the localizers `specs` in a fresh headless app (`extra` adds
/// to the app before it starts: a UDP factory server): what `rafsim match` and each pair of a
/// sweep play.
pub fn play(
    prep: &Prepared,
    specs: &[LocalizerSpec],
    opts: &Options,
    extra: impl FnOnce(&mut App),
) -> Outcome {
    let first = attempt_setup(
        prep,
        specs,
        0,
        prep.scenario.rules.time_limit,
        opts.replay.and_then(|r| r.attempts.first()),
    );
    let mut app = crate::headless_app_with(first, extra);
    play_in(&mut app, prep, specs, opts)
}

/// Runs every attempt of the scenario in `app` (a headless app started on any setup) and
/// judges: the [`MatchRun`] driven one update (one tick) at a time.
pub fn play_in(app: &mut App, prep: &Prepared, specs: &[LocalizerSpec], opts: &Options) -> Outcome {
    install_judge(app);
    let (mut run, mut setup) = MatchRun::new(
        Arc::new(prep.clone()),
        specs.to_vec(),
        opts.replay.map(|r| Arc::new(r.clone())),
        opts.trajectories,
    );
    if let Some(c) = &opts.controller {
        run = run.with_controller(c.clone(), &mut setup);
    }
    let mut dt = setup.config.dt();
    app.world_mut().insert_resource(run);
    // A new setup restarts the run; the update that does so also runs its first tick.
    app.world_mut().insert_resource(setup);
    let mut attempt = 0;
    // Real time counts from an attempt's first tick (a program over the bridge may have taken
    // its time to connect before it).
    let mut began = None;
    loop {
        app.update();
        let started = *began.get_or_insert_with(bevy::platform::time::Instant::now);
        let w = app.world();
        let run = w.resource::<MatchRun>();
        if run.outcome.is_some() {
            break;
        }
        if run.attempt() != attempt {
            attempt = run.attempt();
            began = None;
            dt = w.resource::<RunSetup>().config.dt();
            continue;
        }
        let clock = *w.resource::<Clock>();
        if clock.tick.is_multiple_of(200) {
            (opts.progress)(attempt, clock.time(), w.resource::<Referee>().score);
        }
        if let Some(speed) = opts.speed {
            let due = std::time::Duration::from_secs_f64(clock.tick as f64 * dt / speed);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
    }
    let mut run = app
        .world_mut()
        .remove_resource::<MatchRun>()
        .expect("the match is in the app");
    run.take_outcome().expect("the match has ended")
}

/// One attempt under watch: its localizers' error sums and trajectories, tick by tick.
#[derive(Clone)]
struct AttemptWatch {
    k: u32,
    seed: u64,
    sums: Vec<ErrorSums>,
    traj: Vec<Trajectory>,
    first: bool,
    incoming: String,
}

impl AttemptWatch {
    fn new(k: u32, seed: u64) -> Self {
        Self {
            k,
            seed,
            sums: Vec::new(),
            traj: Vec::new(),
            first: true,
            incoming: String::new(),
        }
    }

    fn observe(&mut self, w: &World, trajectories: bool) {
        let clock = *w.resource::<Clock>();
        let truth = w.resource::<Physics>().robot_pose();
        // The report's error sums and trajectories are the estimators'; the truth is what they
        // are measured against.
        let estimators = w.resource::<Estimates>().estimators();
        let frame = w
            .resource::<CameraSensor>()
            .latest
            .as_ref()
            .is_some_and(|f| f.tick == clock.tick);
        // The roster's names, from the first tick's estimates (once: a run of the truth alone
        // has no error sums, and its trajectory must not start over every tick).
        if std::mem::take(&mut self.first) {
            self.sums = estimators.iter().map(|e| ErrorSums::new(e.id)).collect();
            if trajectories {
                self.traj = std::iter::once(LocalizerId::Truth)
                    .chain(self.sums.iter().map(|s| s.name))
                    .map(|n| (n, Vec::new()))
                    .collect();
            }
        }
        for (sum, e) in self.sums.iter_mut().zip(estimators.iter()) {
            if let Some(p) = e.estimate {
                sum.add(pose_error(&p.pose, &truth));
                if frame {
                    sum.frame(p.fix);
                }
            } else if frame {
                sum.frame(false);
            }
        }
        if trajectories {
            let t = clock.time();
            self.traj[0].1.push((t, truth));
            for (tr, e) in self.traj[1..].iter_mut().zip(estimators.iter()) {
                if let Some(p) = e.estimate {
                    tr.1.push((t, p.pose));
                }
            }
        }
        if self.incoming.is_empty() {
            self.incoming = w.resource::<Referee>().letters(&[SlotKind::Incoming]);
        }
    }

    fn finish(self, w: &World) -> (AttemptReport, RecordedAttempt, Vec<Trajectory>) {
        let (k, seed, sums, incoming) = (self.k, self.seed, self.sums, self.incoming);
        let clock = *w.resource::<Clock>();
        let referee = w.resource::<Referee>();
        let physics = w.resource::<Physics>();
        let status = *w.resource::<RunStatus>();
        let penalties: Vec<Penalty> = referee
            .penalties(physics)
            .into_iter()
            .map(|(what, seconds)| Penalty { what, seconds })
            .collect();
        let run_time = referee.run_time(clock.tick);
        let total_time = run_time + penalties.iter().map(|p| p.seconds).sum::<f64>();
        let poses = physics.part_poses();
        let parts: Vec<PartFinal> = referee
            .parts
            .iter()
            .zip(&poses)
            .enumerate()
            .map(|(i, (r, p))| PartFinal {
                part: i,
                initial: r.initial,
                kind: r.kind,
                scored: r.scored,
                x: p.centre.x,
                y: p.centre.y,
                z: p.centre.z,
                yaw_deg: crate::math::yaw_of(&p.rotation).to_degrees(),
                tilt_deg: p.rotation.z_axis.z.clamp(-1.0, 1.0).det_acos().to_degrees(),
                slot: referee
                    .slot_at(p.centre.x, p.centre.y)
                    .map(|s| s.name.clone()),
                held: physics.held() == Some(i),
            })
            .collect();
        let robot = physics.robot_pose();
        let mut state = format!(
            "{:x} {:x} {:x} {}",
            robot.x.to_bits(),
            robot.y.to_bits(),
            robot.theta.to_bits(),
            referee.score
        );
        for (p, pose) in referee.parts.iter().zip(&poses) {
            state += &format!(
                " {:?} {:x} {:x} {:x}",
                p.kind,
                pose.centre.x.to_bits(),
                pose.centre.y.to_bits(),
                pose.centre.z.to_bits()
            );
        }
        let report = AttemptReport {
            attempt: k,
            seed,
            incoming,
            score: referee.score,
            max_score: referee.max_score,
            run_time,
            penalties,
            total_time,
            parts_in_outgoing: referee.parts_in_outgoing(),
            robot_final: super::report::FinalPose {
                x: robot.x,
                y: robot.y,
                theta_deg: robot.theta.to_degrees(),
            },
            end: status.ended.map_or("none".into(), |e| format!("{e:?}")),
            ticks: clock.tick,
            clock_start_tick: referee.clock_start,
            false_start: referee.false_start,
            started_inside_start_area: referee.started_inside,
            events: referee.events.clone(),
            parts,
            localizers: sums.iter().map(ErrorSums::finish).collect(),
            final_state_hash: format!("{:016x}", crate::io::fnv1a(state.bytes())),
            program: w
                .get_resource::<crate::sim::Driver>()
                .and_then(|d| d.controller.program()),
        };
        let rec = RecordedAttempt {
            seed,
            clock_start: referee.clock_start,
            commands: w.resource::<CommandLog>().clone(),
        };
        (report, rec, self.traj)
    }
}

/// TUM trajectory text: `timestamp tx ty tz qx qy qz qw` per line (evo's format).
pub fn tum(poses: &[(f64, Pose2)]) -> String {
    let mut s = String::with_capacity(poses.len() * 64);
    for (t, p) in poses {
        let (sz, cz) = (p.theta / 2.0).det_sin_cos();
        s += &format!(
            "{t:.6} {:.6} {:.6} 0.000000 0.000000 0.000000 {sz:.9} {cz:.9}\n",
            p.x, p.y
        );
    }
    s
}

/// Writes each trajectory as `{dir}/{name}.tum` ([`tum`]), the folder made first: what
/// `rafsim match --trajectories` and the window's export write. Says which file failed.
#[cfg(not(target_arch = "wasm32"))]
pub fn write_tum(
    dir: &std::path::Path,
    trajectories: &[Trajectory],
) -> Result<(), crate::io::WriteError> {
    use crate::io::WriteError;
    std::fs::create_dir_all(dir).map_err(|e| WriteError::new(dir, e))?;
    for (name, poses) in trajectories {
        let path = dir.join(format!("{name}.tum"));
        crate::io::write_atomic(&path, tum(poses).as_bytes())
            .map_err(|e| WriteError::file(&path, e))?;
    }
    Ok(())
}

/// Reads a record, checking its format and its scenario.
pub fn read_record(path: &std::path::Path) -> Result<Record, crate::io::FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::io::FileError::io(path, &e))?;
    let rec: Record = serde_json::from_str(&text).map_err(|e| {
        crate::io::FileError::invalid(path, e.line().max(1), e.column().max(1), e.to_string())
    })?;
    if rec.format != RECORD_FORMAT || rec.version != 1 {
        return Err(crate::io::FileError::invalid(
            path,
            1,
            1,
            format!(
                "not a rafsim replay of version 1 (format `{}`, version {})",
                rec.format, rec.version
            ),
        ));
    }
    if rec.attempts.is_empty() {
        return Err(crate::io::FileError::invalid(
            path,
            1,
            1,
            "the replay has no attempts",
        ));
    }
    Ok(rec)
}

/// Loads a match from a record: the scenario from its own text, as recorded.
pub fn prepare_replay(rec: &Record) -> Result<Prepared, crate::io::FileError> {
    let prep = super::scenario::prepare(
        &rec.scenario_text,
        std::path::Path::new(&rec.scenario_path),
        &rec.overrides,
    )?;
    let now = level_fnv(&prep);
    if now != rec.level_fnv {
        return Err(crate::io::FileError::invalid(
            &prep.level.path,
            1,
            1,
            format!(
                "the level changed since the record was made (FNV-1a {} then, {now} now): \
                 the replay would not be the recorded match",
                rec.level_fnv
            ),
        ));
    }
    Ok(prep)
}
