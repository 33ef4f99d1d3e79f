//! `rafsim paper`: regenerates the datasets, trains, evaluates and writes the paper's Tables 2, 3
//! and 4 (markdown and CSV), each value beside the paper's, plus the honest protocol the paper did
//! not run: train on A, test on D (positions never seen in training), θ by (sin, cos), and the
//! EKFs (analytic, and ML approach 2 fused) along D's route.

use std::fmt::Write as _;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::level::LoadedLevel;
use crate::localization::{Ekf, Localizer, MarkerFix, MarkerMap, MlMarkers, TickInput, average};
use crate::math::{Pose2, wrap_angle};
use crate::ml::dataset::{
    Dataset, Image, Kind, Spec, generate, per_image, per_marker, split, take, take_rows, theta_deg,
};
use crate::ml::features::approach2;
use crate::ml::metrics::{Metrics, metrics};
use crate::ml::model::{Approach, Model, ModelKind, Targets, Theta};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scale {
    /// Minutes on 2 cores: A on a 4 cm grid × 16 headings, B at 4 × the paper's steps × 4
    /// headings, D with 300 images.
    Small,
    /// The paper's: A on a 1 cm grid × 63 headings, B at 10, 5, 2.5, 1 mm × 63 headings, D ~500.
    Full,
}

/// The parts of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Section {
    /// Table 2: every model, approach 1, on A.
    #[value(name = "2")]
    Table2,
    /// Table 3: RF on B1–B4.
    #[value(name = "3")]
    Table3,
    /// Table 4: analytic vs RF approach 2 on D.
    #[value(name = "4")]
    Table4,
    /// Trained on A, tested on D; the EKFs along D.
    Beyond,
}

pub struct Config {
    pub scale: Scale,
    pub seed: u64,
    /// Where datasets are kept: one found there with the same spec is read instead of
    /// generated; one generated is saved there.
    pub data: Option<std::path::PathBuf>,
    pub sections: Vec<Section>,
    /// Table 2's models.
    pub models: Vec<ModelKind>,
}

impl Config {
    pub fn new(scale: Scale, seed: u64) -> Self {
        Self {
            scale,
            seed,
            data: None,
            sections: vec![
                Section::Table2,
                Section::Table3,
                Section::Table4,
                Section::Beyond,
            ],
            models: vec![
                ModelKind::Baseline,
                ModelKind::Gb,
                ModelKind::Knn,
                ModelKind::Mlp,
                ModelKind::Rf,
            ],
        }
    }

    pub fn spec(&self, kind: Kind) -> Spec {
        let mut s = Spec::new(kind);
        s.seed = self.seed;
        if self.scale == Scale::Small {
            // 4 cm, not 5: on a 5 cm grid KNN's five neighbours are too far apart for it to be
            // 5× better than the baseline in y (4.5×; 5.6× on 4 cm, 20× at full scale).
            s.grid = 0.04;
            s.headings = if matches!(kind, Kind::A | Kind::C) {
                16
            } else {
                4
            };
            s.route_images = 300;
            s.b_step_factor = 4.0;
        }
        s
    }
}

/// One evaluated model: metrics per target, training and response time.
#[derive(Debug, Clone)]
pub struct Evaluated {
    pub name: String,
    pub m: [Metrics; 3],
    pub train_s: f64,
    pub response_ms: f64,
    /// [`Model::training_note`].
    pub note: String,
}

/// Trains `kind` on rows `train` and evaluates on `test`.
#[allow(clippy::too_many_arguments)]
pub fn train_eval(
    kind: ModelKind,
    approach: Approach,
    theta: Theta,
    f: &[f64],
    d: usize,
    t: (&[f64], &[f64], &[f64]),
    train: &[usize],
    test: &[usize],
    hash: u64,
    seed: u64,
) -> Result<Evaluated, String> {
    let (xt, yt, tt) = (take(t.0, train), take(t.1, train), take(t.2, train));
    let model = Model::train(
        kind,
        approach,
        theta,
        &take_rows(f, d, train),
        d,
        &Targets {
            x: &xt,
            y: &yt,
            theta_deg: &tt,
        },
        hash,
        seed,
    )?;
    let ftest = take_rows(f, d, test);
    let start = std::time::Instant::now();
    let pred = model.predict(&ftest)?;
    let response_ms = start.elapsed().as_secs_f64() * 1e3 / test.len().max(1) as f64;
    let px: Vec<f64> = pred.iter().map(|p| p.0).collect();
    let py: Vec<f64> = pred.iter().map(|p| p.1).collect();
    let pt: Vec<f64> = pred.iter().map(|p| p.2).collect();
    Ok(Evaluated {
        name: format!("{kind:?}"),
        m: [
            metrics(&take(t.0, test), &px, false),
            metrics(&take(t.1, test), &py, false),
            // The paper compares θ in [0, 360) without wrapping; sin/cos results wrap.
            metrics(&take(t.2, test), &pt, theta == Theta::Sincos),
        ],
        train_s: model.header.train_seconds,
        response_ms,
        note: model.training_note(),
    })
}

