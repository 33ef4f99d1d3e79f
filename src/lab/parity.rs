//! The parity set: rendered frames across the field under varied conditions, with the renderer's
//! ground truth, and the scores of a backend on it (recall, precision, corner and pose error).
//! Used by the parity tests, `rafsim bench vision` and `docs/vision.md`.

use glam::{DMat3, DVec2, DVec3};
use image::GrayImage;

use crate::camera::CameraConfig;
use crate::camera::render::{RenderOptions, Renderer};
use crate::camera::truth::{FrameTruth, truth};
use crate::level::LoadedLevel;
use crate::math::{Pose2, matrix_from_rodrigues};
use crate::vision::{Backend, Observation, Vision, VisionError, frame_image};

/// Poses spread over the field where the robot stands clear of every solid: a grid of positions,
/// headings turning by 137.5° from one to the next so every direction is covered.
pub fn field_poses(level: &LoadedLevel, count: usize) -> Vec<Pose2> {
    let (w, h) = level.level.floor.size;
    let mut candidates = Vec::new();
    let step = 0.05;
    let (nx, ny) = ((w / step) as i64, (h / step) as i64);
    for iy in 0..ny {
        for ix in 0..nx {
            let x = -w / 2.0 + (ix as f64 + 0.5) * step;
            let y = -h / 2.0 + (iy as f64 + 0.5) * step;
            let theta = ((candidates.len() as f64) * 137.5).to_radians();
            let pose = Pose2::new(x, y, crate::math::wrap_angle(theta));
            if level.robot_fits(&pose) {
                candidates.push(pose);
            }
        }
    }
    if candidates.is_empty() || count == 0 {
        return Vec::new();
    }
    // Evenly spaced picks from the whole grid.
    (0..count)
        .map(|i| candidates[i * candidates.len() / count])
        .collect()
}

/// One imaging condition of the set.
#[derive(Debug, Clone)]
pub struct Condition {
    pub name: &'static str,
    pub camera: CameraConfig,
    pub options: RenderOptions,
}

/// The conditions: clean, lens distortion, pixel noise, blur, dim exposure, all together.
pub fn conditions() -> Vec<Condition> {
    let base = RenderOptions::default();
    let c = |name, camera, options| Condition {
        name,
        camera,
        options,
    };
    vec![
        c("clean", CameraConfig::simtwo(), base.clone()),
        c("distortion (RPi v2)", CameraConfig::rpi_v2(), base.clone()),
        c(
            "noise sigma 6",
            CameraConfig::simtwo(),
            RenderOptions {
                noise_sigma: 6.0,
                ..base.clone()
            },
        ),
        c(
            "blur sigma 1.2",
            CameraConfig::simtwo(),
            RenderOptions {
                blur_sigma: 1.2,
                ..base.clone()
            },
        ),
        c(
            "dim (gain 0.35, noise 2)",
            CameraConfig::simtwo(),
            RenderOptions {
                gain: 0.35,
                noise_sigma: 2.0,
                ..base.clone()
            },
        ),
        c(
            "combined (RPi, gain 0.6, blur 0.7, noise 4)",
            CameraConfig::rpi_v2(),
            RenderOptions {
                gain: 0.6,
                blur_sigma: 0.7,
                noise_sigma: 4.0,
                ..base
            },
        ),
    ]
}

/// One frame of the set.
pub struct ParityFrame {
    /// Index into [`conditions`]; `None` for a frame a match took.
    pub condition: Option<usize>,
    /// The camera that took it (the condition's, or the level's).
    pub camera: CameraConfig,
    pub pose: Pose2,
    pub image: GrayImage,
    pub truth: FrameTruth,
}

/// Renders `per_condition` frames for each condition (seeded, deterministic).
pub fn frames(level: &LoadedLevel, per_condition: usize) -> Vec<ParityFrame> {
    let scene = crate::field::render_scene(level);
    let parts = crate::field::parts_at_rest(level);
    let poses = field_poses(level, per_condition * 3);
    let mut out = Vec::new();
    for (ci, cond) in conditions().into_iter().enumerate() {
        let mut r = Renderer::new(&cond.camera);
        for k in 0..per_condition {
            // Each condition sees a different third of the poses, in rotation.
            let pose = poses[(k * 3 + ci % 3) % poses.len()];
            let mut opts = cond.options.clone();
            opts.noise_seed = (ci * 100_000 + k) as u64;
            let frame = r.render(&scene, &parts, &pose, &opts);
            out.push(ParityFrame {
                condition: Some(ci),
                camera: cond.camera.clone(),
                pose,
                image: frame_image(&frame),
                truth: truth(&scene, &parts, &cond.camera, &pose),
            });
        }
    }
    out
}

