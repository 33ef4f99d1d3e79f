//! The referee's rules, each against an expectation worked out by hand from the rules
//! (`shared/field-spec.md` §6, `docs/rules.md`) rather than read back from the referee: what
//! counts as placed and its tolerances, the machines, the penalties, the run's start and end,
//! and a slot's attempts. The first part drives a [`Referee`] over a physics world directly
//! (parts put where a robot would leave them); the second plays whole matches whose robot
//! follows a hand-written command log (a replay), so every time in them is known in advance.
//! A few seconds in all. Default test run only (nothing here uses the detector).
#![cfg(not(feature = "opencv"))]
#![allow(clippy::disallowed_methods)]

mod common;

use std::path::{Path, PathBuf};

use rafsim::competition::referee::Referee;
use rafsim::competition::report::AttemptReport;
use rafsim::competition::rules::{Penalties, Rules};
use rafsim::competition::scenario::{self, Overrides};
use rafsim::competition::{self, Outcome, Record, RecordedAttempt};
use rafsim::control::CommandLog;
use rafsim::level::{PartKind, PartSpawn};
use rafsim::math::Pose2;
use rafsim::physics::Physics;
use rafsim::robot::DriveCommand;

// ---- the referee over a physics world ----

/// A referee and a world with `mix` in IW1.. and no robot in the way.
fn referee(mix: &[PartKind], delay: f64) -> (Referee, Physics, u64) {
    let rules = Rules {
        processing_delay: delay,
        start_delay: 0.0,
        ..Rules::default()
    };
    referee_with(mix, rules, true)
}

fn referee_with(mix: &[PartKind], rules: Rules, started_inside: bool) -> (Referee, Physics, u64) {
    let level = common::official();
    let physics = world(&level, mix);
    let r = Referee::new(&level.level, rules, mix, 100, started_inside, None);
    (r, physics, 0)
}

/// The physics world with `mix` in IW1.. and the robot in the start area, out of the way.
fn world(level: &rafsim::level::LoadedLevel, mix: &[PartKind]) -> Physics {
    let spawns: Vec<PartSpawn> = mix
        .iter()
        .zip(["IW1", "IW2", "IW3", "IW4"])
        .map(|(k, s)| PartSpawn {
            slot: s.into(),
            kind: *k,
        })
        .collect();
    Physics::with_parts(level, Pose2::new(-0.695, -0.355, 0.0), 0.01, &spawns)
}

fn settle(r: &mut Referee, p: &mut Physics, tick: &mut u64, ticks: u64) {
    for _ in 0..ticks {
        p.step();
        *tick += 1;
        r.update(*tick, p, false);
    }
}

/// Puts part `i` into `slot` as the robot would leave it (upright, at rest).
fn put(p: &mut Physics, r: &Referee, i: usize, slot: &str) {
    let level = common::official();
    let s = level.level.slot(slot).unwrap();
    p.place_part(
        i,
        s.centre.0,
        s.centre.1,
        level.level.slot_yaw(s),
        r.parts[i].kind,
    );
}

#[test]
fn a_blue_part_scores_once() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue, PartKind::Blue], 0.0);
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 0, "the incoming warehouse scores nothing");
    put(&mut p, &r, 0, "OW1");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1);
    put(&mut p, &r, 0, "OW3");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1, "the second placement of a Blue scores nothing");
    assert_eq!(r.events.len(), 2);
    assert_eq!(r.events[1].points, 0);
    assert!(r.finish.is_none());
    assert_eq!(r.parts_in_outgoing(), 1);
    put(&mut p, &r, 1, "OW2");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 2);
    assert_eq!(r.parts_in_outgoing(), 2);
    assert!(
        r.finish.is_some(),
        "all parts Blue in the outgoing warehouse: complete"
    );
}

#[test]
fn a_red_part_through_machine_a_then_b_scores_three_times() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Red], 2.0);
    put(&mut p, &r, 0, "MB1");
    settle(&mut r, &mut p, &mut t, 300);
    assert_eq!(r.score, 0, "Red into machine B: wrong machine");
    assert_eq!(r.parts[0].kind, PartKind::Red, "not processed");
    put(&mut p, &r, 0, "MA3");
    settle(&mut r, &mut p, &mut t, 100);
    assert_eq!((r.score, r.parts[0].kind), (1, PartKind::Red), "processing");
    settle(&mut r, &mut p, &mut t, 150);
    assert_eq!(r.parts[0].kind, PartKind::Green, "machine A made it Green");
    assert_eq!(
        r.events[2].tick,
        r.events[1].tick + 200,
        "processed exactly 2 s (200 ticks) after the placement"
    );
    let c = p.part_pose(0).unwrap().centre;
    assert!(
        (c.x + 0.3075).abs() < 0.005 && (c.y + 0.15).abs() < 0.005,
        "in MA4: {c}"
    );
    assert_eq!(r.score, 1, "an output is not a destination");
    put(&mut p, &r, 0, "MB3");
    settle(&mut r, &mut p, &mut t, 250);
    assert_eq!((r.score, r.parts[0].kind), (2, PartKind::Blue));
    put(&mut p, &r, 0, "OW4");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 3);
    assert_eq!(r.score, r.max_score);
    assert_eq!(
        r.parts[0].scored, 3,
        "the part's own count, as the report gives it"
    );
}

