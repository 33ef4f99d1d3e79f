//! The level format: the official field is exactly the spec's, and bad files give located errors.

mod common;

use std::path::Path;

use rafsim::level::{LevelError, load_str};

#[test]
fn official_field_has_the_spec_markers_solids_and_slots() {
    let l = common::official();
    let lv = &l.level;
    let mut floor: Vec<u32> = lv.floor_markers.iter().map(|m| m.id).collect();
    floor.sort();
    let expected: Vec<u32> = (0..=26).chain(30..=35).collect();
    assert_eq!(floor, expected);
    let wall: Vec<u32> = lv.wall_markers.iter().map(|m| m.id).collect();
    assert_eq!(wall, (50..=65).collect::<Vec<_>>());
    assert!(lv.floor_markers.iter().all(|m| m.size == 0.06));
    assert!(
        lv.wall_markers
            .iter()
            .all(|m| m.size == 0.04 && m.centre.2 == 0.1)
    );
    // Spot checks against the rules' tables (mm).
    let f = |id| lv.floor_markers.iter().find(|m| m.id == id).unwrap().centre;
    assert_eq!(f(13), (0.0, 0.0));
    assert_eq!(f(23), (0.245, -0.355));
    assert_eq!(f(34), (-0.695, 0.15));
    let w = |id| lv.wall_markers.iter().find(|m| m.id == id).unwrap();
    assert_eq!(w(54).centre.1, 0.15, "discrepancy 1: 54/55 at Y = 150");
    assert_eq!(w(62).centre.0, 0.245, "discrepancy 2: 62 at x = 245");
    assert_eq!(w(50).rot_deg, (90.0, 0.0, 0.0));
    assert_eq!(lv.slots.len(), 16);
    assert_eq!(lv.parts.len(), 4);
    assert_eq!(lv.dictionary, "DICT_5X5_100");
    assert_eq!(l.camera.fx, 227.0);
    assert_eq!(l.robot.track, 0.135);
}

/// The rules' Table 3.1 (floor markers, 60 mm, flat, in-plane rotation 0), transcribed here
/// from RobotAtFactory 4.0 rules v1.4 (`../shared/field-spec.md` §2.1), not read from the level:
/// (id, x mm, y mm).
const TABLE_3_1: [(u32, f64, f64); 33] = [
    (0, -695.0, 355.0),
    (1, -545.0, 355.0),
    (2, -395.0, 355.0),
    (3, -245.0, 355.0),
    (4, 0.0, 355.0),
    (5, 695.0, 355.0),
    (6, 0.0, 150.0),
    (7, 227.0, 150.0),
    (8, 468.0, 150.0),
    (9, 695.0, 150.0),
    (10, -695.0, 0.0),
    (11, -468.0, 0.0),
    (12, -227.0, 0.0),
    (13, 0.0, 0.0),
    (14, 227.0, 0.0),
    (15, 468.0, 0.0),
    (16, 695.0, 0.0),
    (17, -695.0, -150.0),
    (18, -468.0, -150.0),
    (19, -227.0, -150.0),
    (20, 0.0, -150.0),
    (21, -695.0, -355.0),
    (22, 0.0, -355.0),
    (23, 245.0, -355.0),
    (24, 395.0, -355.0),
    (25, 545.0, -355.0),
    (26, 695.0, -355.0),
    (30, 227.0, 355.0),
    (31, 468.0, 355.0),
    (32, -468.0, -355.0),
    (33, -227.0, -355.0),
    (34, -695.0, 150.0),
    (35, 695.0, -150.0),
];

