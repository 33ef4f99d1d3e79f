//! The egui panels: the match's HUD and the localizers (left), the camera frame the detector
//! reads with its detections and a top-down map of the truth and every estimate (right), error
//! plots over time (bottom), the help overlay. The 3D view gets the rect they leave.
//!
//! Everything drawn is read from the run's resources after the frame's ticks; nothing here
//! writes to the run except through [`UiState`] (the same path as the keys).

use std::collections::BTreeSet;
use std::sync::Arc;

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::egui::{self, Color32, Pos2, Stroke};
use bevy_egui::{EguiContext, EguiContexts};
use glam::{DVec2, DVec3};

use super::controls::{self, Action, UiState, ViewMode};
use super::timeline::{Replayed, WhatIf};
use super::{MainCamera, Session, set_viewport};
use crate::competition::MatchRun;
use crate::competition::referee::Referee;
use crate::field::Field;
use crate::level::{PartKind, SlotKind};
use crate::localization::{Estimates, LocalizerId, pose_error};
use crate::math::{Pose2, matrix_from_rodrigues};
use crate::physics::Physics;
use crate::sim::{CameraFrame, Clock, Driver, Robot, RunStatus};
use crate::telemetry::history::History;
use crate::telemetry::{EstimateLog, EstimateRecord, Telemetry, TickRecord};
use crate::vision::perception::{FrameObservations, Perception};

/// Colours of the localizers, in the roster's order (the truth is always white).
const PALETTE: &[[f32; 3]] = &[
    [0.95, 0.45, 0.1],
    [0.2, 0.75, 0.95],
    [0.85, 0.3, 0.85],
    [0.55, 0.85, 0.25],
    [0.95, 0.8, 0.2],
];

/// A localizer's colour: white for the truth, else by its place in the roster.
pub fn colour_of(index: usize, id: LocalizerId) -> [f32; 3] {
    if id == LocalizerId::Truth {
        [1.0, 1.0, 1.0]
    } else {
        PALETTE[index % PALETTE.len()]
    }
}

fn egui_colour([r, g, b]: [f32; 3]) -> Color32 {
    Color32::from_rgb((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

fn part_egui(kind: PartKind) -> Color32 {
    egui_colour(super::scene::part_colour(kind))
}

/// The panels' own state.
#[derive(Resource, Default)]
pub struct PanelState {
    /// Localizers switched off in the map, the plots and the 3D view.
    pub hidden: BTreeSet<LocalizerId>,
    /// The frame (and its observations) in the camera panel: the latest, the frozen one or the
    /// timeline's (chosen by `gui::upload_frame`).
    pub frame: Option<Arc<CameraFrame>>,
    pub observations: Option<Arc<FrameObservations>>,
    /// The classroom view: only these two localizers (and the truth) in the map, the plots
    /// and the 3D view, and their conclusions side by side for a frozen frame.
    pub compare: Option<(LocalizerId, LocalizerId)>,
    /// Draw each marker's axes from its rvec/tvec.
    pub no_axes: bool,
    /// Show the robot's eye drawn by the GPU under the CPU frame.
    pub gpu_eye: bool,
    /// Draw the detector's rejected candidates (quads that decoded to no marker).
    pub rejected: bool,
    /// The rejected candidates of the frame of this tick.
    rejected_of: Option<(u64, Vec<[DVec2; 4]>)>,
    /// An export asked for by a button, done by `gui::exports`.
    pub export: Option<Export>,
    /// What the last export wrote (or why it failed).
    pub message: String,
    /// The settings being edited (from the session's when first shown).
    pub draft: Option<RunSettings>,
    /// Settings to play with, asked for by the Apply button (done by `gui::apply_ui`).
    pub apply: Option<RunSettings>,
}

/// The settings of a run the window can change (each restarts the run).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// A camera preset (empty: the scenario's camera).
    pub camera: String,
    /// Gaussian pixel noise (grey levels).
    pub noise_sigma: f32,
    pub odometry: crate::robot::OdometryNoise,
    pub detector: crate::vision::Backend,
}

/// One-click exports of the run so far, into `out/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Export {
    /// The match's JSON report as it stands (`rafsim match`'s format).
    Report,
    /// One TUM trajectory per localizer and the truth's.
    Trajectories,
    Screenshot,
}

impl PanelState {
    /// Whether a localizer is drawn.
    pub fn shown(&self, id: LocalizerId) -> bool {
        match self.compare {
            Some((a, b)) => id == a || id == b || id == LocalizerId::Truth,
            None => !self.hidden.contains(&id),
        }
    }
}

/// What the panels read of the run.
#[derive(SystemParam)]
pub struct RunView<'w> {
    clock: Option<Res<'w, Clock>>,
    physics: Option<Res<'w, Physics>>,
    referee: Option<Res<'w, Referee>>,
    estimates: Option<Res<'w, Estimates>>,
    perception: Option<Res<'w, Perception>>,
    telemetry: Option<Res<'w, Telemetry>>,
    log: Option<Res<'w, EstimateLog>>,
    driver: Option<Res<'w, Driver>>,
    robot: Option<Res<'w, Robot>>,
    field: Option<Res<'w, Field>>,
    run: Option<Res<'w, MatchRun>>,
    status: Option<Res<'w, RunStatus>>,
    history: Option<Res<'w, History>>,
    replayed: Option<Res<'w, Replayed>>,
    setup: Option<Res<'w, crate::RunSetup>>,
}

/// The record of tick `tick` in records sorted by tick.
fn record_at<T>(records: &[T], tick: u64, key: impl Fn(&T) -> u64) -> Option<&T> {
    records
        .binary_search_by_key(&tick, key)
        .ok()
        .map(|i| &records[i])
}