#[test]
fn a_part_left_on_a_divider_or_taken_out_early_does_not_count() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue, PartKind::Green], 1.0);
    // Dropped half on the divider between OW1 and OW2 (x 0.31..0.33, 65 mm high).
    p.place_part(0, 0.335, -0.53, 0.0, PartKind::Blue);
    if let Some(b) = p.world.bodies.get_mut(p.parts[0].handle) {
        let mut pose = *b.position();
        pose.translation.z = 0.065 + 0.0325 + 0.002;
        b.set_position(pose, true);
    }
    settle(&mut r, &mut p, &mut t, 300);
    let pose = p.part_pose(0).unwrap();
    assert_eq!(r.score, 0, "on a divider: {pose:?}");
    assert!(pose.rotation.z_axis.z < 0.99, "it tipped: {pose:?}");
    assert!(r.events.is_empty(), "{:?}", r.events);
    // A Green into machine B, taken out before the machine is done: scored once, not processed.
    put(&mut p, &r, 1, "MB1");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1);
    p.place_part(1, 0.0, 0.2, 0.0, PartKind::Green);
    settle(&mut r, &mut p, &mut t, 200);
    assert_eq!(r.parts[1].kind, PartKind::Green, "taken out: not processed");
    put(&mut p, &r, 1, "MB1");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1, "a Green scores in machine B once");
    settle(&mut r, &mut p, &mut t, 150);
    assert_eq!(r.parts[1].kind, PartKind::Blue, "but is processed again");
}

/// Part `i` set at `(x, y)` turned `yaw`, tilted `tilt_deg` about its own long (x) axis, at
/// rest, after every physics step: the referee judges a pose that physics alone would not keep
/// (a part tilted a few degrees falls flat).
fn hold(p: &mut Physics, i: usize, at: (f64, f64, f64), tilt_deg: f64) {
    hold_moving(p, i, at, tilt_deg, 0.0);
}

/// [`hold`], the part sliding along x at `speed` m/s.
fn hold_moving(p: &mut Physics, i: usize, (x, y, yaw): (f64, f64, f64), tilt_deg: f64, speed: f64) {
    use rapier3d::prelude::{Pose, Rotation, Vector};
    let part = &p.parts[i];
    let rotation = Rotation::from_rotation_z(yaw as f32)
        * Rotation::from_rotation_x(tilt_deg.to_radians() as f32);
    let b = p.world.bodies.get_mut(part.handle).unwrap();
    b.set_position(
        Pose::from_parts(
            Vector::new(x as f32, y as f32, part.half.z as f32 + 0.002),
            rotation,
        ),
        false,
    );
    b.set_linvel(Vector::new(speed as f32, 0.0, 0.0), false);
    b.set_angvel(Vector::ZERO, false);
}

fn settle_holding(
    r: &mut Referee,
    p: &mut Physics,
    tick: &mut u64,
    ticks: u64,
    (i, at, tilt_deg): (usize, (f64, f64, f64), f64),
) {
    for _ in 0..ticks {
        p.step();
        hold(p, i, at, tilt_deg);
        *tick += 1;
        r.update(*tick, p, false);
    }
}

/// A slot's centre and the yaw a robot leaves its part at.
fn slot(name: &str) -> (f64, f64, f64) {
    let level = common::official();
    let s = level.level.slot(name).unwrap();
    (s.centre.0, s.centre.1, level.level.slot_yaw(s))
}

/// OW1 is 90 × 60 mm around (0.245, -0.535), its wall's face at y = -0.565 and the aisle
/// towards +y; the part is 90 × 60 mm too, so a part `d` off the centre towards the aisle
/// reaches `d` past the slot's footprint: 19 mm is within the 20 mm tolerance, 21 mm is not.
/// Along x the dividers' faces are at 0.18 and 0.31 (20 mm thick, centred at 0.17 and 0.32):
/// 19 mm off along x still clears them by a millimetre, and counts.
#[test]
fn a_part_19_mm_past_its_slot_counts_and_21_mm_does_not() {
    let blue = [PartKind::Blue; 3];
    let (mut r, mut p, mut t) = referee(&blue, 0.0);
    let (x, y, yaw) = slot("OW1");
    p.place_part(0, x, y + 0.021, yaw, PartKind::Blue);
    settle(&mut r, &mut p, &mut t, 40);
    assert_eq!(r.score, 0, "21 mm towards the aisle: not placed");
    assert!(r.events.is_empty(), "{:?}", r.events);
    p.place_part(0, x, y + 0.019, yaw, PartKind::Blue);
    settle(&mut r, &mut p, &mut t, 40);
    assert_eq!(r.score, 1, "19 mm towards the aisle: placed");
    assert_eq!((r.events[0].slot.as_str(), r.events[0].points), ("OW1", 1));
    // Towards a divider: a part cannot stand 21 mm off along x (it would be in the divider),
    // so that pose is held; 19 mm still clears the divider and stands by itself.
    let (x, y, yaw) = slot("OW2");
    settle_holding(&mut r, &mut p, &mut t, 30, (1, (x - 0.021, y, yaw), 0.0));
    assert_eq!(r.score, 1, "21 mm towards a divider: not placed");
    p.place_part(1, x - 0.019, y, yaw, PartKind::Blue);
    settle(&mut r, &mut p, &mut t, 40);
    assert_eq!(r.score, 2, "19 mm towards a divider: placed");
    // Half a millimetre short of the tolerance in both directions at once: a corner 19.5 mm
    // past two sides still counts.
    let (x, y, yaw) = slot("OW3");
    p.place_part(2, x + 0.0195, y + 0.0195, yaw, PartKind::Blue);
    settle(&mut r, &mut p, &mut t, 40);
    assert_eq!(r.score, 3);
}

