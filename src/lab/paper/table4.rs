//! Table 4: per marker on dataset D's floor markers, the analytic pose (known marker map) against
//! the random forest on approach 2 trained on all of C, beside the paper's (its protocol: OpenCV's
//! raw rvec/tvec); then the same with IPPE's flips resolved, ours.

use super::{PaperError, Part, Report, Run, table};
use crate::localization::flips::{FlipCounts, resolve_images};
use crate::localization::{Flips, MarkerFix, MarkerMap, Verdict};
use crate::ml::dataset::{Dataset, per_marker, theta_deg};
use crate::ml::features::approach2;
use crate::ml::metrics::{Metrics, metrics};
use crate::ml::model::{Approach, Model, ModelKind, TrainParams};

/// Table 4's part of the report.
pub(super) fn section(run: &Run, a: &Dataset, d: &Dataset, report: &mut Report) -> Part {
    let floor: std::collections::HashSet<u32> =
        run.level.level.floor_markers.iter().map(|m| m.id).collect();
    (run.log)("table 4: RF approach 2 on all of C (floor markers), analytic vs ML on D");
    let is_floor = |id: u32| floor.contains(&id);
    let c = floor_views(run, a, d, &is_floor)?;
    let (gx, gy, gt) = (&c.truth[0], &c.truth[1], &c.truth[2]);
    // The paper's protocol scores θ in [0, 360) unwrapped (a 1° error across 0° counts as 359°):
    // kept, labelled, for the comparison with the paper; the wrapped θ rows beside it are the
    // honest ones, and the ones the rest of the report uses.
    let analytic = [
        metrics(gx, &c.analytic[0], false),
        metrics(gy, &c.analytic[1], false),
        metrics(gt, &c.analytic[2], false),
    ];
    let ml = [
        metrics(gx, &c.ml[0], false),
        metrics(gy, &c.ml[1], false),
        metrics(gt, &c.ml[2], false),
    ];
    let wrapped = [
        metrics(gt, &c.analytic[2], true),
        metrics(gt, &c.ml[2], true),
    ];
    report.table4 = Some([
        [analytic[0], analytic[1], wrapped[0]],
        [ml[0], ml[1], wrapped[1]],
    ]);
    let (md, csv) = table4_text(d, gx.len(), &analytic, &ml, &wrapped);
    let (md_resolved, csv_resolved) = resolved(run, a, d, &is_floor, &mut *report)?;
    report.files.push(("table4.csv".into(), csv));
    report
        .files
        .push(("table4_resolved.csv".into(), csv_resolved));
    report
        .files
        .push(("table4.md".into(), md + "\n" + &md_resolved));
    Ok(())
}

/// Per view, by column (x, y, θ in degrees): the analytic pose, the RF's, and the truth.
struct Columns {
    analytic: [Vec<f64>; 3],
    ml: [Vec<f64>; 3],
    truth: [Vec<f64>; 3],
}

impl Columns {
    /// No views yet.
    fn new() -> Self {
        Columns {
            analytic: [vec![], vec![], vec![]],
            ml: [vec![], vec![], vec![]],
            truth: [vec![], vec![], vec![]],
        }
    }
}

/// Trains the RF (approach 2) on C's floor markers and collects every floor-marker view of D
/// that the raw marker map places: its analytic pose, the RF's and the truth.
fn floor_views(
    run: &Run,
    a: &Dataset,
    d: &Dataset,
    is_floor: &dyn Fn(u32) -> bool,
) -> Result<Columns, PaperError> {
    let (level, hash, cfg) = (run.level, run.hash, run.cfg);
    let rf2 = Model::train(
        &TrainParams::new(ModelKind::Rf, Approach::PerMarker)
            .marker_set_hash(hash)
            .seed(cfg.seed),
        &per_marker(&a.images, is_floor),
    )?;
    let mut map = MarkerMap::raw(level);
    map.floor_only = true;
    let mut c = Columns::new();
    for im in &d.images {
        for m in im.markers.iter().filter(|m| is_floor(m.id)) {
            if let Some(MarkerFix { pose: p, .. }) = map.robot_pose(m) {
                let pred = rf2.predict(&approach2(m))?;
                let (x, y, th) = pred[0];
                c.analytic[0].push(p.x);
                c.analytic[1].push(p.y);
                c.analytic[2].push(theta_deg(&p));
                c.ml[0].push(x);
                c.ml[1].push(y);
                c.ml[2].push(th);
                c.truth[0].push(im.pose.x);
                c.truth[1].push(im.pose.y);
                c.truth[2].push(theta_deg(&im.pose));
            }
        }
    }
    Ok(c)
}

/// Table 4's column of one method: its 12 metrics on the paper's protocol, then the wrapped θ's.
fn col4(m: &[Metrics; 3], w: &Metrics) -> Vec<f64> {
    let mut c: Vec<f64> = (0..12)
        .map(|r| {
            let t = r % 3;
            match r / 3 {
                0 => m[t].mae,
                1 => m[t].rmse,
                2 => m[t].nrmse,
                _ => m[t].rel_error_pct,
            }
        })
        .collect();
    c.extend([w.mae, w.rmse]);
    c
}

