//! The game window (feature `gui`): the 3D field, keyboard driving, the camera's view with its
//! detections, every localizer against the truth, the match's HUD.
//!
//! The window adds drawing and input only. The run is the headless one: `SimPlugin`'s
//! `FixedUpdate` chain and the match's judge (`competition::MatchPlugin`) in the same order, fed the
//! same `RunSetup` a scenario gives `rafsim match`; the keyboard writes `Teleop` (the command a
//! controller reads in the input phase) and the takeover switch, the pause and single step hold
//! the run between ticks ([`crate::HoldAt`]), and the speed scales Bevy's virtual clock, so a
//! tick's results never depend on the frame rate or on what is drawn. A scenario played in the
//! window gives the report `rafsim match` gives (a test).
//!
//! Feature plugins, one file (or folder) a concern, in the shape of bevy_new_2d: each adds its own
//! resources and systems to the ordered [`GuiSet`]s. [`input`] (keys and the window's state into
//! the run), [`view`] (cameras, the camera panel's images, the field following the run),
//! [`panels`] (egui: camera frame, localizers, map, plots, HUD, help), [`timeline`] (looking
//! back, "what if"), [`jobs`] (a model trained in the background), [`script`] (the scripted
//! exit), [`exports`] (files natively, downloads in the page), [`dev_tools`] (frame statistics, CPU spans); plain
//! data beside them: [`controls`] (keys → commands and the window's state), [`scene`] (the 3D
//! field from the level), [`session`] (what is played, restarts), [`display`] (the X probe,
//! native only).
//! Nothing here reads files or starts threads on its own (the browser runs it too): the command
//! line's `--screenshot` and `--report` outputs, a "what if" model file and the jobs panel's
//! thread are native-only; the exports are downloads in the page ([`web`]: the page's URL, its
//! files and its JS hook, `window.rafsim`).
#![allow(clippy::disallowed_methods)]

pub mod controls;
mod dev_tools;
#[cfg(not(target_arch = "wasm32"))]
mod display;
mod error;
mod exports;
mod input;
pub mod jobs;
pub mod panels;
pub mod scene;
mod script;
mod session;
pub mod timeline;
mod view;
pub mod web;

use std::path::PathBuf;
use std::sync::Arc;

use bevy::prelude::*;
use bevy::window::{PresentMode, WindowResolution};
use bevy_egui::EguiPlugin;

pub use dev_tools::FrameStats;

use crate::SimPlugin;
use crate::competition::{MatchPlugin, Record};
use controls::{UiState, ViewMode};
#[cfg(not(target_arch = "wasm32"))]
pub use display::display_available;
pub use error::GuiError;
use script::Script;
pub use session::{Session, free_play_text};

/// How `rafsim play` opens the window.
#[derive(Debug, Clone, Default)]
pub struct PlayOptions {
    /// A scenario file; without one, free play on `level` (the official field by default).
    pub scenario: Option<PathBuf>,
    pub level: Option<PathBuf>,
    pub round: Option<u8>,
    pub seed: Option<u64>,
    /// Start with the autopilot driving.
    pub autopilot: bool,
    /// The localizer the autopilot steers on.
    pub localizer: Option<String>,
    /// Play a recorded match (`rafsim match --record`) instead.
    pub replay: Option<Record>,
    /// Exit once this many ticks have run (or the match is over), after the screenshot and the
    /// report.
    pub exit_after_ticks: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub report: Option<PathBuf>,
    /// Simulation speed (× real time).
    pub speed: f64,
    pub width: u32,
    pub height: u32,
    /// Print where the frames' time went at exit.
    pub frame_stats: bool,
    pub view: ViewMode,
    /// Every attempt driven by this instead of the keyboard and the autopilot (a team's
    /// program over the bridge, `--bridge`).
    pub controller: Option<crate::control::ControllerSetup>,
}

impl PlayOptions {
    /// What these options change in the scenario they play: the seed, the round and the
    /// localizer steered on (the window and the page's `report=1` read them alike).
    pub fn overrides(&self) -> crate::competition::scenario::Overrides {
        crate::competition::scenario::Overrides {
            seed: self.seed,
            round: self.round,
            localizer: self.localizer.clone(),
            time_limit: None,
            ..Default::default()
        }
    }
}

/// Why the window did not open or did not finish.
#[derive(Debug)]
pub enum PlayError {
    /// Bad input (a scenario, a level, an argument): exit 2.
    Input(String),
    /// Anything else (no display): exit 1.
    Failed(String),
}

