//! The robot's camera: pinhole intrinsics with Brown–Conrady distortion in OpenCV's order
//! (k1, k2, p1, p2, k3), the mounting pose on the robot, presets, and config files (RON, and
//! OpenCV's calibration YAML). The CPU renderer of a [`scene`] lives in [`render`].
//!
//! Pixel convention is OpenCV's: the centre of the top-left pixel is (0, 0). Camera frame is
//! OpenCV's: x right, y down, z forward.
//!
//! Owns camera geometry only; it knows nothing of the ECS or of the level.

pub mod config_io;
pub mod render;
pub mod scene;
pub mod truth;

use crate::io::Invalid;
use crate::math::det;
use crate::math::det::DetMath;
use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::math::Pose2;

/// Where the camera sits on the robot. Robot frame: x forward from the wheel axle centre, y left,
/// z up from the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    /// Optical centre ahead of the wheel axle (m).
    pub forward: f64,
    /// Optical centre left of the robot's centre line (m).
    #[serde(default)]
    pub left: f64,
    /// Optical centre above the floor (m).
    pub height: f64,
    /// Downward tilt of the optical axis (deg).
    pub pitch_down_deg: f64,
    /// Pan to the left (deg).
    #[serde(default)]
    pub yaw_deg: f64,
    /// Roll about the optical axis (deg, clockwise in the image).
    #[serde(default)]
    pub roll_deg: f64,
}

/// A camera: intrinsics, distortion, resolution and mounting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// OpenCV order: k1, k2, p1, p2, k3.
    #[serde(default)]
    pub distortion: [f64; 5],
    pub mount: CameraMount,
}

impl CameraConfig {
    /// The SimTwo-like camera of the competition's simulator (field spec §7): 640 × 480,
    /// fx = fy ≈ 227 px, no distortion, 0.05 m ahead of the axle, 0.117 m high, 30° down.
    pub fn simtwo() -> Self {
        Self {
            name: "simtwo".into(),
            width: 640,
            height: 480,
            fx: 227.0,
            fy: 227.0,
            cx: 319.5,
            cy: 239.5,
            distortion: [0.0; 5],
            mount: CameraMount {
                forward: 0.05,
                left: 0.0,
                height: 0.117,
                pitch_down_deg: 30.0,
                yaw_deg: 0.0,
                roll_deg: 0.0,
            },
        }
    }

    /// A Raspberry Pi camera v2 at 640 × 480 (≈62° horizontal field of view), with the mild
    /// barrel distortion typical of its calibrations, on the SimTwo mount.
    pub fn rpi_v2() -> Self {
        let fx = 320.0 / (62.2f64.to_radians() / 2.0).det_tan();
        Self {
            name: "rpi_v2".into(),
            width: 640,
            height: 480,
            fx,
            fy: fx,
            cx: 319.5,
            cy: 239.5,
            distortion: [0.12, -0.25, 0.0, 0.0, 0.0],
            ..Self::simtwo()
        }
    }

