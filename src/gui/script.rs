//! The scripted exit of `--exit-after-ticks`, `--screenshot` and `--report`: once the ticks have
//! run (or the match is over), the screenshot, the report, the exit.

use bevy::prelude::*;

use std::path::PathBuf;

#[cfg(not(target_arch = "wasm32"))]
use super::exports::save_png;
use crate::competition::MatchRun;
use crate::sim::Clock;

use super::GuiSet;

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<Script>()
        .add_systems(Update, script.in_set(GuiSet::Exit));
}

/// The scripted run's outputs (`--exit-after-ticks`, `--screenshot`, `--report`).
#[derive(Resource, Default)]
pub struct Script {
    pub exit_after_ticks: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub report: Option<PathBuf>,
    /// Frames since the run reached its end (the screenshot waits a few, for the last state
    /// to be drawn).
    settled: u32,
    shot: ShotState,
    pub failure: Option<String>,
}

impl Script {
    pub fn new(
        exit_after_ticks: Option<u64>,
        screenshot: Option<PathBuf>,
        report: Option<PathBuf>,
    ) -> Self {
        Self {
            exit_after_ticks,
            screenshot,
            report,
            ..Self::default()
        }
    }
}

#[derive(Default, Clone, Copy, PartialEq, Eq)]
enum ShotState {
    #[default]
    None,
    Asked,
    Saved,
}

/// `--exit-after-ticks`, `--screenshot`, `--report`: once the ticks have run (or the match is
/// over), wait a few frames for the last state to be drawn, take the screenshot, write the
/// report, exit.
fn script(world: &mut World) {
    let _cpu = super::dev_tools::span();
    let Some(n) = world.resource::<Script>().exit_after_ticks else {
        return;
    };
    let (Some(run), Some(clock)) = (
        world.get_resource::<MatchRun>(),
        world.get_resource::<Clock>(),
    ) else {
        return;
    };
    if run.outcome().is_none() && run.ticks_run(clock) < n {
        return;
    }
    let (screenshot, report) = {
        let mut script = world.resource_mut::<Script>();
        script.settled += 1;
        if script.settled < 3 {
            return;
        }
        match (script.screenshot.clone(), script.shot) {
            (Some(path), ShotState::None) => {
                script.shot = ShotState::Asked;
                (Some(path), None)
            }
            (Some(_), ShotState::Asked) => return,
            _ => (None, script.report.clone()),
        }
    };
    // The page has no files to write a screenshot into (its options never ask for one).
    #[cfg(target_arch = "wasm32")]
    if screenshot.is_some() {
        world.resource_mut::<Script>().shot = ShotState::Saved;
        return;
    }
    #[cfg(not(target_arch = "wasm32"))]
    if let Some(path) = screenshot {
        world
            .spawn(bevy::render::view::screenshot::Screenshot::primary_window())
            .observe(
                move |shot: On<bevy::render::view::screenshot::ScreenshotCaptured>,
                      mut script: ResMut<Script>| {
                    if let Err(e) = save_png(&shot.image, &path) {
                        script.failure = Some(e.to_string());
                    }
                    script.shot = ShotState::Saved;
                },
            );
        return;
    }
    if let Some(path) = report
        && let Err(e) = crate::io::write_atomic(&path, report_json(world).as_bytes())
    {
        world.resource_mut::<Script>().failure =
            Some(format!("{}: cannot write: {e}", path.display()));
    }
    world.write_message(AppExit::Success);
}

/// The match's report as it stands, as `rafsim match` writes it.
pub(super) fn report_json(world: &mut World) -> String {
    world.resource_scope(|world, run: Mut<MatchRun>| run.report_so_far(world).to_json())
}
