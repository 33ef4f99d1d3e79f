//! `SimPlugin`: a run of the simulation as Bevy systems. Each system is a thin shell over one
//! phase function of [`crate::sim`]; the sets are chained in `FixedUpdate`, which runs
//! single-threaded with ambiguity detection as an error, so the order is never left to chance.
//!
//! The run's lifecycle follows bevy_new_2d's screens: inserting or changing the [`RunSetup`]
//! resource enters [`RunState::Running`] (again, if it was running), and `OnEnter` builds the
//! whole run's state from the setup ([`Sim::new`], the same constructor as without an app). The
//! sets run only while the state is `Running` and the run has not ended; when it ends the state
//! becomes [`RunState::Ended`]. The plugin reads nothing at build time, so it composes with any
//! other plugin in any order.

use std::time::Duration;

use bevy::app::{App, Plugin};
use bevy::ecs::schedule::{LogLevel, ScheduleBuildSettings, SingleThreadedExecutor};
use bevy::prelude::*;
use bevy::state::app::StatesPlugin;
use bevy::time::TimeUpdateStrategy;

use super::{
    CameraSensor, Clock, Driver, FrameCaptured, Robot, RunSetup, RunStatus, Sim, drive_phase,
    history_phase, input_phase, localization_phase, perception_phase, physics_phase, referee_phase,
    sensor_phase, status_phase, telemetry_phase,
};
use crate::competition::referee::Referee;
use crate::control::{CommandLog, Teleop};
use crate::field::Field;
use crate::localization::{Estimates, Roster};
use crate::physics::Physics;
use crate::robot::odometry::Odometry;
use crate::telemetry::history::History;
use crate::telemetry::{EstimateLog, Telemetry};
use crate::vision::perception::{FrameObserved, Perception};

/// The ordered stages of one fixed tick.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SimSet {
    Input,
    Drive,
    Physics,
    /// The match's referee (placements, machines, clock) and the factory server's socket.
    Referee,
    Sensors,
    /// Camera frames → observations.
    Perception,
    /// Odometry + observations → pose estimates.
    Localization,
    /// Records (and the [`History`], where one is kept), then whether the run has ended.
    Telemetry,
    /// Observers of the finished tick, above the simulation: the match's judge
    /// (`competition::MatchPlugin`). They read the tick's results and may
    /// insert a new [`RunSetup`] (the next attempt), never change this run's state.
    Watch,
}

/// Where a run is in its life.
#[derive(States, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum RunState {
    /// No [`RunSetup`] yet.
    #[default]
    Idle,
    /// Ticking.
    Running,
    /// Its controller is done or its tick limit reached; the state stays as it ended.
    Ended,
}

/// The run waits once its clock reaches this tick: the window's pause (the tick it paused at)
/// and single step (one more), a script's `--exit-after-ticks`. Absent or `None`: it never
/// waits. It holds the simulation between ticks, never inside one, so nothing a tick computes
/// depends on it (or on the frame rate).
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HoldAt(pub Option<u64>);

/// Where present (the window), the run never blocks on its controller: before each tick the
/// input phase asks it whether it still waits to be ready ([`crate::control::Controller::waiting`]:
/// a team's program over the bridge not yet connected, or its hello not yet come), and while it
/// does no tick runs (none of its sets after the input's) and this says for what, for the HUD;
/// `None` while the run ticks. Absent (headless), the controller's `command` waits itself.
/// Like [`HoldAt`] it holds the run between ticks, so a run is the same with it or without.
#[derive(Resource, Debug, Clone, Default, PartialEq, Eq)]
pub struct DriverWait(pub Option<String>);

/// The headless simulation core. Works with `MinimalPlugins`; insert a [`RunSetup`] to start.
pub struct SimPlugin;