/// Opens the window and plays until it is closed (or `--exit-after-ticks`).
pub fn play(opts: PlayOptions) -> Result<(), PlayError> {
    if !(opts.speed.is_finite() && opts.speed > 0.0) {
        return Err(PlayError::Input("--speed must be a positive number".into()));
    }
    // Bad input first (exit 2), then the display (exit 1).
    let session = Session::new(&opts)?;
    #[cfg(not(target_arch = "wasm32"))]
    if let Err(why) = display_available() {
        return Err(PlayError::Failed(format!(
            "{why}: the window needs X11. Run it under a virtual display \
             (`xvfb-run -a rafsim play ...`), or headless: `rafsim match SCENARIO`, \
             `rafsim replay RECORD`, `rafsim drive ...`"
        )));
    }
    let (run, setup) = session.start();
    let mut ui = UiState {
        autopilot: opts.autopilot || opts.replay.is_some(),
        view: opts.view,
        ..UiState::default()
    };
    ui.speed = controls::SPEEDS
        .iter()
        .position(|s| (*s - opts.speed).abs() < 1e-9)
        .unwrap_or(2);
    ui.localizer = session
        .steerable
        .iter()
        .position(|n| *n == session.prep.driver)
        .unwrap_or(0);
    let outbox = Outbox::default();
    let mut app = App::new();
    app.add_plugins(
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title: format!("rafsim — {}", session.prep.scenario.name),
                    resolution: WindowResolution::new(opts.width, opts.height),
                    present_mode: PresentMode::AutoVsync,
                    // The page's canvas, sized to the browser's window and following it.
                    #[cfg(target_arch = "wasm32")]
                    canvas: Some("#bevy".into()),
                    #[cfg(target_arch = "wasm32")]
                    fit_canvas_to_parent: true,
                    ..default()
                }),
                ..default()
            })
            .set(bevy::log::LogPlugin {
                level: bevy::log::Level::WARN,
                ..default()
            }),
    )
    .add_plugins(EguiPlugin::default())
    .add_plugins((SimPlugin, MatchPlugin, GuiPlugin))
    .insert_resource(Script::new(
        opts.exit_after_ticks,
        opts.screenshot.clone(),
        opts.report.clone(),
    ))
    .insert_resource(ui)
    .insert_resource(session)
    .insert_resource(run)
    .insert_resource(setup)
    .insert_resource(outbox.clone())
    .add_systems(Last, fill_outbox);
    // `App::run` hands the app to the runner and leaves an empty one: what the run leaves for
    // afterwards goes through the outbox.
    let exit = app.run();
    let (stats, failure) = outbox
        .0
        .lock()
        .map(|o| (o.stats.clone(), o.failure.clone()))
        .unwrap_or_default();
    if opts.frame_stats
        && let Some(s) = stats
    {
        println!("{}", s.summary());
    }
    match (exit, failure) {
        (_, Some(f)) => Err(PlayError::Failed(f)),
        (AppExit::Success, None) => Ok(()),
        (AppExit::Error(code), None) => Err(PlayError::Failed(format!("exit code {code}"))),
    }
}

/// What a run leaves for after the window has closed.
#[derive(Resource, Clone, Default)]
struct Outbox(Arc<std::sync::Mutex<OutboxContents>>);

#[derive(Default)]
struct OutboxContents {
    stats: Option<FrameStats>,
    failure: Option<String>,
}

fn fill_outbox(outbox: Res<Outbox>, stats: Res<FrameStats>, script: Res<Script>) {
    if let Ok(mut o) = outbox.0.lock() {
        o.stats = Some(stats.clone());
        o.failure.clone_from(&script.failure);
    }
}

/// The order of the window's `Update` systems, each set after the one before: frame statistics,
/// input into the run, what the run shows (the timeline's frame, the camera image, "what if",
/// jobs), the 3D view, the scripted exit, the software renderer's fallback.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GuiSet {
    Stats,
    Input,
    Update,
    View,
    Exit,
    Render,
}

/// Draws and drives: the feature plugins, in their sets.
pub struct GuiPlugin;

impl Plugin for GuiPlugin {
    fn build(&self, app: &mut App) {
        app.configure_sets(
            Update,
            (
                GuiSet::Stats,
                GuiSet::Input,
                GuiSet::Update,
                GuiSet::View,
                GuiSet::Exit,
                GuiSet::Render,
            )
                .chain(),
        )
        .add_plugins((
            dev_tools::plugin,
            input::plugin,
            view::plugin,
            timeline::plugin,
            jobs::plugin,
            panels::plugin,
            script::plugin,
            exports::plugin,
        ));
        #[cfg(target_arch = "wasm32")]
        app.add_plugins(web::plugin);
    }
}
