//! Scripted routes: timed wheel commands and waypoints, and the controller that follows them.
//!
//! The follower steers on the robot's own odometry, never on the true pose: like a real robot
//! it does not know where it is, so odometry error shows up as path error.

use crate::io::Invalid;
use crate::io::locate::field_and_elements;
use crate::math::det::DetMath;

/// Where in a route file a problem is.
enum Place {
    Field(&'static str),
    Step(usize),
}
use serde::{Deserialize, Serialize};

use super::{DriveCommand, RobotConfig, WheelState};
use crate::math::{Pose2, wrap_angle};

/// A route file (`levels/routes/*.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Route {
    /// Start pose; the level's start pose when absent.
    #[serde(default)]
    pub start: Option<crate::math::PoseDeg>,
    /// Top speed the waypoint controller uses (m/s).
    #[serde(default = "default_max_speed")]
    pub max_speed: f64,
    /// Top turn rate for waypoints and turns (deg/s).
    #[serde(default = "default_max_turn")]
    pub max_turn_deg: f64,
    pub steps: Vec<RouteStep>,
}

fn default_max_speed() -> f64 {
    0.4
}
fn default_max_turn() -> f64 {
    180.0
}

/// One step of a route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum RouteStep {
    /// Rim speeds (m/s) for a time.
    Wheels { left: f64, right: f64, secs: f64 },
    /// Body twist for a time: forward speed (m/s), turn rate (deg/s, CCW).
    Twist { v: f64, omega_deg: f64, secs: f64 },
    /// Stand still.
    Wait { secs: f64 },
    /// Drive to a point (m), turning on the spot first when it lies far off the heading.
    GoTo { x: f64, y: f64 },
    /// Turn on the spot to an absolute heading (deg).
    Turn { theta_deg: f64 },
}

impl Route {
    /// Checks the numbers make a route that can be driven.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.check().map_err(|(_, e)| e)
    }

    /// [`Route::validate`], saying which part of the file is wrong.
    fn check(&self) -> Result<(), (Place, Invalid)> {
        let at = |place: Place, message: &str| Err((place, Invalid::from(message)));
        if !(self.max_speed > 0.0 && self.max_speed.is_finite()) {
            return at(
                Place::Field("max_speed"),
                "max_speed must be a positive number",
            );
        }
        if !(self.max_turn_deg > 0.0 && self.max_turn_deg.is_finite()) {
            return at(
                Place::Field("max_turn_deg"),
                "max_turn_deg must be a positive number",
            );
        }
        if let Some(s) = self.start
            && ![s.x, s.y, s.theta_deg].iter().all(|v| v.is_finite())
        {
            return at(
                Place::Field("start"),
                "start: x, y and theta_deg must be finite numbers",
            );
        }
        for (i, s) in self.steps.iter().enumerate() {
            let nums: &[f64] = match s {
                RouteStep::Wheels { left, right, secs } => &[*left, *right, *secs],
                RouteStep::Twist { v, omega_deg, secs } => &[*v, *omega_deg, *secs],
                RouteStep::Wait { secs } => &[*secs],
                RouteStep::GoTo { x, y } => &[*x, *y],
                RouteStep::Turn { theta_deg } => &[*theta_deg],
            };
            if nums.iter().any(|v| !v.is_finite()) {
                return at(
                    Place::Step(i),
                    &format!("step {} has a number that is not finite", i + 1),
                );
            }
            if let RouteStep::Wheels { secs, .. }
            | RouteStep::Twist { secs, .. }
            | RouteStep::Wait { secs } = s
                && *secs < 0.0
            {
                return at(
                    Place::Step(i),
                    &format!("step {}: secs must not be negative", i + 1),
                );
            }
        }
        Ok(())
    }

    /// Loads and validates a route file, with located errors.
    pub fn load(path: &std::path::Path) -> Result<Route, crate::io::FileError> {
        let text = crate::io::files::read_to_string(path)
            .map_err(|e| crate::io::FileError::io(path, &e))?;
        let route: Route =
            ron::from_str(&text).map_err(|e| crate::io::FileError::parse(path, &e))?;
        if let Err((place, e)) = route.check() {
            let (line, col) = match place {
                Place::Field(f) => field_and_elements(&text, f).map(|(p, _)| p),
                Place::Step(i) => {
                    field_and_elements(&text, "steps").and_then(|(_, e)| e.get(i).copied())
                }
            }
            .unwrap_or((1, 1));
            return Err(crate::io::FileError::invalid(path, line, col, e.0));
        }
        Ok(route)
    }
}

/// Position and heading tolerances at which a waypoint or turn counts as reached.
const REACHED_M: f64 = 0.002;
const REACHED_RAD: f64 = 0.003;
/// A waypoint further off the heading than this is turned towards on the spot first.
const TURN_FIRST_RAD: f64 = 0.35;

