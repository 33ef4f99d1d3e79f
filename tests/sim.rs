//! The simulation: driving, collisions, pushing, determinism, and the ECS app.

mod common;

use std::sync::Arc;

use rafsim::RunSetup;
use rafsim::level::{LoadedLevel, PartKind, PartSlot, PartSpawn, SlotKind};
use rafsim::math::{Pose2, wrap_angle};
use rafsim::robot::route::{Route, RouteStep};
use rafsim::sim::{CameraSensor, Clock};
use rafsim::telemetry::Telemetry;
use rafsim::{Sim, SimConfig, headless_app, headless_app_with};

fn route(start: (f64, f64, f64), steps: Vec<RouteStep>) -> Route {
    Route {
        start: Some(rafsim::level::StartPose {
            x: start.0,
            y: start.1,
            theta_deg: start.2,
        }),
        max_speed: 0.4,
        max_turn_deg: 180.0,
        steps,
    }
}

fn no_camera() -> SimConfig {
    SimConfig {
        camera_hz: 0,
        ..SimConfig::default()
    }
}

/// Runs until the route is done and the robot stands still (or `max_secs`).
fn run(sim: &mut Sim, max_secs: f64) {
    let max = (max_secs * f64::from(sim.setup.config.tick_hz)) as u64;
    while sim.clock.tick < max {
        sim.step();
        if sim.finished() {
            break;
        }
    }
}

#[test]
fn a_one_metre_straight_drive_ends_within_1_cm_and_1_degree() {
    let r = Route::load(&common::root().join("levels/routes/straight_1m.ron")).unwrap();
    // The follower steers on odometry: with random slip (several seeds) and no systematic error
    // (the default robot's would steer it off by its E_d: that is the odometry's test, not this).
    for seed in 0..3 {
        let cfg = SimConfig {
            seed,
            ..no_camera()
        };
        let mut sim = Sim::new(
            &RunSetup::new(common::official_slip_only())
                .with_config(cfg)
                .with_route(r.clone()),
        );
        run(&mut sim, 20.0);
        assert!(sim.finished(), "route done in 20 s");
        let p = sim.physics.robot_pose();
        let err = ((p.x - 0.5).powi(2) + (p.y + 0.4).powi(2)).sqrt();
        assert!(err < 0.01, "seed {seed}: ended at {p:?}, {err} m off");
        assert!(
            wrap_angle(p.theta).abs().to_degrees() < 1.0,
            "seed {seed}: heading {p:?}"
        );
        // And it really drove: 1 m in under 5 s.
        assert!(sim.clock.time() < 5.0, "{}", sim.clock.time());
    }
}

#[test]
fn driving_into_a_warehouse_wall_stops_the_robot_and_the_wheels_slip() {
    // Into outgoing-warehouse slot 2 (empty), straight at the back wall (face at y = -0.565).
    let r = route(
        (0.395, -0.30, -90.0),
        vec![RouteStep::Wheels {
            left: 0.3,
            right: 0.3,
            secs: 3.0,
        }],
    );
    let mut sim = Sim::new(
        &RunSetup::new(common::official_arc())
            .with_config(no_camera())
            .with_route(r),
    );
    run(&mut sim, 5.0);
    let p = sim.physics.robot_pose();
    let front = p.y - sim.robot.config.body[0] / 2.0;
    assert!(
        front > -0.565 - 0.003,
        "front {front} is at the wall face, not through it"
    );
    assert!(front < -0.55, "it did reach the wall: front {front}");
    assert!((p.x - 0.395).abs() < 0.01, "stayed in the slot: {p:?}");
    // The encoders counted 0.9 m of wheel travel; odometry believes it went far beyond the wall.
    let odo = sim.odometry.pose;
    assert!(odo.y < p.y - 0.5, "odometry {odo:?} vs truth {p:?}");
}

fn level_with_a_free_part() -> Arc<LoadedLevel> {
    let mut l = common::official();
    l.level.slots.push(PartSlot {
        name: "FREE".into(),
        kind: SlotKind::Outgoing,
        centre: (0.1, -0.25),
        footprint: (0.09, 0.06),
    });
    l.level.parts = vec![PartSpawn {
        slot: "FREE".into(),
        kind: PartKind::Red,
    }];
    Arc::new(l)
}

