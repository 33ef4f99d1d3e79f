//! IPPE's two-fold ambiguity, resolved with what a localizer knows of the field.
//!
//! A square marker's four corners are explained by two poses (Collins & Bartoli's planar
//! ambiguity, [`crate::vision::pose`]): mirror images about the line of sight. For a far marker
//! seen at a grazing angle the two fit the corners about equally well, and the detector's pick by
//! reprojection error — OpenCV's too — is the wrong one in a few percent of views (on dataset D,
//! 2.4 % of the floor-marker views: 0.35–0.77 m away, 73–80° off the marker's normal). The wrong
//! one implies a robot tilted 140–160° on the far side of the marker, up to 1.5 m from the truth.
//!
//! A localizer knows two things that tell them apart: which way is up in each marker's frame
//! (a floor marker's normal, a wall marker's printed top: the level's marker map) and which way is
//! up in the camera's frame when the robot stands on the floor (the camera's mount). Each solution
//! implies world-up in the camera frame as `R_cm · up_m`, and the camera's height. [`Flips`]
//! keeps the detector's solution while it is plausible (tilted at most [`Flips::max_tilt_deg`]
//! from the mount's up, the camera within [`Flips::max_height_error`] of its height), takes the
//! other when only that one is (a flipped floor marker: 149–160° against 1–3°), and drops the
//! view when neither is. When both are — a wall marker's two solutions can both be upright,
//! turned either way about the vertical, which up cannot tell apart — the other is handed on
//! beside it ([`Resolved::other`]) and the EKF takes whichever its prediction is nearer. Only
//! the marker's orientation and height are used, not its position, so the same check serves the
//! ML approaches (which learn the map) and the analytic one (which is given it).
//!
//! The second solution is computed again from the first ([`Flips::alternative`]): the marker's
//! corners reprojected with the first pose, solved by IPPE. Datasets keep what the paper kept —
//! OpenCV's rvec and tvec of the chosen solution — so this is the one path that serves stored
//! datasets and live frames alike; for live frames it agrees with the detector's own second
//! solution up to the corners' noise (tested).

use crate::math::det;
use crate::math::det::DetMath;
use std::collections::HashMap;

use glam::{DMat3, DVec2, DVec3};

use crate::camera::CameraConfig;
use crate::camera::truth::marker_object_points;
use crate::level::LoadedLevel;
use crate::math::{matrix_from_rodrigues, rotation_fixed_zyx};
use crate::ml::features::MarkerPose;
use crate::vision::pose::solve_square;

/// Each marker's centre and orientation in the world (R_world_marker), by id, from the level.
pub fn marker_world_poses(level: &LoadedLevel) -> HashMap<u32, (DVec3, DMat3)> {
    let mut markers = HashMap::new();
    for m in &level.level.floor_markers {
        markers.insert(
            m.id,
            (
                DVec3::new(m.centre.0, m.centre.1, 0.0),
                det::rot_z(m.rot_deg.to_radians()),
            ),
        );
    }
    for m in &level.level.wall_markers {
        let (rx, ry, rz) = m.rot_deg;
        let r = rotation_fixed_zyx(rx.to_radians(), ry.to_radians(), rz.to_radians());
        markers.insert(m.id, (DVec3::new(m.centre.0, m.centre.1, m.centre.2), r));
    }
    markers
}

/// What the check made of one view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The detector's solution is the upright one.
    Kept,
    /// The other IPPE solution is the upright one, and replaces it.
    Flipped,
    /// Neither solution is plausible for a robot on the floor: the view is dropped.
    Implausible,
}

/// One view after the check: the solution kept (the detector's, or the other one), how far its
/// implied up is from the mount's, and the verdict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolved {
    pub marker: MarkerPose,
    pub tilt_deg: f64,
    /// Implied camera height less the mount's (m).
    pub height_error: f64,
    pub verdict: Verdict,
    /// The other solution, where it is plausible too (the view is ambiguous).
    pub other: Option<MarkerPose>,
}

