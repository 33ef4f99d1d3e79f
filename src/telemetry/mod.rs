//! Per-tick records of a run and their CSV form (pandas-ready, fixed precision, so two runs of
//! the same inputs give byte-identical files).

use std::fmt::Write as _;

use bevy::prelude::Resource;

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