/// The paper's Table 4: analytic, then ML (RF), by row of [`table4_text`] (no wrapped θ).
fn paper4() -> Vec<Vec<f64>> {
    vec![
        vec![
            0.028,
            0.031,
            6.00,
            0.034,
            0.037,
            8.89,
            0.023,
            0.044,
            0.025,
            29.6,
            35.9,
            17.2,
            f64::NAN,
            f64::NAN,
        ],
        vec![
            0.022,
            0.023,
            7.27,
            0.037,
            0.043,
            14.91,
            0.025,
            0.051,
            0.041,
            27.6,
            22.2,
            17.3,
            f64::NAN,
            f64::NAN,
        ],
    ]
}

/// Table 4's markdown (with its note) and CSV, ours beside the paper's, from `views` views.
fn table4_text(
    d: &Dataset,
    views: usize,
    analytic: &[Metrics; 3],
    ml: &[Metrics; 3],
    wrapped: &[Metrics; 2],
) -> (String, String) {
    let rows4 = [
        "MAE x [m]",
        "MAE y [m]",
        "MAE θ [°] unwrapped (the paper's protocol)",
        "RMSE x [m]",
        "RMSE y [m]",
        "RMSE θ [°] unwrapped (the paper's protocol)",
        "NRMSE x",
        "NRMSE y",
        "NRMSE θ unwrapped",
        "rel. error x [%] (see below)",
        "rel. error y [%] (see below)",
        "rel. error θ [%] unwrapped",
        "MAE θ [°] wrapped",
        "RMSE θ [°] wrapped",
    ];
    let paper4 = paper4();
    let (md, csv) = table(
        &format!(
            "Table 4: per marker on dataset D ({} images, {} floor-marker views)",
            d.meta.images, views
        ),
        &rows4,
        &["Analytical".to_string(), "ML (RF)".to_string()],
        &[col4(analytic, &wrapped[0]), col4(ml, &wrapped[1])],
        Some(&paper4),
    );
    let md = md
        + "\nθ rows marked unwrapped score θ in [0°, 360°) as the paper's protocol does, so a 1° \
           error across 0° counts as 359°; the wrapped rows are the honest heading error (the \
           paper gives none). The relative error on x and y divides by the true coordinate, \
           which is near 0 in the middle of the field: it is the paper's metric, kept for the \
           comparison, and means little.\n";
    (md, csv)
}

/// Table 4 again with IPPE's flips resolved ([`Flips`]): every floor-marker view of C and D as
/// its upright solution, implausible views dropped; the analytic pose of each view kept, and the
/// RF trained on C so resolved. θ wrapped; the paper has no such columns.
fn resolved(
    run: &Run,
    a: &Dataset,
    d: &Dataset,
    is_floor: &dyn Fn(u32) -> bool,
    report: &mut Report,
) -> Result<(String, String), PaperError> {
    let (level, hash, cfg) = (run.level, run.hash, run.cfg);
    (run.log)("table 4, flips resolved: RF approach 2 on C resolved, analytic vs ML on D resolved");
    let flips = Flips::new(level);
    let (c_images, c_counts) = resolve_images(&flips, &a.images);
    let rf2 = Model::train(
        &TrainParams::new(ModelKind::Rf, Approach::PerMarker)
            .marker_set_hash(hash)
            .seed(cfg.seed),
        &per_marker(&c_images, is_floor),
    )?;
    let map = MarkerMap::raw(level);
    let v = resolved_views(&flips, &map, &rf2, d, is_floor)?;
    resolved_figures(level.level.floor.size, &v.views, report)?;
    let truth = &v.cols.truth;
    let score = |est: &[Vec<f64>; 3]| -> [Metrics; 3] {
        std::array::from_fn(|k| metrics(&truth[k], &est[k], k == 2))
    };
    let (sa, sm) = (score(&v.cols.analytic), score(&v.cols.ml));
    report.table4_resolved = Some([sa, sm]);
    Ok(resolved_text(&v, &sa, &sm, &c_counts))
}

/// D's views with the flips resolved: the table's columns, the figures' views, and the counts.
struct ResolvedViews {
    /// The plausible floor-marker views.
    cols: Columns,
    /// Every floor-marker view the raw map places.
    views: Vec<super::figures::View>,
    floor_views: usize,
    floor_kept: usize,
    d_counts: FlipCounts,
}