/// A part turned in its slot is judged by its true corners: at OW1 (90 × 60 mm, 20 mm of
/// tolerance) a part turned 30° reaches 45 sin 30° + 30 cos 30° = 48.5 mm from the centre in y,
/// inside the 50 mm allowed; turned 35°, 45 sin 35° + 30 cos 35° = 50.4 mm, outside. Both ways
/// round (the two diagonals). The poses are held (physics would push the part off the wall).
#[test]
fn a_turned_part_counts_only_while_its_corners_are_inside() {
    // Two parts, so that the first placed does not complete the run (the referee stops then).
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue, PartKind::Blue], 0.0);
    let (x, y, yaw) = slot("OW1");
    for turn in [35.0f64, -35.0] {
        settle_holding(
            &mut r,
            &mut p,
            &mut t,
            20,
            (0, (x, y, yaw + turn.to_radians()), 0.0),
        );
        assert_eq!(r.score, 0, "turned {turn}°: a corner outside");
    }
    settle_holding(
        &mut r,
        &mut p,
        &mut t,
        20,
        (0, (x, y, yaw - 30f64.to_radians()), 0.0),
    );
    assert_eq!(r.score, 1, "turned −30°: inside");
    // Scored once as Blue; turned the other way it is placed again, and scores nothing.
    settle_holding(
        &mut r,
        &mut p,
        &mut t,
        20,
        (0, (x, y, yaw + 35f64.to_radians()), 0.0),
    );
    settle_holding(
        &mut r,
        &mut p,
        &mut t,
        20,
        (0, (x, y, yaw + 30f64.to_radians()), 0.0),
    );
    assert_eq!((r.score, r.events.len()), (1, 2), "{:?}", r.events);
    assert_eq!(r.parts[0].scored, 1);
}

/// Each of a turned part's four corners counts: turned ±30° (48.5 mm of the 50 allowed in y,
/// from one diagonal's two corners) and moved 2 mm towards or away from the wall, exactly one
/// corner is 50.5 mm out, and the part is not placed; in each of the four cases a different
/// corner.
#[test]
fn every_corner_of_a_turned_part_is_checked() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue, PartKind::Blue], 0.0);
    let (x, y, yaw) = slot("OW1");
    for turn in [30.0f64, -30.0] {
        for dy in [0.002, -0.002] {
            let at = (x, y + dy, yaw + turn.to_radians());
            settle_holding(&mut r, &mut p, &mut t, 10, (0, at, 0.0));
            assert_eq!(r.score, 0, "turned {turn}°, moved {dy} m: one corner out");
        }
    }
    settle_holding(
        &mut r,
        &mut p,
        &mut t,
        10,
        (0, (x, y, yaw + 30f64.to_radians()), 0.0),
    );
    assert_eq!(r.score, 1, "turned 30°, centred: inside");
}

/// The rules' tilt limit (5° by default): a part leaning 6° (either way) is not placed, and
/// becomes placed when it leans only 4°.
#[test]
fn a_part_tilted_4_degrees_counts_and_6_degrees_does_not() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue], 0.0);
    let ow1 = slot("OW1");
    settle_holding(&mut r, &mut p, &mut t, 30, (0, ow1, 6.0));
    assert_eq!(r.score, 0, "6°: leaning, not placed");
    assert!(r.events.is_empty(), "{:?}", r.events);
    settle_holding(&mut r, &mut p, &mut t, 30, (0, ow1, -6.0));
    assert_eq!(r.score, 0, "6° the other way");
    settle_holding(&mut r, &mut p, &mut t, 30, (0, ow1, 4.0));
    assert_eq!(r.score, 1, "4°: placed");
    assert_eq!(r.events.len(), 1);
}

/// A part is placed only at rest (below 5 mm/s): one sliding through its slot at 6 mm/s is not
/// judged, at 4 mm/s it is.
#[test]
fn a_part_still_moving_is_not_placed() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Blue], 0.0);
    let ow1 = slot("OW1");
    for (speed, score) in [(0.006, 0), (0.004, 1)] {
        for _ in 0..30 {
            p.step();
            hold_moving(&mut p, 0, ow1, 0.0, speed);
            t += 1;
            r.update(t, &mut p, false);
        }
        assert_eq!(r.score, score, "at {speed} m/s");
    }
}

