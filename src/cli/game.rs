//! `rafsim match` and `rafsim replay`: a scenario's match headless, its summary, its JSON report,
//! trajectories, record; a recorded match played back into the same report.

use std::path::{Path, PathBuf};

use super::{CliError, CliResult, write_file};
use crate::competition::report::MatchReport;
use crate::competition::scenario::{self, Overrides, Prepared};
use crate::competition::{self, Options, Outcome, Record};
use crate::ml::MlError;
use crate::model_store::ModelStore;
use std::sync::Arc;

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
    /// The localizer the autopilot steers on (truth, odometry, analytic-ekf, ml2, ml2-ekf);
    /// with --seeds, a comma-separated list: each is a driver of the sweep.
    #[arg(long)]
    pub localizer: Option<String>,
    /// A sweep: the match for every seed (`1..50`, both ends included, or a list `1,4,9`) and
    /// every driving localizer of --localizer, one match per core; a table of every pair and
    /// the mean and spread over seeds, and with --csv one row per pair.
    #[arg(long)]
    pub seeds: Option<String>,
    /// The sweep's rows as CSV (seed, localizer, score, max_score, run_time, total_time,
    /// attempts, parts_in_outgoing, passed, and each localizer's mean errors in mm and deg).
    #[arg(long, requires = "seeds")]
    pub csv: Option<PathBuf>,
    /// This machine's share of the sweep's pairs: K/N (every N-th pair from the K-th). Without
    /// it, a Slurm array task or a Kubernetes Indexed Job says (docs/scale-out.md).
    #[arg(long, requires = "seeds")]
    pub shard: Option<String>,
    /// Join these shards' CSVs into --csv (the unsharded file, byte for byte) instead of
    /// playing: the same scenario, --seeds and --localizer as the shards were given.
    #[arg(long, requires = "csv", num_args = 1..)]
    pub merge: Vec<PathBuf>,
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
    #[command(flatten)]
    pub bridge: BridgeArgs,
}

/// `--bridge` and its settings (`rafsim match` and `rafsim play`).
#[derive(clap::Args, Debug, Default)]
pub struct BridgeArgs {
    /// Your own program drives the robot instead of the autopilot, over the robot bridge's
    /// JSON lines (docs/formats.md): `stdio` starts the program given after `--` and talks over
    /// its stdin and stdout; `tcp:HOST:PORT` waits for it to connect. Lock-step: the
    /// simulation waits for each answer (with `rafsim match --speed`: real time, the last
    /// command holding).
    #[arg(long, value_name = "stdio|tcp:HOST:PORT")]
    pub bridge: Option<String>,
    /// The bridge's control period (s): a `sense` message and a command every period. The
    /// scenario's `control_period` when not given, else 0.04.
    #[arg(long, requires = "bridge")]
    pub control_period: Option<f64>,
    /// How long the bridge waits for each answer (s); past it the run ends (exit 1).
    #[arg(long, requires = "bridge", default_value_t = 10.0)]
    pub bridge_timeout: f64,
    /// The program `--bridge stdio` starts, and its arguments.
    #[arg(last = true, value_name = "PROGRAM")]
    pub program: Vec<String>,
}

impl BridgeArgs {
    /// The controller `--bridge` names (driving every attempt), if it names one.
    /// `real_time`: the run is paced (`--speed`), so the bridge does not wait for answers.
    /// `scenario_period`: the scenario's control period, which `--control-period` overrides.
    pub fn controller(
        &self,
        real_time: bool,
        scenario_period: Option<f64>,
    ) -> Result<Option<crate::control::ControllerSetup>, CliError> {
        use crate::bridge::{BridgeOptions, BridgeSetup, LinkSpec};
        let Some(spec) = &self.bridge else {
            if !self.program.is_empty() {
                return Err(CliError::input(format!(
                    "`{}` after `--`: a program to drive goes with --bridge stdio",
                    self.program.join(" ")
                )));
            }
            return Ok(None);
        };
        let link = LinkSpec::parse(spec, &self.program).map_err(CliError::input)?;
        let mut options = BridgeOptions::new(link);
        if let Some(p) = self.control_period.or(scenario_period) {
            options.period = p;
        }
        options.timeout = self.bridge_timeout;
        options.real_time = real_time;
        options.check().map_err(CliError::input)?;
        Ok(Some(crate::control::ControllerSetup::Custom(Arc::new(
            BridgeSetup::new(options),
        ))))
    }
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
    if a.seeds.is_some() {
        if a.bridge.bridge.is_some() {
            return Err(CliError::input(
                "--bridge plays one match: not with --seeds",
            ));
        }
        return run_sweep(a);
    }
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
            let server = crate::competition::udp::UdpFactory::bind(addr)
                .map_err(|e| CliError::input(format!("--factory-udp {addr}: {e}")))?;
            if let Ok(at) = server.local_addr() {
                println!("factory server on udp://{at}");
            }
            Some(server)
        }
        None => None,
    };
    let controller = a
        .bridge
        .controller(a.speed.is_some(), prep.scenario.control_period)?;
    let bridged = controller.is_some();
    let outcome = play(
        &prep,
        udp,
        a.speed,
        a.trajectories.is_some(),
        None,
        controller,
    )?;
    if bridged {
        bridge_summary(&outcome.report);
    }
    let failed = outcome
        .report
        .attempts
        .iter()
        .find_map(|t| t.program.as_ref()?.failure.clone());
    let finished = finish(
        &outcome,
        a.report.as_deref(),
        a.trajectories.as_deref(),
        a.record.as_deref(),
    );
    match failed {
        // The report and the record are written: they say what the program did.
        Some(why) => Err(CliError::failed(format!("bridge: {why}"))),
        None => finished,
    }
}

