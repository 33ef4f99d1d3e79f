//! The robot: differential-drive kinematics with wheel speed and acceleration limits, wheel
//! encoders, the odometry model, and route controllers.
//!
//! Owns the robot's own state (wheel speeds, encoder counts, odometry). It does not move bodies:
//! [`crate::physics`] turns the wheel speeds into motion and reports the true pose back.

pub mod odometry;
pub mod route;

use crate::io::Invalid;
use serde::{Deserialize, Serialize};

/// Robot parameters. Defaults are the SimTwo AGV of the competition's simulator (field spec §7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    pub name: String,
    /// Wheel radius (m).
    pub wheel_radius: f64,
    /// Distance between the wheel contact points (m).
    pub track: f64,
    /// Top wheel rim speed (m/s).
    pub max_wheel_speed: f64,
    /// Wheel rim acceleration limit (m/s²).
    pub max_wheel_accel: f64,
    /// Body box: length (x), width (y), height (z) in m.
    pub body: [f64; 3],
    /// Body centre ahead of the wheel axle (m).
    pub body_offset: f64,
    /// Body bottom above the floor (m).
    pub body_clearance: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Encoder counts per wheel revolution.
    pub encoder_ppr: u32,
    pub odometry: OdometryNoise,
    /// The electromagnet on the body's front face.
    pub magnet: MagnetConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            name: "simtwo_agv".into(),
            wheel_radius: 0.0325,
            track: 0.135,
            max_wheel_speed: 1.0,
            max_wheel_accel: 3.0,
            body: [0.14, 0.105, 0.08],
            body_offset: 0.0,
            body_clearance: 0.005,
            mass: 1.0,
            encoder_ppr: 360,
            odometry: OdometryNoise::default(),
            magnet: MagnetConfig::default(),
        }
    }
}

impl RobotConfig {
    /// A named robot: `simtwo_agv` (the default: the competition's robot with an uncalibrated
    /// robot's odometry errors, [`OdometryNoise`]), `simtwo_agv_ideal` (the same with exact
    /// odometry, for tests).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "simtwo_agv" => Some(Self::default()),
            "simtwo_agv_ideal" => Some(Self {
                name: name.into(),
                odometry: OdometryNoise::none(),
                ..Self::default()
            }),
            _ => None,
        }
    }

    pub const PRESETS: &'static [&'static str] = &["simtwo_agv", "simtwo_agv_ideal"];

    pub fn validate(&self) -> Result<(), Invalid> {
        let positive = [
            ("wheel_radius", self.wheel_radius),
            ("track", self.track),
            ("max_wheel_speed", self.max_wheel_speed),
            ("max_wheel_accel", self.max_wheel_accel),
            ("body length", self.body[0]),
            ("body width", self.body[1]),
            ("body height", self.body[2]),
            ("mass", self.mass),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("robot {name} must be a positive number, got {v}").into());
            }
        }
        if self.encoder_ppr == 0 {
            return Err("robot encoder_ppr must be at least 1".into());
        }
        if self.body.iter().any(|&d| d > 0.30) {
            return Err("robot body must fit the rules' 30 cm cube".into());
        }
        self.odometry.validate()?;
        self.magnet.validate()
    }

    /// How far the front face (where the magnet sits) is ahead of the wheel axle (m).
    pub fn front(&self) -> f64 {
        self.body_offset + self.body[0] / 2.0
    }
}

/// The front electromagnet: what it can grab. The SimTwo AGV has a solenoid at the front
/// (field spec §7); the rules' parts carry a 20 × 80 mm steel plate on one face (§4). The reach
/// and angle are ours: a small solenoid pulls a plate only from a few millimetres away, nearly
/// square on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagnetConfig {
    /// Largest gap between the magnet face and the plate that still grabs (m).
    pub reach: f64,
    /// Largest angle between the robot's heading and the plate's inward normal (deg).
    pub max_angle_deg: f64,
    /// Largest sideways offset of the magnet from the plate's centre (m): half the 80 mm plate
    /// less a margin.
    pub max_offset: f64,
    /// How far a held part is lifted off the floor (m), so it slides on nothing while carried.
    pub lift: f64,
}

