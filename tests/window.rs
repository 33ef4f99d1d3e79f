//! The game window, started for real: under a virtual X display (Xvfb) with Mesa's software
//! Vulkan (lavapipe), as CI runs it (`.ci/run` installs both). Where `xvfb-run` is missing the
//! windowed tests say so and pass, except under CI (`CI` set), where they fail.
#![cfg(all(feature = "gui", not(feature = "opencv")))]

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn have_xvfb() -> bool {
    let found = std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|p| p.join("xvfb-run").is_file()));
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install xvfb and mesa-vulkan-drivers for the window tests"
        );
        eprintln!("xvfb-run not found: the window test is skipped (apt-get install xvfb)");
    }
    found
}

/// One `xvfb-run` at a time: `-a` picks the first free display number by looking at the lock
/// files, so two started together can pick the same one, and the second's program then fails to
/// open it (`XOpenDisplayFailed`: seen once in CI, this file's tests run in parallel).
static XVFB: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `PROGRAM ARGS` in a fresh virtual display of 1280 × 800, on Mesa's lavapipe where it is.
fn in_xvfb(program: &str, args: &[&str]) -> Output {
    // A test that failed while holding the lock leaves it poisoned; the display is free again.
    let _one = XVFB
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    // A display xvfb-run did not bring up (`XOpenDisplayFailed` before any of ours ran: seen
    // again in CI on 2026-12-24 with the lock held, the server not yet accepting; xdotool says
    // it as `Can't open display`, seen in CI on 2026-12-25) is tried again, twice at most;
    // anything else is the test's to judge.
    let mut tries = 0;
    loop {
        let mut cmd = Command::new("xvfb-run");
        cmd.args(["-a", "-s", "-screen 0 1280x800x24", program])
            .args(args)
            .current_dir(common::root());
        let lvp = Path::new("/usr/share/vulkan/icd.d/lvp_icd.x86_64.json");
        if lvp.exists() {
            cmd.env("VK_ICD_FILENAMES", lvp);
        }
        // A window that hangs fails the test with the command instead of holding CI.
        let out = common::output_within(&mut cmd, std::time::Duration::from_secs(300));
        tries += 1;
        let stderr = String::from_utf8_lossy(&out.stderr);
        let no_display =
            stderr.contains("XOpenDisplayFailed") || stderr.contains("Can't open display");
        if !no_display || tries == 3 {
            return out;
        }
        eprintln!("xvfb-run's display did not open: trying again");
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}

/// `rafsim ARGS` in a fresh virtual display.
fn windowed(args: &[&str]) -> Output {
    in_xvfb(common::bin(), args)
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Mean and standard deviation of the grey level in a rect, and its share of magenta pixels
/// (what a missing tonemapping table renders).
fn region(
    img: &image::RgbImage,
    x: std::ops::Range<u32>,
    y: std::ops::Range<u32>,
) -> (f64, f64, f64) {
    let mut n = 0.0;
    let (mut sum, mut sq, mut magenta) = (0.0, 0.0, 0.0);
    for yy in y {
        for xx in x.clone() {
            let p = img.get_pixel(xx, yy).0;
            let g = (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0;
            sum += g;
            sq += g * g;
            if p[0] > 200 && p[2] > 200 && p[1] < 60 {
                magenta += 1.0;
            }
            n += 1.0;
        }
    }
    let mean = sum / n;
    (mean, (sq / n - mean * mean).max(0.0).sqrt(), magenta / n)
}

#[test]
fn the_window_draws_the_field_and_the_camera_panel_with_its_detections() {
    if !have_xvfb() {
        return;
    }
    let dir = common::tmp();
    let shot = dir.path().join("shot.png");
    let report = dir.path().join("report.json");
    let out = windowed(&[
        "play",
        "--scenario",
        "levels/scenarios/round1_analytic.ron",
        "--autopilot",
        "--exit-after-ticks",
        "300",
        "--screenshot",
        shot.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    ok(&out);
    let img = image::open(&shot).expect("a PNG").to_rgb8();
    assert_eq!(img.dimensions(), (1280, 720));
    // The 3D view between the side panels: a lit field, not blank, not magenta.
    let (mean, sd, magenta) = region(&img, 320..820, 80..520);
    assert!(sd > 12.0, "3D view looks blank: mean {mean:.0}, sd {sd:.1}");
    assert!(magenta < 0.01, "3D view is {:.0}% magenta", 100.0 * magenta);
    // The camera panel (top of the right panel): the CPU frame, with green detection outlines.
    let (_, sd, _) = region(&img, 860..1260, 40..330);
    assert!(sd > 12.0, "camera panel looks blank (sd {sd:.1})");
    let green = (860..1270)
        .flat_map(|x| (30..360).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let p = img.get_pixel(x, y).0;
            p[1] > 190 && p[0] < 100 && p[2] < 110
        })
        .count();
    assert!(
        green > 30,
        "no detection outlines in the camera panel ({green} px)"
    );
    // The report was taken where the script stopped: 300 ticks, the attempt still running.
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["attempts"][0]["ticks"], 300);
    assert_eq!(r["attempts"][0]["end"], "none");
    assert!(r["attempts"][0]["robot_final"]["x"].is_number());
}

#[test]
fn a_scenario_played_in_the_window_gives_the_headless_report_byte_for_byte() {
    if !have_xvfb() {
        return;
    }
    let dir = common::tmp();
    let windowed_report = dir.path().join("window.json");
    let headless_report = dir.path().join("headless.json");
    let scenario = "levels/scenarios/round1_truth.ron";
    let out = windowed(&[
        "play",
        "--scenario",
        scenario,
        "--autopilot",
        "--speed",
        "8",
        "--exit-after-ticks",
        "1000000",
        "--report",
        windowed_report.to_str().unwrap(),
    ]);
    ok(&out);
    ok(&common::run(&[
        "match",
        scenario,
        "--report",
        headless_report.to_str().unwrap(),
    ]));
    let a = std::fs::read_to_string(&windowed_report).unwrap();
    let b = std::fs::read_to_string(&headless_report).unwrap();
    assert!(a.contains("\"MatchComplete\""), "{a}");
    assert_eq!(a, b, "the window's match differs from the headless one");
}

#[test]
fn without_a_display_the_window_says_so_in_one_line_and_names_the_alternatives() {
    let mut cmd = Command::new(common::bin());
    cmd.args(["play", "--exit-after-ticks", "10"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .current_dir(common::root());
    let out = common::output_within(&mut cmd, std::time::Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("xvfb-run") && err.contains("rafsim match"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // A display that does not answer is refused the same way.
    let mut cmd = Command::new(common::bin());
    cmd.args(["play"])
        .env("DISPLAY", ":987")
        .current_dir(common::root());
    let out = common::output_within(&mut cmd, std::time::Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no X server"));
}

#[test]
fn bad_play_arguments_exit_2_before_any_window() {
    for (args, says) in [
        (
            &["play", "--speed", "3"][..],
            "--speed 3: one of 0.25, 0.5, 1, 2, 4, 8",
        ),
        (
            &["play", "--screenshot", "x.png"][..],
            "--screenshot and --report are written at the scripted exit: add --exit-after-ticks",
        ),
        (
            &[
                "play",
                "--scenario",
                "levels/scenarios/nope.ron",
                "--exit-after-ticks",
                "1",
            ][..],
            "levels/scenarios/nope.ron: No such file",
        ),
    ] {
        let mut cmd = Command::new(common::bin());
        cmd.args(args)
            .env("DISPLAY", ":987")
            .current_dir(common::root());
        let out = common::output_within(&mut cmd, std::time::Duration::from_secs(60));
        // The arguments are checked before the display is, and the one line says what is wrong.
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(!err.contains("X server"), "{args:?}: {err}");
    }
}

#[test]
fn keys_typed_into_the_window_drive_the_robot() {
    if !have_xvfb() {
        return;
    }
    let found = Command::new("xdotool").arg("version").output().is_ok();
    if !found {
        assert!(std::env::var_os("CI").is_none(), "CI must install xdotool");
        eprintln!("xdotool not found: the keyboard test is skipped (apt-get install xdotool)");
        return;
    }
    let dir = common::tmp();
    let report = dir.path().join("report.json");
    // Free play on the official field; W held down from when the window is mapped (typed by
    // XTEST, as a keyboard would) until the run has done its ticks.
    let script = format!(
        "{bin} play --exit-after-ticks 400 --speed 2 --width 800 --height 500 --report {report} & \
         pid=$!; \
         if ! timeout 60 xdotool search --sync --onlyvisible --name rafsim windowfocus mousemove 400 250; \
         then echo 'the window did not appear within 60 s' >&2; kill $pid; exit 3; fi; \
         xdotool keydown w; wait $pid; status=$?; xdotool keyup w; exit $status",
        bin = common::bin(),
        report = report.display()
    );
    ok(&in_xvfb("sh", &["-c", &script]));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let f = &r["attempts"][0]["robot_final"];
    let (x, y) = (f["x"].as_f64().unwrap(), f["y"].as_f64().unwrap());
    let start = common::official().level.start_pose;
    let moved = ((x - start.x).powi(2) + (y - start.y).powi(2)).sqrt();
    assert!(
        moved > 0.1,
        "W held for the run moved the robot {moved:.3} m (from {:.3}, {:.3} to {x:.3}, {y:.3})",
        start.x,
        start.y
    );
}

/// A team's program drives in the window as it does headless (`--bridge`): the square's first
/// 400 ticks, the program named in the report and every period exchanged.
#[test]
fn a_program_drives_the_window_over_the_bridge() {
    if !have_xvfb() {
        return;
    }
    if !common::python3("the window's bridge test is") {
        return;
    }
    let dir = common::tmp();
    let report = dir.path().join("bridge.json");
    let out = windowed(&[
        "play",
        "--scenario",
        "examples/bridge/round1.ron",
        "--exit-after-ticks",
        "400",
        "--report",
        common::p(&report),
        "--bridge",
        "stdio",
        "--",
        "python3",
        "examples/bridge/python/square.py",
    ]);
    ok(&out);
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let a = &r["attempts"][0];
    assert_eq!(a["ticks"], 400);
    assert_eq!(a["program"]["name"], "square");
    assert_eq!(a["program"]["periods"], 100, "{}", a["program"]);
    assert!(a["program"]["failure"].is_null());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("square: t=3.00 s encoders"),
        "the program's stderr passes through"
    );
}

/// The window keeps drawing while it waits for a program over TCP (it connects only once the
/// window is up, and two seconds later), and the HUD's wait ends at the program's hello: the
/// program then drives the square's first 400 ticks as over stdio.
#[test]
fn the_window_draws_while_it_waits_for_a_program_to_connect() {
    if !have_xvfb() {
        return;
    }
    if !common::python3("the window's TCP bridge test is") {
        return;
    }
    let dir = common::tmp();
    let report = dir.path().join("tcp.json");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    // The example speaks over its stdin and stdout: here both are the socket.
    let script = format!(
        "{bin} play --scenario examples/bridge/round1.ron --exit-after-ticks 400 --frame-stats \
         --width 800 --height 500 --report {report} --bridge tcp:127.0.0.1:{port} & pid=$!; \
         if ! timeout 60 xdotool search --sync --onlyvisible --name rafsim >/dev/null; \
         then echo 'the window did not appear within 60 s' >&2; kill $pid; exit 3; fi; \
         sleep 2; \
         python3 -c 'import socket, subprocess, sys; \
s = socket.create_connection((\"127.0.0.1\", {port})); \
sys.exit(subprocess.run([\"python3\", \"examples/bridge/python/square.py\"], \
stdin=s.fileno(), stdout=s.fileno()).returncode)'; \
         wait $pid",
        bin = common::bin(),
        report = report.display()
    );
    let out = in_xvfb("sh", &["-c", &script]);
    ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let waiting: u64 = stdout
        .lines()
        .flat_map(|l| l.split("; "))
        .find_map(|s| s.strip_suffix(" frames drawn while the run waited for its driver"))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no frames drawn while it waited:\n{stdout}"));
    assert!(waiting >= 5, "{waiting} frames while it waited:\n{stdout}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let a = &r["attempts"][0];
    assert_eq!(a["ticks"], 400);
    assert_eq!(a["program"]["name"], "square");
    assert_eq!(a["program"]["link"], format!("tcp:127.0.0.1:{port}"));
    assert_eq!(a["program"]["periods"], 100, "{}", a["program"]);
}
