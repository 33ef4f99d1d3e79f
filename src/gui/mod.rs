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
//! Modules: [`controls`] (keys → commands and the window's state, plain data), [`scene`] (the 3D
//! field from the level), [`panels`] (egui: camera frame, localizers, map, plots, HUD, help),
//! [`timeline`] (looking back, "what if"), [`jobs`] (a model trained in the background).
//! Nothing here reads files or starts threads on its own (the browser build will run it): the
//! command line's `--screenshot` and `--report` outputs, the exports, a "what if" model file and
//! the jobs panel's thread are native-only.

pub mod controls;
pub mod jobs;
pub mod panels;
pub mod scene;
pub mod timeline;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use bevy::camera::Viewport;
use bevy::prelude::*;
use bevy::window::{PresentMode, WindowResolution};
use bevy_egui::input::EguiWantsInput;
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};

use crate::competition::referee::Referee;
use crate::competition::scenario::{self, Overrides, Prepared};
use crate::competition::takeover::{TakeoverSetup, TakeoverSwitch};
use crate::competition::{self, MatchPlugin, MatchRun, Record};
use crate::control::{ControllerSetup, Teleop};
use crate::field::Field;
use crate::localization::{LocalizerId, LocalizerSpec};
use crate::physics::Physics;
use crate::sim::{Clock, Robot};
use crate::{HoldAt, SimPlugin};
use controls::{UiState, ViewMode};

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
}

/// Why the window did not open or did not finish.
#[derive(Debug)]
pub enum PlayError {
    /// Bad input (a scenario, a level, an argument): exit 2.
    Input(String),
    /// Anything else (no display): exit 1.
    Failed(String),
}

/// The free-play scenario: the level's field, a round, the autopilot (when asked) on the
/// analytic EKF with odometry beside it.
pub fn free_play_text(level: &std::path::Path, round: u8) -> String {
    format!(
        "(name: \"free play\", level: {:?}, round: {round}, driver: \"analytic-ekf\", \
         compare: [\"odometry\"])",
        level.display().to_string()
    )
}

/// What the window plays, and how to start it again.
#[derive(Resource)]
pub struct Session {
    /// The scenario's text and path (free play: generated).
    text: String,
    path: PathBuf,
    overrides: Overrides,
    pub prep: Arc<Prepared>,
    pub specs: Vec<LocalizerSpec>,
    pub replay: Option<Arc<Record>>,
    pub switch: Arc<TakeoverSwitch>,
    /// The localizers the autopilot can steer on, in the roster's order.
    pub steerable: Vec<LocalizerId>,
}

impl Session {
    fn new(opts: &PlayOptions) -> Result<Self, PlayError> {
        let overrides = Overrides {
            seed: opts.seed,
            round: opts.round,
            localizer: opts.localizer.clone(),
            time_limit: None,
            ..Default::default()
        };
        let (text, path) = match (&opts.replay, &opts.scenario) {
            (Some(r), _) => (r.scenario_text.clone(), PathBuf::from(&r.scenario_path)),
            (None, Some(p)) => (
                std::fs::read_to_string(p)
                    .map_err(|e| PlayError::Input(format!("{}: {e}", p.display())))?,
                p.clone(),
            ),
            (None, None) => {
                let level = opts
                    .level
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("levels/robotatfactory4.ron"));
                let level = std::fs::canonicalize(&level)
                    .map_err(|e| PlayError::Input(format!("{}: {e}", level.display())))?;
                (free_play_text(&level, 1), PathBuf::from("free-play.ron"))
            }
        };
        let overrides = match &opts.replay {
            Some(r) => r.overrides.clone(),
            None => overrides,
        };
        let prep = scenario::prepare(&text, &path, &overrides)
            .map_err(|e| PlayError::Input(e.to_string()))?;
        let specs = competition::localizer_specs(&prep, || {
            crate::model_store::ModelStore::user()
                .default_ml2(&prep.level, &|s| eprintln!("{s}"))
                .map(Arc::new)
        })
        .map_err(|e| PlayError::Failed(e.to_string()))?;
        let steerable = prep.scenario.localizers();
        let switch = TakeoverSwitch::new(opts.autopilot, prep.scenario.driver_id());
        Ok(Self {
            text,
            path,
            overrides,
            prep: Arc::new(prep),
            specs,
            replay: opts.replay.clone().map(Arc::new),
            switch,
            steerable,
        })
    }

    /// Plays round `round` from now on (the same scenario otherwise).
    fn set_round(&mut self, round: u8) -> Result<(), String> {
        if self.replay.is_some() || self.prep.scenario.round == round {
            return Ok(());
        }
        self.prepare(Overrides {
            round: Some(round),
            ..self.overrides.clone()
        })
    }

    /// Plays with `overrides` from the next restart on, once the scenario accepts them.
    fn prepare(&mut self, overrides: Overrides) -> Result<(), String> {
        let prep =
            scenario::prepare(&self.text, &self.path, &overrides).map_err(|e| e.to_string())?;
        self.overrides = overrides;
        self.prep = Arc::new(prep);
        Ok(())
    }

    /// The settings the run is played with (the scenario's unless changed in the window).
    pub fn settings(&self) -> panels::RunSettings {
        let s = &self.prep.scenario;
        panels::RunSettings {
            camera: self.overrides.camera.clone().unwrap_or_default(),
            noise_sigma: s.camera_noise.noise_sigma,
            odometry: self.prep.level.robot.odometry.clone(),
            detector: self.overrides.detector.unwrap_or_default(),
        }
    }

    /// Plays with `settings` from the next restart on (the scenario checks them as it checks
    /// the command line's). The ML localizers keep their model.
    fn apply_settings(&mut self, settings: &panels::RunSettings) -> Result<(), String> {
        if self.replay.is_some() {
            return Err("a replay plays as it was recorded".into());
        }
        self.prepare(Overrides {
            camera: (!settings.camera.is_empty()).then(|| settings.camera.clone()),
            noise_sigma: Some(settings.noise_sigma),
            odometry: Some(settings.odometry.clone()),
            detector: Some(settings.detector),
            ..self.overrides.clone()
        })
    }

    /// A fresh match: its judge and its first attempt's setup.
    fn start(&self) -> (MatchRun, crate::RunSetup) {
        let (run, mut setup) = MatchRun::new(
            self.prep.clone(),
            self.specs.clone(),
            self.replay.clone(),
            false,
        );
        if self.replay.is_some() {
            return (run, setup);
        }
        let s = &self.prep.scenario;
        let takeover = TakeoverSetup {
            autopilot: s.autopilot_setup(),
            switch: self.switch.clone(),
            truth: self.steerable.contains(&LocalizerId::Truth),
        };
        let run = run.with_controller(ControllerSetup::Custom(Arc::new(takeover)), &mut setup);
        (run, setup)
    }
}

