//! `rafsim paper`: regenerates the datasets, trains, evaluates and writes the paper's Tables 2, 3
//! and 4 (markdown and CSV), each value beside the paper's, plus the honest protocol the paper did
//! not run. One file per part: [`table2`], [`table3`], [`table4`], [`beyond`]; this one holds what
//! they share (the run's datasets, training and scoring one model, the table layout) and writes
//! the report.

mod beyond;
mod figures;
mod models;
mod table2;
mod table3;
mod table4;

pub use table2::table2;

use std::fmt::Write as _;
use std::path::Path;

use crate::level::LoadedLevel;
use crate::ml::dataset::{Dataset, Kind, Rows, Spec, generate};
use crate::ml::metrics::{Metrics, metrics};
use crate::ml::model::{Model, ModelKind, Theta, TrainParams};

/// Why `rafsim paper` could not make its report.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error(transparent)]
    Ml(#[from] crate::ml::MlError),
    /// A kept dataset or an earlier run's file that cannot be used, and why.
    #[error("{0}")]
    Input(String),
    /// An output that could not be written.
    #[error("{0}")]
    Write(String),
    /// A figure that could not be drawn.
    #[error("figure {name}: {message}")]
    Figure { name: String, message: String },
}

impl PaperError {
    /// The figure `name` failed with `e`.
    pub fn figure(name: &str, e: impl std::fmt::Display) -> Self {
        Self::Figure {
            name: name.into(),
            message: e.to_string(),
        }
    }
}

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
    /// smartcore's regressors beyond the paper's five, on Table 2's protocol (by default at
    /// the small scale only: smartcore's tree and lasso on all of A were not measured).
    Models,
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
            sections: [
                Section::Table2,
                Section::Table3,
                Section::Table4,
                Section::Beyond,
                Section::Models,
            ]
            .into_iter()
            .filter(|&s| s != Section::Models || scale == Scale::Small)
            .collect(),
            models: ModelKind::PAPER.to_vec(),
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
    /// The predictions (x m, y m, θ deg) of the test rows, in their order.
    pub predictions: Vec<(f64, f64, f64)>,
}

/// Trains with `params` on rows `train` and evaluates on `test`.
pub fn train_eval(
    params: &TrainParams,
    rows: &Rows,
    train: &[usize],
    test: &[usize],
) -> Result<Evaluated, PaperError> {
    let model = Model::train(params, &rows.subset(train))?;
    let held_out = rows.subset(test);
    let start = std::time::Instant::now();
    let pred = model.predict(&held_out.features)?;
    let response_ms = start.elapsed().as_secs_f64() * 1e3 / test.len().max(1) as f64;
    let px: Vec<f64> = pred.iter().map(|p| p.0).collect();
    let py: Vec<f64> = pred.iter().map(|p| p.1).collect();
    let pt: Vec<f64> = pred.iter().map(|p| p.2).collect();
    Ok(Evaluated {
        name: format!("{:?}", params.kind),
        m: [
            metrics(&held_out.x, &px, false),
            metrics(&held_out.y, &py, false),
            // The paper compares θ in [0, 360) without wrapping; sin/cos results wrap.
            metrics(&held_out.theta_deg, &pt, params.theta == Theta::Sincos),
        ],
        train_s: model.header.train_seconds,
        response_ms,
        note: model.training_note(),
        predictions: pred,
    })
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
pub(super) fn table(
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

/// Everything `rafsim paper` writes, as text.
#[derive(Default)]
pub struct Report {
    pub files: Vec<(String, String)>,
    pub table2: Vec<Evaluated>,
    /// Table 2's columns of this run: the model's name as in the table, its values by row.
    pub table2_cols: Vec<(String, Vec<f64>)>,
    /// Table 4: (analytic, RF approach 2) per marker on D, floor markers.
    pub table4: Option<[[Metrics; 3]; 2]>,
    /// Table 4 with IPPE's flips resolved: (analytic, RF approach 2), θ wrapped.
    pub table4_resolved: Option<[[Metrics; 3]; 2]>,
    /// The rows of "beyond the paper", by method name.
    pub beyond: Vec<(String, [Metrics; 3])>,
    /// The rows of "beyond the paper's models", by model name.
    pub models: Vec<(String, [Metrics; 3])>,
    /// Figures (PNG), by file name.
    pub images: Vec<(String, Vec<u8>)>,
}

/// A dataset of the run, and its generation time when it was not read from `cfg.data`.
fn dataset(
    level: &LoadedLevel,
    cfg: &Config,
    kind: Kind,
    log: &dyn Fn(&str),
) -> Result<(Dataset, Option<f64>), PaperError> {
    let hash = level.marker_set_hash();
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
            return Err(PaperError::Input(format!(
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
            )));
        }
        log(&format!(
            "dataset {kind:?}: read {} images from {}",
            m.images,
            dir.display()
        ));
        return Ok((d, None));
    }
    log(&format!("dataset {kind:?}: generating"));
    // Kept: saved chunk by chunk, so that an interrupted run goes on where it stopped.
    let d = match &dir {
        Some(dir) => {
            let (d, resumed) = crate::ml::dataset::generate_resumable(
                level,
                &spec,
                dir,
                crate::ml::dataset::CHUNK_POSES,
                &|_| {},
            )?;
            if resumed > 0 {
                log(&format!(
                    "dataset {kind:?}: {resumed} poses read back from an interrupted run"
                ));
            }
            d
        }
        None => generate(level, &spec, &|_| {}),
    };
    log(&format!(
        "dataset {kind:?}: {} images ({} rejected), {} markers, {:.1} s",
        d.meta.images,
        d.meta.rejected_images,
        d.meta.observations,
        t.elapsed().as_secs_f64()
    ));
    Ok((d, Some(t.elapsed().as_secs_f64())))
}

