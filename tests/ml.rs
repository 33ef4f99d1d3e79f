//! The paper's pipeline: features, datasets (determinism, sharding), models (files, errors),
//! localizers, and the ordering of Table 2 at small scale.
#![allow(clippy::disallowed_methods)]

mod common;

use common::OutputWithin;

use std::path::Path;

use rafsim::ml::dataset::{Dataset, Kind, Spec, generate};
use rafsim::ml::features::{Layout, MarkerPose, approach2};
use rafsim::ml::model::{Approach, Model, ModelKind, Theta, TrainParams};

#[test]
fn approach_1_matrix_is_49_by_7_in_id_order() {
    let l = common::official();
    let layout = Layout::from_level(&l.level);
    assert_eq!(layout.ids.len(), 49);
    assert_eq!(layout.approach1_len(), 343);
    let obs = [MarkerPose {
        id: 13,
        rvec: [0.1, 0.2, 0.3],
        tvec: [1.0, 2.0, 3.0],
    }];
    let v = layout.approach1(&obs);
    let row = layout.ids.iter().position(|&i| i == 13).unwrap();
    assert_eq!(
        &v[row * 7..row * 7 + 7],
        &[1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 1.0]
    );
    assert_eq!(
        v.iter().filter(|x| **x != 0.0).count(),
        7,
        "absent markers are zeros"
    );
    assert_eq!(approach2(&obs[0]), [13.0, 0.1, 0.2, 0.3, 1.0, 2.0, 3.0]);
}

fn tiny(kind: Kind) -> Spec {
    let mut s = Spec::new(kind);
    s.grid = 0.2;
    s.headings = 6;
    s.route_images = 40;
    s
}

#[test]
fn datasets_are_deterministic_and_shards_merge_to_the_same_files() {
    let l = common::official();
    let dir = common::tmp();
    let whole = generate(&l, &tiny(Kind::A), &|_| {});
    assert!(whole.meta.images > 50, "{} images", whole.meta.images);
    assert_eq!(whole.meta.layout.ids.len(), 49);
    assert!(
        whole.images.iter().all(|i| !i.markers.is_empty()),
        "images without markers are dropped"
    );
    whole.save(&dir.path().join("whole")).unwrap();
    let again = generate(&l, &tiny(Kind::A), &|_| {});
    assert_eq!(again.images, whole.images);
    // Read back from its files, a dataset is the one generated, to the bit: a model trained on
    // either is the same (it was not: the files keep 6 and 9 decimals, a forest's splits moved).
    let back = Dataset::load(&dir.path().join("whole")).unwrap();
    assert_eq!(back.images, whole.images);
    let mut shards = Vec::new();
    for k in 1..=3 {
        let mut s = tiny(Kind::A);
        s.shard = (k, 3);
        let d = generate(&l, &s, &|_| {});
        let p = dir.path().join(format!("s{k}"));
        d.save(&p).unwrap();
        shards.push(Dataset::load(&p).unwrap());
    }
    Dataset::merge(shards)
        .unwrap()
        .save(&dir.path().join("merged"))
        .unwrap();
    for f in ["observations.csv", "images.csv", "meta.json"] {
        let a = std::fs::read(dir.path().join("whole").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("merged").join(f)).unwrap();
        assert!(a == b, "{f} differs after merging shards");
    }
    // A missing shard is refused.
    let s1 = Dataset::load(&dir.path().join("s1")).unwrap();
    assert!(
        Dataset::merge(vec![s1])
            .unwrap_err()
            .to_string()
            .contains("whole dataset")
    );
    // D is a route: consecutive poses 2 cm apart or turns on the spot.
    let d = generate(&l, &tiny(Kind::D), &|_| {});
    assert!(d.meta.poses == 40);
}

fn small_model(l: &rafsim::level::LoadedLevel) -> (Model, Vec<f64>) {
    let ds = generate(l, &tiny(Kind::A), &|_| {});
    let rows = rafsim::ml::dataset::per_image(&ds.images, &ds.meta.layout);
    assert_eq!(rows.width, 343);
    let params = TrainParams::new(ModelKind::Knn, Approach::PerImage)
        .theta(Theta::Sincos)
        .marker_set_hash(l.marker_set_hash())
        .seed(1);
    let m = Model::train(&params, &rows).unwrap();
    (m, rows.features)
}

