//! `rafsim paper --scale small`'s Table 2 keeps the paper's ordering. Runs in the default test
//! run only (not again under `--features opencv`): about 2.5 minutes on 2 cores.
#![cfg(not(feature = "opencv"))]

mod common;

use rafsim::ml::dataset::{Kind, generate};
use rafsim::ml::model::ModelKind;
use rafsim::ml::paper::table2;

#[test]
fn small_scale_table_2_keeps_the_papers_ordering() {
    let l = common::official();
    let mut spec = rafsim::ml::dataset::Spec::new(Kind::A);
    spec.grid = 0.05;
    spec.headings = 16;
    let a = generate(&l, &spec, &|_| {});
    assert!(a.meta.images > 5000, "{} images", a.meta.images);
    let models = [
        ModelKind::Baseline,
        ModelKind::Gb,
        ModelKind::Knn,
        ModelKind::Mlp,
        ModelKind::Rf,
    ];
    let t = table2(&a, l.marker_set_hash(), 0, &models).unwrap();
    let mae = |i: usize, target: usize| t[i].m[target].mae;
    for target in 0..2 {
        let base = mae(0, target);
        // The paper: KNR, MLP and RF 8–48x better than the baseline in x and y; GB 2.4–3.4x.
        // At small scale (25x sparser grid, 4x fewer headings) measured: RF 8.5–11.8x, MLP
        // 7.2–8.1x, KNN 4.5–6.6x, GB 2.2–2.7x.
        for (i, need) in [(1, 2.0), (2, 4.0), (3, 4.0), (4, 4.0)] {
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
}
