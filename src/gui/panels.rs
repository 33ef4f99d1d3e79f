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
use super::{MainCamera, Session, set_viewport};
use crate::contest::MatchRun;
use crate::field::Field;
use crate::game::referee::Referee;
use crate::level::{PartKind, SlotKind};
use crate::localization::Estimates;
use crate::math::{Pose2, matrix_from_rodrigues, wrap_angle};
use crate::physics::Physics;
use crate::sim::{CameraFrame, CameraSensor, Clock, Driver, Robot, RunStatus};
use crate::telemetry::{EstimateLog, Telemetry};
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
pub fn colour_of(index: usize, name: &str) -> [f32; 3] {
    if name == "truth" {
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
    pub hidden: BTreeSet<String>,
    texture: Option<egui::TextureHandle>,
    /// The frame (and its observations) in the camera panel: the latest, or the frozen one.
    frame: Option<Arc<CameraFrame>>,
    observations: Option<Arc<FrameObservations>>,
    /// The tick of the frame uploaded to the texture.
    uploaded: Option<u64>,
    /// Which localizers the classroom view compares (indices into the roster).
    pub compare: Option<(usize, usize)>,
    /// Draw each marker's axes from its rvec/tvec.
    pub no_axes: bool,
    /// An export asked for by a button, done by `gui::exports`.
    pub export: Option<Export>,
    /// What the last export wrote (or why it failed).
    pub message: String,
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
    pub fn shown(&self, name: &str) -> bool {
        !self.hidden.contains(name)
    }
}

/// What the panels read of the run.
#[derive(SystemParam)]
pub struct RunView<'w> {
    clock: Option<Res<'w, Clock>>,
    physics: Option<Res<'w, Physics>>,
    referee: Option<Res<'w, Referee>>,
    estimates: Option<Res<'w, Estimates>>,
    camera: Option<Res<'w, CameraSensor>>,
    perception: Option<Res<'w, Perception>>,
    telemetry: Option<Res<'w, Telemetry>>,
    log: Option<Res<'w, EstimateLog>>,
    driver: Option<Res<'w, Driver>>,
    robot: Option<Res<'w, Robot>>,
    field: Option<Res<'w, Field>>,
    run: Option<Res<'w, MatchRun>>,
    status: Option<Res<'w, RunStatus>>,
}