/// Every view of D once: its check counted; a floor view into the figures (where the flips
/// are, and what became of them) and, when plausible, into the table.
fn resolved_views(
    flips: &Flips,
    map: &MarkerMap,
    rf2: &Model,
    d: &Dataset,
    is_floor: &dyn Fn(u32) -> bool,
) -> Result<ResolvedViews, PaperError> {
    let mut cols = Columns::new();
    let (mut floor_views, mut floor_kept) = (0, 0);
    let mut d_counts = FlipCounts::default();
    let mut views = Vec::new();
    for im in &d.images {
        for m in &im.markers {
            let checked = flips.resolve(m);
            d_counts.add(checked.map(|r| r.verdict));
            if !is_floor(m.id) {
                continue;
            }
            floor_views += 1;
            let Some(fix) = map.robot_pose(m) else {
                continue;
            };
            let err = |p: &crate::math::Pose2| crate::localization::position_error(p, &im.pose);
            let plausible = checked.filter(|r| r.verdict != Verdict::Implausible);
            let resolved = plausible.and_then(|r| map.robot_pose(&r.marker));
            let input = plausible.map_or(*m, |r| r.marker);
            let (x, y, th) = rf2.predict(&approach2(&input))?[0];
            if let Some(MarkerFix { pose: p, .. }) = resolved {
                floor_kept += 1;
                for (col, v) in cols.analytic.iter_mut().zip([p.x, p.y, theta_deg(&p)]) {
                    col.push(v);
                }
                for (col, v) in cols.ml.iter_mut().zip([x, y, th]) {
                    col.push(v);
                }
                for (col, v) in
                    cols.truth
                        .iter_mut()
                        .zip([im.pose.x, im.pose.y, theta_deg(&im.pose)])
                {
                    col.push(v);
                }
            }
            views.push(super::figures::View {
                x: im.pose.x,
                y: im.pose.y,
                distance: fix.distance,
                view_deg: fix.cos_view.clamp(0.0, 1.0).acos().to_degrees(),
                raw: err(&fix.pose),
                resolved: resolved.map(|f| err(&f.pose)),
                rf: (x - im.pose.x).hypot(y - im.pose.y),
            });
        }
    }
    Ok(ResolvedViews {
        cols,
        views,
        floor_views,
        floor_kept,
        d_counts,
    })
}

/// The figures of the resolved views (the flips, the field's error map) into the report.
fn resolved_figures(
    size: (f64, f64),
    views: &[super::figures::View],
    report: &mut Report,
) -> Result<(), PaperError> {
    for (name, png) in [
        ("flips.png", super::figures::flips(views)),
        (
            "field_error.png",
            super::figures::field(
                &super::figures::view_maps(views),
                size,
                "floor-marker views of D",
            ),
        ),
    ] {
        report
            .images
            .push((name.into(), png.map_err(|e| PaperError::figure(name, e))?));
    }
    Ok(())
}

/// A column of the resolved table: the MAEs, the RMSEs, then the largest x and y errors.
fn resolved_col(truth: &[Vec<f64>; 3], m: &[Metrics; 3], est: &[Vec<f64>; 3]) -> Vec<f64> {
    let max = |k: usize| {
        truth[k]
            .iter()
            .zip(&est[k])
            .map(|(t, e)| (t - e).abs())
            .fold(0.0, f64::max)
    };
    vec![
        m[0].mae,
        m[1].mae,
        m[2].mae,
        m[0].rmse,
        m[1].rmse,
        m[2].rmse,
        max(0),
        max(1),
    ]
}

/// The resolved table's markdown (with its note on the flip counts of D and C) and CSV.
fn resolved_text(
    v: &ResolvedViews,
    sa: &[Metrics; 3],
    sm: &[Metrics; 3],
    c_counts: &FlipCounts,
) -> (String, String) {
    let rows = [
        "MAE x [m]",
        "MAE y [m]",
        "MAE θ [°]",
        "RMSE x [m]",
        "RMSE y [m]",
        "RMSE θ [°]",
        "max error x [m]",
        "max error y [m]",
    ];
    let (truth, d_counts) = (&v.cols.truth, &v.d_counts);
    let (floor_kept, floor_views) = (v.floor_kept, v.floor_views);
    let (md, csv) = table(
        &format!(
            "Table 4, IPPE flips resolved (ours): {floor_kept} of {floor_views} floor-marker \
             views of D kept"
        ),
        &rows,
        &["Analytical".to_string(), "ML (RF)".to_string()],
        &[
            resolved_col(truth, sa, &v.cols.analytic),
            resolved_col(truth, sm, &v.cols.ml),
        ],
        None,
    );
    let md = md
        + &format!(
            "\nEach view's IPPE solution checked against the camera's mount (the implied robot \
             upright, the camera at its height; `localization::flips`): on D {} views kept as \
             detected, {} flipped to the other solution, {} dropped as implausible; on C (the \
             RF's training set) {}, {} and {}. θ wrapped. The paper fed OpenCV's raw rvec/tvec: \
             the table above is that protocol.\n",
            d_counts.kept,
            d_counts.flipped,
            d_counts.implausible,
            c_counts.kept,
            c_counts.flipped,
            c_counts.implausible
        );
    (md, csv)
}
