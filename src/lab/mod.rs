//! The lab: experiments over the simulation, never part of it. The paper's tables ([`paper`]),
//! the detector's parity set and scores against OpenCV ([`parity`]), benchmarks with a baseline run
//! side by side ([`bench`]), scikit-learn on the same split ([`sklearn`]) and figures ([`plot`]).
//!
//! Everything here may use every module of the crate; nothing in the simulation, the localizers
//! or the game imports it.
#![allow(clippy::disallowed_methods)]

pub mod bench;
pub mod paper;
pub mod parity;
pub mod plot;
pub mod sklearn;