/// Draws every panel and gives the 3D view the rect they leave.
pub fn ui_system(
    mut contexts: EguiContexts,
    mut ui_state: ResMut<UiState>,
    mut panel: ResMut<PanelState>,
    session: Res<Session>,
    view: RunView,
    mut camera: Query<&mut Camera, (With<MainCamera>, Without<EguiContext>)>,
    window: Query<&Window, With<PrimaryWindow>>,
) -> Result {
    let _cpu = super::span();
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
                localizer_table(ui, &view, &mut panel);
                ui.separator();
                settings(ui, &view, &mut ui_state, &session, &mut actions);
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
            camera_panel(ui, &view, &ui_state, &mut panel);
            ui.separator();
            map_panel(ui, &view, &panel);
        });
    egui::Panel::bottom("plots")
        .resizable(true)
        .default_size(170.0)
        .show(&mut root, |ui| {
            error_plot(ui, &view, &panel);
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
    let driving = v.driver.as_ref().map_or_else(String::new, |d| d.0.status());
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

fn localizer_table(ui: &mut egui::Ui, v: &RunView, panel: &mut PanelState) {
    ui.label("localizers (error against the truth)");
    let (Some(est), Some(physics)) = (&v.estimates, &v.physics) else {
        return;
    };
    let truth = physics.robot_pose();
    egui::Grid::new("localizers")
        .num_columns(4)
        .striped(true)
        .show(ui, |ui| {
            ui.label("");
            ui.label("error (mm, °)");
            ui.label("σ mm");
            ui.label("fix");
            ui.end_row();
            for (i, e) in est.0.iter().enumerate() {
                let mut on = panel.shown(&e.name);
                ui.horizontal(|ui| {
                    if ui.checkbox(&mut on, "").changed() {
                        if on {
                            panel.hidden.remove(&e.name);
                        } else {
                            panel.hidden.insert(e.name.clone());
                        }
                    }
                    let label = ui.colored_label(egui_colour(colour_of(i, &e.name)), &e.name);
                    if let Some(p) = e.estimate {
                        label.on_hover_text(format!(
                            "x {:+.3} m, y {:+.3} m, θ {:+.1}°",
                            p.pose.x,
                            p.pose.y,
                            p.pose.theta.to_degrees()
                        ));
                    }
                });
                match e.estimate {
                    Some(p) => {
                        let d = (p.pose.position() - truth.position()).length();
                        let dh = wrap_angle(p.pose.theta - truth.theta).to_degrees();
                        ui.monospace(format!("{:5.1} {:+5.1}", 1000.0 * d, dh));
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
                    if ui.selectable_label(state.localizer == i, name).clicked() {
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
            ui.label(format!("odometry: {:?}", level.robot.odometry));
            if let Some(p) = &v.perception {
                ui.label(format!("detector failures: {}", p.failures));
            }
        });
}

/// Converts a grey frame to an egui image.
fn color_image(frame: &crate::camera::render::Frame) -> egui::ColorImage {
    egui::ColorImage::from_gray([frame.width as usize, frame.height as usize], &frame.pixels)
}

fn camera_panel(ui: &mut egui::Ui, v: &RunView, state: &UiState, panel: &mut PanelState) {
    if !state.frozen {
        panel.frame = v.camera.as_ref().and_then(|c| c.latest.clone());
        panel.observations = v.perception.as_ref().and_then(|p| p.latest.clone());
    }
    let Some(frame) = panel.frame.clone() else {
        ui.label("camera: no frame yet");
        return;
    };
    ui.horizontal(|ui| {
        ui.label(format!(
            "camera at {:.2} s{}",
            frame.time,
            if state.frozen { " — frozen (F)" } else { "" }
        ));
        let mut axes = !panel.no_axes;
        if ui.checkbox(&mut axes, "axes").changed() {
            panel.no_axes = !axes;
        }
    });
    if panel.uploaded != Some(frame.tick) || panel.texture.is_none() {
        let img = color_image(&frame.frame);
        match &mut panel.texture {
            Some(t) => t.set(img, egui::TextureOptions::LINEAR),
            None => {
                panel.texture = Some(ui.ctx().load_texture(
                    "camera",
                    img,
                    egui::TextureOptions::LINEAR,
                ))
            }
        }
        panel.uploaded = Some(frame.tick);
    }
    let Some(tex) = &panel.texture else { return };
    let (w, h) = (frame.frame.width as f32, frame.frame.height as f32);
    let width = ui.available_width().min(640.0);
    let size = egui::vec2(width, width * h / w);
    let resp = ui.add(egui::Image::new((tex.id(), size)));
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
    match &obs {
        Some(o) if state.frozen => {
            ui.label(format!("{} markers in this frame:", o.observations.len()));
            for m in &o.observations {
                let d = DVec3::from(m.tvec).length();
                ui.monospace(format!(
                    "id {:>3}  {:.2} m  reproj {:.2} px{}",
                    m.id,
                    d,
                    m.reprojection_error,
                    if m.ambiguous { "  ambiguous" } else { "" }
                ));
            }
        }
        Some(o) => {
            ui.label(format!("{} markers detected", o.observations.len()));
        }
        None => {
            ui.label("no detector in this run");
        }
    }
}

/// Top-down map: the floor, solids, slots, parts, the truth's and every estimate's trail, the
/// covariance ellipses (2σ).
fn map_panel(ui: &mut egui::Ui, v: &RunView, panel: &PanelState) {
    let Some(field) = &v.field else { return };
    let level = &field.level.level;
    let (fw, fh) = level.floor.size;
    let width = ui.available_width();
    let height = (width * (fh / fw) as f32).min(ui.available_height().max(120.0));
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
    if let (Some(physics), Some(referee)) = (&v.physics, &v.referee) {
        for (p, pose) in referee.parts.iter().zip(physics.part_poses()) {
            let c = to(pose.centre.truncate());
            painter.rect_filled(
                egui::Rect::from_center_size(c, egui::vec2(0.05 * k, 0.05 * k)),
                1.0,
                part_egui(p.kind),
            );
        }
    }
    // Trails: the truth and every shown estimate, every 5th tick.
    if let Some(t) = &v.telemetry {
        let pts: Vec<Pos2> = t
            .records
            .iter()
            .step_by(5)
            .map(|r| to(r.truth.position()))
            .collect();
        painter.add(egui::Shape::line(pts, Stroke::new(1.5, Color32::BLACK)));
    }
    if let (Some(log), Some(est)) = (&v.log, &v.estimates) {
        for (i, name) in log.names.iter().enumerate() {
            if name == "truth" || !panel.shown(name) {
                continue;
            }
            let colour = egui_colour(colour_of(i, name));
            let pts: Vec<Pos2> = log
                .records
                .iter()
                .step_by(5)
                .filter_map(|r| r.estimates.get(i).copied().flatten())
                .map(|e| to(e.pose.position()))
                .collect();
            painter.add(egui::Shape::line(pts, Stroke::new(1.0, colour)));
            if let Some(Some(e)) = est.0.get(i).map(|n| n.estimate) {
                ellipse(&painter, &to, &e.pose, e.covariance, k, colour);
                arrow(&painter, &to, &e.pose, colour);
            }
        }
    }
    if let Some(physics) = &v.physics {
        arrow(&painter, &to, &physics.robot_pose(), Color32::BLACK);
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

/// Position error (mm) of every shown localizer over the attempt.
fn error_plot(ui: &mut egui::Ui, v: &RunView, panel: &PanelState) {
    let (Some(log), Some(tel)) = (&v.log, &v.telemetry) else {
        ui.label("no localizers in this run");
        return;
    };
    let n = log.records.len().min(tel.records.len());
    let step = (n / 1500).max(1);
    egui_plot::Plot::new("errors")
        .height(ui.available_height())
        .x_axis_label("s")
        .y_axis_label("position error (mm)")
        .include_y(0.0)
        .legend(egui_plot::Legend::default())
        .show(ui, |plot| {
            for (i, name) in log.names.iter().enumerate() {
                if name == "truth" || !panel.shown(name) {
                    continue;
                }
                let pts: egui_plot::PlotPoints = (0..n)
                    .step_by(step)
                    .filter_map(|j| {
                        let r = &log.records[j];
                        let e = r.estimates.get(i).copied().flatten()?;
                        let t = &tel.records[j];
                        let d = (e.pose.position() - t.truth.position()).length();
                        Some([r.time, 1000.0 * d])
                    })
                    .collect();
                plot.line(
                    egui_plot::Line::new(name.clone(), pts).color(egui_colour(colour_of(i, name))),
                );
            }
        });
}