    /// Named presets: `simtwo`, `rpi_v2`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "simtwo" => Some(Self::simtwo()),
            "rpi_v2" => Some(Self::rpi_v2()),
            _ => None,
        }
    }

    pub const PRESETS: &'static [&'static str] = &["simtwo", "rpi_v2"];

    /// Checks the numbers make a usable camera.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.width == 0 || self.height == 0 || self.width > 8192 || self.height > 8192 {
            return Err(format!(
                "resolution {}x{} must be between 1 and 8192 on each side",
                self.width, self.height
            )
            .into());
        }
        let nums = [self.fx, self.fy, self.cx, self.cy];
        if nums
            .iter()
            .chain(self.distortion.iter())
            .any(|v| !v.is_finite())
        {
            return Err("intrinsics and distortion must be finite numbers".into());
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive (fx = {}, fy = {})",
                self.fx, self.fy
            )
            .into());
        }
        let m = &self.mount;
        if ![m.forward, m.left, m.height, m.pitch_down_deg, m.yaw_deg]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(
                "mount: forward, left, height, pitch_down_deg and yaw_deg must be finite".into(),
            );
        }
        if !(0.0..90.0).contains(&self.mount.pitch_down_deg.abs()) || self.mount.height <= 0.0 {
            return Err("mount: height must be positive and |pitch_down_deg| below 90".into());
        }
        Ok(())
    }

    pub fn has_distortion(&self) -> bool {
        self.distortion.iter().any(|&d| d != 0.0)
    }

    /// Applies the distortion to normalised coordinates (x/z, y/z) and returns pixels.
    pub fn distort_normalized(&self, p: DVec2) -> DVec2 {
        let d = self.distort(p);
        DVec2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    fn distort(&self, p: DVec2) -> DVec2 {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        DVec2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Jacobian of [`Self::distort`] at `p` (row-major: [[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]]).
    pub(crate) fn distort_jacobian(&self, p: DVec2) -> [[f64; 2]; 2] {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2); // d radial / d r2
        [
            [
                radial + x * dradial * 2.0 * x + 2.0 * p1 * y + 6.0 * p2 * x,
                x * dradial * 2.0 * y + 2.0 * p1 * x + 2.0 * p2 * y,
            ],
            [
                y * dradial * 2.0 * x + 2.0 * p1 * x + 2.0 * p2 * y,
                radial + y * dradial * 2.0 * y + 6.0 * p1 * y + 2.0 * p2 * x,
            ],
        ]
    }

    /// Projects a point in the camera frame to pixels; `None` behind the camera, or beyond the
    /// radius where the lens polynomial folds back (see [`Self::max_radius2`]).
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        if p.z <= 1e-9 {
            return None;
        }
        let n = DVec2::new(p.x / p.z, p.y / p.z);
        if self.has_distortion() && n.length_squared() > self.max_radius2() {
            return None;
        }
        Some(self.distort_normalized(n))
    }

    /// The largest r² = (x/z)² + (y/z)² up to which the radial distortion r·(1 + k1 r² + k2 r⁴ +
    /// k3 r⁶) still grows with r. Past it the polynomial folds back and would map points far
    /// outside the field of view into the image (OpenCV's `projectPoints` does exactly that);
    /// the simulator treats them as unseen. Infinite for lenses that never fold.
    pub fn max_radius2(&self) -> f64 {
        let [k1, k2, _, _, k3] = self.distortion;
        // d/dr of the radial mapping, as a polynomial in s = r².
        let slope = |s: f64| 1.0 + s * (3.0 * k1 + s * (5.0 * k2 + s * 7.0 * k3));
        let mut lo = 0.0;
        let mut hi = 0.01;
        while slope(hi) > 0.0 {
            lo = hi;
            hi *= 1.25;
            if hi > 100.0 {
                return f64::INFINITY;
            }
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if slope(mid) > 0.0 { lo = mid } else { hi = mid }
        }
        lo
    }

    /// Pixel → normalised undistorted coordinates (x/z, y/z), by Newton's method on the
    /// distortion (converges to machine precision inside the image for sane lenses).
    pub fn undistort_pixel(&self, px: DVec2) -> DVec2 {
        let target = DVec2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        if !self.has_distortion() {
            return target;
        }
        let mut p = target;
        for _ in 0..50 {
            let err = self.distort(p) - target;
            if err.length_squared() < 1e-30 {
                break;
            }
            let j = self.distort_jacobian(p);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det.abs() < 1e-12 {
                break;
            }
            let dx = (j[1][1] * err.x - j[0][1] * err.y) / det;
            let dy = (-j[1][0] * err.x + j[0][0] * err.y) / det;
            p -= DVec2::new(dx, dy);
        }
        p
    }

    /// The camera's rotation relative to the robot (columns: camera x, y, z in the robot frame).
    pub fn rotation_in_robot(&self) -> DMat3 {
        let m = &self.mount;
        // Camera looking along robot +x with no tilt: x_cam = -y_robot, y_cam = -z_robot.
        let base = DMat3::from_cols(DVec3::NEG_Y, DVec3::NEG_Z, DVec3::X);
        det::rot_z(m.yaw_deg.to_radians())
            * base
            * det::rot_x(-m.pitch_down_deg.to_radians())
            * det::rot_z(m.roll_deg.to_radians())
    }

    /// The camera pose in the world for a robot standing at `robot`: (R_world_cam, C_world).
    pub fn world_pose(&self, robot: &Pose2) -> (DMat3, DVec3) {
        let r_wr = det::rot_z(robot.theta);
        let c = robot.transform_point(DVec2::new(self.mount.forward, self.mount.left));
        (
            r_wr * self.rotation_in_robot(),
            DVec3::new(c.x, c.y, self.mount.height),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_round_trip_within_1e_6_px_across_the_image() {
        for cam in [CameraConfig::rpi_v2(), {
            let mut c = CameraConfig::rpi_v2();
            c.distortion = [-0.28, 0.09, 0.001, -0.0015, -0.01];
            c
        }] {
            let mut worst = 0.0f64;
            for v in (0..cam.height).step_by(7) {
                for u in (0..cam.width).step_by(7) {
                    let px = DVec2::new(u as f64 + 0.25, v as f64 + 0.75);
                    let back = cam.distort_normalized(cam.undistort_pixel(px));
                    worst = worst.max((back - px).length());
                }
            }
            assert!(worst < 1e-6, "{}: worst round trip {worst} px", cam.name);
        }
    }

    #[test]
    fn simtwo_camera_looks_forward_and_30_degrees_down() {
        let cam = CameraConfig::simtwo();
        let axis = cam.rotation_in_robot().z_axis;
        let expected = DVec3::new(
            30f64.to_radians().det_cos(),
            0.0,
            -30f64.to_radians().det_sin(),
        );
        assert!((axis - expected).length() < 1e-12);
        // Image x (right) is the robot's right.
        assert!((cam.rotation_in_robot().x_axis - DVec3::NEG_Y).length() < 1e-12);
        let (_, c) = cam.world_pose(&Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
        assert!((c - DVec3::new(1.0, 2.05, 0.117)).length() < 1e-12);
    }

    #[test]
    fn points_past_the_lens_fold_are_not_projected_into_the_image() {
        let cam = CameraConfig::rpi_v2();
        let limit = cam.max_radius2();
        assert!(limit.is_finite() && limit > 0.9, "{limit}");
        // Inside the image the limit is never reached.
        let corner = cam.undistort_pixel(DVec2::new(0.0, 0.0));
        assert!(corner.length_squared() < limit);
        // A point at x/z = 1.42 would fold back into the image; it is refused.
        assert!(cam.project(DVec3::new(0.498, -0.183, 0.351)).is_none());
        assert!(
            CameraConfig::simtwo()
                .project(DVec3::new(0.498, -0.183, 0.351))
                .is_some()
        );
    }

    #[test]
    fn rpi_preset_has_62_degree_horizontal_fov() {
        let cam = CameraConfig::rpi_v2();
        let hfov = 2.0 * (320.0 / cam.fx).det_atan();
        assert!((hfov.to_degrees() - 62.2).abs() < 0.01);
    }
}