impl Default for MagnetConfig {
    fn default() -> Self {
        Self {
            reach: 0.005,
            max_angle_deg: 10.0,
            max_offset: 0.03,
            lift: 0.002,
        }
    }
}

impl MagnetConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        let ok = |v: f64, hi: f64| v.is_finite() && v >= 0.0 && v <= hi;
        if !ok(self.reach, 0.05) {
            return Err("magnet reach must be in [0, 0.05] m".into());
        }
        if !ok(self.max_angle_deg, 45.0) {
            return Err("magnet max_angle_deg must be in [0, 45]".into());
        }
        if !ok(self.max_offset, 0.1) {
            return Err("magnet max_offset must be in [0, 0.1] m".into());
        }
        if !ok(self.lift, 0.02) {
            return Err("magnet lift must be in [0, 0.02] m".into());
        }
        Ok(())
    }
}

/// How the odometry model departs from the wheels' true motion: the systematic errors of
/// Borenstein & Feng's UMBmark (*Measurement and correction of systematic odometry errors in
/// mobile robots*, IEEE Trans. Robotics and Automation 12(6), 1996) — unequal wheel diameters
/// (E_d) and an effective track width other than the nominal one (E_b) — and random slip, of
/// each wheel and on turns (seeded by the run).
///
/// The default is an uncalibrated robot of that paper's kind: wheel diameters 0.4 % apart
/// (E_d = 1.004), the effective track 2 % wider than the nominal one (E_b = 1.02: the tyres'
/// contact patches are wide on a 13.5 cm track), 1 % slip per wheel per tick and 2 % on each
/// tick's turn. Borenstein & Feng measured errors of this size on uncalibrated robots and
/// calibrated them away with UMBmark; here they make dead reckoning drift several centimetres
/// over a lap of the field, as a real robot's does. [`OdometryNoise::none`] (the robot preset
/// `simtwo_agv_ideal`) is exact odometry, for tests.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryNoise {
    /// Relative standard deviation of each wheel's travel per tick (random slip).
    pub slip_sigma: f64,
    /// Systematic scale errors of the wheel radii the odometry assumes (1.0 = exact).
    pub left_scale: f64,
    pub right_scale: f64,
    /// UMBmark's E_d: the right wheel's true diameter over the left's, their mean the nominal
    /// diameter the odometry uses (1.0 = equal).
    pub wheel_diameter_ratio: f64,
    /// UMBmark's E_b: the true effective track width over the nominal one the odometry uses
    /// (above 1: the odometry over-counts every turn).
    pub track_scale: f64,
    /// Relative standard deviation of each tick's turn (the wheels scrub and slip when turning).
    pub turn_slip_sigma: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        Self {
            slip_sigma: 0.01,
            left_scale: 1.0,
            right_scale: 1.0,
            wheel_diameter_ratio: 1.004,
            track_scale: 1.02,
            turn_slip_sigma: 0.02,
        }
    }
}

impl OdometryNoise {
    /// Exact odometry: no slip, no systematic error.
    pub fn none() -> Self {
        Self {
            slip_sigma: 0.0,
            left_scale: 1.0,
            right_scale: 1.0,
            wheel_diameter_ratio: 1.0,
            track_scale: 1.0,
            turn_slip_sigma: 0.0,
        }
    }