/// The rules' table sends Intermediate (Green) parts to machine B only: a Green in machine A's
/// input is a wrong placement, worth nothing, and the machine does not touch it.
#[test]
fn a_green_part_in_machine_a_is_a_wrong_placement_and_stays_green() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Green], 1.0);
    put(&mut p, &r, 0, "MA1");
    settle(&mut r, &mut p, &mut t, 300);
    assert_eq!(r.score, 0);
    assert_eq!(r.events.len(), 1, "{:?}", r.events);
    let e = &r.events[0];
    assert_eq!(
        (e.slot.as_str(), e.kind, e.points, e.what.as_str()),
        ("MA1", PartKind::Green, 0, "wrong place for a Green part")
    );
    assert_eq!(r.parts[0].kind, PartKind::Green, "not processed");
    let (x, y, _) = slot("MA1");
    let c = p.part_pose(0).unwrap().centre;
    assert!(
        (c.x - x).abs() < 0.005 && (c.y - y).abs() < 0.005,
        "still in MA1: {c}"
    );
    put(&mut p, &r, 0, "MB3");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1, "then into machine B: correct");
}

/// A machine whose output slot is taken holds its processed part until the output is cleared
/// (and the other machine goes on meanwhile):
/// Red into MA1 at 1 s delay with a part standing in MA2 (the output behind MA1) stays Red for
/// over 3 s, while a Green put into machine B after it comes out on time; MA2 cleared, machine
/// A hands its part to MA2 as Green at the next tick.
#[test]
fn an_occupied_output_makes_the_machine_wait() {
    let mix = [PartKind::Red, PartKind::Blue, PartKind::Green];
    let (mut r, mut p, mut t) = referee(&mix, 1.0);
    put(&mut p, &r, 1, "MA2");
    put(&mut p, &r, 0, "MA1");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(r.score, 1, "Red into machine A: correct");
    // Machine B is not held up by machine A's wait: a Green in MB1 comes out 1 s after.
    put(&mut p, &r, 2, "MB1");
    settle(&mut r, &mut p, &mut t, 150);
    assert_eq!(
        r.parts[2].kind,
        PartKind::Blue,
        "machine B went on: {:?}",
        r.events
    );
    let green = r.events.iter().find(|e| e.slot == "MB1").unwrap().tick;
    let blue = r.events.iter().find(|e| e.slot == "MB2").unwrap().tick;
    assert_eq!(blue, green + 100);
    let placed = r.events[0].tick;
    settle(&mut r, &mut p, &mut t, 300);
    assert!(t >= placed + 100 + 200, "2 s past the 1 s delay");
    assert_eq!(
        r.parts[0].kind,
        PartKind::Red,
        "MA2 occupied: the machine waits"
    );
    assert!(r.events.iter().all(|e| e.slot != "MA2"), "{:?}", r.events);
    p.place_part(1, 0.0, 0.3, 0.0, PartKind::Blue);
    let cleared = t;
    settle(&mut r, &mut p, &mut t, 5);
    assert_eq!(r.parts[0].kind, PartKind::Green, "output free: processed");
    let e = r.events.last().unwrap();
    assert_eq!(
        (e.slot.as_str(), e.kind, e.what.as_str()),
        ("MA2", PartKind::Green, "processed: Red into Green")
    );
    assert_eq!(e.tick, cleared + 1, "at the first tick the output is free");
    let (x, y, _) = slot("MA2");
    let c = p.part_pose(0).unwrap().centre;
    assert!(
        (c.x - x).abs() < 0.005 && (c.y - y).abs() < 0.005,
        "in MA2: {c}"
    );
}

/// Two machines work at once, each on its own clock: a Green into MB1, then half a second later
/// a Red into MA1, both at 1 s: the Green comes out first, 1 s after its own placement, while
/// the Red is still in the machine.
#[test]
fn two_machines_work_at_once() {
    let (mut r, mut p, mut t) = referee(&[PartKind::Green, PartKind::Red], 1.0);
    put(&mut p, &r, 0, "MB1");
    settle(&mut r, &mut p, &mut t, 50);
    put(&mut p, &r, 1, "MA1");
    settle(&mut r, &mut p, &mut t, 80);
    assert_eq!(r.score, 2);
    let green_in = r.events[0].tick;
    assert_eq!(r.parts[0].kind, PartKind::Blue, "{:?}", r.events);
    assert_eq!(r.parts[1].kind, PartKind::Red, "still in machine A");
    let out = r
        .events
        .iter()
        .find(|e| e.slot == "MB2")
        .expect("processed into MB2");
    assert_eq!(out.tick, green_in + 100);
    settle(&mut r, &mut p, &mut t, 100);
    assert_eq!(r.parts[1].kind, PartKind::Green);
}

