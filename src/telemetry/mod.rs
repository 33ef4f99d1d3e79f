//! What a run records, tick by tick, and its CSV forms (pandas-ready, fixed precision, so two runs
//! of the same inputs give byte-identical files): the true and odometry poses, encoders and wheels
//! ([`Telemetry`]), and every localizer's estimate ([`EstimateLog`]). The commands of a run are
//! recorded by `control::CommandLog`; [`history::History`] keeps what the localizers were given
//! and what the camera saw, where it is asked for (the window's timeline and "what if").

pub mod history;

use std::fmt::Write as _;

use bevy::prelude::Resource;

use crate::localization::{Estimates, LocalizerId, PoseEstimate};
use crate::math::Pose2;

#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord {
    pub tick: u64,
    pub time: f64,
    pub truth: Pose2,
    pub odometry: Pose2,
    pub left_ticks: i64,
    pub right_ticks: i64,
    pub left_speed: f64,
    pub right_speed: f64,
}

#[derive(Debug, Clone, Default, Resource)]
pub struct Telemetry {
    pub records: Vec<TickRecord>,
}

pub const CSV_HEADER: &str =
    "tick,t,x,y,theta_deg,odo_x,odo_y,odo_theta_deg,left_ticks,right_ticks,left_speed,right_speed";

impl Telemetry {
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(100 * (self.records.len() + 1));
        s.push_str(CSV_HEADER);
        s.push('\n');
        for r in &self.records {
            let _ = writeln!(
                s,
                "{},{:.3},{:.6},{:.6},{:.4},{:.6},{:.6},{:.4},{},{},{:.4},{:.4}",
                r.tick,
                r.time,
                r.truth.x,
                r.truth.y,
                r.truth.theta.to_degrees(),
                r.odometry.x,
                r.odometry.y,
                r.odometry.theta.to_degrees(),
                r.left_ticks,
                r.right_ticks,
                r.left_speed,
                r.right_speed
            );
        }
        s
    }
}

/// Every localizer's estimate at every tick of a run.
#[derive(Debug, Clone, Default, Resource)]
pub struct EstimateLog {
    /// The localizers, in the roster's order.
    pub names: Vec<LocalizerId>,
    pub records: Vec<EstimateRecord>,
}

/// The estimates after one tick, in [`EstimateLog::names`]' order.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateRecord {
    pub tick: u64,
    pub time: f64,
    pub estimates: Vec<Option<PoseEstimate>>,
}

impl EstimateLog {
    /// The estimates after tick `tick` (at `time` s).
    pub fn push(&mut self, tick: u64, time: f64, estimates: &Estimates) {
        if self.names.is_empty() {
            self.names = estimates.0.iter().map(|e| e.id).collect();
        }
        self.records.push(EstimateRecord {
            tick,
            time,
            estimates: estimates.0.iter().map(|e| e.estimate).collect(),
        });
    }

    /// One row per tick: `tick,t`, then x, y, θ (deg) and whether markers corrected it (0/1) for
    /// each localizer; empty cells before its first estimate.
    pub fn to_csv(&self) -> String {
        let mut s = String::with_capacity(40 * (1 + self.names.len()) * (self.records.len() + 1));
        s.push_str("tick,t");
        for name in &self.names {
            let _ = write!(s, ",{name}_x,{name}_y,{name}_theta_deg,{name}_fix");
        }
        s.push('\n');
        for r in &self.records {
            let _ = write!(s, "{},{:.3}", r.tick, r.time);
            for est in &r.estimates {
                match est {
                    Some(p) => {
                        let _ = write!(
                            s,
                            ",{:.6},{:.6},{:.4},{}",
                            p.pose.x,
                            p.pose.y,
                            p.pose.theta.to_degrees(),
                            u8::from(p.fix)
                        );
                    }
                    None => s.push_str(",,,,"),
                }
            }
            s.push('\n');
        }
        s
    }
}