/// Follows a [`Route`] tick by tick.
#[derive(Debug, Clone)]
pub struct RouteFollower {
    route: Route,
    step: usize,
    step_ticks: u64,
    /// Within a GoTo: still turning to face the target.
    aligning: bool,
}

impl RouteFollower {
    pub fn new(route: Route) -> Self {
        Self {
            route,
            step: 0,
            step_ticks: 0,
            aligning: true,
        }
    }

    pub fn finished(&self) -> bool {
        self.step >= self.route.steps.len()
    }

    /// Index of the step being executed (steps.len() when finished).
    pub fn current_step(&self) -> usize {
        self.step
    }

    fn advance(&mut self) {
        self.step += 1;
        self.step_ticks = 0;
        self.aligning = true;
    }

    /// The command for this tick, from the odometry pose and the current wheel speeds.
    pub fn command(
        &mut self,
        odo: &Pose2,
        wheels: &WheelState,
        cfg: &RobotConfig,
        dt: f64,
    ) -> DriveCommand {
        loop {
            let Some(step) = self.route.steps.get(self.step).cloned() else {
                return DriveCommand::STOP;
            };
            let timed = |secs: f64| (secs / dt).round() as u64;
            let cmd = match step {
                RouteStep::Wheels { left, right, secs } => (self.step_ticks < timed(secs))
                    .then_some(DriveCommand {
                        left,
                        right,
                        magnet: false,
                    }),
                RouteStep::Twist { v, omega_deg, secs } => (self.step_ticks < timed(secs))
                    .then(|| DriveCommand::from_twist(v, omega_deg.to_radians(), cfg.track)),
                RouteStep::Wait { secs } => {
                    (self.step_ticks < timed(secs)).then_some(DriveCommand::STOP)
                }
                RouteStep::Turn { theta_deg } => {
                    self.turn_to(odo, wheels, theta_deg.to_radians(), cfg)
                }
                RouteStep::GoTo { x, y } => self.go_to(odo, wheels, x, y, cfg),
            };
            match cmd {
                Some(c) => {
                    self.step_ticks += 1;
                    return c;
                }
                None => self.advance(),
            }
        }
    }

    /// Largest speed from which the robot can still stop within `dist` (with margin).
    fn stopping_speed(dist: f64, accel: f64) -> f64 {
        (2.0 * 0.5 * accel * dist.max(0.0)).sqrt()
    }

    fn turn_to(
        &self,
        odo: &Pose2,
        wheels: &WheelState,
        target: f64,
        cfg: &RobotConfig,
    ) -> Option<DriveCommand> {
        let err = wrap_angle(target - odo.theta);
        let (_, omega) = wheels.twist(cfg.track);
        if err.abs() < REACHED_RAD && omega.abs() < 0.05 {
            return None;
        }
        let alpha = 2.0 * cfg.max_wheel_accel / cfg.track;
        let max_turn = self.route.max_turn_deg.to_radians();
        let rate = Self::stopping_speed(err.abs(), alpha)
            .min(max_turn)
            .min(8.0 * err.abs());
        Some(DriveCommand::from_twist(0.0, rate.copysign(err), cfg.track))
    }

    fn go_to(
        &mut self,
        odo: &Pose2,
        wheels: &WheelState,
        x: f64,
        y: f64,
        cfg: &RobotConfig,
    ) -> Option<DriveCommand> {
        let (dx, dy) = (x - odo.x, y - odo.y);
        let dist = dx.det_hypot(dy);
        let bearing = dy.det_atan2(dx);
        let heading_err = wrap_angle(bearing - odo.theta);
        // Distance still to go along the heading; negative once the point is passed.
        let along = dx * odo.theta.det_cos() + dy * odo.theta.det_sin();
        let (v_now, _) = wheels.twist(cfg.track);
        if dist < REACHED_M || (!self.aligning && along <= 0.0) {
            return (v_now.abs() > 0.01).then_some(DriveCommand::STOP);
        }
        if self.aligning {
            if heading_err.abs() > REACHED_RAD * 3.0 && dist > 0.01 {
                return self
                    .turn_to(odo, wheels, bearing, cfg)
                    .or(Some(DriveCommand::STOP));
            }
            self.aligning = false;
        } else if heading_err.abs() > TURN_FIRST_RAD && dist > 0.05 {
            self.aligning = true;
            return Some(DriveCommand::STOP);
        }
        let v = Self::stopping_speed(along, cfg.max_wheel_accel)
            .min(self.route.max_speed)
            .min(6.0 * along.max(0.0) + 0.01);
        // Heading correction fades out near the point, where the bearing is ill-defined.
        let omega = if dist > 0.02 { 4.0 * heading_err } else { 0.0 };
        Some(DriveCommand::from_twist(v, omega, cfg.track))
    }
}
