//! A sweep: one scenario's match for every (seed, driving localizer) pair, each exactly the
//! match `rafsim match SCENARIO --seed s --localizer L` plays, gathered into one table and one
//! CSV row per pair. What a class or a team uses to compare localizers on the competition's own
//! task over many seeds instead of one.
//!
//! Pairs run one match per core (rayon, native only; on wasm32 one after another): a match is
//! deterministic whatever the threads, so a row does not depend on which core played it or on
//! the shard it fell in. `--shard K/N` plays every N-th pair from the K-th; [`merge`] joins the
//! shards' CSVs into the unsharded file, byte for byte, and checks that every pair is there once.

use std::fmt::Write as _;
use std::path::Path;

use super::report::MatchReport;
use super::scenario::{self, Overrides, Prepared};
use crate::io::FileError;
use crate::localization::LocalizerId;

/// What a sweep plays: the scenario's text, the seeds and the driving localizers.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The scenario with the other overrides (round, time limit) applied to every pair.
    pub text: String,
    pub path: std::path::PathBuf,
    pub base: Overrides,
    pub seeds: Vec<u64>,
    pub localizers: Vec<String>,
    /// Every localizer whose error a row reports, in the roster's order.
    pub columns: Vec<LocalizerId>,
}

/// One pair's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub seed: u64,
    pub localizer: String,
    pub score: u32,
    pub max_score: u32,
    pub run_time: f64,
    pub total_time: f64,
    pub attempts: usize,
    pub parts_in_outgoing: usize,
    pub passed: bool,
    /// Mean position (mm) and heading (deg) error of each of [`Sweep::columns`] in the attempt
    /// that counts, `None` where that localizer did not run.
    pub errors: Vec<Option<(f64, f64)>>,
}

/// Seeds as `A..B` (both ends included), `A`, or a comma-separated list of either.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    let bad = |p: &str| format!("--seeds: `{p}` is not a seed or a range A..B (e.g. 1..50)");
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim) {
        if let Some((a, b)) = part.split_once("..") {
            let a: u64 = a.trim().parse().map_err(|_| bad(part))?;
            let b: u64 = b
                .trim()
                .trim_start_matches('=')
                .parse()
                .map_err(|_| bad(part))?;
            if b < a || b - a >= 100_000 {
                return Err(format!(
                    "--seeds: `{part}` must run upwards, at most 100000 seeds"
                ));
            }
            out.extend(a..=b);
        } else {
            out.push(part.parse().map_err(|_| bad(part))?);
        }
    }
    let mut seen = std::collections::HashSet::new();
    if let Some(d) = out.iter().find(|s| !seen.insert(**s)) {
        return Err(format!("--seeds: seed {d} is given twice"));
    }
    Ok(out)
}

impl Sweep {
    /// Checks every pair's overrides against the scenario (an unknown localizer is an error
    /// here, before anything runs).
    pub fn new(
        path: &Path,
        base: Overrides,
        seeds: Vec<u64>,
        localizers: Vec<String>,
    ) -> Result<Self, FileError> {
        let text = std::fs::read_to_string(path).map_err(|e| FileError::io(path, &e))?;
        let mut columns: Vec<LocalizerId> = Vec::new();
        for l in &localizers {
            let prep = scenario::prepare(&text, path, &Self::overrides_of(&base, 0, l))?;
            // The truth has no error of its own: the report leaves it out.
            for &n in &prep.localizers {
                if n != LocalizerId::Truth && !columns.contains(&n) {
                    columns.push(n);
                }
            }
        }
        columns.sort();
        Ok(Self {
            text,
            path: path.to_path_buf(),
            base,
            seeds,
            localizers,
            columns,
        })
    }

    fn overrides_of(base: &Overrides, seed: u64, localizer: &str) -> Overrides {
        Overrides {
            seed: Some(seed),
            localizer: Some(localizer.to_string()),
            ..base.clone()
        }
    }

