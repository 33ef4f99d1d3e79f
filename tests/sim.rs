//! The simulation: driving, collisions, pushing, determinism, and the ECS app.

mod common;

use std::sync::Arc;

use rafsim::level::{LoadedLevel, PartKind, PartSlot, PartSpawn, SlotKind};
use rafsim::math::{Pose2, wrap_angle};
use rafsim::robot::route::{Route, RouteStep};
use rafsim::sim::{CameraSensor, Clock};
use rafsim::telemetry::Telemetry;
use rafsim::{Sim, SimConfig, SimPlugin, headless_app};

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
    let max = (max_secs * f64::from(sim.config.tick_hz)) as u64;
    while sim.clock.tick < max {
        sim.step();
        if sim.route_finished() {
            break;
        }
    }
}

#[test]
fn a_one_metre_straight_drive_ends_within_1_cm_and_1_degree() {
    let r = Route::load(&common::root().join("levels/routes/straight_1m.ron")).unwrap();
    // With the default slip noise, several seeds.
    for seed in 0..3 {
        let cfg = SimConfig {
            seed,
            ..no_camera()
        };
        let mut sim = Sim::new(common::official_arc(), cfg, Some(r.clone()), None);
        run(&mut sim, 20.0);
        assert!(sim.route_finished(), "route done in 20 s");
        let p = sim.physics.0.robot_pose();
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
    let mut sim = Sim::new(common::official_arc(), no_camera(), Some(r), None);
    run(&mut sim, 5.0);
    let p = sim.physics.0.robot_pose();
    let front = p.y - sim.robot.config.body[0] / 2.0;
    assert!(
        front > -0.565 - 0.003,
        "front {front} is at the wall face, not through it"
    );
    assert!(front < -0.55, "it did reach the wall: front {front}");
    assert!((p.x - 0.395).abs() < 0.01, "stayed in the slot: {p:?}");
    // The encoders counted 0.9 m of wheel travel; odometry believes it went far beyond the wall.
    let odo = sim.odometry.0.pose;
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
    let mut sim = Sim::new(level.clone(), no_camera(), Some(r), None);
    let before = sim.physics.0.part_poses()[0].centre;
    run(&mut sim, 3.0);
    let after = sim.physics.0.part_poses()[0].centre;
    assert!(after.x - before.x > 0.15, "pushed from {before} to {after}");
    assert!(
        (after.z - before.z).abs() < 0.01,
        "still on the floor: {after}"
    );
    // The robot was slowed by the part but kept in contact behind it.
    let robot = sim.physics.0.robot_pose();
    assert!(robot.x < after.x, "{robot:?} behind {after}");

    // Standing still, a part does not move.
    let mut idle = Sim::new(level, no_camera(), None, Some(Pose2::new(-0.5, -0.25, 0.0)));
    for _ in 0..200 {
        idle.step();
    }
    let rest = idle.physics.0.part_poses()[0].centre;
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
    let mut app = headless_app(SimPlugin::new(
        common::official_arc(),
        cfg,
        Some(tour()),
        None,
    ));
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
    let mut app = headless_app(SimPlugin::new(
        common::official_arc(),
        cfg.clone(),
        Some(tour()),
        None,
    ));
    let mut sim = Sim::new(common::official_arc(), cfg, Some(tour()), None);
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
    let level = common::official_arc();
    let mut sim = Sim::new(
        level.clone(),
        SimConfig {
            seed: 1,
            ..no_camera()
        },
        Some(tour()),
        None,
    );
    run(&mut sim, 90.0);
    assert!(sim.route_finished(), "tour done in {} s", sim.clock.time());
    for r in &sim.telemetry.records {
        assert!(
            level.robot_fits(&r.truth),
            "touched a solid at t = {}: {:?}",
            r.time,
            r.truth
        );
    }
    let end = sim.physics.0.robot_pose();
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
