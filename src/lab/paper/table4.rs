//! Table 4: per marker on dataset D's floor markers, the analytic pose (known marker map) against
//! the random forest on approach 2 trained on all of C, beside the paper's (its protocol: OpenCV's
//! raw rvec/tvec); then the same with IPPE's flips resolved, ours.

use super::{Part, Report, Run, table};
use crate::localization::flips::{FlipCounts, resolve_images};
use crate::localization::{Flips, MarkerFix, MarkerMap, Verdict};
use crate::ml::dataset::{Dataset, per_marker, theta_deg};
use crate::ml::features::approach2;
use crate::ml::metrics::{Metrics, metrics};
use crate::ml::model::{Approach, Model, ModelKind, TrainParams};

/// Table 4's part of the report.
pub(super) fn section(run: &Run, a: &Dataset, d: &Dataset, report: &mut Report) -> Part {
    let (level, hash, cfg, log) = (run.level, run.hash, run.cfg, run.log);
    let floor: std::collections::HashSet<u32> =
        level.level.floor_markers.iter().map(|m| m.id).collect();
    log("table 4: RF approach 2 on all of C (floor markers), analytic vs ML on D");
    let is_floor = |id: u32| floor.contains(&id);
    let rf2 = Model::train(
        &TrainParams::new(ModelKind::Rf, Approach::PerMarker)
            .marker_set_hash(hash)
            .seed(cfg.seed),
        &per_marker(&a.images, &is_floor),
    )?;
    let mut map = MarkerMap::raw(level);
    map.floor_only = true;
    let (mut ax, mut ay, mut at, mut mx, mut my, mut mt, mut gx, mut gy, mut gt) = (
        vec![],
        vec![],
        vec![],
        vec![],
        vec![],
        vec![],
        vec![],
        vec![],
        vec![],
    );
    for im in &d.images {
        for m in im.markers.iter().filter(|m| is_floor(m.id)) {
            if let Some(MarkerFix { pose: p, .. }) = map.robot_pose(m) {
                let pred = rf2.predict(&approach2(m))?;
                let (x, y, th) = pred[0];
                ax.push(p.x);
                ay.push(p.y);
                at.push(theta_deg(&p));
                mx.push(x);
                my.push(y);
                mt.push(th);
                gx.push(im.pose.x);
                gy.push(im.pose.y);
                gt.push(theta_deg(&im.pose));
            }
        }
    }
    // The paper's protocol scores θ in [0, 360) unwrapped (a 1° error across 0° counts as 359°):
    // kept, labelled, for the comparison with the paper; the wrapped θ rows beside it are the
    // honest ones, and the ones the rest of the report uses.
    let analytic = [
        metrics(&gx, &ax, false),
        metrics(&gy, &ay, false),
        metrics(&gt, &at, false),
    ];
    let ml = [
        metrics(&gx, &mx, false),
        metrics(&gy, &my, false),
        metrics(&gt, &mt, false),
    ];
    let wrapped = [metrics(&gt, &at, true), metrics(&gt, &mt, true)];
    report.table4 = Some([
        [analytic[0], analytic[1], wrapped[0]],
        [ml[0], ml[1], wrapped[1]],
    ]);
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
    let col4 = |m: &[Metrics; 3], w: &Metrics| -> Vec<f64> {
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
    };
    let paper4 = vec![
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
    ];
    let (md, csv) = table(
        &format!(
            "Table 4: per marker on dataset D ({} images, {} floor-marker views)",
            d.meta.images,
            gx.len()
        ),
        &rows4,
        &["Analytical".to_string(), "ML (RF)".to_string()],
        &[col4(&analytic, &wrapped[0]), col4(&ml, &wrapped[1])],
        Some(&paper4),
    );
    let md = md
        + "\nθ rows marked unwrapped score θ in [0°, 360°) as the paper's protocol does, so a 1° \
           error across 0° counts as 359°; the wrapped rows are the honest heading error (the \
           paper gives none). The relative error on x and y divides by the true coordinate, \
           which is near 0 in the middle of the field: it is the paper's metric, kept for the \
           comparison, and means little.\n";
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

/// Table 4 again with IPPE's flips resolved ([`Flips`]): every floor-marker view of C and D as
/// its upright solution, implausible views dropped; the analytic pose of each view kept, and the
/// RF trained on C so resolved. θ wrapped; the paper has no such columns.
fn resolved(
    run: &Run,
    a: &Dataset,
    d: &Dataset,
    is_floor: &dyn Fn(u32) -> bool,
    report: &mut Report,
) -> Result<(String, String), crate::ml::MlError> {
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
    let mut truth = [vec![], vec![], vec![]];
    let mut analytic = [vec![], vec![], vec![]];
    let mut ml = [vec![], vec![], vec![]];
    let (mut floor_views, mut floor_kept) = (0, 0);
    let mut d_counts = FlipCounts::default();
    // Every view of D once: its check counted; a floor view into the figures (where the flips
    // are, and what became of them) and, when plausible, into the table.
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
                for (col, v) in analytic.iter_mut().zip([p.x, p.y, theta_deg(&p)]) {
                    col.push(v);
                }
                for (col, v) in ml.iter_mut().zip([x, y, th]) {
                    col.push(v);
                }
                for (col, v) in truth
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
    let size = level.level.floor.size;
    for (name, png) in [
        ("flips.png", super::figures::flips(&views)),
        (
            "field_error.png",
            super::figures::field(
                &super::figures::view_maps(&views),
                size,
                "floor-marker views of D",
            ),
        ),
    ] {
        report
            .images
            .push((name.into(), png.map_err(|e| format!("figure {name}: {e}"))?));
    }
    let score = |est: &[Vec<f64>; 3]| -> [Metrics; 3] {
        std::array::from_fn(|k| metrics(&truth[k], &est[k], k == 2))
    };
    let (sa, sm) = (score(&analytic), score(&ml));
    report.table4_resolved = Some([sa, sm]);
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
    let col = |m: &[Metrics; 3], est: &[Vec<f64>; 3]| -> Vec<f64> {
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
    };
    let (md, csv) = table(
        &format!(
            "Table 4, IPPE flips resolved (ours): {floor_kept} of {floor_views} floor-marker \
             views of D kept"
        ),
        &rows,
        &["Analytical".to_string(), "ML (RF)".to_string()],
        &[col(&sa, &analytic), col(&sm, &ml)],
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
    Ok((md, csv))
}
