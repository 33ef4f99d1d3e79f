//! A run of the simulation: what it is made from ([`RunSetup`]), its state, and one tick as plain
//! phase functions over that state, in a fixed order: input → drive → physics → referee →
//! sensors → perception → localization → telemetry. [`Sim`] runs a whole tick without an `App`;
//! [`plugin::SimPlugin`] runs the same functions as Bevy systems in `FixedUpdate` and rebuilds the
//! run's state whenever its `RunSetup` changes. Either way a run is a pure function of its setup.

pub mod plugin;

use std::sync::Arc;

use bevy::prelude::{Message, Resource};
use serde::{Deserialize, Serialize};

use crate::camera::render::{Frame, RenderOptions, Renderer};
use crate::camera::scene::{PartBox, Scene};
use crate::competition::GameSetup;
use crate::competition::factory::FactoryDesk;
use crate::competition::referee::{Finish, Referee};
use crate::control::{CommandLog, ControlInput, Controller, ControllerSetup, Teleop};
use crate::field::{Field, part_boxes};
use crate::level::{LoadedLevel, PartKind, PartSpawn, SlotKind};
use crate::localization::{Estimates, LocalizerId, LocalizerSpec, Roster, TickInput};
use crate::math::Pose2;
use crate::ml::features::MarkerPose;
use crate::physics::Physics;
use crate::robot::odometry::{Encoders, Odometry};
use crate::robot::route::Route;
use crate::robot::{DriveCommand, RobotConfig, WheelState};
use crate::telemetry::history::{FrameRecord, History, InputRecord};
use crate::telemetry::{EstimateLog, Telemetry, TickRecord};
use crate::vision::perception::{FrameObservations, Perception};
use crate::vision::{Backend, Vision};

/// How a run is clocked and seeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Resource)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Fixed ticks per second (physics, drive, odometry).
    pub tick_hz: u32,
    /// Camera frames per second; 0 turns the camera off.
    pub camera_hz: u32,
    /// Root seed: each random stream derives its own seed from it.
    pub seed: u64,
    pub render: RenderOptions,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            tick_hz: 100,
            camera_hz: 30,
            seed: 0,
            render: RenderOptions::default(),
        }
    }
}

/// The random streams of a run, one per purpose, each seeded from the root seed.
#[derive(Debug, Clone, Copy)]
pub enum Stream {
    Odometry = 1,
    PixelNoise = 2,
    /// The referee's draws (the parts' order over the incoming slots).
    Referee = 3,
}

impl SimConfig {
    pub fn dt(&self) -> f64 {
        1.0 / f64::from(self.tick_hz)
    }

