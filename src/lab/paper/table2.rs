//! Table 2: every model on approach 1's features of dataset A (85/15 split), beside the paper's.
//! A run of some models keeps the other columns from the folder's earlier `table2.csv`.

use std::fmt::Write as _;
use std::path::Path;

use super::{Evaluated, PaperError, Part, Report, Run, table, train_eval};
use crate::ml::dataset::{Dataset, per_image, split};
use crate::ml::model::{Approach, ModelKind, TrainParams};

/// The paper's Table 2 values (Baseline, GB, KNR, MLP, RF), by row.
pub(super) const PAPER_T2: &[(&str, [f64; 5])] = &[
    ("MAE x [m]", [0.336, 0.099, 0.025, 0.015, 0.007]),
    ("MAE y [m]", [0.200, 0.084, 0.024, 0.014, 0.006]),
    ("MAE θ [°]", [92.41, 26.92, 6.55, 9.34, 3.05]),
    ("RMSE x [m]", [0.418, 0.133, 0.041, 0.022, 0.014]),
    ("RMSE y [m]", [0.226, 0.109, 0.041, 0.021, 0.015]),
    ("RMSE θ [°]", [105.99, 37.85, 19.40, 21.80, 11.24]),
    ("NRMSE x", [0.303, 0.096, 0.030, 0.016, 0.010]),
    ("NRMSE y", [0.310, 0.149, 0.056, 0.030, 0.019]),
    ("NRMSE θ", [0.294, 0.105, 0.054, 0.061, 0.031]),
    ("R² x", [0.00, 0.90, 0.99, 0.99, 0.99]),
    ("R² y", [0.00, 0.77, 0.97, 0.99, 0.99]),
    ("R² θ", [0.00, 0.87, 0.97, 0.96, 0.99]),
    (
        "Training time [s]",
        [f64::NAN, 3302.0, 28.0, 1812.0, 15433.0],
    ),
    ("Response time [ms]", [f64::NAN, 0.08, 4.16, 0.12, 0.46]),
];

/// Under Table 2: how its θ is scored.
const T2_NOTE: &str = "\nθ is the paper's protocol here: one regressor of θ in [0°, 360°), scored \
    unwrapped (a 1° error across 0° counts as 359°). Wrapped heading errors, and θ by sin/cos: \
    `beyond.md`.\n";

/// Table 2's columns, in the paper's order (`PAPER_T2`'s).
pub(super) const T2_COLS: [&str; 5] = ["Baseline", "GB", "KNR", "MLP", "RF"];

/// Table 2 as markdown and CSV from its columns (any subset of `T2_COLS`, put in the paper's
/// order), each beside the paper's; `kept` names the columns that came from an earlier run.
pub(super) fn table2_files(cols: &[(String, Vec<f64>)], kept: &[String]) -> (String, String) {
    let mut cols: Vec<&(String, Vec<f64>)> = cols.iter().collect();
    cols.sort_by_key(|(n, _)| T2_COLS.iter().position(|c| c == n));
    let rows: Vec<&str> = PAPER_T2.iter().map(|r| r.0).collect();
    let names: Vec<String> = cols.iter().map(|(n, _)| n.clone()).collect();
    let ours: Vec<Vec<f64>> = cols.iter().map(|(_, v)| v.clone()).collect();
    let paper: Vec<Vec<f64>> = cols
        .iter()
        .map(|(n, _)| {
            let i = T2_COLS.iter().position(|c| c == n).unwrap_or(0);
            PAPER_T2.iter().map(|r| r.1[i]).collect()
        })
        .collect();
    let (mut md, csv) = table(
        "Table 2: approach 1 on dataset A (15 % test split)",
        &rows,
        &names,
        &ours,
        Some(&paper),
    );
    md.push_str(T2_NOTE);
    if !kept.is_empty() {
        let _ = writeln!(
            md,
            "\n{} from an earlier run into this folder (this run trained the others; RUN.md says \
             when each was made).",
            kept.join(", ")
        );
    }
    (md, csv)
}