/// The estimates after tick `tick`.
pub fn estimates_at(log: &EstimateLog, tick: u64) -> Option<&EstimateRecord> {
    record_at(&log.records, tick, |r| r.tick)
}

fn telemetry_at(t: &Telemetry, tick: u64) -> Option<&TickRecord> {
    record_at(&t.records, tick, |r| r.tick)
}

impl RunView<'_> {
    /// The tick shown: the timeline's, or now.
    fn shown_tick(&self, ui: &UiState) -> Option<u64> {
        ui.scrub.or(self.clock.as_ref().map(|c| c.tick))
    }
}

/// Draws every panel and gives the 3D view the rect they leave.
#[allow(clippy::too_many_arguments)]
pub fn ui_system(
    mut contexts: EguiContexts,
    mut ui_state: ResMut<UiState>,
    mut panel: ResMut<PanelState>,
    mut what_if: ResMut<WhatIf>,
    mut jobs: ResMut<super::jobs::Jobs>,
    session: Res<Session>,
    view: RunView,
    mut camera: Query<&mut Camera, (With<MainCamera>, Without<EguiContext>)>,
    window: Query<&Window, With<PrimaryWindow>>,
    images: (Option<Res<super::EyeImage>>, Option<Res<super::FrameImage>>),
) -> Result {
    let _cpu = super::span();
    let eye = images
        .0
        .and_then(|e| Some((contexts.image_id(&e.handle)?, e.size)));
    let frame_texture = images.1.and_then(|f| contexts.image_id(&f.handle));
    ui_state.typing = contexts.ctx_mut()?.text_edit_focused();
    let ctx = contexts.ctx_mut()?.clone();
    let mut root = egui::Ui::new(
        ctx.clone(),
        "rafsim-root".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let localizers = session.steerable.len();
    let mut actions = Vec::new();
    egui::Panel::left("hud")
        .resizable(true)
        .default_size(290.0)
        .max_size(420.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                hud(ui, &view, &ui_state, &session, &mut actions);
                ui.separator();
                localizer_table(ui, &view, &ui_state, &mut panel);
                ui.separator();
                classroom(ui, &view, &mut panel, &mut what_if);
                jobs_panel(ui, &mut jobs);
                ui.separator();
                settings(ui, &view, &mut ui_state, &session, &mut panel, &mut actions);
                ui.separator();
                ui.horizontal(|ui| {
                    if ui.button("Export report").clicked() {
                        panel.export = Some(Export::Report);
                    }
                    if ui.button("TUM").clicked() {
                        panel.export = Some(Export::Trajectories);
                    }
                    if ui.button("Screenshot").clicked() {
                        panel.export = Some(Export::Screenshot);
                    }
                });
                if !panel.message.is_empty() {
                    ui.label(&panel.message);
                }
            });
        });
    egui::Panel::right("sensors")
        .resizable(true)
        .default_size(400.0)
        .max_size(700.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                camera_panel(ui, &view, &ui_state, &mut panel, frame_texture, eye);
                ui.separator();
                map_panel(ui, &view, &ui_state, &panel, &what_if);
            });
        });
    egui::Panel::bottom("plots")
        .resizable(true)
        .default_size(170.0)
        .show(&mut root, |ui| {
            timeline(ui, &view, &mut ui_state);
            error_plot(ui, &view, &ui_state, &panel, &what_if);
        });
    let rect = root.available_rect_before_wrap();
    if ui_state.help {
        egui::Window::new("Keys")
            .collapsible(false)
            .show(&ctx, |ui| {
                ui.label(
                    "W/S or the up/down arrows: forward/back; A/D or left/right: turn; Shift: slow",
                );
                for (_, _, text) in controls::KEYS {
                    if !text.is_empty() {
                        ui.label(*text);
                    }
                }
                ui.label("Mouse (orbit view): left drag orbits, right drag pans, wheel zooms");
            });
    }
    for a in actions {
        ui_state.apply(a, localizers);
    }
    if let (Ok(mut cam), Ok(win)) = (camera.single_mut(), window.single()) {
        set_viewport(
            &mut cam,
            rect,
            win.scale_factor(),
            UVec2::new(win.physical_width(), win.physical_height()),
        );
    }
    Ok(())
}