#[test]
fn a_pushed_part_moves() {
    let level = level_with_a_free_part();
    let r = route(
        (-0.15, -0.25, 0.0),
        vec![RouteStep::Wheels {
            left: 0.3,
            right: 0.3,
            secs: 1.5,
        }],
    );
    let mut sim = Sim::new(
        &RunSetup::new(level.clone())
            .with_config(no_camera())
            .with_route(r),
    );
    let before = sim.physics.part_poses()[0].centre;
    run(&mut sim, 3.0);
    let after = sim.physics.part_poses()[0].centre;
    assert!(after.x - before.x > 0.15, "pushed from {before} to {after}");
    assert!(
        (after.z - before.z).abs() < 0.01,
        "still on the floor: {after}"
    );
    // The robot was slowed by the part but kept in contact behind it.
    let robot = sim.physics.robot_pose();
    assert!(robot.x < after.x, "{robot:?} behind {after}");

    // Standing still, a part does not move.
    let mut idle = Sim::new(
        &RunSetup::new(level)
            .with_config(no_camera())
            .with_start(Pose2::new(-0.5, -0.25, 0.0)),
    );
    for _ in 0..200 {
        idle.step();
    }
    let rest = idle.physics.part_poses()[0].centre;
    assert!((rest - before).length() < 1e-3, "{before} -> {rest}");
}

fn tour() -> Route {
    Route::load(&common::root().join("levels/routes/tour.ron")).unwrap()
}

/// CSV and every camera frame's bytes of a run through the ECS app.
fn app_run(seed: u64, ticks: u64) -> (String, Vec<Vec<u8>>) {
    let cfg = SimConfig {
        seed,
        ..SimConfig::default()
    };
    let mut app = headless_app(
        RunSetup::new(common::official_arc())
            .with_config(cfg)
            .with_route(tour()),
    );
    let mut frames = Vec::new();
    for _ in 0..ticks {
        app.update();
        let tick = app.world().resource::<Clock>().tick;
        if let Some(f) = &app.world().resource::<CameraSensor>().latest
            && f.tick == tick
        {
            frames.push(f.frame.pixels.clone());
        }
    }
    (app.world().resource::<Telemetry>().to_csv(), frames)
}

#[test]
fn the_same_route_twice_gives_byte_identical_csv_and_frames() {
    let (csv_a, frames_a) = app_run(5, 300);
    let (csv_b, frames_b) = app_run(5, 300);
    assert_eq!(csv_a, csv_b);
    assert_eq!(frames_a, frames_b);
    assert_eq!(frames_a.len(), 90, "30 Hz for 3 s");
    // A different seed changes the odometry noise (and so the run).
    let (csv_c, _) = app_run(6, 300);
    assert_ne!(csv_a, csv_c);
}

#[test]
fn the_app_and_the_plain_sim_agree_tick_for_tick() {
    let cfg = SimConfig {
        seed: 3,
        ..no_camera()
    };
    let setup = RunSetup::new(common::official_arc())
        .with_config(cfg)
        .with_route(tour());
    let mut app = headless_app(setup.clone());
    let mut sim = Sim::new(&setup);
    for n in 1..=400u64 {
        app.update();
        sim.step();
        assert_eq!(
            app.world().resource::<Clock>().tick,
            n,
            "one update is one fixed step"
        );
    }
    assert_eq!(
        app.world().resource::<Telemetry>().to_csv(),
        sim.telemetry.to_csv()
    );
}

#[test]
fn the_tour_stays_clear_of_solids_and_ends_near_the_start() {
    // Steered on odometry, as the follower is: slip only (see the test above).
    let level = common::official_slip_only();
    let mut sim = Sim::new(
        &RunSetup::new(level.clone())
            .with_config(SimConfig {
                seed: 1,
                ..no_camera()
            })
            .with_route(tour()),
    );
    run(&mut sim, 90.0);
    assert!(sim.finished(), "tour done in {} s", sim.clock.time());
    for r in &sim.telemetry.records {
        assert!(
            level.robot_fits(&r.truth),
            "touched a solid at t = {}: {:?}",
            r.time,
            r.truth
        );
    }
    let end = sim.physics.robot_pose();
    assert!(
        (end.x + 0.6).abs() < 0.05 && (end.y + 0.45).abs() < 0.05,
        "{end:?}"
    );
}

