//! `rafsim paper --scale small` (the whole report) keeps the paper's ordering, and the fused EKF
//! beats the per-marker methods it fuses. Runs in the default test run only (not again under
//! `--features opencv`): about 5 minutes on 2 cores (2.5 of them smartcore's models).
#![cfg(not(feature = "opencv"))]

mod common;

use rafsim::lab::paper::{Config, Scale, run};
use rafsim::ml::model::ModelKind;

#[test]
fn small_scale_paper_keeps_the_papers_ordering_and_the_fused_ekf_wins() {
    let l = common::official();
    let cfg = Config::new(Scale::Small, 0);
    let report = run(&l, &cfg, &|_| {}).unwrap();
    let models = &cfg.models;
    let t = &report.table2;
    assert_eq!(t.len(), 5);
    let mae = |i: usize, target: usize| t[i].m[target].mae;
    for target in 0..2 {
        let base = mae(0, target);
        // The paper: KNR, MLP and RF 8–48x better than the baseline in x and y; GB 2.4–3.4x
        // (so the "every model ≥ 5x" does not hold for GB in the paper itself). At
        // small scale (16x sparser grid, 4x fewer headings) measured: RF 10.8–13.9x, MLP
        // 9.0–9.1x, KNN 5.6–7.8x, GB 2.8–3.6x.
        for (i, need) in [(1, 2.0), (2, 5.0), (3, 5.0), (4, 5.0)] {
            assert!(
                base / mae(i, target) >= need,
                "{} target {target}: MAE {} vs baseline {base}",
                t[i].name,
                mae(i, target)
            );
        }
    }
    // θ: every model well below the baseline's ~90°.
    for (i, e) in t.iter().enumerate().skip(1) {
        assert!(
            mae(0, 2) / mae(i, 2) >= 3.0,
            "{}: θ MAE {}",
            e.name,
            mae(i, 2)
        );
    }
    // RF or KNN is the best model on every target.
    for target in 0..3 {
        let best = (1..5)
            .min_by(|&a, &b| mae(a, target).total_cmp(&mae(b, target)))
            .unwrap();
        assert!(
            matches!(models[best], ModelKind::Rf | ModelKind::Knn),
            "best on target {target}: {}",
            t[best].name
        );
    }
    // The baseline predicts the mean: R² about 0.
    assert!(t[0].m[0].r2.abs() < 0.05);

    // Every part was written.
    for f in [
        "table2.md",
        "table3.md",
        "table4.md",
        "beyond.md",
        "models.md",
        "datasets.md",
    ] {
        assert!(report.files.iter().any(|(n, _)| n == f), "{f} missing");
    }

    // Table 3, as the paper found: the finer the grid, the smaller RF's errors in x and y.
    let t3 = &report
        .files
        .iter()
        .find(|(n, _)| n == "table3.csv")
        .unwrap()
        .1;
    for metric in ["MAE x [m]", "MAE y [m]"] {
        let line = t3.lines().find(|l| l.starts_with(metric)).unwrap();
        // metric, then (ours, paper) for B1..B4.
        let cells: Vec<f64> = line
            .split(',')
            .skip(1)
            .map(|c| c.parse().unwrap())
            .collect();
        let ours: Vec<f64> = cells.iter().step_by(2).copied().collect();
        let paper: Vec<f64> = cells.iter().skip(1).step_by(2).copied().collect();
        assert_eq!(ours.len(), 4, "{line}");
        assert!(ours.windows(2).all(|w| w[1] < w[0]), "{metric}: {ours:?}");
        assert_eq!(paper, [0.005, 0.003, 0.002, 0.001], "{metric}");
    }

    // Table 4 and beyond: the fused EKF (RF approach 2 as the EKF's measurement) along D is
    // better in x and y than both things it is made of or competes with per image: the
    // analytic pose per marker (Table 4) and RF approach 1 trained on A (θ by sin/cos). In θ its
    // RMSE is (it has no tail of flipped views); its MAE is not below the analytic per-marker
    // pose's once θ is scored wrapped (3.43° against 3.36° at small scale: the "better in θ"
    // this test asserted before rested on unwrapped scoring). (The analytic EKF, with the exact
    // marker map, is better still.)
    let [analytic, ml] = report.table4.unwrap();
    // Table 4 keeps the paper's unwrapped θ, labelled, and gives the wrapped θ beside it (the
    // one the report uses): never larger, and far smaller where views straddle 0°/360°.
    let t4 = &report
        .files
        .iter()
        .find(|(n, _)| n == "table4.csv")
        .unwrap()
        .1;
    let cell = |metric: &str, col: usize| -> f64 {
        t4.lines()
            .find(|l| l.starts_with(metric))
            .unwrap_or_else(|| panic!("no row {metric} in\n{t4}"))
            .split(',')
            .nth(col)
            .unwrap()
            .parse()
            .unwrap()
    };
    for (col, m) in [(1, &analytic), (3, &ml)] {
        let unwrapped = cell("MAE θ [°] unwrapped (the paper's protocol)", col);
        assert_eq!(cell("MAE θ [°] wrapped", col), m[2].mae);
        assert!(m[2].mae <= unwrapped, "{} vs {unwrapped}", m[2].mae);
    }
    assert!(
        ml[2].mae < 0.8 * cell("MAE θ [°] unwrapped (the paper's protocol)", 3),
        "the RF's θ near 0°/360° counted as ~360° off when unwrapped"
    );
    let row = |prefix: &str| {
        report
            .beyond
            .iter()
            .find(|(n, _)| n.starts_with(prefix))
            .unwrap_or_else(|| panic!("no row {prefix}"))
            .1
    };
    let fused = row("RF approach 2 fused in the EKF");
    let rf1 = row("RF approach 1, θ Sincos");
    for k in 0..2 {
        assert!(
            fused[k].mae < analytic[k].mae && fused[k].mae < rf1[k].mae,
            "target {k}: fused {} vs analytic per marker {} and RF approach 1 {}",
            fused[k].mae,
            analytic[k].mae,
            rf1[k].mae
        );
    }
    assert!(
        fused[2].rmse < analytic[2].rmse && fused[2].rmse < rf1[2].rmse,
        "θ RMSE: fused {} vs analytic per marker {} and RF approach 1 {}",
        fused[2].rmse,
        analytic[2].rmse,
        rf1[2].rmse
    );
    assert!(fused[2].mae < rf1[2].mae);

    // Table 4 again with IPPE's flips resolved by the camera's mount: the analytic per-marker
    // pose loses its tail of flipped views (RMSE x 0.116 → 0.017 m at small scale) and its MAE
    // falls to a third; the protocol's table above keeps the paper's raw rvec/tvec.
    let [resolved, _] = report.table4_resolved.unwrap();
    for k in 0..2 {
        assert!(
            resolved[k].mae < 0.5 * analytic[k].mae && resolved[k].rmse < 0.3 * analytic[k].rmse,
            "target {k}: resolved {:?} vs raw {:?}",
            resolved[k],
            analytic[k]
        );
    }
    assert!(resolved[2].rmse < 0.3 * analytic[2].rmse);
    assert!(report.files.iter().any(|(n, _)| n == "table4_resolved.csv"));

    // The figures: PNGs of their size with something drawn; the flips figure shows the flipped
    // views (red, the paper's protocol) far above the resolved ones (blue).
    for (name, w, h) in [
        ("flips.png", 1400, 560),
        ("field_error.png", 1500, 520),
        ("field_error_per_image.png", 1150, 520),
        ("field_error_a.png", 1150, 520),
        ("grid_step.png", 1400, 560),
    ] {
        let (_, bytes) = report
            .images
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no {name}"));
        let img = image::load_from_memory(bytes).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (w, h), "{name}");
        let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(
            inked > (w * h / 50) as usize,
            "{name}: {inked} pixels drawn"
        );
    }
    let flips = report
        .images
        .iter()
        .find(|(n, _)| n == "flips.png")
        .unwrap();
    let img = image::load_from_memory(&flips.1).unwrap().to_rgb8();
    // Red dots above the 0.5 m line of the left panel (its log axis: 0.5 mm .. 3 m over the
    // plot's height) are the flips.
    let red_high = img
        .enumerate_pixels()
        .filter(|(x, y, p)| {
            *x < 700 && *y < 140 && *y > 70 && p.0[0] > 200 && p.0[1] < 140 && p.0[2] < 140
        })
        .count();
    assert!(red_high > 20, "{red_high} red pixels where the flips are");

    // Beyond the paper's models (issue #14 §6b): smartcore's ridge, lasso, tree and SVR on
    // Table 2's protocol, every one far better than the mean, none better than our forest in
    // position (measured at small scale: x MAE baseline 356 mm, RF 26, tree 39, SVR 48, ridge
    // 95, lasso 105).
    let m = &report.models;
    assert_eq!(
        m.len(),
        6,
        "{:?}",
        m.iter().map(|r| &r.0).collect::<Vec<_>>()
    );
    let (base, rf) = (&m[0].1, &m[1].1);
    assert!(m[0].0.starts_with("baseline") && m[1].0.starts_with("random forest"));
    for (name, e) in &m[2..] {
        for k in 0..2 {
            assert!(
                base[k].mae / e[k].mae >= 2.5 && e[k].mae > rf[k].mae,
                "{name} target {k}: MAE {} vs baseline {} and RF {}",
                e[k].mae,
                base[k].mae,
                rf[k].mae
            );
        }
        assert!(e[2].mae < 0.2 * base[2].mae, "{name}: θ MAE {}", e[2].mae);
    }
}
