//! `rafsim drive`: a scripted route, headless, through the ECS app (one update = one tick).

use std::path::PathBuf;
use std::sync::Arc;

use super::{CliError, CliResult, load_level, write_file};
use bevy::app::App;
use bevy::ecs::world::World;

use crate::headless_app;
use crate::level::LoadedLevel;
use crate::localization::{Estimates, LocalizerId, LocalizerSpec, pose_error};
use crate::model_store::ModelStore;
use crate::robot::route::Route;
use crate::sim::{CameraSensor, Clock, RunSetup, RunStatus, SimConfig};
use crate::telemetry::{EstimateLog, Telemetry};
use crate::vision::Backend;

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
    /// With --localize: draw every localizer's path over the field and its error against time
    /// into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

pub fn run(a: Args) -> CliResult {
    let level = Arc::new(load_level(&a.level)?);
    let route = Route::load(&a.route)?;
    check(&a)?;
    let setup = run_setup(&a, &level, route)?;
    let mut app = headless_app(setup);
    let frames = drive_to_the_end(&mut app, a.frames.as_deref())?;
    let world = app.world();
    let tel = world.resource::<Telemetry>();
    write_file(&a.out, tel.to_csv().as_bytes())?;
    if let Some(path) = &a.localize {
        localizers_out(&a, world, &level, path)?;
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

/// The arguments that do not fit together; the frames' folder made.
fn check(a: &Args) -> CliResult {
    if !(a.max_secs > 0.0 && a.max_secs.is_finite()) {
        return Err(CliError::input("--max-secs must be positive"));
    }
    if a.localize.is_some() && a.camera_hz == 0 {
        return Err(CliError::input(
            "--localize needs the camera: --camera-hz above 0",
        ));
    }
    if a.plot.is_some() && a.localize.is_none() {
        return Err(CliError::input(
            "--plot draws the localizers' paths: it needs --localize",
        ));
    }
    if let Some(dir) = &a.frames {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::failed(format!("{}: {e}", dir.display())))?;
    }
    Ok(())
}

/// The run: the level, the route, the seed and camera, the localizers (with the default ML
/// model) when asked for.
fn run_setup(a: &Args, level: &Arc<LoadedLevel>, route: Route) -> Result<RunSetup, CliError> {
    let config = SimConfig {
        seed: a.seed,
        camera_hz: a.camera_hz,
        ..SimConfig::default()
    };
    let mut setup = RunSetup::new(level.clone())
        .with_config(config)
        .with_route(route);
    setup.max_ticks = Some((a.max_secs * f64::from(setup.config.tick_hz)).ceil() as u64);
    if a.localize.is_some() {
        let model = ModelStore::user()
            .default_ml2(level, &|s| eprintln!("{s}"))
            .map_err(|e| CliError::failed(e.to_string()))?;
        setup = setup.with_localizers(Backend::Rust, LocalizerSpec::standard(Arc::new(model)));
    }
    Ok(setup)
}

/// Steps the app until the run ends, writing each camera frame into `frames` when asked;
/// returns how many were written.
fn drive_to_the_end(
    app: &mut App,
    frames_dir: Option<&std::path::Path>,
) -> Result<usize, CliError> {
    let mut frames = 0usize;
    loop {
        app.update();
        let world = app.world();
        let tick = world.resource::<Clock>().tick;
        if let (Some(dir), Some(f)) = (frames_dir, &world.resource::<CameraSensor>().latest)
            && f.tick == tick
        {
            write_file(&dir.join(format!("frame_{tick:06}.png")), &f.frame.to_png())?;
            frames += 1;
        }
        if world.resource::<RunStatus>().ended.is_some() {
            break;
        }
    }
    Ok(frames)
}

/// The localizers' log (`path`), their plot, and each one's error along the route and at its end.
fn localizers_out(
    a: &Args,
    world: &World,
    level: &LoadedLevel,
    path: &std::path::Path,
) -> CliResult {
    write_file(path, world.resource::<EstimateLog>().to_csv().as_bytes())?;
    if let Some(png) = &a.plot {
        let title = format!(
            "{} on {} (seed {})",
            a.route.display(),
            level.level.name,
            a.seed
        );
        let bytes =
            crate::lab::plot::trajectories(&level.level, world.resource::<EstimateLog>(), &title)
                .map_err(|e| CliError::failed(format!("{}: {e}", png.display())))?;
        write_file(png, &bytes)?;
    }
    let e = world.resource::<Estimates>();
    let log = world.resource::<EstimateLog>();
    // Each localizer's error along the route: every tick where it has an estimate.
    let along = |k: usize| {
        let t = log.names.iter().position(|n| *n == LocalizerId::Truth)?;
        let mut sums = crate::competition::report::ErrorSums::new(log.names[k]);
        for r in &log.records {
            if let (Some(truth), Some(est)) = (r.estimates[t], r.estimates[k]) {
                sums.add(pose_error(&est.pose, &truth.pose));
            }
        }
        Some(sums.finish())
    };
    if let Some(truth) = e.get(LocalizerId::Truth) {
        for (k, est) in
            e.0.iter()
                .enumerate()
                .filter(|(_, e)| e.id != LocalizerId::Truth)
        {
            if let Some(p) = est.estimate {
                let path = along(k).map_or(String::new(), |s| {
                    format!(
                        "mean {:.1} mm, max {:.1} mm along the route; ",
                        1e3 * s.mean_position_error_m,
                        1e3 * s.max_position_error_m
                    )
                });
                let e = pose_error(&p.pose, &truth.pose);
                println!(
                    "  {:<13} {path}ends {:.1} mm, {:.2} deg from the truth",
                    est.id.name(),
                    1000.0 * e.position,
                    e.heading_deg.abs()
                );
            }
        }
    }
    Ok(())
}
