//! `rafsim match` and `rafsim replay`: a scenario's match headless, its summary, its JSON report,
//! trajectories, record; a recorded match played back into the same report.

use std::path::{Path, PathBuf};

use super::{CliError, CliResult, write_file};
use crate::contest::report::MatchReport;
use crate::contest::scenario::{self, Overrides, Prepared};
use crate::contest::{self, Options, Outcome, Record};
use crate::headless_app_with;

#[derive(clap::Args, Debug)]
pub struct MatchArgs {
    /// Scenario file (RON), e.g. levels/scenarios/round3_analytic.ron.
    pub scenario: PathBuf,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Play this round (1, 2 or 3) with its usual parts.
    #[arg(long)]
    pub round: Option<u8>,
    /// The localizer the autopilot steers on (truth, odometry, analytic-ekf, ml2, ml2-ekf).
    #[arg(long)]
    pub localizer: Option<String>,
    /// The slot's time (s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Write one TUM trajectory per localizer and one for the truth into this folder.
    #[arg(long)]
    pub trajectories: Option<PathBuf>,
    /// Save the seed and every tick's command, for `rafsim replay`.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Serve the factory protocol on this UDP address while the match runs (`0`: an ephemeral
    /// port on 127.0.0.1, printed; a bare number: that port on 127.0.0.1).
    #[arg(long)]
    pub factory_udp: Option<String>,
    /// Real-time factor (1: real time); as fast as possible when absent.
    #[arg(long)]
    pub speed: Option<f64>,
}

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// A record written by `rafsim match --record`.
    pub record: PathBuf,
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[arg(long)]
    pub trajectories: Option<PathBuf>,
    /// Play it in the game window instead (with `--exit-after-ticks`, `--screenshot` and
    /// `--report` as `rafsim play` has them).
    #[arg(long)]
    pub window: bool,
    #[arg(long, requires = "window")]
    pub exit_after_ticks: Option<u64>,
    #[arg(long, requires = "window")]
    pub screenshot: Option<PathBuf>,
}

impl ReplayArgs {
    /// The window's arguments for this replay.
    pub fn play(&self) -> super::play::PlayArgs {
        super::play::PlayArgs {
            exit_after_ticks: self.exit_after_ticks,
            screenshot: self.screenshot.clone(),
            report: self.report.clone(),
            ..Default::default()
        }
    }
}

fn udp_addr(text: &str) -> Result<std::net::SocketAddr, CliError> {
    if let Ok(port) = text.parse::<u16>() {
        return Ok(std::net::SocketAddr::from(([127, 0, 0, 1], port)));
    }
    text.parse().map_err(|_| {
        CliError::input(format!(
            "--factory-udp: `{text}` is not a port or an address like 127.0.0.1:5005"
        ))
    })
}

pub fn run_match(a: MatchArgs) -> CliResult {
    let overrides = Overrides {
        seed: a.seed,
        round: a.round,
        localizer: a.localizer.clone(),
        time_limit: a.time_limit,
        ..Default::default()
    };
    if let Some(s) = a.speed
        && !(s.is_finite() && s > 0.0)
    {
        return Err(CliError::input("--speed must be a positive number"));
    }
    let prep = scenario::load(&a.scenario, &overrides).map_err(CliError::input)?;
    let udp = match &a.factory_udp {
        Some(text) => {
            let addr = udp_addr(text)?;
            let server = crate::game::udp::UdpFactory::bind(addr)
                .map_err(|e| CliError::input(format!("--factory-udp {addr}: {e}")))?;
            if let Ok(at) = server.local_addr() {
                println!("factory server on udp://{at}");
            }
            Some(server)
        }
        None => None,
    };
    let outcome = play(&prep, udp, a.speed, a.trajectories.is_some(), None)?;
    finish(
        &outcome,
        a.report.as_deref(),
        a.trajectories.as_deref(),
        a.record.as_deref(),
    )
}

pub fn run_replay(a: ReplayArgs) -> CliResult {
    let rec = contest::read_record(&a.record).map_err(CliError::input)?;
    let prep = contest::prepare_replay(&rec).map_err(CliError::input)?;
    let outcome = play(&prep, None, None, a.trajectories.is_some(), Some(&rec))?;
    finish(
        &outcome,
        a.report.as_deref(),
        a.trajectories.as_deref(),
        None,
    )
}