    /// A seed for `stream`, decorrelated from the others (SplitMix64 of root and stream).
    pub fn stream_seed(&self, stream: Stream) -> u64 {
        let mut z = self.seed ^ (stream as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Everything a run is made from. In an app, inserting it starts a run and changing it (or
/// marking it changed) restarts the run from it; [`Sim::new`] builds the same run without an app.
#[derive(Debug, Clone, Resource)]
pub struct RunSetup {
    pub level: Arc<LoadedLevel>,
    pub config: SimConfig,
    /// Where the robot starts; `None`: the controller's own start (a route's), else the level's.
    pub start: Option<Pose2>,
    pub controller: ControllerSetup,
    /// The detector that turns camera frames into observations; `None` runs no perception
    /// (frames are still rendered while the camera is on).
    pub vision: Option<Backend>,
    /// The localizers run side by side, in this order.
    pub localizers: Vec<LocalizerSpec>,
    /// The run ends after this many ticks even if the controller is not finished.
    pub max_ticks: Option<u64>,
    /// A match: the referee, the rules and the round's parts (instead of the level's parts).
    pub game: Option<GameSetup>,
}

impl RunSetup {
    /// A run on `level` with the default config, driven from outside ([`Teleop`]), no perception
    /// and no localizers.
    pub fn new(level: Arc<LoadedLevel>) -> Self {
        Self {
            level,
            config: SimConfig::default(),
            start: None,
            controller: ControllerSetup::Teleop,
            vision: None,
            localizers: Vec::new(),
            max_ticks: None,
            game: None,
        }
    }

    /// A match of `game` on this run.
    pub fn with_game(mut self, game: GameSetup) -> Self {
        self.game = Some(game);
        self
    }

    /// The parts a run starts with: the level's, or the match's mix in an order over the
    /// incoming slots drawn from the run's seed (a Fisher–Yates shuffle on the referee's
    /// stream), as a referee would lay them out.
    pub fn part_spawns(&self) -> Vec<PartSpawn> {
        let Some(game) = &self.game else {
            return self.level.level.parts.clone();
        };
        use rand::{RngExt, SeedableRng};
        let mut kinds: Vec<PartKind> = game.mix.clone();
        let mut rng =
            rand_chacha::ChaCha8Rng::seed_from_u64(self.config.stream_seed(Stream::Referee));
        for i in (1..kinds.len()).rev() {
            let j = rng.random_range(0..=i);
            kinds.swap(i, j);
        }
        self.level
            .level
            .slots
            .iter()
            .filter(|s| s.kind == SlotKind::Incoming)
            .zip(kinds)
            .map(|(s, kind)| PartSpawn {
                slot: s.name.clone(),
                kind,
            })
            .collect()
    }

    pub fn with_config(mut self, config: SimConfig) -> Self {
        self.config = config;
        self
    }

    pub fn with_route(mut self, route: Route) -> Self {
        self.controller = ControllerSetup::Route(route);
        self
    }

    pub fn with_start(mut self, start: Pose2) -> Self {
        self.start = Some(start);
        self
    }

    /// Perception with `backend` and these localizers side by side.
    pub fn with_localizers(mut self, backend: Backend, localizers: Vec<LocalizerSpec>) -> Self {
        self.vision = Some(backend);
        self.localizers = localizers;
        self
    }

    /// The pose the robot starts from.
    pub fn start_pose(&self) -> Pose2 {
        self.start
            .or_else(|| self.controller.start())
            .unwrap_or_else(|| self.level.level.start_pose.into())
    }
}

/// The fixed-step clock: tick n is the state after n steps, at time n · dt.
#[derive(Debug, Clone, Copy, Default, Resource)]
pub struct Clock {
    pub tick: u64,
    pub tick_hz: u32,
}

impl Clock {
    pub fn time(&self) -> f64 {
        self.tick as f64 / f64::from(self.tick_hz)
    }

    pub fn dt(&self) -> f64 {
        1.0 / f64::from(self.tick_hz)
    }
}

/// The robot's own state: what it is commanded, what its wheels do, what its encoders count.
#[derive(Debug, Clone, Resource)]
pub struct Robot {
    pub config: RobotConfig,
    pub command: DriveCommand,
    pub wheels: WheelState,
    pub encoders: Encoders,
    /// Whether the magnet holds a part (its current sense).
    pub holding: bool,
}

/// The run's controller, and whether its setup lets it see the truth.
#[derive(Resource)]
pub struct Driver {
    pub controller: Box<dyn Controller>,
    pub sees_truth: bool,
}

impl Driver {
    pub fn new(setup: &ControllerSetup, level: &Arc<LoadedLevel>) -> Self {
        Self {
            controller: setup.build(level),
            sees_truth: setup.sees_truth(),
        }
    }
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum RunEnd {
    /// The controller has nothing left to do and the robot has come to rest.
    ControllerDone,
    /// [`RunSetup::max_ticks`] reached.
    TickLimit,
    /// The match is complete: every part at the end of its chain.
    MatchComplete,
    /// The match's time limit passed.
    TimeLimit,
    /// The controller can drive no more: an external program exited, broke the protocol or
    /// stopped answering ([`crate::control::Controller::failure`]).
    ControllerFailed,
}

/// Whether the run has ended, checked after each tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Resource)]
pub struct RunStatus {
    pub ended: Option<RunEnd>,
}

/// A frame from the robot's camera, with the true pose it was taken from.
#[derive(Debug, Clone)]
pub struct CameraFrame {
    pub tick: u64,
    pub time: f64,
    pub robot_pose: Pose2,
    pub frame: Frame,
}

/// Published on every new camera frame.
#[derive(Debug, Clone, Message)]
pub struct FrameCaptured(pub Arc<CameraFrame>);

/// The camera sensor: renderer, rate, and the latest frame.
#[derive(Resource)]
pub struct CameraSensor {
    pub renderer: Renderer,
    pub camera_hz: u32,
    pub options: RenderOptions,
    pub latest: Option<Arc<CameraFrame>>,
    frames_taken: u64,
}

impl CameraSensor {
    pub fn new(level: &LoadedLevel, cfg: &SimConfig) -> Self {
        let mut options = cfg.render.clone();
        options.noise_seed = cfg.stream_seed(Stream::PixelNoise);
        Self {
            renderer: Renderer::new(&level.camera),
            camera_hz: cfg.camera_hz,
            options,
            latest: None,
            frames_taken: 0,
        }
    }

    /// Frame number `index` of the run, taken from `pose` with the parts at `parts`: the sensor's
    /// frames are this, so a frame rendered again from the same inputs is the same frame.
    pub fn render(&mut self, scene: &Scene, parts: &[PartBox], pose: &Pose2, index: u64) -> Frame {
        self.renderer
            .render(scene, parts, pose, &frame_options(&self.options, index))
    }

    /// Frames taken so far (the next frame's index).
    pub fn frames_taken(&self) -> u64 {
        self.frames_taken
    }

    /// Whether a frame is due at `tick`: frames fall where ⌊tick · camera_hz / tick_hz⌋ steps.
    pub fn due(&self, clock: &Clock) -> bool {
        if self.camera_hz == 0 || clock.tick == 0 {
            return false;
        }
        let (hz, th) = (u64::from(self.camera_hz), u64::from(clock.tick_hz));
        clock.tick * hz / th != (clock.tick - 1) * hz / th
    }
}

// ---- The phases of one tick. Each is called by exactly one system of `SimPlugin`, and by
// `Sim::step` in the same order. ----

/// Input: the controller decides this tick's command (asking the factory server in a match);
/// it is recorded. `ask_first` (the window): the controller is asked first whether it still
/// waits to be ready ([`Controller::waiting`]); if it does, nothing is decided or recorded and
/// this says for what (the tick is not to run).
#[allow(clippy::too_many_arguments)]
pub fn input_phase(
    ask_first: bool,
    driver: &mut Driver,
    teleop: &Teleop,
    odo: &Odometry,
    robot: &mut Robot,
    estimates: &Estimates,
    clock: &Clock,
    log: &mut CommandLog,
    referee: Option<&mut Referee>,
    sight: (&CameraSensor, &Perception),
) -> Option<String> {
    let (camera, perception) = sight;
    let answered = {
        let desk = referee.as_deref().map(|r| FactoryDesk::new(r, clock.tick));
        let input = ControlInput {
            tick: clock.tick,
            dt: clock.dt(),
            odometry: odo.pose,
            wheels: robot.wheels,
            robot: &robot.config,
            estimates: estimates.estimators(),
            truth: if driver.sees_truth {
                estimates.get(LocalizerId::Truth)
            } else {
                None
            },
            teleop: teleop.0,
            holding: robot.holding,
            encoders: (robot.encoders.left_ticks, robot.encoders.right_ticks),
            camera_hz: camera.camera_hz,
            camera: camera.latest.as_deref().map(|f| crate::control::Sight {
                tick: f.tick,
                time: f.time,
                frame: &f.frame,
                markers: perception
                    .latest
                    .as_deref()
                    .filter(|o| o.tick == f.tick)
                    .map(|o| o.observations.as_slice()),
            }),
            factory: desk.as_ref().map(|d| d as &dyn crate::control::Factory),
        };
        if ask_first && let Some(what) = driver.controller.waiting(&input) {
            return Some(what);
        }
        robot.command = driver.controller.command(&input);
        desk.is_some_and(|d| d.answered())
    };
    if answered && let Some(r) = referee {
        r.answered(clock.tick);
    }
    log.commands.push(robot.command);
    None
}

/// Drive: the motors follow the command within their limits; the body gets their twist; the
/// magnet grabs or lets go.
pub fn drive_phase(robot: &mut Robot, physics: &mut Physics, dt: f64) {
    let cfg = robot.config.clone();
    robot.wheels.step(robot.command, &cfg, dt);
    let (v, omega) = robot.wheels.twist(cfg.track);
    physics.drive_robot(v, omega);
    robot.holding = if robot.command.magnet {
        physics.magnet_grab(&cfg)
    } else {
        physics.magnet_release();
        false
    };
}

/// Referee: placements, scores, machines and the clock, after the physics step.
pub fn referee_phase(referee: &mut Referee, physics: &mut Physics, robot: &Robot, clock: &Clock) {
    referee.update(clock.tick, physics, !robot.wheels.is_still());
}

/// Physics: one rapier step; the clock advances.
pub fn physics_phase(physics: &mut Physics, clock: &mut Clock) {
    physics.step();
    clock.tick += 1;
}

/// Sensors: encoders and odometry every tick; a camera frame when one is due.
pub fn sensor_phase(
    robot: &mut Robot,
    odo: &mut Odometry,
    camera: &mut CameraSensor,
    physics: &Physics,
    field: &Field,
    clock: &Clock,
) -> Option<Arc<CameraFrame>> {
    let dt = clock.dt();
    let cfg = robot.config.clone();
    let wheels = robot.wheels;
    robot.encoders.step(&wheels, &cfg, dt);
    odo.update(&robot.encoders, &cfg);
    if !camera.due(clock) {
        return None;
    }
    let pose = physics.robot_pose();
    let frame = camera.render(
        &field.scene,
        &part_boxes(physics),
        &pose,
        camera.frames_taken,
    );
    camera.frames_taken += 1;
    let f = Arc::new(CameraFrame {
        tick: clock.tick,
        time: clock.time(),
        robot_pose: pose,
        frame,
    });
    camera.latest = Some(f.clone());
    Some(f)
}

/// Perception: a new frame's markers, when the run has a detector.
pub fn perception_phase(
    perception: &mut Perception,
    field: &Field,
    frame: &CameraFrame,
) -> Option<Arc<FrameObservations>> {
    perception.observe(&frame.frame, frame.tick, frame.time, &field.level.camera)
}

/// Localization: every localizer gets this tick's odometry and markers; only the reference the
/// true pose.
pub fn localization_phase(
    roster: &mut Roster,
    estimates: &mut Estimates,
    odo: &Odometry,
    physics: &Physics,
    observed: Option<&FrameObservations>,
) {
    if roster.is_empty() {
        return;
    }
    let markers: Option<Vec<MarkerPose>> =
        observed.map(|f| f.observations.iter().map(MarkerPose::from).collect());
    let input = TickInput {
        odometry: odo.last_increment.into(),
        markers: markers.as_deref(),
    };
    roster.update(&input, physics.robot_pose(), estimates);
}

/// Telemetry: one record per tick, and the estimates when there are localizers.
pub fn telemetry_phase(
    tel: &mut Telemetry,
    estimate_log: &mut EstimateLog,
    clock: &Clock,
    physics: &Physics,
    odo: &Odometry,
    robot: &Robot,
    estimates: &Estimates,
) {
    tel.records.push(TickRecord {
        tick: clock.tick,
        time: clock.time(),
        truth: physics.robot_pose(),
        odometry: odo.pose,
        left_ticks: robot.encoders.left_ticks,
        right_ticks: robot.encoders.right_ticks,
        left_speed: robot.wheels.left,
        right_speed: robot.wheels.right,
    });
    if !estimates.0.is_empty() {
        estimate_log.push(clock.tick, clock.time(), estimates);
    }
}

/// The render options of frame `index`: each frame's pixel noise differs, and depends only on
/// the run's noise seed and the frame's index.
pub fn frame_options(options: &RenderOptions, index: u64) -> RenderOptions {
    let mut o = options.clone();
    o.noise_seed = o.noise_seed.wrapping_add(index.wrapping_mul(0x9E37_79B9));
    o
}

/// "What if" the camera or the detector had been set otherwise: `history` with every frame
/// rendered again with `options` (the run's noise seed; other noise, blur or gain) and
/// detected again by `vision` (another backend or parameters), on `camera` (the run's). Frames
/// are independent: in parallel where there are threads. `progress` gets the frames done.
/// With the run's own options and detector it gives the history it was given (a test).
pub fn redetect(
    history: &History,
    field: &Field,
    camera: &crate::camera::CameraConfig,
    options: &RenderOptions,
    vision: &Vision,
    progress: &(dyn Fn(usize) + Sync),
) -> History {
    let done = std::sync::atomic::AtomicUsize::new(0);
    let again = |renderer: &mut Renderer, f: &FrameRecord| {
        let frame = renderer.render(
            &field.scene,
            &f.parts,
            &f.robot_pose,
            &frame_options(options, f.index),
        );
        let observations = vision
            .observe(&crate::vision::frame_image(&frame), camera)
            .ok()
            .map(|observations| {
                Arc::new(FrameObservations {
                    tick: f.tick,
                    time: f.time,
                    observations,
                })
            });
        progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
        FrameRecord {
            markers: observations
                .as_ref()
                .map(|o| o.observations.iter().map(MarkerPose::from).collect()),
            observations,
            ..f.clone()
        }
    };
    #[cfg(not(target_arch = "wasm32"))]
    let frames: Vec<FrameRecord> = {
        use rayon::prelude::*;
        history
            .frames
            .par_iter()
            .map_init(|| Renderer::new(camera), again)
            .collect()
    };
    #[cfg(target_arch = "wasm32")]
    let frames: Vec<FrameRecord> = {
        let mut renderer = Renderer::new(camera);
        history
            .frames
            .iter()
            .map(|f| again(&mut renderer, f))
            .collect()
    };
    History {
        ticks: history.ticks.clone(),
        frames,
        generation: history.generation,
    }
}

/// History (an observer, not a phase: only where a [`History`] is kept): this tick's inputs of
/// the localizers as [`localization_phase`] gave them, and the frame taken this tick with what
/// it takes to render it again.
pub fn history_phase(
    history: &mut History,
    clock: &Clock,
    physics: &Physics,
    odo: &Odometry,
    camera: &CameraSensor,
    perception: &Perception,
) {
    let frame = camera
        .latest
        .as_ref()
        .filter(|f| f.tick == clock.tick)
        .map(|f| {
            let observations = perception.latest.clone().filter(|o| o.tick == clock.tick);
            FrameRecord {
                tick: f.tick,
                time: f.time,
                robot_pose: f.robot_pose,
                index: camera.frames_taken().saturating_sub(1),
                parts: part_boxes(physics),
                markers: observations
                    .as_ref()
                    .map(|o| o.observations.iter().map(MarkerPose::from).collect()),
                observations,
            }
        });
    history.record(
        InputRecord {
            tick: clock.tick,
            time: clock.time(),
            truth: physics.robot_pose(),
            odometry: odo.last_increment.into(),
            frame: None,
        },
        frame,
    );
}

/// Status: whether the run has ended after this tick.
pub fn status_phase(
    status: &mut RunStatus,
    driver: &Driver,
    robot: &Robot,
    clock: &Clock,
    max_ticks: Option<u64>,
    referee: Option<&Referee>,
) {
    let at_rest = robot.wheels.is_still();
    status.ended = if let Some((finish, _)) = referee.and_then(|r| r.finish) {
        Some(match finish {
            Finish::Complete => RunEnd::MatchComplete,
            Finish::TimeLimit => RunEnd::TimeLimit,
        })
    } else if driver.controller.failure().is_some() {
        Some(RunEnd::ControllerFailed)
    } else if driver.controller.finished() && at_rest {
        Some(RunEnd::ControllerDone)
    } else if max_ticks.is_some_and(|m| clock.tick >= m) {
        Some(RunEnd::TickLimit)
    } else {
        None
    };
}

/// Wall-clock seconds spent in each phase of [`Sim::step`], when profiling (benchmarks only: no
/// phase reads it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhaseTimes {
    pub input: f64,
    pub drive: f64,
    pub physics: f64,
    pub referee: f64,
    /// Encoders, odometry and rendering the camera's frames.
    pub sensors: f64,
    pub perception: f64,
    pub localization: f64,
    /// Telemetry and the end check.
    pub telemetry: f64,
}

impl PhaseTimes {
    /// (name, seconds) of every phase, in tick order.
    pub fn phases(&self) -> [(&'static str, f64); 8] {
        [
            ("input", self.input),
            ("drive", self.drive),
            ("physics", self.physics),
            ("referee", self.referee),
            ("sensors (render)", self.sensors),
            ("perception", self.perception),
            ("localization", self.localization),
            ("telemetry", self.telemetry),
        ]
    }

    pub fn total(&self) -> f64 {
        self.phases().iter().map(|p| p.1).sum()
    }
}

/// Stopwatch between phases (bevy's `Instant`: the browser's clock in the page).
struct Lap(Option<bevy::platform::time::Instant>);

impl Lap {
    fn new(on: bool) -> Self {
        Self(on.then(bevy::platform::time::Instant::now))
    }

    fn lap(&mut self, into: Option<&mut f64>) {
        if let (Some(t), Some(into)) = (&mut self.0, into) {
            let now = bevy::platform::time::Instant::now();
            *into += (now - *t).as_secs_f64();
            *t = now;
        }
    }
}

/// A whole run without an `App`: the same state and phases as [`plugin::SimPlugin`].
pub struct Sim {
    pub setup: RunSetup,
    pub field: Field,
    pub clock: Clock,
    pub robot: Robot,
    pub odometry: Odometry,
    pub driver: Driver,
    pub teleop: Teleop,
    pub physics: Physics,
    pub camera: CameraSensor,
    pub perception: Perception,
    pub roster: Roster,
    pub estimates: Estimates,
    pub telemetry: Telemetry,
    pub commands: CommandLog,
    pub estimate_log: EstimateLog,
    pub status: RunStatus,
    /// The referee of a match.
    pub referee: Option<Referee>,
    /// Time per phase, when `Some` (set it to profile).
    pub profile: Option<PhaseTimes>,
}

impl Sim {
    /// The state of a fresh run of `setup`.
    pub fn new(setup: &RunSetup) -> Self {
        let level = setup.level.clone();
        let config = &setup.config;
        let start = setup.start_pose();
        let spawns = setup.part_spawns();
        let referee = setup.game.as_ref().map(|g| {
            let mix: Vec<PartKind> = spawns.iter().map(|p| p.kind).collect();
            Referee::new(
                &level.level,
                g.rules.clone(),
                &mix,
                config.tick_hz,
                level.robot_in_area(&start, &level.level.start_area),
                g.clock_start,
            )
        });
        Self {
            clock: Clock {
                tick: 0,
                tick_hz: config.tick_hz,
            },
            robot: Robot {
                config: level.robot.clone(),
                command: DriveCommand::STOP,
                wheels: WheelState::default(),
                encoders: Encoders::default(),
                holding: false,
            },
            odometry: Odometry::new(start, config.stream_seed(Stream::Odometry)),
            driver: Driver::new(&setup.controller, &level),
            teleop: Teleop::default(),
            physics: Physics::with_parts(&level, start, config.dt(), &spawns),
            camera: CameraSensor::new(&level, config),
            perception: Perception::new(setup.vision.map(|b| {
                Vision::new(
                    b,
                    level.dictionary,
                    crate::field::marker_sizes(&level.level),
                )
            })),
            roster: Roster::new(&setup.localizers, &level, start),
            estimates: Estimates::default(),
            telemetry: Telemetry::default(),
            commands: CommandLog::default(),
            estimate_log: EstimateLog::default(),
            status: RunStatus::default(),
            referee,
            profile: None,
            field: Field::new(level),
            setup: setup.clone(),
        }
    }

    /// One whole tick; returns the camera frame taken in it, if any.
    pub fn step(&mut self) -> Option<Arc<CameraFrame>> {
        let dt = self.clock.dt();
        let mut lap = Lap::new(self.profile.is_some());
        input_phase(
            false,
            &mut self.driver,
            &self.teleop,
            &self.odometry,
            &mut self.robot,
            &self.estimates,
            &self.clock,
            &mut self.commands,
            self.referee.as_mut(),
            (&self.camera, &self.perception),
        );
        lap.lap(self.profile.as_mut().map(|p| &mut p.input));
        drive_phase(&mut self.robot, &mut self.physics, dt);
        lap.lap(self.profile.as_mut().map(|p| &mut p.drive));
        physics_phase(&mut self.physics, &mut self.clock);
        lap.lap(self.profile.as_mut().map(|p| &mut p.physics));
        if let Some(r) = &mut self.referee {
            referee_phase(r, &mut self.physics, &self.robot, &self.clock);
        }
        lap.lap(self.profile.as_mut().map(|p| &mut p.referee));
        let frame = sensor_phase(
            &mut self.robot,
            &mut self.odometry,
            &mut self.camera,
            &self.physics,
            &self.field,
            &self.clock,
        );
        lap.lap(self.profile.as_mut().map(|p| &mut p.sensors));
        let observed = frame
            .as_ref()
            .and_then(|f| perception_phase(&mut self.perception, &self.field, f));
        lap.lap(self.profile.as_mut().map(|p| &mut p.perception));
        localization_phase(
            &mut self.roster,
            &mut self.estimates,
            &self.odometry,
            &self.physics,
            observed.as_deref(),
        );
        lap.lap(self.profile.as_mut().map(|p| &mut p.localization));
        telemetry_phase(
            &mut self.telemetry,
            &mut self.estimate_log,
            &self.clock,
            &self.physics,
            &self.odometry,
            &self.robot,
            &self.estimates,
        );
        status_phase(
            &mut self.status,
            &self.driver,
            &self.robot,
            &self.clock,
            self.setup.max_ticks,
            self.referee.as_ref(),
        );
        lap.lap(self.profile.as_mut().map(|p| &mut p.telemetry));
        frame
    }

    /// Frames the camera has taken so far.
    pub fn camera_frames(&self) -> u64 {
        self.camera.frames_taken
    }

    /// Whether the run has ended (its controller done and the robot at rest, or its tick limit).
    pub fn finished(&self) -> bool {
        self.status.ended.is_some()
    }
}
