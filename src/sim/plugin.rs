//! `SimPlugin`: the simulation as Bevy systems. Each system is a thin shell over one phase
//! function of [`crate::sim`]; the sets are chained in `FixedUpdate`, which runs
//! single-threaded with ambiguity detection as an error, so the order is never left to chance.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::app::{App, Plugin};
use bevy::ecs::schedule::{LogLevel, ScheduleBuildSettings, SingleThreadedExecutor};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;

use super::{
    CameraSensor, Clock, Controller, FrameCaptured, OdometryState, PhysicsState, Robot, Sim,
    SimConfig, World, drive_phase, input_phase, physics_phase, sensor_phase, telemetry_phase,
};
use crate::level::LoadedLevel;
use crate::math::Pose2;
use crate::robot::route::Route;
use crate::telemetry::Telemetry;

/// The ordered stages of one fixed tick.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SimSet {
    Input,
    Drive,
    Physics,
    Sensors,
    /// Camera frames → observations (`VisionPlugin`); empty without it.
    Perception,
    /// Odometry + observations → pose estimates (`LocalizationPlugin`); empty without it.
    Localization,
    Telemetry,
}

/// The headless simulation core. Works with `MinimalPlugins`.
pub struct SimPlugin {
    pub level: Arc<LoadedLevel>,
    pub config: SimConfig,
    pub route: Option<Route>,
    pub start: Option<Pose2>,
    // Plugin::build takes &self; the state is built once and moved into the world.
    prepared: Mutex<Option<Sim>>,
}

impl SimPlugin {
    pub fn new(
        level: Arc<LoadedLevel>,
        config: SimConfig,
        route: Option<Route>,
        start: Option<Pose2>,
    ) -> Self {
        Self {
            level,
            config,
            route,
            start,
            prepared: Mutex::new(None),
        }
    }
}

impl Plugin for SimPlugin {
    fn build(&self, app: &mut App) {
        let sim = self
            .prepared
            .lock()
            .ok()
            .and_then(|mut p| p.take())
            .unwrap_or_else(|| {
                Sim::new(
                    self.level.clone(),
                    self.config.clone(),
                    self.route.clone(),
                    self.start,
                )
            });
        app.insert_resource(Time::<Fixed>::from_hz(f64::from(sim.config.tick_hz)))
            .insert_resource(sim.config)
            .insert_resource(sim.world)
            .insert_resource(sim.clock)
            .insert_resource(sim.robot)
            .insert_resource(sim.odometry)
            .insert_resource(sim.controller)
            .insert_resource(sim.physics)
            .insert_resource(sim.camera)
            .insert_resource(sim.telemetry)
            .add_message::<FrameCaptured>()
            .configure_sets(
                FixedUpdate,
                (
                    SimSet::Input,
                    SimSet::Drive,
                    SimSet::Physics,
                    SimSet::Sensors,
                    SimSet::Perception,
                    SimSet::Localization,
                    SimSet::Telemetry,
                )
                    .chain(),
            )
            .add_systems(
                FixedUpdate,
                (
                    input_system.in_set(SimSet::Input),
                    drive_system.in_set(SimSet::Drive),
                    physics_system.in_set(SimSet::Physics),
                    sensor_system.in_set(SimSet::Sensors),
                    telemetry_system.in_set(SimSet::Telemetry),
                ),
            );
        app.edit_schedule(FixedUpdate, |schedule| {
            schedule
                .set_executor(SingleThreadedExecutor::new())
                .set_build_settings(ScheduleBuildSettings {
                    ambiguity_detection: LogLevel::Error,
                    ..default()
                });
        });
    }
}

fn input_system(
    mut ctrl: ResMut<Controller>,
    odo: Res<OdometryState>,
    mut robot: ResMut<Robot>,
    cfg: Res<SimConfig>,
) {
    input_phase(&mut ctrl, &odo, &mut robot, cfg.dt());
}

fn drive_system(mut robot: ResMut<Robot>, mut physics: ResMut<PhysicsState>, cfg: Res<SimConfig>) {
    drive_phase(&mut robot, &mut physics, cfg.dt());
}

fn physics_system(mut physics: ResMut<PhysicsState>, mut clock: ResMut<Clock>) {
    physics_phase(&mut physics, &mut clock);
}

#[allow(clippy::too_many_arguments)]
fn sensor_system(
    mut robot: ResMut<Robot>,
    mut odo: ResMut<OdometryState>,
    mut camera: ResMut<CameraSensor>,
    physics: Res<PhysicsState>,
    world: Res<World>,
    clock: Res<Clock>,
    mut frames: MessageWriter<FrameCaptured>,
) {
    if let Some(f) = sensor_phase(&mut robot, &mut odo, &mut camera, &physics, &world, &clock) {
        frames.write(FrameCaptured(f));
    }
}

fn telemetry_system(
    mut tel: ResMut<Telemetry>,
    clock: Res<Clock>,
    physics: Res<PhysicsState>,
    odo: Res<OdometryState>,
    robot: Res<Robot>,
) {
    telemetry_phase(&mut tel, &clock, &physics, &odo, &robot);
}

/// A headless app (`MinimalPlugins` + `SimPlugin`) in which every `update()` after this returns
/// runs exactly one fixed step. The first update (startup) is run here; it advances no time.
pub fn headless_app(plugin: SimPlugin) -> App {
    headless_app_with(plugin, |_| {})
}

/// [`headless_app`] with more plugins (vision, localization, ...), added by `extra` after
/// `SimPlugin`, whose resources they read.
pub fn headless_app_with(plugin: SimPlugin, extra: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    let tick = Duration::from_secs_f64(plugin.config.dt());
    app.add_plugins(MinimalPlugins)
        .insert_resource(TimeUpdateStrategy::ManualDuration(tick))
        .add_plugins(plugin);
    extra(&mut app);
    app.finish();
    app.cleanup();
    app.update();
    app
}
