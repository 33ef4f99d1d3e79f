//! Wheel encoders and the odometry model.
//!
//! The encoders count the wheels' own rotation (what the motors did), not the body's motion, so a
//! robot pushing against a wall keeps counting while it stands still: wheel slip, as on the real
//! robot. The odometry integrates the counts with the radii and track it believes (the systematic
//! errors of [`super::OdometryNoise`]: wheel scales, unequal diameters, the track) and a seeded
//! random slip per wheel and per turn each tick.

use crate::math::det::DetMath;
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
        let (left, right) = noise.wheel_factors();
        let dl = slip(dl_ticks as f64 * per_tick * left);
        let dr = slip(dr_ticks as f64 * per_tick * right);
        let ds = (dl + dr) / 2.0;
        // The odometry's track is the nominal one, E_b times narrower than the true.
        let mut dtheta = (dr - dl) / cfg.track * noise.track_scale;
        if noise.turn_slip_sigma > 0.0 && dtheta != 0.0 {
            let n =
                Normal::new(0.0, noise.turn_slip_sigma).map_or(0.0, |n| n.sample(&mut self.rng));
            dtheta *= 1.0 + n;
        }
        let mid = self.pose.theta + dtheta / 2.0;
        self.pose.x += ds * mid.det_cos();
        self.pose.y += ds * mid.det_sin();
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
        let cfg = RobotConfig {
            odometry: super::super::OdometryNoise::none(),
            ..RobotConfig::default()
        };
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

    /// Drives `legs` of (left, right) wheel rim speeds for so many ticks of 10 ms, returns the
    /// odometry's pose.
    fn drive(noise: super::super::OdometryNoise, legs: &[(f64, f64, usize)]) -> Pose2 {
        let cfg = RobotConfig {
            odometry: noise,
            ..RobotConfig::default()
        };
        let mut enc = Encoders::default();
        let mut odo = Odometry::new(Pose2::default(), 3);
        for &(left, right, ticks) in legs {
            for _ in 0..ticks {
                enc.step(&WheelState { left, right }, &cfg, 0.01);
                odo.update(&enc, &cfg);
            }
        }
        odo.pose
    }

    #[test]
    fn unequal_wheels_curve_a_straight_line_and_a_wide_track_over_counts_turns() {
        use super::super::OdometryNoise;
        let exact = OdometryNoise::none();
        // 1 m straight: with E_d the right wheel (bigger) reports less than it travels, the left
        // more, so the odometry turns right by (1 - 1/E_d) · 1 m / track, as UMBmark's model says.
        let ed = 1.004;
        let p = drive(
            OdometryNoise {
                wheel_diameter_ratio: ed,
                ..exact.clone()
            },
            &[(0.5, 0.5, 200)],
        );
        let want = ((ed + 1.0) / (2.0 * ed) - (ed + 1.0) / 2.0) * 1.0 / 0.135;
        assert!((p.theta - want).abs() < 2e-4, "{} vs {want}", p.theta);
        assert!(want < -0.02, "{want}");
        // Half a turn on the spot (wheels at ±0.1 m/s for π · track / 0.2 s): E_b = 1.02 reports
        // 2 % more turn than the exact odometry.
        let ticks = (std::f64::consts::PI * 0.135 / 0.2 / 0.01) as usize;
        let turn = |noise| drive(noise, &[(-0.1, 0.1, ticks), (0.0, 0.0, 1)]).theta;
        let (t_exact, t_wide) = (
            turn(exact.clone()),
            turn(OdometryNoise {
                track_scale: 1.02,
                ..exact.clone()
            }),
        );
        let (u_exact, u_wide) = (
            t_exact.rem_euclid(std::f64::consts::TAU),
            t_wide.rem_euclid(std::f64::consts::TAU),
        );
        assert!(
            (u_wide - 1.02 * u_exact).abs() < 1e-3,
            "{u_wide} vs {u_exact}"
        );
    }

    #[test]
    fn the_default_robot_drifts_centimetres_round_umbmarks_square_and_the_ideal_one_does_not() {
        use super::super::OdometryNoise;
        // UMBmark: a 1 m square, clockwise and counter-clockwise, turning on the spot; the
        // odometry's return-position error is the systematic error.
        let quarter = (std::f64::consts::FRAC_PI_2 * 0.135 / 2.0 / 0.1 / 0.01).round() as usize;
        let square = |dir: f64| {
            let mut legs = Vec::new();
            for _ in 0..4 {
                legs.push((0.25, 0.25, 400));
                legs.push((-0.1 * dir, 0.1 * dir, quarter));
            }
            legs
        };
        // UMBmark's measure: the larger of the two return errors (in one direction the two
        // errors can cancel, which is why it drives both).
        let err = |p: Pose2| p.x.det_hypot(p.y);
        let mut worst = 0.0f64;
        for dir in [1.0, -1.0] {
            let ideal = drive(OdometryNoise::none(), &square(dir));
            assert!(err(ideal) < 0.005, "ideal {ideal:?}");
            worst = worst.max(err(drive(OdometryNoise::default(), &square(dir))));
        }
        assert!(worst > 0.03, "{worst}");
    }
}