/// Each penalty with its own value, so each shows by its seconds: the start outside the area,
/// a part knocked over (more than 45°) and a part outside every slot, both for part 0 lying on
/// its side in the open; part 1 in the outgoing warehouse and part 2 in the incoming one earn
/// nothing; a part held by the magnet would not count (not tested here: no robot).
#[test]
fn every_penalty_is_listed_with_its_own_seconds() {
    let rules = Rules {
        start_delay: 0.0,
        penalties: Penalties {
            start_outside_area: 30.0,
            part_knocked_over: 7.0,
            part_outside_slots: 11.0,
        },
        ..Rules::default()
    };
    let mix = [PartKind::Blue; 3];
    let (mut r, mut p, mut t) = referee_with(&mix, rules.clone(), false);
    put(&mut p, &r, 1, "OW1");
    settle_holding(&mut r, &mut p, &mut t, 30, (0, (0.0, 0.3, 0.0), 90.0));
    let got: Vec<(String, f64)> = r.penalties(&p);
    assert_eq!(
        got,
        [
            ("start outside the start area".to_string(), 30.0),
            ("part 0 knocked over".to_string(), 7.0),
            ("part 0 outside every slot".to_string(), 11.0),
        ]
    );
    // Knocked over means tilted more than 45°: 40° is not, 50° is.
    for (tilt, knocked) in [(40.0, false), (50.0, true)] {
        settle_holding(&mut r, &mut p, &mut t, 5, (0, (0.0, 0.3, 0.0), tilt));
        let got = r.penalties(&p);
        assert_eq!(
            got.iter().any(|(w, _)| w == "part 0 knocked over"),
            knocked,
            "{tilt}°: {got:?}"
        );
    }
    settle_holding(&mut r, &mut p, &mut t, 5, (0, (0.0, 0.3, 0.0), 90.0));
    // Started inside, the same world: the start's penalty goes.
    let (r2, _, _) = referee_with(&mix, rules, true);
    assert_eq!(r2.penalties(&p).len(), 2);
    // Penalties of 0 s (the default: the rules give no values) are not listed at all.
    let (r3, _, _) = referee_with(&mix, Rules::default(), false);
    assert!(r3.penalties(&p).is_empty());
}

// ---- whole matches, the robot following a hand-written command log ----

/// Ticks per second of every run, and the referee's go (`start_delay` 0.5 s).
const HZ: u64 = 100;
const GO: u64 = 50;

/// The robot standing still for `n` ticks.
fn still(n: usize) -> Vec<DriveCommand> {
    vec![DriveCommand::STOP; n]
}

/// The robot turning on the spot at a crawl for `n` ticks: moving, as the referee sees it (the
/// wheels turn), but it goes nowhere and touches nothing.
fn creep(n: usize) -> Vec<DriveCommand> {
    let c = DriveCommand {
        left: -1e-4,
        right: 1e-4,
        magnet: false,
    };
    vec![c; n]
}

/// Straight ahead (or back, `v` < 0) at `v` m/s for `n` ticks, the magnet on or off.
fn straight(v: f64, magnet: bool, n: usize) -> Vec<DriveCommand> {
    vec![
        DriveCommand {
            left: v,
            right: v,
            magnet,
        };
        n
    ]
}

/// A scenario file in `dir` on `level` (the official one when `None`): the truth drives, no
/// camera, seed 5, `rules` (RON fields) added to the slot's time limit.
fn scenario_file(
    dir: &Path,
    round: u8,
    time_limit: f64,
    rules: &str,
    level: Option<&Path>,
) -> PathBuf {
    let level = level.map_or_else(common::official_path, Path::to_path_buf);
    let text = format!(
        "Scenario(name: \"referee test\", level: {:?}, round: {round}, seed: 5, driver: \"truth\", \
         camera_hz: 0, rules: (time_limit: {time_limit}, {rules}))",
        level.display().to_string()
    );
    let path = dir.join(format!("round{round}_{time_limit}.ron"));
    std::fs::write(&path, text).unwrap();
    path
}

/// A record of `logs` (one per attempt, seeds 40, 41, …, where the scenario's would be 5, 6, …)
/// for the scenario at `path`, as `rafsim match --record` writes them.
fn record(path: &Path, logs: &[Vec<DriveCommand>]) -> Record {
    let prep = scenario::load(path, &Overrides::default()).expect("the scenario loads");
    Record {
        format: competition::RECORD_FORMAT.into(),
        version: 1,
        scenario_path: path.display().to_string(),
        scenario_text: std::fs::read_to_string(path).unwrap(),
        level_fnv: competition::level_fnv(&prep),
        overrides: Overrides::default(),
        attempts: logs
            .iter()
            .enumerate()
            .map(|(k, c)| RecordedAttempt {
                seed: 40 + k as u64,
                clock_start: None,
                commands: CommandLog {
                    commands: c.clone(),
                },
            })
            .collect(),
    }
}

/// Plays `logs` as the attempts of the scenario at `path`.
fn play(path: &Path, logs: &[Vec<DriveCommand>]) -> Outcome {
    let rec = record(path, logs);
    assert_eq!(u64::from(rafsim::sim::SimConfig::default().tick_hz), HZ);
    common::play_match(path, &Overrides::default(), Some(&rec))
}

fn ends(o: &Outcome) -> Vec<&str> {
    o.report.attempts.iter().map(|a| a.end.as_str()).collect()
}

/// A robot that moves before the referee's go is a false start; the clock runs from the go
/// either way, and the run ends when its time limit passes, at exactly the limit.
#[test]
fn moving_before_the_go_is_a_false_start_and_the_time_limit_ends_the_run() {
    let dir = common::tmp();
    let path = scenario_file(dir.path(), 1, 20.0, "", None);
    for (log, false_start) in [
        (creep(5000), true),
        ([still(45), creep(5000)].concat(), true),
        ([still(55), creep(5000)].concat(), false),
        ([still(60), creep(5000)].concat(), false),
    ] {
        let o = play(&path, &[log]);
        let a = &o.report.attempts[0];
        assert_eq!(a.false_start, false_start);
        assert_eq!(a.clock_start_tick, Some(GO), "the clock runs from the go");
        assert_eq!(a.end, "TimeLimit");
        assert_eq!(a.run_time, 20.0);
        assert_eq!(a.ticks, GO + 20 * HZ);
        assert_eq!((a.score, a.total_time), (0, 20.0));
    }
}