/// The columns of a Table 2 CSV written by [`table2_files`]: ours only, by name.
pub(super) fn read_table2_csv(path: &Path) -> Result<Vec<(String, Vec<f64>)>, PaperError> {
    let bad = |place: String, what: String| {
        PaperError::Input(format!("{}{place}: {what}", path.display()))
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(String::new(), e.to_string()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad(String::new(), "empty".into()))?
        .split(',')
        .collect();
    if header.first() != Some(&"metric") {
        return Err(bad(
            ":1".into(),
            "a Table 2 CSV starts with \"metric\"".into(),
        ));
    }
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let mut at = Vec::new();
    for (i, h) in header.iter().enumerate().skip(1) {
        if T2_COLS.contains(h) {
            cols.push((h.to_string(), Vec::new()));
            at.push(i);
        } else if !h.ends_with(" (paper)") {
            return Err(bad(":1".into(), format!("unknown column {h:?}")));
        }
    }
    for (r, want) in PAPER_T2.iter().map(|r| r.0).enumerate() {
        let at_line = format!(":{}", r + 2);
        let line = lines
            .next()
            .ok_or_else(|| bad(at_line.clone(), format!("missing row {want:?}")))?;
        let cells: Vec<&str> = line.split(',').collect();
        if cells.first() != Some(&want) || cells.len() != header.len() {
            return Err(bad(
                at_line,
                format!("expected row {want:?} with {} cells", header.len()),
            ));
        }
        for ((name, values), &i) in cols.iter_mut().zip(&at) {
            let v = cells[i]
                .parse::<f64>()
                .map_err(|e| bad(at_line.clone(), format!("{name}: {:?}: {e}", cells[i])))?;
            values.push(v);
        }
    }
    Ok(cols)
}

pub(super) fn row_value(e: &Evaluated, row: usize) -> f64 {
    let t = row % 3;
    match row {
        0..=2 => e.m[t].mae,
        3..=5 => e.m[t].rmse,
        6..=8 => e.m[t].nrmse,
        9..=11 => e.m[t].r2,
        12 => e.train_s,
        _ => e.response_ms,
    }
}

/// Every model of `models`, approach 1, on `a`'s 15 % split.
pub fn table2(
    a: &Dataset,
    hash: u64,
    seed: u64,
    models: &[ModelKind],
) -> Result<Vec<Evaluated>, PaperError> {
    let rows = per_image(&a.images, &a.meta.layout);
    let (train, test) = split(rows.len(), seed);
    models
        .iter()
        .map(|&k| {
            let params = TrainParams::new(k, Approach::PerImage)
                .marker_set_hash(hash)
                .seed(seed);
            train_eval(&params, &rows, &train, &test)
        })
        .collect()
}

/// Table 2's part of the report.
pub(super) fn section(run: &Run, a: &Dataset, report: &mut Report) -> Part {
    let Run { hash, cfg, log, .. } = *run;
    log(&format!("table 2: training {:?} on A (85/15)", cfg.models));
    let t2 = table2(a, hash, cfg.seed, &cfg.models)?;
    for e in t2.iter().filter(|e| !e.note.is_empty()) {
        log(&format!("table 2: {}: {}", e.name, e.note));
    }
    // The paper's column of each model (`ModelKind::PAPER` is in `T2_COLS`'s order).
    let names = |k: &ModelKind| ModelKind::PAPER.iter().position(|p| p == k).unwrap_or(0);
    let rows = PAPER_T2.len();
    report.table2_cols = cfg
        .models
        .iter()
        .zip(&t2)
        .map(|(k, e)| {
            let values = (0..rows).map(|r| row_value(e, r)).collect();
            (T2_COLS[names(k)].to_string(), values)
        })
        .collect();
    report.table2 = t2;
    let (md, csv) = table2_files(&report.table2_cols, &[]);
    report.files.push(("table2.csv".into(), csv));
    report.files.push(("table2.md".into(), md));
    if let Some(rf) = cfg.models.iter().position(|k| *k == ModelKind::Rf) {
        let png = field_figure(run, a, &report.table2[rf])
            .map_err(|e| PaperError::figure("field_error_a.png", e))?;
        report.images.push(("field_error_a.png".into(), png));
    }
    Ok(())
}

/// Where on the field RF approach 1 is weak, and the analytic pose beside it: the mean position
/// error per cell over A's held-out images (Table 2's test split, spread over the whole field).
fn field_figure(run: &Run, a: &Dataset, rf: &Evaluated) -> Result<Vec<u8>, String> {
    let (_, test) = split(a.images.len(), run.cfg.seed);
    let images: Vec<&crate::ml::dataset::Image> = test.iter().map(|&i| &a.images[i]).collect();
    let rf_samples = images
        .iter()
        .zip(&rf.predictions)
        .map(|(im, p)| {
            (
                im.pose.x,
                im.pose.y,
                (p.0 - im.pose.x).hypot(p.1 - im.pose.y),
            )
        })
        .collect();
    let map = crate::localization::MarkerMap::new(run.level);
    let analytic = super::field_samples(images.into_iter(), |im| super::analytic_mean(&map, im));
    super::figures::field(
        &[
            ("RF approach 1 (Table 2, θ in degrees)".into(), rf_samples),
            (
                "analytic, mean of the image's markers (flips resolved)".into(),
                analytic,
            ),
        ],
        run.level.level.floor.size,
        "A's held-out images (Table 2's test split)",
    )
}

#[cfg(test)]
mod tests {
    use super::super::write;
    use super::*;

    fn report(cols: Vec<(String, Vec<f64>)>) -> Report {
        let (md, csv) = table2_files(&cols, &[]);
        Report {
            files: vec![("table2.csv".into(), csv), ("table2.md".into(), md)],
            table2: Vec::new(),
            table2_cols: cols,
            ..Report::default()
        }
    }

    fn col(name: &str, v: f64) -> (String, Vec<f64>) {
        (
            name.into(),
            (0..PAPER_T2.len()).map(|r| v + r as f64).collect(),
        )
    }

    #[test]
    fn a_run_of_some_models_keeps_the_other_columns_of_table_2() {
        let dir = crate::io::TempDir::new().unwrap();
        write(
            &report(vec![col("RF", 0.5), col("Baseline", 10.0)]),
            dir.path(),
        )
        .unwrap();
        write(&report(vec![col("MLP", 0.25), col("RF", 0.75)]), dir.path()).unwrap();
        let cols = read_table2_csv(&dir.path().join("table2.csv")).unwrap();
        let names: Vec<&str> = cols.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["Baseline", "MLP", "RF"]);
        assert_eq!(cols[0].1, col("Baseline", 10.0).1, "kept exactly");
        assert_eq!(cols[1].1, col("MLP", 0.25).1);
        assert_eq!(cols[2].1, col("RF", 0.75).1, "replaced by this run's");
        let md = std::fs::read_to_string(dir.path().join("table2.md")).unwrap();
        assert!(md.contains("Baseline from an earlier run"), "{md}");
        let readme = std::fs::read_to_string(dir.path().join("README.md")).unwrap();
        assert!(readme.contains("| MLP | MLP (paper) | RF |"), "{readme}");
    }

    #[test]
    fn a_bad_earlier_table_2_is_an_error_naming_file_and_line() {
        let dir = crate::io::TempDir::new().unwrap();
        write(&report(vec![col("RF", 0.5)]), dir.path()).unwrap();
        let path = dir.path().join("table2.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replacen(",0.5,", ",zero,", 1)).unwrap();
        let e = write(&report(vec![col("MLP", 0.25)]), dir.path()).unwrap_err();
        assert!(e.to_string().contains("table2.csv:2: RF"), "{e}");
        // Nothing was written over.
        assert!(std::fs::read_to_string(&path).unwrap().contains(",zero,"));
        std::fs::write(&path, "metric,XGB\n").unwrap();
        let e = write(&report(vec![col("MLP", 0.25)]), dir.path()).unwrap_err();
        assert!(
            e.to_string()
                .contains("table2.csv:1: unknown column \"XGB\""),
            "{e}"
        );
    }
}
