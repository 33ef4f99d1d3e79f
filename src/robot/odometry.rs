//! Wheel encoders and the odometry model.
//!
//! The encoders count the wheels' own rotation (what the motors did), not the body's motion, so a
//! robot pushing against a wall keeps counting while it stands still: wheel slip, as on the real
//! robot. The odometry integrates the counts with the radii it believes (scale errors) and a seeded
//! random slip per tick.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{RobotConfig, WheelState};
use crate::math::{Pose2, wrap_angle};

/// Quadrature encoder counts of both wheels.
#[derive(Debug, Clone, Default)]
pub struct Encoders {
    /// Wheel angle (rad) integrated from the wheel speeds.
    left_angle: f64,
    right_angle: f64,
    pub left_ticks: i64,
    pub right_ticks: i64,
}

impl Encoders {
    /// Integrates one tick of wheel rotation and updates the counts.
    pub fn step(&mut self, wheels: &WheelState, cfg: &RobotConfig, dt: f64) {
        self.left_angle += wheels.left / cfg.wheel_radius * dt;
        self.right_angle += wheels.right / cfg.wheel_radius * dt;
        let per_rad = f64::from(cfg.encoder_ppr) / std::f64::consts::TAU;
        self.left_ticks = (self.left_angle * per_rad).floor() as i64;
        self.right_ticks = (self.right_angle * per_rad).floor() as i64;
    }
}

/// Dead reckoning from encoder counts.
#[derive(Debug, Clone, bevy::prelude::Resource)]
pub struct Odometry {
    pub pose: Pose2,
    /// The last update's increment: distance (m) and turn (rad).
    pub last_increment: (f64, f64),
    last_left: i64,
    last_right: i64,
    rng: ChaCha8Rng,
}

impl Odometry {
    /// Starts at `pose` with the encoders at zero; `seed` drives the slip noise.
    pub fn new(pose: Pose2, seed: u64) -> Self {
        Self {
            pose,
            last_increment: (0.0, 0.0),
            last_left: 0,
            last_right: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Integrates the counts since the last call. Returns the increment (distance, turn).
    pub fn update(&mut self, enc: &Encoders, cfg: &RobotConfig) -> (f64, f64) {
        let per_tick = std::f64::consts::TAU * cfg.wheel_radius / f64::from(cfg.encoder_ppr);
        let dl_ticks = enc.left_ticks - self.last_left;
        let dr_ticks = enc.right_ticks - self.last_right;
        self.last_left = enc.left_ticks;
        self.last_right = enc.right_ticks;
        let noise = &cfg.odometry;
        let mut slip = |d: f64| {
            if noise.slip_sigma > 0.0 && d != 0.0 {
                // Normal::new only fails for a negative or NaN sigma, which validate() rejects.
                let n = Normal::new(0.0, noise.slip_sigma).map_or(0.0, |n| n.sample(&mut self.rng));
                d * (1.0 + n)
            } else {
                d
            }
        };
        let dl = slip(dl_ticks as f64 * per_tick * noise.left_scale);
        let dr = slip(dr_ticks as f64 * per_tick * noise.right_scale);
        let ds = (dl + dr) / 2.0;
        let dtheta = (dr - dl) / cfg.track;
        let mid = self.pose.theta + dtheta / 2.0;
        self.pose.x += ds * mid.cos();
        self.pose.y += ds * mid.sin();
        self.pose.theta = wrap_angle(self.pose.theta + dtheta);
        self.last_increment = (ds, dtheta);
        (ds, dtheta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_counts_give_straight_odometry() {
        let mut cfg = RobotConfig::default();
        cfg.odometry.slip_sigma = 0.0;
        let mut enc = Encoders::default();
        let mut odo = Odometry::new(Pose2::default(), 1);
        let wheels = WheelState {
            left: 0.5,
            right: 0.5,
        };
        for _ in 0..200 {
            enc.step(&wheels, &cfg, 0.01);
            odo.update(&enc, &cfg);
        }
        // 1 m of wheel travel, quantised to one count (0.57 mm).
        assert!((odo.pose.x - 1.0).abs() < 0.0006, "{:?}", odo.pose);
        assert!(odo.pose.y.abs() < 1e-12 && odo.pose.theta.abs() < 1e-12);
        assert_eq!(
            enc.left_ticks,
            (360.0 / (std::f64::consts::TAU * 0.0325)) as i64
        );
    }

    #[test]
    fn slip_noise_is_seeded() {
        let cfg = RobotConfig::default();
        let run = |seed| {
            let mut enc = Encoders::default();
            let mut odo = Odometry::new(Pose2::default(), seed);
            let wheels = WheelState {
                left: 0.4,
                right: 0.6,
            };
            for _ in 0..300 {
                enc.step(&wheels, &cfg, 0.01);
                odo.update(&enc, &cfg);
            }
            odo.pose
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }
}
