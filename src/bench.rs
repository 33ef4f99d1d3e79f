//! Benchmarks shared by `rafsim bench` and `cargo bench`: each prints its measurement beside a
//! baseline measured in the same run on the same inputs, and the ratio. Never a timed test.

use std::time::Instant;

use crate::camera::render::{RenderOptions, Renderer};
use crate::camera::scene::Scene;
use crate::level::LoadedLevel;
use crate::math::Pose2;
use crate::physics::Physics;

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

/// Median and 90th percentile of a sample (ms).
#[derive(Debug, Clone, Copy)]
pub struct Stats {
    pub median: f64,
    pub p90: f64,
}

fn stats(mut v: Vec<f64>) -> Stats {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Stats {
        median: at(0.5),
        p90: at(0.9),
    }
}

#[derive(Debug, Clone)]
pub struct RenderReport {
    pub poses: usize,
    pub width: u32,
    pub height: u32,
    /// What the simulator renders: adaptive 4 × 4 supersampling.
    pub full: Stats,
    /// Baseline: one sample per pixel, no anti-aliasing.
    pub single: Stats,
}

/// Times the renderer over `count` poses across the field, on the calling thread.
pub fn render(level: &LoadedLevel, count: usize, repeats: usize) -> RenderReport {
    let scene = Scene::from_level(level);
    let parts = Physics::new(level, level.level.start_pose.into(), 0.01).part_boxes();
    let mut renderer = Renderer::new(&level.camera);
    let poses = field_poses(level, count);
    let full_opts = RenderOptions::default();
    let single_opts = RenderOptions {
        antialias: false,
        ..RenderOptions::default()
    };
    let mut full = Vec::new();
    let mut single = Vec::new();
    // Warm-up: caches and page faults out of the way.
    if let Some(p) = poses.first() {
        renderer.render(&scene, &parts, p, &full_opts);
    }
    for p in &poses {
        // Interleaved, so both see the same machine state.
        for _ in 0..repeats.max(1) {
            let t = Instant::now();
            std::hint::black_box(renderer.render(&scene, &parts, p, &full_opts));
            full.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            std::hint::black_box(renderer.render(&scene, &parts, p, &single_opts));
            single.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    RenderReport {
        poses: poses.len(),
        width: level.camera.width,
        height: level.camera.height,
        full: stats(full),
        single: stats(single),
    }
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "render {}x{} over {} poses across the field, one core",
            self.width, self.height, self.poses
        )?;
        writeln!(f, "  {:<38} {:>9} {:>9}", "", "median ms", "p90 ms")?;
        writeln!(
            f,
            "  {:<38} {:>9.3} {:>9.3}",
            "baseline: 1 sample/pixel, no AA", self.single.median, self.single.p90
        )?;
        writeln!(
            f,
            "  {:<38} {:>9.3} {:>9.3}",
            "rafsim: adaptive 4x4 AA (the sim's)", self.full.median, self.full.p90
        )?;
        writeln!(
            f,
            "  ratio full / baseline          {:.2}x",
            self.full.median / self.single.median
        )?;
        write!(
            f,
            "  ratio full / 1 ms target       {:.2}x",
            self.full.median / 1.0
        )
    }
}
