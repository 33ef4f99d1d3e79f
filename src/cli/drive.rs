//! `rafsim drive`: a scripted route, headless, through the ECS app (one update = one tick).

use std::path::PathBuf;
use std::sync::Arc;

use super::{CliError, CliResult, load_level, write_file};
use crate::robot::route::Route;
use crate::sim::{CameraSensor, Clock, SimConfig};
use crate::telemetry::Telemetry;
use crate::{SimPlugin, headless_app};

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
    let mut app = headless_app(SimPlugin::new(level, config, Some(route), None));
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
