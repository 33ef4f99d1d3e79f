//! The robot bridge for real: `rafsim match --bridge` driving the robot from another process
//! (the Python hello world over stdio, a Rust client over TCP), what its report and record say,
//! the replay without the program, and every fault a program can commit ending the run with
//! exit 1 and a report that says why, never a hang.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::OutputWithin;
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(300);

fn python() -> bool {
    common::python3("the bridge's Python tests are")
}

/// A Python with NumPy and OpenCV's aruco module (Debian's python3-opencv is for
/// /usr/bin/python3, which need not be the first python3 in PATH); CI installs it.
fn python_with_opencv() -> Option<&'static str> {
    let works = |p: &str| {
        Command::new(p)
            .args(["-c", "import numpy, cv2; cv2.aruco.detectMarkers"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let found = ["python3", "/usr/bin/python3"]
        .into_iter()
        .find(|p| works(p));
    if found.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install python3-opencv"
        );
        eprintln!(
            "no python3 with OpenCV's aruco: the round-1 example is skipped (apt-get install python3-opencv)"
        );
    }
    found
}

/// `rafsim match examples/bridge/round1.ron --report R ARGS…`: the output and the report.
fn bridged(dir: &Path, args: &[&str]) -> (std::process::Output, Option<Value>) {
    bridged_on(dir, Path::new("examples/bridge/round1.ron"), args)
}

/// `rafsim match SCENARIO --report R ARGS…`: the output and the report (none if not written).
fn bridged_on(dir: &Path, scenario: &Path, args: &[&str]) -> (std::process::Output, Option<Value>) {
    let report = dir.join("report.json");
    let _ = std::fs::remove_file(&report);
    let out = Command::new(common::bin())
        .current_dir(common::root())
        .arg("match")
        .arg(scenario)
        .arg("--report")
        .arg(&report)
        .args(args)
        .output_within(LIMIT);
    let json = std::fs::read_to_string(&report)
        .ok()
        .map(|t| serde_json::from_str(&t).unwrap());
    (out, json)
}

/// Where the robot starts in examples/bridge/round1.ron.
fn start_pose() -> rafsim::math::Pose2 {
    let prep = rafsim::competition::scenario::load(
        &common::root().join("examples/bridge/round1.ron"),
        &Default::default(),
    )
    .unwrap();
    rafsim::competition::attempt_setup(&prep, &[], 0, 1.0, None).start_pose()
}

/// How far (m) an attempt's robot ended from its start.
fn distance_from_start(attempt: &Value) -> f64 {
    let (end, s) = (&attempt["robot_final"], start_pose());
    ((end["x"].as_f64().unwrap() - s.x).powi(2) + (end["y"].as_f64().unwrap() - s.y).powi(2)).sqrt()
}

/// A free TCP port on 127.0.0.1 (free when asked: rafsim binds it next).
fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Connects to rafsim's bridge on `port`, trying for 10 s while it starts.
fn connect(port: u16) -> std::net::TcpStream {
    (0..500)
        .find_map(|_| {
            std::thread::sleep(Duration::from_millis(20));
            std::net::TcpStream::connect(("127.0.0.1", port)).ok()
        })
        .expect("rafsim listens")
}

/// [`bridged`] with `python3 -c CODE` at the wheel, `before` the bridge's arguments.
fn python_bridged(
    dir: &Path,
    before: &[&str],
    code: &str,
) -> (std::process::Output, Option<Value>) {
    let mut args = before.to_vec();
    args.extend(["--bridge", "stdio", "--", "python3", "-c", code]);
    bridged(dir, &args)
}

