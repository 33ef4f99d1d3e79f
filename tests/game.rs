//! The competition: the magnet, the factory server on a real socket, the
//! autopilot playing whole rounds, scenarios, reports, records and replays. About 6 minutes on 2
//! cores; runs in the default test run only (the match uses the Rust detector, so nothing here
//! changes under `--features opencv`).
#![cfg(not(feature = "opencv"))]

mod common;

use common::OutputWithin;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use rafsim::competition::GameSetup;
use rafsim::competition::referee::Referee;
use rafsim::competition::scenario::{self, Overrides};
use rafsim::competition::{self, Outcome};
use rafsim::control::Teleop;
use rafsim::level::{PartKind, PartSpawn};
use rafsim::math::Pose2;
use rafsim::robot::DriveCommand;
use rafsim::sim::{RunSetup, Sim};

fn scenario_path(name: &str) -> PathBuf {
    common::root().join("levels/scenarios").join(name)
}

fn play_with(path: &Path, overrides: &Overrides, record: Option<&competition::Record>) -> Outcome {
    common::play_match(path, overrides, record)
}

fn play(name: &str, overrides: Overrides) -> Outcome {
    play_with(&scenario_path(name), &overrides, None)
}

fn assert_max_score(o: &Outcome, what: &str) {
    let r = &o.report;
    assert_eq!(
        (r.score, r.parts_in_outgoing),
        (r.max_score, 4),
        "{what}: {:#?}",
        r.attempts[r.best_attempt].events
    );
    assert!(
        r.total_time < r.scenario.time_limit,
        "{what}: {}",
        r.total_time
    );
}

// ---- the autopilot plays whole rounds ----

#[test]
fn every_round_reaches_its_maximum_under_ground_truth_for_several_seeds() {
    for round in 1..=3u8 {
        for seed in 1..=6 {
            let o = play(
                &format!("round{round}_truth.ron"),
                Overrides {
                    seed: Some(seed),
                    ..Overrides::default()
                },
            );
            assert_max_score(&o, &format!("round {round} seed {seed}"));
            assert_eq!(o.report.max_score, [4, 6, 8][round as usize - 1]);
        }
    }
}

#[test]
fn every_round_reaches_its_maximum_under_the_analytic_ekf_for_other_seeds() {
    // The shipped scenarios (seed 1) run in `every_shipped_scenario_passes`.
    for round in 1..=3u8 {
        for seed in [2, 3] {
            let o = play(
                &format!("round{round}_analytic.ron"),
                Overrides {
                    seed: Some(seed),
                    ..Overrides::default()
                },
            );
            assert_max_score(&o, &format!("round {round} seed {seed}"));
            let ekf = &o.report.attempts[0].localizers;
            let ekf = ekf
                .iter()
                .find(|l| l.name.name() == "analytic-ekf")
                .unwrap();
            assert!(ekf.mean_position_error_m < 0.02, "{ekf:?}");
        }
    }
}

#[test]
fn every_shipped_scenario_passes() {
    let dir = common::root().join("levels/scenarios");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".ron"))
        .collect();
    names.sort();
    assert!(names.len() >= 9, "{names:?}");
    let mut hashes = String::new();
    for name in names {
        let o = play(&name, Overrides::default());
        let failed: Vec<_> = o.report.expectations.iter().filter(|e| !e.held).collect();
        assert!(o.report.passed, "{name}: {failed:?}");
        assert!(!o.report.expectations.is_empty(), "{name} expects nothing");
        for (k, a) in o.report.attempts.iter().enumerate() {
            hashes += &format!("{name} attempt {k} {}\n", a.final_state_hash);
        }
    }
    // Golden hashes: each attempt's final state, as this build plays it. A change that is
    // meant to alter results regenerates the file (docs/reliability.md says how); any other
    // difference, on any machine, fails here.
    let golden = common::root().join("tests/golden/scenarios.txt");
    let header = "# The final_state_hash of every attempt of every shipped scenario.\n\
                  # Regenerate (only when a change is meant to alter results):\n\
                  # RAFSIM_BLESS=1 cargo test --release --test game every_shipped_scenario\n";
    if std::env::var_os("RAFSIM_BLESS").is_some() {
        std::fs::write(&golden, format!("{header}{hashes}")).unwrap();
    }
    let want = std::fs::read_to_string(&golden).unwrap();
    let want: String = want
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        hashes,
        want,
        "the shipped scenarios' final states differ from {}",
        golden.display()
    );
}