fn hud(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    session: &Session,
    actions: &mut Vec<Action>,
) {
    let s = &session.prep.scenario;
    ui.heading(format!("{} — round {}", s.name, s.round));
    let (Some(clock), Some(referee)) = (&v.clock, &v.referee) else {
        ui.label("starting...");
        return;
    };
    let attempt = v.run.as_ref().map_or(0, |r| r.attempt());
    ui.label(format!(
        "attempt {} of {}{}",
        attempt + 1,
        s.attempts,
        if session.replay.is_some() {
            " (replay)"
        } else {
            ""
        }
    ));
    let run_clock = match referee.clock_start {
        Some(_) => format!("{:.1} s", referee.run_time(clock.tick)),
        None => "not started (first move or factory answer starts it)".into(),
    };
    let used: f64 = v
        .run
        .as_ref()
        .map_or(0.0, |r| r.attempts().iter().map(|a| a.run_time).sum());
    egui::Grid::new("clocks").num_columns(2).show(ui, |ui| {
        ui.label("run clock");
        ui.label(run_clock);
        ui.end_row();
        ui.label("slot left");
        ui.label(format!(
            "{:.1} s",
            (s.rules.time_limit - used - referee.run_time(clock.tick)).max(0.0)
        ));
        ui.end_row();
        ui.label("simulated");
        ui.label(format!(
            "{:.2} s (tick {}), {}× {}",
            clock.time(),
            clock.tick,
            state.speed(),
            if state.paused { "paused" } else { "" }
        ));
        ui.end_row();
        ui.label("score");
        ui.label(
            egui::RichText::new(format!("{} / {}", referee.score, referee.max_score))
                .strong()
                .size(18.0),
        );
        ui.end_row();
    });
    if let Some(o) = v.run.as_ref().and_then(|r| r.outcome()) {
        ui.colored_label(
            Color32::LIGHT_GREEN,
            format!(
                "match over: {} / {} in {:.2} s (attempt {} counts)",
                o.report.score,
                o.report.max_score,
                o.report.total_time,
                o.report.best_attempt + 1
            ),
        );
    } else if let Some(end) = v.status.as_ref().and_then(|s| s.ended) {
        ui.label(format!("attempt ended: {end:?}"));
    }
    ui.horizontal(|ui| {
        if ui.button("Restart (R)").clicked() {
            actions.push(Action::Restart);
        }
        for r in 1..=3u8 {
            if ui
                .selectable_label(s.round == r, format!("Round {r}"))
                .clicked()
            {
                actions.push(Action::Round(r));
            }
        }
    });
    ui.horizontal(|ui| {
        let label = if state.paused { "Run (P)" } else { "Pause (P)" };
        if ui.button(label).clicked() {
            actions.push(Action::TogglePause);
        }
        if ui.button("Step (N)").clicked() {
            actions.push(Action::Step);
        }
        if ui.button("-").clicked() {
            actions.push(Action::Slower);
        }
        if ui.button("+").clicked() {
            actions.push(Action::Faster);
        }
    });
    ui.separator();
    let driving = v
        .driver
        .as_ref()
        .map_or_else(String::new, |d| d.controller.status());
    ui.horizontal(|ui| {
        let mut on = state.autopilot;
        if session.replay.is_none() && ui.checkbox(&mut on, "autopilot (G)").changed() {
            actions.push(Action::ToggleAutopilot);
        }
        ui.label(format!("steers on {}", session.switch.localizer()));
    });
    ui.label(format!("driver: {driving}"));
    if let Some(robot) = &v.robot {
        ui.label(format!(
            "magnet {} (Space){}",
            if robot.command.magnet { "on" } else { "off" },
            if robot.holding {
                ", holding a part"
            } else {
                ""
            }
        ));
    }
    ui.separator();
    ui.label("factory server");
    egui::Grid::new("factory").num_columns(2).show(ui, |ui| {
        for (name, kinds) in [
            ("IWP", &[SlotKind::Incoming][..]),
            ("OWP", &[SlotKind::Outgoing][..]),
            (
                "MAP",
                &[SlotKind::MachineAInput, SlotKind::MachineAOutput][..],
            ),
            (
                "MBP",
                &[SlotKind::MachineBInput, SlotKind::MachineBOutput][..],
            ),
        ] {
            ui.monospace(name);
            ui.monospace(referee.letters(kinds));
            ui.end_row();
        }
    });
    ui.label("parts");
    if let Some(physics) = &v.physics {
        let poses = physics.part_poses();
        for (i, (p, pose)) in referee.parts.iter().zip(&poses).enumerate() {
            let place = if physics.held() == Some(i) {
                "on the magnet".to_string()
            } else {
                referee
                    .slot_at(pose.centre.x, pose.centre.y)
                    .map_or("on the floor".into(), |s| s.name.clone())
            };
            ui.horizontal(|ui| {
                ui.colored_label(part_egui(p.kind), "■");
                ui.label(format!("{i}: {:?} — {place}, scored {}", p.kind, p.scored));
            });
        }
    }
    if !referee.events.is_empty() {
        ui.label("scoring");
        for e in referee.events.iter().rev().take(8) {
            ui.label(format!(
                "{:>6.1} s  +{}  {:?} -> {}: {}",
                e.time, e.points, e.kind, e.slot, e.what
            ));
        }
    }
}

/// The truth and each localizer's estimate (by name) at one tick.
type Moment = (
    Pose2,
    Vec<(LocalizerId, Option<crate::localization::PoseEstimate>)>,
);

/// The robot's true pose at the tick shown: the timeline's (from the history), or now.
pub fn truth_shown(scrub: Option<u64>, history: &History, physics: &Physics) -> Pose2 {
    scrub
        .and_then(|t| history.at(t))
        .map_or_else(|| physics.robot_pose(), |r| r.truth)
}

/// Each localizer's estimate, by name, at the tick shown: the timeline's (from the log), or
/// the latest.
pub fn estimates_shown(
    scrub: Option<u64>,
    log: Option<&EstimateLog>,
    live: Option<&Estimates>,
) -> Vec<(LocalizerId, Option<crate::localization::PoseEstimate>)> {
    match (scrub, log, live) {
        (Some(t), Some(log), _) => estimates_at(log, t)
            .map(|r| {
                log.names
                    .iter()
                    .copied()
                    .zip(r.estimates.iter().copied())
                    .collect()
            })
            .unwrap_or_default(),
        (None, _, Some(est)) => est.0.iter().map(|e| (e.id, e.estimate)).collect(),
        _ => Vec::new(),
    }
}

/// Each localizer's estimate and the truth at the tick shown (the timeline's, or now).
fn moment(v: &RunView, ui: &UiState) -> Option<Moment> {
    let truth = truth_shown(ui.scrub, v.history.as_deref()?, v.physics.as_deref()?);
    Some((
        truth,
        estimates_shown(ui.scrub, v.log.as_deref(), v.estimates.as_deref()),
    ))
}

