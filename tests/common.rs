//! Shared test helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rafsim::level::LoadedLevel;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn official_path() -> PathBuf {
    root().join("levels/robotatfactory4.ron")
}

pub fn official() -> LoadedLevel {
    rafsim::level::load(&official_path()).expect("the official level loads")
}

pub fn official_arc() -> Arc<LoadedLevel> {
    Arc::new(official())
}

/// The official field with a robot whose odometry has only the random slip, no systematic error:
/// for tests of what steers on odometry alone (the route follower), not of the odometry.
pub fn official_slip_only() -> Arc<LoadedLevel> {
    let mut l = official();
    l.robot.odometry = rafsim::robot::OdometryNoise {
        slip_sigma: 0.01,
        ..rafsim::robot::OdometryNoise::none()
    };
    Arc::new(l)
}

pub fn official_text() -> String {
    std::fs::read_to_string(official_path()).unwrap()
}

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_rafsim")
}

/// The tests' own cache of the default ML model, kept with the build (trained once per target
/// folder, never read from or written to the user's `~/.cache`). Every process a test starts
/// through [`output_within`] gets it as `RAFSIM_CACHE` unless the test sets its own.
pub fn model_cache() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rafsim-model-cache")
}

/// The localizers of a prepared scenario, the ML ones on the tests' own model cache.
pub fn localizer_specs(
    prep: &rafsim::competition::scenario::Prepared,
) -> Vec<rafsim::localization::LocalizerSpec> {
    let store = rafsim::model_store::ModelStore::at(model_cache());
    rafsim::competition::localizer_specs(prep, || {
        store
            .default_ml2(&prep.level, &|_| {})
            .map(std::sync::Arc::new)
    })
    .expect("the localizers")
}

/// A scenario's match in a fresh headless app, as `rafsim match` plays it (or, with `record`,
/// as `rafsim replay` plays the record back), the ML localizers on the tests' model cache.
pub fn play_match(
    path: &Path,
    overrides: &rafsim::competition::scenario::Overrides,
    record: Option<&rafsim::competition::Record>,
) -> rafsim::competition::Outcome {
    use rafsim::competition;
    let prep = match record {
        Some(r) => competition::prepare_replay(r).expect("the record's scenario loads"),
        None => competition::scenario::load(path, overrides).expect("the scenario loads"),
    };
    let specs = localizer_specs(&prep);
    let first = competition::attempt_setup(
        &prep,
        &specs,
        0,
        prep.scenario.rules.time_limit,
        record.and_then(|r| r.attempts.first()),
    );
    let mut app = rafsim::headless_app(first);
    competition::play_in(
        &mut app,
        &prep,
        &specs,
        &competition::Options {
            replay: record,
            ..Default::default()
        },
    )
}

pub fn run(args: &[&str]) -> std::process::Output {
    let mut cmd = std::process::Command::new(bin());
    cmd.args(args).current_dir(root());
    output_within(&mut cmd, RUN_LIMIT)
}

/// How long any one process a test starts may take before the test fails (a hang otherwise
/// holds CI until its own limit): the longest here, a dataset or a match, takes under a minute.
pub const RUN_LIMIT: std::time::Duration = std::time::Duration::from_secs(600);

/// `cmd.output()`, but killed and the test failed, naming the command, if it has not ended
/// within `limit`.
pub fn output_within(
    cmd: &mut std::process::Command,
    limit: std::time::Duration,
) -> std::process::Output {
    use std::io::Read;
    use std::process::Stdio;
    if !cmd.get_envs().any(|(k, _)| k == "RAFSIM_CACHE") {
        cmd.env("RAFSIM_CACHE", model_cache());
    }
    let what = format!("{cmd:?}");
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{what} does not start: {e}"));
    // Read both pipes on their own threads, so that a chatty child never blocks on a full pipe.
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut buf);
            }
            buf
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("the child can be waited for") {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not end within {} s: killed", limit.as_secs());
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    std::process::Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    }
}

/// [`output_within`] as a method, for a command built in place.
pub trait OutputWithin {
    fn output_within(&mut self, limit: std::time::Duration) -> std::process::Output;
}

impl OutputWithin for std::process::Command {
    fn output_within(&mut self, limit: std::time::Duration) -> std::process::Output {
        output_within(self, limit)
    }
}

pub fn tmp() -> rafsim::io::TempDir {
    rafsim::io::TempDir::new().expect("a temporary folder")
}

pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Whether python3 runs here (the bridge's tests drive the robot from Python). Without it the
/// tests that need it say so and pass, except under CI (`CI` set), which must have it.
pub fn python3(what: &str) -> bool {
    let found = std::process::Command::new("python3")
        .arg("--version")
        .output()
        .is_ok();
    if !found {
        assert!(std::env::var_os("CI").is_none(), "CI must have python3");
        eprintln!("python3 not found: {what} skipped");
    }
    found
}
