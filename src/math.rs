//! Small geometry shared by every module: planar robot poses, the rules' rotation convention, and
//! OpenCV's axis-angle (Rodrigues) vectors. f64 throughout; the renderer's hot loop converts to f32.
//!
//! Owns no state. Conventions (see `docs/architecture.md`): metres and radians inside, world frame
//! x right, y towards the incoming warehouse, z up; camera frames follow OpenCV (x right, y down,
//! z forward).

pub mod det;

use glam::{DMat3, DVec2, DVec3};

use det::DetMath;
use serde::{Deserialize, Serialize};

/// A robot pose on the floor: position (m) and heading θ (rad, from +x, counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose2 {
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    pub fn position(&self) -> DVec2 {
        DVec2::new(self.x, self.y)
    }

    /// Maps a point given in the robot frame (x forward, y left) to the world.
    pub fn transform_point(&self, p: DVec2) -> DVec2 {
        let (s, c) = self.theta.det_sin_cos();
        DVec2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// The rules' marker rotation: "rotations are done in a fixed frame, first in Z, then in Y and
/// finally in X", i.e. `R = Rx(rx) · Ry(ry) · Rz(rz)` (angles in radians).
pub fn rotation_fixed_zyx(rx: f64, ry: f64, rz: f64) -> DMat3 {
    det::rot_x(rx) * det::rot_y(ry) * det::rot_z(rz)
}

/// Rotation matrix → OpenCV's Rodrigues vector (axis × angle, angle in [0, π]).
pub fn rodrigues_from_matrix(r: &DMat3) -> DVec3 {
    // Robust for all angles, including near π, via the quaternion.
    let q = glam::DQuat::from_mat3(r).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let s = (q.x * q.x + q.y * q.y + q.z * q.z).sqrt();
    if s < 1e-15 {
        return DVec3::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z);
    }
    let angle = 2.0 * s.det_atan2(q.w);
    DVec3::new(q.x, q.y, q.z) * (angle / s)
}

/// OpenCV's Rodrigues vector → rotation matrix.
pub fn matrix_from_rodrigues(v: DVec3) -> DMat3 {
    let angle = v.length();
    if angle < 1e-15 {
        return DMat3::IDENTITY;
    }
    det::axis_angle(v / angle, angle)
}

/// Heading (rad) of a rotation's x axis projected on the floor.
pub fn yaw_of(r: &DMat3) -> f64 {
    r.x_axis.y.det_atan2(r.x_axis.x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rodrigues_round_trips_including_near_pi() {
        for v in [
            DVec3::new(0.1, -0.2, 0.3),
            DVec3::new(0.0, 0.0, 3.1),
            DVec3::new(2.2, -1.1, 1.5),
            DVec3::ZERO,
        ] {
            let back = rodrigues_from_matrix(&matrix_from_rodrigues(v));
            assert!((back - v).length() < 1e-9, "{v} -> {back}");
        }
    }

    #[test]
    fn rules_rotation_makes_wall_marker_50_face_minus_y_and_upright() {
        let r = rotation_fixed_zyx(90f64.to_radians(), 0.0, 0.0);
        assert!((r.z_axis - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-12);
        assert!((r.y_axis - DVec3::Z).length() < 1e-12);
        // Marker 54: RotY = -90, RotZ = -90 -> normal -x, marker x -> -y.
        let r = rotation_fixed_zyx(0.0, (-90f64).to_radians(), (-90f64).to_radians());
        assert!((r.z_axis - DVec3::NEG_X).length() < 1e-12);
        assert!((r.x_axis - DVec3::NEG_Y).length() < 1e-12);
        assert!((r.y_axis - DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn wrap_angle_stays_in_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}

/// A pose as written in files: metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseDeg {
    pub x: f64,
    pub y: f64,
    pub theta_deg: f64,
}

impl From<PoseDeg> for Pose2 {
    fn from(p: PoseDeg) -> Self {
        Pose2::new(p.x, p.y, p.theta_deg.to_radians())
    }
}