/// The paper's Table 2 values (Baseline, GB, KNR, MLP, RF), by row.
const PAPER_T2: &[(&str, [f64; 5])] = &[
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

/// Table 2's columns, in the paper's order (`PAPER_T2`'s).
const T2_COLS: [&str; 5] = ["Baseline", "GB", "KNR", "MLP", "RF"];

/// Table 2 as markdown and CSV from its columns (any subset of `T2_COLS`, put in the paper's
/// order), each beside the paper's; `kept` names the columns that came from an earlier run.
fn table2_files(cols: &[(String, Vec<f64>)], kept: &[String]) -> (String, String) {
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
fn read_table2_csv(path: &Path) -> Result<Vec<(String, Vec<f64>)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| format!("{}: empty", path.display()))?
        .split(',')
        .collect();
    if header.first() != Some(&"metric") {
        return Err(format!(
            "{}:1: a Table 2 CSV starts with \"metric\"",
            path.display()
        ));
    }
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let mut at = Vec::new();
    for (i, h) in header.iter().enumerate().skip(1) {
        if T2_COLS.contains(h) {
            cols.push((h.to_string(), Vec::new()));
            at.push(i);
        } else if !h.ends_with(" (paper)") {
            return Err(format!("{}:1: unknown column {h:?}", path.display()));
        }
    }
    for (r, want) in PAPER_T2.iter().map(|r| r.0).enumerate() {
        let line_no = r + 2;
        let line = lines
            .next()
            .ok_or_else(|| format!("{}:{line_no}: missing row {want:?}", path.display()))?;
        let cells: Vec<&str> = line.split(',').collect();
        if cells.first() != Some(&want) || cells.len() != header.len() {
            return Err(format!(
                "{}:{line_no}: expected row {want:?} with {} cells",
                path.display(),
                header.len()
            ));
        }
        for ((name, values), &i) in cols.iter_mut().zip(&at) {
            let v = cells[i].parse::<f64>().map_err(|e| {
                format!("{}:{line_no}: {name}: {:?}: {e}", path.display(), cells[i])
            })?;
            values.push(v);
        }
    }
    Ok(cols)
}

fn row_value(e: &Evaluated, row: usize) -> f64 {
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

fn fmt(v: f64) -> String {
    if v.is_nan() {
        "-".into()
    } else if v.fract() == 0.0 && v.abs() >= 1.0 {
        // Counts (images) and the paper's whole seconds.
        format!("{v:.0}")
    } else if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.4}")
    }
}

/// A table as markdown and CSV: rows, then columns (ours, paper) per approach.
fn table(
    title: &str,
    rows: &[&str],
    cols: &[String],
    ours: &[Vec<f64>],
    paper: Option<&[Vec<f64>]>,
) -> (String, String) {
    let mut md = format!("### {title}\n\n| metric |");
    let mut csv = String::from("metric");
    for c in cols {
        let _ = write!(md, " {c} |");
        let _ = write!(csv, ",{c}");
        if paper.is_some() {
            let _ = write!(md, " {c} (paper) |");
            let _ = write!(csv, ",{c} (paper)");
        }
    }
    md.push_str("\n|---|");
    for _ in 0..cols.len() * if paper.is_some() { 2 } else { 1 } {
        md.push_str("---|");
    }
    md.push('\n');
    csv.push('\n');
    for (r, name) in rows.iter().enumerate() {
        let _ = write!(md, "| {name} |");
        let _ = write!(csv, "{name}");
        for c in 0..cols.len() {
            let _ = write!(md, " {} |", fmt(ours[c][r]));
            let _ = write!(csv, ",{}", ours[c][r]);
            if let Some(p) = paper {
                let _ = write!(md, " {} |", fmt(p[c][r]));
                let _ = write!(csv, ",{}", p[c][r]);
            }
        }
        md.push('\n');
        csv.push('\n');
    }
    (md, csv)
}

