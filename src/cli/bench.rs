//! `rafsim bench`: benchmarks with a baseline run side by side.

use std::path::PathBuf;

use super::{CliResult, load_level};

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// RF (approach 1) training and response time on a dataset, beside scikit-learn's
    /// RandomForestRegressor (n_jobs = 2) on the same split of the same CSV, when python3 with
    /// scikit-learn is installed (`benches/sklearn_fit.py`).
    Rf {
        /// A dataset folder with images.csv (kind A or B).
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// MLP (approach 1) training and response time on a dataset, beside scikit-learn's
    /// MLPRegressor (its defaults, inputs and target standardised) on the same split.
    Mlp {
        /// A dataset folder with images.csv (kind A or B).
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Skip scikit-learn (it takes far longer than ours on a large dataset).
        #[arg(long)]
        no_sklearn: bool,
    },
    /// Detector parity and speed on the parity set: every backend built in, side by side.
    Vision {
        #[arg(long, default_value = "levels/robotatfactory4.ron")]
        level: PathBuf,
        /// Frames per imaging condition (6 conditions).
        #[arg(long, default_value_t = 90)]
        per_condition: usize,
    },
    /// Render time per frame: median over poses across the field, one core.
    Render {
        #[arg(long, default_value = "levels/robotatfactory4.ron")]
        level: PathBuf,
        /// Camera config instead of the level's.
        #[arg(long)]
        camera: Option<PathBuf>,
        #[arg(long, default_value_t = 120)]
        poses: usize,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
}

pub fn run(c: BenchCommand) -> CliResult {
    match c {
        BenchCommand::Rf { data, seed } => fit(&data, seed, Fitted::Rf, true),
        BenchCommand::Mlp {
            data,
            seed,
            no_sklearn,
        } => fit(&data, seed, Fitted::Mlp, !no_sklearn),
        BenchCommand::Vision {
            level,
            per_condition,
        } => {
            let l = load_level(&level)?;
            println!("{}", crate::bench::vision_report(&l, per_condition)?);
            Ok(())
        }
        BenchCommand::Render {
            level,
            camera,
            poses,
            repeats,
        } => {
            let mut l = load_level(&level)?;
            if let Some(p) = camera {
                l.camera = crate::camera::config_io::load(&p).map_err(super::CliError::input)?;
            }
            println!("{}", crate::bench::render(&l, poses, repeats));
            Ok(())
        }
    }
}

/// The models `bench` compares with scikit-learn's.
#[derive(Clone, Copy)]
enum Fitted {
    Rf,
    Mlp,
}

fn fit(data: &std::path::Path, seed: u64, which: Fitted, sklearn: bool) -> CliResult {
    use crate::ml::dataset::Dataset;
    use crate::ml::model::ModelKind;
    use crate::ml::paper::{split, table2};
    let (kind, name, ours, arg) = match which {
        Fitted::Rf => (ModelKind::Rf, "RF", "rafsim (forest.rs)", "rf"),
        Fitted::Mlp => (ModelKind::Mlp, "MLP", "rafsim (mlp.rs)", "mlp"),
    };
    let ds = Dataset::load(data).map_err(super::CliError::input)?;
    let d = ds.meta.layout.approach1_len();
    let hash = u64::from_str_radix(&ds.meta.marker_set_hash, 16).unwrap_or(0);
    let e = table2(&ds, hash, seed, &[kind])
        .map_err(super::CliError::failed)?
        .remove(0);
    // The split `table2` made, for scikit-learn.
    let (train, test) = split(ds.images.len(), seed);
    println!(
        "{name} approach 1 on {} ({} train / {} test images, {d} features), 2 cores",
        data.display(),
        train.len(),
        test.len()
    );
    println!(
        "  {:<28} {:>10} {:>14} {:>9} {:>9} {:>9}",
        "", "train s", "response ms", "MAE x m", "MAE y m", "MAE θ °"
    );
    println!(
        "  {:<28} {:>10.2} {:>14.4} {:>9.4} {:>9.4} {:>9.2}",
        ours, e.train_s, e.response_ms, e.m[0].mae, e.m[1].mae, e.m[2].mae
    );
    if !e.note.is_empty() {
        println!("  rafsim: {}", e.note);
    }
    if !sklearn {
        println!("  scikit-learn: not run (--no-sklearn)");
        return Ok(());
    }
    // scikit-learn on the same split, if available.
    let index: Vec<u64> = ds.images.iter().map(|i| i.index).collect();
    let split_json = format!(
        "{{\"train\": {:?}, \"test\": {:?}}}",
        train.iter().map(|&i| index[i]).collect::<Vec<_>>(),
        test.iter().map(|&i| index[i]).collect::<Vec<_>>()
    );
    let split_file = std::env::temp_dir().join(format!("rafsim-split-{}.json", std::process::id()));
    std::fs::write(&split_file, split_json).map_err(super::CliError::failed)?;
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/sklearn_fit.py");
    println!(
        "  scikit-learn: running {} (its progress below)",
        script.display()
    );
    // stdout carries the result (one JSON line); stderr, its progress and any error, goes
    // straight to the terminal, so that a run of hours shows where it is.
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(data)
        .arg(&split_file)
        .arg(arg)
        .stderr(std::process::Stdio::inherit())
        .output();
    let _ = std::fs::remove_file(&split_file);
    match out {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value =
                serde_json::from_slice(&o.stdout).map_err(super::CliError::failed)?;
            let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            let gm = |k: &str| v["mae"][k].as_f64().unwrap_or(f64::NAN);
            println!(
                "  {:<28} {:>10.2} {:>14.4} {:>9.4} {:>9.4} {:>9.2}",
                match which {
                    Fitted::Rf => "scikit-learn (n_jobs=2)",
                    Fitted::Mlp => "scikit-learn",
                },
                g("train_seconds"),
                g("response_ms_per_image"),
                gm("x"),
                gm("y"),
                gm("theta_deg")
            );
            if let Some(per) = v["train_seconds_per_target"].as_object() {
                let parts: Vec<String> = ["x", "y", "theta_deg"]
                    .iter()
                    .filter_map(|k| Some(format!("{k} {:.2} s", per.get(*k)?.as_f64()?)))
                    .collect();
                println!("  scikit-learn train s per target: {}", parts.join(", "));
            }
            println!(
                "  ratio train time rafsim / scikit-learn: {:.2}x",
                e.train_s / g("train_seconds")
            );
        }
        Ok(o) => println!(
            "  scikit-learn: failed ({}; its message is above)",
            o.status
        ),
        Err(e) => println!("  scikit-learn: not run (python3: {e})"),
    }
    Ok(())
}