/// Issue 26 (target 1) and 28: with the camera, the detector and every localizer on (round 3,
/// the analytic EKF driving; the render's rows run on rayon's threads), the report is the same
/// bytes with one thread, with two, and with two pinned to one core, each run as a process.
#[test]
fn a_camera_match_with_every_localizer_gives_the_same_report_on_any_thread_count() {
    let dir = common::tmp();
    let text = std::fs::read_to_string(scenario_path("round3_analytic.ron")).unwrap();
    let level = common::root().join("levels/robotatfactory4.ron");
    let text = text
        .replace(
            r#"compare: ["truth", "odometry"],"#,
            r#"compare: ["truth", "odometry", "ml2", "ml2-ekf"],"#,
        )
        .replace(
            r#"level: "../robotatfactory4.ron","#,
            &format!("level: {:?},", level.display().to_string()),
        );
    assert!(text.contains("ml2-ekf") && text.contains(&level.display().to_string()));
    let scenario = dir.path().join("every_localizer.ron");
    std::fs::write(&scenario, text).unwrap();
    let mut reports = Vec::new();
    // Pinned with util-linux's taskset where there is one (not on macOS, say).
    let taskset = std::process::Command::new("taskset")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success()); // util-linux answers at once; no time-out needed
    if !taskset {
        eprintln!("no taskset here: the pinned run is left out");
    }
    let runs = [("1", false), ("2", false), ("2", true)];
    for (threads, pinned) in runs.into_iter().filter(|r| taskset || !r.1) {
        let report = dir.path().join(format!("r{threads}{pinned}.json"));
        let args = [
            "match",
            &scenario.display().to_string(),
            "--report",
            &report.display().to_string(),
        ];
        let mut cmd = if pinned {
            let mut c = std::process::Command::new("taskset");
            c.args(["-c", "0", common::bin()]);
            c
        } else {
            std::process::Command::new(common::bin())
        };
        cmd.args(args)
            .env("RAYON_NUM_THREADS", threads)
            .current_dir(common::root());
        let o = common::output_within(&mut cmd, common::RUN_LIMIT);
        assert!(
            o.status.success(),
            "{threads} threads, pinned {pinned}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        reports.push(std::fs::read_to_string(report).unwrap());
    }
    for l in ["truth", "odometry", "analytic-ekf", "ml2", "ml2-ekf"] {
        assert!(
            reports[0].contains(&format!("\"{l}\"")),
            "{l}: {}",
            reports[0]
        );
    }
    assert_eq!(reports[0], reports[1], "1 thread vs 2");
    if let Some(pinned) = reports.get(2) {
        assert_eq!(&reports[0], pinned, "1 thread vs 2 pinned to one core");
    }
}

#[test]
fn reports_are_identical_across_runs_and_a_replay_reproduces_them() {
    // Twelve seconds of round 1 on the analytic EKF: camera, detector, EKF, magnet, referee.
    let over = Overrides {
        time_limit: Some(12.0),
        ..Overrides::default()
    };
    let a = play("round1_analytic.ron", over.clone());
    let b = play("round1_analytic.ron", over.clone());
    assert_eq!(a.report.to_json(), b.report.to_json());
    assert!(a.report.score >= 1, "it scores within 12 s");
    // Through the file format, as `rafsim replay` reads it.
    let text = serde_json::to_string(&a.record).unwrap();
    let dir = common::tmp();
    let path = dir.path().join("run.replay");
    std::fs::write(&path, text).unwrap();
    let rec = competition::read_record(&path).unwrap();
    let replayed = play_with(Path::new(""), &Overrides::default(), Some(&rec));
    assert_eq!(replayed.report.to_json(), a.report.to_json());
    // A different seed is a different match.
    let c = play(
        "round1_analytic.ron",
        Overrides {
            seed: Some(9),
            ..over
        },
    );
    assert_ne!(
        c.report.attempts[0].final_state_hash,
        a.report.attempts[0].final_state_hash
    );
}

