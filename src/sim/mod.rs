//! One tick of the simulation, as plain functions over plain state, in a fixed order:
//! input → drive → physics → sensors → telemetry. [`Sim`] runs them without an `App`;
//! [`plugin::SimPlugin`] runs the same functions as Bevy systems in `FixedUpdate`. Either way a
//! run is a pure function of the level, the route, the config and the seed.

pub mod plugin;

use std::sync::Arc;

use bevy::prelude::{Message, Resource};
use serde::{Deserialize, Serialize};

use crate::camera::render::{Frame, RenderOptions, Renderer};
use crate::camera::scene::Scene;
use crate::level::LoadedLevel;
use crate::math::Pose2;
use crate::physics::Physics;
use crate::robot::odometry::{Encoders, Odometry};
use crate::robot::route::{Route, RouteFollower};
use crate::robot::{DriveCommand, RobotConfig, WheelState};
use crate::telemetry::{Telemetry, TickRecord};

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
}

/// The robot's own state: what it is commanded, what its wheels do, what its encoders count.
#[derive(Debug, Clone, Resource)]
pub struct Robot {
    pub config: RobotConfig,
    pub command: DriveCommand,
    pub wheels: WheelState,
    pub encoders: Encoders,
}

/// The robot's dead-reckoning estimate.
#[derive(Debug, Clone, Resource)]
pub struct OdometryState(pub Odometry);

/// Who drives: a route, or nothing (a user or test sets [`Robot::command`]).
#[derive(Debug, Clone, Default, Resource)]
pub struct Controller(pub Option<RouteFollower>);

/// The rapier world.
#[derive(Resource)]
pub struct PhysicsState(pub Physics);

/// The level and its render scene, shared read-only.
#[derive(Debug, Clone, Resource)]
pub struct World {
    pub level: Arc<LoadedLevel>,
    pub scene: Arc<Scene>,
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

    /// Whether a frame is due at `tick`: frames fall where ⌊tick · camera_hz / tick_hz⌋ steps.
    pub fn due(&self, clock: &Clock) -> bool {
        if self.camera_hz == 0 || clock.tick == 0 {
            return false;
        }
        let (hz, th) = (u64::from(self.camera_hz), u64::from(clock.tick_hz));
        clock.tick * hz / th != (clock.tick - 1) * hz / th
    }
}

// ---- The phases of one tick. Each is called by exactly one system of `SimPlugin`. ----

/// Input: the controller decides this tick's command from the odometry.
pub fn input_phase(ctrl: &mut Controller, odo: &OdometryState, robot: &mut Robot, dt: f64) {
    if let Some(f) = ctrl.0.as_mut() {
        robot.command = f.command(&odo.0.pose, &robot.wheels, &robot.config, dt);
    }
}

/// Drive: the motors follow the command within their limits; the body gets their twist.
pub fn drive_phase(robot: &mut Robot, physics: &mut PhysicsState, dt: f64) {
    let cfg = robot.config.clone();
    robot.wheels.step(robot.command, &cfg, dt);
    let (v, omega) = robot.wheels.twist(cfg.track);
    physics.0.drive_robot(v, omega);
}

/// Physics: one rapier step; the clock advances.
pub fn physics_phase(physics: &mut PhysicsState, clock: &mut Clock) {
    physics.0.step();
    clock.tick += 1;
}

/// Sensors: encoders and odometry every tick; a camera frame when one is due.
pub fn sensor_phase(
    robot: &mut Robot,
    odo: &mut OdometryState,
    camera: &mut CameraSensor,
    physics: &PhysicsState,
    world: &World,
    clock: &Clock,
) -> Option<Arc<CameraFrame>> {
    let dt = 1.0 / f64::from(clock.tick_hz);
    let cfg = robot.config.clone();
    let wheels = robot.wheels;
    robot.encoders.step(&wheels, &cfg, dt);
    odo.0.update(&robot.encoders, &cfg);
    if !camera.due(clock) {
        return None;
    }
    let pose = physics.0.robot_pose();
    let mut options = camera.options.clone();
    // Each frame's noise differs, and depends only on the seed and the frame's index.
    options.noise_seed = options
        .noise_seed
        .wrapping_add(camera.frames_taken.wrapping_mul(0x9E37_79B9));
    let frame = camera
        .renderer
        .render(&world.scene, &physics.0.part_boxes(), &pose, &options);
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

/// Telemetry: one record per tick.
pub fn telemetry_phase(
    tel: &mut Telemetry,
    clock: &Clock,
    physics: &PhysicsState,
    odo: &OdometryState,
    robot: &Robot,
) {
    tel.records.push(TickRecord {
        tick: clock.tick,
        time: clock.time(),
        truth: physics.0.robot_pose(),
        odometry: odo.0.pose,
        left_ticks: robot.encoders.left_ticks,
        right_ticks: robot.encoders.right_ticks,
        left_speed: robot.wheels.left,
        right_speed: robot.wheels.right,
    });
}

/// A whole simulation without an `App`: the same state and phases as [`plugin::SimPlugin`].
pub struct Sim {
    pub config: SimConfig,
    pub world: World,
    pub clock: Clock,
    pub robot: Robot,
    pub odometry: OdometryState,
    pub controller: Controller,
    pub physics: PhysicsState,
    pub camera: CameraSensor,
    pub telemetry: Telemetry,
}

impl Sim {
    /// A run on `level` from `start` (the level's start pose when `None`), following `route`.
    pub fn new(
        level: Arc<LoadedLevel>,
        config: SimConfig,
        route: Option<Route>,
        start: Option<Pose2>,
    ) -> Self {
        let start = start
            .or_else(|| route.as_ref().and_then(|r| r.start).map(Pose2::from))
            .unwrap_or_else(|| level.level.start_pose.into());
        let scene = Arc::new(Scene::from_level(&level));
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
            },
            odometry: OdometryState(Odometry::new(start, config.stream_seed(Stream::Odometry))),
            controller: Controller(route.map(RouteFollower::new)),
            physics: PhysicsState(Physics::new(&level, start, config.dt())),
            camera: CameraSensor::new(&level, &config),
            telemetry: Telemetry::default(),
            world: World { level, scene },
            config,
        }
    }

    /// One fixed tick; returns the camera frame taken in it, if any.
    pub fn step(&mut self) -> Option<Arc<CameraFrame>> {
        let dt = self.config.dt();
        input_phase(&mut self.controller, &self.odometry, &mut self.robot, dt);
        drive_phase(&mut self.robot, &mut self.physics, dt);
        physics_phase(&mut self.physics, &mut self.clock);
        let frame = sensor_phase(
            &mut self.robot,
            &mut self.odometry,
            &mut self.camera,
            &self.physics,
            &self.world,
            &self.clock,
        );
        telemetry_phase(
            &mut self.telemetry,
            &self.clock,
            &self.physics,
            &self.odometry,
            &self.robot,
        );
        frame
    }

    /// Whether the route is done and the robot has come to rest.
    pub fn route_finished(&self) -> bool {
        let done = self.controller.0.as_ref().is_none_or(|f| f.finished());
        done && self.robot.wheels.left.abs() < 1e-9 && self.robot.wheels.right.abs() < 1e-9
    }
}
