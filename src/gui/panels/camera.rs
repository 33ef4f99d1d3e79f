//! The camera panel: the frame the detector reads with its detections, axes and rejected candidates, and the frame inspector (what each localizer concluded from each marker).

use bevy::prelude::*;
use bevy_egui::egui::{self, Color32, Pos2, Stroke};
use glam::DVec3;

use crate::gui::controls::UiState;
use crate::localization::{LocalizerId, pose_error};
use crate::math::{Pose2, matrix_from_rodrigues};
use crate::sim::CameraFrame;
use crate::vision::perception::FrameObservations;

use super::state::*;

pub(super) fn camera_panel(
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
    toggles(ui, panel, eye.is_some());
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
        draw_rejected(&painter, &to_screen, v, panel, &frame);
    }
    if let Some(o) = &obs {
        let no_axes = panel.no_axes;
        draw_detections(
            &painter,
            &to_screen,
            o,
            cam.as_ref().zip(sizes.as_ref()).filter(|_| !no_axes),
        );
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

/// The overlay's switches: axes, rejected candidates, the GPU view (when there is one).
fn toggles(ui: &mut egui::Ui, panel: &mut PanelState, eye: bool) {
    ui.horizontal(|ui| {
        let mut axes = !panel.no_axes;
        if ui.checkbox(&mut axes, "axes").changed() {
            panel.no_axes = !axes;
        }
        ui.checkbox(&mut panel.rejected, "rejected")
            .on_hover_text("the candidates the detector could not read as a marker (red)");
        if eye {
            ui.checkbox(&mut panel.gpu_eye, "GPU view").on_hover_text(
                "the robot's eye drawn by the GPU, under the frame the detector reads",
            );
        }
    });
}

/// The candidates the detector could not read (red), found once per frame.
fn draw_rejected(
    painter: &egui::Painter,
    to_screen: &dyn Fn([f64; 2]) -> Pos2,
    v: &RunView,
    panel: &mut PanelState,
    frame: &CameraFrame,
) {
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

/// Each detected marker: its outline (yellow when its pose is ambiguous), first corner, id and,
/// with the camera and the marker sizes, its axes.
fn draw_detections(
    painter: &egui::Painter,
    to_screen: &dyn Fn([f64; 2]) -> Pos2,
    o: &FrameObservations,
    axes: Option<(&crate::camera::CameraConfig, &crate::vision::MarkerSizes)>,
) {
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
        if let Some((cam, sizes)) = axes {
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

/// A frozen (or looked-back) frame inspected: each marker, what each localizer concludes from
/// it alone (its error against the frame's true pose), and what each concluded in that tick.
pub(super) fn conclusions(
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