#[test]
fn cli_drive_writes_csv_and_frames() {
    let dir = common::tmp();
    let csv = dir.path().join("run.csv");
    let frames = dir.path().join("frames");
    let out = common::run(&[
        "drive",
        "--level",
        "levels/robotatfactory4.ron",
        "--route",
        "levels/routes/straight_1m.ron",
        "--out",
        common::p(&csv),
        "--frames",
        common::p(&frames),
        "--camera-hz",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(rafsim::telemetry::CSV_HEADER));
    let rows = lines.count();
    assert!(rows > 100, "{rows} ticks");
    let pngs = std::fs::read_dir(&frames).unwrap().count();
    assert_eq!(
        pngs as f64,
        (rows as f64 * 5.0 / 100.0).floor(),
        "5 Hz of {rows} ticks"
    );

    let bad_route = dir.path().join("bad.ron");
    std::fs::write(&bad_route, "Route(steps: [GoTo(x: 1.0, z: 2.0)])").unwrap();
    let out = common::run(&[
        "drive",
        "--level",
        "levels/robotatfactory4.ron",
        "--route",
        common::p(&bad_route),
        "--out",
        common::p(&dir.path().join("never.csv")),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.ron:1:"), "{err}");
    assert!(!dir.path().join("never.csv").exists());
}

/// A run with the camera, the detector and three localizers: the whole tick.
fn localized(seed: u64) -> RunSetup {
    use rafsim::localization::LocalizerSpec;
    RunSetup::new(common::official_arc())
        .with_config(SimConfig {
            seed,
            camera_hz: 10,
            ..SimConfig::default()
        })
        .with_route(tour())
        .with_localizers(
            rafsim::vision::Backend::Rust,
            vec![
                LocalizerSpec::Truth,
                LocalizerSpec::Odometry,
                LocalizerSpec::AnalyticEkf,
            ],
        )
}

/// Telemetry, estimates and commands of an app's run, as text.
fn app_logs(app: &bevy::app::App) -> (String, String, Vec<rafsim::robot::DriveCommand>) {
    let w = app.world();
    (
        w.resource::<Telemetry>().to_csv(),
        w.resource::<rafsim::telemetry::EstimateLog>().to_csv(),
        w.resource::<rafsim::control::CommandLog>().commands.clone(),
    )
}

#[test]
fn restarting_a_run_in_the_same_app_gives_what_a_fresh_app_gives() {
    let mut app = headless_app(localized(1));
    for _ in 0..150 {
        app.update();
    }
    let first = app_logs(&app);
    assert_eq!(app.world().resource::<Clock>().tick, 150);
    // A new seed in the run's setup restarts the run in the same app.
    app.world_mut().resource_mut::<RunSetup>().config.seed = 2;
    for _ in 0..300 {
        app.update();
    }
    assert_eq!(app.world().resource::<Clock>().tick, 300, "restarted at 0");
    let restarted = app_logs(&app);

    let mut fresh = headless_app(localized(2));
    for _ in 0..300 {
        fresh.update();
    }
    let fresh_logs = app_logs(&fresh);
    assert_eq!(restarted.0, fresh_logs.0, "telemetry");
    assert_eq!(restarted.1, fresh_logs.1, "estimates");
    assert_eq!(restarted.2, fresh_logs.2, "commands");
    assert_eq!(restarted.1.lines().count(), 301, "a header and 300 ticks");
    // The seed mattered (odometry slip), so the comparison could fail.
    assert_ne!(first.0, restarted.0[..first.0.len()]);

    // The same whole tick without an app: the same records to the byte.
    let mut sim = Sim::new(&localized(2));
    for _ in 0..300 {
        sim.step();
    }
    assert_eq!(sim.telemetry.to_csv(), fresh_logs.0);
    assert_eq!(sim.estimate_log.to_csv(), fresh_logs.1);
    assert_eq!(sim.commands.commands, fresh_logs.2);
}

#[test]
fn marking_the_setup_changed_restarts_the_same_run() {
    use bevy::prelude::DetectChangesMut;
    let setup = RunSetup::new(common::official_arc())
        .with_config(no_camera())
        .with_route(tour());
    let mut app = headless_app(setup);
    for _ in 0..120 {
        app.update();
    }
    let before = app.world().resource::<Telemetry>().to_csv();
    // As the window's R key does.
    app.world_mut().resource_mut::<RunSetup>().set_changed();
    for _ in 0..120 {
        app.update();
    }
    assert_eq!(app.world().resource::<Telemetry>().to_csv(), before);
}

#[test]
fn a_recorded_run_replays_to_the_same_telemetry_and_ends_with_it() {
    use rafsim::control::ControllerSetup;
    let setup = RunSetup::new(common::official_arc())
        .with_config(SimConfig {
            seed: 4,
            ..no_camera()
        })
        .with_route(tour());
    let mut sim = Sim::new(&setup);
    run(&mut sim, 90.0);
    assert!(sim.finished());
    let mut replay_setup = setup.clone();
    replay_setup.controller = ControllerSetup::Replay(std::sync::Arc::new(sim.commands.clone()));
    // The route brought its start pose; a replay must be told it.
    replay_setup.start = Some(setup.start_pose());
    let mut replay = Sim::new(&replay_setup);
    run(&mut replay, 90.0);
    assert!(replay.finished());
    assert_eq!(replay.clock.tick, sim.clock.tick);
    assert_eq!(replay.telemetry.to_csv(), sim.telemetry.to_csv());
    assert_eq!(replay.commands, sim.commands);
}

#[test]
fn the_sim_plugin_reads_nothing_when_it_is_added() {
    use bevy::prelude::*;
    // SimPlugin before the time plugins, the setup inserted last: the same run as headless_app.
    let setup = RunSetup::new(common::official_arc())
        .with_config(no_camera())
        .with_route(tour());
    let mut app = App::new();
    app.add_plugins(rafsim::SimPlugin)
        .add_plugins(MinimalPlugins)
        .insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
            std::time::Duration::from_secs_f64(setup.config.dt()),
        ))
        .insert_resource(setup.clone());
    app.finish();
    app.cleanup();
    for _ in 0..101 {
        app.update();
    }
    let mut reference = headless_app(setup);
    for _ in 0..100 {
        reference.update();
    }
    assert_eq!(app.world().resource::<Clock>().tick, 100);
    assert_eq!(
        app.world().resource::<Telemetry>().to_csv(),
        reference.world().resource::<Telemetry>().to_csv()
    );
    assert_eq!(
        *app.world().resource::<State<rafsim::RunState>>().get(),
        rafsim::RunState::Running
    );
}

#[test]
fn a_run_ends_when_its_route_is_done_and_the_app_stops_ticking() {
    let r = Route::load(&common::root().join("levels/routes/straight_1m.ron")).unwrap();
    let mut app = headless_app(
        RunSetup::new(common::official_arc())
            .with_config(no_camera())
            .with_route(r),
    );
    let mut ended_at = None;
    for _ in 0..1000 {
        app.update();
        if ended_at.is_none()
            && app.world().resource::<rafsim::sim::RunStatus>().ended
                == Some(rafsim::sim::RunEnd::ControllerDone)
        {
            ended_at = Some(app.world().resource::<Clock>().tick);
        }
    }
    let end = ended_at.expect("the route ended");
    assert!(end < 500, "{end}");
    assert_eq!(
        app.world().resource::<Clock>().tick,
        end,
        "no tick after the end"
    );
    assert_eq!(
        *app.world()
            .resource::<bevy::prelude::State<rafsim::RunState>>()
            .get(),
        rafsim::RunState::Ended
    );
}

#[test]
fn holding_the_run_pauses_between_ticks_and_changes_nothing_it_computes() {
    let setup = RunSetup::new(common::official_arc())
        .with_config(SimConfig {
            seed: 4,
            ..no_camera()
        })
        .with_route(tour());
    let mut free = headless_app(setup.clone());
    let mut held = headless_app_with(setup, |app| {
        app.insert_resource(rafsim::HoldAt(Some(50)));
    });
    for _ in 0..120 {
        held.update();
    }
    assert_eq!(held.world().resource::<Clock>().tick, 50, "held at tick 50");
    // One more step, as the window's N key gives.
    held.world_mut().resource_mut::<rafsim::HoldAt>().0 = Some(51);
    held.update();
    held.update();
    assert_eq!(held.world().resource::<Clock>().tick, 51);
    held.world_mut().resource_mut::<rafsim::HoldAt>().0 = None;
    for _ in 0..249 {
        held.update();
    }
    for _ in 0..300 {
        free.update();
    }
    assert_eq!(held.world().resource::<Clock>().tick, 300);
    assert_eq!(
        held.world().resource::<Telemetry>().to_csv(),
        free.world().resource::<Telemetry>().to_csv(),
        "a paused run goes on exactly as one never paused"
    );
}

#[test]
fn the_history_renders_every_frame_again_and_reruns_the_localizers_to_the_same_estimates() {
    use rafsim::localization::{EkfTuning, Roster};
    use rafsim::telemetry::history::{History, Rerun, mean_errors};
    let setup = localized(8);
    let mut app = headless_app_with(setup.clone(), |app| {
        app.insert_resource(History::default());
    });
    let mut captured = Vec::new();
    for _ in 0..900 {
        app.update();
        let tick = app.world().resource::<Clock>().tick;
        if let Some(f) = &app.world().resource::<CameraSensor>().latest
            && f.tick == tick
        {
            captured.push((f.tick, f.frame.pixels.clone()));
        }
    }
    // Every frame rendered again from its record is the frame the detector read.
    app.world_mut()
        .resource_scope(|w, mut camera: bevy::prelude::Mut<CameraSensor>| {
            let history = w.resource::<History>();
            let field = w.resource::<rafsim::field::Field>();
            assert_eq!(history.frames.len(), captured.len());
            for (rec, (tick, pixels)) in history.frames.iter().zip(&captured).step_by(7) {
                assert_eq!(rec.tick, *tick);
                let again = camera.render(&field.scene, &rec.parts, &rec.robot_pose, rec.index);
                assert!(again.pixels == *pixels, "frame at tick {tick} differs");
            }
        });
    let w = app.world();
    let history = w.resource::<History>();
    assert_eq!(history.ticks.len(), 900);
    assert_eq!(history.frames.len(), captured.len());
    assert_eq!(history.frames.len(), 90, "10 Hz for 9 s");
    let seen: usize = history
        .frames
        .iter()
        .map(|f| f.markers.as_ref().map_or(0, |m| m.len()))
        .sum();
    assert!(seen > 50, "the tour sees markers: {seen}");
    assert_eq!(history.frame_at(15).map(|f| f.tick), Some(10));
    assert_eq!(history.frame_at(5).map(|f| f.tick), None);
    // The run's own localizers over the history: the run's own estimates, tick for tick.
    let log = w.resource::<rafsim::telemetry::EstimateLog>();
    let level = &setup.level;
    let roster = || Roster::new(&setup.localizers, level, setup.start_pose());
    let mut rerun = Rerun::new(roster());
    let mut steps = 0;
    while !rerun.step(history, 100) {
        steps += 1;
    }
    assert_eq!(steps, 8, "900 ticks in steps of 100");
    assert_eq!(rerun.log.names, log.names);
    assert!(rerun.log.records == log.records, "the rerun differs");
    // What if the gate refused every marker: the analytic EKF becomes dead reckoning.
    let closed = EkfTuning {
        gate: 0.0,
        ..EkfTuning::default()
    };
    let mut rerun = Rerun::new(Roster::tuned(
        &setup.localizers,
        level,
        setup.start_pose(),
        &closed,
    ));
    rerun.step(history, usize::MAX);
    let last = rerun.log.records.last().unwrap();
    let (odo, ekf) = (last.estimates[1].unwrap(), last.estimates[2].unwrap());
    assert_eq!(odo.pose, ekf.pose, "no fix: the EKF is dead reckoning");
    assert!(
        rerun
            .log
            .records
            .iter()
            .all(|r| !r.estimates[2].unwrap().fix)
    );
    let errors = mean_errors(log, history);
    assert_eq!(errors[0], Some(0.0), "the truth");
    assert!(errors[2].unwrap() < 0.05, "{errors:?}");
    // What if the camera had been noisier: every frame rendered and detected again.
    let vision = w
        .resource::<rafsim::vision::perception::Perception>()
        .vision()
        .unwrap()
        .clone();
    let field = w.resource::<rafsim::field::Field>();
    let sensor = w.resource::<CameraSensor>();
    let camera = &field.level.camera;
    let count = std::sync::atomic::AtomicUsize::new(0);
    let same = rafsim::sim::redetect(history, field, camera, &sensor.options, &vision, &|_| {
        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    });
    assert_eq!(count.into_inner(), 90, "progress for every frame");
    let markers = |h: &History| -> Vec<Option<Vec<rafsim::ml::features::MarkerPose>>> {
        h.frames
            .iter()
            .map(|f| f.markers.as_ref().map(|m| m.to_vec()))
            .collect()
    };
    assert!(
        markers(&same) == markers(history),
        "the run's own settings: the run's frames"
    );
    let noisy_options = rafsim::camera::render::RenderOptions {
        noise_sigma: 25.0,
        ..sensor.options.clone()
    };
    let noisy = rafsim::sim::redetect(history, field, camera, &noisy_options, &vision, &|_| {});
    assert!(markers(&noisy) != markers(history));
    let mut rerun = Rerun::new(roster());
    rerun.step(&noisy, usize::MAX);
    assert_eq!(rerun.log.records.len(), log.records.len());
    assert!(
        rerun.log.records != log.records,
        "noisier frames, other estimates"
    );
    // A new run in the same app starts a new history.
    let mut app = app;
    app.world_mut()
        .insert_resource(setup.clone().with_config(SimConfig {
            seed: 9,
            camera_hz: 10,
            ..SimConfig::default()
        }));
    for _ in 0..10 {
        app.update();
    }
    let h = app.world().resource::<History>();
    assert_eq!(h.generation, 1, "the second run of the history");
    assert_eq!(h.ticks.first().map(|t| t.tick), Some(1));
    assert!(h.ticks.len() <= 10);
}

/// No controller is given the truth unless its setup says it drives on it: with the truth in
/// the roster, a controller reads only the estimators (the truth's estimate is `None` to it and
/// absent from its list), and `ControlInput::truth` is `None`; the same controller whose setup
/// says it drives on the truth gets the roster's truth there, from the second tick on (the
/// first tick's estimates are empty), and still not among the estimators.
#[test]
fn only_a_controller_whose_setup_drives_on_the_truth_is_given_it() {
    use rafsim::control::{ControlInput, Controller, ControllerSetup, MakeController};
    use rafsim::localization::{LocalizerId, LocalizerSpec};
    use rafsim::robot::DriveCommand;
    use std::sync::Mutex;
    type Seen = Arc<Mutex<Vec<(bool, bool, Vec<LocalizerId>)>>>;
    #[derive(Debug)]
    struct Probe {
        sees: bool,
        seen: Seen,
    }
    struct ProbeController(Seen);
    impl MakeController for Probe {
        fn make(&self, _: &Arc<LoadedLevel>) -> Box<dyn Controller> {
            Box::new(ProbeController(self.seen.clone()))
        }
        fn sees_truth(&self) -> bool {
            self.sees
        }
    }
    impl Controller for ProbeController {
        fn command(&mut self, input: &ControlInput) -> DriveCommand {
            let ids = input.estimates.iter().map(|e| e.id).collect();
            let hidden = input.estimates.get(LocalizerId::Truth).is_none();
            if let Ok(mut s) = self.0.lock() {
                s.push((input.truth.is_some(), hidden, ids));
            }
            DriveCommand::from_twist(0.1, 0.0, 0.3)
        }
    }
    for sees in [false, true] {
        let seen: Seen = Arc::default();
        let mut setup = RunSetup::new(Arc::new(common::official()))
            .with_config(no_camera())
            .with_localizers(
                rafsim::vision::Backend::Rust,
                vec![LocalizerSpec::Truth, LocalizerSpec::Odometry],
            );
        setup.controller = ControllerSetup::Custom(Arc::new(Probe {
            sees,
            seen: seen.clone(),
        }));
        setup.max_ticks = Some(20);
        let mut sim = Sim::new(&setup);
        while !sim.finished() {
            sim.step();
        }
        let seen = seen.lock().unwrap();
        assert_eq!(seen.len(), 20);
        for (k, (truth, hidden, ids)) in seen.iter().enumerate() {
            assert!(hidden, "tick {k}: the truth among the estimators");
            assert_eq!(*truth, sees && k > 0, "tick {k}");
            let want: &[LocalizerId] = if k > 0 { &[LocalizerId::Odometry] } else { &[] };
            assert_eq!(ids, want, "tick {k}");
        }
    }
}
