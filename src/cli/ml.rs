//! `rafsim dataset`, `dataset merge`, `train`, `eval`, `paper`: the paper's pipeline.

use std::path::PathBuf;

use super::{CliError, CliResult, load_level};
use crate::lab::paper::{self, Scale};
use crate::ml::dataset::{Dataset, Kind, Spec};
use crate::ml::dataset::{Rows, per_image, per_marker};
use crate::ml::metrics::metrics;
use crate::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct DatasetArgs {
    #[command(subcommand)]
    pub merge: Option<DatasetCommand>,
    #[arg(long)]
    pub level: Option<PathBuf>,
    #[arg(long, value_enum)]
    pub kind: Option<Kind>,
    /// Grid step (m) for A and C.
    #[arg(long, default_value_t = 0.01)]
    pub grid: f64,
    /// Headings per position.
    #[arg(long, default_value_t = 63)]
    pub headings: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// This machine's share: K/N. Without it, a Slurm array task or a Kubernetes Indexed Job
    /// says (docs/scale-out.md); else all of it.
    #[arg(long)]
    pub shard: Option<String>,
    /// Images on D's route.
    #[arg(long, default_value_t = 500)]
    pub route_images: usize,
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(clap::Subcommand, Debug)]
pub enum DatasetCommand {
    /// Join shards into one dataset (the same files as an unsharded run).
    Merge {
        #[arg(long)]
        out: PathBuf,
        shards: Vec<PathBuf>,
    },
}

pub fn dataset(a: DatasetArgs) -> CliResult {
    if let Some(DatasetCommand::Merge { out, shards }) = a.merge {
        let parts: Result<Vec<Dataset>, _> = shards.iter().map(|p| Dataset::load(p)).collect();
        let merged = Dataset::merge(parts.map_err(CliError::input)?).map_err(CliError::input)?;
        merged
            .save(&out)
            .map_err(|e| CliError::failed(format!("{}: {e}", out.display())))?;
        println!(
            "{}: merged {} shards: {} images",
            out.display(),
            shards.len(),
            merged.meta.images
        );
        return Ok(());
    }
    let (Some(level), Some(kind), Some(out)) = (a.level, a.kind, a.out) else {
        return Err(CliError::input(
            "dataset needs --level, --kind and --out (or `dataset merge`)",
        ));
    };
    let level = load_level(&level)?;
    if !(a.grid > 0.0 && a.grid <= 1.0) || a.headings == 0 {
        return Err(CliError::input(
            "--grid must be in (0, 1] m and --headings at least 1",
        ));
    }
    let spec = Spec {
        kind,
        grid: a.grid,
        headings: a.headings,
        seed: a.seed,
        shard: super::shard::resolve(a.shard.as_deref(), &|k| std::env::var(k).ok())?,
        route_images: a.route_images,
        b_step_factor: 1.0,
    };
    // Bounded work: the paper's dataset A is 763,075 poses; refuse more than a few times that
    // before any image is rendered (the count is cheap: poses only).
    const MAX_POSES: u64 = 5_000_000;
    let cells =
        (level.level.floor.size.0 / a.grid).ceil() * (level.level.floor.size.1 / a.grid).ceil();
    if cells * f64::from(a.headings) > MAX_POSES as f64 * 4.0 {
        return Err(CliError::input(format!(
            "--grid {} x --headings {} makes far more than {MAX_POSES} poses: use a coarser grid or fewer headings",
            a.grid, a.headings
        )));
    }
    let total = crate::ml::dataset::poses(&level, &spec).len() as u64;
    if total > MAX_POSES {
        return Err(CliError::input(format!(
            "{total} poses is more than {MAX_POSES}: use a coarser --grid or fewer --headings (or shards of a smaller spec)"
        )));
    }
    let (k, n) = spec.shard;
    let mine = (total + u64::from(n) - u64::from(k)) / u64::from(n);
    let bar = indicatif::ProgressBar::new(mine);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} images, {eta} left")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message(format!("dataset {kind:?}"));
    let start = std::time::Instant::now();
    let (ds, resumed) = crate::ml::dataset::generate_resumable(
        &level,
        &spec,
        &out,
        crate::ml::dataset::CHUNK_POSES,
        &|d| bar.set_position(d),
    )
    .map_err(|e| CliError::failed(e.to_string()))?;
    bar.finish_and_clear();
    if resumed > 0 {
        println!(
            "{}: went on from an interrupted run: {resumed} of {mine} poses read back from {}",
            out.display(),
            out.join(".partial").display()
        );
    }
    println!(
        "{}: {:?}, {} poses, {} images kept ({} with no marker dropped), {} marker observations, {:.1} s",
        out.display(),
        kind,
        ds.meta.poses,
        ds.meta.images,
        ds.meta.rejected_images,
        ds.meta.observations,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[arg(long)]
    pub data: PathBuf,
    /// 1: per image (49 x 7 matrix); 2: per marker (id, rvec, tvec).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub approach: u8,
    #[arg(long, value_enum)]
    pub model: ModelKind,
    #[arg(long, value_enum, default_value_t = Theta::Deg)]
    pub theta: Theta,
    /// Seed of the training algorithm and of the held-out split.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Per cent of the rows held out from training (the paper's 15 %), recorded in the model
    /// file so that `eval` scores them; 0 trains on every row.
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u32).range(0..=90))]
    pub holdout: u32,
    #[arg(long)]
    pub out: PathBuf,
}