#[test]
fn model_files_round_trip_and_bad_files_are_refused_clearly() {
    let l = common::official();
    let (mut m, f) = small_model(&l);
    // Held-out residuals (here on a few training rows: a small RMS) travel with the model.
    let truth: Vec<(f64, f64, f64)> = m.predict(&f[..343 * 4]).unwrap();
    let (tx, ty, tt): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        truth.iter().map(|p| p.0 + 0.01).collect(),
        truth.iter().map(|p| p.1).collect(),
        truth.iter().map(|p| p.2).collect(),
    );
    let sigma = m
        .measure_residuals(&rafsim::ml::dataset::Rows {
            features: f[..343 * 4].to_vec(),
            width: 343,
            x: tx,
            y: ty,
            theta_deg: tt,
        })
        .unwrap();
    assert!(
        (sigma[0] - 0.01).abs() < 1e-9 && sigma[1] < 1e-12 && sigma[2] < 1e-9,
        "{sigma:?}"
    );
    let dir = common::tmp();
    let path = dir.path().join("m.model");
    m.save(&path).unwrap();
    let back = Model::load(&path, Some(l.marker_set_hash())).unwrap();
    assert_eq!(back.header.residual_sigma, Some(sigma));
    assert_eq!(
        back.predict(&f[..343 * 5]).unwrap(),
        m.predict(&f[..343 * 5]).unwrap()
    );
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.model");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    assert!(
        Model::load(&cut, None)
            .unwrap_err()
            .to_string()
            .contains("truncated")
    );
    let mut flipped = bytes.clone();
    let n = flipped.len();
    flipped[n - 10] ^= 0xff;
    let bad = dir.path().join("bad.model");
    std::fs::write(&bad, &flipped).unwrap();
    assert!(
        Model::load(&bad, None)
            .unwrap_err()
            .to_string()
            .contains("corrupted")
    );
    let err = Model::load(&path, Some(0x1234)).unwrap_err().to_string();
    assert!(
        err.contains("marker set") && err.contains("m.model"),
        "{err}"
    );
    std::fs::write(dir.path().join("x.model"), b"hello").unwrap();
    assert!(
        Model::load(&dir.path().join("x.model"), None)
            .unwrap_err()
            .to_string()
            .contains("not a rafsim model")
    );

    // Through the CLI: exit 2, the file named.
    let data = dir.path().join("data");
    generate(&l, &tiny(Kind::A), &|_| {}).save(&data).unwrap();
    let out = common::run(&[
        "eval",
        "--model",
        common::p(&cut),
        "--data",
        common::p(&data),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("cut.model") && e.contains("truncated"), "{e}");
    let out = common::run(&[
        "eval",
        "--model",
        common::p(&path),
        "--data",
        common::p(&data),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("theta [deg]"));
}

#[test]
fn the_marker_map_recovers_the_robot_pose_from_true_marker_poses() {
    let l = common::official();
    let scene = rafsim::field::render_scene(&l);
    let map = rafsim::localization::MarkerMap::new(&l);
    let mut checked = 0;
    for pose in rafsim::lab::parity::field_poses(&l, 40) {
        let t = rafsim::camera::truth::truth(&scene, &[], &l.camera, &pose);
        for m in &t.markers {
            let p = map
                .robot_pose(&MarkerPose {
                    id: m.id,
                    rvec: m.rvec,
                    tvec: m.tvec,
                })
                .unwrap()
                .pose;
            assert!(
                (p.x - pose.x).abs() < 1e-9 && (p.y - pose.y).abs() < 1e-9,
                "{p:?} vs {pose:?}"
            );
            assert!(rafsim::math::wrap_angle(p.theta - pose.theta).abs() < 1e-9);
            checked += 1;
        }
    }
    assert!(checked > 100);
}

#[test]
fn localizers_run_side_by_side_and_the_analytic_ekf_beats_odometry() {
    use rafsim::localization::{Estimates, LocalizerSpec};
    // Odometry with a 3 % radius error on one wheel (and slip, no other systematic error): it
    // drifts, and the follower steering on it with it.
    let mut lv = (*common::official_slip_only()).clone();
    lv.robot.odometry.right_scale = 1.03;
    let level = std::sync::Arc::new(lv);
    let locs = vec![
        LocalizerSpec::Truth,
        LocalizerSpec::Odometry,
        LocalizerSpec::AnalyticEkf,
    ];
    let route =
        rafsim::robot::route::Route::load(&common::root().join("levels/routes/tour.ron")).unwrap();
    let config = rafsim::SimConfig {
        camera_hz: 10,
        ..Default::default()
    };
    let mut app = rafsim::headless_app(
        rafsim::RunSetup::new(level.clone())
            .with_config(config)
            .with_route(route)
            .with_localizers(rafsim::vision::Backend::Rust, locs),
    );
    let (mut odo_err, mut ekf_err, mut n) = (0.0, 0.0, 0);
    for _ in 0..2500 {
        app.update();
        let e = &app.world().resource::<Estimates>().0;
        assert_eq!(
            e.iter().map(|e| e.id.name()).collect::<Vec<_>>(),
            ["truth", "odometry", "analytic-ekf"]
        );
        let truth = e[0].estimate.unwrap().pose;
        odo_err += rafsim::localization::position_error(&e[1].estimate.unwrap().pose, &truth);
        ekf_err += rafsim::localization::position_error(&e[2].estimate.unwrap().pose, &truth);
        n += 1;
    }
    let (odo, ekf) = (odo_err / f64::from(n), ekf_err / f64::from(n));
    assert!(ekf < 0.03, "analytic EKF mean position error {ekf} m");
    assert!(ekf < odo / 2.0, "EKF {ekf} m vs odometry {odo} m");
}

#[test]
fn a_dataset_folder_is_used_whole_or_refused_with_its_place() {
    let l = common::official();
    let dir = common::tmp();
    let ds = generate(&l, &tiny(Kind::A), &|_| {});
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    ds.save(&a).unwrap();
    assert_eq!(Dataset::load(&a).unwrap().images.len(), ds.images.len());
    let obs = a.join("observations.csv");
    let text = std::fs::read_to_string(&obs).unwrap();

    // One value that is not finite. The meta's hash of the observations catches any change...
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    cells[6] = "inf".into();
    lines[3] = cells.join(",");
    std::fs::write(&obs, lines.join("\n") + "\n").unwrap();
    let e = Dataset::load(&a).unwrap_err().to_string();
    assert!(e.contains("not the observations"), "{e}");
    // ... and without it (a folder saved before the hash existed) the value is located.
    let meta_path = a.join("meta.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    assert!(
        meta.as_object_mut()
            .unwrap()
            .remove("observations_fnv")
            .is_some()
    );
    std::fs::write(&meta_path, serde_json::to_string(&meta).unwrap()).unwrap();
    let e = Dataset::load(&a).unwrap_err().to_string();
    assert!(
        e.contains("observations.csv:4:") && e.contains("field 7 `inf` is not a finite number"),
        "{e}"
    );

    // Another run's observations beside this meta (a save cut short between the files): their
    // counts are not the meta's.
    let other = generate(
        &l,
        &Spec {
            grid: 0.25,
            ..tiny(Kind::A)
        },
        &|_| {},
    );
    other.save(&b).unwrap();
    std::fs::copy(b.join("observations.csv"), &obs).unwrap();
    let e = Dataset::load(&a).unwrap_err().to_string();
    assert!(e.contains("but") && e.contains("meta.json says"), "{e}");

    // A temporary an interrupted save left behind is cleaned by the next save.
    let stale = a.join(".meta.json.12345.tmp");
    std::fs::write(&stale, "half").unwrap();
    ds.save(&a).unwrap();
    assert!(!stale.exists());
    assert_eq!(Dataset::load(&a).unwrap().images.len(), ds.images.len());
}

/// Issue #13: a long `dataset` run killed part way goes on where it stopped, without rendering
/// the chunks it finished again, and ends with the very files an uninterrupted run writes.
#[test]
fn an_interrupted_dataset_run_resumes_from_its_finished_chunks() {
    use rafsim::ml::dataset::generate_resumable;
    let l = common::official();
    let dir = common::tmp();
    let spec = tiny(Kind::A);
    let whole = dir.path().join("whole");
    generate(&l, &spec, &|_| {}).save(&whole).unwrap();
    let total = rafsim::ml::dataset::poses(&l, &spec).len() as u64;
    let chunk = 40usize;
    assert!(total > 4 * chunk as u64, "{total} poses");

    // Killed in the third chunk (the progress callback panics there, as a kill would stop it).
    let out = dir.path().join("resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        generate_resumable(&l, &spec, &out, chunk, &|d| {
            assert!(d < 2 * chunk as u64 + 10, "killed");
        })
    }));
    assert!(killed.is_err());
    assert!(!out.join("meta.json").exists(), "no dataset yet");
    // A chunk cut short is made again: spoil the second one's observations.
    let second = out.join(".partial/chunk-00001/observations.csv");
    std::fs::write(&second, "half a file").unwrap();

    let (ds, resumed) = generate_resumable(&l, &spec, &out, chunk, &|_| {}).unwrap();
    assert_eq!(
        resumed,
        2 * chunk as u64,
        "the first and third chunks are read back, the spoilt second one made again"
    );
    assert_eq!(ds.meta.poses, total);
    for f in ["observations.csv", "images.csv", "meta.json"] {
        let a = std::fs::read(whole.join(f)).unwrap();
        let b = std::fs::read(out.join(f)).unwrap();
        assert!(a == b, "{f} differs from an uninterrupted run's");
    }
    assert!(
        !out.join(".partial").exists(),
        "the chunks are removed once saved"
    );

    // Chunks of another spec are not mixed in: the next run starts afresh.
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        generate_resumable(&l, &spec, &out, chunk, &|d| assert!(d < chunk as u64 + 10))
    }));
    assert!(killed.is_err());
    let other = Spec {
        headings: 5,
        ..tiny(Kind::A)
    };
    let (ds, resumed) = generate_resumable(&l, &other, &out, chunk, &|_| {}).unwrap();
    assert_eq!(resumed, 0);
    assert_eq!(ds.images, generate(&l, &other, &|_| {}).images);
}

