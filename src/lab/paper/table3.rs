//! Table 3: the random forest on approach 1's features of B1–B4 (ever finer grids around the
//! field's centre), beside the paper's.

use super::table2::{PAPER_T2, row_value, table2};
use super::{PaperError, Part, Report, Run, Scale, table};
use crate::ml::dataset::Kind;
use crate::ml::model::ModelKind;

/// The paper's Table 3 (RF on B1–B4: 10, 5, 2.5, 1 mm), by column: Table 2's first 12 rows, then
/// the image count. (Its NRMSE x at 5 mm is printed "0,045".)
const PAPER_T3: [[f64; 13]; 4] = [
    [
        0.005, 0.005, 2.04, 0.008, 0.007, 8.98, 0.073, 0.064, 0.025, 0.95, 0.95, 0.99, 8306.0,
    ],
    [
        0.003, 0.003, 2.35, 0.005, 0.005, 12.46, 0.045, 0.043, 0.035, 0.97, 0.98, 0.99, 33281.0,
    ],
    [
        0.002, 0.002, 2.01, 0.003, 0.003, 10.35, 0.030, 0.027, 0.029, 0.99, 0.99, 0.99, 113596.0,
    ],
    [
        0.001, 0.001, 2.21, 0.002, 0.002, 10.60, 0.018, 0.018, 0.029, 0.99, 0.99, 0.99, 655130.0,
    ],
];

/// Table 3's part of the report.
pub(super) fn section(run: &Run, report: &mut Report) -> Part {
    let (level, hash, cfg, log) = (run.level, run.hash, run.cfg, run.log);
    log("table 3: RF on B1..B4");
    let mut t3_ours = Vec::new();
    let mut t3_cols = Vec::new();
    let mut steps = Vec::new();
    for kind in [Kind::B1, Kind::B2, Kind::B3, Kind::B4] {
        let (b, _) = super::dataset(level, cfg, kind, log)?;
        let e = table2(&b, hash, cfg.seed, &[ModelKind::Rf])?.remove(0);
        t3_cols.push(format!("{kind:?} ({} mm)", b.meta.grid_m * 1000.0));
        steps.push(b.meta.grid_m);
        t3_ours.push(
            (0..12)
                .map(|r| row_value(&e, r))
                .chain([b.meta.images as f64])
                .collect::<Vec<f64>>(),
        );
    }
    let mut rows3: Vec<&str> = PAPER_T2[..12].iter().map(|r| r.0).collect();
    rows3.push("images");
    // The paper's columns are its 10, 5, 2.5 and 1 mm; at small scale our steps are 4× those,
    // so compare the trend (smaller steps, smaller errors in x and y; θ flat).
    let paper: Vec<Vec<f64>> = PAPER_T3.iter().map(|c| c.to_vec()).collect();
    let (md, csv) = table(
        "Table 3: RF, approach 1, on B1–B4 (15 % test split)",
        &rows3,
        &t3_cols,
        &t3_ours,
        Some(&paper),
    );
    let note = if cfg.scale == Scale::Full {
        "\nThe paper's columns are at the same steps (10, 5, 2.5, 1 mm); its image counts \
         (8,306 to 655,130) imply about the area of our 10 × 10 cm centre square.\n"
    } else {
        "\nThe paper's columns are at 10, 5, 2.5 and 1 mm, a quarter of this scale's steps: \
         compare the trend (smaller steps, smaller errors in x and y).\n"
    };
    let ours: Vec<(f64, f64, f64, f64)> = steps
        .iter()
        .zip(&t3_ours)
        .map(|(s, c)| (*s, c[0], c[1], c[2]))
        .collect();
    let paper: Vec<(f64, f64, f64, f64)> = [0.010, 0.005, 0.0025, 0.001]
        .iter()
        .zip(&PAPER_T3)
        .map(|(s, c)| (*s, c[0], c[1], c[2]))
        .collect();
    let png = super::figures::grid_step(&ours, &paper)
        .map_err(|e| PaperError::figure("grid_step.png", e))?;
    report.images.push(("grid_step.png".into(), png));
    report.files.push(("table3.csv".into(), csv));
    report.files.push(("table3.md".into(), md + note));
    Ok(())
}
