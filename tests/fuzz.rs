//! A deterministic, seeded mutation test over every input the CLI and the library read: levels,
//! routes, camera files (RON and OpenCV YAML), PNG images, model files and dataset folders,
//! scenarios, match records and the robot bridge's messages. Each
//! kind gets 1,000 mutants of a valid file (byte flips, truncation, line deletion and duplication,
//! huge and non-finite numbers, deep nesting, inserted bytes); every one must load or be refused
//! with a message, never panic, and the whole kind must finish within a time bound (no hang).
//! `cargo test --release --test fuzz -- --nocapture` prints the counts per kind.

mod common;

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const MUTANTS: usize = 1000;
/// Per kind; a hang (an endless loop on some input) fails the test instead of stalling it.
const TIME_BOUND: Duration = Duration::from_secs(120);

/// One mutant of `input`.
fn mutate(input: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut b = input.to_vec();
    if b.is_empty() {
        return b"(".to_vec();
    }
    let lines =
        |b: &[u8]| -> Vec<Vec<u8>> { b.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect() };
    match rng.random_range(0..8u32) {
        0 => {
            for _ in 0..rng.random_range(1..8) {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
        }
        1 => b.truncate(rng.random_range(0..b.len())),
        2 => {
            let mut l = lines(&b);
            l.remove(rng.random_range(0..l.len()));
            b = l.join(&b'\n');
        }
        3 => {
            let mut l = lines(&b);
            let i = rng.random_range(0..l.len());
            let line = l[i].clone();
            for _ in 0..rng.random_range(1..4) {
                l.insert(i, line.clone());
            }
            b = l.join(&b'\n');
        }
        4 | 5 => {
            // A number replaced by a huge, tiny, negative or non-finite one.
            let digits: Vec<usize> = (0..b.len()).filter(|&i| b[i].is_ascii_digit()).collect();
            if let Some(&i) = digits.get(rng.random_range(0..digits.len().max(1))) {
                let end = (i..b.len())
                    .find(|&j| !(b[j].is_ascii_digit() || b[j] == b'.'))
                    .unwrap_or(b.len());
                let with: &[u8] = [
                    &b"1e308"[..],
                    b"-1e308",
                    b"inf",
                    b"-inf",
                    b"NaN",
                    b"4294967296",
                    b"99999999999999999999999",
                    b"-1",
                    b"0",
                    b"1e-320",
                ][rng.random_range(0..10)];
                b.splice(i..end, with.iter().copied());
            }
        }
        6 => {
            // Deep nesting.
            let depth = rng.random_range(100..20_000);
            let (open, close) = [(b'(', b')'), (b'[', b']'), (b'{', b'}')][rng.random_range(0..3)];
            let at = rng.random_range(0..b.len());
            let mut nest = vec![open; depth];
            nest.extend(std::iter::repeat_n(close, depth));
            b.splice(at..at, nest);
        }
        _ => {
            let at = rng.random_range(0..b.len());
            let junk: Vec<u8> = (0..rng.random_range(1..32))
                .map(|_| rng.random::<u8>())
                .collect();
            b.splice(at..at, junk);
        }
    }
    b
}

#[derive(Debug, Default)]
struct Counts {
    /// Mutants equal to the valid input (e.g. a digit replaced by itself): not tried.
    unchanged: usize,
    accepted: usize,
    refused: usize,
    panics: Vec<String>,
}

/// Runs `MUTANTS` mutants of `valid` through `try_one` (Ok: accepted; Err: the message it was
/// refused with) on a thread of its own, within the time bound.
fn fuzz(
    kind: &'static str,
    valid: Vec<u8>,
    seed: u64,
    try_one: impl Fn(&[u8]) -> Result<(), String> + Send + 'static,
) {
    assert!(
        try_one(&valid).is_ok(),
        "{kind}: the valid input is accepted"
    );
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut c = Counts::default();
        // Panics are caught and counted (their messages still print: each is a bug).
        for k in 0..MUTANTS {
            let m = mutate(&valid, &mut rng);
            if m == valid {
                c.unchanged += 1;
                continue;
            }
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| try_one(&m))) {
                Ok(Ok(())) => c.accepted += 1,
                Ok(Err(e)) => {
                    assert!(
                        !e.trim().is_empty(),
                        "{kind}: mutant {k} refused without a message"
                    );
                    c.refused += 1;
                }
                Err(p) => c.panics.push(format!(
                    "mutant {k}: {}",
                    p.downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default()
                )),
            }
        }
        let _ = tx.send(c);
    });
    let c = rx
        .recv_timeout(TIME_BOUND)
        .unwrap_or_else(|_| panic!("{kind}: {MUTANTS} mutants did not finish in {TIME_BOUND:?}"));
    println!(
        "fuzz {kind:<12} mutants {MUTANTS}  unchanged {:>3}  accepted {:>4}  refused with a message {:>4}  panics {}  hangs 0",
        c.unchanged,
        c.accepted,
        c.refused,
        c.panics.len()
    );
    assert!(c.panics.is_empty(), "{kind}: {:?}", c.panics);
}