/// Rounds 2 and 3: each attempt takes at least a minute of the slot (§6: consecutive attempts
/// start ≥ 1 min apart); round 1 has no gap. Attempts of ~10 s then one that would run for
/// ever: in a 130 s round-2 slot the third gets 130 − 60 − 60 = 10 s; in a 110 s slot there is
/// no time left for it; in round 1 it gets what the first two left. Each attempt's seed is the
/// scenario's plus its index, so the parts are drawn again.
#[test]
fn attempts_share_the_slot_with_a_minute_between_them_in_rounds_2_and_3() {
    let dir = common::tmp();
    let short = [still(60), creep(1000)].concat();
    let logs = [short.clone(), short, [still(60), creep(100_000)].concat()];
    let o = play(&scenario_file(dir.path(), 2, 130.0, "", None), &logs);
    assert_eq!(ends(&o), ["ControllerDone", "ControllerDone", "TimeLimit"]);
    let a = &o.report.attempts;
    for short in &a[..2] {
        assert!((10.0..10.5).contains(&short.run_time), "{}", short.run_time);
    }
    assert_eq!(a[2].run_time, 10.0, "130 s − 60 − 60");
    let seeds: Vec<u64> = a.iter().map(|a| a.seed).collect();
    assert_eq!(seeds, [40, 41, 42], "a replay plays the recorded seeds");

    let o = play(&scenario_file(dir.path(), 2, 110.0, "", None), &logs);
    assert_eq!(
        ends(&o),
        ["ControllerDone", "ControllerDone"],
        "110 − 120 s: no third"
    );

    // An attempt longer than the gap takes its own run time of the slot: ~70 s of 150, then
    // the second gets what is left, 150 − 70.
    let long = [still(60), creep(7000)].concat();
    let forever = [still(60), creep(100_000)].concat();
    let o = play(
        &scenario_file(dir.path(), 2, 150.0, "", None),
        &[long, forever],
    );
    assert_eq!(ends(&o), ["ControllerDone", "TimeLimit"]);
    let a = &o.report.attempts;
    assert!((70.0..70.5).contains(&a[0].run_time), "{}", a[0].run_time);
    let left = 150.0 - a[0].run_time;
    assert!(
        a[1].run_time >= left && a[1].run_time < left + 1.0 / HZ as f64 + 1e-9,
        "{left} s left, ran {}",
        a[1].run_time
    );

    let o = play(&scenario_file(dir.path(), 1, 110.0, "", None), &logs);
    assert_eq!(ends(&o), ["ControllerDone", "ControllerDone", "TimeLimit"]);
    let a = &o.report.attempts;
    let left = 110.0 - a[0].run_time - a[1].run_time;
    assert!(
        a[2].run_time >= left && a[2].run_time < left + 1.0 / HZ as f64 + 1e-9,
        "round 1, no gap: {} s left, ran {}",
        left,
        a[2].run_time
    );
}

