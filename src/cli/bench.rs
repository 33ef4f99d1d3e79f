//! `rafsim bench`: benchmarks with a baseline run side by side.

use std::path::PathBuf;

use super::{CliResult, load_level};
use crate::lab::sklearn::{BenchError, Fitted};
use crate::model_store::ModelStore;

#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// RF (approach 1) training and response time on a dataset, beside scikit-learn's
    /// RandomForestRegressor (n_jobs = 2) on the same split of the same CSV, when python3 with
    /// scikit-learn is installed (`benches/sklearn_fit.py`).
    Rf {
        /// A dataset folder with images.csv (kind A or B).
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// MLP (approach 1) training and response time on a dataset, beside scikit-learn's
    /// MLPRegressor (its defaults, inputs and target standardised) on the same split.
    Mlp {
        /// A dataset folder with images.csv (kind A or B).
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Skip scikit-learn (it takes far longer than ours on a large dataset).
        #[arg(long)]
        no_sklearn: bool,
    },
    /// Detector parity and speed on the parity set and on the frames a match takes: every
    /// backend built in, side by side, on one core.
    Vision {
        #[arg(long, default_value = "levels/robotatfactory4.ron")]
        level: PathBuf,
        /// Frames per imaging condition (6 conditions).
        #[arg(long, default_value_t = 90)]
        per_condition: usize,
        /// The match whose frames are the second set (its first attempt, as the sim rendered
        /// them).
        #[arg(long, default_value = "levels/scenarios/round3_analytic.ron")]
        scenario: PathBuf,
        /// Every how many camera frames of the match one is kept (0: no match frames).
        #[arg(long, default_value_t = 10)]
        every: usize,
    },
    /// Headless match speed: simulated seconds per wall second of a scenario's first attempt
    /// with every localizer on, beside the same run with the camera off; where the time goes.
    Match {
        #[arg(long, default_value = "levels/scenarios/round3_analytic.ron")]
        scenario: PathBuf,
        /// Simulated seconds to run (the robot stands once the round is done; the camera,
        /// detector and localizers keep working).
        #[arg(long, default_value_t = 120.0)]
        secs: f64,
    },
    /// The robot bridge's cost per control period: the scenario's first attempt driven by a
    /// program over `--bridge stdio` (rafsim itself, answering at once) beside the same
    /// commands from an in-process controller; without the camera, and with its frames sent.
    Bridge {
        #[arg(long, default_value = "levels/scenarios/round1_analytic.ron")]
        scenario: PathBuf,
        /// Simulated seconds of each run.
        #[arg(long, default_value_t = 20.0)]
        secs: f64,
        /// Runs of each kind, alternated; the best counts.
        #[arg(long, default_value_t = 3)]
        rounds: u32,
    },
    /// `bench bridge`'s other end (not for people): answers every sense at once.
    #[command(hide = true)]
    BridgePeer {
        #[arg(long)]
        frames: bool,
    },
    /// Soak: the scenario's match played `runs` times in one app (each a restart), with the
    /// process's resident memory after each; memory must stay flat.
    Soak {
        #[arg(long, default_value = "levels/scenarios/round1_analytic.ron")]
        scenario: PathBuf,
        #[arg(long, default_value_t = 20)]
        runs: u32,
        /// Each run's time limit (s).
        #[arg(long, default_value_t = 5.0)]
        secs: f64,
    },
    /// Render time per frame, one core, beside the reference ray caster on the same views: the
    /// median over poses across the field, and over the frames a match takes (every 10th frame
    /// of the scenario's first attempt).
    Render {
        /// The match whose frames are the second pose set; its level is the one rendered.
        #[arg(long, default_value = "levels/scenarios/round3_analytic.ron")]
        scenario: PathBuf,
        /// Camera config instead of the level's (the match's frames are taken with the level's
        /// camera's poses, rendered with this one).
        #[arg(long)]
        camera: Option<PathBuf>,
        /// Poses across the field.
        #[arg(long, default_value_t = 120)]
        poses: usize,
        /// Every how many camera frames of the match one is kept (0: no match frames).
        #[arg(long, default_value_t = 10)]
        every: usize,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
}

pub fn run(c: BenchCommand) -> CliResult {
    let log = |s: &str| eprintln!("{s}");
    match c {
        BenchCommand::Rf { data, seed } => fit(&data, seed, Fitted::Rf, true),
        BenchCommand::Mlp {
            data,
            seed,
            no_sklearn,
        } => fit(&data, seed, Fitted::Mlp, !no_sklearn),
        BenchCommand::Vision {
            level,
            per_condition,
            scenario,
            every,
        } => {
            let l = load_level(&level)?;
            let matches = if every > 0 {
                let prep = crate::competition::scenario::load(&scenario, &Default::default())
                    .map_err(super::CliError::input)?;
                eprintln!("playing {} for its frames...", prep.scenario.name);
                let frames =
                    crate::lab::bench::match_parity_frames(&prep, every, &ModelStore::user(), &log)
                        .map_err(|e| super::CliError::failed(e.to_string()))?;
                let what = format!("match frames ({}, every {every})", prep.scenario.name);
                Some((prep, frames, what))
            } else {
                None
            };
            let report = crate::lab::bench::vision_report(
                &l,
                per_condition,
                matches
                    .as_ref()
                    .map(|(p, f, w)| (&*p.level, f.as_slice(), w.as_str())),
            )?;
            println!("{report}");
            Ok(())
        }
        BenchCommand::Match { scenario, secs } => {
            if !(secs.is_finite() && secs > 0.0 && secs <= 3600.0) {
                return Err(super::CliError::input("--secs must be in (0, 3600]"));
            }
            let prep = crate::competition::scenario::load(&scenario, &Default::default())
                .map_err(super::CliError::input)?;
            let report = crate::lab::bench::match_speed(&prep, secs, &ModelStore::user(), &log)
                .map_err(|e| super::CliError::failed(e.to_string()))?;
            println!("{report}");
            Ok(())
        }
        BenchCommand::Bridge {
            scenario,
            secs,
            rounds,
        } => {
            if !(secs.is_finite() && secs > 0.0 && secs <= 600.0) {
                return Err(super::CliError::input("--secs must be in (0, 600]"));
            }
            let prep = crate::competition::scenario::load(&scenario, &Default::default())
                .map_err(super::CliError::input)?;
            let report = crate::lab::bench::bridge_speed(&prep, secs, rounds.max(1))
                .map_err(super::CliError::failed)?;
            println!("{report}");
            Ok(())
        }
        BenchCommand::BridgePeer { frames } => {
            crate::bridge::peer(frames).map_err(|e| super::CliError::failed(e.to_string()))
        }
        BenchCommand::Soak {
            scenario,
            runs,
            secs,
        } => {
            let over = crate::competition::scenario::Overrides {
                time_limit: Some(secs),
                ..Default::default()
            };
            let prep = crate::competition::scenario::load(&scenario, &over)
                .map_err(super::CliError::input)?;
            let report = crate::lab::bench::soak(&prep, runs, &ModelStore::user(), &log)
                .map_err(|e| super::CliError::failed(e.to_string()))?;
            println!("{report}");
            Ok(())
        }
        BenchCommand::Render {
            scenario,
            camera,
            poses,
            every,
            repeats,
        } => {
            use crate::lab::bench::PoseSet;
            let prep = crate::competition::scenario::load(&scenario, &Default::default())
                .map_err(super::CliError::input)?;
            let mut level = (*prep.level).clone();
            if let Some(p) = camera {
                level.camera =
                    crate::camera::config_io::load(&p).map_err(super::CliError::input)?;
            }
            let mut sets = vec![PoseSet::field(&level, poses)];
            if every > 0 {
                eprintln!("playing {} for its frames...", prep.scenario.name);
                let set = PoseSet::match_frames(&prep, every, &ModelStore::user(), &log)
                    .map_err(|e| super::CliError::failed(e.to_string()))?;
                sets.push(set);
            }
            println!("{}", crate::lab::bench::render(&level, &sets, repeats));
            Ok(())
        }
    }
}

fn fit(data: &std::path::Path, seed: u64, which: Fitted, sklearn: bool) -> CliResult {
    crate::lab::sklearn::compare(data, seed, which, sklearn, &mut |line| println!("{line}"))
        .map_err(|e| match e {
            BenchError::Input(m) => super::CliError::input(m),
            BenchError::Failed(m) => super::CliError::failed(m),
        })
}