/// The rules' Table 3.2 (wall markers, 40 mm): (id, x, y, z mm, RotX, RotY, RotZ deg), with two
/// decisions: 54/55 at Y = 150 (field-spec §8: v1.1/v1.2's 355 is a typo), and their X on the
/// machine-B wall faces, 337.5/357.5, as 58/59 (the level's header: the table rounds to 338/358).
const TABLE_3_2: [(u32, f64, f64, f64, f64, f64, f64); 16] = [
    (50, -695.0, 565.0, 100.0, 90.0, 0.0, 0.0),
    (51, -545.0, 565.0, 100.0, 90.0, 0.0, 0.0),
    (52, -395.0, 565.0, 100.0, 90.0, 0.0, 0.0),
    (53, -245.0, 565.0, 100.0, 90.0, 0.0, 0.0),
    (54, 337.5, 150.0, 100.0, 0.0, -90.0, -90.0),
    (55, 357.5, 150.0, 100.0, 0.0, 90.0, 90.0),
    (56, -357.5, 0.0, 100.0, 0.0, -90.0, -90.0),
    (57, -337.5, 0.0, 100.0, 0.0, 90.0, 90.0),
    (58, 337.5, 0.0, 100.0, 0.0, -90.0, -90.0),
    (59, 357.5, 0.0, 100.0, 0.0, 90.0, 90.0),
    (60, -357.5, -150.0, 100.0, 0.0, -90.0, -90.0),
    (61, -337.5, -150.0, 100.0, 0.0, 90.0, 90.0),
    (62, 245.0, -565.0, 100.0, -90.0, 0.0, 180.0),
    (63, 395.0, -565.0, 100.0, -90.0, 0.0, 180.0),
    (64, 545.0, -565.0, 100.0, -90.0, 0.0, 180.0),
    (65, 695.0, -565.0, 100.0, -90.0, 0.0, 180.0),
];

/// Where `level`'s markers differ from the rules' tables (ids missing or extra, centre, size,
/// rotation), one line each.
fn differences_from_the_rules(level: &rafsim::level::Level) -> Vec<String> {
    let mm = |m: f64| m * 1000.0;
    let near = |a: f64, b: f64| (a - b).abs() < 1e-6;
    let mut out = Vec::new();
    let mut floor: Vec<u32> = level.floor_markers.iter().map(|m| m.id).collect();
    floor.sort();
    if floor != TABLE_3_1.map(|t| t.0).to_vec() {
        out.push(format!("floor marker ids {floor:?}"));
    }
    for (id, x, y) in TABLE_3_1 {
        let Some(m) = level.floor_markers.iter().find(|m| m.id == id) else {
            continue;
        };
        let (mx, my) = (mm(m.centre.0), mm(m.centre.1));
        if !(near(mx, x) && near(my, y) && near(mm(m.size), 60.0) && m.rot_deg == 0.0) {
            out.push(format!(
                "floor marker {id}: ({mx}, {my}) mm, {} mm, {}°; the rules: ({x}, {y}), 60 mm, 0°",
                mm(m.size),
                m.rot_deg
            ));
        }
    }
    let mut wall: Vec<u32> = level.wall_markers.iter().map(|m| m.id).collect();
    wall.sort();
    if wall != TABLE_3_2.map(|t| t.0).to_vec() {
        out.push(format!("wall marker ids {wall:?}"));
    }
    for (id, x, y, z, rx, ry, rz) in TABLE_3_2 {
        let Some(m) = level.wall_markers.iter().find(|m| m.id == id) else {
            continue;
        };
        let c = (mm(m.centre.0), mm(m.centre.1), mm(m.centre.2));
        let ok = near(c.0, x)
            && near(c.1, y)
            && near(c.2, z)
            && m.rot_deg == (rx, ry, rz)
            && near(mm(m.size), 40.0);
        if !ok {
            out.push(format!(
                "wall marker {id}: {c:?} mm, {:?}°, {} mm; the rules: ({x}, {y}, {z}), ({rx}, {ry}, {rz}), 40 mm",
                m.rot_deg,
                mm(m.size)
            ));
        }
    }
    out
}