fn rows(ds: &Dataset, approach: u8) -> Rows {
    if approach == 1 {
        per_image(&ds.images, &ds.meta.layout)
    } else {
        per_marker(&ds.images, &|_| true)
    }
}

fn hash_of(ds: &Dataset) -> Result<u64, CliError> {
    u64::from_str_radix(&ds.meta.marker_set_hash, 16)
        .map_err(|_| CliError::input("meta.json: bad marker_set_hash"))
}

pub fn train(a: TrainArgs) -> CliResult {
    let ds = Dataset::load(&a.data).map_err(CliError::input)?;
    let rows = rows(&ds, a.approach);
    let approach = if a.approach == 1 {
        Approach::PerImage
    } else {
        Approach::PerMarker
    };
    let params = TrainParams::new(a.model, approach)
        .theta(a.theta)
        .marker_set_hash(hash_of(&ds)?)
        .seed(a.seed);
    let (train_idx, test_idx) = if a.holdout > 0 {
        crate::ml::dataset::split_percent(rows.len(), a.seed, a.holdout)
    } else {
        ((0..rows.len()).collect(), Vec::new())
    };
    if train_idx.is_empty() {
        return Err(CliError::input(format!(
            "{}: {} rows leave none to train on after the {} % held out",
            a.data.display(),
            rows.len(),
            a.holdout
        )));
    }
    if a.model == ModelKind::Svr && train_idx.len() > crate::ml::extra::SVR_MAX_ROWS {
        return Err(CliError::input(format!(
            "{}: {} training rows; svr trains in time quadratic in the rows and takes at most {} \
             (a coarser dataset, e.g. --grid 0.1 --headings 8, or another model)",
            a.data.display(),
            train_idx.len(),
            crate::ml::extra::SVR_MAX_ROWS
        )));
    }
    // What training refuses is the data's fault (too few rows for the model, say): exit 2.
    let mut m = Model::train(&params, &rows.subset(&train_idx))
        .map_err(|e| CliError::input(format!("{}: {e}", a.data.display())))?;
    if a.holdout > 0 {
        m.header.holdout = Some(crate::ml::model::Holdout {
            dataset: ds.meta.observations_fnv.clone().unwrap_or_default(),
            rows: rows.len(),
            seed: a.seed,
            percent: a.holdout,
            held_out: test_idx.len(),
            index_fnv: crate::ml::model::Holdout::index_fnv_of(&test_idx),
        });
    }
    m.save(&a.out).map_err(CliError::failed)?;
    let note = m.training_note();
    println!(
        "{}: {:?} approach {} θ {:?}, {} of {} rows x {} features ({} held out for eval), trained in {:.2} s{}",
        a.out.display(),
        a.model,
        a.approach,
        a.theta,
        train_idx.len(),
        rows.len(),
        rows.width,
        test_idx.len(),
        m.header.train_seconds,
        if note.is_empty() {
            String::new()
        } else {
            format!("; {note}")
        }
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[arg(long)]
    pub model: PathBuf,
    #[arg(long)]
    pub data: PathBuf,
    /// Score every row, even of the dataset the model was trained on.
    #[arg(long)]
    pub all: bool,
    /// Write each scored row's truth and prediction here (CSV).
    #[arg(long)]
    pub predictions: Option<PathBuf>,
}

/// Which rows `eval` scores, and how to say so.
fn rows_to_score(model: &Model, ds: &Dataset, n: usize, all: bool) -> (Vec<usize>, String) {
    let every = || (0..n).collect::<Vec<usize>>();
    let same = |h: &crate::ml::model::Holdout| {
        ds.meta.observations_fnv.as_deref() == Some(h.dataset.as_str()) && h.rows == n
    };
    match &model.header.holdout {
        Some(h) if same(h) && !all => {
            let (_, test) = crate::ml::dataset::split_percent(n, h.seed, h.percent);
            if crate::ml::model::Holdout::index_fnv_of(&test) == h.index_fnv {
                let what = format!(
                    "the {} rows held out from training ({} %)",
                    test.len(),
                    h.percent
                );
                (test, what)
            } else {
                (
                    every(),
                    format!("all {n} rows (the recorded held-out split could not be rebuilt)"),
                )
            }
        }
        Some(h) if same(h) => (
            every(),
            format!("all {n} rows (--all: training rows included)"),
        ),
        None if ds.meta.observations_fnv.is_some() && model.header.train_rows == n => (
            every(),
            format!("all {n} rows (the model was trained on every row: these are training scores)"),
        ),
        _ => (every(), format!("all {n} rows")),
    }
}

pub fn eval(a: EvalArgs) -> CliResult {
    let ds = Dataset::load(&a.data).map_err(CliError::input)?;
    let model = Model::load(&a.model, Some(hash_of(&ds)?)).map_err(CliError::input)?;
    let approach = if model.header.approach == Approach::PerImage {
        1
    } else {
        2
    };
    let rows = rows(&ds, approach);
    if model.header.n_features != rows.width {
        return Err(CliError::input(format!(
            "{}: the model takes rows of {} features; {} has rows of {}",
            a.model.display(),
            model.header.n_features,
            a.data.display(),
            rows.width
        )));
    }
    let (scored, what) = rows_to_score(&model, &ds, rows.len(), a.all);
    let rows = rows.subset(&scored);
    let start = std::time::Instant::now();
    let pred = model.predict(&rows.features).map_err(CliError::input)?;
    if pred.len() != rows.len() {
        return Err(CliError::failed(format!(
            "{} predictions for {} rows",
            pred.len(),
            rows.len()
        )));
    }
    let per = start.elapsed().as_secs_f64() * 1e3 / pred.len().max(1) as f64;
    let col = |k: usize| {
        pred.iter()
            .map(|p| [p.0, p.1, p.2][k])
            .collect::<Vec<f64>>()
    };
    println!(
        "{} on {}: scored {what}",
        a.model.display(),
        a.data.display(),
    );
    if let Some(path) = &a.predictions {
        let mut csv = String::from("row,x,y,theta_deg,x_pred,y_pred,theta_pred_deg\n");
        for (k, p) in pred.iter().enumerate() {
            csv += &format!(
                "{},{},{},{},{},{},{}\n",
                scored[k], rows.x[k], rows.y[k], rows.theta_deg[k], p.0, p.1, p.2
            );
        }
        super::write_file(path, csv.as_bytes())?;
    }
    println!("  target       MAE       RMSE      NRMSE     R2        rel.err%");
    // θ errors wrapped to [-180°, 180°); a θ-in-degrees model also gets the paper's protocol
    // (unwrapped: 1° across 0° counts as 359°) on a line of its own, for the paper's tables.
    let mut targets = vec![
        ("x [m]", &rows.x, 0, false),
        ("y [m]", &rows.y, 1, false),
        ("theta [deg]", &rows.theta_deg, 2, true),
    ];
    if model.header.theta == Theta::Deg {
        targets.push(("theta unwrapped (paper)", &rows.theta_deg, 2, false));
    }
    for (name, truth, k, wrap) in targets {
        let m = metrics(truth, &col(k), wrap);
        println!(
            "  {name:<12} {:<9.4} {:<9.4} {:<9.4} {:<9.4} {:.2}",
            m.mae, m.rmse, m.nrmse, m.r2, m.rel_error_pct
        );
    }
    println!(
        "  training time {:.2} s; response time {:.4} ms per row",
        model.header.train_seconds, per
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct PaperArgs {
    #[arg(long, default_value = "levels/robotatfactory4.ron")]
    pub level: PathBuf,
    #[arg(long, value_enum, default_value_t = Scale::Small)]
    pub scale: Scale,
    #[arg(long, default_value = "docs/results")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Keep datasets here: read one with the same spec, save one generated (shards merged with
    /// `dataset merge` into DIR/A etc. are read too).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Only these parts (default: all).
    #[arg(long = "table", value_enum)]
    pub tables: Vec<paper::Section>,
    /// Table 2's models (default: all five).
    #[arg(long = "model", value_enum)]
    pub models: Vec<ModelKind>,
}

pub fn paper(a: PaperArgs) -> CliResult {
    let level = load_level(&a.level)?;
    let start = std::time::Instant::now();
    let mut cfg = paper::Config::new(a.scale, a.seed);
    cfg.data = a.data;
    if !a.tables.is_empty() {
        cfg.sections = a.tables;
    }
    if let Some(k) = a.models.iter().find(|k| !k.in_paper()) {
        return Err(CliError::input(format!(
            "--model {}: Table 2 has the paper's five models (baseline, gb, knn, mlp, rf); \
             smartcore's ridge, lasso, tree and svr are in `--table models`",
            format!("{k:?}").to_lowercase()
        )));
    }
    if !a.models.is_empty() {
        cfg.models = a.models;
    }
    let report = paper::run(&level, &cfg, &|s| {
        eprintln!("[{:7.1} s] {s}", start.elapsed().as_secs_f64())
    })
    .map_err(CliError::failed)?;
    let out = a.out.join(match a.scale {
        Scale::Small => "small",
        Scale::Full => "full",
    });
    paper::write(&report, &out).map_err(CliError::failed)?;
    println!(
        "{}: tables written in {:.1} s",
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