fn program(report: &Value) -> &Value {
    &report["attempts"][0]["program"]
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The report without what varies from run to run (the round trips' wall time).
fn steady(mut report: Value) -> Value {
    for a in report["attempts"].as_array_mut().unwrap() {
        if let Some(p) = a.get_mut("program").and_then(Value::as_object_mut) {
            p.remove("round_trip_ms_mean");
            p.remove("round_trip_ms_max");
        }
    }
    report
}

/// The control period is the scenario's (`control_period`), and `--control-period` overrides
/// it; a period out of range in the file is said with the file and the field (exit 2).
#[test]
fn the_control_period_is_the_scenarios_unless_the_flag_says_otherwise() {
    if !python() {
        return;
    }
    let dir = common::tmp();
    let text = std::fs::read_to_string(common::root().join("examples/bridge/round1.ron"))
        .unwrap()
        .replace(
            "\"../../levels/robotatfactory4.ron\"",
            &format!("{:?}", common::root().join("levels/robotatfactory4.ron")),
        );
    assert!(text.contains("control_period: Some(0.04),"), "{text}");
    let scenario = |name: &str, period: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text.replace("control_period: Some(0.04),", period)).unwrap();
        path
    };
    let slow = scenario("slow.ron", "control_period: Some(0.1),");
    let run = |path: &Path, extra: &[&str]| {
        let square = [
            "--bridge",
            "stdio",
            "--",
            "python3",
            "examples/bridge/python/square.py",
        ];
        let args: Vec<&str> = ["--time-limit", "2"]
            .iter()
            .chain(extra)
            .chain(&square)
            .copied()
            .collect();
        bridged_on(dir.path(), path, &args)
    };
    for (extra, ticks_a_period, period) in [
        (&[][..], 10, 0.1),
        (&["--control-period", "0.04"][..], 4, 0.04),
    ] {
        let (out, json) = run(&slow, extra);
        assert!(out.status.success(), "{}", stderr(&out));
        let json = json.unwrap();
        let p = program(&json);
        assert_eq!(p["control_period"].as_f64(), Some(period), "{p}");
        let ticks = json["attempts"][0]["ticks"].as_u64().unwrap();
        assert_eq!(
            p["periods"].as_u64().unwrap(),
            ticks.div_ceil(ticks_a_period),
            "{p}"
        );
    }
    let bad = scenario("bad.ron", "control_period: Some(0.0),");
    let (out, _) = run(&bad, &[]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("bad.ron") && err.contains("control_period must be seconds in (0, 1], got 0"),
        "{err}"
    );
}

#[test]
fn a_python_program_drives_a_square_and_the_replay_needs_no_program() {
    if !python() {
        return;
    }
    let dir = common::tmp();
    let record = dir.path().join("square.record.json");
    let args = [
        "--record",
        common::p(&record),
        "--bridge",
        "stdio",
        "--",
        "python3",
        "examples/bridge/python/square.py",
    ];
    let (out, report) = bridged(dir.path(), &args);
    assert!(out.status.success(), "{}", stderr(&out));
    let report = report.unwrap();
    let a = &report["attempts"][0];
    assert_eq!(a["end"], "ControllerDone", "the program said done");
    let p = program(&report);
    assert_eq!(
        (p["name"].as_str(), p["version"].as_str()),
        (Some("square"), Some("1.0"))
    );
    assert_eq!(p["link"], "stdio: python3 examples/bridge/python/square.py");
    assert_eq!(p["clamped"], 0);
    assert!(p["failure"].is_null());
    // A period is 4 ticks: every one exchanged, to the end.
    let periods = p["periods"].as_u64().unwrap();
    assert_eq!(periods, a["ticks"].as_u64().unwrap().div_ceil(4), "{p}");
    assert!(periods > 100, "the square takes seconds: {periods} periods");
    // Its stderr passes through; it saw the encoders count.
    let err = stderr(&out);
    assert!(err.contains("square: t=0.00 s encoders 0 0"), "{err}");
    assert!(err.contains("square: t=5.00 s encoders"), "{err}");
    // The wheels turned as it asked (0.3 m of each wheel on the first side), and the robot
    // moved. (It does not come back to its start: a square on the encoders alone meets the
    // robot's wheel slip in the turns, as a real robot's does.)
    let at5 = err
        .lines()
        .find_map(|l| l.strip_prefix("square: t=5.00 s encoders "))
        .unwrap();
    let counts: Vec<i64> = at5.split(' ').map(|c| c.parse().unwrap()).collect();
    assert!(counts[0] + counts[1] > 800, "{at5}");
    let moved = distance_from_start(a);
    assert!(moved > 0.05, "the robot moved from its start: {moved} m");
    assert!(out.stdout.starts_with(b"Round 1, your program"));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("square 1.0 over stdio"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );

    // The same program, the same report (lock-step), but for the wall time of its answers.
    let (_, again) = bridged(dir.path(), &args[2..]);
    assert_eq!(steady(again.unwrap()), steady(report.clone()));

    // The record replays the run without the program: the same final state.
    let replayed = dir.path().join("replay.json");
    let out = Command::new(common::bin())
        .current_dir(common::root())
        .args([
            "replay",
            common::p(&record),
            "--report",
            common::p(&replayed),
        ])
        .output_within(LIMIT);
    assert!(out.status.success(), "{}", stderr(&out));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&replayed).unwrap()).unwrap();
    for key in ["final_state_hash", "ticks", "robot_final"] {
        assert_eq!(r["attempts"][0][key], a[key], "{key}");
    }
    assert!(r["attempts"][0].get("program").is_none());
}

