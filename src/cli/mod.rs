//! The command line: one file per subcommand, each a thin layer over the library. Bad input
//! (a malformed level, an unreadable file, a bad argument) exits 2 with a message naming the file
//! and place; anything else that fails exits 1. Output files are written atomically.
#![allow(clippy::disallowed_methods)]

mod bench;
mod detect;
mod drive;
mod game;
mod level;
mod ml;
mod play;
mod render;
mod shard;

use clap::{Parser, Subcommand};

/// A failure with the exit code it deserves.
#[derive(Debug)]
pub struct CliError {
    pub code: u8,
    pub message: String,
}

impl CliError {
    /// Bad input from the user: exit 2.
    pub fn input(message: impl std::fmt::Display) -> Self {
        Self {
            code: 2,
            message: message.to_string(),
        }
    }

    /// Something else went wrong (e.g. an output could not be written): exit 1.
    pub fn failed(message: impl std::fmt::Display) -> Self {
        Self {
            code: 1,
            message: message.to_string(),
        }
    }
}

impl From<crate::camera::config_io::CameraFileError> for CliError {
    fn from(e: crate::camera::config_io::CameraFileError) -> Self {
        Self::input(e)
    }
}

impl From<crate::vision::VisionError> for CliError {
    fn from(e: crate::vision::VisionError) -> Self {
        Self::input(e)
    }
}

impl From<crate::level::LevelError> for CliError {
    fn from(e: crate::level::LevelError) -> Self {
        Self::input(e)
    }
}

pub type CliResult = Result<(), CliError>;

#[derive(Parser, Debug)]
#[command(
    name = "rafsim",
    version,
    about = "RobotAtFactory 4.0 simulator and localization lab"
)]
pub struct Cli {
    /// Without a command: the game window on the official field, round 1 (`rafsim play`).
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Open the game window: drive with the keyboard, or let the autopilot play; the camera's
    /// view with its detections and every localizer against the truth.
    Play(play::PlayArgs),
    /// Render the robot camera's frame at a pose, with the ground truth of every marker in view.
    Render(render::Args),
    /// Detect ArUco markers in an image: ids, sub-pixel corners, poses.
    Detect(detect::Args),
    /// Drive a scripted route headless; write per-tick true and odometry poses as CSV.
    Drive(drive::Args),
    /// Play a match headless from a scenario file: summary, JSON report, exit 0 when every
    /// expectation holds, 1 when one fails, 2 on bad input.
    Match(game::MatchArgs),
    /// Play a recorded match back (`match --record`): the same report, byte for byte.
    Replay(game::ReplayArgs),
    /// Level files: check.
    #[command(subcommand)]
    Level(level::LevelCommand),
    /// Generate a dataset by rendering and detecting (the real pipeline); `dataset merge` joins shards.
    Dataset(ml::DatasetArgs),
    /// Train a pose regressor on a dataset.
    Train(ml::TrainArgs),
    /// Evaluate a trained model on a dataset: MAE, RMSE, NRMSE, R², relative error, times.
    Eval(ml::EvalArgs),
    /// Regenerate the paper's Tables 2, 3 and 4 (and the honest protocol beside them).
    Paper(ml::PaperArgs),
    /// Benchmarks (ratios against a baseline, measured side by side).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> CliResult {
    let Some(command) = cli.command else {
        return play::run(
            play::PlayArgs {
                speed: 1.0,
                width: 1280,
                height: 720,
                ..Default::default()
            },
            None,
        );
    };
    match command {
        Command::Play(a) => play::run(a, None),
        Command::Render(a) => render::run(a),
        Command::Detect(a) => detect::run(a),
        Command::Drive(a) => drive::run(a),
        Command::Match(a) => game::run_match(a),
        Command::Replay(a) if a.window => {
            let rec = crate::competition::read_record(&a.record).map_err(CliError::input)?;
            play::run(a.play(), Some(rec))
        }
        Command::Replay(a) => game::run_replay(a),
        Command::Level(c) => level::run(c),
        Command::Bench(c) => bench::run(c),
        Command::Dataset(a) => ml::dataset(a),
        Command::Train(a) => ml::train(a),
        Command::Eval(a) => ml::eval(a),
        Command::Paper(a) => ml::paper(a),
    }
}

/// Loads a level, naming the file in errors.
fn load_level(path: &std::path::Path) -> Result<crate::level::LoadedLevel, CliError> {
    Ok(crate::level::load(path)?)
}

/// Writes a file atomically, naming it in errors.
fn write_file(path: &std::path::Path, bytes: &[u8]) -> CliResult {
    crate::io::write_atomic(path, bytes)
        .map_err(|e| CliError::failed(format!("{}: cannot write: {e}", path.display())))
}
