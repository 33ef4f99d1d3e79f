//! Datasets as in the paper (§3.4.1), made by the real pipeline: render the robot's camera frame
//! at each pose, detect the markers in its pixels, estimate each marker's pose. Never projected
//! truth.
//!
//! - **A**: the whole field on a grid (default 1 cm) × 63 headings per position, wherever the robot
//!   stands clear of the solids; images with at least one detected marker are kept.
//! - **B1–B4**: the 10 × 10 cm square at the field centre at 10, 5, 2.5 and 1 mm.
//! - **C**: A's images, one row per detected marker (the same files as A: `observations.csv` is
//!   always per marker).
//! - **D**: a seeded random smooth route through the field (~500 images).
//!
//! On disk (a folder): `observations.csv` (one row per detected marker: image, pose, id, rvec,
//! tvec), `images.csv` for A and B (approach 1's 49 × 7 matrix flattened, pandas-ready), and
//! `meta.json` (level hash, camera, seed, grid, counts, rejected images). Sharding (`K/N`) takes
//! the images whose index is K-1 modulo N; merging shards sorts by image index, which gives the
//! same files as an unsharded run.

use super::MlError;
use crate::math::det::DetMath;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::features::{Layout, MarkerPose, approach2};
use crate::camera::render::{RenderOptions, Renderer};
use crate::level::LoadedLevel;
use crate::math::{Pose2, wrap_angle};
use crate::vision::{Backend, Vision, frame_image};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Kind {
    A,
    B1,
    B2,
    B3,
    B4,
    C,
    D,
}

/// What to generate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    pub kind: Kind,
    /// Grid step (m) for A; B's step is fixed by its kind.
    pub grid: f64,
    pub headings: u32,
    pub seed: u64,
    /// (K, N): this is shard K of N (1-based).
    pub shard: (u32, u32),
    /// Images on the route for D.
    pub route_images: usize,
    /// Multiplies B's steps (1 = the paper's 10, 5, 2.5, 1 mm).
    #[serde(default = "one")]
    pub b_step_factor: f64,
}

fn one() -> f64 {
    1.0
}

impl Spec {
    pub fn new(kind: Kind) -> Self {
        Self {
            kind,
            grid: 0.01,
            headings: 63,
            seed: 0,
            shard: (1, 1),
            route_images: 500,
            b_step_factor: 1.0,
        }
    }

    pub fn step(&self) -> f64 {
        let f = self.b_step_factor;
        match self.kind {
            Kind::B1 => 0.010 * f,
            Kind::B2 => 0.005 * f,
            Kind::B3 => 0.0025 * f,
            Kind::B4 => 0.001 * f,
            _ => self.grid,
        }
    }
}

/// One image of a dataset: its index in the unsharded dataset, the true pose, what was detected.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub index: u64,
    pub pose: Pose2,
    pub markers: Vec<MarkerPose>,
}

/// Decimal places of a pose (x, y m; θ deg) in the dataset's files.
const POSE_DECIMALS: usize = 6;
/// Decimal places of a marker pose (rvec, tvec) and of approach 1's features in the files.
const VIEW_DECIMALS: usize = 9;

/// `v` as `observations.csv` holds it (`decimals` places) and reads it back.
fn stored(v: f64, decimals: usize) -> f64 {
    format!("{v:.decimals$}").parse().unwrap_or(v)
}

