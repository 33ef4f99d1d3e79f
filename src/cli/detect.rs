//! `rafsim detect`: markers and poses in an image (a rendered frame or a photograph).

use std::path::PathBuf;

use serde::Serialize;

use super::{CliError, CliResult, load_level};
use crate::camera::CameraConfig;
use crate::vision::{Backend, Vision};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Image file (PNG; colour is converted to grey).
    pub image: PathBuf,
    /// Camera config (.ron or OpenCV .yaml); the level's camera, else the SimTwo preset.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Level: marker sides by id (and its camera when --camera is absent).
    #[arg(long)]
    pub level: Option<PathBuf>,
    /// Marker side (m) for ids the level does not list, or without a level.
    #[arg(long)]
    pub marker_size: Option<f64>,
    #[arg(long, value_enum, default_value_t = Backend::Rust)]
    pub backend: Backend,
    /// Print one JSON object `{"markers": [...]}`.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Out<'a> {
    markers: &'a [crate::vision::Observation],
}

pub fn run(a: Args) -> CliResult {
    let level = a.level.as_ref().map(|p| load_level(p)).transpose()?;
    let mut cam = match (&a.camera, &level) {
        (Some(p), _) => crate::camera::config_io::load(p).map_err(CliError::input)?,
        (None, Some(l)) => l.camera.clone(),
        (None, None) => CameraConfig::simtwo(),
    };
    let img = crate::vision::load_gray(&a.image).map_err(CliError::input)?;
    if (img.width(), img.height()) != (cam.width, cam.height) {
        if a.camera.is_some() || level.is_some() {
            return Err(CliError::input(format!(
                "{}: image is {}x{} but the camera `{}` is {}x{}",
                a.image.display(),
                img.width(),
                img.height(),
                cam.name,
                cam.width,
                cam.height
            )));
        }
        // No camera given: scale the default intrinsics to the image (poses are then rough).
        let s = f64::from(img.width()) / f64::from(cam.width);
        cam = CameraConfig {
            width: img.width(),
            height: img.height(),
            fx: cam.fx * s,
            fy: cam.fy * s,
            cx: (cam.cx + 0.5) * s - 0.5,
            cy: (cam.cy + 0.5) * s - 0.5,
            ..cam
        };
    }
    if let Some(s) = a.marker_size
        && !(s > 0.0 && s < 1.0)
    {
        return Err(CliError::input(format!(
            "--marker-size must be in (0, 1) m, got {s}"
        )));
    }
    let mut sizes = level
        .as_ref()
        .map(|l| crate::field::marker_sizes(&l.level))
        .unwrap_or_default();
    sizes.default = a
        .marker_size
        .or(if level.is_none() { Some(0.06) } else { None });
    let dict = level
        .as_ref()
        .map_or(crate::aruco::dict_5x5_100(), |l| l.dictionary);
    let vision = Vision::new(a.backend, dict, sizes);
    let obs = vision.observe(&img, &cam).map_err(CliError::input)?;
    if a.json {
        let text =
            serde_json::to_string_pretty(&Out { markers: &obs }).map_err(CliError::failed)?;
        println!("{text}");
    } else {
        println!(
            "{}: {} markers ({:?} backend)",
            a.image.display(),
            obs.len(),
            a.backend
        );
        for o in &obs {
            let c = o.corners;
            println!(
                "  id {:>3}  corners ({:.2},{:.2}) ({:.2},{:.2}) ({:.2},{:.2}) ({:.2},{:.2})  tvec [{:.4}, {:.4}, {:.4}] m  rvec [{:.4}, {:.4}, {:.4}]  reproj {:.3} px{}",
                o.id,
                c[0][0],
                c[0][1],
                c[1][0],
                c[1][1],
                c[2][0],
                c[2][1],
                c[3][0],
                c[3][1],
                o.tvec[0],
                o.tvec[1],
                o.tvec[2],
                o.rvec[0],
                o.rvec[1],
                o.rvec[2],
                o.reprojection_error,
                if o.ambiguous { "  ambiguous" } else { "" }
            );
        }
    }
    Ok(())
}