/// Whether an X server answers at `$DISPLAY` (winit would panic without one).
pub fn display_available() -> Result<(), String> {
    let display = std::env::var("DISPLAY").unwrap_or_default();
    if display.is_empty() {
        return Err("no display ($DISPLAY is not set)".into());
    }
    #[cfg(unix)]
    {
        // ":N" or ":N.S" is the local socket; "host:N" is TCP port 6000 + N.
        let (host, rest) = display.split_once(':').unwrap_or(("", display.as_str()));
        let n: u16 = rest
            .split('.')
            .next()
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| format!("$DISPLAY `{display}` is not a display name"))?;
        let reachable = if host.is_empty() || host == "unix" {
            std::os::unix::net::UnixStream::connect(format!("/tmp/.X11-unix/X{n}")).is_ok()
        } else {
            std::net::TcpStream::connect_timeout(
                &std::net::ToSocketAddrs::to_socket_addrs(&(host, 6000 + n))
                    .ok()
                    .and_then(|mut a| a.next())
                    .ok_or_else(|| format!("$DISPLAY `{display}`: unknown host"))?,
                Duration::from_secs(2),
            )
            .is_ok()
        };
        if !reachable {
            return Err(format!("no X server answers at $DISPLAY `{display}`"));
        }
    }
    Ok(())
}

/// Opens the window and plays until it is closed (or `--exit-after-ticks`).
pub fn play(opts: PlayOptions) -> Result<(), PlayError> {
    if !(opts.speed.is_finite() && opts.speed > 0.0) {
        return Err(PlayError::Input("--speed must be a positive number".into()));
    }
    // Bad input first (exit 2), then the display (exit 1).
    let session = Session::new(&opts)?;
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
        .position(|n| *n == session.prep.scenario.driver_id())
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
    .insert_resource(Script {
        exit_after_ticks: opts.exit_after_ticks,
        screenshot: opts.screenshot.clone(),
        report: opts.report.clone(),
        ..Script::default()
    })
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

/// Draws and drives: the scene, the keys, the camera, the panels, the script's exit.
pub struct GuiPlugin;

impl Plugin for GuiPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<UiState>()
            .init_resource::<Script>()
            .init_resource::<OrbitCamera>()
            .init_resource::<panels::PanelState>()
            .init_resource::<timeline::Replayed>()
            .init_resource::<timeline::WhatIf>()
            .init_resource::<jobs::Jobs>()
            .init_resource::<crate::telemetry::history::History>()
            .init_resource::<HoldAt>()
            .init_resource::<FrameStats>()
            .add_systems(Startup, setup_view)
            .add_systems(
                RunFixedMainLoop,
                (
                    sim_begin.in_set(bevy::app::RunFixedMainLoopSystems::BeforeFixedMainLoop),
                    sim_end.in_set(bevy::app::RunFixedMainLoopSystems::AfterFixedMainLoop),
                ),
            )
            .add_systems(
                Update,
                (
                    ours_begin,
                    keyboard,
                    apply_ui,
                    timeline::rerender,
                    upload_frame,
                    timeline::what_if,
                    jobs::jobs_system,
                    respawn_field,
                    sync_scene,
                    mouse_orbit,
                    place_camera,
                    place_eye,
                    draw_gizmos,
                    script,
                    software_renderer,
                )
                    .chain(),
            )
            .add_systems(EguiPrimaryContextPass, panels::ui_system);
        #[cfg(not(target_arch = "wasm32"))]
        app.add_systems(Last, exports);
    }
}