#[test]
fn the_cli_report_is_byte_identical_with_one_or_two_threads_and_replays() {
    let dir = common::tmp();
    let out = |n: &str| dir.path().join(n).display().to_string();
    let scenario = "levels/scenarios/round2_truth.ron";
    for threads in ["1", "2"] {
        let o = std::process::Command::new(common::bin())
            .args([
                "match",
                scenario,
                "--report",
                &out(&format!("r{threads}.json")),
            ])
            .args([
                "--record",
                &out("run.replay"),
                "--trajectories",
                &out("tum"),
            ])
            .env("RAYON_NUM_THREADS", threads)
            .current_dir(common::root())
            .output_within(common::RUN_LIMIT);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let r1 = std::fs::read(out("r1.json")).unwrap();
    assert_eq!(r1, std::fs::read(out("r2.json")).unwrap());
    // Paced (25 times real time: about 2 s here) with the factory server open: the same match.
    let o = common::run(&[
        "match",
        scenario,
        "--speed",
        "25",
        "--factory-udp",
        "0",
        "--report",
        &out("paced.json"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("factory server on udp://127.0.0.1:"));
    assert_eq!(r1, std::fs::read(out("paced.json")).unwrap());
    let o = common::run(&[
        "replay",
        &out("run.replay"),
        "--report",
        &out("replay.json"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(r1, std::fs::read(out("replay.json")).unwrap());
    // One TUM file per localizer and one for the truth; evo reads `t x y z qx qy qz qw`.
    let truth = std::fs::read_to_string(dir.path().join("tum/truth.tum")).unwrap();
    let odo = std::fs::read_to_string(dir.path().join("tum/odometry.tum")).unwrap();
    assert!(truth.lines().count() > 1000 && odo.lines().count() > 1000);
    assert!(truth.lines().all(|l| l.split(' ').count() == 8));
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(summary.contains("score 6/6"), "{summary}");
    // A record whose level changed since is refused, not replayed into another match.
    let text = std::fs::read_to_string(out("run.replay")).unwrap();
    let fnv = text.split("\"level_fnv\":\"").nth(1).unwrap()[..16].to_string();
    std::fs::write(out("stale.replay"), text.replace(&fnv, "0123456789abcdef")).unwrap();
    let o = common::run(&["replay", &out("stale.replay")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the level changed"));
}

#[test]
fn expectations_that_fail_exit_1_and_bad_scenarios_exit_2_located() {
    // Three seconds cannot score: exit 1, the summary says which expectation failed.
    let o = common::run(&[
        "match",
        "levels/scenarios/round1_truth.ron",
        "--time-limit",
        "3",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("FAIL score >= 4"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("expectations failed"));
    let dir = common::tmp();
    // The level by its absolute path, so the scenario can live in a temporary folder.
    let level = common::official_path().display().to_string();
    let text = std::fs::read_to_string(scenario_path("round3_analytic.ron"))
        .unwrap()
        .replace("../robotatfactory4.ron", &level);
    for (from, to, want) in [
        ("round: 3,", "round: 4,", ":6:5: round must be 1, 2 or 3"),
        (
            "driver: \"analytic-ekf\"",
            "driver: \"lidar\"",
            ":8:5: unknown localizer `lidar`",
        ),
        (
            "time_limit: 120.0",
            "time_limit: -1.0",
            ":11:5: time_limit must be in",
        ),
        ("seed: 1,", "seed: 1, colour: 2,", ":7:"),
        (
            "\"analytic-ekf\": 0.02",
            "\"ml2\": 0.02",
            ":16:5: max_mean_position_error names `ml2`",
        ),
        ("robotatfactory4.ron", "nowhere.ron", ":5:5: in the level"),
    ] {
        assert!(text.contains(from), "{from}");
        let path = dir.path().join("bad.ron");
        std::fs::write(&path, text.replace(from, to)).unwrap();
        let o = common::run(&["match", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{to}: {err}");
        assert!(err.contains(want), "{to}: {err}");
    }
    // A level given where a record belongs: refused, the file and place named.
    let o = common::run(&["replay", "levels/robotatfactory4.ron"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("levels/robotatfactory4.ron:1:1: "));
    let o = common::run(&["match", "levels/scenarios/round1_truth.ron", "--round", "5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--round must be 1, 2 or 3"));
}

// ---- the factory server on a real socket ----

fn ask(client: &UdpSocket, app: &mut bevy::app::App, request: &[u8]) -> Option<String> {
    client.send(request).unwrap();
    std::thread::sleep(Duration::from_millis(5));
    app.update();
    let mut buf = [0u8; 64];
    match client.recv(&mut buf) {
        Ok(n) => Some(String::from_utf8_lossy(&buf[..n]).into_owned()),
        Err(_) => None,
    }
}

#[test]
fn the_factory_server_speaks_the_rules_protocol_on_udp() {
    let level = common::official_arc();
    let mut game = GameSetup::round(3).unwrap();
    game.rules.start_delay = 1.0;
    let setup = RunSetup::new(level).with_game(game);
    let server =
        rafsim::competition::udp::UdpFactory::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = server.local_addr().unwrap();
    let mut app = rafsim::headless_app_with(setup, |app| {
        app.insert_resource(server);
    });
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.connect(addr).unwrap();
    client
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    // Before the referee's go: STOP to everything.
    for r in [&b"IWP"[..], b"OWP", b"MAP", b"MBP", b"PING", b"CTL"] {
        assert_eq!(ask(&client, &mut app, r).as_deref(), Some("STOP"));
    }
    assert_eq!(app.world().resource::<Referee>().clock_start, None);
    // Garbage: no answer, nothing changes.
    client
        .set_read_timeout(Some(Duration::from_millis(30)))
        .unwrap();
    for junk in [
        &b""[..],
        b"iwp",
        b"IWP?",
        b"\xff\x00\x13",
        &[b'I'; 2000][..],
    ] {
        assert_eq!(ask(&client, &mut app, junk), None, "{junk:?}");
    }
    for _ in 0..120 {
        app.update(); // past the go (1 s)
    }
    client
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let iwp = ask(&client, &mut app, b"IWP").unwrap();
    let mut sorted: Vec<char> = iwp.chars().collect();
    sorted.sort();
    assert_eq!(sorted, ['B', 'G', 'G', 'R'], "{iwp}");
    let start = app.world().resource::<Referee>().clock_start;
    assert!(start.is_some(), "the first real answer starts the clock");
    assert_eq!(ask(&client, &mut app, b"OWP\n").as_deref(), Some("XXXX"));
    assert_eq!(ask(&client, &mut app, b"MAP").as_deref(), Some("XXXX"));
    assert_eq!(ask(&client, &mut app, b"MBP\r\n").as_deref(), Some("XXXX"));
    assert_eq!(ask(&client, &mut app, b"PING").as_deref(), Some("PONG"));
    assert_eq!(ask(&client, &mut app, b"CTL").as_deref(), Some("T599"));
    // A flood neither crashes the server nor stops it answering.
    client
        .set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    for k in 0..10_000u32 {
        let _ = client.send(if k % 3 == 0 { b"PING" } else { b"\x00garbage" });
    }
    for _ in 0..100 {
        app.update();
    }
    while client.recv(&mut [0u8; 16]).is_ok() {}
    client
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    assert_eq!(
        ask(&client, &mut app, b"IWP").as_deref(),
        Some(iwp.as_str())
    );
    assert_eq!(app.world().resource::<Referee>().clock_start, start);
}

/// The factory server as a team's program meets it: the binary started with `--factory-udp`
/// on loopback at twice real time (a 5 s start delay: 2.5 s of `STOP`), a client asking every request every few milliseconds for the
/// whole round 3, checked against what the test knows independently: the incoming layout (from
/// the parts' spawn positions, not from the server), the rules' slot order (each scoring event
/// of the report, e.g. a Red into MA3, seen at its letter's position, `XXRX`), which letters
/// each slot may hold, `STOP` to everything before the go and never after, and `CTL` counting
/// down from the slot's time.
#[test]
fn the_binarys_factory_server_answers_a_client_through_a_whole_round() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    let dir = common::tmp();
    let text = std::fs::read_to_string(scenario_path("round3_truth.ron"))
        .unwrap()
        .replace(
            "../robotatfactory4.ron",
            common::p(&common::official_path()),
        )
        .replace("time_limit: 120.0", "time_limit: 300.0, start_delay: 5.0");
    let path = dir.path().join("round3.ron");
    std::fs::write(&path, &text).unwrap();
    assert!(text.contains("start_delay: 5.0"), "{text}");

    // The layout, from where each part stands at the start (IW1..IW4 left to right).
    let prep = scenario::load(&path, &Overrides::default()).unwrap();
    let specs = common::localizer_specs(&prep);
    let app = rafsim::headless_app(competition::attempt_setup(&prep, &specs, 0, 300.0, None));
    let (w, level) = (app.world(), common::official());
    let mut layout = ['X'; 4];
    for (pose, rec) in w
        .resource::<rafsim::physics::Physics>()
        .part_poses()
        .iter()
        .zip(&w.resource::<Referee>().parts)
    {
        let k = (1..=4)
            .find(|k| {
                let s = level.level.slot(&format!("IW{k}")).unwrap();
                (pose.centre.x - s.centre.0).abs() < 0.01
                    && (pose.centre.y - s.centre.1).abs() < 0.01
            })
            .expect("every part starts in an incoming slot");
        layout[k - 1] = format!("{:?}", rec.kind).chars().next().unwrap();
    }
    let layout: String = layout.iter().collect();

    let report = dir.path().join("report.json");
    /// The match's process, killed if the test fails before it ends.
    struct Child(std::process::Child);
    impl Drop for Child {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut child = Child(
        Command::new(common::bin())
            .args(["match", common::p(&path), "--factory-udp", "0"])
            .args(["--speed", "2", "--report", common::p(&report)])
            .env("RAFSIM_CACHE", common::model_cache())
            .current_dir(common::root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Its first line names the server's address; the rest is drained on a thread.
    let (tx, rx) = std::sync::mpsc::channel();
    let mut out = std::io::BufReader::new(child.0.stdout.take().unwrap());
    let drain = std::thread::spawn(move || {
        let mut line = String::new();
        let _ = out.read_line(&mut line);
        let _ = tx.send(line);
        std::io::read_to_string(out).unwrap_or_default()
    });
    let line = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the server's address within 60 s");
    let addr = line
        .trim()
        .strip_prefix("factory server on udp://")
        .unwrap_or_else(|| panic!("the first line names the server: {line:?}"))
        .to_string();
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.connect(&addr).unwrap();
    // An answer fits its request (so a late answer to an earlier one is never taken for it).
    let fits = |q: &str, t: &str| {
        t == "STOP"
            || match q {
                "PING" => t == "PONG",
                "CTL" => t
                    .strip_prefix('T')
                    .is_some_and(|n| n.parse::<u64>().is_ok()),
                _ => t.len() == 4 && t.chars().all(|c| "BGRX".contains(c)),
            }
    };
    let drain_late = |client: &UdpSocket| {
        client.set_nonblocking(true).unwrap();
        while client.recv(&mut [0u8; 64]).is_ok() {}
        client.set_nonblocking(false).unwrap();
    };
    client
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let requests = ["CTL", "IWP", "OWP", "MAP", "MBP", "PING"];
    let mut log: Vec<(&str, String)> = Vec::new();
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            started.elapsed() < Duration::from_secs(180),
            "the match did not end within 180 s"
        );
        for q in requests {
            let _ = client.send(q.as_bytes());
            let mut buf = [0u8; 64];
            match client.recv(&mut buf) {
                Ok(n) => {
                    let t = String::from_utf8_lossy(&buf[..n]).into_owned();
                    if fits(q, &t) {
                        log.push((q, t));
                    } else {
                        drain_late(&client);
                    }
                }
                Err(_) => {
                    // No answer within 2 s (a stalled machine): let a late one arrive, drop it.
                    std::thread::sleep(Duration::from_secs(1));
                    drain_late(&client);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout = drain.join().unwrap();
    assert!(status.success(), "{status}: {stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let a = &report["attempts"][0];
    assert_eq!(a["score"], 8, "{stdout}");

    // STOP before the go, to every request, and never after a real answer.
    let first_real = log
        .iter()
        .position(|(_, t)| t != "STOP")
        .expect("real answers");
    for q in requests {
        assert!(
            log[..first_real].iter().any(|(r, _)| *r == q),
            "{q} was answered STOP before the go"
        );
    }
    assert!(log[first_real..].iter().all(|(_, t)| t != "STOP"));
    let answers = |q: &str| -> Vec<&str> {
        log[first_real..]
            .iter()
            .filter(|(r, _)| *r == q)
            .map(|(_, t)| t.as_str())
            .collect()
    };
    assert!(answers("PING").iter().all(|&t| t == "PONG"));
    assert_eq!(
        answers("IWP")[0],
        layout,
        "the first IWP: the parts where they stand"
    );
    // CTL: `T` and the whole seconds left of 300, never going up, at most a few seconds
    // below the slot's time at first, down to what the report's run time leaves (the exact
    // values are pinned in tests/referee.rs).
    let ctl: Vec<u64> = answers("CTL")
        .iter()
        .map(|t| t.strip_prefix('T').and_then(|s| s.parse().ok()).expect(t))
        .collect();
    assert!((295..=300).contains(&ctl[0]), "{ctl:?}");
    assert!(ctl.windows(2).all(|w| w[1] <= w[0]), "CTL went up");
    let run = a["run_time"].as_f64().unwrap();
    let last = *ctl.last().unwrap();
    assert!(
        last as f64 >= (300.0 - run).floor() && (last as f64) < 300.0 - run + 5.0,
        "{last} after {run} s"
    );
    // Which letters each position may hold (machine A: Red in, Green out; B: Green in, Blue
    // out; the outgoing warehouse only Blue; the incoming only empties).
    let allowed = |q: &str, i: usize| -> &str {
        match (q, i % 2) {
            ("MAP", 0) => "RX",
            ("MAP", _) => "GX",
            ("MBP", 0) => "GX",
            ("MBP", _) => "BX",
            ("OWP", _) => "BX",
            _ => "BGRX",
        }
    };
    for q in ["IWP", "OWP", "MAP", "MBP"] {
        let seen = answers(q);
        for t in &seen {
            assert_eq!(t.len(), 4, "{q}: {t}");
            for (i, c) in t.chars().enumerate() {
                assert!(allowed(q, i).contains(c), "{q} answered {t}");
            }
        }
        for w in seen.windows(2) {
            for (i, (b, c)) in w[0].chars().zip(w[1].chars()).enumerate() {
                match q {
                    "IWP" => assert!(c == b || c == 'X', "IWP {} -> {}", w[0], w[1]),
                    "OWP" => assert!(b == 'X' || c == b, "OWP {} -> {} at {i}", w[0], w[1]),
                    _ => {}
                }
            }
        }
    }
    // Every placement and machine step the report lists, seen at its slot's position.
    let events = a["events"].as_array().unwrap();
    assert!(events.len() >= 10, "{events:?}");
    let end_tick = a["ticks"].as_u64().unwrap();
    for e in events {
        let slot = e["slot"].as_str().unwrap();
        let step = e["points"] == 1 || e["what"].as_str().unwrap().starts_with("processed");
        // The last placement ends the match at its tick: the process is gone before a client
        // could ask again.
        if !step || e["tick"].as_u64().unwrap() == end_tick {
            continue;
        }
        let (q, i) = match (&slot[..2], slot[2..].parse::<usize>().unwrap()) {
            ("OW", k) => ("OWP", k - 1),
            ("MA", k) => ("MAP", k - 1),
            ("MB", k) => ("MBP", k - 1),
            _ => panic!("{e}"),
        };
        let letter = e["kind"].as_str().unwrap().chars().next().unwrap();
        assert!(
            answers(q).iter().any(|t| t.chars().nth(i) == Some(letter)),
            "{e} never seen in {q}: {:?}",
            answers(q)
        );
    }
}

/// A run played the way the window plays it with takeovers, headless (the switch flipped as
/// the window's A key flips it): the keyboard drives ahead for 3 s, the autopilot (on the
/// analytic EKF, camera on) takes the wheels for 30 s, then the keyboard again backs off for
/// 2 s, then nothing until the time limit. The record of that run replays into the same
/// report, byte for byte.
#[test]
fn a_run_with_takeovers_replays_byte_for_byte() {
    use rafsim::competition::takeover::{TakeoverSetup, TakeoverSwitch};
    use rafsim::competition::{MatchPlugin, MatchRun};
    use rafsim::control::ControllerSetup;
    let path = scenario_path("round3_analytic.ron");
    let overrides = Overrides {
        time_limit: Some(40.0),
        ..Default::default()
    };
    let prep = scenario::load(&path, &overrides).unwrap();
    let specs = common::localizer_specs(&prep);
    let (run, mut setup) = MatchRun::new(Arc::new(prep.clone()), specs, None, false);
    let switch = TakeoverSwitch::new(false, prep.driver);
    let takeover = TakeoverSetup {
        autopilot: prep.autopilot_setup(),
        switch: switch.clone(),
        truth: false,
    };
    let run = run.with_controller(ControllerSetup::Custom(Arc::new(takeover)), &mut setup);
    let mut app = rafsim::headless_app_with(setup.clone(), |app| {
        app.add_plugins(MatchPlugin);
    });
    app.world_mut().insert_resource(run);
    app.world_mut().insert_resource(setup);
    let ahead = DriveCommand {
        left: 0.1,
        right: 0.1,
        magnet: false,
    };
    let back = DriveCommand {
        left: -0.1,
        right: -0.1,
        magnet: false,
    };
    let outcome = (0..10_000u32)
        .find_map(|k| {
            let (teleop, autopilot) = match k {
                60..360 => (ahead, false),
                360..3360 => (DriveCommand::STOP, true),
                3360..3560 => (back, false),
                _ => (DriveCommand::STOP, false),
            };
            switch.set_autopilot(autopilot);
            app.world_mut().insert_resource(Teleop(teleop));
            app.update();
            app.world_mut().resource_mut::<MatchRun>().take_outcome()
        })
        .expect("the time limit ends the match");
    let a = &outcome.report.attempts[0];
    assert_eq!(a.end, "TimeLimit");
    assert!(
        a.score >= 2,
        "the autopilot scored in its 30 s: {:#?}",
        a.events
    );
    let log = &outcome.record.attempts[0].commands.commands;
    assert!(log.len() > 3600, "{}", log.len());
    assert!(log[200] == ahead && log[3400] == back, "teleop in the log");
    assert!(
        log[400..3300]
            .iter()
            .any(|c| *c != DriveCommand::STOP && *c != ahead),
        "the autopilot's commands in the log"
    );
    let replayed = play_with(&path, &overrides, Some(&outcome.record));
    assert_eq!(replayed.report.to_json(), outcome.report.to_json());
}

// ---- the magnet ----

fn sim_with_parts(parts: &[(&str, PartKind)], start: Pose2) -> Sim {
    let mut level = common::official();
    level.level.parts = parts
        .iter()
        .map(|(slot, kind)| PartSpawn {
            slot: slot.to_string(),
            kind: *kind,
        })
        .collect();
    let mut setup = RunSetup::new(Arc::new(level)).with_start(start);
    setup.config.camera_hz = 0;
    Sim::new(&setup)
}

fn drive(sim: &mut Sim, v: f64, magnet: bool, ticks: u32) {
    let track = sim.robot.config.track;
    sim.teleop = Teleop(DriveCommand::from_twist(v, 0.0, track).with_magnet(magnet));
    for _ in 0..ticks {
        sim.step();
    }
}

#[test]
fn the_magnet_grabs_a_part_square_on_carries_it_and_lets_it_go() {
    // Facing IW2's part from 12 cm out (its plate at y = 0.505, the robot's front 7 cm ahead).
    let mut sim = sim_with_parts(
        &[("IW2", PartKind::Blue)],
        Pose2::new(-0.545, 0.315, std::f64::consts::FRAC_PI_2),
    );
    drive(&mut sim, 0.1, false, 200);
    assert!(!sim.robot.holding, "off, it holds nothing");
    drive(&mut sim, 0.0, true, 5);
    assert!(sim.robot.holding, "on, touching the plate, it holds");
    drive(&mut sim, -0.2, true, 100);
    let p = sim.physics.part_pose(0).unwrap();
    let r = sim.physics.robot_pose();
    assert!(sim.robot.holding);
    assert!(
        (p.centre.y - (r.y + 0.1)).abs() < 0.01,
        "carried ahead: {p:?} {r:?}"
    );
    assert!(p.centre.z > 0.0325, "lifted off the floor: {}", p.centre.z);
    // Off: it stays where it is and lands.
    drive(&mut sim, 0.0, false, 5);
    drive(&mut sim, -0.2, false, 50);
    let q = sim.physics.part_pose(0).unwrap();
    assert!(!sim.robot.holding);
    assert!((q.centre.y - p.centre.y).abs() < 0.005, "{q:?} vs {p:?}");
    assert!(
        (q.centre.z - 0.0325).abs() < 0.002,
        "on the floor: {}",
        q.centre.z
    );
}

#[test]
fn the_magnet_misses_a_part_at_an_angle_and_a_carried_part_stops_at_a_wall() {
    // 30° off square: the plate is not facing the magnet.
    let mut sim = sim_with_parts(
        &[("IW2", PartKind::Blue)],
        Pose2::new(-0.545, 0.33, std::f64::consts::FRAC_PI_3),
    );
    drive(&mut sim, 0.1, true, 300);
    assert!(!sim.robot.holding, "a part 30° off square is not grabbed");
    // Square on, grab, turn around... simpler: carry it forward into the warehouse wall.
    let mut sim = sim_with_parts(
        &[("OW2", PartKind::Blue)],
        Pose2::new(0.395, -0.3, -std::f64::consts::FRAC_PI_2),
    );
    drive(&mut sim, 0.1, true, 200);
    assert!(sim.robot.holding);
    drive(&mut sim, 0.3, true, 200);
    let p = sim.physics.part_pose(0).unwrap();
    // The wall's face is at y = -0.565; the part (60 mm deep) cannot pass it.
    assert!(p.centre.y > -0.565 + 0.03 - 0.004, "{p:?}");
}

#[test]
fn a_run_of_the_truth_alone_writes_its_whole_trajectory() {
    let dir = common::tmp();
    let level = common::official_path().display().to_string();
    let text = std::fs::read_to_string(scenario_path("round1_truth.ron"))
        .unwrap()
        .replace("../robotatfactory4.ron", &level)
        .replace("compare: [\"odometry\"],", "compare: [],");
    assert!(text.contains("compare: [],"));
    let path = dir.path().join("truth_only.ron");
    std::fs::write(&path, text).unwrap();
    let tum = dir.path().join("tum");
    let o = common::run(&[
        "match",
        path.to_str().unwrap(),
        "--trajectories",
        tum.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let truth = std::fs::read_to_string(tum.join("truth.tum")).unwrap();
    // Every tick of a 35 s round, not only the last one.
    assert!(
        truth.lines().count() > 3000,
        "{} lines",
        truth.lines().count()
    );
}

#[test]
fn the_windows_settings_are_checked_overrides_that_change_the_run_and_its_report() {
    let base = Overrides {
        time_limit: Some(4.0),
        ..Overrides::default()
    };
    let odometry = rafsim::robot::OdometryNoise {
        slip_sigma: 0.03,
        left_scale: 1.02,
        right_scale: 0.99,
        ..rafsim::robot::OdometryNoise::default()
    };
    let changed = Overrides {
        camera: Some("rpi_v2".into()),
        noise_sigma: Some(6.0),
        odometry: Some(odometry.clone()),
        ..base.clone()
    };
    let prep = scenario::load(&scenario_path("round1_analytic.ron"), &changed).unwrap();
    let rpi = rafsim::camera::CameraConfig::preset("rpi_v2").unwrap();
    assert_eq!(prep.level.camera, rpi);
    assert_eq!(prep.level.robot.odometry, odometry);
    let a = play("round1_analytic.ron", base);
    let b = play("round1_analytic.ron", changed);
    assert_eq!(b.report.scenario.camera, rpi.name);
    assert_eq!(b.report.scenario.noise_sigma, 6.0);
    assert_eq!(b.report.scenario.odometry, odometry);
    assert_ne!(a.report.scenario.camera, b.report.scenario.camera);
    assert_ne!(
        a.report.attempts[0].robot_final, b.report.attempts[0].robot_final,
        "other odometry and another camera steer the autopilot elsewhere"
    );
    // Refused as the command line's are, never silently dropped.
    for (bad, says) in [
        (
            Overrides {
                camera: Some("nope".into()),
                ..Overrides::default()
            },
            "unknown preset `nope`",
        ),
        (
            Overrides {
                noise_sigma: Some(f32::NAN),
                ..Overrides::default()
            },
            "noise_sigma",
        ),
        (
            Overrides {
                odometry: Some(rafsim::robot::OdometryNoise {
                    left_scale: 7.0,
                    ..odometry.clone()
                }),
                ..Overrides::default()
            },
            "wheel scales",
        ),
    ] {
        let e = scenario::load(&scenario_path("round1_analytic.ron"), &bad)
            .err()
            .unwrap_or_else(|| panic!("{bad:?} accepted"))
            .to_string();
        assert!(e.contains(says), "{e}");
    }
    let opencv = Overrides {
        detector: Some(rafsim::vision::Backend::Opencv),
        ..Overrides::default()
    };
    // This file is built without OpenCV: the detector is refused, saying how to get it
    // (tests/vision.rs checks that a build with it accepts it).
    let e = scenario::load(&scenario_path("round1_analytic.ron"), &opencv)
        .expect_err("OpenCV refused where it is not built in")
        .to_string();
    assert!(
        e.contains("OpenCV is not built in (build with --features opencv)"),
        "{e}"
    );
}

/// `rafsim match --seeds … --localizer A,B --csv`: one row per (seed, driver), each what the
/// single `rafsim match --seed s --localizer L` reports; shards (by flag and as a Slurm array
/// task) merge into the unsharded CSV byte for byte; a camera run's rows are the same on one
/// thread and on two.
#[test]
fn a_sweep_gives_each_single_match_and_shards_merge_to_its_bytes() {
    let dir = common::tmp();
    let out = |n: &str| common::p(&dir.path().join(n)).to_string();
    let scenario = "levels/scenarios/round1_truth.ron";
    let sweep = |extra: &[&str], csv: &str, env: &[(&str, &str)]| {
        let mut cmd = std::process::Command::new(common::bin());
        cmd.args([
            "match",
            scenario,
            "--seeds",
            "1..3",
            "--localizer",
            "truth,odometry",
        ])
        .args(["--csv", &out(csv)])
        .args(extra)
        .current_dir(common::root());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let o = cmd.output_within(common::RUN_LIMIT);
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).to_string(),
        )
    };
    let (code, table) = sweep(&[], "all.csv", &[]);
    // Odometry alone scores nothing: the sweep says so in its exit code, after its CSV.
    assert_eq!(code, Some(1));
    assert!(table.contains("over seeds (mean ± sd)"), "{table}");
    let all = std::fs::read_to_string(out("all.csv")).unwrap();
    let lines: Vec<&str> = all.lines().collect();
    assert_eq!(lines.len(), 7, "{all}");
    assert!(lines[0].starts_with("seed,localizer,score,max_score,run_time,"));
    for line in &lines[1..] {
        let f: Vec<&str> = line.split(',').collect();
        let o = common::run(&[
            "match",
            scenario,
            "--seed",
            f[0],
            "--localizer",
            f[1],
            "--report",
            &out("one.json"),
        ]);
        assert!(o.status.code().is_some());
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out("one.json")).unwrap()).unwrap();
        let best = &r["attempts"][r["best_attempt"].as_u64().unwrap() as usize];
        assert_eq!(f[2], r["score"].to_string(), "{line}");
        assert_eq!(
            f[4],
            format!("{:.3}", best["run_time"].as_f64().unwrap()),
            "{line}"
        );
        let odo = best["localizers"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["name"] == "odometry")
            .unwrap();
        let mm = 1000.0 * odo["mean_position_error_m"].as_f64().unwrap();
        assert_eq!(f[9], format!("{mm:.3}"), "{line}");
    }
    // Two shards: one by the flag, one as Slurm's array task 2 of 2; merged, the same bytes.
    sweep(&["--shard", "1/2"], "s1.csv", &[]);
    sweep(
        &[],
        "s2.csv",
        &[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ],
    );
    let s2 = std::fs::read_to_string(out("s2.csv")).unwrap();
    assert_eq!(s2.lines().count(), 4, "{s2}");
    let merge = |files: &[&str]| {
        let mut args = vec![
            "match",
            scenario,
            "--seeds",
            "1..3",
            "--localizer",
            "truth,odometry",
        ];
        let merged = out("merged.csv");
        args.extend(["--csv", &merged, "--merge"]);
        let files: Vec<String> = files.iter().map(|f| out(f)).collect();
        args.extend(files.iter().map(String::as_str));
        common::run(&args)
    };
    let o = merge(&["s2.csv", "s1.csv"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(out("merged.csv")).unwrap(), all);
    // A shard missing, or given twice: refused, naming what is wrong.
    let o = merge(&["s1.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("in no shard"));
    let o = merge(&["s1.csv", "s1.csv", "s2.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("in two shards"));

    // With the camera, the detector and the analytic EKF driving (a short slot): one thread and
    // two give the same rows.
    let mut csvs = Vec::new();
    for threads in ["1", "2"] {
        let name = format!("cam{threads}.csv");
        let o = std::process::Command::new(common::bin())
            .args([
                "match",
                "levels/scenarios/round1_analytic.ron",
                "--seeds",
                "1..2",
            ])
            .args(["--time-limit", "4", "--csv", &out(&name)])
            .env("RAYON_NUM_THREADS", threads)
            .current_dir(common::root())
            .output_within(common::RUN_LIMIT);
        assert!(
            o.status.code().is_some(),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        csvs.push(std::fs::read_to_string(out(&name)).unwrap());
    }
    assert!(csvs[0].contains("analytic-ekf_mean_mm"), "{}", csvs[0]);
    assert_eq!(csvs[0], csvs[1]);
}