    /// Every pair, seeds outermost, in the order of the rows of the unsharded CSV.
    pub fn pairs(&self) -> Vec<(u64, String)> {
        self.seeds
            .iter()
            .flat_map(|&s| self.localizers.iter().map(move |l| (s, l.clone())))
            .collect()
    }

    /// A pair's scenario, as `rafsim match --seed s --localizer L` prepares it.
    pub fn prepare(&self, seed: u64, localizer: &str) -> Result<Prepared, FileError> {
        scenario::prepare(
            &self.text,
            &self.path,
            &Self::overrides_of(&self.base, seed, localizer),
        )
    }

    /// The row of a pair's report.
    pub fn row(&self, seed: u64, localizer: &str, r: &MatchReport) -> Row {
        let best = &r.attempts[r.best_attempt];
        Row {
            seed,
            localizer: localizer.to_string(),
            score: r.score,
            max_score: r.max_score,
            run_time: best.run_time,
            total_time: r.total_time,
            attempts: r.attempts.len(),
            parts_in_outgoing: r.parts_in_outgoing,
            passed: r.passed,
            errors: self
                .columns
                .iter()
                .map(|c| {
                    best.localizers
                        .iter()
                        .find(|l| l.name == *c)
                        .map(|l| (1000.0 * l.mean_position_error_m, l.mean_heading_error_deg))
                })
                .collect(),
        }
    }

    /// The CSV's header line.
    pub fn header(&self) -> String {
        let mut h = String::from(
            "seed,localizer,score,max_score,run_time,total_time,attempts,parts_in_outgoing,passed",
        );
        for c in &self.columns {
            let _ = write!(h, ",{c}_mean_mm,{c}_mean_deg");
        }
        h
    }

    /// The CSV: the header and one line per row, in the rows' order.
    pub fn csv(&self, rows: &[Row]) -> String {
        let mut out = self.header();
        out.push('\n');
        for r in rows {
            let _ = write!(
                out,
                "{},{},{},{},{:.3},{:.3},{},{},{}",
                r.seed,
                r.localizer,
                r.score,
                r.max_score,
                r.run_time,
                r.total_time,
                r.attempts,
                r.parts_in_outgoing,
                r.passed
            );
            for e in &r.errors {
                match e {
                    Some((mm, deg)) => {
                        let _ = write!(out, ",{mm:.3},{deg:.4}");
                    }
                    None => out.push_str(",,"),
                }
            }
            out.push('\n');
        }
        out
    }