fn localizer_table(ui: &mut egui::Ui, v: &RunView, state: &UiState, panel: &mut PanelState) {
    match state.scrub {
        Some(t) => ui.label(format!("localizers at tick {t} (error against the truth)")),
        None => ui.label("localizers (error against the truth)"),
    };
    let Some((truth, est)) = moment(v, state) else {
        return;
    };
    egui::Grid::new("localizers")
        .num_columns(4)
        .striped(true)
        .show(ui, |ui| {
            ui.label("");
            ui.label("error (mm, °)");
            ui.label("σ mm");
            ui.label("fix");
            ui.end_row();
            for (i, &(name, estimate)) in est.iter().enumerate() {
                let mut on = panel.shown(name);
                ui.horizontal(|ui| {
                    if ui
                        .add_enabled(panel.compare.is_none(), egui::Checkbox::new(&mut on, ""))
                        .changed()
                    {
                        if on {
                            panel.hidden.remove(&name);
                        } else {
                            panel.hidden.insert(name);
                        }
                    }
                    let label = ui.colored_label(egui_colour(colour_of(i, name)), name.name());
                    if let Some(p) = estimate {
                        label.on_hover_text(format!(
                            "x {:+.3} m, y {:+.3} m, θ {:+.1}°",
                            p.pose.x,
                            p.pose.y,
                            p.pose.theta.to_degrees()
                        ));
                    }
                });
                match estimate {
                    Some(p) => {
                        let e = pose_error(&p.pose, &truth);
                        ui.monospace(format!(
                            "{:5.1} {:+5.1}",
                            1000.0 * e.position,
                            e.heading_deg
                        ));
                        let sxy = (p.covariance[0][0] + p.covariance[1][1]).max(0.0).sqrt();
                        ui.monospace(format!("{:5.1}", 1000.0 * sxy));
                        ui.label(if p.fix { "yes" } else { "" });
                    }
                    None => {
                        ui.label("lost");
                        ui.label("");
                        ui.label("");
                    }
                }
                ui.end_row();
            }
        });
}

fn settings(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &mut UiState,
    session: &Session,
    panel: &mut PanelState,
    actions: &mut Vec<Action>,
) {
    egui::CollapsingHeader::new("view and settings")
        .default_open(false)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                for m in ViewMode::ALL {
                    if ui.selectable_label(state.view == m, m.name()).clicked() {
                        state.view = m;
                    }
                }
            });
            ui.horizontal(|ui| {
                ui.label("steer on");
                for (i, name) in session.steerable.iter().enumerate() {
                    if ui
                        .selectable_label(state.localizer == i, name.name())
                        .clicked()
                    {
                        state.localizer = i;
                    }
                }
            });
            if ui.button("Keys (H)").clicked() {
                actions.push(Action::Help);
            }
            let level = &session.prep.level;
            let cam = &level.camera;
            ui.label(format!(
                "camera {}: {} × {} px, fx {:.0}, {} Hz; pixel noise σ {}",
                cam.name,
                cam.width,
                cam.height,
                cam.fx,
                session.prep.scenario.camera_hz,
                session.prep.scenario.camera_noise.noise_sigma
            ));
            if let Some(p) = &v.perception {
                ui.label(format!("detector failures: {}", p.failures));
            }
            if session.replay.is_some() {
                ui.label("a replay plays with the settings it was recorded with");
                return;
            }
            run_settings(ui, session, panel);
        });
}

/// The run's settings, edited and applied (a restart).
fn run_settings(ui: &mut egui::Ui, session: &Session, panel: &mut PanelState) {
    let current = session.settings();
    let d = panel.draft.get_or_insert_with(|| current.clone());
    ui.label("the run's settings (Apply restarts it; the ML models stay as trained)");
    egui::ComboBox::from_label("camera")
        .selected_text(if d.camera.is_empty() {
            "the scenario's".to_string()
        } else {
            d.camera.clone()
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut d.camera, String::new(), "the scenario's");
            for p in crate::camera::CameraConfig::PRESETS {
                ui.selectable_value(&mut d.camera, (*p).to_string(), *p);
            }
        });
    ui.add(egui::Slider::new(&mut d.noise_sigma, 0.0..=30.0).text("pixel noise σ (grey levels)"));
    let mut slip = 100.0 * d.odometry.slip_sigma;
    ui.add(egui::Slider::new(&mut slip, 0.0..=10.0).text("wheel slip σ, % per tick"));
    d.odometry.slip_sigma = slip / 100.0;
    ui.add(egui::Slider::new(&mut d.odometry.left_scale, 0.9..=1.1).text("left wheel scale"));
    ui.add(egui::Slider::new(&mut d.odometry.right_scale, 0.9..=1.1).text("right wheel scale"));
    ui.add(
        egui::Slider::new(&mut d.odometry.wheel_diameter_ratio, 0.98..=1.02)
            .text("wheel diameters right/left (UMBmark E_d)"),
    );
    ui.add(
        egui::Slider::new(&mut d.odometry.track_scale, 0.9..=1.1)
            .text("true track / nominal (UMBmark E_b)"),
    );
    let mut turn_slip = 100.0 * d.odometry.turn_slip_sigma;
    ui.add(egui::Slider::new(&mut turn_slip, 0.0..=10.0).text("turn slip σ, % per tick"));
    d.odometry.turn_slip_sigma = turn_slip / 100.0;
    egui::ComboBox::from_label("detector")
        .selected_text(format!("{:?}", d.detector))
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut d.detector, crate::vision::Backend::Rust, "Rust");
            if cfg!(feature = "opencv") {
                ui.selectable_value(&mut d.detector, crate::vision::Backend::Opencv, "Opencv");
            }
        });
    let changed = *d != current;
    let draft = d.clone();
    let (mut apply, mut undo) = (false, false);
    ui.horizontal(|ui| {
        apply = ui
            .add_enabled(changed, egui::Button::new("Apply (restarts)"))
            .clicked();
        undo = ui.add_enabled(changed, egui::Button::new("Undo")).clicked();
    });
    if apply {
        panel.apply = Some(draft);
    }
    if undo {
        panel.draft = Some(current);
    }
}

