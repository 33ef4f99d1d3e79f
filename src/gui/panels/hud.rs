//! The HUD (the match, the robot, the parts, the factory board), the localizers' table and the timeline's bar.

use bevy::prelude::*;
use bevy_egui::egui::{self, Color32};

use crate::gui::controls::{Action, UiState};
use crate::gui::session::Session;
use crate::level::SlotKind;
use crate::localization::pose_error;

use super::state::*;

pub(super) fn hud(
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
    clocks(ui, v, state, s, clock, referee);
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
    } else if let Some(what) = v.wait.as_ref().and_then(|w| w.0.as_ref()) {
        ui.colored_label(
            Color32::YELLOW,
            format!("waiting for {what}: the run starts at its hello"),
        );
    }
    match_controls(ui, state, s.round, actions);
    driving(ui, v, state, session, actions);
    factory_board(ui, v, referee);
}

/// The run clock, the slot's time left, the simulated time and the score.
fn clocks(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    s: &crate::competition::scenario::Scenario,
    clock: &crate::sim::Clock,
    referee: &crate::competition::referee::Referee,
) {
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
}

/// Restart, the round buttons, pause, step and the speed.
fn match_controls(ui: &mut egui::Ui, state: &UiState, round: u8, actions: &mut Vec<Action>) {
    ui.horizontal(|ui| {
        if ui.button("Restart (R)").clicked() {
            actions.push(Action::Restart);
        }
        for r in 1..=3u8 {
            if ui
                .selectable_label(round == r, format!("Round {r}"))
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
}

/// Who drives (the autopilot's switch and its localizer) and the magnet.
fn driving(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    session: &Session,
    actions: &mut Vec<Action>,
) {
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
}

/// The factory server's board, where each part is, and the scoring events.
fn factory_board(ui: &mut egui::Ui, v: &RunView, referee: &crate::competition::referee::Referee) {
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

pub(super) fn localizer_table(
    ui: &mut egui::Ui,
    v: &RunView,
    state: &UiState,
    panel: &mut PanelState,
) {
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

/// The timeline: a slider over the run's ticks; moving it pauses the run and shows that tick.
pub(super) fn timeline(ui: &mut egui::Ui, v: &RunView, state: &mut UiState) {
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