/// The analytic pose of an image: the mean of its markers' robot poses, each view's IPPE flip
/// resolved and implausible views dropped (as the live localizers see them).
pub(super) fn analytic_mean(
    map: &crate::localization::MarkerMap,
    im: &crate::ml::dataset::Image,
) -> Option<crate::math::Pose2> {
    let fixes: Vec<crate::math::Pose2> = im
        .markers
        .iter()
        .filter_map(|m| map.checked_robot_pose(m))
        .map(|f| f.pose)
        .collect();
    crate::localization::average(&fixes)
}

/// (true x, true y, position error) of `pose` for each image that has one: a field map's samples.
pub(super) fn field_samples<'a>(
    images: impl Iterator<Item = &'a crate::ml::dataset::Image>,
    pose: impl Fn(&crate::ml::dataset::Image) -> Option<crate::math::Pose2>,
) -> Vec<(f64, f64, f64)> {
    images
        .filter_map(|im| {
            pose(im).map(|p| {
                (
                    im.pose.x,
                    im.pose.y,
                    crate::localization::position_error(&p, &im.pose),
                )
            })
        })
        .collect()
}

/// What making one part of the report returns.
type Part = Result<(), PaperError>;

/// What every part of the report is made for: the level (and its marker set's hash), the
/// configuration, and where progress goes.
#[derive(Clone, Copy)]
struct Run<'a> {
    level: &'a LoadedLevel,
    hash: u64,
    cfg: &'a Config,
    log: &'a dyn Fn(&str),
}

/// Generates, trains, evaluates; `log` reports progress.
pub fn run(level: &LoadedLevel, cfg: &Config, log: &dyn Fn(&str)) -> Result<Report, PaperError> {
    let run = Run {
        level,
        hash: level.marker_set_hash(),
        cfg,
        log,
    };
    let want = |s: Section| cfg.sections.contains(&s);
    // Before any dataset is made: Table 2's columns are the paper's five.
    if let (true, Some(k)) = (
        want(Section::Table2),
        cfg.models.iter().find(|k| !k.in_paper()),
    ) {
        return Err(PaperError::Input(format!(
            "Table 2 has the paper's five models; {k:?} is beyond them: `--table models`"
        )));
    }
    let mut report = Report::default();
    let mut summary = String::new();
    let need_a = want(Section::Table2)
        || want(Section::Table4)
        || want(Section::Beyond)
        || want(Section::Models);
    let a = if need_a {
        let (a, a_secs) = dataset(level, cfg, Kind::A, log)?;
        let how = a_secs.map_or("read from disk".to_string(), |s| {
            format!("generated in {s:.1} s")
        });
        let _ = writeln!(summary, "Dataset A: {} images, {how}.", a.meta.images);
        Some(a)
    } else {
        None
    };
    if let (true, Some(a)) = (want(Section::Table2), &a) {
        table2::section(&run, a, &mut report)?;
    }
    if let (true, Some(a)) = (want(Section::Models), &a) {
        models::section(&run, a, &mut report)?;
    }
    if want(Section::Table3) {
        table3::section(&run, &mut report)?;
    }
    let d = if want(Section::Table4) || want(Section::Beyond) {
        Some(dataset(level, cfg, Kind::D, log)?.0)
    } else {
        None
    };
    if let (true, Some(a), Some(d)) = (want(Section::Table4), &a, &d) {
        table4::section(&run, a, d, &mut report)?;
    }
    if let (true, Some(a), Some(d)) = (want(Section::Beyond), &a, &d) {
        beyond::section(&run, a, d, &mut report)?;
    }
    if !summary.is_empty() {
        report.files.push(("datasets.md".into(), summary));
    }
    Ok(report)
}

/// The parts of `README.md`, in order: written by this run or an earlier one into the same
/// folder (a run of some tables keeps the others').
const README_PARTS: &[&str] = &[
    "datasets.md",
    "table2.md",
    "table3.md",
    "table4.md",
    "beyond.md",
    "models.md",
];

/// Writes the report's files into `out`, then `README.md` from every part found there.
///
/// Table 2's columns for models this run did not train are kept from the table2.csv already
/// in `out`, so models can be run one at a time at full scale.
pub fn write(report: &Report, out: &Path) -> Result<(), PaperError> {
    std::fs::create_dir_all(out)
        .map_err(|e| PaperError::Write(format!("{}: {e}", out.display())))?;
    let mut files = report.files.clone();
    let earlier = out.join("table2.csv");
    if !report.table2_cols.is_empty() && earlier.exists() {
        let mut cols = report.table2_cols.clone();
        let mut kept = Vec::new();
        for (name, values) in table2::read_table2_csv(&earlier)? {
            if !cols.iter().any(|(n, _)| *n == name) {
                kept.push(name.clone());
                cols.push((name, values));
            }
        }
        kept.sort_by_key(|n| table2::T2_COLS.iter().position(|c| c == n));
        let (md, csv) = table2::table2_files(&cols, &kept);
        for (name, text) in &mut files {
            match name.as_str() {
                "table2.csv" => *text = csv.clone(),
                "table2.md" => *text = md.clone(),
                _ => {}
            }
        }
    }
    let images = report.images.iter().map(|(n, b)| (n, b.as_slice()));
    for (name, bytes) in files.iter().map(|(n, t)| (n, t.as_bytes())).chain(images) {
        crate::io::write_atomic(&out.join(name), bytes)
            .map_err(|e| PaperError::Write(format!("{}: {e}", out.join(name).display())))?;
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
        .map_err(|e| PaperError::Write(format!("{}: {e}", out.join("README.md").display())))
}