fn camera_panel(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    panel: &mut PanelState,
    texture: Option<egui::TextureId>,
    eye: Option<(egui::TextureId, UVec2)>,
) {
    let Some(frame) = panel.frame.clone() else {
        ui.label("camera: no frame yet");
        return;
    };
    ui.label(format!(
        "camera at {:.2} s{}",
        frame.time,
        if state.scrub.is_some() {
            " — timeline (rendered again)"
        } else if state.frozen {
            " — frozen (F)"
        } else {
            ""
        }
    ));
    ui.horizontal(|ui| {
        let mut axes = !panel.no_axes;
        if ui.checkbox(&mut axes, "axes").changed() {
            panel.no_axes = !axes;
        }
        ui.checkbox(&mut panel.rejected, "rejected")
            .on_hover_text("the candidates the detector could not read as a marker (red)");
        if eye.is_some() {
            ui.checkbox(&mut panel.gpu_eye, "GPU view").on_hover_text(
                "the robot's eye drawn by the GPU, under the frame the detector reads",
            );
        }
    });
    let Some(tex) = texture else { return };
    let (w, h) = (frame.frame.width as f32, frame.frame.height as f32);
    let width = ui.available_width().min(640.0);
    let size = egui::vec2(width, width * h / w);
    let resp = ui.add(egui::Image::new((tex, size)));
    let rect = resp.rect;
    let k = rect.width() / w;
    let to_screen =
        |px: [f64; 2]| Pos2::new(rect.min.x + px[0] as f32 * k, rect.min.y + px[1] as f32 * k);
    let painter = ui.painter_at(rect);
    let cam = v.field.as_ref().map(|f| f.level.camera.clone());
    let sizes = v
        .field
        .as_ref()
        .map(|f| crate::field::marker_sizes(&f.level.level));
    let obs = panel
        .observations
        .as_ref()
        .filter(|o| o.tick == frame.tick)
        .cloned();
    if panel.rejected {
        if panel.rejected_of.as_ref().map(|r| r.0) != Some(frame.tick) {
            let quads = v
                .perception
                .as_ref()
                .and_then(|p| p.vision())
                .map(|vision| vision.rejected(&crate::vision::frame_image(&frame.frame)))
                .unwrap_or_default();
            panel.rejected_of = Some((frame.tick, quads));
        }
        if let Some((_, quads)) = &panel.rejected_of {
            for q in quads {
                let pts: Vec<Pos2> = q.iter().map(|c| to_screen([c.x, c.y])).collect();
                painter.add(egui::Shape::closed_line(
                    pts,
                    Stroke::new(1.5, Color32::from_rgb(255, 60, 40)),
                ));
            }
        }
    }
    if let Some(o) = &obs {
        for m in &o.observations {
            let pts: Vec<Pos2> = m.corners.iter().map(|c| to_screen(*c)).collect();
            let colour = if m.ambiguous {
                Color32::YELLOW
            } else {
                Color32::from_rgb(40, 230, 60)
            };
            for i in 0..4 {
                painter.line_segment([pts[i], pts[(i + 1) % 4]], Stroke::new(2.0, colour));
            }
            painter.circle_filled(pts[0], 3.0, Color32::RED);
            let c = pts.iter().fold(egui::Vec2::ZERO, |a, p| a + p.to_vec2()) / 4.0;
            painter.text(
                c.to_pos2(),
                egui::Align2::CENTER_CENTER,
                m.id.to_string(),
                egui::FontId::proportional(14.0),
                Color32::from_rgb(255, 80, 200),
            );
            if let (Some(cam), Some(sizes), false) = (&cam, &sizes, panel.no_axes) {
                let r = matrix_from_rodrigues(DVec3::from(m.rvec));
                let t = DVec3::from(m.tvec);
                let Some(side) = sizes.get(m.id) else {
                    continue;
                };
                let half = side / 2.0;
                let o = cam.project(t);
                for (axis, col) in [
                    (DVec3::X, Color32::RED),
                    (DVec3::Y, Color32::GREEN),
                    (DVec3::Z, Color32::from_rgb(60, 120, 255)),
                ] {
                    if let (Some(a), Some(b)) = (o, cam.project(t + r * (axis * half))) {
                        painter.line_segment(
                            [to_screen([a.x, a.y]), to_screen([b.x, b.y])],
                            Stroke::new(2.0, col),
                        );
                    }
                }
            }
        }
    }
    if let (Some((id, size)), true) = (eye, panel.gpu_eye) {
        let h = width * size.y as f32 / size.x.max(1) as f32;
        ui.add(egui::Image::new((id, egui::vec2(width, h))));
        ui.label("GPU: the same pose, no lens distortion, centred principal point");
    }
    match &obs {
        Some(o) if state.frozen || state.scrub.is_some() => {
            conclusions(ui, v, panel, o, &frame);
        }
        Some(o) => {
            ui.label(format!("{} markers detected", o.observations.len()));
        }
        None => {
            ui.label("no detector in this run");
        }
    }
}

