//! The error plot: each localizer's position error against time, with the timeline's cursor.

use bevy::prelude::*;
use bevy_egui::egui::{self, Color32};

use crate::gui::controls::UiState;
use crate::gui::timeline::WhatIf;
use crate::localization::{LocalizerId, pose_error};

use super::state::*;

/// Position error (mm) of every shown localizer over the attempt; the what-if estimates dashed;
/// the tick the timeline shows as a vertical line.
pub(super) fn error_plot(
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