/// Where a frame's time goes (`--frame-stats`): the simulation's ticks, our own systems and UI
/// (everything of this module's, egui's layout included), and the whole frame.
#[derive(Resource, Default, Debug, Clone)]
pub struct FrameStats {
    pub frames: u64,
    /// Seconds, summed over the frames counted.
    pub frame: f64,
    pub sim: f64,
    /// The simulation's wall time: the CPU of its thread and whatever its rayon helpers take
    /// while it waits for them (the render's rows run on every core).
    pub sim_wall: f64,
    /// Simulated seconds of the ticks counted.
    pub simulated: f64,
    pub ours: f64,
    pub ticks: u64,
    last_tick: u64,
    sim_mark: Option<(f64, bevy::platform::time::Instant)>,
}

impl FrameStats {
    /// Frames before this are warm-up (shader compilation, the first uploads), not counted.
    const WARMUP: u64 = 30;
    fn counting(&self) -> bool {
        self.frames >= Self::WARMUP
    }

    /// A one-line summary, per counted frame.
    pub fn summary(&self) -> String {
        let n = self.frames.saturating_sub(Self::WARMUP).max(1) as f64;
        format!(
            "frames {} (after {} warm-up): frame {:.2} ms (wall), simulation {:.2} ms CPU on its thread, {:.2} ms wall ({:.1} ticks, {:.1} % of the {:.1} ms they simulate), our systems and UI {:.2} ms CPU",
            self.frames.saturating_sub(Self::WARMUP),
            Self::WARMUP,
            1000.0 * self.frame / n,
            1000.0 * self.sim / n,
            1000.0 * self.sim_wall / n,
            self.ticks as f64 / n,
            100.0 * self.sim_wall / self.simulated.max(1e-9),
            1000.0 * self.simulated / n,
            1000.0 * self.ours / n
        )
    }
}

/// This thread's CPU time (s): what a system costs, not what the renderer's threads take from
/// it on a busy machine (wall time where the platform has no thread clock).
fn thread_cpu() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec into the valid pointer given.
        if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    thread_local! {
        static START: bevy::platform::time::Instant = bevy::platform::time::Instant::now();
    }
    START.with(|s| s.elapsed().as_secs_f64())
}

/// CPU time of our systems since the frame's start (ns), summed over threads.
static OURS_NS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Counts the CPU time from here to the end of the scope as ours.
pub(crate) struct Span(f64);

pub(crate) fn span() -> Span {
    Span(thread_cpu())
}

impl Drop for Span {
    fn drop(&mut self) {
        let ns = ((thread_cpu() - self.0).max(0.0) * 1e9) as u64;
        OURS_NS.fetch_add(ns, std::sync::atomic::Ordering::Relaxed);
    }
}

// Exclusive: they run on the thread that runs the fixed loop, so the thread clock is its own.
fn sim_begin(world: &mut World) {
    world.resource_mut::<FrameStats>().sim_mark =
        Some((thread_cpu(), bevy::platform::time::Instant::now()));
}

fn sim_end(world: &mut World) {
    let (tick, hz) = world
        .get_resource::<Clock>()
        .map_or((0, 1), |c| (c.tick, c.tick_hz.max(1)));
    let mut s = world.resource_mut::<FrameStats>();
    if let Some((cpu, wall)) = s.sim_mark.take()
        && s.counting()
    {
        s.sim += thread_cpu() - cpu;
        s.sim_wall += wall.elapsed().as_secs_f64();
        let ticks = tick.saturating_sub(s.last_tick);
        s.ticks += ticks;
        s.simulated += ticks as f64 / f64::from(hz);
    }
    s.last_tick = tick;
}

fn ours_begin(mut s: ResMut<FrameStats>, time: Res<Time<Real>>) {
    // What our systems and the UI took in the previous frame.
    let ns = OURS_NS.swap(0, std::sync::atomic::Ordering::Relaxed);
    if s.counting() {
        s.frame += time.delta_secs_f64();
        s.ours += ns as f64 * 1e-9;
    }
    s.frames += 1;
}

/// The scripted run's outputs (`--exit-after-ticks`, `--screenshot`, `--report`).
#[derive(Resource, Default)]
pub struct Script {
    pub exit_after_ticks: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub report: Option<PathBuf>,
    /// Frames since the run reached its end (the screenshot waits a few, for the last state
    /// to be drawn).
    settled: u32,
    shot: ShotState,
    pub failure: Option<String>,
}

#[derive(Default, Clone, Copy, PartialEq, Eq)]
enum ShotState {
    #[default]
    None,
    Asked,
    Saved,
}

/// The orbit camera's state.
#[derive(Resource)]
pub struct OrbitCamera {
    /// Point looked at, on the floor (world frame).
    pub target: glam::DVec2,
    pub distance: f64,
    /// Azimuth (rad, from −y towards +x) and elevation (rad).
    pub yaw: f64,
    pub pitch: f64,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        Self {
            target: glam::DVec2::ZERO,
            distance: 2.6,
            yaw: 0.0,
            pitch: 0.9,
        }
    }
}

#[derive(Component)]
pub struct MainCamera;

/// The robot's eye on the GPU: a camera with the robot camera's vertical field of view, drawn
/// into an image the camera panel shows beside the CPU frame (off unless asked for: on a
/// software renderer it costs a second 3D pass).
#[derive(Component)]
pub struct EyeCamera;

/// The image the [`EyeCamera`] draws into.
#[derive(Resource)]
pub struct EyeImage {
    pub handle: Handle<Image>,
    pub size: UVec2,
}

