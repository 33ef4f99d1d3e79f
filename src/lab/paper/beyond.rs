//! Beyond the paper: the protocol it did not run. Approach 1 trained on A and tested on D
//! (positions never seen in training), θ also by (sin, cos); per-image means of the per-marker
//! estimates; and the EKFs (analytic, and ML approach 2 fused) along D's route. The per-marker
//! rows see each view's IPPE flip resolved, as the live localizers do.

use std::fmt::Write as _;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{PaperError, Part, Report, Run, analytic_mean, field_samples};
use crate::localization::flips::resolve_images;
use crate::localization::{
    Ekf, Flips, Localizer, LocalizerId, MarkerMap, MlMarkers, MlPerMarker, TickInput, average,
};
use crate::math::{Pose2, wrap_angle};
use crate::ml::dataset::{Dataset, Image, Rows, per_image, per_marker, split, theta_deg};
use crate::ml::metrics::{Metrics, metrics};
use crate::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

/// Simulated odometry increments along a pose sequence (the route's true motion plus slip).
fn odometry_along(route: &[Pose2], seed: u64) -> Vec<(f64, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0D0);
    let slip = Normal::new(0.0, 0.02).unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("valid"));
    route
        .windows(2)
        .map(|w| {
            let (dx, dy) = (w[1].x - w[0].x, w[1].y - w[0].y);
            let ds = dx.hypot(dy) * (1.0 + slip.sample(&mut rng));
            let dth = wrap_angle(w[1].theta - w[0].theta) * (1.0 + slip.sample(&mut rng));
            (ds, dth)
        })
        .collect()
}

/// Metrics of (estimate, truth) pose pairs: x, y, and θ in degrees, wrapped.
fn pose_metrics(pairs: &[(Pose2, Pose2)]) -> [Metrics; 3] {
    let (mut est, mut truth) = ([vec![], vec![], vec![]], [vec![], vec![], vec![]]);
    for (e, t) in pairs {
        for (k, (a, b)) in [(e.x, t.x), (e.y, t.y), (theta_deg(e), theta_deg(t))]
            .into_iter()
            .enumerate()
        {
            est[k].push(a);
            truth[k].push(b);
        }
    }
    [
        metrics(&truth[0], &est[0], false),
        metrics(&truth[1], &est[1], false),
        metrics(&truth[2], &est[2], true),
    ]
}

/// Runs a localizer along D and returns its metrics (x, y, θ wrapped).
fn along_route(loc: &mut dyn Localizer, d: &Dataset, seed: u64) -> [Metrics; 3] {
    let route: Vec<Pose2> = d.images.iter().map(|i| i.pose).collect();
    let odo = odometry_along(&route, seed);
    let mut pairs = Vec::with_capacity(d.images.len());
    for (k, im) in d.images.iter().enumerate() {
        let input = TickInput {
            odometry: if k == 0 { (0.0, 0.0) } else { odo[k - 1] }.into(),
            markers: Some(&im.markers),
        };
        loc.update(&input);
        if let Some(e) = loc.estimate() {
            pairs.push((e.pose, im.pose));
        }
    }
    pose_metrics(&pairs)
}

/// The "beyond the paper" part of the report.
pub(super) fn section(run: &Run, a: &Dataset, d: &Dataset, report: &mut Report) -> Part {
    (run.log)("honest protocol: approach 1 trained on A, tested on D; EKFs along D");
    let layout = &a.meta.layout;
    let on_a = per_image(&a.images, layout);
    let on_d = per_image(&d.images, layout);
    let mut rows = Honest {
        beyond: &mut report.beyond,
        md: String::from(
            "\n### Beyond the paper: trained on A, tested on D (positions never seen in training)\n\n| method | MAE x [m] | MAE y [m] | MAE θ [°] (wrapped) | RMSE x [m] | RMSE y [m] | RMSE θ [°] |\n|---|---|---|---|---|---|---|\n",
        ),
        csv: String::from("method,mae_x,mae_y,mae_theta_deg,rmse_x,rmse_y,rmse_theta_deg\n"),
    };
    let rf1_field = approach1_rows(run, &on_a, &on_d, &mut rows)?;
    // From here on as the live localizers do: each view's IPPE flip resolved (`Flips`).
    let flips = Flips::new(run.level);
    analytic_rows(run, d, rf1_field, &mut rows, &mut report.images)?;
    let (rf2_all, sigma) = approach2_rows(run, a, d, &flips, &mut rows)?;
    ekf_rows(run, d, &flips, rf2_all, sigma, &mut rows);
    let Honest {
        md: mut honest,
        csv: honest_csv,
        ..
    } = rows;
    honest.push_str(
        "\nApproach 1 is given the views as detected. Every row after it sees each view as the \
         live localizers do: its IPPE flip resolved against the camera's mount, implausible \
         views dropped (`localization::flips`; approach 2 trained on C so resolved).\n",
    );
    report.files.push(("honest.csv".into(), honest_csv));
    report.files.push(("beyond.md".into(), honest));
    Ok(())
}

/// The honest table as it is written, markdown and CSV; each row is also kept in the report.
struct Honest<'r> {
    beyond: &'r mut Vec<(String, [Metrics; 3])>,
    md: String,
    csv: String,
}

impl Honest<'_> {
    /// Adds one method's row.
    fn push(&mut self, name: &str, m: &[Metrics; 3]) {
        self.beyond.push((name.to_string(), *m));
        let _ = writeln!(
            self.md,
            "| {name} | {:.4} | {:.4} | {:.2} | {:.4} | {:.4} | {:.2} |",
            m[0].mae, m[1].mae, m[2].mae, m[0].rmse, m[1].rmse, m[2].rmse
        );
        let _ = writeln!(
            self.csv,
            "{name},{},{},{},{},{},{}",
            m[0].mae, m[1].mae, m[2].mae, m[0].rmse, m[1].rmse, m[2].rmse
        );
    }
}

