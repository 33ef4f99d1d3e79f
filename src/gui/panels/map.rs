//! The top-down map: the truth's and every estimate's trail, arrows and 2-sigma ellipses.

use bevy::prelude::*;
use bevy_egui::egui::{self, Color32, Pos2, Stroke};
use glam::DVec2;

use crate::gui::controls::UiState;
use crate::gui::timeline::WhatIf;
use crate::localization::LocalizerId;
use crate::math::Pose2;
use crate::telemetry::EstimateLog;

use super::state::*;

/// Top-down map: the floor, solids, slots, parts, the truth's and every estimate's trail, the
/// covariance ellipses (2σ).
pub(super) fn map_panel(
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
    floor_plan(&painter, &to, level);
    if let Some(referee) = &v.referee {
        parts_at(&painter, &to, k, v, state, referee);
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
    for (log, dashed) in [(v.log.as_deref(), false), (what_if.log(), true)] {
        if let Some(log) = log {
            estimate_trails(&painter, &to, k, log, until, panel, dashed);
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

/// The floor, the solids (walls, dividers, machines) and the slots' outlines.
fn floor_plan(painter: &egui::Painter, to: &dyn Fn(DVec2) -> Pos2, level: &crate::level::Level) {
    let (fw, fh) = level.floor.size;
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
}

/// The parts where they stood at the tick shown (the timeline's, or now).
fn parts_at(
    painter: &egui::Painter,
    to: &dyn Fn(DVec2) -> Pos2,
    k: f32,
    v: &RunView,
    state: &UiState,
    referee: &crate::competition::referee::Referee,
) {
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

/// One log's trails to `until` (every 5th tick; dashed for the what-if's), with each estimate's
/// arrow and, on the live log, its covariance ellipse.
fn estimate_trails(
    painter: &egui::Painter,
    to: &dyn Fn(DVec2) -> Pos2,
    k: f32,
    log: &EstimateLog,
    until: u64,
    panel: &PanelState,
    dashed: bool,
) {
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
                ellipse(painter, &to, &e.pose, e.covariance, k, colour);
            }
            arrow(painter, &to, &e.pose, colour);
        }
    }
}

pub(super) fn arrow(
    painter: &egui::Painter,
    to: &impl Fn(DVec2) -> Pos2,
    p: &Pose2,
    colour: Color32,
) {
    let tip = p.transform_point(DVec2::new(0.09, 0.0));
    let l = p.transform_point(DVec2::new(-0.05, 0.05));
    let r = p.transform_point(DVec2::new(-0.05, -0.05));
    painter.add(egui::Shape::closed_line(
        vec![to(tip), to(l), to(r)],
        Stroke::new(2.0, colour),
    ));
}

/// The 2σ ellipse of a position covariance.
pub(super) fn ellipse(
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