/// The robot camera's vertical field of view (rad): Bevy's projection is a centred pinhole, so
/// the GPU view has the real camera's fy and aspect but neither its principal point nor its
/// lens distortion (the CPU frame has both).
fn eye_fov(cam: &crate::camera::CameraConfig) -> f32 {
    (2.0 * (f64::from(cam.height) / 2.0 / cam.fy).atan()) as f32
}

/// The image the camera panel shows the CPU frame in.
#[derive(Resource)]
pub struct FrameImage {
    pub handle: Handle<Image>,
    /// The tick of the frame written into it.
    pub tick: Option<u64>,
}

/// Picks the frame the camera panel shows (the timeline's, the frozen one, or the latest) and
/// writes it into the [`FrameImage`] when it is another frame.
fn upload_frame(
    ui: Res<UiState>,
    camera: Option<Res<crate::sim::CameraSensor>>,
    perception: Option<Res<crate::vision::perception::Perception>>,
    replayed: Res<timeline::Replayed>,
    mut panel: ResMut<panels::PanelState>,
    mut shown: ResMut<FrameImage>,
    mut images: ResMut<Assets<Image>>,
) {
    let _cpu = span();
    if ui.scrub.is_some() {
        panel.frame = replayed.frame.clone();
        panel.observations = replayed.observations.clone();
    } else if !ui.frozen {
        panel.frame = camera.and_then(|c| c.latest.clone());
        panel.observations = perception.and_then(|p| p.latest.clone());
    }
    let Some(f) = &panel.frame else { return };
    if shown.tick == Some(f.tick) {
        return;
    }
    let Some(mut image) = images.get_mut(&shown.handle) else {
        return;
    };
    let (w, h) = (f.frame.width, f.frame.height);
    let size = image.texture_descriptor.size;
    if (size.width, size.height) != (w, h) {
        image.resize(bevy::render::render_resource::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        });
    }
    if let Some(data) = &mut image.data {
        for (px, g) in data.chunks_exact_mut(4).zip(&f.frame.pixels) {
            px.copy_from_slice(&[*g, *g, *g, 255]);
        }
    }
    shown.tick = Some(f.tick);
}

/// Where the robot's camera is, as a Bevy transform.
fn eye_transform(cam: &crate::camera::CameraConfig, robot: &crate::math::Pose2) -> Transform {
    let (r, c) = cam.world_pose(robot);
    Transform::from_translation(scene::to_bevy(c)).with_rotation(scene::camera_rot_to_bevy(r))
}

