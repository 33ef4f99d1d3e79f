//! The window's input into the run: the keyboard into `Teleop`, and the window's state (restart,
//! round, takeover, pause, single step, speed) applied between ticks.

use std::time::Duration;

use bevy::prelude::*;

use super::GuiSet;
use super::controls::{self, UiState};
use super::panels;
use super::script::Script;
use super::session::Session;
use crate::HoldAt;
use crate::competition::MatchRun;
use crate::control::Teleop;
use crate::sim::Clock;
use crate::sim::Robot;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<UiState>()
        .init_resource::<HoldAt>()
        // The window keeps drawing while a program over the bridge connects and says hello.
        .init_resource::<crate::DriverWait>()
        .add_systems(Update, (keyboard, apply_ui).chain().in_set(GuiSet::Input));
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
    let _cpu = super::dev_tools::span();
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
    let _cpu = super::dev_tools::span();
    if let Some(settings) = panel.apply.take() {
        match session.apply_settings(&settings) {
            Ok(()) => {
                panel.message = "settings applied: the run starts again".into();
                ui.apply(controls::Action::Restart, 0);
            }
            Err(e) => panel.message = e.to_string(),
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