/// The MAE of x that `rafsim eval` printed.
fn eval_mae_x(said: &str) -> f64 {
    let line = said
        .lines()
        .find(|l| l.trim_start().starts_with("x [m]"))
        .unwrap_or_else(|| panic!("no x row in\n{said}"));
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

#[test]
fn train_holds_rows_out_and_eval_scores_only_those_unless_told() {
    let l = common::official();
    let dir = common::tmp();
    let data = dir.path().join("a");
    generate(&l, &tiny(Kind::A), &|_| {}).save(&data).unwrap();
    let model = dir.path().join("knn.model");
    let out = common::run(&[
        "train",
        "--data",
        common::p(&data),
        "--approach",
        "1",
        "--model",
        "knn",
        "--out",
        common::p(&model),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    let m = Model::load(&model, None).unwrap();
    let h = m
        .header
        .holdout
        .clone()
        .expect("the held-out rows are recorded");
    assert_eq!(h.percent, 15);
    assert_eq!(m.header.train_rows + h.held_out, h.rows, "{said}");
    assert!(said.contains(&format!("{} held out", h.held_out)), "{said}");
    // eval scores the held-out rows, says so, and writes them.
    let preds = dir.path().join("pred.csv");
    let out = common::run(&[
        "eval",
        "--model",
        common::p(&model),
        "--data",
        common::p(&data),
        "--predictions",
        common::p(&preds),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        said.contains(&format!("the {} rows held out", h.held_out)),
        "{said}"
    );
    let csv = std::fs::read_to_string(&preds).unwrap();
    assert_eq!(csv.lines().count(), h.held_out + 1);
    assert!(csv.starts_with("row,x,y,theta_deg,x_pred,y_pred,theta_pred_deg\n"));
    // --all scores every row; a KNN scores its own training rows perfectly, so the held-out
    // MAE is the larger one.
    let out = common::run(&[
        "eval",
        "--model",
        common::p(&model),
        "--data",
        common::p(&data),
        "--all",
    ]);
    let all = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        all.contains(&format!("all {} rows (--all", h.rows)),
        "{all}"
    );
    assert!(
        eval_mae_x(&said) > eval_mae_x(&all),
        "held out {said}\nall {all}"
    );
    // --holdout 0: trained on every row, and eval says these are training scores.
    let out = common::run(&[
        "train",
        "--data",
        common::p(&data),
        "--approach",
        "1",
        "--model",
        "knn",
        "--holdout",
        "0",
        "--out",
        common::p(&model),
    ]);
    assert!(out.status.success());
    let out = common::run(&[
        "eval",
        "--model",
        common::p(&model),
        "--data",
        common::p(&data),
    ]);
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(said.contains("training scores"), "{said}");
}

/// Issue 28: the forest, boosting and the MLP train with rayon; the model is the same with one
/// thread or two. Each run is a process; the files' payloads (all after the header line, whose
/// checksum also covers the training's wall time) are compared byte for byte.
#[test]
fn forests_boosting_and_the_mlp_train_the_same_model_on_one_thread_or_two() {
    let l = common::official();
    let dir = common::tmp();
    let data = dir.path().join("a");
    generate(&l, &tiny(Kind::A), &|_| {}).save(&data).unwrap();
    for (model, approach) in [("rf", "1"), ("rf", "2"), ("gb", "1"), ("mlp", "1")] {
        let mut payloads = Vec::new();
        for threads in ["1", "2"] {
            let path = dir
                .path()
                .join(format!("{model}-{approach}-{threads}.model"));
            let mut cmd = std::process::Command::new(common::bin());
            cmd.args(["train", "--data", common::p(&data), "--approach", approach])
                .args(["--model", model, "--out", common::p(&path)])
                .env("RAYON_NUM_THREADS", threads)
                .current_dir(common::root());
            let o = common::output_within(&mut cmd, common::RUN_LIMIT);
            assert!(
                o.status.success(),
                "{model}, {threads} threads: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let m = Model::load(&path, None).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            // "RAFSIM-MODEL\n", the header's JSON line, then the payload.
            let mut lines = bytes.splitn(3, |&b| b == b'\n');
            let (_, _, payload) = (lines.next(), lines.next(), lines.next().unwrap());
            assert_eq!(payload.len() as u64, m.header.payload_len, "{model}");
            payloads.push(payload.to_vec());
        }
        assert!(
            payloads[0] == payloads[1],
            "{model}, approach {approach}: the payloads differ"
        );
    }
}

#[test]
fn smartcores_regressors_train_from_the_cli_load_back_checked_and_beat_the_mean() {
    // Issue #14 §6b: ridge, lasso, a decision tree and SVR, fitted by smartcore and kept as our
    // own checked data, trained and scored as the paper's five are (approach 1, 15 % held out).
    let l = common::official();
    let dir = common::tmp();
    let data = dir.path().join("a");
    let mut spec = tiny(Kind::A);
    // More images than approach 1 has features (343), which the linear models and SVR need.
    spec.grid = 0.12;
    spec.headings = 8;
    generate(&l, &spec, &|_| {}).save(&data).unwrap();
    let train = |model: &str, holdout: &str, out: &Path| {
        common::run(&[
            "train",
            "--data",
            common::p(&data),
            "--approach",
            "1",
            "--model",
            model,
            "--theta",
            "sincos",
            "--holdout",
            holdout,
            "--out",
            common::p(out),
        ])
    };
    let mae_x = |model: &str| -> f64 {
        let path = dir.path().join(format!("{model}.model"));
        let out = train(model, "15", &path);
        assert!(
            out.status.success(),
            "{model}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let m = Model::load(&path, Some(l.marker_set_hash())).unwrap();
        assert_eq!(format!("{:?}", m.header.model).to_lowercase(), model);
        let out = common::run(&[
            "eval",
            "--model",
            common::p(&path),
            "--data",
            common::p(&data),
        ]);
        let said = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{model}: {said}");
        eval_mae_x(&said)
    };
    let base = mae_x("baseline");
    let got: Vec<(&str, f64)> = ["ridge", "lasso", "tree", "svr"]
        .into_iter()
        .map(|m| (m, mae_x(m)))
        .collect();
    println!("held-out MAE x: baseline {base:.4} {got:.4?}");
    for &(m, e) in &got {
        assert!(
            e.is_finite() && base / e >= 2.0,
            "{m}: MAE x {e} vs baseline {base}"
        );
    }
    // Too few rows for a linear model of 343 features (90 % held out): refused, naming the
    // data, exit 2, nothing written.
    let refused = dir.path().join("refused.model");
    let out = train("ridge", "90", &refused);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(common::p(&data)) && err.contains("rows"),
        "{err}"
    );
    assert!(!refused.exists());
    // Table 2 is the paper's five: an extra model is refused there, before any work.
    let out = common::run(&[
        "paper", "--scale", "small", "--table", "2", "--model", "svr",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--table models"), "{err}");
}

#[test]
fn a_dataset_too_large_to_make_is_refused_before_any_work() {
    let dir = common::tmp();
    let out = dir.path().join("d");
    let o = common::run(&[
        "dataset",
        "--level",
        "levels/robotatfactory4.ron",
        "--kind",
        "a",
        "--grid",
        "0.002",
        "--headings",
        "63",
        "--out",
        common::p(&out),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("more than 5000000"));
    assert!(!out.exists(), "nothing written");
}

#[test]
fn a_job_trains_with_progress_and_the_model_swapped_into_a_roster_is_the_one_it_uses() {
    use rafsim::localization::{Estimates, LocalizerSpec, Motion, Roster, TickInput};
    use rafsim::model_store::{Ml2Training, train_ml2};
    use std::sync::{Arc, Mutex};
    let level = common::official();
    let seen = Mutex::new(Vec::new());
    let quick = |kind| {
        let how = Ml2Training {
            grid: 0.4,
            headings: 4,
            kind,
        };
        train_ml2(&level, &how, &|p| seen.lock().unwrap().push(p))
            .unwrap()
            .0
    };
    let a = Arc::new(quick(ModelKind::Baseline));
    let progress = seen.lock().unwrap().clone();
    assert!(progress.windows(2).all(|w| w[0] <= w[1]), "{progress:?}");
    assert_eq!(progress.last(), Some(&1.0));
    let b = Arc::new(quick(ModelKind::Knn));
    assert!(
        b.header.residual_sigma.is_some(),
        "held-out residuals measured"
    );
    // Markers seen from a few poses of dataset A, fed tick after tick.
    let mut spec = Spec::new(Kind::A);
    spec.grid = 0.5;
    spec.headings = 3;
    let frames: Vec<Vec<MarkerPose>> = generate(&level, &spec, &|_| {})
        .images
        .into_iter()
        .map(|i| i.markers)
        .filter(|m| !m.is_empty())
        .take(12)
        .collect();
    let specs = |m: &Arc<Model>| {
        vec![
            LocalizerSpec::MlPerMarker(m.clone()),
            LocalizerSpec::MlEkf(m.clone()),
        ]
    };
    let start = level.level.start_pose.into();
    let run = |roster: &mut Roster| {
        let mut out = Vec::new();
        let mut est = Estimates::default();
        for markers in &frames {
            let input = TickInput {
                odometry: Motion::default(),
                markers: Some(markers),
            };
            roster.update(&input, start, &mut est);
            out.push(est.clone());
        }
        out
    };
    let mut swapped = Roster::new(&specs(&a), &level, start);
    swapped.set_model(&b);
    let on_b = run(&mut Roster::new(&specs(&b), &level, start));
    assert_eq!(run(&mut swapped), on_b, "the swapped model, noise and all");
    assert_ne!(run(&mut Roster::new(&specs(&a), &level, start)), on_b);
}

/// Every regressor the window's jobs panel offers trains the default model's recipe on a
/// coarse dataset A (20 cm × 8 headings) without an error, and its model localizes the held-out
/// views as well as it did when measured (2026-12-18, this test's output, on the frames of the
/// analytic-coverage rasteriser): within 10 % of that held-out RMS in each of x, y and θ, and
/// never above 0.99× the mean's. A model that has stopped learning (the mean's RMS, ratio 1)
/// fails every kind; in θ every kind was ≤ 0.69× the mean, the forests, neighbours and
/// boosting ≤ 0.27×. (The example margin, 0.5× in x and y, no regressor reaches on so
/// coarse a dataset: the forest is 0.53× / 0.56×; the linear models, given per-marker
/// features, 0.90–0.98×. On the ray caster's frames before, Ridge and Lasso were 0.955× in x.
/// The default model's `marker-ridge`, measured 2026-12-24, is 0.24×, 0.14×, 0.05×.)
#[cfg(feature = "gui")]
#[test]
fn every_regressor_the_jobs_panel_offers_localizes_as_well_as_measured() {
    use rafsim::gui::jobs::Jobs;
    use rafsim::model_store::{Ml2Training, train_ml2};
    let level = common::official();
    let train = |kind| {
        let how = Ml2Training {
            grid: 0.2,
            headings: 8,
            kind,
        };
        let (m, rows, trained) =
            train_ml2(&level, &how, &|_| {}).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        assert!(
            trained < rows && trained > 100,
            "{kind:?}: {trained} of {rows}"
        );
        m.header.residual_sigma.unwrap()
    };
    // Held-out RMS over the mean's, x, y, θ, as measured.
    let measured = |kind| match kind {
        // On the views of markers it has a model for (24 rows or more; the rest predict NaN).
        ModelKind::MarkerRidge => [0.238, 0.144, 0.053],
        ModelKind::Rf => [0.525, 0.557, 0.267],
        ModelKind::Knn => [0.564, 0.617, 0.232],
        ModelKind::Mlp => [0.949, 0.632, 0.410],
        ModelKind::Gb => [0.658, 0.663, 0.266],
        ModelKind::Ridge => [0.974, 0.897, 0.672],
        ModelKind::Lasso => [0.981, 0.908, 0.689],
        ModelKind::Tree => [0.627, 0.796, 0.281],
        ModelKind::Svr => [0.926, 0.664, 0.426],
        other => panic!("{other:?} has no measurement here: add one"),
    };
    let mean = train(ModelKind::Baseline);
    assert!(Jobs::KINDS.contains(&ModelKind::Tree) && Jobs::KINDS.contains(&ModelKind::Ridge));
    let mut worse = Vec::new();
    for kind in Jobs::KINDS {
        let s = train(kind);
        let ratio = [s[0] / mean[0], s[1] / mean[1], s[2] / mean[2]];
        eprintln!(
            "{kind:?}: held-out RMS / the mean's: x {:.3}, y {:.3}, θ {:.3}",
            ratio[0], ratio[1], ratio[2]
        );
        let bound = measured(kind).map(|m: f64| (m * 1.1).min(0.99));
        if ratio.iter().zip(&bound).any(|(r, b)| r > b) {
            worse.push(format!("{kind:?}: {ratio:.3?} against at most {bound:.3?}"));
        }
    }
    assert!(worse.is_empty(), "{worse:#?}");
}

/// Views of dataset D (`rafsim dataset --kind d`, the official field, seed 0) as
/// `observations.csv` has them: the true robot pose and the detector's rvec/tvec of one marker.
fn d_views(file: &str) -> Vec<(rafsim::math::Pose2, MarkerPose)> {
    let text = std::fs::read_to_string(common::root().join("tests/data").join(file)).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("image"))
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (
                rafsim::math::Pose2::new(f[1], f[2], f[3].to_radians()),
                MarkerPose {
                    id: f[4] as u32,
                    rvec: [f[5], f[6], f[7]],
                    tvec: [f[8], f[9], f[10]],
                },
            )
        })
        .collect()
}

#[test]
fn flipped_views_of_d_are_resolved_by_the_mount_and_the_others_left_alone() {
    use rafsim::localization::{Flips, MarkerMap, Verdict, position_error};
    let l = common::official();
    let raw = MarkerMap::raw(&l);
    let checked = MarkerMap::new(&l);
    let flips = Flips::new(&l);
    // Real flips: far, grazing floor markers whose detected solution puts the robot > 0.2 m
    // away, tilted over. Each is turned into its upright solution near the truth, or dropped.
    let flipped = d_views("d_flipped_views.csv");
    assert!(flipped.len() >= 20, "{}", flipped.len());
    let mut recovered = 0;
    for (truth, m) in &flipped {
        let before = raw.robot_pose(m).unwrap().pose;
        assert!(position_error(&before, truth) > 0.2, "not a flip: {m:?}");
        let r = flips.resolve(m).unwrap();
        assert_ne!(r.verdict, Verdict::Kept, "{m:?}: tilt {:.1}°", r.tilt_deg);
        if let Some(after) = checked.checked_robot_pose(m) {
            let e = position_error(&after.pose, truth);
            assert!(e < 0.15, "{m:?}: {e:.3} m after the flip");
            recovered += 1;
        }
        // ML approach 2 is given the same upright solution (or nothing).
        let ml = flips.resolve_all(std::slice::from_ref(m));
        assert!(ml.iter().all(|x| *x == r.marker) && ml.len() <= 1);
    }
    assert!(
        recovered * 10 >= flipped.len() * 8,
        "only {recovered} of {} flips recovered, the rest dropped",
        flipped.len()
    );
    // Views the detector got right are kept as they are: the same robot pose.
    let good = d_views("d_good_views.csv");
    assert!(good.len() >= 100);
    let mut kept = 0;
    for (truth, m) in &good {
        let before = raw.robot_pose(m).unwrap().pose;
        assert!(position_error(&before, truth) < 0.2);
        if let Some(after) = checked.checked_robot_pose(m) {
            assert_eq!(after.pose, before, "{m:?}");
            kept += 1;
        }
    }
    assert!(
        kept * 100 >= good.len() * 98,
        "{kept} of {} kept",
        good.len()
    );
}

#[test]
fn a_wall_markers_two_upright_solutions_are_both_handed_on_and_the_ekf_takes_the_predicted_one() {
    use rafsim::localization::{Ekf, Flips, Localizer, MarkerMap, Motion, TickInput};
    use rafsim::localization::{LocalizerId, Verdict, position_error};
    let l = common::official();
    let raw = MarkerMap::raw(&l);
    let flips = Flips::new(&l);
    // Wall markers whose detected solution is > 0.2 m off and still upright: turned the other way
    // about the vertical, which up cannot tell. Both are handed on; the other one is mostly the
    // truth.
    let views = d_views("d_ambiguous_wall_views.csv");
    assert!(views.len() >= 20, "{}", views.len());
    let (mut other_near, mut ekf_near, mut raw_fixed) = (0, 0, 0);
    for (truth, m) in &views {
        let r = flips.resolve(m).unwrap();
        assert_eq!(r.verdict, Verdict::Kept, "{m:?}");
        let other = r
            .other
            .unwrap_or_else(|| panic!("{m:?}: no other solution"));
        if position_error(&raw.robot_pose(&other).unwrap().pose, truth) < 0.15 {
            other_near += 1;
        }
        // A filter that knows roughly where it is (here: at the truth) takes the other solution
        // and stays; without the flip check the view fails its gate.
        let frame = [*m];
        let input = TickInput {
            odometry: Motion::default(),
            markers: Some(&frame),
        };
        let mut ekf = Ekf::new(LocalizerId::AnalyticEkf, MarkerMap::new(&l), Some(*truth));
        ekf.update(&input);
        let e = ekf.estimate().unwrap();
        if e.fix && position_error(&e.pose, truth) < 0.02 {
            ekf_near += 1;
        }
        let mut plain = Ekf::new(LocalizerId::AnalyticEkf, MarkerMap::raw(&l), Some(*truth));
        plain.update(&input);
        raw_fixed += usize::from(plain.estimate().unwrap().fix);
    }
    assert!(
        other_near * 10 >= views.len() * 8,
        "{other_near} of {}",
        views.len()
    );
    assert!(
        ekf_near * 10 >= views.len() * 8,
        "{ekf_near} of {}",
        views.len()
    );
    assert!(
        raw_fixed * 10 <= views.len(),
        "{raw_fixed} of {} passed the gate raw",
        views.len()
    );
}

#[test]
fn the_second_solution_computed_again_is_the_detectors_own() {
    use rafsim::localization::Flips;
    let l = common::official();
    let flips = Flips::new(&l);
    let scene = rafsim::field::render_scene(&l);
    let vision = rafsim::vision::Vision::new(
        rafsim::vision::Backend::Rust,
        l.dictionary,
        rafsim::field::marker_sizes(&l.level),
    );
    let mut renderer = rafsim::camera::render::Renderer::new(&l.camera);
    let mut compared = 0;
    for pose in rafsim::lab::parity::field_poses(&l, 30) {
        let frame = renderer.render(
            &scene,
            &[],
            &pose,
            &rafsim::camera::render::RenderOptions::default(),
        );
        let img = rafsim::vision::frame_image(&frame);
        for o in vision.observe(&img, &l.camera).unwrap() {
            let alt = flips.alternative(&MarkerPose::from(&o)).unwrap();
            let dr = rafsim::math::matrix_from_rodrigues(glam::DVec3::from(alt.rvec)).transpose()
                * o.alternative.rotation();
            let angle = ((dr.x_axis.x + dr.y_axis.y + dr.z_axis.z - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            let dt = (glam::DVec3::from(alt.tvec) - glam::DVec3::from(o.alternative.tvec)).length();
            let d = glam::DVec3::from(o.tvec).length();
            assert!(
                angle < 5.0 && dt < 0.02 * d,
                "id {}: {angle:.2}°, {dt:.4} m at {d:.2} m",
                o.id
            );
            compared += 1;
        }
    }
    assert!(compared > 50, "{compared}");
}

#[test]
fn an_ekf_started_half_a_metre_off_is_lost_and_finds_itself_again() {
    use rafsim::localization::{
        Ekf, Localizer, LocalizerId, MarkerMap, Motion, TickInput, position_error,
    };
    let l = common::official();
    let scene = rafsim::field::render_scene(&l);
    let vision = rafsim::vision::Vision::new(
        rafsim::vision::Backend::Rust,
        l.dictionary,
        rafsim::field::marker_sizes(&l.level),
    );
    let truth = rafsim::math::Pose2::new(0.1, -0.25, 0.4);
    let frame = rafsim::camera::render::Renderer::new(&l.camera).render(
        &scene,
        &[],
        &truth,
        &rafsim::camera::render::RenderOptions::default(),
    );
    let seen: Vec<MarkerPose> = vision
        .observe(&rafsim::vision::frame_image(&frame), &l.camera)
        .unwrap()
        .iter()
        .map(MarkerPose::from)
        .collect();
    assert!(seen.len() >= 2, "{}", seen.len());
    let wrong = rafsim::math::Pose2::new(truth.x - 0.5, truth.y + 0.2, truth.theta);
    let run = |relocalize_after: u32| {
        let mut ekf = Ekf::new(LocalizerId::AnalyticEkf, MarkerMap::new(&l), Some(wrong));
        ekf.relocalize_after = relocalize_after;
        let mut found_at = None;
        for k in 0..40 {
            ekf.update(&TickInput {
                odometry: Motion::default(),
                markers: Some(&seen),
            });
            if found_at.is_none() && position_error(&ekf.estimate().unwrap().pose, &truth) < 0.02 {
                found_at = Some(k);
            }
        }
        (found_at, ekf.estimate().unwrap().pose)
    };
    // The markers all fail the gate at first (the filter is sure of the wrong pose); after 15
    // such frames it starts again from them.
    let (found, end) = run(15);
    assert_eq!(found, Some(15), "{end:?}");
    // Without that it stays lost: every measurement is 0.5 m from where it believes it is.
    let (never, stuck) = run(0);
    assert_eq!(never, None, "{stuck:?}");
    assert!(position_error(&stuck, &wrong) < 0.01, "{stuck:?}");
}

#[test]
fn the_readme_tour_shows_markers_correcting_the_odometrys_drift_and_the_ml_model_helping() {
    // The README's tour, as a user runs it: every localizer's mean error along the route.
    let dir = common::tmp();
    let out = common::run(&[
        "drive",
        "--level",
        "levels/robotatfactory4.ron",
        "--route",
        "levels/routes/tour.ron",
        "--out",
        common::p(&dir.path().join("tour.csv")),
        "--localize",
        common::p(&dir.path().join("estimates.csv")),
        "--plot",
        common::p(&dir.path().join("tour.png")),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mean = |name: &str| -> f64 {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("no {name} in\n{text}"));
        line.split("mean ")
            .nth(1)
            .unwrap()
            .split(" mm")
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let (odo, analytic, ml2, fused) = (
        mean("odometry"),
        mean("analytic-ekf"),
        mean("ml2"),
        mean("ml2-ekf"),
    );
    // Dead reckoning drifts centimetres (the default robot's systematic errors); the marker
    // localizers correct it; ML approach 2 alone within 30 mm, fused in the EKF within 15 mm.
    assert!(odo > 30.0, "odometry {odo} mm");
    assert!(
        analytic < 10.0 && analytic < odo / 5.0,
        "analytic EKF {analytic} mm"
    );
    assert!(ml2 <= 30.0 && ml2 < odo, "ML approach 2 {ml2} mm");
    assert!(fused <= 15.0 && fused < ml2, "ML fused {fused} mm");
    // The figure (issue #14 §7): every localizer's path drawn in its colour, labelled with its
    // mean error as printed.
    let png = image::open(dir.path().join("tour.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (1700, 720));
    for (name, rgb) in [
        ("odometry", [150, 150, 150]),
        ("analytic-ekf", [31, 119, 180]),
        ("ml2", [255, 127, 14]),
        ("ml2-ekf", [44, 160, 44]),
    ] {
        let n = png.pixels().filter(|p| p.0 == rgb).count();
        assert!(n > 300, "{name}: {n} pixels of its colour");
    }
}

/// `rafsim dataset` takes its share from a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, and
/// the count the job file sets) when no `--shard` is given; `dataset merge` joins the shares
/// into the unsharded files, byte for byte.
#[test]
fn dataset_shards_from_an_indexed_job_merge_to_the_unsharded_files() {
    let dir = common::tmp();
    let out = |n: &str| common::p(&dir.path().join(n)).to_string();
    let level = common::p(&common::official_path()).to_string();
    let make = |name: &str, env: &[(&str, &str)]| {
        let mut cmd = std::process::Command::new(common::bin());
        cmd.args(["dataset", "--level", &level, "--kind", "a"])
            .args(["--grid", "0.25", "--headings", "3", "--out", &out(name)])
            .current_dir(common::root());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let o = cmd.output_within(common::RUN_LIMIT);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    make("whole", &[]);
    make(
        "k0",
        &[("JOB_COMPLETION_INDEX", "0"), ("RAFSIM_SHARD_COUNT", "2")],
    );
    make(
        "k1",
        &[("JOB_COMPLETION_INDEX", "1"), ("RAFSIM_SHARD_COUNT", "2")],
    );
    let o = common::run(&[
        "dataset",
        "merge",
        "--out",
        &out("merged"),
        &out("k1"),
        &out("k0"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["observations.csv", "images.csv", "meta.json"] {
        let a = std::fs::read(dir.path().join("whole").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("merged").join(f)).unwrap();
        assert!(a == b, "{f} differs after merging the job's shards");
    }
    // One share alone is not the dataset; an index past the count is refused as input.
    let k0 = std::fs::read(dir.path().join("k0").join("images.csv")).unwrap();
    assert_ne!(
        k0,
        std::fs::read(dir.path().join("whole").join("images.csv")).unwrap()
    );
    let o = std::process::Command::new(common::bin())
        .args([
            "dataset",
            "--level",
            &level,
            "--kind",
            "a",
            "--out",
            &out("bad"),
        ])
        .env("JOB_COMPLETION_INDEX", "2")
        .env("RAFSIM_SHARD_COUNT", "2")
        .output_within(common::RUN_LIMIT);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("JOB_COMPLETION_INDEX"));
}

/// A new user's first ML match: the default model is trained into the empty cache, the user is
/// told so (where it goes, and its held-out error), and the file is written there; the second
/// run reads it back (nothing trained) and reports the same match byte for byte; a file in its
/// place made from other inputs is refused and trained again. About 30 s (two trainings); once,
/// in the default test run.
#[cfg(not(feature = "opencv"))]
#[test]
fn the_default_model_is_trained_at_first_use_and_read_back_after() {
    let dir = common::tmp();
    let cache = dir.path().join("a fresh cache");
    let report = |name: &str| dir.path().join(name);
    let play = |name: &str| {
        std::process::Command::new(common::bin())
            .args([
                "match",
                "levels/scenarios/round1_ml_ekf.ron",
                "--time-limit",
                "3",
            ])
            .arg("--report")
            .arg(report(name))
            .env("RAFSIM_CACHE", &cache)
            .current_dir(common::root())
            .output_within(common::RUN_LIMIT)
    };
    let first = play("first.json");
    let err = String::from_utf8_lossy(&first.stderr);
    // Three seconds cannot score: the expectations fail (exit 1), the match itself ran.
    assert_eq!(first.status.code(), Some(1), "{err}");
    let said = format!(
        "training the default ML model (first use; cached as {}/ml2-marker-ridge-",
        cache.display()
    );
    assert!(err.contains(&said), "{err}");
    assert!(err.contains("held-out RMS error"), "{err}");
    let files: Vec<_> = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        files.len() == 1 && files[0].ends_with(".model"),
        "{files:?}"
    );
    let second = play("second.json");
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(!err.contains("training"), "read from the cache: {err}");
    assert_eq!(
        std::fs::read(report("first.json")).unwrap(),
        std::fs::read(report("second.json")).unwrap()
    );
    // A model file made from other inputs under the name the store looks for (copied in, or a
    // store a build with another renderer wrote): refused with both keys said, trained again,
    // and the match the same as with the model made for these inputs.
    let path = std::path::Path::new(&cache).join(&files[0]);
    let mut m = rafsim::ml::model::Model::load(&path, None).unwrap();
    let key = m.header.inputs.clone().expect("the store records the key");
    assert!(files[0].contains(&key), "{} names {key}", files[0]);
    m.header.inputs = Some("0123456789abcdef".into());
    m.save(&path).unwrap();
    let third = play("third.json");
    let err = String::from_utf8_lossy(&third.stderr);
    assert_eq!(third.status.code(), Some(1), "{err}");
    assert!(
        err.contains("made from other inputs (key 0123456789abcdef;")
            && err.contains(&format!("make {key}): train it again"))
            && err.contains("training the default ML model again"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(report("first.json")).unwrap(),
        std::fs::read(report("third.json")).unwrap()
    );
}
