//! How the default ML model was chosen (docs/results/README.md, "The default model"): the
//! candidates' errors per view on a held-out route, and a candidate written into a model store
//! so that `rafsim match` plays with it.
//!
//! ```sh
//! # Per-view position error on route D (seed 7, 2,000 images), by distance to the marker, of
//! # ML approach 2 models trained on dataset A at 10 cm x 63 headings (flips resolved, as the
//! # default model): median and 90th percentile, mm; the analytic single-marker pose beside them.
//! cargo run --release --example default_model_candidates -- route-d 0.1 63 knn rf marker-ridge
//! # A candidate in a store of its own (noise by distance kept: 1, or dropped: 0), then matches.
//! cargo run --release --example default_model_candidates -- write knn 0.1 63 1 /tmp/knn
//! RAFSIM_CACHE=/tmp/knn cargo run --release -- match levels/scenarios/round1_ml_ekf.ron \
//!     --seeds 2..6 --localizer ml2-ekf,ml2 --csv /tmp/knn.csv
//! ```
//!
//! `write` trains `model_store::train_ml2` with the candidate's recipe and files it under the
//! default model's name and key (`model_store::key`), so the store takes it as the default.

use std::path::{Path, PathBuf};

use rafsim::level::LoadedLevel;
use rafsim::localization::MarkerMap;
use rafsim::localization::flips::{Flips, resolve_images};
use rafsim::ml::dataset::{Kind, Rows, Spec, generate, per_marker};
use rafsim::ml::features::MarkerPose;
use rafsim::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};
use rafsim::model_store::{ML2_DEFAULT, Ml2Training, default_file_name, key, train_ml2};

const LEVEL: &str = "levels/robotatfactory4.ron";
/// Distance bins (m) of the per-view errors.
const BINS: [(f64, f64); 5] = [(0.0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 1.0), (1.0, 9.0)];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("route-d") if args.len() >= 4 => route_d(&args[1], &args[2], &args[3..]),
        Some("write") if args.len() == 6 => write(&args[1..]),
        _ => Err(
            "usage: route-d GRID HEADINGS KIND... | write KIND GRID HEADINGS NOISE(0|1) DIR \
                  (KIND: knn, rf, marker-ridge, ...)"
                .into(),
        ),
    };
    if let Err(e) = result {
        eprintln!("default_model_candidates: {e}");
        std::process::exit(2);
    }
}

fn level() -> Result<LoadedLevel, String> {
    rafsim::level::load(Path::new(LEVEL)).map_err(|e| e.to_string())
}

fn kind(name: &str) -> Result<ModelKind, String> {
    <ModelKind as clap::ValueEnum>::from_str(name, true)
}

fn number<T: std::str::FromStr>(text: &str, what: &str) -> Result<T, String> {
    text.parse()
        .map_err(|_| format!("{what}: not a number: {text}"))
}

/// The views of a dataset, flips resolved, as the localizers are given them.
fn views(level: &LoadedLevel, spec: &Spec) -> Rows {
    let ds = generate(level, spec, &|_| {});
    let (images, _) = resolve_images(&Flips::new(level), &ds.images);
    per_marker(&images, &|_| true)
}

fn route_d(grid: &str, headings: &str, kinds: &[String]) -> Result<(), String> {
    let level = level()?;
    let mut a = Spec::new(Kind::A);
    a.grid = number(grid, "GRID")?;
    a.headings = number(headings, "HEADINGS")?;
    let started = std::time::Instant::now();
    let train = views(&level, &a);
    println!(
        "dataset A {grid} m x {headings}: {} views in {:.1} s",
        train.len(),
        started.elapsed().as_secs_f64()
    );
    let mut d = Spec::new(Kind::D);
    d.seed = 7;
    d.route_images = 2000;
    let test = views(&level, &d);
    let row = |i: usize| &test.features[i * 7..(i + 1) * 7];
    let distance: Vec<f64> = (0..test.len())
        .map(|i| rafsim::ml::marker_ridge::distance(row(i)))
        .collect();
    let error =
        |i: usize, x: f64, y: f64| ((x - test.x[i]).powi(2) + (y - test.y[i]).powi(2)).sqrt();
    let map = MarkerMap::new(&level);
    let analytic: Vec<f64> = (0..test.len())
        .map(|i| {
            let f = row(i);
            let view = MarkerPose {
                id: f[0] as u32,
                rvec: [f[1], f[2], f[3]],
                tvec: [f[4], f[5], f[6]],
            };
            map.robot_pose(&view)
                .map_or(f64::NAN, |fix| error(i, fix.pose.x, fix.pose.y))
        })
        .collect();
    print_errors("analytic (the map)", &analytic, &distance);
    for name in kinds {
        let k = kind(name)?;
        let started = std::time::Instant::now();
        let params = TrainParams::new(k, Approach::PerMarker)
            .theta(Theta::Sincos)
            .marker_set_hash(level.marker_set_hash());
        let m = Model::train(&params, &train).map_err(|e| e.to_string())?;
        let fit = started.elapsed().as_secs_f64();
        let p = m.predict(&test.features).map_err(|e| e.to_string())?;
        let errors: Vec<f64> = p
            .iter()
            .enumerate()
            .map(|(i, p)| error(i, p.0, p.1))
            .collect();
        print_errors(&format!("{name} (fit {fit:.1} s)"), &errors, &distance);
    }
    Ok(())
}

/// Median and 90th percentile (mm) of `errors` in each distance bin and over all.
fn print_errors(name: &str, errors: &[f64], distance: &[f64]) {
    let stats = |keep: &dyn Fn(f64) -> bool| {
        let mut e: Vec<f64> = errors
            .iter()
            .zip(distance)
            .filter(|(e, d)| e.is_finite() && keep(**d))
            .map(|(e, _)| *e)
            .collect();
        e.sort_by(f64::total_cmp);
        if e.is_empty() {
            return "none".to_string();
        }
        format!(
            "n {} median {:.1} p90 {:.1}",
            e.len(),
            1e3 * e[e.len() / 2],
            1e3 * e[e.len() * 9 / 10]
        )
    };
    let mut line = format!("{name:28}");
    for (lo, hi) in BINS {
        line += &format!(" | {lo}-{hi} m: {}", stats(&|d| d >= lo && d < hi));
    }
    line += &format!(" | all: {}", stats(&|_| true));
    println!("{line}");
}

fn write(args: &[String]) -> Result<(), String> {
    let level = level()?;
    let how = Ml2Training {
        kind: kind(&args[0])?,
        grid: number(&args[1], "GRID")?,
        headings: number(&args[2], "HEADINGS")?,
    };
    let started = std::time::Instant::now();
    let (mut m, rows, trained) = train_ml2(&level, &how, &|_| {}).map_err(|e| e.to_string())?;
    let seconds = started.elapsed().as_secs_f64();
    if args[3] == "0" {
        m.header.noise_by_distance = None;
    }
    // Under the default model's name and key: the store takes it as the default.
    m.header.inputs = Some(key::key(&level, &ML2_DEFAULT));
    let dir = PathBuf::from(&args[4]);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join(default_file_name(&level));
    m.save(&path).map_err(|e| e.to_string())?;
    let bytes = std::fs::metadata(&path).map_or(0, |f| f.len());
    println!(
        "{}: {:?} at {} m x {} headings, noise by distance {}: trained on {trained} of {rows} \
         views in {seconds:.1} s (with its dataset), {bytes} bytes",
        path.display(),
        how.kind,
        how.grid,
        how.headings,
        if m.header.noise_by_distance.is_some() {
            "kept"
        } else {
            "dropped"
        }
    );
    Ok(())
}
