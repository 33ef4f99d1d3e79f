//! Our regressors beside scikit-learn's on the same split of the same dataset: `rafsim bench rf`
//! and `rafsim bench mlp`. scikit-learn runs as a subprocess (`benches/sklearn_fit.py`, python3 with
//! scikit-learn and pandas); without it only ours is measured.

use crate::lab::paper::Evaluated;
use crate::ml::dataset::Dataset;

/// The models `bench` compares with scikit-learn's.
#[derive(Debug, Clone, Copy)]
pub enum Fitted {
    Rf,
    Mlp,
}

/// Why a comparison could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The dataset cannot be used.
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Failed(String),
}

/// Trains ours on `data`'s 85/15 split and, when `sklearn`, scikit-learn's on the same split
/// (`benches/sklearn_fit.py`, its progress on stderr); `out` gets the report line by line.
pub fn compare(
    data: &std::path::Path,
    seed: u64,
    which: Fitted,
    sklearn: bool,
    out: &mut dyn FnMut(String),
) -> Result<(), BenchError> {
    use crate::ml::model::ModelKind;
    let (kind, name, ours, arg) = match which {
        Fitted::Rf => (ModelKind::Rf, "RF", "rafsim (forest.rs)", "rf"),
        Fitted::Mlp => (ModelKind::Mlp, "MLP", "rafsim (mlp.rs)", "mlp"),
    };
    let (ds, e, train, test) = fit_ours(data, seed, kind, (name, ours), out)?;
    if !sklearn {
        out("  scikit-learn: not run (--no-sklearn)".to_string());
        return Ok(());
    }
    // scikit-learn on the same split, if available.
    let index: Vec<u64> = ds.images.iter().map(|i| i.index).collect();
    let result = run_sklearn(data, &index, (&train, &test), arg, out)?;
    match result {
        Ok(o) if o.status.success() => sklearn_lines(which, &o.stdout, e.train_s, out)?,
        Ok(o) => out(format!(
            "  scikit-learn: failed ({}; its message is above)",
            o.status
        )),
        Err(e) => out(format!("  scikit-learn: not run (python3: {e})")),
    }
    Ok(())
}

/// Ours on Table 2's split of `data`, its lines into `out` (`names`: the model's and the row's);
/// returns the dataset, our evaluation and the split (train, test).
fn fit_ours(
    data: &std::path::Path,
    seed: u64,
    kind: crate::ml::model::ModelKind,
    names: (&str, &str),
    out: &mut dyn FnMut(String),
) -> Result<(Dataset, Evaluated, Vec<usize>, Vec<usize>), BenchError> {
    use crate::lab::paper::table2;
    use crate::ml::dataset::split;
    let (name, ours) = names;
    let ds = Dataset::load(data).map_err(|e| BenchError::Input(e.to_string()))?;
    let d = ds.meta.layout.approach1_len();
    let hash = u64::from_str_radix(&ds.meta.marker_set_hash, 16).unwrap_or(0);
    let e = table2(&ds, hash, seed, &[kind])
        .map_err(|e| BenchError::Failed(e.to_string()))?
        .remove(0);
    // The split `table2` made, for scikit-learn.
    let (train, test) = split(ds.images.len(), seed);
    out(format!(
        "{name} approach 1 on {} ({} train / {} test images, {d} features), 2 cores",
        data.display(),
        train.len(),
        test.len()
    ));
    out(format!(
        "  {:<28} {:>10} {:>14} {:>9} {:>9} {:>9}",
        "", "train s", "response ms", "MAE x m", "MAE y m", "MAE θ °"
    ));
    out(format!(
        "  {:<28} {:>10.2} {:>14.4} {:>9.4} {:>9.4} {:>9.2}",
        ours, e.train_s, e.response_ms, e.m[0].mae, e.m[1].mae, e.m[2].mae
    ));
    if !e.note.is_empty() {
        out(format!("  rafsim: {}", e.note));
    }
    Ok((ds, e, train, test))
}

/// Runs `benches/sklearn_fit.py` on `data` with the split (train, test) of the images `index`
/// written to a temporary file; its stdout captured, its stderr to the terminal.
fn run_sklearn(
    data: &std::path::Path,
    index: &[u64],
    split: (&[usize], &[usize]),
    arg: &str,
    out: &mut dyn FnMut(String),
) -> Result<std::io::Result<std::process::Output>, BenchError> {
    let (train, test) = split;
    let split_json = format!(
        "{{\"train\": {:?}, \"test\": {:?}}}",
        train.iter().map(|&i| index[i]).collect::<Vec<_>>(),
        test.iter().map(|&i| index[i]).collect::<Vec<_>>()
    );
    let split_file = std::env::temp_dir().join(format!("rafsim-split-{}.json", std::process::id()));
    std::fs::write(&split_file, split_json).map_err(|e| BenchError::Failed(e.to_string()))?;
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/sklearn_fit.py");
    out(format!(
        "  scikit-learn: running {} (its progress below)",
        script.display()
    ));
    // stdout carries the result (one JSON line); stderr, its progress and any error, goes
    // straight to the terminal, so that a run of hours shows where it is.
    let result = std::process::Command::new("python3")
        .arg(&script)
        .arg(data)
        .arg(&split_file)
        .arg(arg)
        .stderr(std::process::Stdio::inherit())
        .output();
    let _ = std::fs::remove_file(&split_file);
    Ok(result)
}

/// scikit-learn's lines from its result (`stdout`, one JSON line), and the ratio of our
/// training time `train_s` to its.
fn sklearn_lines(
    which: Fitted,
    stdout: &[u8],
    train_s: f64,
    out: &mut dyn FnMut(String),
) -> Result<(), BenchError> {
    let v: serde_json::Value =
        serde_json::from_slice(stdout).map_err(|e| BenchError::Failed(e.to_string()))?;
    let g = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let gm = |k: &str| v["mae"][k].as_f64().unwrap_or(f64::NAN);
    out(format!(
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
    ));
    if let Some(per) = v["train_seconds_per_target"].as_object() {
        let parts: Vec<String> = ["x", "y", "theta_deg"]
            .iter()
            .filter_map(|k| Some(format!("{k} {:.2} s", per.get(*k)?.as_f64()?)))
            .collect();
        out(format!(
            "  scikit-learn train s per target: {}",
            parts.join(", ")
        ));
    }
    out(format!(
        "  ratio train time rafsim / scikit-learn: {:.2}x",
        train_s / g("train_seconds")
    ));
    Ok(())
}