/// Table 2: every model, approach 1, on A's 15 % split.
pub fn table2(
    a: &Dataset,
    hash: u64,
    seed: u64,
    models: &[ModelKind],
) -> Result<Vec<Evaluated>, String> {
    let layout = &a.meta.layout;
    let (f, x, y, t) = per_image(&a.images, layout);
    let d = layout.approach1_len();
    let (train, test) = split(x.len(), seed);
    models
        .iter()
        .map(|&k| {
            train_eval(
                k,
                Approach::PerImage,
                Theta::Deg,
                &f,
                d,
                (&x, &y, &t),
                &train,
                &test,
                hash,
                seed,
            )
        })
        .collect()
}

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

/// Everything `rafsim paper` writes, as text.
pub struct Report {
    pub files: Vec<(String, String)>,
    pub table2: Vec<Evaluated>,
    /// Table 2's columns of this run: the model's name as in the table, its values by row.
    pub table2_cols: Vec<(String, Vec<f64>)>,
    /// Table 4: (analytic, RF approach 2) per marker on D, floor markers.
    pub table4: Option<[[Metrics; 3]; 2]>,
    /// The rows of "beyond the paper", by method name.
    pub beyond: Vec<(String, [Metrics; 3])>,
}

/// Generates, trains, evaluates; `log` reports progress.
pub fn run(level: &LoadedLevel, cfg: &Config, log: &dyn Fn(&str)) -> Result<Report, String> {
    let hash = level.marker_set_hash();
    let floor: std::collections::HashSet<u32> =
        level.level.floor_markers.iter().map(|m| m.id).collect();
    // A dataset, and its generation time when it was not read from `cfg.data`.
    let make = |kind: Kind| -> Result<(Dataset, Option<f64>), String> {
        let spec = cfg.spec(kind);
        let t = std::time::Instant::now();
        let dir = cfg.data.as_ref().map(|d| d.join(format!("{kind:?}")));
        if let Some(dir) = dir.as_ref().filter(|d| d.join("meta.json").exists()) {
            let d = Dataset::load(dir)?;
            let want = crate::ml::dataset::poses(level, &spec).len() as u64;
            let m = &d.meta;
            if m.kind != kind
                || m.grid_m != spec.step()
                || m.headings != spec.headings
                || m.seed != spec.seed
                || m.marker_set_hash != format!("{hash:016x}")
                || m.poses != want
            {
                return Err(format!(
                    "{}: a dataset {kind:?} of another spec or level ({} poses of step {} m, {} \
                     headings, seed {}; this run wants {want} of step {} m, {} headings, seed {}): \
                     move it away or pass another --data",
                    dir.display(),
                    m.poses,
                    m.grid_m,
                    m.headings,
                    m.seed,
                    spec.step(),
                    spec.headings,
                    spec.seed
                ));
            }
            log(&format!(
                "dataset {kind:?}: read {} images from {}",
                m.images,
                dir.display()
            ));
            return Ok((d, None));
        }
        log(&format!("dataset {kind:?}: generating"));
        let d = generate(level, &spec, &|_| {});
        log(&format!(
            "dataset {kind:?}: {} images ({} rejected), {} markers, {:.1} s",
            d.meta.images,
            d.meta.rejected_images,
            d.meta.observations,
            t.elapsed().as_secs_f64()
        ));
        if let Some(dir) = &dir {
            d.save(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        Ok((d, Some(t.elapsed().as_secs_f64())))
    };
    let mut files = Vec::new();
    let mut summary = String::new();
    let want = |s: Section| cfg.sections.contains(&s);
    let need_a = want(Section::Table2) || want(Section::Table4) || want(Section::Beyond);
    let a = if need_a {
        let (a, a_secs) = make(Kind::A)?;
        let how = a_secs.map_or("read from disk".to_string(), |s| {
            format!("generated in {s:.1} s")
        });
        let _ = writeln!(summary, "Dataset A: {} images, {how}.", a.meta.images);
        Some(a)
    } else {
        None
    };
    let rows: Vec<&str> = PAPER_T2.iter().map(|r| r.0).collect();
    let mut t2 = Vec::new();
    let mut t2_cols = Vec::new();
    let mut table4 = None;
    let mut beyond = Vec::new();

    // Table 2.
    if let (true, Some(a)) = (want(Section::Table2), &a) {
        log(&format!("table 2: training {:?} on A (85/15)", cfg.models));
        t2 = table2(a, hash, cfg.seed, &cfg.models)?;
        for e in t2.iter().filter(|e| !e.note.is_empty()) {
            log(&format!("table 2: {}: {}", e.name, e.note));
        }
        let names = |k: &ModelKind| match k {
            ModelKind::Baseline => 0,
            ModelKind::Gb => 1,
            ModelKind::Knn => 2,
            ModelKind::Mlp => 3,
            ModelKind::Rf => 4,
        };
        t2_cols = cfg
            .models
            .iter()
            .zip(&t2)
            .map(|(k, e)| {
                let values = (0..rows.len()).map(|r| row_value(e, r)).collect();
                (T2_COLS[names(k)].to_string(), values)
            })
            .collect();
        let (md, csv) = table2_files(&t2_cols, &[]);
        files.push(("table2.csv".into(), csv));
        files.push(("table2.md".into(), md));
    }

    // Table 3.
    if want(Section::Table3) {
        log("table 3: RF on B1..B4");
        let mut t3_ours = Vec::new();
        let mut t3_cols = Vec::new();
        for kind in [Kind::B1, Kind::B2, Kind::B3, Kind::B4] {
            let (b, _) = make(kind)?;
            let e = table2(&b, hash, cfg.seed, &[ModelKind::Rf])?.remove(0);
            t3_cols.push(format!("{kind:?} ({} mm)", b.meta.grid_m * 1000.0));
            t3_ours.push(
                (0..12)
                    .map(|r| row_value(&e, r))
                    .chain([b.meta.images as f64])
                    .collect::<Vec<f64>>(),
            );
        }
        let mut rows3: Vec<&str> = rows[..12].to_vec();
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
        files.push(("table3.csv".into(), csv));
        files.push(("table3.md".into(), md + note));
    }

    // Table 4: RF on all of C (= A per marker), floor markers only; analytic vs ML on D.
    let d = if want(Section::Table4) || want(Section::Beyond) {
        Some(make(Kind::D)?.0)
    } else {
        None
    };
    if let (true, Some(a), Some(d)) = (want(Section::Table4), &a, &d) {
        log("table 4: RF approach 2 on all of C (floor markers), analytic vs ML on D");
        let is_floor = |id: u32| floor.contains(&id);
        let (fc, xc, yc, tc) = per_marker(&a.images, &is_floor);
        let rf2 = Model::train(
            ModelKind::Rf,
            Approach::PerMarker,
            Theta::Deg,
            &fc,
            7,
            &Targets {
                x: &xc,
                y: &yc,
                theta_deg: &tc,
            },
            hash,
            cfg.seed,
        )?;
        let mut map = MarkerMap::new(level);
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
        table4 = Some([analytic, ml]);
        let rows4 = [
            "MAE x [m]",
            "MAE y [m]",
            "MAE θ [°]",
            "RMSE x [m]",
            "RMSE y [m]",
            "RMSE θ [°]",
            "NRMSE x",
            "NRMSE y",
            "NRMSE θ",
            "rel. error x [%]",
            "rel. error y [%]",
            "rel. error θ [%]",
        ];
        let col4 = |m: &[Metrics; 3]| -> Vec<f64> {
            (0..12)
                .map(|r| {
                    let t = r % 3;
                    match r / 3 {
                        0 => m[t].mae,
                        1 => m[t].rmse,
                        2 => m[t].nrmse,
                        _ => m[t].rel_error_pct,
                    }
                })
                .collect()
        };
        let paper4 = vec![
            vec![
                0.028, 0.031, 6.00, 0.034, 0.037, 8.89, 0.023, 0.044, 0.025, 29.6, 35.9, 17.2,
            ],
            vec![
                0.022, 0.023, 7.27, 0.037, 0.043, 14.91, 0.025, 0.051, 0.041, 27.6, 22.2, 17.3,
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
            &[col4(&analytic), col4(&ml)],
            Some(&paper4),
        );
        files.push(("table4.csv".into(), csv));
        files.push(("table4.md".into(), md));
    }

    // The honest protocol.
    if let (true, Some(a), Some(d)) = (want(Section::Beyond), &a, &d) {
        log("honest protocol: approach 1 trained on A, tested on D; EKFs along D");
        let layout = &a.meta.layout;
        let (fa, xa, ya, ta) = per_image(&a.images, layout);
        let (fd, xd, yd, td) = per_image(&d.images, layout);
        let dlen = layout.approach1_len();
        let mut honest = String::from(
            "\n### Beyond the paper: trained on A, tested on D (positions never seen in training)\n\n| method | MAE x [m] | MAE y [m] | MAE θ [°] (wrapped) | RMSE x [m] | RMSE y [m] | RMSE θ [°] |\n|---|---|---|---|---|---|---|\n",
        );
        let mut honest_csv =
            String::from("method,mae_x,mae_y,mae_theta_deg,rmse_x,rmse_y,rmse_theta_deg\n");
        let mut push = |name: &str, m: &[Metrics; 3]| {
            beyond.push((name.to_string(), *m));
            let _ = writeln!(
                honest,
                "| {name} | {:.4} | {:.4} | {:.2} | {:.4} | {:.4} | {:.2} |",
                m[0].mae, m[1].mae, m[2].mae, m[0].rmse, m[1].rmse, m[2].rmse
            );
            let _ = writeln!(
                honest_csv,
                "{name},{},{},{},{},{},{}",
                m[0].mae, m[1].mae, m[2].mae, m[0].rmse, m[1].rmse, m[2].rmse
            );
        };
        for theta in [Theta::Deg, Theta::Sincos] {
            let m = Model::train(
                ModelKind::Rf,
                Approach::PerImage,
                theta,
                &fa,
                dlen,
                &Targets {
                    x: &xa,
                    y: &ya,
                    theta_deg: &ta,
                },
                hash,
                cfg.seed,
            )?;
            let pred = m.predict(&fd)?;
            let col = |k: usize| {
                pred.iter()
                    .map(|p| [p.0, p.1, p.2][k])
                    .collect::<Vec<f64>>()
            };
            push(
                &format!("RF approach 1, θ {theta:?}"),
                &[
                    metrics(&xd, &col(0), false),
                    metrics(&yd, &col(1), false),
                    metrics(&td, &col(2), true),
                ],
            );
        }
        let per_image_avg = |preds: &dyn Fn(&Image) -> Vec<Pose2>| {
            let pairs: Vec<(Pose2, Pose2)> = d
                .images
                .iter()
                .filter_map(|im| average(&preds(im)).map(|p| (p, im.pose)))
                .collect();
            pose_metrics(&pairs)
        };
        let full_map = MarkerMap::new(level);
        push(
            "analytic, per image (mean of markers)",
            &per_image_avg(&|im| {
                im.markers
                    .iter()
                    .filter_map(|m| full_map.robot_pose(m))
                    .map(|r| r.pose)
                    .collect()
            }),
        );
        // Approach 2 on 85 % of C; the other 15 % measures its noise for the fused EKF.
        let (fc_all, xc_all, yc_all, tc_all) = per_marker(&a.images, &|_| true);
        let (tr, va) = split(xc_all.len(), cfg.seed);
        let tgt = |idx: &[usize]| (take(&xc_all, idx), take(&yc_all, idx), take(&tc_all, idx));
        let (x_tr, y_tr, t_tr) = tgt(&tr);
        let (x_va, y_va, t_va) = tgt(&va);
        let mut rf2_all = Model::train(
            ModelKind::Rf,
            Approach::PerMarker,
            Theta::Deg,
            &take_rows(&fc_all, 7, &tr),
            7,
            &Targets {
                x: &x_tr,
                y: &y_tr,
                theta_deg: &t_tr,
            },
            hash,
            cfg.seed,
        )?;
        let sigma = rf2_all.measure_residuals(
            &take_rows(&fc_all, 7, &va),
            &Targets {
                x: &x_va,
                y: &y_va,
                theta_deg: &t_va,
            },
        )?;
        push(
            "RF approach 2 (85 % of C), per image (mean of markers)",
            &per_image_avg(&|im| {
                crate::localization::MlPerMarker::per_marker(&rf2_all, &im.markers)
            }),
        );
        let start = d.images.first().map(|i| i.pose);
        let mut ekf_a = Ekf::new("analytic-ekf", MarkerMap::new(level), start);
        push(
            "analytic EKF along D (odometry + markers)",
            &along_route(&mut ekf_a, d, cfg.seed),
        );
        let mut ekf_ml = Ekf::new(
            "ml2-ekf",
            MlMarkers {
                model: std::sync::Arc::new(rf2_all),
                sigma,
            },
            start,
        );
        push(
            &format!(
                "RF approach 2 fused in the EKF along D (noise from held-out residuals: {:.0} mm, {:.0} mm, {:.1}°)",
                sigma[0] * 1e3,
                sigma[1] * 1e3,
                sigma[2].to_degrees()
            ),
            &along_route(&mut ekf_ml, d, cfg.seed),
        );
        files.push(("honest.csv".into(), honest_csv));
        files.push(("beyond.md".into(), honest));
    }
    if !summary.is_empty() {
        files.push(("datasets.md".into(), summary));
    }
    Ok(Report {
        files,
        table2: t2,
        table2_cols: t2_cols,
        table4,
        beyond,
    })
}

/// The parts of `README.md`, in order: written by this run or an earlier one into the same
/// folder (a run of some tables keeps the others').
const README_PARTS: &[&str] = &[
    "datasets.md",
    "table2.md",
    "table3.md",
    "table4.md",
    "beyond.md",
];

/// Writes the report's files into `out`, then `README.md` from every part found there.
///
/// Table 2's columns for models this run did not train are kept from the table2.csv already
/// in `out`, so models can be run one at a time at full scale.
pub fn write(report: &Report, out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = report.files.clone();
    let earlier = out.join("table2.csv");
    if !report.table2_cols.is_empty() && earlier.exists() {
        let mut cols = report.table2_cols.clone();
        let mut kept = Vec::new();
        for (name, values) in read_table2_csv(&earlier)? {
            if !cols.iter().any(|(n, _)| *n == name) {
                kept.push(name.clone());
                cols.push((name, values));
            }
        }
        kept.sort_by_key(|n| T2_COLS.iter().position(|c| c == n));
        let (md, csv) = table2_files(&cols, &kept);
        for (name, text) in &mut files {
            match name.as_str() {
                "table2.csv" => *text = csv.clone(),
                "table2.md" => *text = md.clone(),
                _ => {}
            }
        }
    }
    for (name, text) in &files {
        crate::io::write_atomic(&out.join(name), text.as_bytes())
            .map_err(|e| format!("{}: {e}", out.join(name).display()))?;
    }
    let mut readme = String::from(
        "# `rafsim paper` results\n\nEach table beside the paper's values; how and when each part was \
         made is in RUN.md. The parts are also in tableN.md / beyond.md, the numbers in the CSVs.\n",
    );
    for part in README_PARTS {
        if let Ok(text) = std::fs::read_to_string(out.join(part)) {
            readme.push('\n');
            readme += text.trim_start_matches('\n');
        }
    }
    crate::io::write_atomic(&out.join("README.md"), readme.as_bytes())
        .map_err(|e| format!("{}: {e}", out.join("README.md").display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(cols: Vec<(String, Vec<f64>)>) -> Report {
        let (md, csv) = table2_files(&cols, &[]);
        Report {
            files: vec![("table2.csv".into(), csv), ("table2.md".into(), md)],
            table2: Vec::new(),
            table2_cols: cols,
            table4: None,
            beyond: Vec::new(),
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
        let dir = tempfile::tempdir().unwrap();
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
        let dir = tempfile::tempdir().unwrap();
        write(&report(vec![col("RF", 0.5)]), dir.path()).unwrap();
        let path = dir.path().join("table2.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replacen(",0.5,", ",zero,", 1)).unwrap();
        let e = write(&report(vec![col("MLP", 0.25)]), dir.path()).unwrap_err();
        assert!(e.contains("table2.csv:2: RF"), "{e}");
        // Nothing was written over.
        assert!(std::fs::read_to_string(&path).unwrap().contains(",zero,"));
        std::fs::write(&path, "metric,XGB\n").unwrap();
        let e = write(&report(vec![col("MLP", 0.25)]), dir.path()).unwrap_err();
        assert!(e.contains("table2.csv:1: unknown column \"XGB\""), "{e}");
    }
}
