//! The classroom: two localizers side by side, and "what if" (the localizers again with other settings).

use bevy::prelude::*;
use bevy_egui::egui::{self};

use crate::gui::timeline::WhatIf;
use crate::localization::LocalizerId;

use super::state::*;

/// The classroom view (two localizers side by side) and "what if".
pub(super) fn classroom(ui: &mut egui::Ui, v: &RunView, panel: &mut PanelState, w: &mut WhatIf) {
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
        .show(ui, |ui| compare(ui, &names, panel));
    egui::CollapsingHeader::new("what if: the localizers again with other settings")
        .default_open(false)
        .show(ui, |ui| what_if(ui, w));
}

/// Two localizers (and the truth) alone on the map and in the plot.
fn compare(ui: &mut egui::Ui, names: &[LocalizerId], panel: &mut PanelState) {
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
                    for &n in names {
                        ui.selectable_value(pick, n, n.name());
                    }
                });
        }
        ui.label("F freezes a frame (or , looks back): the camera panel lists what each concluded");
    }
}

/// The what-if's settings (the EKF's tuning; natively also the camera's noise, corner
/// refinement and a model file), its buttons, progress and errors against the run's.
fn what_if(ui: &mut egui::Ui, w: &mut WhatIf) {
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
            let mm = |e: Option<f64>| e.map_or("-".into(), |e| format!("{:.1}", 1000.0 * e));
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
}
