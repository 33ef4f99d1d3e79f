//! Who drives the robot: one [`Controller`] interface that the route follower, the keyboard (and
//! any external program) through [`Teleop`], a replay and, later, the autopilot all implement.
//! Each tick the input phase asks the run's controller for one [`DriveCommand`] and records it in
//! the run's [`CommandLog`], so that any run can be replayed by [`Replay`], which is just another
//! controller.
//!
//! A controller sees what the robot knows, never the truth: its odometry, its wheels and every
//! estimator's latest estimate ([`ControlInput`]; [`Estimators`] cannot give the truth's). One
//! whose setup drives on the truth (the autopilot of the truth scenarios) says so
//! ([`MakeController::sees_truth`]) and is given it apart, in [`ControlInput::truth`]. Owns no ECS
//! state; `sim` holds the run's controller as the `Driver` resource.

use std::sync::Arc;

use bevy::prelude::Resource;
use serde::{Deserialize, Serialize};

use crate::level::LoadedLevel;
use crate::localization::{Estimators, PoseEstimate};
use crate::math::Pose2;
use crate::robot::route::{Route, RouteFollower};
use crate::robot::{DriveCommand, RobotConfig, WheelState};

/// What a controller may read when it decides a tick's command.
pub struct ControlInput<'a> {
    /// The tick about to be simulated (0 for the first).
    pub tick: u64,
    pub dt: f64,
    /// The robot's dead-reckoning pose.
    pub odometry: Pose2,
    pub wheels: WheelState,
    pub robot: &'a RobotConfig,
    /// Every estimator's estimate after the previous tick (never the truth's).
    pub estimates: Estimators<'a>,
    /// The true pose after the previous tick, as the truth "localizer" gives it: only for a
    /// controller whose setup drives on it ([`ControllerSetup::sees_truth`]) and only in a run
    /// whose roster has the truth; else `None`.
    pub truth: Option<PoseEstimate>,
    /// The latest command from outside the run (keyboard, external program, test).
    pub teleop: DriveCommand,
    /// Whether the magnet holds a part (the real magnet's current sense).
    pub holding: bool,
    /// The wheel encoders' counts (left, right), as the real robot's microcontroller reads them.
    pub encoders: (i64, i64),
    /// The camera's latest frame and, where the run has a detector, its markers.
    pub camera: Option<Sight<'a>>,
    /// The camera's frames a second (0: the run has no camera).
    pub camera_hz: u32,
    /// The factory server, in a match.
    pub factory: Option<&'a dyn Factory>,
}

/// The camera's latest frame, as the robot's own computer would have it.
#[derive(Clone, Copy)]
pub struct Sight<'a> {
    /// The tick it was taken in, and its time (s).
    pub tick: u64,
    pub time: f64,
    pub frame: &'a crate::camera::render::Frame,
    /// The built-in detector's markers in it (`None`: the run has no detector).
    pub markers: Option<&'a [crate::vision::Observation]>,
}

/// What an external program that drove the robot did (the report's `program`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgramReport {
    /// Its hello: name and version.
    pub name: String,
    pub version: String,
    /// How it was reached (`stdio: python3 my_robot.py`, `tcp:127.0.0.1:7000`).
    pub link: String,
    /// Control periods answered.
    pub periods: u64,
    /// Wall time from a period's message to its answer (ms): what the program and the link
    /// took (the one part of a report that varies from run to run).
    pub round_trip_ms_mean: f64,
    pub round_trip_ms_max: f64,
    /// Whether the simulation ran in real time, the last command holding until the next came
    /// (`--speed`), instead of waiting for each answer (lock-step).
    pub real_time: bool,
    /// The control period (s) in use: the scenario's or `--control-period`'s, in whole ticks
    /// (the hello's).
    pub control_period: f64,
    /// Real time only: the periods that passed with the program's answer still to come.
    pub late: u64,
    /// Wheel commands out of the motors' range (clamped) or not numbers (the wheel stopped).
    pub clamped: u64,
    /// Why it stopped driving before the run ended (`None`: it drove to the end).
    pub failure: Option<String>,
}

/// The factory server as a controller asks it in-process (the rules' protocol: `IWP`, `OWP`,
/// `MAP`, `MBP`, `PING`, `CTL`); the competition's desk answers (`competition::factory`), so
/// nothing here depends on the competition.
pub trait Factory {
    /// The answer to `request`; `None` for a request the server would not answer.
    fn ask(&self, request: &str) -> Option<String>;
}