fn setup_view(
    mut commands: Commands,
    mut egui: ResMut<bevy_egui::EguiGlobalSettings>,
    mut textures: ResMut<bevy_egui::EguiUserTextures>,
    mut images: ResMut<Assets<Image>>,
    session: Res<Session>,
) {
    commands.spawn((
        MainCamera,
        Camera3d::default(),
        Transform::from_xyz(0.0, 2.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    let cam = &session.prep.level.camera;
    let size = eye_size(cam);
    let image = Image::new_target_texture(
        size.x,
        size.y,
        bevy::render::render_resource::TextureFormat::Bgra8UnormSrgb,
        None,
    );
    let handle = images.add(image);
    textures.add_image(bevy_egui::EguiTextureHandle::Strong(handle.clone()));
    commands.spawn((
        EyeCamera,
        Camera3d::default(),
        Camera {
            order: -1,
            is_active: false,
            clear_color: ClearColorConfig::Custom(Color::srgb(0.16, 0.17, 0.2)),
            ..default()
        },
        bevy::camera::RenderTarget::Image(handle.clone().into()),
        Projection::Perspective(PerspectiveProjection {
            fov: eye_fov(cam),
            aspect_ratio: size.x as f32 / size.y as f32,
            ..default()
        }),
        Transform::default(),
    ));
    commands.insert_resource(EyeImage { handle, size });
    // The CPU frame the detector reads, as an image of our own that each new frame is written
    // into: an egui-managed texture set anew every frame is a new image asset each time, never
    // on the GPU by the time it is drawn while frames keep coming.
    let frame = images.add(Image::new_fill(
        bevy::render::render_resource::Extent3d {
            width: cam.width.max(1),
            height: cam.height.max(1),
            depth_or_array_layers: 1,
        },
        bevy::render::render_resource::TextureDimension::D2,
        &[0, 0, 0, 255],
        bevy::render::render_resource::TextureFormat::Rgba8UnormSrgb,
        bevy::asset::RenderAssetUsages::default(),
    ));
    textures.add_image(bevy_egui::EguiTextureHandle::Strong(frame.clone()));
    commands.insert_resource(FrameImage {
        handle: frame,
        tick: None,
    });
    // The panels get a camera of their own, over the whole window: the 3D camera's viewport is
    // then the rect the panels leave (bevy_egui's side_panel example).
    egui.auto_create_primary_context = false;
    commands.spawn((
        bevy_egui::PrimaryEguiContext,
        Camera2d,
        bevy::camera::visibility::RenderLayers::none(),
        Camera {
            order: 1,
            output_mode: bevy::camera::CameraOutputMode::Write {
                blend_state: Some(bevy::render::render_resource::BlendState::ALPHA_BLENDING),
                clear_color: ClearColorConfig::None,
            },
            clear_color: ClearColorConfig::Custom(Color::NONE),
            ..default()
        },
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 9000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(1.5, 4.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 600.0,
        ..default()
    });
    commands.insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.2)));
}

/// On a software renderer (lavapipe, SwiftShader) shadows and MSAA cost more than the rest of
/// the frame: switch them off once the adapter is known.
#[allow(clippy::type_complexity)]
fn software_renderer(
    info: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    mut done: Local<bool>,
    mut cams: Query<Entity, Or<(With<MainCamera>, With<EyeCamera>)>>,
    mut lights: Query<&mut DirectionalLight>,
    mut commands: Commands,
) {
    if *done {
        return;
    }
    let Some(info) = info else { return };
    *done = true;
    if format!("{:?}", info.device_type) != "Cpu" {
        return;
    }
    info!("software renderer ({}): shadows and MSAA off", info.name);
    for e in &mut cams {
        commands.entity(e).insert(bevy::render::view::Msaa::Off);
    }
    for mut l in &mut lights {
        l.shadow_maps_enabled = false;
    }
}

/// Keys: actions into [`UiState`], the held driving keys into `Teleop` (unless a text field
/// has the keyboard).
fn keyboard(
    keys: Res<ButtonInput<KeyCode>>,
    mut ui: ResMut<UiState>,
    session: Res<Session>,
    robot: Option<Res<Robot>>,
    teleop: Option<ResMut<Teleop>>,
) {
    let _cpu = span();
    let (actions, held) = controls::read_keys(ui.typing, keys.get_just_pressed().copied(), |k| {
        keys.pressed(k)
    });
    for a in actions {
        ui.apply(a, session.steerable.len());
    }
    if let (Some(robot), Some(mut teleop)) = (robot, teleop) {
        let c = controls::drive_command(held, &robot.config, ui.magnet);
        if teleop.0 != c {
            teleop.0 = c;
        }
    }
}

/// The window's state into the run: restart, round, takeover, pause, step, speed.
#[allow(clippy::too_many_arguments)]
fn apply_ui(
    mut commands: Commands,
    mut ui: ResMut<UiState>,
    mut session: ResMut<Session>,
    mut hold: ResMut<HoldAt>,
    mut time: ResMut<Time<Virtual>>,
    mut panel: ResMut<panels::PanelState>,
    clock: Option<Res<Clock>>,
    script: Res<Script>,
    run: Option<Res<MatchRun>>,
) {
    let _cpu = span();
    if let Some(settings) = panel.apply.take() {
        match session.apply_settings(&settings) {
            Ok(()) => {
                panel.message = "settings applied: the run starts again".into();
                ui.apply(controls::Action::Restart, 0);
            }
            Err(e) => panel.message = e,
        }
    }
    if ui.restart {
        ui.restart = false;
        if let Some(r) = ui.round.take()
            && let Err(e) = session.set_round(r)
        {
            warn!("round {r}: {e}");
        }
        let (run, setup) = session.start();
        commands.insert_resource(run);
        commands.insert_resource(setup);
        ui.magnet = false;
        ui.steps = 0;
        hold.0 = ui.paused.then_some(0);
        return;
    }
    if session.replay.is_none() {
        session.switch.set_autopilot(ui.autopilot);
        if let Some(name) = session.steerable.get(ui.localizer) {
            session.switch.set_localizer(*name);
        }
    }
    let now = clock.as_ref().map_or(0, |c| c.tick);
    let frame_ticks = clock.as_ref().map_or(1, |c| {
        u64::from(c.tick_hz) / u64::from(session.prep.scenario.camera_hz.max(1))
    });
    ui.apply_nudge(now, frame_ticks);
    let paused_at = if ui.paused {
        let at = hold.0.unwrap_or(now).max(now) + std::mem::take(&mut ui.steps);
        Some(at)
    } else {
        None
    };
    let before = run.map_or(0, |r| r.ticks_reported());
    let scripted = script.exit_after_ticks.map(|n| n.saturating_sub(before));
    let at = match (paused_at, scripted) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    if hold.0 != at {
        hold.0 = at;
    }
    let speed = ui.speed();
    if (f64::from(time.relative_speed()) - speed).abs() > 1e-9 {
        time.set_relative_speed_f64(speed);
    }
    // At most 0.1 s of simulated time per frame per unit of speed: a slow frame slows the
    // simulation down instead of piling ticks onto the next frame.
    time.set_max_delta(Duration::from_secs_f64(0.1));
}

/// Rebuilds the 3D field when the run's level changes.
#[allow(clippy::too_many_arguments)]
fn respawn_field(
    mut commands: Commands,
    field: Option<Res<Field>>,
    referee: Option<Res<Referee>>,
    existing: Query<Entity, With<scene::FieldEntity>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut images: ResMut<Assets<Image>>,
    mut shown: Local<Option<Arc<crate::level::LoadedLevel>>>,
    mut orbit: ResMut<OrbitCamera>,
) {
    let _cpu = span();
    let Some(field) = field else { return };
    if shown.as_ref().is_some_and(|l| Arc::ptr_eq(l, &field.level)) {
        return;
    }
    for e in &existing {
        commands.entity(e).despawn();
    }
    let parts: Vec<_> = referee
        .map(|r| r.parts.iter().map(|p| p.kind).collect())
        .unwrap_or_default();
    scene::spawn_field(
        &mut commands,
        &mut meshes,
        &mut materials,
        &mut images,
        &field,
        &parts,
    );
    let (w, h) = field.level.level.floor.size;
    orbit.distance = 1.3 * w.max(h);
    *shown = Some(field.level.clone());
}

/// Moves the robot and the parts to where the physics has them (or had them, at the tick the
/// timeline shows); parts take their type's colour.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn sync_scene(
    physics: Option<Res<Physics>>,
    ui: Res<UiState>,
    history: Res<crate::telemetry::history::History>,
    replayed: Res<timeline::Replayed>,
    referee: Option<Res<Referee>>,
    mats: Option<Res<scene::PartMaterials>>,
    mut robot: Query<&mut Transform, (With<scene::RobotRoot>, Without<scene::PartMesh>)>,
    mut parts: Query<(
        &scene::PartMesh,
        &mut Transform,
        &mut MeshMaterial3d<StandardMaterial>,
    )>,
) {
    let _cpu = span();
    let Some(physics) = physics else { return };
    let then = ui.scrub.and_then(|t| history.at(t));
    if let Ok(mut t) = robot.single_mut() {
        *t = scene::robot_transform(&panels::truth_shown(ui.scrub, &history, &physics));
    }
    let poses: Vec<(glam::DVec3, glam::DMat3)> = match then {
        Some(_) => replayed
            .parts
            .iter()
            .map(|p| (p.centre, p.rotation))
            .collect(),
        None => physics
            .part_poses()
            .iter()
            .map(|p| (p.centre, p.rotation))
            .collect(),
    };
    for (p, mut t, mut m) in &mut parts {
        if let Some((centre, rotation)) = poses.get(p.0) {
            *t = Transform::from_translation(scene::to_bevy(*centre))
                .with_rotation(scene::rot_to_bevy(*rotation));
        }
        if let (Some(r), Some(mats)) = (&referee, &mats)
            && let Some(rec) = r.parts.get(p.0)
        {
            let want = scene::material_of(mats, rec.kind);
            if m.0 != want {
                m.0 = want;
            }
        }
    }
}