/// What the program did, per attempt.
fn bridge_summary(r: &MatchReport) {
    for (k, p) in r
        .attempts
        .iter()
        .enumerate()
        .filter_map(|(k, a)| Some((k, a.program.as_ref()?)))
    {
        println!(
            "  attempt {}: {} {} over {}: {} periods{}, round trip {:.2} ms mean, {:.2} ms max, {} clamped{}",
            k + 1,
            if p.name.is_empty() {
                "(no name)"
            } else {
                &p.name
            },
            p.version,
            p.link,
            p.periods,
            if p.real_time {
                format!(" in real time ({} passed waiting for an answer)", p.late)
            } else {
                " lock-step".into()
            },
            p.round_trip_ms_mean,
            p.round_trip_ms_max,
            p.clamped,
            p.failure
                .as_ref()
                .map_or(String::new(), |f| format!("; failed: {f}"))
        );
    }
}

/// `rafsim match SCENARIO --seeds … [--localizer A,B] [--csv F] [--shard K/N | --merge …]`.
fn run_sweep(a: MatchArgs) -> CliResult {
    use crate::competition::sweep::shard_of;
    let sweep = sweep_of(&a)?;
    if !a.merge.is_empty() {
        return merge_shards(&sweep, &a);
    }
    let shard = super::shard::resolve(a.shard.as_deref(), &|k| std::env::var(k).ok())?;
    let pairs = shard_of(&sweep.pairs(), shard);
    if shard.1 > 1 {
        eprintln!(
            "shard {}/{}: {} of {} pairs",
            shard.0,
            shard.1,
            pairs.len(),
            sweep.seeds.len() * sweep.localizers.len()
        );
    }
    let model = sweep_model(&sweep, &pairs)?;
    let started = std::time::Instant::now();
    let rows = play_pairs(&sweep, &pairs, model)?;
    print!("{}", sweep.table(&rows));
    println!(
        "{} matches in {:.1} s on {} threads",
        rows.len(),
        started.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    if let Some(out) = &a.csv {
        write_file(out, sweep.csv(&rows).as_bytes())?;
    }
    let failed = rows.iter().filter(|r| !r.passed).count();
    if failed > 0 {
        return Err(CliError::failed(format!(
            "expectations failed in {failed} of {} matches",
            rows.len()
        )));
    }
    Ok(())
}

/// The sweep the arguments ask for (one match's flags refused), over the scenario's own driver
/// unless `--localizer` names others.
fn sweep_of(a: &MatchArgs) -> Result<crate::competition::sweep::Sweep, CliError> {
    use crate::competition::sweep::{Sweep, parse_seeds};
    for (given, flag) in [
        (a.report.is_some(), "--report"),
        (a.trajectories.is_some(), "--trajectories"),
        (a.record.is_some(), "--record"),
        (a.factory_udp.is_some(), "--factory-udp"),
        (a.speed.is_some(), "--speed"),
        (a.seed.is_some(), "--seed"),
    ] {
        if given {
            return Err(CliError::input(format!(
                "{flag} is for one match; a sweep (--seeds) writes --csv"
            )));
        }
    }
    let seeds = parse_seeds(a.seeds.as_deref().unwrap_or("")).map_err(CliError::input)?;
    let base = Overrides {
        round: a.round,
        time_limit: a.time_limit,
        ..Default::default()
    };
    let localizers: Vec<String> = match &a.localizer {
        Some(l) => l.split(',').map(|s| s.trim().to_string()).collect(),
        None => vec![
            scenario::load(&a.scenario, &base)
                .map_err(CliError::input)?
                .scenario
                .driver,
        ],
    };
    Sweep::new(&a.scenario, base, seeds, localizers).map_err(CliError::input)
}

/// `--merge`: the shards' CSVs joined into `--csv`.
fn merge_shards(sweep: &crate::competition::sweep::Sweep, a: &MatchArgs) -> CliResult {
    let mut shards = Vec::new();
    for p in &a.merge {
        let text = std::fs::read_to_string(p)
            .map_err(|e| CliError::input(crate::io::FileError::io(p, &e)))?;
        shards.push((p.display().to_string(), text));
    }
    let merged = sweep.merge(&shards).map_err(CliError::input)?;
    if let Some(out) = &a.csv {
        write_file(out, merged.as_bytes())?;
        println!(
            "{}: {} pairs from {} shards",
            out.display(),
            merged.lines().count() - 1,
            shards.len()
        );
    }
    Ok(())
}

/// The default ML model, made (or read) once before the matches share it: a pair needs it
/// when one of its localizers does, and the sweep's columns are every pair's localizers.
fn sweep_model(
    sweep: &crate::competition::sweep::Sweep,
    pairs: &[(u64, String)],
) -> Result<Option<Arc<crate::ml::model::Model>>, CliError> {
    let log = |s: &str| eprintln!("{s}");
    Ok(match pairs.first() {
        Some((s, l)) if sweep.columns.iter().any(|c| c.needs_model()) => {
            let prep = sweep.prepare(*s, l).map_err(CliError::input)?;
            let m = ModelStore::user()
                .default_ml2(&prep.level, &log)
                .map_err(|e| CliError::failed(e.to_string()))?;
            Some(Arc::new(m))
        }
        _ => None,
    })
}

/// Every pair's match, one per core, in the pairs' order.
fn play_pairs(
    sweep: &crate::competition::sweep::Sweep,
    pairs: &[(u64, String)],
    model: Option<Arc<crate::ml::model::Model>>,
) -> Result<Vec<crate::competition::sweep::Row>, CliError> {
    let default_model = || {
        model
            .clone()
            .ok_or_else(|| MlError::NoModel("no pair of the sweep needs an ML model".into()))
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let play_one =
        |(seed, loc): &(u64, String)| -> Result<crate::competition::sweep::Row, CliError> {
            let prep = sweep.prepare(*seed, loc).map_err(CliError::input)?;
            let specs = competition::localizer_specs(&prep, default_model)
                .map_err(|e| CliError::failed(e.to_string()))?;
            let outcome = competition::play(&prep, &specs, &Options::default(), |_| {});
            let row = sweep.row(*seed, loc, &outcome.report);
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            eprintln!(
                "[{n}/{}] seed {seed}, {loc}: {}/{} in {:.2} s",
                pairs.len(),
                row.score,
                row.max_score,
                row.run_time
            );
            Ok(row)
        };
    #[cfg(not(target_arch = "wasm32"))]
    let rows: Vec<_> = {
        use rayon::prelude::*;
        pairs.par_iter().map(play_one).collect()
    };
    #[cfg(target_arch = "wasm32")]
    let rows: Vec<_> = pairs.iter().map(play_one).collect();
    rows.into_iter().collect()
}

pub fn run_replay(a: ReplayArgs) -> CliResult {
    let rec = competition::read_record(&a.record).map_err(CliError::input)?;
    let prep = competition::prepare_replay(&rec).map_err(CliError::input)?;
    let outcome = play(
        &prep,
        None,
        None,
        a.trajectories.is_some(),
        Some(&rec),
        None,
    )?;
    finish(
        &outcome,
        a.report.as_deref(),
        a.trajectories.as_deref(),
        None,
    )
}

fn play(
    prep: &Prepared,
    udp: Option<crate::competition::udp::UdpFactory>,
    speed: Option<f64>,
    trajectories: bool,
    replay: Option<&Record>,
    controller: Option<crate::control::ControllerSetup>,
) -> Result<Outcome, CliError> {
    let log = |s: &str| eprintln!("{s}");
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
    let specs = competition::localizer_specs(prep, || {
        ModelStore::user()
            .default_ml2(&prep.level, &log)
            .map(Arc::new)
    })
    .map_err(|e| CliError::failed(e.to_string()))?;
    let started = std::time::Instant::now();
    let outcome = competition::play(
        prep,
        &specs,
        &Options {
            speed,
            progress: &progress,
            trajectories,
            replay,
            controller,
        },
        |app| {
            if let Some(u) = udp {
                app.insert_resource(u);
            }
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
    let driver = if r.attempts.iter().any(|a| a.program.is_some()) {
        "driven by a program over the bridge".to_string()
    } else {
        format!("driven on {}", s.driver)
    };
    println!("{} — round {}, seed {}, {driver}", s.name, s.round, s.seed);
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
        let best = outcome.report.best_attempt;
        competition::write_tum(dir, &outcome.trajectories[best]).map_err(CliError::failed)?;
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