    /// Shards' CSVs (`(file, text)`) joined into the unsharded CSV: every pair exactly once,
    /// under this sweep's header.
    pub fn merge(&self, shards: &[(String, String)]) -> Result<String, String> {
        let header = self.header();
        let pairs = self.pairs();
        let mut lines: Vec<Option<String>> = vec![None; pairs.len()];
        for (name, text) in shards {
            let mut it = text.lines();
            if it.next() != Some(header.as_str()) {
                return Err(format!(
                    "{name}:1: not this sweep's header (another scenario or localizer list?)"
                ));
            }
            for (n, line) in it.enumerate() {
                let mut f = line.splitn(3, ',');
                let (seed, loc) = (f.next().unwrap_or(""), f.next().unwrap_or(""));
                let at = pairs
                    .iter()
                    .position(|(s, l)| s.to_string() == seed && l == loc)
                    .ok_or_else(|| {
                        format!("{name}:{}: seed `{seed}`, localizer `{loc}` is not a pair of this sweep", n + 2)
                    })?;
                if lines[at].replace(line.to_string()).is_some() {
                    return Err(format!(
                        "{name}:{}: seed {seed}, localizer {loc} is in two shards",
                        n + 2
                    ));
                }
            }
        }
        let missing: Vec<String> = pairs
            .iter()
            .zip(&lines)
            .filter(|(_, l)| l.is_none())
            .map(|((s, l), _)| format!("{s}/{l}"))
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "{} pairs in no shard (seed/localizer): {}",
                missing.len(),
                missing.join(", ")
            ));
        }
        let mut out = header;
        out.push('\n');
        for l in lines.into_iter().flatten() {
            out += &l;
            out.push('\n');
        }
        Ok(out)
    }

    /// The table a person reads: a line per pair, then per driving localizer the mean and
    /// spread (sample standard deviation) over its seeds.
    pub fn table(&self, rows: &[Row]) -> String {
        let mut out = String::new();
        let _ = write!(
            out,
            "{:>6}  {:<13} {:>7} {:>9}",
            "seed", "driver", "score", "run s"
        );
        for c in &self.columns {
            let _ = write!(out, " {:>13}", format!("{c} mm"));
        }
        out.push('\n');
        for r in rows {
            let _ = write!(
                out,
                "{:>6}  {:<13} {:>7} {:>9.2}",
                r.seed,
                r.localizer,
                format!("{}/{}", r.score, r.max_score),
                r.run_time
            );
            for e in &r.errors {
                match e {
                    Some((mm, _)) => {
                        let _ = write!(out, " {mm:>13.1}");
                    }
                    None => {
                        let _ = write!(out, " {:>13}", "-");
                    }
                }
            }
            out.push('\n');
        }
        out += "over seeds (mean ± sd):\n";
        for l in &self.localizers {
            let mine: Vec<&Row> = rows.iter().filter(|r| &r.localizer == l).collect();
            if mine.is_empty() {
                continue;
            }
            let at_max = mine.iter().filter(|r| r.score == r.max_score).count();
            let _ = write!(
                out,
                "  {:<13} {} seeds, score {}, run {} s, at the maximum {at_max}/{}",
                l,
                mine.len(),
                mean_sd(mine.iter().map(|r| f64::from(r.score)), 2),
                mean_sd(mine.iter().map(|r| r.run_time), 2),
                mine.len()
            );
            for (i, c) in self.columns.iter().enumerate() {
                let v: Vec<f64> = mine
                    .iter()
                    .filter_map(|r| r.errors[i].map(|e| e.0))
                    .collect();
                if !v.is_empty() {
                    let _ = write!(out, ", {c} {} mm", mean_sd(v.into_iter(), 1));
                }
            }
            out.push('\n');
        }
        out
    }
}

fn mean_sd(v: impl Iterator<Item = f64>, places: usize) -> String {
    let v: Vec<f64> = v.collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = if v.len() > 1 {
        (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    format!("{mean:.places$} ± {sd:.places$}")
}

/// The pairs of shard `k` of `n` (1-based): every n-th from the k-th.
pub fn shard_of<T: Clone>(all: &[T], (k, n): (u32, u32)) -> Vec<T> {
    all.iter()
        .enumerate()
        .filter(|(i, _)| *i as u32 % n == k - 1)
        .map(|(_, p)| p.clone())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_as_ranges_and_lists() {
        assert_eq!(parse_seeds("1..4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_seeds("7, 2..3,10").unwrap(), vec![7, 2, 3, 10]);
        assert_eq!(parse_seeds("5..=6").unwrap(), vec![5, 6]);
        assert!(parse_seeds("4..1").unwrap_err().contains("upwards"));
        assert!(parse_seeds("1..x").unwrap_err().contains("`1..x`"));
        assert!(parse_seeds("1,1").unwrap_err().contains("twice"));
        assert!(parse_seeds("").is_err());
    }

    #[test]
    fn shards_cover_every_pair_once() {
        let all: Vec<u32> = (0..11).collect();
        let mut got: Vec<u32> = (1..=3).flat_map(|k| shard_of(&all, (k, 3))).collect();
        got.sort();
        assert_eq!(got, all);
        assert_eq!(shard_of(&all, (2, 3)), vec![1, 4, 7, 10]);
    }
}