#[derive(Debug, Clone, Copy)]
struct Known {
    /// World up in the marker's frame.
    up: DVec3,
    /// The marker centre's height above the floor (m).
    height: f64,
    size: f64,
}

/// The flip check of one level and camera.
#[derive(Debug, Clone)]
pub struct Flips {
    markers: HashMap<u32, Known>,
    /// World up in the camera's frame for a robot standing on the floor.
    up_in_camera: DVec3,
    /// The camera's height above the floor (m), from its mount.
    mount_height: f64,
    camera: CameraConfig,
    /// Largest tilt (deg) of the kept solution's implied up from the mount's before the view is
    /// implausible.
    pub max_tilt_deg: f64,
    /// Largest error (m) of the kept solution's implied camera height before the view is
    /// implausible.
    pub max_height_error: f64,
}

impl Flips {
    /// The check for `level`'s markers and camera, with the default gates (25°, 25 cm: on
    /// dataset D the correct solutions are tilted 0.4° at the median, 15° at most, and put the
    /// camera 3 mm from its height at the median, 21 cm at most (far wall markers); the flipped
    /// floor views are tilted 149–160°; measured with `Flips::tilt` over every view of D by a
    /// throwaway program, not kept).
    pub fn new(level: &LoadedLevel) -> Self {
        let sizes = crate::field::marker_sizes(&level.level);
        let markers = marker_world_poses(level)
            .into_iter()
            .filter_map(|(id, (c, r_wm))| {
                Some((
                    id,
                    Known {
                        up: r_wm.transpose() * DVec3::Z,
                        height: c.z,
                        size: sizes.get(id)?,
                    },
                ))
            })
            .collect();
        Self {
            markers,
            up_in_camera: level.camera.rotation_in_robot().transpose() * DVec3::Z,
            mount_height: level.camera.mount.height,
            camera: level.camera.clone(),
            max_tilt_deg: 25.0,
            max_height_error: 0.25,
        }
    }

    /// The tilt (deg) between the up one solution implies and the mount's, and the implied camera
    /// height's error (m); `None` for an unknown id.
    pub fn tilt(&self, m: &MarkerPose) -> Option<(f64, f64)> {
        let k = self.markers.get(&m.id)?;
        let r_cm = matrix_from_rodrigues(DVec3::from(m.rvec));
        let up = (r_cm * k.up).normalize();
        let tilt = up
            .dot(self.up_in_camera)
            .clamp(-1.0, 1.0)
            .det_acos()
            .to_degrees();
        // The camera's height: the marker's less the marker's offset from the camera along up.
        let height = k.height - up.dot(DVec3::from(m.tvec));
        Some((tilt, height - self.mount_height))
    }

    /// The other IPPE solution of a view, computed again from its corners reprojected with the
    /// given one; `None` for an unknown id or a pose that does not project.
    pub fn alternative(&self, m: &MarkerPose) -> Option<MarkerPose> {
        let k = self.markers.get(&m.id)?;
        let r = matrix_from_rodrigues(DVec3::from(m.rvec));
        let t = DVec3::from(m.tvec);
        let obj = marker_object_points(k.size);
        let mut px = [DVec2::ZERO; 4];
        for (p, o) in px.iter_mut().zip(obj) {
            *p = self.camera.project(r * o + t)?;
        }
        let pose = solve_square(&self.camera, &px, k.size)?;
        // The reprojected corners are explained exactly by `m`: IPPE returns it as the best, the
        // mirror as the alternative (an exactly fronto-parallel view has one solution twice).
        Some(MarkerPose {
            id: m.id,
            rvec: pose.alternative.rvec,
            tvec: pose.alternative.tvec,
        })
    }