/// Errors of one correctly identified marker.
#[derive(Debug, Clone, Copy)]
pub struct MatchError {
    pub id: u32,
    pub frame: usize,
    /// RMS over the four corners (px).
    pub corner_rms: f64,
    pub tvec_mm: f64,
    pub rot_deg: f64,
    /// The marker's size in the image: the shortest of its true sides (px).
    pub side_px: f64,
}

/// Markers at least this many pixels across, on their shortest side: issue 26's "OpenCV reads
/// every marker ≥ 20 px across to ≤ 0.5 px median corner error". The shortest side, not the
/// mean: a floor marker seen at a grazing angle can be 40 px wide and 5 px tall, its cells
/// under a pixel high, which no detector reads.
pub const LARGE_PX: f64 = 20.0;

/// The shortest side of a quadrilateral.
fn shortest_side(c: &[DVec2]) -> f64 {
    (0..4)
        .map(|i| (c[(i + 1) % 4] - c[i]).length())
        .fold(f64::INFINITY, f64::min)
}

/// A backend's score on a set.
#[derive(Debug, Clone, Default)]
pub struct Score {
    pub truth_markers: usize,
    pub found: usize,
    pub detections: usize,
    pub wrong: Vec<(usize, u32)>,
    pub matches: Vec<MatchError>,
    pub seconds: f64,
    /// Fully visible markers at least [`LARGE_PX`] across, and how many of them were found.
    pub large_markers: usize,
    pub large_found: usize,
    /// FNV-1a over every observation's id, corners, rvec and tvec bits, frame by frame: two
    /// builds detect the same when their digests agree.
    pub digest: u64,
}

impl Score {
    pub fn recall(&self) -> f64 {
        self.found as f64 / self.truth_markers.max(1) as f64
    }
    pub fn precision(&self) -> f64 {
        (self.detections - self.wrong.len()) as f64 / self.detections.max(1) as f64
    }
    pub fn corner_rms(&self) -> f64 {
        rms(self.matches.iter().map(|m| m.corner_rms))
    }
    pub fn median_tvec_mm(&self) -> f64 {
        median(self.matches.iter().map(|m| m.tvec_mm).collect())
    }
    pub fn median_rot_deg(&self) -> f64 {
        median(self.matches.iter().map(|m| m.rot_deg).collect())
    }
    /// Recall on the fully visible markers at least [`LARGE_PX`] across.
    pub fn large_recall(&self) -> f64 {
        self.large_found as f64 / self.large_markers.max(1) as f64
    }
    /// Median corner RMS of the markers found that are at least [`LARGE_PX`] across (px).
    pub fn large_median_corner(&self) -> f64 {
        median(
            self.matches
                .iter()
                .filter(|m| m.side_px >= LARGE_PX)
                .map(|m| m.corner_rms)
                .collect(),
        )
    }
}