/// Issue 28: every marker of the official level against the rules' tables, transcribed above
/// (the level is both the world rendered and the map the localizers use, so a typo in it would
/// agree with itself everywhere else); and the check catches one marker moved by 5 mm.
#[test]
fn every_marker_is_where_the_rules_tables_put_it() {
    let l = common::official();
    assert_eq!(differences_from_the_rules(&l.level), Vec::<String>::new());
    let text = common::official_text();
    let moved = text.replace(
        "(id: 7, centre: (0.227, 0.15)",
        "(id: 7, centre: (0.232, 0.15)",
    );
    assert_ne!(moved, text);
    let m = load_str(&moved, Path::new("moved.ron")).expect("still a valid level");
    let found = differences_from_the_rules(&m.level);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].starts_with("floor marker 7: (232"), "{found:?}");
    // A wall marker slid 5 mm along its wall (turning one into its wall is the loader's error).
    let slid = text.replace(
        "(id: 63, centre: (0.395, -0.565, 0.1)",
        "(id: 63, centre: (0.4, -0.565, 0.1)",
    );
    assert_ne!(slid, text);
    let found = differences_from_the_rules(&load_str(&slid, Path::new("s.ron")).unwrap().level);
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(found[0].starts_with("wall marker 63"), "{found:?}");
}

#[test]
fn wall_markers_face_the_aisles() {
    let l = common::official();
    for m in &l.level.wall_markers {
        let (rx, ry, rz) = m.rot_deg;
        let r = rafsim::math::rotation_fixed_zyx(rx.to_radians(), ry.to_radians(), rz.to_radians());
        assert!(
            (r.y_axis.z - 1.0).abs() < 1e-12,
            "marker {} is upright",
            m.id
        );
        let n = r.z_axis;
        let expected = match m.id {
            50..=53 => glam::DVec3::NEG_Y,
            62..=65 => glam::DVec3::Y,
            54 | 56 | 58 | 60 => glam::DVec3::NEG_X,
            _ => glam::DVec3::X,
        };
        assert!(
            (n - expected).length() < 1e-12,
            "marker {} normal {n}",
            m.id
        );
    }
}

fn err_of(text: &str) -> LevelError {
    load_str(text, Path::new("bad.ron")).expect_err("the level must be refused")
}

/// The 1-based (line, column) of the `nth` occurrence of `needle` in `text`.
fn position(text: &str, needle: &str, nth: usize) -> (usize, usize) {
    let at = text
        .match_indices(needle)
        .nth(nth)
        .expect("needle present")
        .0;
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = at - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

fn assert_one(e: &LevelError, line: usize, col: usize, contains: &str) {
    assert!(
        e.problems
            .iter()
            .any(|p| p.line == line && p.col == col && p.message.contains(contains)),
        "expected {line}:{col} `{contains}` in:\n{e}"
    );
    assert!(e.to_string().starts_with("bad.ron:"), "{e}");
}

#[test]
fn duplicate_id_is_located_at_the_second_use() {
    let text = common::official_text()
        .replace("(id: 13, centre: (0.0, 0.0)", "(id: 12, centre: (0.0, 0.0)");
    let e = err_of(&text);
    let (line, col) = position(&text, "(id: 12,", 1);
    assert_one(&e, line, col, "marker id 12 is used twice");
}

#[test]
fn id_outside_the_dictionary_is_located() {
    let text = common::official_text().replace("(id: 35,", "(id: 120,");
    let e = err_of(&text);
    let (line, col) = position(&text, "(id: 120,", 0);
    assert_one(&e, line, col, "outside DICT_5X5_100");
}

#[test]
fn marker_off_the_floor_is_located() {
    let text = common::official_text().replace(
        "(id: 5, centre: (0.695, 0.355)",
        "(id: 5, centre: (0.83, 0.355)",
    );
    let e = err_of(&text);
    let (line, col) = position(&text, "(id: 5,", 0);
    assert_one(&e, line, col, "off the");
}

#[test]
fn marker_inside_a_solid_is_located() {
    // Floor marker under machine B's wall, and a wall marker buried in the incoming wall.
    let text = common::official_text()
        .replace(
            "(id: 15, centre: (0.468, 0.0)",
            "(id: 15, centre: (0.347, 0.0)",
        )
        .replace(
            "(id: 51, centre: (-0.545, 0.565, 0.1)",
            "(id: 51, centre: (-0.545, 0.575, 0.1)",
        );
    let e = err_of(&text);
    let (line, col) = position(&text, "(id: 15,", 0);
    assert_one(&e, line, col, "lies under solid `machine B wall`");
    let (line, col) = position(&text, "(id: 51,", 0);
    assert_one(&e, line, col, "inside solid `incoming warehouse wall`");
}

/// Issue #13: a solid copied over another (or into it) is a located error, not physics that
/// pushes boxes apart.
#[test]
fn overlapping_solids_are_located_at_the_second() {
    let wall = "(name: \"incoming warehouse wall\", kind: Wall, min: (-0.78, 0.565, 0.0), max: (-0.16, 0.585, 0.13)),";
    let text = common::official_text();
    assert!(text.contains(wall));
    let copy = wall
        .replace("wall\"", "wall copy\"")
        .replace("-0.16,", "-0.30,");
    let text = text.replace(wall, &format!("{wall}\n        {copy}"));
    let e = err_of(&text);
    let (line, col) = position(&text, "(name: \"incoming warehouse wall copy\"", 0);
    assert_one(
        &e,
        line,
        col,
        "solid `incoming warehouse wall copy` overlaps solid `incoming warehouse wall` (480 x 20 x 130 mm)",
    );
    assert_eq!(e.problems.len(), 1, "{e}");
    // Touching is fine: the same wall moved to sit on the first one's top face.
    let above = wall
        .replace("wall\"", "wall top\"")
        .replace("0.0), max", "0.13), max")
        .replace("0.13)),", "0.2)),");
    let text = common::official_text().replace(wall, &format!("{wall}\n        {above}"));
    assert!(load_str(&text, Path::new("ok.ron")).is_ok());
}

#[test]
fn malformed_number_is_located() {
    let text = common::official_text().replace(
        "(id: 7, centre: (0.227, 0.15)",
        "(id: 7, centre: (0.2.27, 0.15)",
    );
    let e = err_of(&text);
    let (line, _) = position(&text, "0.2.27", 0);
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].line, line, "{e}");
}

