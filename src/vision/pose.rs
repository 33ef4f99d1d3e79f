//! Marker pose from its four corners: IPPE, the planar pose solution of Collins & Bartoli
//! (*Infinitesimal Plane-based Pose Estimation*, IJCV 2014), as OpenCV's
//! `solvePnP(SOLVEPNP_IPPE_SQUARE)` computes it: the homography from the square to the
//! undistorted normalised corners, its Jacobian at the square's centre, the two rotations that
//! explain it (the planar two-fold ambiguity), each with its least-squares translation. Both are
//! returned with their reprojection errors in pixels; the better one is the pose.
//!
//! Object points are OpenCV's order for IPPE_SQUARE: (-s/2, s/2), (s/2, s/2), (s/2, -s/2),
//! (-s/2, -s/2): the printed top-left, top-right, bottom-right, bottom-left.

use glam::{DMat3, DVec2, DVec3};
use serde::Serialize;

use super::geometry::{homography, solve};
use crate::camera::CameraConfig;
use crate::camera::truth::marker_object_points;
use crate::math::{matrix_from_rodrigues, rodrigues_from_matrix};

/// One pose hypothesis: marker in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseSolution {
    /// Rodrigues vector (rad).
    pub rvec: [f64; 3],
    /// Translation (m).
    pub tvec: [f64; 3],
    /// RMS reprojection error of the four corners (px).
    pub reprojection_error: f64,
}

/// Both IPPE solutions, the better first.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarkerPose {
    pub best: PoseSolution,
    pub alternative: PoseSolution,
    /// The two solutions explain the corners about equally well (the alternative's error is
    /// below 2 × the best's + 0.2 px): a far or nearly fronto-parallel marker whose tilt is unsure.
    pub ambiguous: bool,
}

impl PoseSolution {
    pub fn rotation(&self) -> DMat3 {
        matrix_from_rodrigues(DVec3::from(self.rvec))
    }
}

/// The rotation taking the unit direction of `a` onto +z (the minimal one, about a × z).
fn rotate_to_z(a: DVec3) -> DMat3 {
    let a = a.normalize();
    let c = a.z;
    if (1.0 + c).abs() < f64::from(f32::EPSILON) {
        return DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
    }
    let d = 1.0 / (1.0 + c);
    let (ax, ay) = (a.x, a.y);
    // Rows: [1 - ax²d, -ax ay d, -ax], [-ax ay d, 1 - ay² d, -ay], [ax, ay, 1 - (ax²+ay²) d].
    DMat3::from_cols(
        DVec3::new(1.0 - ax * ax * d, -ax * ay * d, ax),
        DVec3::new(-ax * ay * d, 1.0 - ay * ay * d, ay),
        DVec3::new(-ax, -ay, 1.0 - (ax * ax + ay * ay) * d),
    )
}

/// IPPE's two rotations from the homography Jacobian `j` (rows) at the model origin, whose image
/// is the normalised point `v`.
fn ippe_rotations(j: [[f64; 2]; 2], v: DVec2) -> Option<(DMat3, DMat3)> {
    // Rv maps +z onto the viewing direction of v.
    let rv = rotate_to_z(DVec3::new(v.x, v.y, 1.0)).transpose();
    let r = |row: usize, col: usize| rv.col(col)[row];
    let b00 = r(0, 0) - v.x * r(2, 0);
    let b01 = r(0, 1) - v.x * r(2, 1);
    let b10 = r(1, 0) - v.y * r(2, 0);
    let b11 = r(1, 1) - v.y * r(2, 1);
    let det = b00 * b11 - b01 * b10;
    if det.abs() < 1e-15 {
        return None;
    }
    let (bi00, bi01, bi10, bi11) = (b11 / det, -b01 / det, -b10 / det, b00 / det);
    let a00 = bi00 * j[0][0] + bi01 * j[1][0];
    let a01 = bi00 * j[0][1] + bi01 * j[1][1];
    let a10 = bi10 * j[0][0] + bi11 * j[1][0];
    let a11 = bi10 * j[0][1] + bi11 * j[1][1];
    let ata00 = a00 * a00 + a01 * a01;
    let ata01 = a00 * a10 + a01 * a11;
    let ata11 = a10 * a10 + a11 * a11;
    let gamma =
        (0.5 * (ata00 + ata11 + ((ata00 - ata11).powi(2) + 4.0 * ata01 * ata01).sqrt())).sqrt();
    if gamma < 1e-12 {
        return None;
    }
    let (r00, r01, r10, r11) = (a00 / gamma, a01 / gamma, a10 / gamma, a11 / gamma);
    let b0 = (1.0 - r00 * r00 - r10 * r10).max(0.0).sqrt();
    let mut b1 = (1.0 - r01 * r01 - r11 * r11).max(0.0).sqrt();
    if -r00 * r01 - r10 * r11 < 0.0 {
        b1 = -b1;
    }
    let build = |b0: f64, b1: f64| {
        let c0 = DVec3::new(r00, r10, b0);
        let c1 = DVec3::new(r01, r11, b1);
        rv * DMat3::from_cols(c0, c1, c0.cross(c1))
    };
    Some((build(b0, b1), build(-b0, -b1)))
}