/// A frozen (or looked-back) frame inspected: each marker, what each localizer concludes from
/// it alone (its error against the frame's true pose), and what each concluded in that tick.
fn conclusions(
    ui: &mut egui::Ui,
    v: &RunView,
    panel: &PanelState,
    o: &FrameObservations,
    frame: &CameraFrame,
) {
    let (Some(setup), Some(field)) = (&v.setup, &v.field) else {
        return;
    };
    let markers: Vec<crate::ml::features::MarkerPose> =
        o.observations.iter().map(Into::into).collect();
    let truth = frame.robot_pose;
    let explained: Vec<(&str, Vec<Option<Pose2>>)> = setup
        .localizers
        .iter()
        .filter(|l| panel.shown(l.id()))
        .filter_map(|l| Some((l.name(), l.per_marker(&field.level, &markers)?)))
        .collect();
    ui.label(format!(
        "{} markers; error (mm) of the pose each marker alone gives:",
        markers.len()
    ));
    egui::Grid::new("conclusions")
        .striped(true)
        .num_columns(3 + explained.len())
        .show(ui, |ui| {
            ui.label("id");
            ui.label("m");
            ui.label("reproj px");
            for (name, _) in &explained {
                ui.label(*name);
            }
            ui.end_row();
            for (k, m) in o.observations.iter().enumerate() {
                ui.monospace(format!("{:>3}{}", m.id, if m.ambiguous { "?" } else { "" }));
                ui.monospace(format!("{:.2}", DVec3::from(m.tvec).length()));
                ui.monospace(format!("{:.2}", m.reprojection_error));
                for (_, poses) in &explained {
                    match poses.get(k).copied().flatten() {
                        Some(p) => ui
                            .monospace(format!("{:6.0}", 1000.0 * pose_error(&p, &truth).position)),
                        None => ui.monospace("     -"),
                    };
                }
                ui.end_row();
            }
        });
    let Some(rec) = v
        .log
        .as_ref()
        .and_then(|l| Some((l, estimates_at(l, frame.tick)?)))
    else {
        return;
    };
    ui.label("what each concluded in that tick:");
    for (i, &name) in rec.0.names.iter().enumerate() {
        if name == LocalizerId::Truth || !panel.shown(name) {
            continue;
        }
        let text = match rec.1.estimates.get(i).copied().flatten() {
            Some(e) => format!(
                "{name}: {:+.3}, {:+.3} m, {:+.1}°; error {:.0} mm{}",
                e.pose.x,
                e.pose.y,
                e.pose.theta.to_degrees(),
                1000.0 * pose_error(&e.pose, &truth).position,
                if e.fix {
                    ", fixed by markers"
                } else {
                    ", no fix"
                }
            ),
            None => format!("{name}: no estimate"),
        };
        ui.colored_label(egui_colour(colour_of(i, name)), text);
    }
}

/// The classroom view (two localizers side by side) and "what if".
fn classroom(ui: &mut egui::Ui, v: &RunView, panel: &mut PanelState, w: &mut WhatIf) {
    let names: Vec<LocalizerId> = v
        .log
        .as_ref()
        .map(|l| {
            l.names
                .iter()
                .filter(|n| **n != LocalizerId::Truth)
                .copied()
                .collect()
        })
        .unwrap_or_default();
    egui::CollapsingHeader::new("compare two localizers")
        .default_open(false)
        .show(ui, |ui| {
            let mut on = panel.compare.is_some();
            if ui
                .checkbox(&mut on, "only these two (and the truth)")
                .changed()
            {
                panel.compare = match (on, names.first(), names.get(1)) {
                    (true, Some(&a), Some(&b)) => Some((a, b)),
                    (true, Some(&a), None) => Some((a, a)),
                    _ => None,
                };
            }
            if let Some((a, b)) = &mut panel.compare {
                for (label, pick) in [("A", a), ("B", b)] {
                    egui::ComboBox::from_label(label)
                        .selected_text(pick.name())
                        .show_ui(ui, |ui| {
                            for &n in &names {
                                ui.selectable_value(pick, n, n.name());
                            }
                        });
                }
                ui.label("F freezes a frame (or , looks back): the camera panel lists what each concluded");
            }
        });
    egui::CollapsingHeader::new("what if: the localizers again with other settings")
        .default_open(false)
        .show(ui, |ui| {
            let t = &mut w.tuning;
            let mut pos = 1000.0 * t.pos_sigma_per_sqrt_m;
            let mut head_m = t.heading_sigma_per_sqrt_m.to_degrees();
            let mut head_rad = t.heading_sigma_per_sqrt_rad.to_degrees();
            ui.add(egui::Slider::new(&mut pos, 0.0..=300.0).text("EKF position σ, mm per √m"));
            ui.add(egui::Slider::new(&mut head_m, 0.0..=60.0).text("heading σ, ° per √m"));
            ui.add(egui::Slider::new(&mut head_rad, 0.0..=30.0).text("heading σ, ° per √rad"));
            ui.add(egui::Slider::new(&mut t.gate, 0.0..=100.0).text("gate (χ², 3 dof)"));
            t.pos_sigma_per_sqrt_m = pos / 1000.0;
            t.heading_sigma_per_sqrt_m = head_m.to_radians();
            t.heading_sigma_per_sqrt_rad = head_rad.to_radians();
            if !cfg!(target_arch = "wasm32") {
                ui.checkbox(
                    &mut w.frames_again,
                    "render and detect every frame again (the camera, the detector):",
                );
                ui.add_enabled_ui(w.frames_again, |ui| {
                    ui.add(
                        egui::Slider::new(&mut w.noise_sigma, 0.0..=40.0)
                            .text("pixel noise σ, grey levels"),
                    );
                    ui.checkbox(&mut w.refine_corners, "sub-pixel corner refinement");
                });
                ui.horizontal(|ui| {
                    ui.label("model file");
                    ui.add(
                        egui::TextEdit::singleline(&mut w.model_path)
                            .hint_text("the run's own")
                            .desired_width(150.0),
                    );
                });
            }
            ui.horizontal(|ui| {
                if ui.button("Run what if").clicked() {
                    w.asked = true;
                }
                if ui.button("Defaults").clicked() {
                    w.tuning = crate::localization::EkfTuning::default();
                }
                if ui.button("Clear").clicked() {
                    w.clear();
                }
            });
            if let Some(p) = w.frames_progress() {
                ui.add(egui::ProgressBar::new(p).text(format!("frames {:.0} %", 100.0 * p)));
            }
            if !w.status.is_empty() {
                ui.label(&w.status);
            }
            if !w.errors.is_empty() {
                egui::Grid::new("what-if").striped(true).show(ui, |ui| {
                    ui.label("mean error mm");
                    ui.label("run");
                    ui.label("what if");
                    ui.end_row();
                    let mm =
                        |e: Option<f64>| e.map_or("-".into(), |e| format!("{:.1}", 1000.0 * e));
                    for (n, run, new) in &w.errors {
                        if *n == LocalizerId::Truth {
                            continue;
                        }
                        ui.label(n.name());
                        ui.monospace(mm(*run));
                        ui.monospace(mm(*new));
                        ui.end_row();
                    }
                });
                ui.label("dashed: the what-if estimates, on the map and in the plot");
            }
        });
}

