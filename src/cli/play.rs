//! `rafsim play` (and `rafsim` with no command): the game window.

use std::path::PathBuf;

use super::{CliError, CliResult};

#[derive(clap::Args, Debug)]
pub struct PlayArgs {
    /// A scenario file (RON), e.g. levels/scenarios/round1_analytic.ron; without one, free play
    /// on --level.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The level for free play (default: the official field, levels/robotatfactory4.ron).
    #[arg(long)]
    pub level: Option<PathBuf>,
    /// Play this round (1, 2 or 3).
    #[arg(long)]
    pub round: Option<u8>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Start with the autopilot driving (G toggles it).
    #[arg(long)]
    pub autopilot: bool,
    /// The localizer the autopilot steers on (truth, odometry, analytic-ekf, ml2, ml2-ekf).
    #[arg(long)]
    pub localizer: Option<String>,
    /// Exit once this many ticks have run or the match is over (after --screenshot and
    /// --report): for scripts and CI.
    #[arg(long)]
    pub exit_after_ticks: Option<u64>,
    /// Save a PNG of the window just before exiting (with --exit-after-ticks).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Write the match's JSON report (as `rafsim match` does) just before exiting (with
    /// --exit-after-ticks).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Simulation speed: 0.25, 0.5, 1, 2, 4 or 8 × real time.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Window size (logical pixels).
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// The 3D view to start in: orbit, top-down, follow or eye (V cycles them).
    #[arg(long, default_value = "orbit")]
    pub view: String,
    /// Print where the frames' time went (simulation, our systems and UI, the whole frame).
    #[arg(long)]
    pub frame_stats: bool,
    #[command(flatten)]
    pub bridge: super::game::BridgeArgs,
}

#[cfg(feature = "window")]
pub fn run(a: PlayArgs, replay: Option<crate::competition::Record>) -> CliResult {
    use crate::gui::{PlayError, PlayOptions, play};
    if !crate::gui::controls::SPEEDS.contains(&a.speed) {
        return Err(CliError::input(format!(
            "--speed {}: one of 0.25, 0.5, 1, 2, 4, 8",
            a.speed
        )));
    }
    if (a.screenshot.is_some() || a.report.is_some()) && a.exit_after_ticks.is_none() {
        return Err(CliError::input(
            "--screenshot and --report are written at the scripted exit: add --exit-after-ticks N",
        ));
    }
    if a.width < 320 || a.height < 240 || a.width > 8192 || a.height > 8192 {
        return Err(CliError::input("--width/--height: 320x240 to 8192x8192"));
    }
    let Some(view) = crate::gui::controls::ViewMode::ALL
        .into_iter()
        .find(|v| v.key() == a.view)
    else {
        return Err(CliError::input(format!(
            "--view {}: one of orbit, top-down, follow, eye",
            a.view
        )));
    };
    // A bridge's control period is the scenario's unless --control-period says it (the scenario
    // is read again when the window starts; an error in it is said then, as without a bridge).
    let scenario_period = match (&a.bridge.bridge, &a.scenario) {
        (Some(_), Some(path)) => crate::competition::scenario::load(path, &Default::default())
            .ok()
            .and_then(|p| p.scenario.control_period),
        _ => None,
    };
    let controller = a.bridge.controller(false, scenario_period)?;
    let opts = PlayOptions {
        view,
        scenario: a.scenario,
        level: a.level,
        round: a.round,
        seed: a.seed,
        autopilot: a.autopilot,
        localizer: a.localizer,
        replay,
        exit_after_ticks: a.exit_after_ticks,
        screenshot: a.screenshot,
        report: a.report,
        speed: a.speed,
        width: a.width,
        height: a.height,
        frame_stats: a.frame_stats,
        controller,
    };
    play(opts).map_err(|e| match e {
        PlayError::Input(m) => CliError::input(m),
        PlayError::Failed(m) => CliError::failed(m),
    })
}

#[cfg(not(feature = "window"))]
pub fn run(_: PlayArgs, _: Option<crate::competition::Record>) -> CliResult {
    Err(CliError::failed(
        "this rafsim was built without the window (feature `gui`); headless: `rafsim match \
         SCENARIO`, `rafsim replay RECORD`",
    ))
}

impl Default for PlayArgs {
    fn default() -> Self {
        Self {
            scenario: None,
            level: None,
            round: None,
            seed: None,
            autopilot: false,
            localizer: None,
            exit_after_ticks: None,
            screenshot: None,
            report: None,
            speed: 1.0,
            width: 1280,
            height: 720,
            view: "orbit".into(),
            frame_stats: false,
            bridge: Default::default(),
        }
    }
}