/// With `--speed` the simulation keeps to the clock instead of waiting: each period the last
/// command that has come holds, and the report says so.
#[test]
fn with_speed_the_bridge_runs_in_real_time() {
    if !python() {
        return;
    }
    let dir = common::tmp();
    let started = std::time::Instant::now();
    let (out, report) = bridged(
        dir.path(),
        &[
            "--speed",
            "8",
            "--bridge",
            "stdio",
            "--",
            "python3",
            "examples/bridge/python/square.py",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let report = report.unwrap();
    let a = &report["attempts"][0];
    let p = &a["program"];
    assert_eq!(p["real_time"], true);
    assert_eq!(a["end"], "ControllerDone", "{p}");
    // Every period but the ones waiting for an answer got one.
    let periods = a["ticks"].as_u64().unwrap().div_ceil(4);
    let (answered, late) = (p["periods"].as_u64().unwrap(), p["late"].as_u64().unwrap());
    assert!(
        answered + late <= periods && answered > periods / 2,
        "{p} of {periods}"
    );
    // 8x real time: the square's ~17 s in about 2 s, not flat out.
    let simulated = a["ticks"].as_f64().unwrap() / 100.0;
    assert!(
        started.elapsed().as_secs_f64() > simulated / 8.0 * 0.8,
        "paced: {simulated} s simulated in {:?}",
        started.elapsed()
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("in real time"));
}

/// The example team program plays round 1: its own OpenCV detection on the frames it is sent,
/// localized against the hello's map, the factory server asked in-band, a part carried from
/// the incoming warehouse to the outgoing one: it scores.
#[test]
fn the_python_round1_example_scores_a_part_with_its_own_opencv_detection() {
    let Some(python) = python_with_opencv() else {
        return;
    };
    let dir = common::tmp();
    let (out, report) = bridged(
        dir.path(),
        &[
            "--bridge",
            "stdio",
            "--",
            python,
            "examples/bridge/python/round1.py",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let report = report.unwrap();
    assert!(report["score"].as_u64().unwrap() >= 1, "{}", stderr(&out));
    let a = &report["attempts"][0];
    assert_eq!(a["end"], "ControllerDone");
    assert_eq!(a["program"]["name"], "round1 example");
    let err = stderr(&out);
    assert!(
        err.contains("the factory server says the incoming warehouse is BBBB"),
        "{err}"
    );
    assert!(err.contains("holding the part from IW1"), "{err}");
}

/// A program that connects over TCP (here a Rust client on a thread): it is told the robot,
/// the camera and the map, subscribes to the markers, and gets the detector's markers.
#[test]
fn a_program_connects_over_tcp_and_reads_the_detectors_markers() {
    let port = free_tcp_port();
    let client = std::thread::spawn(move || {
        let stream = connect(port);
        let mut out = stream.try_clone().unwrap();
        let mut lines = BufReader::new(stream).lines();
        let hello: Value = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
        writeln!(
            out,
            r#"{{"type":"hello","name":"tcp client","version":"0","subscribe":["markers"]}}"#
        )
        .unwrap();
        let (mut markers_seen, mut senses, mut factory) = (0, 0, Vec::new());
        for line in lines {
            let sense: Value = serde_json::from_str(&line.unwrap()).unwrap();
            senses += 1;
            if let Some(d) = sense["markers"]["detections"].as_array() {
                markers_seen += d.len();
            }
            if let Some(answer) = sense["factory"].as_str() {
                factory.push((senses, answer.to_string()));
            }
            // Ahead for 50 periods, then stop and say done; the incoming warehouse asked of
            // the factory server until it answers (`STOP` before the referee's go).
            let (done, v) = if senses >= 50 {
                (true, 0.0)
            } else {
                (false, 0.05)
            };
            let answered = factory.iter().any(|(_, a): &(u32, String)| a != "STOP");
            let ask = if answered { "" } else { r#","factory":"IWP""# };
            writeln!(
                out,
                r#"{{"type":"command","left":{v},"right":{v},"done":{done}{ask}}}"#
            )
            .unwrap();
        }
        (hello, markers_seen, senses, factory)
    });
    let dir = common::tmp();
    let (out, report) = bridged(dir.path(), &["--bridge", &format!("tcp:127.0.0.1:{port}")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (hello, markers_seen, senses, factory) = client.join().unwrap();
    // Each answer comes in the next sense: `STOP` until the go, then round 1's four Blue.
    let (last, stops) = factory.split_last().expect("the factory server answered");
    assert_eq!(last.1, "BBBB", "{factory:?}");
    assert!(stops.iter().all(|(_, a)| a == "STOP"), "{factory:?}");
    assert_eq!(
        factory[0].0, 2,
        "the first request is answered in the second sense"
    );
    assert_eq!(hello["protocol"], "rafsim-bridge");
    assert_eq!(hello["version"], 1);
    assert_eq!(hello["control_period"], 0.04);
    assert_eq!(hello["tick_hz"], 100);
    assert_eq!(hello["camera"]["rate_hz"], 30);
    assert_eq!(hello["camera"]["width"], 640);
    assert_eq!(hello["dictionary"], "DICT_5X5_100");
    assert!(hello["robot"]["encoder_counts_per_turn"].as_u64().unwrap() > 0);
    let map = hello["markers"].as_array().unwrap();
    assert!(
        map.len() > 30,
        "the official field's markers: {}",
        map.len()
    );
    assert!(
        markers_seen > 50,
        "the detector's markers reached the program: {markers_seen}"
    );
    let report = report.unwrap();
    assert_eq!(report["attempts"][0]["end"], "ControllerDone");
    assert_eq!(program(&report)["name"], "tcp client");
    assert_eq!(senses, 50, "after `done` nothing more is sent");
    assert!(stderr(&out).contains(&format!(
        "waiting 60 s for a program to connect to tcp:127.0.0.1:{port}"
    )));
}

/// Each way a program can fail ends the run at once, exit 1, the report written and saying
/// why; none hangs.
#[test]
fn a_program_that_fails_ends_the_run_and_the_report_says_why() {
    if !python() {
        return;
    }
    let hello = r#"import sys, json, time
def send(m): sys.stdout.write(m + "\n"); sys.stdout.flush()
sys.stdin.readline()
send('{"type":"hello","name":"faulty"}')
"#;
    let cases: [(&str, String, &str); 8] = [
        ("exits at once", "pass".into(), "closed the link"),
        (
            "exits after its hello",
            format!("{hello}sys.exit(3)"),
            "exited: exit status: 3",
        ),
        (
            "sends garbage",
            format!("{hello}sys.stdin.readline(); send('garbage')"),
            "line 2 from the program: not JSON",
        ),
        (
            "sends a line over 64 KiB",
            format!("{hello}sys.stdin.readline(); send('x' * 70000)"),
            "over 65536 bytes",
        ),
        (
            "stops answering",
            format!("{hello}sys.stdin.readline(); time.sleep(60)"),
            "no answer to the sense of tick 0 within 0.5 s",
        ),
        (
            "answers each sense twice",
            format!(
                "{hello}c = '{{\"type\":\"command\",\"left\":0,\"right\":0}}'\n\
                 for line in sys.stdin:\n    send(c); send(c)"
            ),
            "(one command answers each sense)",
        ),
        (
            "stops reading the frames it subscribed to",
            r#"import os, sys, time
sys.stdin.buffer.readline()
sys.stdout.write('{"type":"hello","subscribe":["frames"]}\n'); sys.stdout.flush()
while True:
    os.read(0, 100)
    sys.stdout.write('{"type":"command","left":0,"right":0}\n'); sys.stdout.flush()
    time.sleep(0.05)
"#
            .into(),
            "the program stopped reading",
        ),
        (
            "misspells a field",
            format!(
                "{hello}sys.stdin.readline(); send('{{\"type\":\"command\",\"lefft\":1,\"right\":1}}')"
            ),
            "`command` has no field \"lefft\"",
        ),
    ];
    let dir = common::tmp();
    for (what, code, says) in cases {
        let started = std::time::Instant::now();
        let (out, report) = bridged(
            dir.path(),
            &[
                "--bridge",
                "stdio",
                "--bridge-timeout",
                "0.5",
                "--",
                "python3",
                "-c",
                &code,
            ],
        );
        assert_eq!(out.status.code(), Some(1), "{what}: {}", stderr(&out));
        assert!(stderr(&out).contains(says), "{what}: {}", stderr(&out));
        let report = report.unwrap_or_else(|| panic!("{what}: no report"));
        assert_eq!(report["attempts"][0]["end"], "ControllerFailed", "{what}");
        let failure = program(&report)["failure"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        assert!(failure.contains(says), "{what}: {failure}");
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "{what}: took {:?}",
            started.elapsed()
        );
    }
}

/// Speeds that are not numbers stop their wheel, speeds beyond the motors' are clamped, each
/// counted; the run goes on.
#[test]
fn absurd_wheel_speeds_are_clamped_and_counted() {
    if !python() {
        return;
    }
    let code = r#"import sys, json
sys.stdin.readline()
print(json.dumps({"type": "hello", "name": "absurd"}), flush=True)
for line in sys.stdin:
    print(json.dumps({"type": "command", "left": float("nan"), "right": 1e9}), flush=True)
"#;
    let dir = common::tmp();
    let (out, report) = python_bridged(dir.path(), &["--time-limit", "2"], code);
    let report = report.unwrap_or_else(|| panic!("no report: {}", stderr(&out)));
    let a = &report["attempts"][0];
    let p = &a["program"];
    assert!(p["failure"].is_null(), "{p}");
    assert_eq!(
        p["clamped"].as_u64(),
        Some(2 * p["periods"].as_u64().unwrap())
    );
    // The left wheel stood (its speed was no number) and the right ran at the motors' top
    // speed (clamped): the robot pivoted about its left wheel, never farther from its start
    // than the wheel base; both at full speed would have taken it metres away.
    let moved = distance_from_start(a);
    assert!(moved < 0.2, "pivoted in place: {moved} m from the start");
}

#[test]
fn bad_bridge_arguments_are_refused_with_exit_2() {
    for (args, says) in [
        (vec!["--bridge", "stdio"], "after `--`"),
        (vec!["--bridge", "serial"], "tcp:HOST:PORT"),
        (vec!["--bridge", "tcp:nowhere"], "not an address"),
        (
            vec!["--bridge", "stdio", "--control-period", "0", "--", "true"],
            "--control-period",
        ),
        (vec!["--", "python3", "x.py"], "goes with --bridge stdio"),
    ] {
        let dir = common::tmp();
        let (out, report) = bridged(dir.path(), &args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(says), "{args:?}: {}", stderr(&out));
        assert!(report.is_none());
    }
}

/// A program may exit once it has said `done`: the wheels stop, nothing more is sent, and the
/// run ends as the program's own (ControllerDone, exit 0), not as a failure.
#[test]
fn a_program_that_says_done_may_exit() {
    if !python() {
        return;
    }
    let code = r#"import sys, json
sys.stdin.readline()
print(json.dumps({"type": "hello", "name": "brief"}), flush=True)
sys.stdin.readline()
print(json.dumps({"type": "command", "left": 0.2, "right": 0.2, "done": True}), flush=True)
"#;
    let dir = common::tmp();
    let (out, report) = python_bridged(dir.path(), &[], code);
    assert!(out.status.success(), "{}", stderr(&out));
    let report = report.unwrap();
    assert_eq!(report["attempts"][0]["end"], "ControllerDone");
    assert_eq!(program(&report)["periods"], 1);
    assert!(program(&report)["failure"].is_null());
}

/// A TCP program that hangs up ends the run (exit 1), said as such.
#[test]
fn a_tcp_program_that_hangs_up_ends_the_run() {
    let port = free_tcp_port();
    let client = std::thread::spawn(move || {
        let stream = connect(port);
        let mut lines = BufReader::new(stream).lines();
        lines.next().unwrap().unwrap()
    });
    let dir = common::tmp();
    let (out, report) = bridged(dir.path(), &["--bridge", &format!("tcp:127.0.0.1:{port}")]);
    let hello = client.join().unwrap();
    assert!(hello.contains("\"rafsim-bridge\""));
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let failure = program(&report.unwrap())["failure"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(failure.contains("closed the link"), "{failure}");
}

/// In real time a program slower than the period does not slow the simulation: its periods
/// pass with the last command (counted late), and the run keeps to the clock.
#[test]
fn in_real_time_a_slow_program_is_late_not_waited_for() {
    if !python() {
        return;
    }
    // 25 ms an answer, at 4x real time a period is 10 ms.
    let code = r#"import sys, json, time
sys.stdin.readline()
print(json.dumps({"type": "hello", "name": "slow"}), flush=True)
for line in sys.stdin:
    time.sleep(0.025)
    print(json.dumps({"type": "command", "left": 0.1, "right": 0.1}), flush=True)
"#;
    let dir = common::tmp();
    let started = std::time::Instant::now();
    let (out, report) = python_bridged(dir.path(), &["--time-limit", "3", "--speed", "4"], code);
    let wall = started.elapsed().as_secs_f64();
    let report = report.unwrap_or_else(|| panic!("no report: {}", stderr(&out)));
    let a = &report["attempts"][0];
    let p = &a["program"];
    assert!(p["failure"].is_null(), "{p}");
    let late = p["late"].as_u64().unwrap();
    let answered = p["periods"].as_u64().unwrap();
    assert!(late > answered, "most periods pass waiting: {p}");
    let simulated = a["ticks"].as_f64().unwrap() / 100.0;
    assert!(
        wall < simulated / 4.0 + 2.0,
        "the simulation kept to the clock: {simulated} s simulated in {wall} s"
    );
}

/// The factory server over UDP, as at the competition (`--factory-udp`), beside the bridge: the
/// program sends its request in one period and reads the answer in a later one (the server
/// answers between ticks, never while rafsim waits for the program's command).
#[test]
fn the_program_asks_the_factory_server_over_udp() {
    if !python() {
        return;
    }
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
        .to_string();
    let code = r#"import json, socket, sys
port = int(sys.argv[1])
udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
udp.setblocking(False)
sys.stdin.readline()
print(json.dumps({"type": "hello", "name": "udp"}), flush=True)
answer = None
for line in sys.stdin:
    try:
        answer = udp.recvfrom(64)[0].decode()
    except BlockingIOError:
        pass
    done = answer not in (None, "STOP")
    if done:
        print(f"udp: {answer}", file=sys.stderr, flush=True)
    else:
        udp.sendto(b"IWP", ("127.0.0.1", port))
    print(json.dumps({"type": "command", "left": 0, "right": 0, "done": done}), flush=True)
"#;
    let dir = common::tmp();
    let addr = format!("127.0.0.1:{port}");
    let (out, report) = bridged(
        dir.path(),
        &[
            "--factory-udp",
            &addr,
            "--bridge",
            "stdio",
            "--",
            "python3",
            "-c",
            code,
            &port,
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("udp: BBBB"), "{}", stderr(&out));
    assert_eq!(report.unwrap()["attempts"][0]["end"], "ControllerDone");
}

/// PWM duties drive through the motor model: half duty for 1 s is half the top speed (1 m/s)
/// for about that long, less the ramps.
#[test]
fn pwm_duties_drive_the_wheels_through_the_motor_model() {
    if !python() {
        return;
    }
    let code = r#"import sys, json
hello = json.loads(sys.stdin.readline())
assert "PWM duty" in hello["robot"]["motor_model"], hello["robot"]
print(json.dumps({"type": "hello", "name": "pwm"}), flush=True)
for line in sys.stdin:
    t = json.loads(line)["time"]
    duty = 0.5 if t < 1.0 else 0.0
    print(json.dumps({"type": "command", "pwm_left": duty, "pwm_right": duty,
                      "done": t >= 1.0}), flush=True)
"#;
    let dir = common::tmp();
    let (out, report) = python_bridged(dir.path(), &[], code);
    assert!(out.status.success(), "{}", stderr(&out));
    let a = &report.unwrap()["attempts"][0];
    let (end, s) = (&a["robot_final"], start_pose());
    let ahead = end["y"].as_f64().unwrap() - s.y;
    assert!(
        (0.35..0.6).contains(&ahead),
        "0.5 m/s for 1 s: {ahead} m ahead"
    );
    assert_eq!(a["program"]["clamped"], 0);
}

/// A program on `port` that says hello `delay` after rafsim's, then drives an arc for 60
/// periods and says done; the senses it had.
fn arc_client(port: u16, delay: Duration) -> std::thread::JoinHandle<u32> {
    std::thread::spawn(move || {
        let stream = connect(port);
        let mut out = stream.try_clone().unwrap();
        let mut lines = BufReader::new(stream).lines();
        let _hello = lines.next().unwrap().unwrap();
        std::thread::sleep(delay);
        writeln!(out, r#"{{"type":"hello","name":"arc","version":"1"}}"#).unwrap();
        let mut senses = 0;
        for line in lines {
            let Ok(_) = line else { break };
            senses += 1;
            let done = senses >= 60;
            if writeln!(
                out,
                r#"{{"type":"command","left":0.10,"right":0.14,"done":{done}}}"#
            )
            .is_err()
            {
                break;
            }
        }
        senses
    })
}

/// The window never blocks on a program: with the window's `DriverWait` each update returns at
/// once while the program has not connected, then while its hello has not come, no tick runs
/// (the clock stays at 0) and the wait says for what; once the program has said hello the run
/// goes on, and it is the run a headless app (which waits inside its first tick) gives the same
/// program: the same commands, tick for tick, and the same final pose.
#[test]
fn in_the_window_the_run_holds_without_blocking_until_the_program_says_hello() {
    use rafsim::bridge::{BridgeOptions, BridgeSetup, LinkSpec};
    use rafsim::control::{CommandLog, ControllerSetup};
    use rafsim::sim::{Clock, RunSetup, RunStatus};
    let setup = |port: u16| RunSetup {
        controller: ControllerSetup::Custom(std::sync::Arc::new(BridgeSetup::new(
            BridgeOptions::new(LinkSpec::Tcp(([127, 0, 0, 1], port).into())),
        ))),
        max_ticks: Some(600),
        ..RunSetup::new(common::official_arc())
    };
    let finish = |app: &mut bevy::prelude::App| {
        while app.world().resource::<RunStatus>().ended.is_none() {
            app.update();
        }
        let w = app.world();
        (
            w.resource::<CommandLog>().commands.clone(),
            format!(
                "{:?}",
                w.resource::<rafsim::physics::Physics>().robot_pose()
            ),
        )
    };

    // Headless: the first tick waits for the program.
    let port = free_tcp_port();
    let client = arc_client(port, Duration::from_millis(100));
    let mut app = rafsim::headless_app(setup(port));
    let headless = finish(&mut app);
    drop(app); // the link closes: the program's loop ends
    assert_eq!(client.join().unwrap(), 60);

    // The window's way: the run holds between updates that never block.
    let port = free_tcp_port();
    let mut app = rafsim::headless_app_with(setup(port), |app| {
        app.init_resource::<rafsim::DriverWait>();
    });
    let waited = |app: &bevy::prelude::App| {
        let w = app.world();
        assert_eq!(w.resource::<Clock>().tick, 0, "no tick runs while it waits");
        w.resource::<rafsim::DriverWait>().0.clone()
    };
    for _ in 0..10 {
        let started = std::time::Instant::now();
        app.update();
        assert!(
            started.elapsed() < Duration::from_millis(500),
            "an update blocked"
        );
        let what = waited(&app).expect("it waits for the program");
        assert!(
            what.starts_with(&format!("a program to connect to tcp:127.0.0.1:{port} (")),
            "{what}"
        );
    }
    let client = arc_client(port, Duration::from_millis(400));
    let mut hello_awaited = false;
    while let Some(what) = {
        let started = std::time::Instant::now();
        app.update();
        assert!(
            started.elapsed() < Duration::from_millis(500),
            "an update blocked"
        );
        let w = app.world();
        if w.resource::<Clock>().tick == 0 {
            waited(&app)
        } else {
            None
        }
    } {
        hello_awaited |= what == format!("the hello of the program on tcp:127.0.0.1:{port}");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(hello_awaited, "the wait said it awaited the hello");
    let windowed = finish(&mut app);
    drop(app);
    assert_eq!(client.join().unwrap(), 60);
    assert!(headless.0.len() > 240, "{} ticks", headless.0.len());
    assert!(windowed == headless, "the same run either way");
}

/// A program started through a wrapper (`sh -c 'python3 …; …'`) that ignores the end of its
/// input is killed with the wrapper when the run ends: nothing of it outlives rafsim.
#[test]
fn what_a_wrapper_started_ends_with_the_run() {
    if !python() {
        return;
    }
    let dir = common::tmp();
    let pid_file = dir.path().join("pid");
    let code = format!(
        r#"import sys, json, os, time
open({pid:?}, "w").write(str(os.getpid()))
sys.stdin.readline()
print(json.dumps({{"type": "hello", "name": "stubborn"}}), flush=True)
sys.stdin.readline()
print(json.dumps({{"type": "command", "left": 0, "right": 0, "done": True}}), flush=True)
time.sleep(100)
"#,
        pid = common::p(&pid_file)
    );
    let script = dir.path().join("stubborn.py");
    std::fs::write(&script, code).unwrap();
    let wrapper = format!("python3 {}; echo wrapper done >&2", common::p(&script));
    let started = std::time::Instant::now();
    let (out, report) = bridged(
        dir.path(),
        &["--bridge", "stdio", "--", "sh", "-c", &wrapper],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "rafsim waited for the program's sleep"
    );
    assert_eq!(report.unwrap()["attempts"][0]["end"], "ControllerDone");
    let pid: u32 = std::fs::read_to_string(&pid_file).unwrap().parse().unwrap();
    // Gone, or a zombie its new parent has not reaped yet.
    let alive = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit(')')
                .next()
                .is_some_and(|t| !t.trim_start().starts_with('Z'))
        })
    };
    for _ in 0..100 {
        if !alive() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("the wrapper's program {pid} outlived the run");
}