/// The jobs panel: train an ML approach 2 model in the background, swap it in.
fn jobs_panel(ui: &mut egui::Ui, jobs: &mut super::jobs::Jobs) {
    egui::CollapsingHeader::new("jobs: train an ML model")
        .default_open(false)
        .show(ui, |ui| {
            let idle = jobs.progress().is_none();
            ui.add_enabled_ui(idle, |ui| {
                let mut cm = 100.0 * jobs.how.grid;
                ui.add(egui::Slider::new(&mut cm, 3.0..=30.0).text("dataset A grid, cm"));
                jobs.how.grid = cm / 100.0;
                ui.add(egui::Slider::new(&mut jobs.how.headings, 1..=64).text("headings"));
                egui::ComboBox::from_label("regressor")
                    .selected_text(format!("{:?}", jobs.how.kind))
                    .show_ui(ui, |ui| {
                        for k in super::jobs::Jobs::KINDS {
                            ui.selectable_value(&mut jobs.how.kind, k, format!("{k:?}"));
                        }
                    });
                ui.checkbox(
                    &mut jobs.swap,
                    "swap it into the run's ML localizers when done",
                );
                if ui.button("Start").clicked() {
                    jobs.asked = true;
                }
            });
            match jobs.progress() {
                Some(p) if p < 1.0 => {
                    ui.add(egui::ProgressBar::new(p).text(format!("dataset {:.0} %", 100.0 * p)));
                }
                Some(_) => {
                    ui.add(egui::ProgressBar::new(1.0).text("training..."));
                }
                None => {}
            }
            if !jobs.status.is_empty() {
                ui.label(&jobs.status);
            }
        });
}

/// The timeline: a slider over the run's ticks; moving it pauses the run and shows that tick.
fn timeline(ui: &mut egui::Ui, v: &RunView, state: &mut UiState) {
    let Some(last) = v.history.as_ref().and_then(|h| h.last_tick()) else {
        return;
    };
    let first = v
        .history
        .as_ref()
        .and_then(|h| h.ticks.first().map(|t| t.tick))
        .unwrap_or(1);
    ui.horizontal(|ui| {
        let mut at = state.scrub.unwrap_or(last);
        let hz = v.clock.as_ref().map_or(100.0, |c| f64::from(c.tick_hz));
        ui.spacing_mut().slider_width = (ui.available_width() - 250.0).max(80.0);
        let label = format!("{:.2} s (tick {at})", at as f64 / hz);
        let resp = ui.add(
            egui::Slider::new(&mut at, first..=last)
                .show_value(false)
                .text(label),
        );
        if resp.changed() {
            state.scrub_to(at);
        }
        if state.scrub.is_some() {
            if ui.button("Live (L)").clicked() {
                state.live();
            }
        } else {
            ui.label("timeline (, .)");
        }
    });
}

/// Top-down map: the floor, solids, slots, parts, the truth's and every estimate's trail, the
/// covariance ellipses (2σ).
fn map_panel(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    panel: &PanelState,
    what_if: &WhatIf,
) {
    let Some(field) = &v.field else { return };
    let level = &field.level.level;
    let (fw, fh) = level.floor.size;
    let width = ui.available_width();
    let height = width * (fh / fw) as f32;
    let (resp, painter) = ui.allocate_painter(egui::vec2(width, height), egui::Sense::hover());
    let rect = resp.rect;
    let k = (rect.width() / fw as f32).min(rect.height() / fh as f32);
    let centre = rect.center();
    let to = |p: DVec2| Pos2::new(centre.x + p.x as f32 * k, centre.y - p.y as f32 * k);
    painter.rect_filled(
        egui::Rect::from_two_pos(
            to(DVec2::new(-fw / 2.0, -fh / 2.0)),
            to(DVec2::new(fw / 2.0, fh / 2.0)),
        ),
        0.0,
        Color32::from_gray(215),
    );
    for s in &level.solids {
        painter.rect_filled(
            egui::Rect::from_two_pos(
                to(DVec2::new(s.min.0, s.min.1)),
                to(DVec2::new(s.max.0, s.max.1)),
            ),
            0.0,
            Color32::from_gray(70),
        );
    }
    for s in &level.slots {
        let h = DVec2::new(s.footprint.0, s.footprint.1) / 2.0;
        let c = DVec2::new(s.centre.0, s.centre.1);
        painter.rect_stroke(
            egui::Rect::from_two_pos(to(c - h), to(c + h)),
            0.0,
            Stroke::new(1.0, Color32::from_gray(120)),
            egui::StrokeKind::Middle,
        );
    }
    // The parts: where they stood at the tick shown.
    if let Some(referee) = &v.referee {
        let centres: Vec<DVec2> = match (state.scrub, &v.replayed, &v.physics) {
            (Some(_), Some(r), _) => r.parts.iter().map(|p| p.centre.truncate()).collect(),
            (None, _, Some(physics)) => physics
                .part_poses()
                .iter()
                .map(|p| p.centre.truncate())
                .collect(),
            _ => Vec::new(),
        };
        for (p, c) in referee.parts.iter().zip(centres) {
            painter.rect_filled(
                egui::Rect::from_center_size(to(c), egui::vec2(0.05 * k, 0.05 * k)),
                1.0,
                part_egui(p.kind),
            );
        }
    }
    let until = v.shown_tick(state).unwrap_or(0);
    // Trails to the tick shown: the truth and every shown estimate, every 5th tick.
    if let Some(t) = &v.telemetry {
        let pts: Vec<Pos2> = t
            .records
            .iter()
            .take_while(|r| r.tick <= until)
            .step_by(5)
            .map(|r| to(r.truth.position()))
            .collect();
        painter.add(egui::Shape::line(pts, Stroke::new(1.5, Color32::BLACK)));
    }
    let logs = [(v.log.as_deref(), false), (what_if.log(), true)];
    for (log, dashed) in logs {
        let Some(log) = log else { continue };
        let at = estimates_at(log, until);
        for (i, &name) in log.names.iter().enumerate() {
            if name == LocalizerId::Truth || !panel.shown(name) {
                continue;
            }
            let colour = egui_colour(colour_of(i, name));
            let pts: Vec<Pos2> = log
                .records
                .iter()
                .take_while(|r| r.tick <= until)
                .step_by(5)
                .filter_map(|r| r.estimates.get(i).copied().flatten())
                .map(|e| to(e.pose.position()))
                .collect();
            if dashed {
                painter.extend(egui::Shape::dashed_line(
                    &pts,
                    Stroke::new(1.5, colour),
                    6.0,
                    4.0,
                ));
            } else {
                painter.add(egui::Shape::line(pts, Stroke::new(1.0, colour)));
            }
            if let Some(Some(e)) = at.and_then(|r| r.estimates.get(i).copied()) {
                if !dashed {
                    ellipse(&painter, &to, &e.pose, e.covariance, k, colour);
                }
                arrow(&painter, &to, &e.pose, colour);
            }
        }
    }
    if let (Some(history), Some(physics)) = (&v.history, &v.physics) {
        arrow(
            &painter,
            &to,
            &truth_shown(state.scrub, history, physics),
            Color32::BLACK,
        );
    }
}

