//! The competition inside the simulation: the rules of a round ([`rules`]), the referee that
//! judges placements, runs the machines and keeps the clock ([`referee`]), the factory server's
//! protocol ([`factory`]) and its UDP socket ([`udp`], not in the browser), and the autopilot
//! that plays a round ([`autopilot`], on [`planner`]'s paths).
//!
//! The referee is a phase of the tick (`sim::referee_phase`, right after the physics); the
//! autopilot is a `Controller`; so the window runs exactly the match the headless mode runs.

pub mod autopilot;
pub mod factory;
pub mod planner;
pub mod referee;
pub mod rules;
pub mod takeover;
#[cfg(not(target_arch = "wasm32"))]
pub mod udp;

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