/// Decides the wheel command of each tick.
pub trait Controller: Send + Sync {
    fn command(&mut self, input: &ControlInput) -> DriveCommand;
    /// Gets ready to decide the next command without blocking, and says what it still waits
    /// for (`None`: ready, or never to be: a failure is [`Controller::failure`]'s). Asked
    /// before each tick by an app that must not block (the window: `sim::plugin::DriverWait`),
    /// which holds the run, no tick at all, while it waits; never asked headless, where
    /// [`Controller::command`] waits itself. A program over the bridge waits to connect and
    /// say hello; every other controller is always ready.
    fn waiting(&mut self, _input: &ControlInput) -> Option<String> {
        None
    }
    /// Whether it has nothing left to do (a route done, a replay played out). Teleop never is.
    fn finished(&self) -> bool {
        false
    }
    /// What it is doing now, in a few words (for the window and reports).
    fn status(&self) -> String {
        String::new()
    }
    /// What it has done, one line per decision.
    fn journal(&self) -> &[String] {
        &[]
    }
    /// Why it can drive no more (an external program gone or silent): the run ends.
    fn failure(&self) -> Option<String> {
        None
    }
    /// What the external program behind it did, for one that has one.
    fn program(&self) -> Option<ProgramReport> {
        None
    }
}

/// Which controller a run starts with (data: a run is rebuilt from it on every restart).
#[derive(Debug, Clone, Default)]
pub enum ControllerSetup {
    /// The command comes from outside the run: the [`Teleop`] resource (keyboard, an external
    /// program, a test). The robot stands until one is given.
    #[default]
    Teleop,
    /// A scripted route, steered on odometry.
    Route(Route),
    /// The commands of a recorded run, tick by tick.
    Replay(Arc<CommandLog>),
    /// A controller made by someone else (the autopilot), fresh for each run.
    Custom(Arc<dyn MakeController>),
}

/// Makes a fresh controller for a run on a level.
pub trait MakeController: std::fmt::Debug + Send + Sync {
    fn make(&self, level: &Arc<LoadedLevel>) -> Box<dyn Controller>;
    /// Whether its controllers drive on the truth (given in [`ControlInput::truth`]).
    fn sees_truth(&self) -> bool {
        false
    }
}

impl ControllerSetup {
    /// Whether the controller it builds is given the truth: only a custom one whose setup says
    /// it drives on it.
    pub fn sees_truth(&self) -> bool {
        match self {
            Self::Custom(m) => m.sees_truth(),
            Self::Teleop | Self::Route(_) | Self::Replay(_) => false,
        }
    }

    /// A fresh controller for a new run.
    pub fn build(&self, level: &Arc<LoadedLevel>) -> Box<dyn Controller> {
        match self {
            Self::Teleop => Box::new(TeleopController),
            Self::Route(r) => Box::new(RouteFollower::new(r.clone())),
            Self::Replay(log) => Box::new(Replay::new(log.clone())),
            Self::Custom(m) => m.make(level),
        }
    }

    /// The start pose this controller's setup brings with it (a route's own start).
    pub fn start(&self) -> Option<Pose2> {
        match self {
            Self::Route(r) => r.start.map(Pose2::from),
            Self::Teleop | Self::Replay(_) | Self::Custom(_) => None,
        }
    }
}

/// The command from outside the run, read by the teleop controller at every tick.
#[derive(Debug, Clone, Copy, Default, Resource)]
pub struct Teleop(pub DriveCommand);

struct TeleopController;

impl Controller for TeleopController {
    fn command(&mut self, input: &ControlInput) -> DriveCommand {
        input.teleop
    }
}

impl Controller for RouteFollower {
    fn command(&mut self, i: &ControlInput) -> DriveCommand {
        RouteFollower::command(self, &i.odometry, &i.wheels, i.robot, i.dt)
    }
    fn finished(&self) -> bool {
        RouteFollower::finished(self)
    }
}

/// Every command of a run, one per tick: entry n was applied in tick n + 1.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, Resource)]
pub struct CommandLog {
    pub commands: Vec<DriveCommand>,
}

/// Plays a [`CommandLog`] back; stops the robot once it is played out.
pub struct Replay {
    log: Arc<CommandLog>,
    next: usize,
}

impl Replay {
    pub fn new(log: Arc<CommandLog>) -> Self {
        Self { log, next: 0 }
    }
}

impl Controller for Replay {
    fn command(&mut self, _: &ControlInput) -> DriveCommand {
        let c = self
            .log
            .commands
            .get(self.next)
            .copied()
            .unwrap_or(DriveCommand::STOP);
        self.next += 1;
        c
    }
    fn finished(&self) -> bool {
        self.next >= self.log.commands.len()
    }
}