/// Least-squares translation for rotation `r` from object points and normalised image points.
fn translation(r: &DMat3, obj: &[DVec3; 4], img: &[DVec2; 4]) -> Option<DVec3> {
    let mut ata = [[0.0; 3]; 3];
    let mut atb = [0.0; 3];
    for (o, p) in obj.iter().zip(img) {
        let q = *r * *o;
        let rows = [
            ([1.0, 0.0, -p.x], p.x * q.z - q.x),
            ([0.0, 1.0, -p.y], p.y * q.z - q.y),
        ];
        for (a, b) in rows {
            for i in 0..3 {
                for k in 0..3 {
                    ata[i][k] += a[i] * a[k];
                }
                atb[i] += a[i] * b;
            }
        }
    }
    solve(ata, atb).map(DVec3::from)
}

/// RMS pixel reprojection error of a pose.
pub fn reprojection_error(
    cam: &CameraConfig,
    r: &DMat3,
    t: DVec3,
    obj: &[DVec3; 4],
    px: &[DVec2; 4],
) -> f64 {
    let mut sum = 0.0;
    for (o, p) in obj.iter().zip(px) {
        match cam.project(*r * *o + t) {
            Some(q) => sum += (q - *p).length_squared(),
            None => return f64::INFINITY,
        }
    }
    (sum / 4.0).sqrt()
}

/// The pose of a square marker of side `size` from its corners in pixels (OpenCV's order).
pub fn solve_square(cam: &CameraConfig, corners: &[DVec2; 4], size: f64) -> Option<MarkerPose> {
    let obj = marker_object_points(size);
    let norm: [DVec2; 4] = std::array::from_fn(|i| cam.undistort_pixel(corners[i]));
    let plane: [DVec2; 4] = std::array::from_fn(|i| obj[i].truncate());
    let h = homography(&plane, &norm)?;
    // With H[2][2] = 1: the image of the origin and the Jacobian there.
    let at = |row: usize, col: usize| h.col(col)[row];
    let v = DVec2::new(at(0, 2), at(1, 2));
    let j = [
        [
            at(0, 0) - at(2, 0) * at(0, 2),
            at(0, 1) - at(2, 1) * at(0, 2),
        ],
        [
            at(1, 0) - at(2, 0) * at(1, 2),
            at(1, 1) - at(2, 1) * at(1, 2),
        ],
    ];
    let (r1, r2) = ippe_rotations(j, v)?;
    let solution = |r: DMat3| -> Option<PoseSolution> {
        let t = translation(&r, &obj, &norm)?;
        Some(PoseSolution {
            rvec: rodrigues_from_matrix(&r).to_array(),
            tvec: t.to_array(),
            reprojection_error: reprojection_error(cam, &r, t, &obj, corners),
        })
    };
    let (s1, s2) = (solution(r1)?, solution(r2)?);
    let (best, alternative) = if s1.reprojection_error <= s2.reprojection_error {
        (s1, s2)
    } else {
        (s2, s1)
    };
    Some(MarkerPose {
        ambiguous: alternative.reprojection_error < 2.0 * best.reprojection_error + 0.2,
        best,
        alternative,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::det::DetMath;

    fn project(cam: &CameraConfig, r: &DMat3, t: DVec3, size: f64) -> [DVec2; 4] {
        let obj = marker_object_points(size);
        std::array::from_fn(|i| cam.project(*r * obj[i] + t).unwrap())
    }

    #[test]
    fn recovers_exact_poses_with_and_without_distortion() {
        for cam in [CameraConfig::simtwo(), CameraConfig::rpi_v2()] {
            for (rv, tv) in [
                (DVec3::new(2.4, 0.1, -0.2), DVec3::new(0.05, 0.08, 0.4)),
                (DVec3::new(-0.3, 0.6, 0.1), DVec3::new(-0.1, 0.02, 0.7)),
                (DVec3::new(1.9, -0.8, 0.5), DVec3::new(0.12, -0.05, 0.3)),
            ] {
                let r = matrix_from_rodrigues(rv);
                let px = project(&cam, &r, tv, 0.06);
                let pose = solve_square(&cam, &px, 0.06).unwrap();
                let got_r = pose.best.rotation();
                let angle = (got_r.transpose() * r).to_cols_array();
                let trace = angle[0] + angle[4] + angle[8];
                let err_deg = ((trace - 1.0) / 2.0)
                    .clamp(-1.0, 1.0)
                    .det_acos()
                    .to_degrees();
                assert!(
                    err_deg < 1e-6,
                    "{}: rotation off by {err_deg} deg",
                    cam.name
                );
                assert!(
                    (DVec3::from(pose.best.tvec) - tv).length() < 1e-9,
                    "{}: {:?}",
                    cam.name,
                    pose.best.tvec
                );
                assert!(pose.best.reprojection_error < 1e-6);
                assert!(pose.alternative.reprojection_error >= pose.best.reprojection_error);
            }
        }
    }
}