pub fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn rotation_deg(a: &DMat3, b: &DMat3) -> f64 {
    let m = a.transpose() * *b;
    let trace = m.x_axis.x + m.y_axis.y + m.z_axis.z;
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The fastest of `passes` timed passes of `backend` over `set`, in seconds: this machine kind is
/// a VM whose neighbours make one pass vary by ±30 %, and the fastest pass is what the code costs.
pub fn fastest_pass(
    level: &LoadedLevel,
    set: &[ParityFrame],
    backend: Backend,
    passes: usize,
) -> Result<f64, VisionError> {
    let vision = Vision::new(
        backend,
        level.dictionary,
        crate::field::marker_sizes(&level.level),
    );
    let mut best = f64::INFINITY;
    for _ in 0..passes.max(1) {
        let start = std::time::Instant::now();
        for f in set {
            std::hint::black_box(vision.observe(&f.image, &f.camera)?);
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Scores `backend` on `set`. A detection is correct when the frame's truth lists its id (at any
/// visibility) and the centres agree within half the marker's projected diagonal (at least 5 px);
/// otherwise its id is wrong. Recall counts the
/// fully visible markers found correctly.
pub fn score(
    level: &LoadedLevel,
    set: &[ParityFrame],
    backend: Backend,
) -> Result<Score, VisionError> {
    let vision = Vision::new(
        backend,
        level.dictionary,
        crate::field::marker_sizes(&level.level),
    );
    let mut s = Score::default();
    let start = std::time::Instant::now();
    let mut all_obs: Vec<Vec<Observation>> = Vec::with_capacity(set.len());
    for f in set {
        all_obs.push(vision.observe(&f.image, &f.camera)?);
    }
    s.seconds = start.elapsed().as_secs_f64();
    let mut bytes = Vec::new();
    for obs in &all_obs {
        bytes.extend((obs.len() as u64).to_le_bytes());
        for o in obs {
            bytes.extend(o.id.to_le_bytes());
            for v in o.corners.iter().flatten().chain(&o.rvec).chain(&o.tvec) {
                bytes.extend(v.to_bits().to_le_bytes());
            }
        }
    }
    s.digest = crate::io::fnv1a(bytes);
    for (fi, (f, obs)) in set.iter().zip(&all_obs).enumerate() {
        s.truth_markers += f.truth.markers.iter().filter(|m| m.fully_visible).count();
        let true_side = |t: &crate::camera::truth::MarkerTruth| -> Option<f64> {
            let c: Option<Vec<DVec2>> = t.corners.iter().map(|c| c.map(DVec2::from)).collect();
            c.map(|c| shortest_side(&c))
        };
        s.large_markers += f
            .truth
            .markers
            .iter()
            .filter(|m| m.fully_visible && true_side(m).is_some_and(|d| d >= LARGE_PX))
            .count();
        s.detections += obs.len();
        for o in obs {
            let t = f.truth.markers.iter().find(|m| m.id == o.id);
            let located = t.and_then(|t| {
                let corners: Option<Vec<DVec2>> =
                    t.corners.iter().map(|c| c.map(DVec2::from)).collect();
                let c = corners?;
                let det: Vec<DVec2> = o.corners.iter().map(|&q| DVec2::from(q)).collect();
                let centre = |v: &[DVec2]| v.iter().copied().sum::<DVec2>() / 4.0;
                let diag = (c[2] - c[0]).length().max((c[3] - c[1]).length());
                let ok = (centre(&det) - centre(&c)).length() <= (0.5 * diag).max(5.0);
                ok.then(|| {
                    (
                        rms((0..4).map(|i| (det[i] - c[i]).length())),
                        t,
                        shortest_side(&c),
                    )
                })
            });
            match located {
                Some((rms_px, t, side_px)) => {
                    if t.fully_visible {
                        s.found += 1;
                        if side_px >= LARGE_PX {
                            s.large_found += 1;
                        }
                    }
                    let rt = matrix_from_rodrigues(DVec3::from(t.rvec));
                    let ro = matrix_from_rodrigues(DVec3::from(o.rvec));
                    s.matches.push(MatchError {
                        id: o.id,
                        frame: fi,
                        corner_rms: rms_px,
                        tvec_mm: (DVec3::from(o.tvec) - DVec3::from(t.tvec)).length() * 1000.0,
                        rot_deg: rotation_deg(&rt, &ro),
                        side_px,
                    });
                }
                None => s.wrong.push((fi, o.id)),
            }
        }
    }
    Ok(s)
}

/// Corner RMS of two scores over the markers both found (same frame and id).
pub fn common_corner_rms(a: &Score, b: &Score) -> (f64, f64, usize) {
    let mut pa = Vec::new();
    let mut pb = Vec::new();
    for m in &a.matches {
        if let Some(n) = b
            .matches
            .iter()
            .find(|n| n.frame == m.frame && n.id == m.id)
        {
            pa.push(m.corner_rms);
            pb.push(n.corner_rms);
        }
    }
    (rms(pa.iter().copied()), rms(pb.iter().copied()), pa.len())
}