/// The mouse orbits (left drag), pans (right or middle drag) and zooms (wheel) over the 3D
/// view.
#[allow(clippy::too_many_arguments)]
fn mouse_orbit(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<bevy::input::mouse::AccumulatedMouseMotion>,
    scroll: Res<bevy::input::mouse::AccumulatedMouseScroll>,
    egui: Option<Res<EguiWantsInput>>,
    ui: Res<UiState>,
    mut orbit: ResMut<OrbitCamera>,
    window: Query<&Window, With<bevy::window::PrimaryWindow>>,
    camera: Query<&Camera, With<MainCamera>>,
    mut dragging: Local<bool>,
) {
    let _cpu = span();
    // Only over the 3D view (the rect the panels leave): the wheel over a panel scrolls it, and
    // a drag that began in the view goes on over a panel.
    let inside = match (window.single(), camera.single()) {
        (Ok(w), Ok(c)) => w.physical_cursor_position().is_some_and(|p| {
            c.viewport.as_ref().is_none_or(|v| {
                let (min, size) = (v.physical_position.as_vec2(), v.physical_size.as_vec2());
                p.cmpge(min).all() && p.cmplt(min + size).all()
            })
        }),
        _ => false,
    };
    let any = [MouseButton::Left, MouseButton::Right, MouseButton::Middle];
    if buttons.any_just_pressed(any) {
        *dragging = inside && !egui.as_ref().is_some_and(|e| e.wants_any_pointer_input());
    } else if !buttons.any_pressed(any) {
        *dragging = false;
    }
    if ui.view != ViewMode::Orbit {
        return;
    }
    let d = motion.delta.as_dvec2();
    if !*dragging {
        // The wheel alone.
    } else if buttons.pressed(MouseButton::Left) {
        orbit.yaw -= d.x * 0.005;
        orbit.pitch = (orbit.pitch + d.y * 0.005).clamp(0.05, 1.55);
    } else if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
        let k = orbit.distance * 0.0015;
        let (s, c) = orbit.yaw.sin_cos();
        let right = glam::DVec2::new(c, s);
        let forward = glam::DVec2::new(-s, c);
        orbit.target += -right * d.x * k + forward * d.y * k;
    }
    if scroll.delta.y != 0.0 && inside {
        orbit.distance =
            (orbit.distance * (1.0 - 0.1 * f64::from(scroll.delta.y))).clamp(0.2, 12.0);
    }
}

