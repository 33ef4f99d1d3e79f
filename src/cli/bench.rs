//! `rafsim bench`: benchmarks with a baseline run side by side.

use std::path::PathBuf;

use super::{CliResult, load_level};

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// Detector parity and speed on the parity set: every backend built in, side by side.
    Vision {
        #[arg(long, default_value = "levels/robotatfactory4.ron")]
        level: PathBuf,
        /// Frames per imaging condition (6 conditions).
        #[arg(long, default_value_t = 90)]
        per_condition: usize,
    },
    /// Render time per frame: median over poses across the field, one core.
    Render {
        #[arg(long, default_value = "levels/robotatfactory4.ron")]
        level: PathBuf,
        /// Camera config instead of the level's.
        #[arg(long)]
        camera: Option<PathBuf>,
        #[arg(long, default_value_t = 120)]
        poses: usize,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
}

pub fn run(c: BenchCommand) -> CliResult {
    match c {
        BenchCommand::Vision {
            level,
            per_condition,
        } => {
            let l = load_level(&level)?;
            println!("{}", crate::bench::vision_report(&l, per_condition)?);
            Ok(())
        }
        BenchCommand::Render {
            level,
            camera,
            poses,
            repeats,
        } => {
            let mut l = load_level(&level)?;
            if let Some(p) = camera {
                l.camera = crate::camera::config_io::load(&p).map_err(super::CliError::input)?;
            }
            println!("{}", crate::bench::render(&l, poses, repeats));
            Ok(())
        }
    }
}
