//! `rafsim render`: one camera frame and its ground truth.

use crate::io::Invalid;
use std::path::PathBuf;

use super::{CliError, CliResult, load_level, write_file};
use crate::camera::render::{RenderOptions, Renderer};
use crate::camera::truth::truth;
use crate::math::Pose2;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Level file (RON).
    #[arg(long)]
    pub level: PathBuf,
    /// Robot pose: X,Y,THETA_DEG (metres, degrees).
    #[arg(long, allow_hyphen_values = true)]
    pub pose: String,
    /// Output PNG (8-bit grayscale).
    #[arg(long)]
    pub out: PathBuf,
    /// Ground truth JSON: camera intrinsics and every marker at least partly in view.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Camera config (.ron, or OpenCV calibration .yaml) instead of the level's.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Exposure gain.
    #[arg(long, default_value_t = 1.0)]
    pub gain: f32,
    /// Gaussian blur sigma (px).
    #[arg(long, default_value_t = 0.0)]
    pub blur: f32,
    /// Gaussian pixel noise sigma (grey levels).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    /// Seed of the pixel noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Leave the parts out of the picture.
    #[arg(long)]
    pub no_parts: bool,
}

/// Parses `X,Y,THETA_DEG`.
pub fn parse_pose(s: &str) -> Result<Pose2, Invalid> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let nums: Result<Vec<f64>, _> = parts.iter().map(|p| p.parse::<f64>()).collect();
    match nums {
        Ok(n) if n.len() == 3 && n.iter().all(|v| v.is_finite()) => {
            Ok(Pose2::new(n[0], n[1], n[2].to_radians()))
        }
        _ => Err(format!(
            "--pose `{s}`: expected X,Y,THETA_DEG (three numbers, metres and degrees)"
        )
        .into()),
    }
}

pub fn run(a: Args) -> CliResult {
    let mut level = load_level(&a.level)?;
    let pose = parse_pose(&a.pose).map_err(CliError::input)?;
    if let Some(path) = &a.camera {
        level.camera = crate::camera::config_io::load(path).map_err(CliError::input)?;
    }
    for (name, v) in [("gain", a.gain), ("blur", a.blur), ("noise", a.noise)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(CliError::input(format!(
                "--{name} must be a non-negative number, got {v}"
            )));
        }
    }
    let scene = crate::field::render_scene(&level);
    let parts = if a.no_parts {
        Vec::new()
    } else {
        crate::field::part_boxes(&crate::physics::Physics::new(&level, pose, 0.01))
    };
    let opts = RenderOptions {
        gain: a.gain,
        blur_sigma: a.blur,
        noise_sigma: a.noise,
        noise_seed: a.seed,
        antialias: true,
    };
    let mut renderer = Renderer::new(&level.camera);
    let frame = renderer.render(&scene, &parts, &pose, &opts);
    let t = truth(&scene, &parts, &level.camera, &pose);
    write_file(&a.out, &frame.to_png())?;
    if let Some(path) = &a.truth {
        let json = serde_json::to_string_pretty(&t).map_err(CliError::failed)?;
        write_file(path, json.as_bytes())?;
    }
    let ids: Vec<String> = t
        .markers
        .iter()
        .map(|m| format!("{}{}", m.id, if m.fully_visible { "" } else { "~" }))
        .collect();
    println!(
        "{}: {}x{} frame at ({:.3}, {:.3}, {:.1} deg); markers in view: [{}] (~ = partly)",
        a.out.display(),
        frame.width,
        frame.height,
        pose.x,
        pose.y,
        pose.theta.to_degrees(),
        ids.join(", ")
    );
    Ok(())
}