    /// The check of one view; `None` for an unknown id. The detector's solution is kept while it
    /// is plausible (tilted at most [`Flips::max_tilt_deg`], the camera within
    /// [`Flips::max_height_error`] of its height), the other one taken when only it is; when both
    /// are, the other is kept beside it in [`Resolved::other`] for a filter to choose by its
    /// prediction (a wall marker's two solutions can both be upright, turned either way about the
    /// vertical: up alone cannot tell them apart).
    pub fn resolve(&self, m: &MarkerPose) -> Option<Resolved> {
        let (tilt, height_error) = self.tilt(m)?;
        let plausible = |t: f64, h: f64| t <= self.max_tilt_deg && h.abs() <= self.max_height_error;
        let detected = Resolved {
            marker: *m,
            tilt_deg: tilt,
            height_error,
            verdict: Verdict::Kept,
            other: None,
        };
        let alt = self
            .alternative(m)
            .and_then(|a| self.tilt(&a).map(|(t, h)| (a, t, h)));
        Some(match (plausible(tilt, height_error), alt) {
            (true, Some((a, t, h))) if plausible(t, h) => Resolved {
                other: Some(a),
                ..detected
            },
            (true, _) => detected,
            (false, Some((a, t, h))) if plausible(t, h) => Resolved {
                marker: a,
                tilt_deg: t,
                height_error: h,
                verdict: Verdict::Flipped,
                other: None,
            },
            (false, _) => Resolved {
                verdict: Verdict::Implausible,
                ..detected
            },
        })
    }

    /// One view as a localizer takes it: its plausible solution, and the other one where both
    /// are; `None` for an implausible view. An id the level does not know passes unchanged (the
    /// localizers ignore it or know what to do with it).
    pub fn check(&self, m: &MarkerPose) -> Option<(MarkerPose, Option<MarkerPose>)> {
        taken(m, self.resolve(m))
    }

    /// The plausible views of a frame, each as its upright solution ([`Flips::check`]).
    pub fn resolve_all(&self, markers: &[MarkerPose]) -> Vec<MarkerPose> {
        markers
            .iter()
            .filter_map(|m| self.check(m).map(|v| v.0))
            .collect()
    }
}

/// How the views of a set of images came out of the check.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FlipCounts {
    pub kept: usize,
    pub flipped: usize,
    pub implausible: usize,
    /// Ids the level does not know (passed unchanged).
    pub unknown: usize,
}

/// What a localizer takes of view `m` checked as `r` ([`Flips::check`]).
fn taken(m: &MarkerPose, r: Option<Resolved>) -> Option<(MarkerPose, Option<MarkerPose>)> {
    match r {
        None => Some((*m, None)),
        Some(r) if r.verdict == Verdict::Implausible => None,
        Some(r) => Some((r.marker, r.other)),
    }
}

impl FlipCounts {
    /// Counts one view's outcome (`None`: an id the level does not know).
    pub fn add(&mut self, verdict: Option<Verdict>) {
        match verdict {
            None => self.unknown += 1,
            Some(Verdict::Kept) => self.kept += 1,
            Some(Verdict::Flipped) => self.flipped += 1,
            Some(Verdict::Implausible) => self.implausible += 1,
        }
    }
}

/// A dataset's images with every view checked: each view as its upright solution, implausible
/// views dropped, and images left with no view dropped (a dataset keeps only images with a
/// marker). How the views came out is counted.
pub fn resolve_images(
    flips: &Flips,
    images: &[crate::ml::dataset::Image],
) -> (Vec<crate::ml::dataset::Image>, FlipCounts) {
    let mut counts = FlipCounts::default();
    let mut out = Vec::with_capacity(images.len());
    for im in images {
        let mut markers = Vec::with_capacity(im.markers.len());
        for m in &im.markers {
            let r = flips.resolve(m);
            counts.add(r.map(|r| r.verdict));
            markers.extend(taken(m, r).map(|v| v.0));
        }
        if !markers.is_empty() {
            out.push(crate::ml::dataset::Image {
                markers,
                ..im.clone()
            });
        }
    }
    (out, counts)
}