impl Image {
    /// This image with every value as its dataset file holds it (the pose to 6 decimals, θ in
    /// degrees, the marker poses to 9), exactly as [`Dataset::load`] reads it back. Every
    /// generated image is made so, so that a dataset used as generated and the same dataset
    /// read from its files train the same models, to the bit (a forest's splits would move
    /// with the ninth decimal otherwise).
    pub fn as_stored(&self) -> Image {
        let theta = stored(theta_deg(&self.pose), POSE_DECIMALS);
        Image {
            index: self.index,
            pose: Pose2::new(
                stored(self.pose.x, POSE_DECIMALS),
                stored(self.pose.y, POSE_DECIMALS),
                wrap_angle(theta.to_radians()),
            ),
            markers: self
                .markers
                .iter()
                .map(|m| MarkerPose {
                    id: m.id,
                    rvec: m.rvec.map(|v| stored(v, VIEW_DECIMALS)),
                    tvec: m.tvec.map(|v| stored(v, VIEW_DECIMALS)),
                })
                .collect(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub format: u32,
    pub kind: Kind,
    pub level: String,
    pub marker_set_hash: String,
    pub camera: crate::camera::CameraConfig,
    pub seed: u64,
    pub grid_m: f64,
    pub headings: u32,
    pub shards: Vec<(u32, u32)>,
    /// Poses rendered.
    pub poses: u64,
    /// Images kept (at least one marker detected).
    pub images: u64,
    /// Images dropped for having no detected marker.
    pub rejected_images: u64,
    pub observations: u64,
    pub layout: Layout,
    /// FNV-1a of `observations.csv` as saved with this meta (written last): a folder whose
    /// observations are not the ones this meta was written with is refused. Absent in datasets
    /// saved before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observations_fnv: Option<String>,
}

fn fnv_hex(text: &str) -> String {
    format!("{:016x}", crate::io::fnv1a(text.bytes()))
}

#[derive(Debug, Clone)]
pub struct Dataset {
    pub meta: Meta,
    pub images: Vec<Image>,
}

/// The poses of a dataset, in index order.
pub fn poses(level: &LoadedLevel, spec: &Spec) -> Vec<Pose2> {
    let heading =
        |k: u32| wrap_angle(f64::from(k) * std::f64::consts::TAU / f64::from(spec.headings.max(1)));
    let grid = |x0: f64, x1: f64, y0: f64, y1: f64, step: f64| {
        let mut out = Vec::new();
        let nx = ((x1 - x0) / step + 1e-9).floor() as i64;
        let ny = ((y1 - y0) / step + 1e-9).floor() as i64;
        for iy in 0..=ny {
            for ix in 0..=nx {
                let (x, y) = (x0 + ix as f64 * step, y0 + iy as f64 * step);
                for k in 0..spec.headings.max(1) {
                    let p = Pose2::new(x, y, heading(k));
                    if level.robot_fits(&p) {
                        out.push(p);
                    }
                }
            }
        }
        out
    };
    let (hw, hh) = (
        level.level.floor.size.0 / 2.0,
        level.level.floor.size.1 / 2.0,
    );
    match spec.kind {
        Kind::A | Kind::C => grid(-hw, hw, -hh, hh, spec.step()),
        Kind::B1 | Kind::B2 | Kind::B3 | Kind::B4 => grid(-0.05, 0.05, -0.05, 0.05, spec.step()),
        Kind::D => route(level, spec.seed, spec.route_images),
    }
}

/// A smooth random route: constant speed, heading drifting by a seeded random walk; where the way
/// ahead is blocked the robot turns on the spot. Route poses keep room to spin (clear of solids at
/// four headings, 0.1 m from the floor's edge), so a turn is always possible. One image every 2 cm.
fn route(level: &LoadedLevel, seed: u64, n: usize) -> Vec<Pose2> {
    let (hw, hh) = (
        level.level.floor.size.0 / 2.0 - 0.1,
        level.level.floor.size.1 / 2.0 - 0.1,
    );
    let roomy = |p: &Pose2| {
        p.x.abs() <= hw
            && p.y.abs() <= hh
            && (0..4).all(|k| {
                level.robot_fits(&Pose2::new(
                    p.x,
                    p.y,
                    p.theta + f64::from(k) * std::f64::consts::FRAC_PI_4,
                ))
            })
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD0D0);
    let mut p: Pose2 = level.level.start_pose.into();
    if !roomy(&p) {
        p = Pose2::new(0.0, -0.25, 0.0);
    }
    let mut turn = 0.0f64;
    let mut out = Vec::with_capacity(n);
    let step = 0.02;
    while out.len() < n {
        turn = (0.8 * turn + rng.random_range(-0.25..0.25)).clamp(-0.6, 0.6);
        let ahead = Pose2::new(
            p.x + step * p.theta.det_cos(),
            p.y + step * p.theta.det_sin(),
            wrap_angle(p.theta + turn),
        );
        p = if roomy(&ahead) {
            ahead
        } else {
            // Blocked: turn on the spot (always possible here), by a random amount.
            Pose2::new(p.x, p.y, wrap_angle(p.theta + rng.random_range(0.6..2.5)))
        };
        out.push(p);
    }
    out
}

/// Renders, detects and keeps images with markers, in parallel (results in index order).
/// `progress` is called with the number of poses done.
pub fn generate(level: &LoadedLevel, spec: &Spec, progress: &(dyn Fn(u64) + Sync)) -> Dataset {
    let mine = shard_poses(level, spec);
    let images = render_images(level, &mine, 0, progress);
    progress(mine.len() as u64);
    finish(level, spec, mine.len(), images)
}

/// This shard's poses, with their indices in the whole dataset.
fn shard_poses(level: &LoadedLevel, spec: &Spec) -> Vec<(u64, Pose2)> {
    let (k, n) = spec.shard;
    poses(level, spec)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| (*i as u64) % u64::from(n) == u64::from(k - 1))
        .map(|(i, p)| (i as u64, p))
        .collect()
}

/// What renders and reads a dataset's images: the level's scene with its parts at rest, and
/// the Rust detector.
struct Observer<'a> {
    level: &'a LoadedLevel,
    scene: crate::camera::scene::Scene,
    parts: Vec<crate::camera::scene::PartBox>,
    vision: Vision,
}

impl<'a> Observer<'a> {
    fn new(level: &'a LoadedLevel) -> Self {
        Self {
            level,
            scene: crate::field::render_scene(level),
            parts: crate::field::parts_at_rest(level),
            vision: Vision::new(
                Backend::Rust,
                level.dictionary,
                crate::field::marker_sizes(&level.level),
            ),
        }
    }