/// A file in a fresh folder that lives as long as the returned guard.
fn file_with(name: &str, bytes: &[u8]) -> (rafsim::io::TempDir, PathBuf) {
    let dir = common::tmp();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    (dir, path)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

#[test]
fn mutated_levels_load_or_are_refused() {
    fuzz("level", read(&common::official_path()), 1, |b| {
        let (_d, p) = file_with("level.ron", b);
        rafsim::level::load(&p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn mutated_routes_load_or_are_refused() {
    let valid = read(&common::root().join("levels/routes/tour.ron"));
    fuzz("route", valid, 2, |b| {
        let (_d, p) = file_with("route.ron", b);
        rafsim::robot::route::Route::load(&p)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn mutated_camera_files_load_or_are_refused() {
    let cam = rafsim::camera::CameraConfig::simtwo();
    for (kind, name, seed) in [("camera ron", "cam.ron", 3), ("camera yaml", "cam.yaml", 4)] {
        let dir = common::tmp();
        let path = dir.path().join(name);
        rafsim::camera::config_io::save(&cam, &path).unwrap();
        fuzz(kind, read(&path), seed, move |b| {
            let (_d, p) = file_with(name, b);
            rafsim::camera::config_io::load(&p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
    }
}

#[test]
fn mutated_pngs_decode_and_detect_or_are_refused() {
    let level = common::official();
    let scene = rafsim::field::render_scene(&level);
    let frame = rafsim::camera::render::Renderer::new(&level.camera).render(
        &scene,
        &[],
        &level.level.start_pose.into(),
        &rafsim::camera::render::RenderOptions::default(),
    );
    let vision = rafsim::vision::Vision::new(
        rafsim::vision::Backend::Rust,
        level.dictionary,
        rafsim::field::marker_sizes(&level.level),
    );
    let camera = level.camera.clone();
    fuzz("png", frame.to_png(), 5, move |b| {
        let (_d, p) = file_with("frame.png", b);
        let img = rafsim::vision::load_gray(&p).map_err(|e| e.to_string())?;
        let cam = rafsim::camera::CameraConfig {
            width: img.width(),
            height: img.height(),
            ..camera.clone()
        };
        vision
            .observe(&img, &cam)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

/// A small dataset A of the official field (30 cm grid, 4 headings).
fn small_dataset(level: &rafsim::level::LoadedLevel) -> rafsim::ml::dataset::Dataset {
    use rafsim::ml::dataset::{Kind, Spec, generate};
    let mut spec = Spec::new(Kind::A);
    spec.grid = 0.3;
    spec.headings = 4;
    generate(level, &spec, &|_| {})
}

#[test]
fn mutated_model_files_load_or_are_refused() {
    use rafsim::ml::dataset::{per_image, per_marker};
    use rafsim::ml::model::{Approach, Model, ModelKind, TrainParams};
    let level = common::official();
    let ds = small_dataset(&level);
    let images = per_image(&ds.images, &ds.meta.layout);
    // Per marker: more rows than features, which smartcore's SVR needs.
    let markers = per_marker(&ds.images, &|_| true);
    let dir = common::tmp();
    for (kind, model, approach, seed) in [
        ("model rf", ModelKind::Rf, Approach::PerImage, 6),
        ("model knn", ModelKind::Knn, Approach::PerImage, 7),
        // smartcore's, kept as our own checked data (`ml::extra`).
        ("model tree", ModelKind::Tree, Approach::PerImage, 8),
        ("model svr", ModelKind::Svr, Approach::PerMarker, 9),
    ] {
        let rows = if approach == Approach::PerImage {
            &images
        } else {
            &markers
        };
        let path = dir.path().join("m.model");
        let mut m = Model::train(&TrainParams::new(model, approach), rows).unwrap();
        // The one thing in a model file that differs between runs; fixed, so are the mutants.
        m.header.train_seconds = 0.0;
        m.save(&path).unwrap();
        let row = rows.features[..rows.width].to_vec();
        fuzz(kind, read(&path), seed, move |b| {
            let m = Model::from_bytes(b, None).map_err(|e| e.to_string())?;
            // A loaded model is safe to use.
            m.predict(&row).map(|_| ()).map_err(|e| e.to_string())
        });
    }
}

#[test]
fn mutated_dataset_folders_load_or_are_refused() {
    use rafsim::ml::dataset::{Dataset, per_image};
    let dir = common::tmp();
    small_dataset(&common::official()).save(dir.path()).unwrap();
    // Without the observations' hash, so that mutants of the CSV reach its parser.
    let mut meta: serde_json::Value =
        serde_json::from_slice(&read(&dir.path().join("meta.json"))).unwrap();
    meta.as_object_mut().unwrap().remove("observations_fnv");
    let meta = serde_json::to_vec_pretty(&meta).unwrap();
    std::fs::write(dir.path().join("meta.json"), &meta).unwrap();
    for (kind, name, seed) in [
        ("dataset csv", "observations.csv", 8),
        ("dataset meta", "meta.json", 9),
    ] {
        let valid = read(&dir.path().join(name));
        let (meta, obs) = (meta.clone(), read(&dir.path().join("observations.csv")));
        fuzz(kind, valid, seed, move |b| {
            let d = common::tmp();
            std::fs::write(d.path().join("meta.json"), &meta).unwrap();
            std::fs::write(d.path().join("observations.csv"), &obs).unwrap();
            std::fs::write(d.path().join(name), b).unwrap();
            let ds = Dataset::load(d.path()).map_err(|e| e.to_string())?;
            let rows = per_image(&ds.images, &ds.meta.layout);
            assert_eq!(rows.features.len(), rows.len() * rows.width);
            Ok(())
        });
    }
}

/// What a team's program sends over the robot bridge: its hello and its commands.
#[test]
fn mutated_bridge_messages_parse_or_are_refused() {
    use rafsim::bridge::protocol::{parse_command, parse_hello};
    let command =
        br#"{"type":"command","left":0.1,"right":-0.2,"magnet":true,"factory":"IWP","done":false}"#;
    fuzz("bridge command", command.to_vec(), 20, |b| {
        parse_command(&String::from_utf8_lossy(b))
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
    let hello =
        br#"{"type":"hello","name":"team","version":"1.0","subscribe":["markers","frames"]}"#;
    fuzz("bridge hello", hello.to_vec(), 21, |b| {
        parse_hello(&String::from_utf8_lossy(b))
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn mutated_scenarios_load_or_are_refused() {
    let level = common::official_path().display().to_string();
    let valid =
        std::fs::read_to_string(common::root().join("levels/scenarios/round3_analytic.ron"))
            .unwrap()
            .replace("../robotatfactory4.ron", &level);
    fuzz("scenario", valid.into_bytes(), 8, |b| {
        let (_d, p) = file_with("scenario.ron", b);
        let prep = rafsim::competition::scenario::load(&p, &Default::default())
            .map_err(|e| e.to_string())?;
        // An accepted scenario makes a run that starts.
        let setup = rafsim::competition::attempt_setup(&prep, &[], 0, 1.0, None);
        let mut sim = rafsim::Sim::new(&setup);
        sim.step();
        Ok(())
    });
}

#[test]
fn mutated_match_records_load_or_are_refused() {
    let level = common::official_path().display().to_string();
    let text = std::fs::read_to_string(common::root().join("levels/scenarios/round1_truth.ron"))
        .unwrap()
        .replace("../robotatfactory4.ron", &level);
    let commands = (0..20)
        .map(|k| rafsim::robot::DriveCommand {
            left: 0.01 * k as f64,
            right: -0.02,
            magnet: k % 2 == 0,
        })
        .collect();
    let rec = rafsim::competition::Record {
        format: rafsim::competition::RECORD_FORMAT.into(),
        version: 1,
        scenario_path: "scenario.ron".into(),
        scenario_text: text,
        level_fnv: format!(
            "{:016x}",
            rafsim::io::fnv1a(std::fs::read(common::official_path()).unwrap())
        ),
        overrides: Default::default(),
        attempts: vec![rafsim::competition::RecordedAttempt {
            seed: 3,
            clock_start: Some(50),
            commands: rafsim::control::CommandLog { commands },
        }],
    };
    let valid = serde_json::to_vec_pretty(&rec).unwrap();
    fuzz("record", valid, 9, |b| {
        let (_d, p) = file_with("run.replay", b);
        let rec = rafsim::competition::read_record(&p).map_err(|e| e.to_string())?;
        rafsim::competition::prepare_replay(&rec).map_err(|e| e.to_string())?;
        Ok(())
    });
}

#[test]
fn mutated_factory_datagrams_get_an_answer_or_none() {
    use rafsim::competition::factory::{Request, answer};
    let level = common::official();
    let mix = rafsim::competition::rules::round_mix(3).unwrap();
    let referee = rafsim::competition::referee::Referee::new(
        &level.level,
        Default::default(),
        &mix,
        100,
        true,
        None,
    );
    for (i, valid) in [&b"IWP"[..], b"CTL\r\n", b"PING"].into_iter().enumerate() {
        let referee = referee.clone();
        fuzz(
            "datagram",
            valid.to_vec(),
            10 + i as u64,
            move |b| match Request::parse(b) {
                Some(r) => {
                    let (text, _) = answer(&referee, 1000, r);
                    assert!(!text.is_empty() && text.is_ascii());
                    Ok(())
                }
                None => Err("no answer".into()),
            },
        );
    }
}