/// A scenario's attempt k is played with seed + k, and the incoming layout is drawn from it.
#[test]
fn each_attempt_draws_the_parts_again_from_seed_plus_k() {
    let dir = common::tmp();
    let path = scenario_file(dir.path(), 3, 600.0, "", None);
    let prep = scenario::load(&path, &Overrides::default()).unwrap();
    let specs = common::localizer_specs(&prep);
    let layouts: Vec<String> = (0..6)
        .map(|k| {
            let setup = competition::attempt_setup(&prep, &specs, k, 600.0, None);
            assert_eq!(setup.config.seed, 5 + u64::from(k));
            let app = rafsim::headless_app(setup);
            app.world()
                .resource::<Referee>()
                .parts
                .iter()
                .map(|p| format!("{:?}", p.kind))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    let mut distinct = layouts.clone();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() > 1, "six attempts, one layout: {layouts:?}");
}

/// A robot started outside the start area pays its penalty, added to the run's time; one
/// started inside does not. The level's start pose moved 175 mm right: its centre stays in the
/// area (the level's own check), its body (105 mm wide, across x at 90°) reaches past x = -0.491.
#[test]
fn a_start_outside_the_area_adds_its_penalty_to_the_total_time() {
    let dir = common::tmp();
    let moved = dir.path().join("moved_start.ron");
    let text = common::official_text();
    let from = "start_pose: (x: -0.695, y: -0.355, theta_deg: 90.0)";
    assert!(text.contains(from));
    std::fs::write(
        &moved,
        text.replace(from, "start_pose: (x: -0.52, y: -0.355, theta_deg: 90.0)"),
    )
    .unwrap();
    let rules = "penalties: (start_outside_area: 25.0)";
    let log = [still(60), creep(500)].concat();
    let o = play(
        &scenario_file(dir.path(), 1, 600.0, rules, Some(&moved)),
        std::slice::from_ref(&log),
    );
    let a = &o.report.attempts[0];
    assert!(!a.started_inside_start_area);
    let got: Vec<(&str, f64)> = a
        .penalties
        .iter()
        .map(|p| (p.what.as_str(), p.seconds))
        .collect();
    assert_eq!(got, [("start outside the start area", 25.0)]);
    assert_eq!(a.total_time, a.run_time + 25.0);
    assert_eq!(o.report.total_time, a.total_time);

    let o = play(&scenario_file(dir.path(), 1, 600.0, rules, None), &[log]);
    let a = &o.report.attempts[0];
    assert!(a.started_inside_start_area);
    assert!(a.penalties.is_empty());
    assert_eq!(a.total_time, a.run_time);
}

/// The best attempt is chosen on the total time, penalties included: attempt 0 takes IW1's
/// part on the magnet, backs out and drops it in the aisle (~12 s, a part outside every slot),
/// attempt 1 only turns on the spot for 30 s. Both score 0 with no part in the outgoing
/// warehouse; with a 40 s penalty per part outside the slots attempt 1 counts, without it
/// attempt 0.
#[test]
fn penalties_decide_the_best_attempt_through_the_total_time() {
    let dir = common::tmp();
    let grab_and_drop = [
        still(60),
        straight(0.1, true, 800),
        straight(-0.1, true, 300),
        still(20),
    ]
    .concat();
    let spin = [still(60), creep(3000)].concat();
    let logs = [grab_and_drop, spin];
    let with = scenario_file(
        dir.path(),
        1,
        600.0,
        "penalties: (part_outside_slots: 40.0)",
        None,
    );
    let o = play(&with, &logs);
    let a: &[AttemptReport] = &o.report.attempts;
    assert_eq!(a.len(), 2);
    assert_eq!((a[0].score, a[1].score), (0, 0));
    let got: Vec<(&str, f64)> = a[0]
        .penalties
        .iter()
        .map(|p| (p.what.as_str(), p.seconds))
        .collect();
    assert_eq!(got.len(), 1, "{got:?} {:#?}", a[0].parts);
    assert!(
        got[0].0.ends_with("outside every slot") && got[0].1 == 40.0,
        "{got:?}"
    );
    assert!(
        a[0].run_time < a[1].run_time,
        "{} {}",
        a[0].run_time,
        a[1].run_time
    );
    assert_eq!(a[0].total_time, a[0].run_time + 40.0);
    assert_eq!(
        o.report.best_attempt, 1,
        "{} + 40 s against {}",
        a[0].run_time, a[1].run_time
    );
    assert_eq!(o.report.total_time, a[1].total_time);

    let without = scenario_file(dir.path(), 1, 599.0, "", None);
    let o = play(&without, &logs);
    assert!(o.report.attempts[0].penalties.is_empty());
    assert_eq!(o.report.best_attempt, 0, "no penalty: the shorter attempt");
}

// ---- the factory server's answers ----

/// Every answer of the factory protocol against the layout the test made: the letters in the
/// rules' slot order (warehouses 1–4 from the left; machines 1 input upper, 2 output upper, 3
/// input lower, 4 output lower), `STOP` to everything before the go, `CTL`'s whole seconds left
/// counting down from the clock's start, `T0` once the time has passed.
#[test]
fn the_factory_answers_every_request_with_the_slots_in_the_rules_order() {
    use PartKind::{Blue, Green, Red};
    use rafsim::competition::factory::{Request, answer};
    let rules = Rules {
        processing_delay: 1.0,
        start_delay: 1.0,
        time_limit: 300.0,
        ..Rules::default()
    };
    let (mut r, mut p, mut t) = referee_with(&[Blue, Green, Green, Red], rules, true);
    let ask = |r: &Referee, t: u64, q: Request| answer(r, t, q);
    let all = [
        Request::Iwp,
        Request::Owp,
        Request::Map,
        Request::Mbp,
        Request::Ping,
        Request::Ctl,
    ];
    settle(&mut r, &mut p, &mut t, 99);
    for q in all {
        assert_eq!(ask(&r, t, q), ("STOP".into(), false), "{q:?} at tick {t}");
    }
    settle(&mut r, &mut p, &mut t, 1); // tick 100: the go
    let text = |r: &Referee, t: u64, q: Request| ask(r, t, q).0;
    assert_eq!(ask(&r, t, Request::Iwp), ("BGGR".into(), true));
    assert_eq!(text(&r, t, Request::Owp), "XXXX");
    assert_eq!(text(&r, t, Request::Map), "XXXX");
    assert_eq!(text(&r, t, Request::Mbp), "XXXX");
    assert_eq!(text(&r, t, Request::Ping), "PONG");
    assert_eq!(
        text(&r, t, Request::Ctl),
        "T300",
        "no clock yet: the whole limit"
    );
    r.answered(t);
    assert_eq!(
        r.clock_start,
        Some(100),
        "the first real answer starts the clock"
    );
    settle(&mut r, &mut p, &mut t, 1);
    assert_eq!(text(&r, t, Request::Ctl), "T299", "299.99 s left");
    // The Red into machine A's lower input, the first Blue into OW2, a Green into machine B's
    // upper input.
    put(&mut p, &r, 3, "MA3");
    put(&mut p, &r, 0, "OW2");
    put(&mut p, &r, 1, "MB1");
    settle(&mut r, &mut p, &mut t, 20);
    assert_eq!(text(&r, t, Request::Iwp), "XXGX");
    assert_eq!(text(&r, t, Request::Owp), "XBXX");
    assert_eq!(text(&r, t, Request::Map), "XXRX");
    assert_eq!(text(&r, t, Request::Mbp), "GXXX");
    settle(&mut r, &mut p, &mut t, 150); // past the 1 s delay
    assert_eq!(
        text(&r, t, Request::Map),
        "XXXG",
        "machine A made it Green, in MA4"
    );
    assert_eq!(
        text(&r, t, Request::Mbp),
        "XBXX",
        "machine B made it Blue, in MB2"
    );
    assert_eq!(t, 271);
    assert_eq!(
        text(&r, t, Request::Ctl),
        "T298",
        "1.71 s run: 298.29 s left"
    );
    let end = 100 + 300 * 100;
    assert_eq!(text(&r, end - 1, Request::Ctl), "T0", "0.01 s left");
    assert_eq!(text(&r, end + 500, Request::Ctl), "T0");
}

/// The run's clock: from the first real answer of the factory server; when nobody asks, from
/// the go at the first tick the robot moves after it; a robot that moved only before the go
/// and then waited starts it at the first answer; a replay's recorded start is kept whatever
/// happens. Events carry their time on that clock.
#[test]
fn the_clock_starts_at_the_first_answer_or_the_first_move_after_the_go() {
    let rules = |start_delay: f64| Rules {
        start_delay,
        ..Rules::default()
    };
    let level = common::official();
    let mix = [PartKind::Blue];
    let mut p = world(&level, &mix);
    // Moved before the go (tick 100), waited, asked at 150: the clock starts at 150.
    let mut r = Referee::new(&level.level, rules(1.0), &mix, 100, true, None);
    for t in 1..=149 {
        r.update(t, &mut p, t < 20);
    }
    assert!(r.false_start);
    assert_eq!(
        r.clock_start, None,
        "nobody asked, nothing moved after the go"
    );
    r.answered(150);
    assert_eq!(r.clock_start, Some(150));
    r.answered(170);
    assert_eq!(r.clock_start, Some(150), "the first answer only");
    r.update(160, &mut p, true);
    assert_eq!(
        r.clock_start,
        Some(150),
        "moving later does not move the start"
    );
    // Never asked, moving first at 130: the clock runs from the go.
    let mut r = Referee::new(&level.level, rules(1.0), &mix, 100, true, None);
    for t in 1..=129 {
        r.update(t, &mut p, false);
    }
    assert_eq!(r.clock_start, None);
    r.update(130, &mut p, true);
    assert_eq!(r.clock_start, Some(100));
    assert_eq!(r.run_time(350), 2.5);
    assert_eq!(r.seconds_left(350), 597.5);
    // A replay's recorded start (tick 180) holds, whoever asks when: the robot still, the
    // clock starts at that tick, not before; moving earlier, it is that tick still.
    let mut r = Referee::new(&level.level, rules(1.0), &mix, 100, true, Some(180));
    r.answered(120);
    for t in 1..=179 {
        r.update(t, &mut p, false);
    }
    assert_eq!(r.clock_start, None, "not before the recorded tick");
    r.update(180, &mut p, false);
    assert_eq!(r.clock_start, Some(180));
    let mut moving = Referee::new(&level.level, rules(1.0), &mix, 100, true, Some(180));
    moving.answered(120);
    for t in 1..=130 {
        moving.update(t, &mut p, t > 110);
    }
    assert_eq!(moving.clock_start, Some(180));
    // An event's time is on that clock: placed at tick t, (t - 180) / 100 s.
    let ow1 = slot("OW1");
    p.place_part(0, ow1.0, ow1.1, ow1.2, PartKind::Blue);
    let mut t = 180;
    for _ in 0..30 {
        p.step();
        t += 1;
        r.update(t, &mut p, false);
    }
    let e = &r.events[0];
    assert_eq!(e.time, (e.tick as f64 - 180.0) / 100.0);
    assert!(e.time > 0.0);
}

/// What the robot's own program sees through the in-process desk: the protocol's answers
/// (`STOP` before the go), `None` for what the server would not answer, and whether a real
/// answer was given (which starts the clock). The referee lists the level's 16 slots.
#[test]
fn the_desk_answers_the_robots_program_as_the_server_would() {
    use rafsim::competition::factory::FactoryDesk;
    use rafsim::control::Factory;
    let rules = Rules {
        start_delay: 1.0,
        ..Rules::default()
    };
    let (mut r, mut p, mut t) = referee_with(&[PartKind::Red, PartKind::Blue], rules, true);
    settle(&mut r, &mut p, &mut t, 100);
    let names: Vec<&str> = r.slots().iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names.len(), 16);
    assert_eq!((names[0], names[8], names[15]), ("IW1", "MA1", "MB4"));
    let early = FactoryDesk::new(&r, 99);
    assert_eq!(early.ask("IWP").as_deref(), Some("STOP"));
    assert!(!early.answered(), "STOP is not a real answer");
    let desk = FactoryDesk::new(&r, 100);
    assert_eq!(desk.ask("nope"), None);
    assert_eq!(desk.ask("IWP\n").as_deref(), Some("RBXX"));
    assert!(desk.answered());
    assert_eq!(desk.ask("PING").as_deref(), Some("PONG"));
}