    /// The image at `pose` as a dataset stores it, or `None` when it shows no marker.
    fn image(&self, r: &mut Renderer, index: u64, pose: Pose2) -> Option<Image> {
        let frame = r.render(&self.scene, &self.parts, &pose, &RenderOptions::default());
        // The Rust backend cannot fail; an error would drop the image.
        let obs = self
            .vision
            .observe(&frame_image(&frame), &self.level.camera)
            .unwrap_or_default();
        (!obs.is_empty()).then(|| {
            Image {
                index,
                pose,
                markers: obs.iter().map(MarkerPose::from).collect(),
            }
            .as_stored()
        })
    }
}

/// The images of `poses` as a dataset would store them (`None` where no marker shows), on the
/// calling thread: what [`crate::model_store::key`] fingerprints the renderer and detector by.
pub fn observe(level: &LoadedLevel, poses: &[Pose2]) -> Vec<Option<Image>> {
    let o = Observer::new(level);
    let mut r = Renderer::new(&level.camera);
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| o.image(&mut r, i as u64, *p))
        .collect()
}

/// Renders and detects each pose (rayon); the poses whose image shows no marker are dropped.
/// `progress` gets `before` plus the images done so far.
fn render_images(
    level: &LoadedLevel,
    poses: &[(u64, Pose2)],
    before: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> Vec<Image> {
    let o = Observer::new(level);
    let done = std::sync::atomic::AtomicU64::new(0);
    let results: Vec<Option<Image>> = poses
        .par_iter()
        .map_init(
            || Renderer::new(&level.camera),
            |r, &(index, pose)| {
                let image = o.image(r, index, pose);
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if d.is_multiple_of(64) {
                    progress(before + d);
                }
                image
            },
        )
        .collect();
    results.into_iter().flatten().collect()
}

/// The dataset of `poses` poses whose kept images are `images`.
fn finish(level: &LoadedLevel, spec: &Spec, poses: usize, images: Vec<Image>) -> Dataset {
    let meta = Meta {
        format: 1,
        kind: spec.kind,
        level: level.level.name.clone(),
        marker_set_hash: format!("{:016x}", level.marker_set_hash()),
        camera: level.camera.clone(),
        seed: spec.seed,
        grid_m: spec.step(),
        headings: spec.headings,
        shards: vec![spec.shard],
        poses: poses as u64,
        images: images.len() as u64,
        rejected_images: (poses - images.len()) as u64,
        observations: images.iter().map(|i| i.markers.len() as u64).sum(),
        observations_fnv: None,
        layout: Layout::from_level(&level.level),
    };
    Dataset { meta, images }
}

/// Poses per chunk of [`generate_resumable`] (a few minutes' work at the paper's scale).
pub const CHUNK_POSES: usize = 16_384;

/// [`generate`] and [`Dataset::save`] into `out`, keeping each finished chunk of `chunk` poses
/// in `out/.partial` meanwhile, so that a run interrupted (killed, a full disk) goes on where it
/// stopped when run again: a chunk already there, whole (its checksum holds) and of the same
/// spec, level and camera, is read instead of rendered again; a chunk cut short or of another
/// spec is made again. The dataset is the same as `generate`'s, byte for byte (every image
/// depends on its pose alone). Returns it and how many poses were read back instead of rendered;
/// `out/.partial` is removed once the dataset is saved.
pub fn generate_resumable(
    level: &LoadedLevel,
    spec: &Spec,
    out: &Path,
    chunk: usize,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(Dataset, u64), MlError> {
    let work = &out.join(".partial");
    let io = |e: std::io::Error| MlError::io(work, &e, &e);
    let mine = shard_poses(level, spec);
    let stamp = format!(
        "{}\n",
        fnv_hex(&format!(
            "{spec:?}|{:016x}|{:?}|{}",
            level.marker_set_hash(),
            level.camera,
            mine.len()
        ))
    );
    let stamp_path = work.join("spec");
    if std::fs::read_to_string(&stamp_path).ok().as_deref() != Some(stamp.as_str()) {
        // Another run's chunks (or none): start afresh.
        if work.exists() {
            std::fs::remove_dir_all(work).map_err(io)?;
        }
        std::fs::create_dir_all(work).map_err(io)?;
        crate::io::write_atomic(&stamp_path, stamp.as_bytes()).map_err(io)?;
    }
    let chunk = chunk.max(1);
    let mut images = Vec::new();
    let mut resumed = 0u64;
    for (j, poses) in mine.chunks(chunk).enumerate() {
        let dir = work.join(format!("chunk-{j:05}"));
        let before = (j * chunk) as u64;
        let kept = Dataset::load(&dir).ok().filter(|d| {
            d.meta.poses == poses.len() as u64
                && d.images
                    .iter()
                    .all(|i| poses.binary_search_by_key(&i.index, |p| p.0).is_ok())
        });
        if let Some(d) = kept {
            resumed += poses.len() as u64;
            progress(before + poses.len() as u64);
            images.extend(d.images);
            continue;
        }
        let part = finish(
            level,
            spec,
            poses.len(),
            render_images(level, poses, before, progress),
        );
        part.save(&dir).map_err(io)?;
        progress(before + poses.len() as u64);
        images.extend(part.images);
    }
    progress(mine.len() as u64);
    let ds = finish(level, spec, mine.len(), images);
    ds.save(out).map_err(|e| MlError::io(out, &e, &e))?;
    std::fs::remove_dir_all(work).map_err(io)?;
    Ok((ds, resumed))
}

pub const OBS_HEADER: &str = "image,x,y,theta_deg,id,rvec_x,rvec_y,rvec_z,tvec_x,tvec_y,tvec_z";

/// Heading in degrees in [0, 360), as the paper's targets.
pub fn theta_deg(p: &Pose2) -> f64 {
    let d = p.theta.to_degrees().rem_euclid(360.0);
    if d >= 360.0 - 1e-9 { 0.0 } else { d }
}

impl Dataset {
    fn observations_csv(&self) -> String {
        let mut s = String::from(OBS_HEADER);
        s.push('\n');
        for im in &self.images {
            for m in &im.markers {
                let _ = writeln!(
                    s,
                    "{},{:.p$},{:.p$},{:.p$},{},{:.v$},{:.v$},{:.v$},{:.v$},{:.v$},{:.v$}",
                    im.index,
                    im.pose.x,
                    im.pose.y,
                    theta_deg(&im.pose),
                    m.id,
                    m.rvec[0],
                    m.rvec[1],
                    m.rvec[2],
                    m.tvec[0],
                    m.tvec[1],
                    m.tvec[2],
                    p = POSE_DECIMALS,
                    v = VIEW_DECIMALS
                );
            }
        }
        s
    }

    fn images_csv(&self) -> String {
        let layout = &self.meta.layout;
        let mut s = String::from("image,x,y,theta_deg");
        for id in &layout.ids {
            for c in ["tx", "ty", "tz", "rx", "ry", "rz", "seen"] {
                let _ = write!(s, ",m{id}_{c}");
            }
        }
        s.push('\n');
        for im in &self.images {
            let _ = write!(
                s,
                "{},{:.p$},{:.p$},{:.p$}",
                im.index,
                im.pose.x,
                im.pose.y,
                theta_deg(&im.pose),
                p = POSE_DECIMALS
            );
            for v in layout.approach1(&im.markers) {
                if v == 0.0 {
                    s.push_str(",0");
                } else {
                    let _ = write!(s, ",{v:.VIEW_DECIMALS$}");
                }
            }
            s.push('\n');
        }
        s
    }

    /// Writes the dataset folder: each file atomically, `meta.json` last with the count and hash
    /// of the observations, so a folder left half-written (a crash, a full disk) is refused on
    /// load instead of read as a mix. Temporaries an interrupted save left behind are removed.
    pub fn save(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        for entry in std::fs::read_dir(dir)?.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let ours = ["observations.csv", "images.csv", "meta.json"]
                .iter()
                .any(|f| name.starts_with(&format!(".{f}.")));
            if ours && name.ends_with(".tmp") {
                let _ = std::fs::remove_file(entry.path());
            }
        }
        let observations = self.observations_csv();
        crate::io::write_atomic(&dir.join("observations.csv"), observations.as_bytes())?;
        if matches!(
            self.meta.kind,
            Kind::A | Kind::B1 | Kind::B2 | Kind::B3 | Kind::B4
        ) {
            crate::io::write_atomic(&dir.join("images.csv"), self.images_csv().as_bytes())?;
        }
        let mut meta = self.meta.clone();
        meta.observations_fnv = Some(fnv_hex(&observations));
        let meta = serde_json::to_string_pretty(&meta).map_err(std::io::Error::other)?;
        crate::io::write_atomic(&dir.join("meta.json"), meta.as_bytes())
    }

    /// Reads a dataset folder, with located errors.
    pub fn load(dir: &Path) -> Result<Dataset, MlError> {
        let meta_path = dir.join("meta.json");
        let meta_text =
            std::fs::read_to_string(&meta_path).map_err(|e| MlError::io(&meta_path, &e, &e))?;
        let meta: Meta = serde_json::from_str(&meta_text)
            .map_err(|e| MlError::Corrupt(format!("{}: {e}", meta_path.display())))?;
        let obs_path = dir.join("observations.csv");
        let text =
            std::fs::read_to_string(&obs_path).map_err(|e| MlError::io(&obs_path, &e, &e))?;
        if let Some(want) = &meta.observations_fnv
            && *want != fnv_hex(&text)
        {
            return Err(MlError::Stale(format!(
                "{}: not the observations {} was written with (another run's, or cut short): \
                 generate the dataset again",
                obs_path.display(),
                meta_path.display()
            )));
        }
        let mut lines = text.lines();
        if lines.next() != Some(OBS_HEADER) {
            return Err(MlError::Corrupt(format!(
                "{}:1: expected the header `{OBS_HEADER}`",
                obs_path.display()
            )));
        }
        let mut by_image: BTreeMap<u64, Image> = BTreeMap::new();
        for (n, line) in lines.enumerate() {
            let bad =
                |what: &str| MlError::Corrupt(format!("{}:{}: {what}", obs_path.display(), n + 2));
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 11 {
                return Err(bad(&format!("expected 11 fields, found {}", f.len())));
            }
            let num = |i: usize| {
                f[i].parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        bad(&format!(
                            "field {} `{}` is not a finite number",
                            i + 1,
                            f[i]
                        ))
                    })
            };
            let index: u64 = f[0]
                .parse()
                .map_err(|_| bad("image index is not an integer"))?;
            let id: u32 = f[4]
                .parse()
                .map_err(|_| bad("marker id is not an integer"))?;
            let pose = Pose2::new(num(1)?, num(2)?, wrap_angle(num(3)?.to_radians()));
            let m = MarkerPose {
                id,
                rvec: [num(5)?, num(6)?, num(7)?],
                tvec: [num(8)?, num(9)?, num(10)?],
            };
            by_image
                .entry(index)
                .or_insert_with(|| Image {
                    index,
                    pose,
                    markers: Vec::new(),
                })
                .markers
                .push(m);
        }
        let rows: u64 = by_image.values().map(|i| i.markers.len() as u64).sum();
        if rows != meta.observations || by_image.len() as u64 != meta.images {
            return Err(MlError::Stale(format!(
                "{}: {rows} observations of {} images, but {} says {} of {}: generate the \
                 dataset again",
                obs_path.display(),
                by_image.len(),
                meta_path.display(),
                meta.observations,
                meta.images
            )));
        }
        Ok(Dataset {
            meta,
            images: by_image.into_values().collect(),
        })
    }

    /// Joins shards of one dataset: the same files as an unsharded run.
    pub fn merge(parts: Vec<Dataset>) -> Result<Dataset, MlError> {
        let first = parts
            .first()
            .ok_or_else(|| MlError::Shape("nothing to merge".into()))?
            .meta
            .clone();
        let mut images = Vec::new();
        let mut meta = first.clone();
        meta.shards.clear();
        meta.poses = 0;
        meta.rejected_images = 0;
        for p in parts {
            if p.meta.kind != first.kind
                || p.meta.marker_set_hash != first.marker_set_hash
                || p.meta.seed != first.seed
                || p.meta.grid_m != first.grid_m
                || p.meta.headings != first.headings
            {
                return Err(MlError::Stale(
                    "shards come from different datasets (kind, level, seed, grid or headings differ)"
                        .into(),
                ));
            }
            meta.shards.extend(p.meta.shards);
            meta.poses += p.meta.poses;
            meta.rejected_images += p.meta.rejected_images;
            images.extend(p.images);
        }
        images.sort_by_key(|i| i.index);
        meta.shards.sort();
        let n = meta.shards.first().map_or(1, |s| s.1);
        if meta.shards.len() as u32 != n
            || meta
                .shards
                .iter()
                .enumerate()
                .any(|(i, s)| s.0 != i as u32 + 1 || s.1 != n)
        {
            return Err(MlError::Stale(format!(
                "shards {:?} do not make one whole dataset",
                meta.shards
            )));
        }
        meta.shards = vec![(1, 1)];
        meta.images = images.len() as u64;
        meta.observations = images.iter().map(|i| i.markers.len() as u64).sum();
        Ok(Dataset { meta, images })
    }
}