fn arrow(painter: &egui::Painter, to: &impl Fn(DVec2) -> Pos2, p: &Pose2, colour: Color32) {
    let tip = p.transform_point(DVec2::new(0.09, 0.0));
    let l = p.transform_point(DVec2::new(-0.05, 0.05));
    let r = p.transform_point(DVec2::new(-0.05, -0.05));
    painter.add(egui::Shape::closed_line(
        vec![to(tip), to(l), to(r)],
        Stroke::new(2.0, colour),
    ));
}

/// The 2σ ellipse of a position covariance.
fn ellipse(
    painter: &egui::Painter,
    to: &impl Fn(DVec2) -> Pos2,
    p: &Pose2,
    cov: [[f64; 3]; 3],
    _k: f32,
    colour: Color32,
) {
    let (a, b, c) = (cov[0][0], cov[0][1], cov[1][1]);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) || a + c <= 0.0 {
        return;
    }
    let mid = (a + c) / 2.0;
    let d = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = ((mid + d).max(0.0), (mid - d).max(0.0));
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    let (s, co) = angle.sin_cos();
    let pts: Vec<Pos2> = (0..32)
        .map(|i| {
            let t = i as f64 / 32.0 * std::f64::consts::TAU;
            let (u, w) = (2.0 * l1.sqrt() * t.cos(), 2.0 * l2.sqrt() * t.sin());
            to(p.position() + DVec2::new(co * u - s * w, s * u + co * w))
        })
        .collect();
    painter.add(egui::Shape::closed_line(pts, Stroke::new(1.0, colour)));
}

/// Position error (mm) of every shown localizer over the attempt; the what-if estimates dashed;
/// the tick the timeline shows as a vertical line.
fn error_plot(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    panel: &PanelState,
    what_if: &WhatIf,
) {
    let (Some(log), Some(tel)) = (&v.log, &v.telemetry) else {
        ui.label("no localizers in this run");
        return;
    };
    let hz = v.clock.as_ref().map_or(100.0, |c| f64::from(c.tick_hz));
    egui_plot::Plot::new("errors")
        .height(ui.available_height())
        .x_axis_label("s")
        .y_axis_label("position error (mm)")
        .include_y(0.0)
        .legend(egui_plot::Legend::default())
        .show(ui, |plot| {
            for (log, dashed) in [(Some(&**log), false), (what_if.log(), true)] {
                let Some(log) = log else { continue };
                let n = log.records.len();
                let step = (n / 1500).max(1);
                for (i, &name) in log.names.iter().enumerate() {
                    if name == LocalizerId::Truth || !panel.shown(name) {
                        continue;
                    }
                    let pts: egui_plot::PlotPoints = (0..n)
                        .step_by(step)
                        .filter_map(|j| {
                            let r = &log.records[j];
                            let e = r.estimates.get(i).copied().flatten()?;
                            let t = telemetry_at(tel, r.tick)?;
                            let d = pose_error(&e.pose, &t.truth).position;
                            Some([r.time, 1000.0 * d])
                        })
                        .collect();
                    let colour = egui_colour(colour_of(i, name));
                    let line = if dashed {
                        egui_plot::Line::new(format!("{name} (what if)"), pts)
                            .style(egui_plot::LineStyle::dashed_loose())
                    } else {
                        egui_plot::Line::new(name.name(), pts)
                    };
                    plot.line(line.color(colour));
                }
            }
            if let Some(t) = state.scrub {
                plot.vline(
                    egui_plot::VLine::new("timeline", t as f64 / hz)
                        .color(Color32::WHITE)
                        .style(egui_plot::LineStyle::dashed_dense()),
                );
            }
        });
}