/// The rows of RF approach 1 trained on A and tested on D, θ both ways; returns, per D image,
/// the heat maps' samples (truth x, truth y, position error) of θ by (sin, cos).
fn approach1_rows(
    run: &Run,
    on_a: &Rows,
    on_d: &Rows,
    rows: &mut Honest,
) -> Result<Vec<(f64, f64, f64)>, PaperError> {
    let mut rf1_field = Vec::new();
    // Both θ encodings; x's and y's forests are grown once for the two.
    let params = TrainParams::new(ModelKind::Rf, Approach::PerImage)
        .marker_set_hash(run.hash)
        .seed(run.cfg.seed);
    Model::train_each_theta(&params, on_a, &mut |m| {
        let theta = m.header.theta;
        let pred = m.predict(&on_d.features)?;
        if theta == Theta::Sincos {
            rf1_field = pred
                .iter()
                .zip(on_d.x.iter().zip(&on_d.y))
                .map(|(p, (&x, &y))| (x, y, (p.0 - x).hypot(p.1 - y)))
                .collect();
        }
        let col = |k: usize| {
            pred.iter()
                .map(|p| [p.0, p.1, p.2][k])
                .collect::<Vec<f64>>()
        };
        rows.push(
            &format!("RF approach 1, θ {theta:?}"),
            &[
                metrics(&on_d.x, &col(0), false),
                metrics(&on_d.y, &col(1), false),
                metrics(&on_d.theta_deg, &col(2), true),
            ],
        );
        Ok(())
    })?;
    Ok(rf1_field)
}

/// Metrics of the mean of `preds`' poses per image of D, against its true pose.
fn per_image_avg(d: &Dataset, preds: &dyn Fn(&Image) -> Vec<Pose2>) -> [Metrics; 3] {
    let pairs: Vec<(Pose2, Pose2)> = d
        .images
        .iter()
        .filter_map(|im| average(&preds(im)).map(|p| (p, im.pose)))
        .collect();
    pose_metrics(&pairs)
}

/// The analytic per-image row, and the per-image heat maps (approach 1's `rf1_field` beside the
/// analytic mean's) into `images`.
fn analytic_rows(
    run: &Run,
    d: &Dataset,
    rf1_field: Vec<(f64, f64, f64)>,
    rows: &mut Honest,
    images: &mut Vec<(String, Vec<u8>)>,
) -> Part {
    let level = run.level;
    let full_map = MarkerMap::new(level);
    rows.push(
        "analytic, per image (mean of markers)",
        &per_image_avg(d, &|im| analytic_mean(&full_map, im).into_iter().collect()),
    );
    let analytic_field = field_samples(d.images.iter(), |im| analytic_mean(&full_map, im));
    let png = super::figures::field(
        &[
            (
                "RF approach 1 (trained on A), θ by sin/cos".into(),
                rf1_field,
            ),
            (
                "analytic, mean of the image's markers".into(),
                analytic_field,
            ),
        ],
        level.level.floor.size,
        "per image of D",
    )
    .map_err(|e| PaperError::figure("field_error_per_image.png", e))?;
    images.push(("field_error_per_image.png".into(), png));
    Ok(())
}

/// Approach 2 trained on 85 % of C (resolved), its per-image row; returns the model and its
/// noise measured on the other 15 %, for the fused EKF.
fn approach2_rows(
    run: &Run,
    a: &Dataset,
    d: &Dataset,
    flips: &Flips,
    rows: &mut Honest,
) -> Result<(Model, [f64; 3]), PaperError> {
    let cfg = run.cfg;
    let on_c = per_marker(&resolve_images(flips, &a.images).0, &|_| true);
    let (tr, va) = split(on_c.len(), cfg.seed);
    let params = TrainParams::new(ModelKind::Rf, Approach::PerMarker)
        .marker_set_hash(run.hash)
        .seed(cfg.seed);
    let mut rf2_all = Model::train(&params, &on_c.subset(&tr))?;
    let sigma = rf2_all.measure_residuals(&on_c.subset(&va))?;
    rows.push(
        "RF approach 2 (85 % of C), per image (mean of markers)",
        &per_image_avg(d, &|im| {
            MlPerMarker::per_marker(&rf2_all, &flips.resolve_all(&im.markers))
        }),
    );
    Ok((rf2_all, sigma))
}

/// The rows of the EKFs along D: analytic, and approach 2 (`rf2_all`, noise `sigma`) fused.
fn ekf_rows(
    run: &Run,
    d: &Dataset,
    flips: &Flips,
    rf2_all: Model,
    sigma: [f64; 3],
    rows: &mut Honest,
) {
    let (level, cfg) = (run.level, run.cfg);
    let start = d.images.first().map(|i| i.pose);
    let mut ekf_a = Ekf::new(LocalizerId::AnalyticEkf, MarkerMap::new(level), start);
    rows.push(
        "analytic EKF along D (odometry + markers)",
        &along_route(&mut ekf_a, d, cfg.seed),
    );
    let mut ekf_ml = Ekf::new(
        LocalizerId::Ml2Ekf,
        MlMarkers {
            model: std::sync::Arc::new(rf2_all),
            sigma,
            flips: Some(flips.clone()),
        },
        start,
    );
    rows.push(
        &format!(
            "RF approach 2 fused in the EKF along D (noise from held-out residuals: {:.0} mm, {:.0} mm, {:.1}°)",
            sigma[0] * 1e3,
            sigma[1] * 1e3,
            sigma[2].to_degrees()
        ),
        &along_route(&mut ekf_ml, d, cfg.seed),
    );
}