/// The main camera for the view mode.
fn place_camera(
    ui: Res<UiState>,
    orbit: Res<OrbitCamera>,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    mut cam: Query<(&mut Transform, &mut Projection, &Camera), With<MainCamera>>,
) {
    let _cpu = span();
    let Ok((mut t, mut proj, camera)) = cam.single_mut() else {
        return;
    };
    let aspect = camera.viewport.as_ref().map_or(16.0 / 9.0, |v| {
        v.physical_size.x as f64 / v.physical_size.y.max(1) as f64
    });
    let robot = physics.map(|p| p.robot_pose()).unwrap_or_default();
    let fov = std::f32::consts::FRAC_PI_4;
    let (eye, target, up) = match ui.view {
        ViewMode::Orbit => {
            let (s, c) = orbit.yaw.sin_cos();
            let (sp, cp) = orbit.pitch.sin_cos();
            let target = orbit.target.extend(0.0);
            let eye = target + orbit.distance * glam::DVec3::new(s * cp, -c * cp, sp);
            (eye, target, glam::DVec3::Z)
        }
        ViewMode::TopDown => {
            let (w, h) = field.map_or((2.0, 2.0), |f| f.level.level.floor.size);
            // The whole floor in the viewport, whichever of its sides binds.
            let half = (fov as f64 / 2.0).tan();
            let d = 1.08 * (h / 2.0 / half).max(w / 2.0 / (half * aspect));
            let eye = glam::DVec3::new(0.0, 0.0, d);
            (eye, glam::DVec3::ZERO, glam::DVec3::Y)
        }
        ViewMode::Follow => {
            let (s, c) = robot.theta.sin_cos();
            let at = glam::DVec3::new(robot.x, robot.y, 0.0);
            let eye = at + glam::DVec3::new(-0.7 * c, -0.7 * s, 0.55);
            (
                eye,
                at + glam::DVec3::new(0.3 * c, 0.3 * s, 0.0),
                glam::DVec3::Z,
            )
        }
        ViewMode::Eye => {
            let Some(field) = field else { return };
            let cam = &field.level.camera;
            *t = eye_transform(cam, &robot);
            if let Projection::Perspective(p) = &mut *proj {
                p.fov = eye_fov(cam);
            }
            return;
        }
    };
    *t = Transform::from_translation(scene::to_bevy(eye))
        .looking_at(scene::to_bevy(target), scene::to_bevy(up));
    if let Projection::Perspective(p) = &mut *proj
        && p.fov != fov
    {
        p.fov = fov;
    }
}

/// The GPU eye follows the robot (where the timeline has it) while the panel shows it; its
/// image takes the run's camera's aspect (the settings may change the camera).
#[allow(clippy::too_many_arguments)]
fn place_eye(
    panel: Res<panels::PanelState>,
    mut image: ResMut<EyeImage>,
    mut images: ResMut<Assets<Image>>,
    ui: Res<UiState>,
    history: Res<crate::telemetry::history::History>,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    mut eye: Query<(&mut Camera, &mut Transform, &mut Projection), With<EyeCamera>>,
) {
    let _cpu = span();
    let Ok((mut camera, mut t, mut proj)) = eye.single_mut() else {
        return;
    };
    let on = panel.gpu_eye && physics.is_some();
    if camera.is_active != on {
        camera.is_active = on;
    }
    let (Some(physics), Some(field), true) = (physics, field, on) else {
        return;
    };
    let robot = panels::truth_shown(ui.scrub, &history, &physics);
    let cam = &field.level.camera;
    *t = eye_transform(cam, &robot);
    let size = eye_size(cam);
    if image.size != size
        && let Some(mut img) = images.get_mut(&image.handle)
    {
        img.resize(bevy::render::render_resource::Extent3d {
            width: size.x,
            height: size.y,
            depth_or_array_layers: 1,
        });
        image.size = size;
    }
    if let Projection::Perspective(p) = &mut *proj {
        let (fov, aspect) = (eye_fov(cam), size.x as f32 / size.y as f32);
        if p.fov != fov || p.aspect_ratio != aspect {
            p.fov = fov;
            p.aspect_ratio = aspect;
        }
    }
}

/// The GPU eye's image: at most 640 px wide, the camera's aspect.
fn eye_size(cam: &crate::camera::CameraConfig) -> UVec2 {
    let k = (640.0 / f64::from(cam.width)).min(1.0);
    UVec2::new(
        ((f64::from(cam.width) * k) as u32).max(1),
        ((f64::from(cam.height) * k) as u32).max(1),
    )
}

/// The camera's frustum, each localizer's estimate on the floor.
#[allow(clippy::too_many_arguments)]
fn draw_gizmos(
    mut gizmos: Gizmos,
    physics: Option<Res<Physics>>,
    field: Option<Res<Field>>,
    estimates: Option<Res<crate::localization::Estimates>>,
    log: Option<Res<crate::telemetry::EstimateLog>>,
    history: Res<crate::telemetry::history::History>,
    panel: Res<panels::PanelState>,
    ui: Res<UiState>,
) {
    let _cpu = span();
    let (Some(physics), Some(field)) = (physics, field) else {
        return;
    };
    let robot = panels::truth_shown(ui.scrub, &history, &physics);
    let shown = panels::estimates_shown(ui.scrub, log.as_deref(), estimates.as_deref());
    if ui.view != ViewMode::Eye {
        let (c, corners) = scene::frustum(&field.level.camera, &robot, 0.45);
        let colour = Color::srgb(1.0, 0.9, 0.2);
        for k in 0..4 {
            gizmos.line(scene::to_bevy(c), scene::to_bevy(corners[k]), colour);
            gizmos.line(
                scene::to_bevy(corners[k]),
                scene::to_bevy(corners[(k + 1) % 4]),
                colour,
            );
        }
    }
    {
        for (i, &(name, estimate)) in shown.iter().enumerate() {
            let Some(p) = estimate else { continue };
            if !panel.shown(name) {
                continue;
            }
            let [r, g, b] = panels::colour_of(i, name);
            let colour = Color::srgb(r, g, b);
            let at = glam::DVec3::new(p.pose.x, p.pose.y, 0.004);
            let tip = at + 0.12 * glam::DVec3::new(p.pose.theta.cos(), p.pose.theta.sin(), 0.0);
            gizmos.arrow(scene::to_bevy(at), scene::to_bevy(tip), colour);
        }
    }
}