impl Plugin for SimPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<StatesPlugin>() {
            app.add_plugins(StatesPlugin);
        }
        app.init_state::<RunState>()
            .add_message::<FrameCaptured>()
            .add_message::<FrameObserved>()
            .add_systems(
                PreUpdate,
                restart_on_new_setup.run_if(resource_exists_and_changed::<RunSetup>),
            )
            .add_systems(OnEnter(RunState::Running), start_run)
            .configure_sets(
                FixedUpdate,
                (
                    SimSet::Input,
                    // After the input phase: the controller may have said it still waits.
                    (
                        SimSet::Drive,
                        SimSet::Physics,
                        SimSet::Referee,
                        SimSet::Sensors,
                        SimSet::Perception,
                        SimSet::Localization,
                        SimSet::Telemetry,
                        SimSet::Watch,
                    )
                        .chain()
                        .run_if(driver_ready),
                )
                    .chain()
                    .run_if(
                        in_state(RunState::Running)
                            .and_then(run_not_ended)
                            .and_then(not_held),
                    ),
            )
            .add_systems(
                FixedUpdate,
                (
                    input_system.in_set(SimSet::Input),
                    drive_system.in_set(SimSet::Drive),
                    physics_system.in_set(SimSet::Physics),
                    referee_system.in_set(SimSet::Referee),
                    sensor_system.in_set(SimSet::Sensors),
                    perception_system.in_set(SimSet::Perception),
                    localization_system.in_set(SimSet::Localization),
                    (telemetry_system, status_system)
                        .chain()
                        .in_set(SimSet::Telemetry),
                ),
            );
        app.add_systems(
            FixedUpdate,
            record_history
                .run_if(resource_exists::<History>)
                .after(telemetry_system)
                .in_set(SimSet::Telemetry),
        );
        #[cfg(not(target_arch = "wasm32"))]
        app.add_systems(
            FixedUpdate,
            serve_factory_udp
                .run_if(resource_exists::<crate::competition::udp::UdpFactory>)
                .after(referee_system)
                .in_set(SimSet::Referee),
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

fn not_held(hold: Option<Res<HoldAt>>, clock: Option<Res<Clock>>) -> bool {
    match (hold.and_then(|h| h.0), clock) {
        (Some(at), Some(clock)) => clock.tick < at,
        _ => true,
    }
}

fn driver_ready(wait: Option<Res<DriverWait>>) -> bool {
    wait.is_none_or(|w| w.0.is_none())
}

fn run_not_ended(status: Option<Res<RunStatus>>) -> bool {
    status.is_some_and(|s| s.ended.is_none())
}

/// A new or changed setup (re)starts the run: `set` enters `Running` even from `Running`.
fn restart_on_new_setup(mut next: ResMut<NextState<RunState>>) {
    next.set(RunState::Running);
}

/// Builds the run's state from the setup, replacing the previous run's.
fn start_run(world: &mut World) {
    let setup = world.resource::<RunSetup>().clone();
    let hz = f64::from(setup.config.tick_hz);
    match world.get_resource_mut::<Time<Fixed>>() {
        Some(mut t) => t.set_timestep_hz(hz),
        None => world.insert_resource(Time::<Fixed>::from_hz(hz)),
    }
    let sim = Sim::new(&setup);
    world.insert_resource(sim.field);
    world.insert_resource(sim.clock);
    world.insert_resource(sim.robot);
    world.insert_resource(sim.odometry);
    world.insert_resource(sim.driver);
    world.insert_resource(sim.teleop);
    world.insert_resource(sim.physics);
    world.insert_resource(sim.camera);
    world.insert_resource(sim.perception);
    world.insert_resource(sim.roster);
    world.insert_resource(sim.estimates);
    world.insert_resource(sim.telemetry);
    world.insert_resource(sim.commands);
    world.insert_resource(sim.estimate_log);
    world.insert_resource(sim.status);
    match sim.referee {
        Some(r) => world.insert_resource(r),
        None => {
            world.remove_resource::<Referee>();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn input_system(
    mut driver: ResMut<Driver>,
    teleop: Res<Teleop>,
    odo: Res<Odometry>,
    mut robot: ResMut<Robot>,
    estimates: Res<Estimates>,
    clock: Res<Clock>,
    mut log: ResMut<CommandLog>,
    mut referee: Option<ResMut<Referee>>,
    (camera, perception, wait): (
        Res<CameraSensor>,
        Res<Perception>,
        Option<ResMut<DriverWait>>,
    ),
) {
    let waiting = input_phase(
        wait.is_some(),
        &mut driver,
        &teleop,
        &odo,
        &mut robot,
        &estimates,
        &clock,
        &mut log,
        referee.as_deref_mut(),
        (&camera, &perception),
    );
    if let Some(mut wait) = wait {
        wait.set_if_neq(DriverWait(waiting));
    }
}

fn drive_system(mut robot: ResMut<Robot>, mut physics: ResMut<Physics>, clock: Res<Clock>) {
    drive_phase(&mut robot, &mut physics, clock.dt());
}

fn physics_system(mut physics: ResMut<Physics>, mut clock: ResMut<Clock>) {
    physics_phase(&mut physics, &mut clock);
}

fn referee_system(
    referee: Option<ResMut<Referee>>,
    mut physics: ResMut<Physics>,
    robot: Res<Robot>,
    clock: Res<Clock>,
) {
    if let Some(mut r) = referee {
        referee_phase(&mut r, &mut physics, &robot, &clock);
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn serve_factory_udp(
    mut udp: ResMut<crate::competition::udp::UdpFactory>,
    referee: Option<ResMut<Referee>>,
    clock: Res<Clock>,
) {
    if let Some(mut r) = referee {
        udp.serve(&mut r, clock.tick);
    }
}

fn sensor_system(
    mut robot: ResMut<Robot>,
    mut odo: ResMut<Odometry>,
    mut camera: ResMut<CameraSensor>,
    physics: Res<Physics>,
    field: Res<Field>,
    clock: Res<Clock>,
    mut frames: MessageWriter<FrameCaptured>,
) {
    if let Some(f) = sensor_phase(&mut robot, &mut odo, &mut camera, &physics, &field, &clock) {
        frames.write(FrameCaptured(f));
    }
}

fn perception_system(
    mut perception: ResMut<Perception>,
    field: Res<Field>,
    mut frames: MessageReader<FrameCaptured>,
    mut out: MessageWriter<FrameObserved>,
) {
    for FrameCaptured(f) in frames.read() {
        if let Some(o) = perception_phase(&mut perception, &field, f) {
            out.write(FrameObserved(o));
        }
    }
}

fn localization_system(
    mut roster: ResMut<Roster>,
    mut estimates: ResMut<Estimates>,
    odo: Res<Odometry>,
    physics: Res<Physics>,
    mut observed: MessageReader<FrameObserved>,
) {
    let last = observed.read().last().map(|o| o.0.clone());
    localization_phase(&mut roster, &mut estimates, &odo, &physics, last.as_deref());
}

#[allow(clippy::too_many_arguments)]
fn telemetry_system(
    mut tel: ResMut<Telemetry>,
    mut estimate_log: ResMut<EstimateLog>,
    clock: Res<Clock>,
    physics: Res<Physics>,
    odo: Res<Odometry>,
    robot: Res<Robot>,
    estimates: Res<Estimates>,
) {
    telemetry_phase(
        &mut tel,
        &mut estimate_log,
        &clock,
        &physics,
        &odo,
        &robot,
        &estimates,
    );
}

fn record_history(
    mut history: ResMut<History>,
    clock: Res<Clock>,
    physics: Res<Physics>,
    odo: Res<Odometry>,
    camera: Res<CameraSensor>,
    perception: Res<Perception>,
) {
    history_phase(&mut history, &clock, &physics, &odo, &camera, &perception);
}

fn status_system(
    mut status: ResMut<RunStatus>,
    driver: Res<Driver>,
    robot: Res<Robot>,
    clock: Res<Clock>,
    setup: Res<RunSetup>,
    referee: Option<Res<Referee>>,
    mut next: ResMut<NextState<RunState>>,
) {
    status_phase(
        &mut status,
        &driver,
        &robot,
        &clock,
        setup.max_ticks,
        referee.as_deref(),
    );
    if status.ended.is_some() {
        next.set(RunState::Ended);
    }
}

/// A headless app (`MinimalPlugins` + `SimPlugin`) running `setup`, in which every `update()`
/// after this returns runs exactly one fixed step. The first update (startup, which builds the
/// run) is run here; it advances no time.
pub fn headless_app(setup: RunSetup) -> App {
    headless_app_with(setup, |_| {})
}

/// [`headless_app`] with more plugins, added by `extra` (in any order with `SimPlugin`).
pub fn headless_app_with(setup: RunSetup, extra: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    let tick = Duration::from_secs_f64(setup.config.dt());
    app.add_plugins(MinimalPlugins)
        .insert_resource(TimeUpdateStrategy::ManualDuration(tick));
    extra(&mut app);
    app.add_plugins(SimPlugin).insert_resource(setup);
    app.finish();
    app.cleanup();
    app.update();
    app
}