    /// The factors the wheels' reported travel carries, left and right: the wheel scales and
    /// E_d (a wheel bigger than nominal travels further than its counts say).
    pub fn wheel_factors(&self) -> (f64, f64) {
        let ed = self.wheel_diameter_ratio;
        (
            self.left_scale * (ed + 1.0) / 2.0,
            self.right_scale * (ed + 1.0) / (2.0 * ed),
        )
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        if !(self.slip_sigma >= 0.0 && self.slip_sigma < 0.5) {
            return Err("odometry slip_sigma must be in [0, 0.5)".into());
        }
        if !(self.turn_slip_sigma >= 0.0 && self.turn_slip_sigma < 0.5) {
            return Err("odometry turn_slip_sigma must be in [0, 0.5)".into());
        }
        if !(0.9..=1.1).contains(&self.wheel_diameter_ratio) {
            return Err(format!(
                "odometry wheel_diameter_ratio must be in [0.9, 1.1], got {}",
                self.wheel_diameter_ratio
            )
            .into());
        }
        if !(0.8..=1.2).contains(&self.track_scale) {
            return Err(format!(
                "odometry track_scale must be in [0.8, 1.2], got {}",
                self.track_scale
            )
            .into());
        }
        Ok(())
    }
}

/// What the controller asks of the robot: wheel rim speeds (m/s, before limits) and the
/// electromagnet (on/off, like the real robot's).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriveCommand {
    pub left: f64,
    pub right: f64,
    #[serde(default)]
    pub magnet: bool,
}

impl DriveCommand {
    /// From a body twist: forward speed `v` (m/s) and turn rate `omega` (rad/s, CCW).
    pub fn from_twist(v: f64, omega: f64, track: f64) -> Self {
        Self {
            left: v - omega * track / 2.0,
            right: v + omega * track / 2.0,
            magnet: false,
        }
    }

    /// The same wheels with the magnet on or off.
    pub fn with_magnet(self, magnet: bool) -> Self {
        Self { magnet, ..self }
    }

    pub const STOP: Self = Self {
        left: 0.0,
        right: 0.0,
        magnet: false,
    };
}

/// The wheels' actual rim speeds after the motor limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelState {
    pub left: f64,
    pub right: f64,
}

impl WheelState {
    /// Moves the wheel speeds towards `cmd` within the speed and acceleration limits.
    pub fn step(&mut self, cmd: DriveCommand, cfg: &RobotConfig, dt: f64) {
        let max_dv = cfg.max_wheel_accel * dt;
        let approach = |cur: f64, target: f64| {
            let target = target.clamp(-cfg.max_wheel_speed, cfg.max_wheel_speed);
            cur + (target - cur).clamp(-max_dv, max_dv)
        };
        // NaN commands (a broken controller) stop the wheels instead of poisoning the state.
        let sane = |v: f64| if v.is_finite() { v } else { 0.0 };
        self.left = approach(self.left, sane(cmd.left));
        self.right = approach(self.right, sane(cmd.right));
    }

    /// Whether both wheels stand still.
    pub fn is_still(&self) -> bool {
        self.left.abs() < 1e-9 && self.right.abs() < 1e-9
    }

    /// Body twist (v, ω) of these wheel speeds.
    pub fn twist(&self, track: f64) -> (f64, f64) {
        (
            (self.left + self.right) / 2.0,
            (self.right - self.left) / track,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheels_respect_speed_and_acceleration_limits() {
        let cfg = RobotConfig::default();
        let mut w = WheelState::default();
        let full = DriveCommand {
            left: 5.0,
            right: -5.0,
            magnet: false,
        };
        w.step(full, &cfg, 0.01);
        assert!((w.left - 0.03).abs() < 1e-12 && (w.right + 0.03).abs() < 1e-12);
        for _ in 0..100 {
            w.step(full, &cfg, 0.01);
        }
        assert_eq!((w.left, w.right), (1.0, -1.0));
        w.step(
            DriveCommand {
                left: f64::NAN,
                right: 0.0,
                magnet: false,
            },
            &cfg,
            0.01,
        );
        assert!(w.left.is_finite());
    }

    #[test]
    fn twist_round_trips() {
        let c = DriveCommand::from_twist(0.3, 1.2, 0.135);
        let w = WheelState {
            left: c.left,
            right: c.right,
        };
        let (v, om) = w.twist(0.135);
        assert!((v - 0.3).abs() < 1e-12 && (om - 1.2).abs() < 1e-12);
    }
}
