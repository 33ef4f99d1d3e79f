//! smartcore as the test oracle of our own regressors (issue #14 §6a): our random forest, KNN and
//! gradient boosting against smartcore's on the same rows of a small dataset (ML approach 2:
//! one row per marker seen, 7 features), the same 85/15 split, the same hyper-parameters where
//! both have them. Held-out MAE must agree within the tolerances below; a broken tree, neighbour
//! search or boosting loop lands far outside them. Default test run only (nothing here changes
//! under `--features opencv`).
#![cfg(not(feature = "opencv"))]

mod common;

use rafsim::ml::dataset::{Kind, Rows, Spec, generate, per_marker, split};
use rafsim::ml::model::{Approach, Model, ModelKind, TrainParams};
use smartcore::ensemble::random_forest_regressor::{
    RandomForestRegressor, RandomForestRegressorParameters,
};
use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::neighbors::knn_regressor::{KNNRegressor, KNNRegressorParameters};
use smartcore::xgboost::xgb_regressor::{XGRegressor, XGRegressorParameters};

fn data() -> (Rows, Rows) {
    let l = common::official();
    let mut spec = Spec::new(Kind::A);
    spec.grid = 0.1;
    spec.headings = 8;
    let ds = generate(&l, &spec, &|_| {});
    let rows = per_marker(&ds.images, &|_| true);
    let (train, test) = split(rows.len(), 0);
    (rows.subset(&train), rows.subset(&test))
}

fn matrix(r: &Rows) -> DenseMatrix<f64> {
    DenseMatrix::new(r.len(), r.width, r.features.clone(), false).unwrap()
}

fn mae(truth: &[f64], pred: &[f64]) -> f64 {
    truth
        .iter()
        .zip(pred)
        .map(|(a, b)| (a - b).abs())
        .sum::<f64>()
        / truth.len() as f64
}

/// Our model's held-out MAE of x and y.
fn ours(kind: ModelKind, train: &Rows, test: &Rows) -> [f64; 2] {
    let m = Model::train(&TrainParams::new(kind, Approach::PerMarker), train).unwrap();
    let p = m.predict(&test.features).unwrap();
    let px: Vec<f64> = p.iter().map(|p| p.0).collect();
    let py: Vec<f64> = p.iter().map(|p| p.1).collect();
    [mae(&test.x, &px), mae(&test.y, &py)]
}

/// smartcore's held-out MAE of x and y, one model per target.
fn theirs(
    fit_predict: impl Fn(&DenseMatrix<f64>, &Vec<f64>, &DenseMatrix<f64>) -> Vec<f64>,
    train: &Rows,
    test: &Rows,
) -> [f64; 2] {
    let (xt, xs) = (matrix(train), matrix(test));
    [
        mae(&test.x, &fit_predict(&xt, &train.x, &xs)),
        mae(&test.y, &fit_predict(&xt, &train.y, &xs)),
    ]
}

fn agree(what: &str, ours: [f64; 2], theirs: [f64; 2], tolerance: f64) {
    println!("{what}: MAE x, y ours {ours:.4?} smartcore {theirs:.4?}");
    for k in 0..2 {
        let ratio = ours[k] / theirs[k];
        assert!(
            (1.0 / tolerance..=tolerance).contains(&ratio),
            "{what} target {k}: ours {} vs smartcore {} (ratio {ratio:.3})",
            ours[k],
            theirs[k]
        );
    }
}

#[test]
fn our_regressors_agree_with_smartcore_on_the_same_rows() {
    let (train, test) = data();
    assert!(
        train.len() > 1000 && test.len() > 200,
        "{} / {}",
        train.len(),
        test.len()
    );
    let width = train.width;

    // KNN: k = 5, uniform weights, Euclidean distance: the same neighbours, so nearly the same
    // predictions (ties between equidistant rows may break differently).
    let sc = theirs(
        |x, y, xs| {
            let p = KNNRegressorParameters::default().with_k(5);
            KNNRegressor::fit(x, y, p).unwrap().predict(xs).unwrap()
        },
        &train,
        &test,
    );
    agree("knn", ours(ModelKind::Knn, &train, &test), sc, 1.01);

    // Random forest: 100 trees on bootstrap samples, every feature tried at each split
    // (scikit-learn's regression default, which ours follows), unlimited depth.
    let sc = theirs(
        |x, y, xs| {
            let p = RandomForestRegressorParameters::default()
                .with_n_trees(100)
                .with_m(width)
                .with_seed(0);
            RandomForestRegressor::fit(x, y, p)
                .unwrap()
                .predict(xs)
                .unwrap()
        },
        &train,
        &test,
    );
    agree("rf", ours(ModelKind::Rf, &train, &test), sc, 1.05);

    // Boosting: 100 depth-3 trees at rate 0.1 on squared error from the mean (ours); smartcore's
    // is XGBoost's (second-order, λ-regularised leaves): the looser tolerance.
    let sc = theirs(
        |x, y, xs| {
            let mean = y.iter().sum::<f64>() / y.len() as f64;
            let p = XGRegressorParameters::default()
                .with_n_estimators(100)
                .with_learning_rate(0.1)
                .with_max_depth(3)
                .with_lambda(0.0)
                .with_base_score(mean);
            XGRegressor::fit(x, y, p).unwrap().predict(xs).unwrap()
        },
        &train,
        &test,
    );
    agree("gb", ours(ModelKind::Gb, &train, &test), sc, 1.1);
}
