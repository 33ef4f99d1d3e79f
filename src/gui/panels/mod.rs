//! The egui panels: the match's HUD and the localizers (left), the camera frame the detector
//! reads with its detections and a top-down map of the truth and every estimate (right), error
//! plots over time (bottom), the help overlay. The 3D view gets the rect they leave.
//!
//! Everything drawn is read from the run's resources after the frame's ticks; nothing here
//! writes to the run except through [`UiState`] (the same path as the keys).
//!
//! One file a panel: [`hud`], [`camera`], [`map`], [`plot`], [`classroom`], [`settings`] (with the
//! jobs panel); [`state`] is what they share. [`ui_system`] lays them out in a fixed order (egui
//! lays panels out in the order they are drawn).

mod camera;
mod classroom;
mod hud;
mod map;
mod plot;
mod settings;
mod state;

use bevy::prelude::*;
use bevy::window::PrimaryWindow;
use bevy_egui::egui::{self};
use bevy_egui::{EguiContext, EguiContexts};

use super::controls::{self, UiState};
use super::session::Session;
use super::timeline::WhatIf;
use super::view::{MainCamera, set_viewport};

pub use state::{
    Export, PanelState, RunSettings, RunView, colour_of, estimates_at, estimates_shown, truth_shown,
};

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<PanelState>()
        .add_systems(bevy_egui::EguiPrimaryContextPass, ui_system);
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
    images: (
        Option<Res<super::view::EyeImage>>,
        Option<Res<super::view::FrameImage>>,
    ),
) -> Result {
    let _cpu = super::dev_tools::span();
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
                hud::hud(ui, &view, &ui_state, &session, &mut actions);
                ui.separator();
                hud::localizer_table(ui, &view, &ui_state, &mut panel);
                ui.separator();
                classroom::classroom(ui, &view, &mut panel, &mut what_if);
                settings::jobs_panel(ui, &mut jobs);
                ui.separator();
                settings::settings(ui, &view, &mut ui_state, &session, &mut panel, &mut actions);
                ui.separator();
                export_buttons(ui, &mut panel);
            });
        });
    egui::Panel::right("sensors")
        .resizable(true)
        .default_size(400.0)
        .max_size(700.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                camera::camera_panel(ui, &view, &ui_state, &mut panel, frame_texture, eye);
                ui.separator();
                map::map_panel(ui, &view, &ui_state, &panel, &what_if);
            });
        });
    egui::Panel::bottom("plots")
        .resizable(true)
        .default_size(170.0)
        .show(&mut root, |ui| {
            hud::timeline(ui, &view, &mut ui_state);
            plot::error_plot(ui, &view, &ui_state, &panel, &what_if);
        });
    let rect = root.available_rect_before_wrap();
    if ui_state.help {
        keys_window(&ctx);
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

/// The export buttons (report, TUM trajectories, screenshot) and what the last export said.
fn export_buttons(ui: &mut egui::Ui, panel: &mut PanelState) {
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
}

/// The keys window (H).
fn keys_window(ctx: &egui::Context) {
    egui::Window::new("Keys")
        .collapsible(false)
        .show(ctx, |ui| {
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
