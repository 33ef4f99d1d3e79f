//! `rafsim drive`: a scripted route, headless, through the ECS app (one update = one tick).

use std::path::PathBuf;
use std::sync::Arc;

use super::{CliError, CliResult, load_level, write_file};
use crate::robot::route::Route;
use crate::sim::{CameraSensor, Clock, SimConfig};
use crate::telemetry::Telemetry;
use crate::{SimPlugin, headless_app, headless_app_with};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long)]
    pub level: PathBuf,
    /// Route file (RON): timed wheel commands and waypoints.
    #[arg(long)]
    pub route: PathBuf,
    /// Per-tick CSV: t, true pose, odometry pose, encoder counts, wheel speeds.
    #[arg(long)]
    pub out: PathBuf,
    /// Write every camera frame as PNG into this folder.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera rate (Hz); 0 turns the camera off.
    #[arg(long, default_value_t = 30)]
    pub camera_hz: u32,
    /// Stop after this much simulated time even if the route is not done (s).
    #[arg(long, default_value_t = 300.0)]
    pub max_secs: f64,
    /// Run every localizer side by side (truth, odometry, analytic EKF, ML approach 2, ML
    /// approach 2 in the EKF) on the camera's detections, and write their estimates here (CSV).
    #[arg(long)]
    pub localize: Option<PathBuf>,
}

pub fn run(a: Args) -> CliResult {
    let level = Arc::new(load_level(&a.level)?);
    let route = Route::load(&a.route)?;
    if !(a.max_secs > 0.0 && a.max_secs.is_finite()) {
        return Err(CliError::input("--max-secs must be positive"));
    }
    if let Some(dir) = &a.frames {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::failed(format!("{}: {e}", dir.display())))?;
    }
    let config = SimConfig {
        seed: a.seed,
        camera_hz: a.camera_hz,
        ..SimConfig::default()
    };
    let max_ticks = (a.max_secs * f64::from(config.tick_hz)).ceil() as u64;
    let start_pose: crate::math::Pose2 = route
        .start
        .map(Into::into)
        .unwrap_or_else(|| level.level.start_pose.into());
    let mut app = if a.localize.is_some() {
        use crate::localization::{
            Ekf, GroundTruth, Localizer, MarkerMap, MlMarkers, MlPerMarker, OdometryOnly,
        };
        if a.camera_hz == 0 {
            return Err(CliError::input(
                "--localize needs the camera: --camera-hz above 0",
            ));
        }
        let log = |s: &str| eprintln!("{s}");
        let ml = crate::localization::default_model::ml2_model(&level, &log)
            .map_err(CliError::failed)?;
        let ml_fused = crate::localization::default_model::ml2_model(&level, &log)
            .map_err(CliError::failed)?;
        let locs: Vec<Box<dyn Localizer>> = vec![
            Box::new(GroundTruth::new()),
            Box::new(OdometryOnly::new(start_pose)),
            Box::new(Ekf::new(
                "analytic-ekf",
                MarkerMap::new(&level),
                Some(start_pose),
            )),
            Box::new(MlPerMarker::new(ml)),
            Box::new(Ekf::new(
                "ml2-ekf",
                // The model's own held-out error is its measurement noise.
                MlMarkers {
                    sigma: ml_fused.header.residual_sigma.unwrap_or([0.1, 0.1, 0.26]),
                    model: ml_fused,
                },
                Some(start_pose),
            )),
        ];
        headless_app_with(
            SimPlugin::new(level.clone(), config, Some(route), None),
            |app| {
                app.add_plugins(crate::vision::plugin::VisionPlugin {
                    backend: crate::vision::Backend::Rust,
                })
                .add_plugins(crate::localization::plugin::LocalizationPlugin::new(locs));
            },
        )
    } else {
        headless_app(SimPlugin::new(level, config, Some(route), None))
    };
    let mut estimates = String::new();
    let mut frames = 0usize;
    loop {
        app.update();
        let world = app.world();
        let tick = world.resource::<Clock>().tick;
        if let (Some(dir), Some(f)) = (&a.frames, &world.resource::<CameraSensor>().latest)
            && f.tick == tick
        {
            write_file(&dir.join(format!("frame_{tick:06}.png")), &f.frame.to_png())?;
            frames += 1;
        }
        if a.localize.is_some() {
            let e = &world.resource::<crate::localization::plugin::Estimates>().0;
            if estimates.is_empty() {
                estimates.push_str("tick,t");
                for (name, _) in e {
                    estimates.push_str(&format!(",{name}_x,{name}_y,{name}_theta_deg,{name}_fix"));
                }
                estimates.push('\n');
            }
            estimates.push_str(&format!(
                "{tick},{:.3}",
                tick as f64 / f64::from(world.resource::<Clock>().tick_hz)
            ));
            for (_, est) in e {
                match est {
                    Some(p) => estimates.push_str(&format!(
                        ",{:.6},{:.6},{:.4},{}",
                        p.pose.x,
                        p.pose.y,
                        p.pose.theta.to_degrees(),
                        u8::from(p.fix)
                    )),
                    None => estimates.push_str(",,,,"),
                }
            }
            estimates.push('\n');
        }
        let sim_done = {
            let ctrl = world.resource::<crate::sim::Controller>();
            let robot = world.resource::<crate::sim::Robot>();
            ctrl.0.as_ref().is_none_or(|f| f.finished())
                && robot.wheels.left == 0.0
                && robot.wheels.right == 0.0
        };
        if sim_done || tick >= max_ticks {
            break;
        }
    }
    let tel = app.world().resource::<Telemetry>();
    write_file(&a.out, tel.to_csv().as_bytes())?;
    if let Some(path) = &a.localize {
        write_file(path, estimates.as_bytes())?;
        let e = &app
            .world()
            .resource::<crate::localization::plugin::Estimates>()
            .0;
        if let Some(Some(truth)) = e.first().map(|x| x.1) {
            for (name, est) in e.iter().skip(1) {
                if let Some(p) = est {
                    println!(
                        "  {name:<13} ends {:.1} mm, {:.2} deg from the truth",
                        1000.0 * crate::localization::position_error(&p.pose, &truth.pose),
                        crate::math::wrap_angle(p.pose.theta - truth.pose.theta)
                            .to_degrees()
                            .abs()
                    );
                }
            }
        }
    }
    if let Some(last) = tel.records.last() {
        println!(
            "{}: {} ticks ({:.2} s); true ({:.4}, {:.4}, {:.2} deg), odometry ({:.4}, {:.4}, {:.2} deg){}",
            a.out.display(),
            last.tick,
            last.time,
            last.truth.x,
            last.truth.y,
            last.truth.theta.to_degrees(),
            last.odometry.x,
            last.odometry.y,
            last.odometry.theta.to_degrees(),
            if a.frames.is_some() {
                format!("; {frames} frames")
            } else {
                String::new()
            }
        );
    }
    Ok(())
}