#[test]
fn unknown_field_is_located() {
    let text = common::official_text().replace("(id: 9, centre:", "(id: 9, colour: 3, centre:");
    let e = err_of(&text);
    let (line, col) = position(&text, "colour", 0);
    assert_eq!(e.problems.len(), 1);
    let p = &e.problems[0];
    assert_eq!(p.line, line, "{e}");
    assert!(p.col >= col.saturating_sub(1) && p.col <= col + 7, "{e}");
    assert!(p.message.contains("colour"), "{e}");
}

#[test]
fn unknown_presets_and_dictionaries_are_named() {
    let text = common::official_text()
        .replace("camera: Preset(\"simtwo\")", "camera: Preset(\"gopro\")")
        .replace(
            "dictionary: \"DICT_5X5_100\"",
            "dictionary: \"DICT_4X4_50\"",
        );
    let e = err_of(&text);
    let (line, col) = position(&text, "camera: Preset", 0);
    assert_one(&e, line, col, "unknown camera preset `gopro`");
    let (line, col) = position(&text, "dictionary:", 0);
    assert_one(&e, line, col, "unknown dictionary `DICT_4X4_50`");
}

#[test]
fn cli_level_check_exits_2_with_the_location() {
    let dir = common::tmp();
    let bad = dir.path().join("bad.ron");
    let text = common::official_text()
        .replace("(id: 13, centre: (0.0, 0.0)", "(id: 12, centre: (0.0, 0.0)");
    std::fs::write(&bad, &text).unwrap();
    let out = common::run(&["level", "check", common::p(&bad)]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let (line, col) = position(&text, "(id: 12,", 1);
    assert!(
        stderr.contains(&format!("bad.ron:{line}:{col}: marker id 12 is used twice")),
        "{stderr}"
    );

    let ok = common::run(&["level", "check", "levels/robotatfactory4.ron"]);
    assert_eq!(ok.status.code(), Some(0));
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(stdout.contains("33 floor + 16 wall = 49"), "{stdout}");

    let missing = common::run(&["level", "check", "levels/nope.ron"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("levels/nope.ron"));
}

#[test]
fn a_route_start_that_is_not_finite_is_refused() {
    let dir = common::tmp();
    let path = dir.path().join("r.ron");
    std::fs::write(
        &path,
        "Route(start: Some((x: 0.0, y: 0.0, theta_deg: inf)), steps: [Wait(secs: 1.0)])",
    )
    .unwrap();
    let e = rafsim::robot::route::Route::load(&path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("r.ron:") && e.contains("start"), "{e}");
}

#[test]
fn camera_file_errors_are_located_as_file_line_column_and_a_mount_must_be_finite() {
    let dir = common::tmp();
    let path = dir.path().join("cam.ron");
    std::fs::write(&path, "(\n  width: 640,\n  height: 480,\n  fx: oops,\n)").unwrap();
    let e = rafsim::camera::config_io::load(&path)
        .unwrap_err()
        .to_string();
    let want = format!("{}:4:", path.display());
    assert!(e.starts_with(&want), "{e}");
    rafsim::camera::config_io::save(&rafsim::camera::CameraConfig::simtwo(), &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let bad = text.replacen("height: 0.", "height: inf, //", 1);
    assert_ne!(bad, text, "the mount height is in the file");
    std::fs::write(&path, bad).unwrap();
    let e = rafsim::camera::config_io::load(&path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("finite"), "{e}");
    // OpenCV YAML: value errors are located at their key too.
    let yaml = dir.path().join("cam.yaml");
    rafsim::camera::config_io::save(&rafsim::camera::CameraConfig::simtwo(), &yaml).unwrap();
    let text = std::fs::read_to_string(&yaml).unwrap();
    let line_of = |key: &str| text.lines().position(|l| l.starts_with(key)).unwrap() + 1;
    for (from, to, key, want) in [
        (
            "mount_height: ",
            "mount_height: high #",
            "mount_height",
            "must be a number",
        ),
        (
            "image_width: 640",
            "image_width: 0",
            "image_width",
            "resolution",
        ),
        (
            "mount_yaw_deg:",
            "mount_yawn: 1\nmount_yaw_deg:",
            "mount_yaw",
            "unknown key",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        std::fs::write(&yaml, text.replacen(from, &to.replace("\\n", "\n"), 1)).unwrap();
        let e = rafsim::camera::config_io::load(&yaml)
            .unwrap_err()
            .to_string();
        let want_at = format!("{}:{}:1: ", yaml.display(), line_of(key));
        assert!(e.starts_with(&want_at) && e.contains(want), "{to}: {e}");
    }
}

#[test]
fn a_route_value_error_points_at_its_step() {
    let dir = common::tmp();
    let path = dir.path().join("r.ron");
    std::fs::write(
        &path,
        "Route(\n  steps: [\n    Wait(secs: 1.0),\n    Wait(secs: -2.0),\n  ],\n  max_speed: 0.3,\n)",
    )
    .unwrap();
    let e = rafsim::robot::route::Route::load(&path)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("r.ron:4:5: step 2: secs must not be negative"),
        "{e}"
    );
    std::fs::write(&path, "Route(\n  steps: [],\n  max_speed: -1.0,\n)").unwrap();
    let e = rafsim::robot::route::Route::load(&path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("r.ron:3:3: max_speed"), "{e}");
}

#[test]
fn work_is_bounded_a_huge_floor_or_too_many_solids_is_refused() {
    let text = common::official_text().replace("size: (1.682, 1.189)", "size: (500.0, 1.189)");
    let e = err_of(&text);
    let (line, _) = position(&text, "floor: (", 0);
    assert_eq!(e.problems[0].line, line, "{e}");
    assert!(e.to_string().contains("at most 20 m a side"), "{e}");
    let solid = "        (name: \"extra\", kind: Obstacle, min: (0.5, 0.5, 0.0), max: (0.51, 0.51, 0.01)),\n";
    let text = common::official_text().replace(
        "    solids: [\n",
        &format!("    solids: [\n{}", solid.repeat(2001)),
    );
    let e = err_of(&text);
    assert!(
        e.to_string().contains("solids: at most 2000, got 2027"),
        "{e}"
    );
}
