//! rafsim: a simulator game and lab of the RobotAtFactory 4.0 competition on Bevy's ECS.
//!
//! Everything a system computes lives in a plain module callable without an `App`: [`level`] (the
//! field as data), [`robot`] (drive, encoders, odometry, routes), [`physics`] (rapier3d),
//! [`camera`] (model and CPU renderer), [`aruco`] (dictionaries), [`vision`] (the detector),
//! [`field`] (a level assembled for those), [`ml`] (features, datasets, regressors),
//! [`localization`], [`control`] (who drives), [`telemetry`]. [`sim`] is a run: its setup, one
//! fixed tick, and `SimPlugin`. [`model_store`] is where the application finds the localizers'
//! models (the localizers only take one). [`lab`] holds the experiments (the paper's tables, parity,
//! benchmarks); nothing in the simulation uses it. See `docs/architecture.md`.

pub mod aruco;
/// A team's own program driving the robot over JSON lines (native only: processes, sockets).
#[cfg(not(target_arch = "wasm32"))]
pub mod bridge;
pub mod camera;
// The command line and the lab (benchmarks, the paper's tables, files everywhere) are native
// only: the browser build is the window and the simulation under it.
#[cfg(not(target_arch = "wasm32"))]
pub mod cli;
pub mod competition;
pub mod control;
pub mod field;
#[cfg(feature = "window")]
pub mod gui;
pub mod io;
#[cfg(not(target_arch = "wasm32"))]
pub mod lab;
pub mod level;
pub mod localization;
pub mod math;
pub mod ml;
pub mod model_store;
pub mod physics;
pub mod robot;
pub mod sim;
pub mod telemetry;
pub mod vision;

pub use sim::plugin::{
    DriverWait, HoldAt, RunState, SimPlugin, SimSet, headless_app, headless_app_with,
};
pub use sim::{RunSetup, Sim, SimConfig};