/// `--exit-after-ticks`, `--screenshot`, `--report`: once the ticks have run (or the match is
/// over), wait a few frames for the last state to be drawn, take the screenshot, write the
/// report, exit.
fn script(world: &mut World) {
    let _cpu = span();
    let Some(n) = world.resource::<Script>().exit_after_ticks else {
        return;
    };
    let (Some(run), Some(clock)) = (
        world.get_resource::<MatchRun>(),
        world.get_resource::<Clock>(),
    ) else {
        return;
    };
    if run.outcome().is_none() && run.ticks_run(clock) < n {
        return;
    }
    let (screenshot, report) = {
        let mut script = world.resource_mut::<Script>();
        script.settled += 1;
        if script.settled < 3 {
            return;
        }
        match (script.screenshot.clone(), script.shot) {
            (Some(path), ShotState::None) => {
                script.shot = ShotState::Asked;
                (Some(path), None)
            }
            (Some(_), ShotState::Asked) => return,
            _ => (None, script.report.clone()),
        }
    };
    if let Some(path) = screenshot {
        world
            .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
            .observe(
                move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                      mut script: ResMut<Script>| {
                    if let Err(e) = save_png(&shot.image, &path) {
                        script.failure = Some(e);
                    }
                    script.shot = ShotState::Saved;
                },
            );
        return;
    }
    if let Some(path) = report
        && let Err(e) = crate::io::write_atomic(&path, report_json(world).as_bytes())
    {
        world.resource_mut::<Script>().failure =
            Some(format!("{}: cannot write: {e}", path.display()));
    }
    world.write_message(AppExit::Success);
}

/// The match's report as it stands, as `rafsim match` writes it.
fn report_json(world: &mut World) -> String {
    world.resource_scope(|world, run: Mut<MatchRun>| run.report_so_far(world).to_json())
}

/// The panels' export buttons: files under `out/`, named by the tick (native only).
#[cfg(not(target_arch = "wasm32"))]
fn exports(world: &mut World) {
    use panels::{Export, PanelState};
    let Some(what) = world.resource_mut::<PanelState>().export.take() else {
        return;
    };
    let tick = world.get_resource::<Clock>().map_or(0, |c| c.tick);
    let dir = PathBuf::from("out");
    let result: Result<String, String> = (|| {
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        match what {
            Export::Report => {
                let json = report_json(world);
                let path = dir.join(format!("report-{tick}.json"));
                crate::io::write_atomic(&path, json.as_bytes())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                Ok(path.display().to_string())
            }
            Export::Trajectories => {
                let folder = dir.join(format!("tum-{tick}"));
                let mut files: Vec<competition::Trajectory> = Vec::new();
                if let Some(t) = world.get_resource::<crate::telemetry::Telemetry>() {
                    files.push((
                        LocalizerId::Truth,
                        t.records.iter().map(|r| (r.time, r.truth)).collect(),
                    ));
                }
                if let Some(log) = world.get_resource::<crate::telemetry::EstimateLog>() {
                    for (i, &name) in log.names.iter().enumerate() {
                        if name == LocalizerId::Truth {
                            continue;
                        }
                        let poses = log
                            .records
                            .iter()
                            .filter_map(|r| {
                                Some((r.time, r.estimates.get(i).copied().flatten()?.pose))
                            })
                            .collect();
                        files.push((name, poses));
                    }
                }
                competition::write_tum(&folder, &files)?;
                Ok(format!(
                    "{} ({} trajectories)",
                    folder.display(),
                    files.len()
                ))
            }
            Export::Screenshot => {
                let path = dir.join(format!("screenshot-{tick}.png"));
                let target = path.clone();
                world
                    .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
                    .observe(
                        move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                              mut panel: ResMut<PanelState>| {
                            panel.message = match save_png(&shot.image, &target) {
                                Ok(()) => format!("wrote {}", target.display()),
                                Err(e) => e,
                            };
                        },
                    );
                Ok(format!("{} (when the frame is captured)", path.display()))
            }
        }
    })();
    world.resource_mut::<PanelState>().message = match result {
        Ok(what) => format!("wrote {what}"),
        Err(e) => format!("export failed: {e}"),
    };
}

/// Encodes a captured screenshot as PNG (RGB) and writes it atomically.
fn save_png(image: &Image, path: &std::path::Path) -> Result<(), String> {
    let img = image
        .clone()
        .try_into_dynamic()
        .map_err(|e| format!("screenshot: {e}"))?
        .to_rgb8();
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("screenshot: {e}"))?;
    crate::io::write_atomic(path, &bytes)
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// Sets the 3D camera's viewport to the rect the panels leave (logical points).
pub fn set_viewport(camera: &mut Camera, rect: bevy_egui::egui::Rect, scale: f32, window: UVec2) {
    let pos = UVec2::new(
        (rect.min.x * scale).max(0.0) as u32,
        (rect.min.y * scale).max(0.0) as u32,
    );
    let size = UVec2::new(
        (rect.width() * scale).max(1.0) as u32,
        (rect.height() * scale).max(1.0) as u32,
    );
    let size = size.min(window.saturating_sub(pos)).max(UVec2::ONE);
    camera.viewport = Some(Viewport {
        physical_position: pos,
        physical_size: size,
        ..default()
    });
}