fn play(
    prep: &Prepared,
    udp: Option<crate::game::udp::UdpFactory>,
    speed: Option<f64>,
    trajectories: bool,
    replay: Option<&Record>,
) -> Result<Outcome, CliError> {
    let log = |s: &str| eprintln!("{s}");
    let specs =
        contest::localizer_specs(prep, &log).map_err(|e| CliError::failed(e.to_string()))?;
    let first = contest::attempt_setup(
        prep,
        &specs,
        0,
        prep.scenario.rules.time_limit,
        replay.and_then(|r| r.attempts.first()),
    );
    let mut app = headless_app_with(first, |app| {
        if let Some(u) = udp {
            app.insert_resource(u);
        }
    });
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let progress = |k: u32, t: f64, score: u32| {
        bar.set_message(format!(
            "attempt {}: {t:.1} s simulated, score {score}",
            k + 1
        ));
        bar.tick();
    };
    let started = std::time::Instant::now();
    let outcome = contest::run(
        &mut app,
        prep,
        &specs,
        &Options {
            speed,
            progress: &progress,
            trajectories,
            replay,
            log: &log,
        },
    );
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let simulated: f64 = outcome
        .report
        .attempts
        .iter()
        .map(|a| a.ticks as f64 / f64::from(crate::sim::SimConfig::default().tick_hz))
        .sum();
    summary(&outcome.report, simulated, wall);
    Ok(outcome)
}

fn summary(r: &MatchReport, simulated: f64, wall: f64) {
    let s = &r.scenario;
    println!(
        "{} — round {}, seed {}, driven on {}",
        s.name, s.round, s.seed, s.driver
    );
    for a in &r.attempts {
        println!(
            "  attempt {}: incoming {}, score {}/{} in {:.2} s{} ({} in the outgoing warehouse, {})",
            a.attempt + 1,
            a.incoming,
            a.score,
            a.max_score,
            a.run_time,
            if a.penalties.is_empty() {
                String::new()
            } else {
                format!(" + {:.1} s penalties", a.total_time - a.run_time)
            },
            a.parts_in_outgoing,
            a.end
        );
    }
    let b = &r.attempts[r.best_attempt];
    println!(
        "score {}/{} in {:.2} s (attempt {} counts); parts placed: {}",
        r.score,
        r.max_score,
        r.total_time,
        r.best_attempt + 1,
        b.events.iter().filter(|e| e.points > 0).count()
    );
    println!("  localizer       mean mm   rms mm   max mm  mean deg  fix rate");
    for l in &b.localizers {
        println!(
            "  {:<13} {:>8.1} {:>8.1} {:>8.1} {:>9.2} {:>8.0}%",
            l.name,
            1000.0 * l.mean_position_error_m,
            1000.0 * l.rms_position_error_m,
            1000.0 * l.max_position_error_m,
            l.mean_heading_error_deg,
            100.0 * l.fix_rate
        );
    }
    for e in &r.expectations {
        println!(
            "  {} {} (got {:.4})",
            if e.held { "ok  " } else { "FAIL" },
            e.what,
            e.value
        );
    }
    if wall > 0.0 {
        println!(
            "simulated {simulated:.1} s in {wall:.1} s ({:.1}x real time)",
            simulated / wall
        );
    }
}

fn finish(
    outcome: &Outcome,
    report: Option<&Path>,
    trajectories: Option<&Path>,
    record: Option<&Path>,
) -> CliResult {
    if let Some(path) = report {
        write_file(path, outcome.report.to_json().as_bytes())?;
    }
    if let Some(dir) = trajectories {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::failed(format!("{}: {e}", dir.display())))?;
        let best = outcome.report.best_attempt;
        for (name, poses) in &outcome.trajectories[best] {
            write_file(
                &dir.join(format!("{name}.tum")),
                contest::tum(poses).as_bytes(),
            )?;
        }
    }
    if let Some(path) = record {
        let text = serde_json::to_string(&outcome.record)
            .map_err(|e| CliError::failed(format!("record: {e}")))?;
        write_file(path, text.as_bytes())?;
    }
    if outcome.report.passed {
        Ok(())
    } else {
        let failed: Vec<&str> = outcome
            .report
            .expectations
            .iter()
            .filter(|e| !e.held)
            .map(|e| e.what.as_str())
            .collect();
        Err(CliError::failed(format!(
            "expectations failed: {}",
            failed.join("; ")
        )))
    }
}
