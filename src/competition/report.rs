//! The match report (JSON, `docs/formats.md`): what a scenario's attempts did, judged, with
//! every scoring event, the parts' final state, each localizer's error, the expectations and a
//! hash of the final state. Built only from simulated quantities, never wall-clock time, so the
//! same scenario and seed give the same bytes on every run, any thread count, and in a replay.

use serde::Serialize;

use crate::competition::referee::ScoreEvent;
use crate::level::PartKind;
use crate::localization::{LocalizerId, PoseError};

/// One localizer's error over an attempt, against the true pose, every tick it had an estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LocalizerError {
    pub name: LocalizerId,
    pub samples: u64,
    pub mean_position_error_m: f64,
    pub rms_position_error_m: f64,
    pub max_position_error_m: f64,
    pub mean_heading_error_deg: f64,
    pub rms_heading_error_deg: f64,
    pub max_heading_error_deg: f64,
    /// Camera frames on which markers corrected it, over the frames taken.
    pub fix_rate: f64,
}

/// Running sums for [`LocalizerError`].
#[derive(Debug, Clone)]
pub struct ErrorSums {
    pub name: LocalizerId,
    n: u64,
    sum: f64,
    sq: f64,
    max: f64,
    hsum: f64,
    hsq: f64,
    hmax: f64,
    fixes: u64,
    frames: u64,
}

impl ErrorSums {
    pub fn new(name: LocalizerId) -> Self {
        Self {
            name,
            n: 0,
            sum: 0.0,
            sq: 0.0,
            max: 0.0,
            hsum: 0.0,
            hsq: 0.0,
            hmax: 0.0,
            fixes: 0,
            frames: 0,
        }
    }

    /// One tick's error.
    pub fn add(&mut self, e: PoseError) {
        let (position_error, heading_error_deg) = (e.position, e.heading_deg);
        self.n += 1;
        self.sum += position_error;
        self.sq += position_error * position_error;
        self.max = self.max.max(position_error);
        let h = heading_error_deg.abs();
        self.hsum += h;
        self.hsq += h * h;
        self.hmax = self.hmax.max(h);
    }

    pub fn frame(&mut self, fix: bool) {
        self.frames += 1;
        self.fixes += u64::from(fix);
    }

    pub fn finish(&self) -> LocalizerError {
        let n = self.n.max(1) as f64;
        LocalizerError {
            name: self.name,
            samples: self.n,
            mean_position_error_m: self.sum / n,
            rms_position_error_m: (self.sq / n).sqrt(),
            max_position_error_m: self.max,
            mean_heading_error_deg: self.hsum / n,
            rms_heading_error_deg: (self.hsq / n).sqrt(),
            max_heading_error_deg: self.hmax,
            fix_rate: if self.frames == 0 {
                0.0
            } else {
                self.fixes as f64 / self.frames as f64
            },
        }
    }
}

/// The robot's true pose at the end of an attempt (m, degrees CCW from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FinalPose {
    pub x: f64,
    pub y: f64,
    pub theta_deg: f64,
}

/// A part at the end of an attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartFinal {
    pub part: usize,
    pub initial: PartKind,
    pub kind: PartKind,
    pub scored: u32,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw_deg: f64,
    pub tilt_deg: f64,
    /// The slot it stands in, if any.
    pub slot: Option<String>,
    pub held: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Penalty {
    pub what: String,
    pub seconds: f64,
}

/// One attempt of the slot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttemptReport {
    pub attempt: u32,
    pub seed: u64,
    /// The incoming warehouse at the start, as the factory server reports it.
    pub incoming: String,
    pub score: u32,
    pub max_score: u32,
    /// From the clock's start to the end (s).
    pub run_time: f64,
    pub penalties: Vec<Penalty>,
    /// Run time plus penalties: what the tie-break compares.
    pub total_time: f64,
    pub parts_in_outgoing: usize,
    /// The robot's true pose at the end.
    pub robot_final: FinalPose,
    /// `MatchComplete`, `TimeLimit`, `ControllerDone`, `ControllerFailed` (the program that
    /// drove is gone: `program.failure` says why) or `TickLimit` (`none`: a report taken
    /// while the attempt was still running, e.g. by the window's `--exit-after-ticks`).
    pub end: String,
    pub ticks: u64,
    pub clock_start_tick: Option<u64>,
    pub false_start: bool,
    pub started_inside_start_area: bool,
    pub events: Vec<ScoreEvent>,
    pub parts: Vec<PartFinal>,
    pub localizers: Vec<LocalizerError>,
    /// FNV-1a of the exact final poses of the robot and the parts, their types and the score.
    pub final_state_hash: String,
    /// The external program that drove (`rafsim match --bridge`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub program: Option<crate::control::ProgramReport>,
}

/// One expectation of the scenario and whether it held.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Expectation {
    pub what: String,
    pub value: f64,
    pub held: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioInfo {
    pub name: String,
    pub file: String,
    pub level: String,
    pub round: u8,
    pub mix: Vec<PartKind>,
    pub seed: u64,
    pub driver: LocalizerId,
    pub localizers: Vec<LocalizerId>,
    pub camera: String,
    pub camera_hz: u32,
    /// Gaussian pixel noise (grey levels).
    pub noise_sigma: f32,
    pub odometry: crate::robot::OdometryNoise,
    pub detector: crate::vision::Backend,
    pub time_limit: f64,
    pub processing_delay: f64,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MatchReport {
    pub format: &'static str,
    pub version: u32,
    pub scenario: ScenarioInfo,
    /// Index of the attempt that counts (highest score, then most parts in the outgoing
    /// warehouse, then shortest total time).
    pub best_attempt: usize,
    pub score: u32,
    pub max_score: u32,
    pub total_time: f64,
    pub parts_in_outgoing: usize,
    pub attempts: Vec<AttemptReport>,
    pub expectations: Vec<Expectation>,
    pub passed: bool,
}

impl MatchReport {
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }
}

/// The attempt that counts: highest score, then most parts in the outgoing warehouse, then the
/// shortest total time, then the earliest.
pub fn best_attempt(attempts: &[AttemptReport]) -> usize {
    (0..attempts.len())
        .min_by(|&a, &b| {
            let (x, y) = (&attempts[a], &attempts[b]);
            y.score
                .cmp(&x.score)
                .then(y.parts_in_outgoing.cmp(&x.parts_in_outgoing))
                .then(x.total_time.total_cmp(&y.total_time))
                .then(a.cmp(&b))
        })
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attempt(score: u32, out: usize, time: f64) -> AttemptReport {
        AttemptReport {
            attempt: 0,
            seed: 0,
            incoming: String::new(),
            score,
            max_score: 8,
            run_time: time,
            penalties: vec![],
            total_time: time,
            parts_in_outgoing: out,
            robot_final: FinalPose {
                x: 0.0,
                y: 0.0,
                theta_deg: 0.0,
            },
            end: String::new(),
            ticks: 0,
            clock_start_tick: None,
            false_start: false,
            started_inside_start_area: true,
            events: vec![],
            parts: vec![],
            localizers: vec![],
            final_state_hash: String::new(),
            program: None,
        }
    }

    #[test]
    fn the_best_run_counts_with_the_rules_tie_breaks() {
        let a = [
            attempt(6, 2, 50.0),
            attempt(8, 4, 90.0),
            attempt(8, 4, 70.0),
        ];
        assert_eq!(best_attempt(&a), 2);
        let b = [attempt(6, 2, 50.0), attempt(6, 3, 90.0)];
        assert_eq!(best_attempt(&b), 1, "more parts out wins a tie on score");
    }
}
