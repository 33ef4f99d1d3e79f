//! The settings panel (view, steering, keys), the run's settings (checked overrides) and the jobs panel.

use bevy::prelude::*;
use bevy_egui::egui::{self};

use crate::gui::controls::{Action, UiState, ViewMode};
use crate::gui::session::Session;

use super::state::*;

pub(super) fn settings(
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
pub(super) fn run_settings(ui: &mut egui::Ui, session: &Session, panel: &mut PanelState) {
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
        .selected_text(d.detector.label())
        .show_ui(ui, |ui| {
            use crate::vision::Backend;
            ui.selectable_value(&mut d.detector, Backend::Rust, Backend::Rust.label());
            if cfg!(feature = "opencv") {
                for b in [Backend::Opencv, Backend::OpencvSubpix] {
                    ui.selectable_value(&mut d.detector, b, b.label());
                }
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

/// The jobs panel: train an ML approach 2 model in the background, swap it in.
pub(super) fn jobs_panel(ui: &mut egui::Ui, jobs: &mut crate::gui::jobs::Jobs) {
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
                        for k in crate::gui::jobs::Jobs::KINDS {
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
