//! Ground truth for a rendered frame: which markers are in view, their corners in OpenCV's order
//! and pixel convention, and their true pose in the camera frame (rvec, tvec as OpenCV gives them).

use glam::{DMat3, DVec2, DVec3};
use serde::Serialize;

use super::CameraConfig;
use super::scene::{PartBox, Scene, SceneBox, SceneMarker};
use crate::math::{Pose2, rodrigues_from_matrix};

/// One marker at least partly in view.
#[derive(Debug, Clone, Serialize)]
pub struct MarkerTruth {
    pub id: u32,
    /// "floor" or "wall".
    pub kind: &'static str,
    /// Printed top-left, top-right, bottom-right, bottom-left, in pixels; `None` for a corner
    /// behind the camera.
    pub corners: [Option<[f64; 2]>; 4],
    /// Every sample of the marker is in the image and unoccluded.
    pub fully_visible: bool,
    /// Fraction of the marker's samples (7 × 7 cell centres and 4 corners) that are visible.
    pub visible_fraction: f64,
    /// Side (m).
    pub size: f64,
    /// Marker pose in the camera frame (OpenCV: rvec radians, tvec metres).
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
}

#[derive(Debug, Clone, Serialize)]
pub struct Intrinsics {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
}

#[derive(Debug, Clone, Serialize)]
pub struct PoseDeg {
    pub x: f64,
    pub y: f64,
    pub theta_deg: f64,
}

/// The truth file written beside a frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameTruth {
    pub camera: Intrinsics,
    pub robot_pose: PoseDeg,
    /// Camera centre in the world (m).
    pub camera_position: [f64; 3],
    pub markers: Vec<MarkerTruth>,
}

impl Intrinsics {
    pub fn of(c: &CameraConfig) -> Self {
        Self {
            name: c.name.clone(),
            width: c.width,
            height: c.height,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            distortion: c.distortion,
        }
    }
}

/// Marker corners in the marker frame, OpenCV's order (as `estimatePoseSingleMarkers` and
/// `SOLVEPNP_IPPE_SQUARE` expect): (-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2).
pub fn marker_object_points(size: f64) -> [DVec3; 4] {
    let h = size / 2.0;
    [
        DVec3::new(-h, h, 0.0),
        DVec3::new(h, h, 0.0),
        DVec3::new(h, -h, 0.0),
        DVec3::new(-h, -h, 0.0),
    ]
}

/// Whether world point `p` is seen from `c`: in front, inside the image, facing the camera, and not
/// hidden by any box other than the one it lies on.
fn sample_visible(
    cam: &CameraConfig,
    boxes: &[&SceneBox],
    r_cw: &DMat3,
    c: DVec3,
    p: DVec3,
) -> bool {
    let pc = *r_cw * (p - c);
    let Some(px) = cam.project(pc) else {
        return false;
    };
    let (w, h) = (cam.width as f64, cam.height as f64);
    if px.x < -0.5 || px.y < -0.5 || px.x > w - 0.5 || px.y > h - 0.5 {
        return false;
    }
    // Ray parametrised so that t = 1 at the point.
    let o = c.as_vec3();
    let d = (p - c).as_vec3();
    !boxes
        .iter()
        .any(|b| matches!(b.intersect(o, d), Some((t, _)) if t < 1.0 - 1e-4))
}

/// Truth for the view from a robot at `robot` (or an explicit camera pose via [`truth_from`]).
pub fn truth(scene: &Scene, parts: &[PartBox], cam: &CameraConfig, robot: &Pose2) -> FrameTruth {
    let (r_wc, c) = cam.world_pose(robot);
    let mut t = truth_from(scene, parts, cam, &r_wc, c);
    t.robot_pose = PoseDeg {
        x: robot.x,
        y: robot.y,
        theta_deg: robot.theta.to_degrees(),
    };
    t
}

pub fn truth_from(
    scene: &Scene,
    parts: &[PartBox],
    cam: &CameraConfig,
    r_wc: &DMat3,
    c: DVec3,
) -> FrameTruth {
    let part_boxes = Scene::part_boxes(parts);
    let boxes: Vec<&SceneBox> = scene.boxes.iter().chain(part_boxes.iter()).collect();
    let r_cw = r_wc.transpose();
    let mut markers = Vec::new();
    for m in &scene.markers {
        if let Some(t) = marker_truth(m, cam, &boxes, &r_cw, c) {
            markers.push(t);
        }
    }
    FrameTruth {
        camera: Intrinsics::of(cam),
        robot_pose: PoseDeg {
            x: f64::NAN,
            y: f64::NAN,
            theta_deg: f64::NAN,
        },
        camera_position: [c.x, c.y, c.z],
        markers,
    }
}

fn marker_truth(
    m: &SceneMarker,
    cam: &CameraConfig,
    boxes: &[&SceneBox],
    r_cw: &DMat3,
    c: DVec3,
) -> Option<MarkerTruth> {
    let normal = m.rotation.z_axis;
    if (c - m.centre).dot(normal) <= 0.0 {
        return None; // seen from behind (or edge-on)
    }
    let to_world = |p: DVec3| m.centre + m.rotation * p;
    let cell = m.size / 7.0;
    let mut samples = Vec::with_capacity(53);
    for r in 0..7 {
        for col in 0..7 {
            let u = (col as f64 - 3.0) * cell;
            let v = (3.0 - r as f64) * cell;
            samples.push(to_world(DVec3::new(u, v, 0.0)));
        }
    }
    let object = marker_object_points(m.size);
    for p in object {
        samples.push(to_world(p * (1.0 - 1e-4)));
    }
    let visible = samples
        .iter()
        .filter(|&&p| sample_visible(cam, boxes, r_cw, c, p))
        .count();
    if visible == 0 {
        return None;
    }
    let corners = object.map(|p| {
        cam.project(*r_cw * (to_world(p) - c))
            .map(|px: DVec2| [px.x, px.y])
    });
    let r_cm = *r_cw * m.rotation;
    let t_cm = *r_cw * (m.centre - c);
    let rvec = rodrigues_from_matrix(&r_cm);
    Some(MarkerTruth {
        id: m.id,
        kind: if m.on_box.is_some() { "wall" } else { "floor" },
        corners,
        fully_visible: visible == samples.len(),
        visible_fraction: visible as f64 / samples.len() as f64,
        size: m.size,
        rvec: rvec.to_array(),
        tvec: t_cm.to_array(),
    })
}