/// Training rows: a feature matrix (row-major, `width` values a row) and the pose targets.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rows {
    pub features: Vec<f64>,
    pub width: usize,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// θ in degrees in [0, 360).
    pub theta_deg: Vec<f64>,
}

impl Rows {
    fn empty(width: usize) -> Self {
        Self {
            width,
            ..Self::default()
        }
    }

    fn push(&mut self, features: impl IntoIterator<Item = f64>, pose: &Pose2) {
        self.features.extend(features);
        self.x.push(pose.x);
        self.y.push(pose.y);
        self.theta_deg.push(theta_deg(pose));
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The rows at `idx`, in that order.
    pub fn subset(&self, idx: &[usize]) -> Rows {
        Rows {
            features: take_rows(&self.features, self.width, idx),
            width: self.width,
            x: take(&self.x, idx),
            y: take(&self.y, idx),
            theta_deg: take(&self.theta_deg, idx),
        }
    }
}

/// Rows of approach 1 (per image).
pub fn per_image(ds: &[Image], layout: &Layout) -> Rows {
    let mut rows = Rows::empty(layout.approach1_len());
    for im in ds {
        rows.push(layout.approach1(&im.markers), &im.pose);
    }
    rows
}

/// Rows of approach 2 (per marker), optionally floor markers only.
pub fn per_marker(ds: &[Image], keep: &dyn Fn(u32) -> bool) -> Rows {
    let mut rows = Rows::empty(super::features::APPROACH2_LEN);
    for im in ds {
        for m in im.markers.iter().filter(|m| keep(m.id)) {
            rows.push(approach2(m), &im.pose);
        }
    }
    rows
}

/// The paper's share of rows held out (%).
pub const HELD_OUT_PERCENT: u32 = 15;

/// 85/15 random split of indices, seeded.
pub fn split(n: usize, seed: u64) -> (Vec<usize>, Vec<usize>) {
    split_percent(n, seed, HELD_OUT_PERCENT)
}

/// [`split`] holding out `percent` % (0–99) instead of the paper's 15 %.
pub fn split_percent(n: usize, seed: u64, percent: u32) -> (Vec<usize>, Vec<usize>) {
    use rand::seq::SliceRandom;
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let keep = f64::from(100 - percent.min(99)) / 100.0;
    let cut = (n as f64 * keep).round() as usize;
    let mut test = idx.split_off(cut);
    // Each side in dataset order (grid order): rows of the same tree node, near poses, then sit
    // near each other in memory (with this the forest trained faster on all of A; see
    // docs/benchmarks.md for what is and is not known about why).
    idx.sort_unstable();
    test.sort_unstable();
    (idx, test)
}

/// At most `max` of the indices `train`, a seeded random choice, in dataset order (all of them
/// when there are no more than `max`): how a model whose training grows faster than its rows
/// (the SVR: `ml::extra::SVR_MAX_ROWS`) is trained on a large dataset.
pub fn at_most(train: &[usize], max: usize, seed: u64) -> Vec<usize> {
    use rand::seq::SliceRandom;
    if train.len() <= max {
        return train.to_vec();
    }
    let mut pick = train.to_vec();
    pick.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x5F5));
    pick.truncate(max);
    pick.sort_unstable();
    pick
}

/// The values at `idx`.
pub fn take(v: &[f64], idx: &[usize]) -> Vec<f64> {
    idx.iter().map(|&i| v[i]).collect()
}

/// The rows (of `d` values each) at `idx`.
pub fn take_rows(f: &[f64], d: usize, idx: &[usize]) -> Vec<f64> {
    idx.iter()
        .flat_map(|&i| f[i * d..(i + 1) * d].iter().copied())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_most_picks_a_seeded_subset_in_dataset_order_and_all_when_few() {
        let (train, _) = split(10_000, 3);
        let a = at_most(&train, 4000, 0);
        assert_eq!(a.len(), 4000);
        assert!(
            a.windows(2).all(|w| w[0] < w[1]),
            "in dataset order, no repeats"
        );
        assert!(
            a.iter().all(|i| train.binary_search(i).is_ok()),
            "only training rows"
        );
        assert_eq!(a, at_most(&train, 4000, 0), "seeded");
        assert_ne!(a, at_most(&train, 4000, 1));
        assert_ne!(
            a,
            train[..4000].to_vec(),
            "a random choice, not the first rows"
        );
        assert_eq!(at_most(&train[..100], 4000, 0), train[..100].to_vec());
    }
}
