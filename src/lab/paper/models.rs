//! Beyond the paper's models: smartcore's ridge, lasso, decision tree and SVR
//! ([`crate::ml::extra`]) on Table 2's protocol (approach 1 on A, the same 85/15 split), beside
//! our baseline and random forest trained again on that split. θ by (sin, cos), scored wrapped,
//! so that no row carries the 0°/360° seam (Table 2's θ keeps the paper's unwrapped degrees).

use std::fmt::Write as _;

use super::{Part, Report, Run, train_eval};
use crate::ml::dataset::{Dataset, at_most, per_image, split};
use crate::ml::extra::SVR_MAX_ROWS;
use crate::ml::model::{Approach, ModelKind, Theta, TrainParams};

/// The table's rows, in order: the two references, then smartcore's.
const ROWS: [(ModelKind, &str); 6] = [
    (ModelKind::Baseline, "baseline (mean; rafsim)"),
    (ModelKind::Rf, "random forest (rafsim, the paper's best)"),
    (ModelKind::Ridge, "ridge regression (smartcore, α 1)"),
    (ModelKind::Lasso, "lasso (smartcore, α 0.01)"),
    (
        ModelKind::Tree,
        "decision tree (smartcore, grown until pure)",
    ),
    (ModelKind::Svr, "ε-SVR, RBF kernel (smartcore)"),
];

/// The "beyond the paper's models" part of the report.
pub(super) fn section(run: &Run, a: &Dataset, report: &mut Report) -> Part {
    let Run { hash, cfg, log, .. } = *run;
    let rows = per_image(&a.images, &a.meta.layout);
    let (train, test) = split(rows.len(), cfg.seed);
    let mut md = String::from(
        "\n### Beyond the paper's models: smartcore's regressors on Table 2's protocol\n\n\
         Approach 1 on A, the same 85/15 split as Table 2; θ by (sin, cos), errors wrapped.\n\n\
         | model | MAE x [m] | MAE y [m] | MAE θ [°] | RMSE x [m] | RMSE y [m] | RMSE θ [°] | R² x | R² y | training rows | training [s] | response [ms] |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut csv = String::from(
        "model,mae_x,mae_y,mae_theta_deg,rmse_x,rmse_y,rmse_theta_deg,r2_x,r2_y,train_rows,train_s,response_ms\n",
    );
    for (kind, name) in ROWS {
        let fit_on = if kind == ModelKind::Svr {
            at_most(&train, SVR_MAX_ROWS, cfg.seed)
        } else {
            train.clone()
        };
        log(&format!(
            "models beyond the paper: {name} on {} rows",
            fit_on.len()
        ));
        let params = TrainParams::new(kind, Approach::PerImage)
            .theta(Theta::Sincos)
            .marker_set_hash(hash)
            .seed(cfg.seed);
        let e = train_eval(&params, &rows, &fit_on, &test)?;
        let m = &e.m;
        report.models.push((name.to_string(), *m));
        let values = [
            m[0].mae, m[1].mae, m[2].mae, m[0].rmse, m[1].rmse, m[2].rmse, m[0].r2, m[1].r2,
        ];
        // Metres to 4 places, degrees to 2, R² to 3.
        let digits = [4, 4, 2, 4, 4, 2, 3, 3];
        let cells: Vec<String> = values
            .iter()
            .zip(digits)
            .map(|(v, d)| format!("{v:.d$}"))
            .collect();
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {:.2} | {:.4} |",
            cells.join(" | "),
            fit_on.len(),
            e.train_s,
            e.response_ms
        );
        let raw: Vec<String> = values.iter().map(f64::to_string).collect();
        let _ = writeln!(
            csv,
            "{name},{},{},{},{}",
            raw.join(","),
            fit_on.len(),
            e.train_s,
            e.response_ms
        );
    }
    let _ = write!(
        md,
        "\nTested on the same {} held-out images. The linear models and the SVR see standardised \
         features and targets (`ml::extra`). The SVR is trained on {} of the {} training images \
         (a seeded random subset): its training is quadratic in the rows. `rafsim train --model \
         ridge|lasso|tree|svr` trains any of them.\n",
        test.len(),
        train.len().min(SVR_MAX_ROWS),
        train.len()
    );
    report.files.push(("models.md".into(), md));
    report.files.push(("models.csv".into(), csv));
    Ok(())
}
