//! The competition, one module by purpose: the rules of a round ([`rules`]), the referee that
//! judges placements, runs the machines and keeps the clock ([`referee`]), the factory server's
//! protocol ([`factory`]) and its UDP socket ([`udp`], not in the browser), the autopilot that
//! plays a round ([`autopilot`], on [`planner`]'s paths; [`takeover`], the window's switch to
//! it), and a match: scenario files ([`scenario`]), the attempts judged in their slot, records
//! and replays ([`run`]), the report ([`report`]) and sweeps over seeds and drivers ([`sweep`]).
//!
//! Its parts keep their floors (`docs/architecture.md`): the rules, the referee, the factory and
//! the planner sit below the controllers and the tick (the referee is a phase of the tick,
//! `sim::referee_phase`, right after the physics; controllers see the factory through
//! [`crate::control::Factory`]); the autopilot and the takeover are controllers; the scenario,
//! the run, the report and the sweep sit above the simulation and drive it. So the window runs
//! exactly the match the headless mode runs.

pub mod autopilot;
pub mod factory;
pub mod planner;
pub mod referee;
pub mod report;
pub mod rules;
pub mod run;
pub mod scenario;
pub mod speed;
pub mod sweep;
pub mod takeover;
#[cfg(not(target_arch = "wasm32"))]
pub mod udp;

#[cfg(not(target_arch = "wasm32"))]
pub use run::write_tum;
pub use run::{
    MatchPlugin, MatchRun, Options, Outcome, RECORD_FORMAT, Record, RecordedAttempt, Trajectory,
    attempt_setup, level_fnv, localizer_specs, play, play_in, prepare_replay, read_record, tum,
};

use serde::{Deserialize, Serialize};

use crate::level::PartKind;

/// What makes a run a match: the rules and the parts, as data (part of `RunSetup`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameSetup {
    pub round: u8,
    pub rules: rules::Rules,
    /// The parts' types; their order over the incoming slots is drawn from the run's seed.
    pub mix: Vec<PartKind>,
    /// The run's clock start, imposed (a replay: the recorded run's).
    pub clock_start: Option<u64>,
}

impl GameSetup {
    /// Round `round` (1–3) with the default rules and its usual mix.
    pub fn round(round: u8) -> Option<Self> {
        Some(Self {
            round,
            rules: rules::Rules::default(),
            mix: rules::round_mix(round)?,
            clock_start: None,
        })
    }
}
