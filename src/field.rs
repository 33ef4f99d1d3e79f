//! The field of a run: a loaded level assembled into what the subsystems below it consume, so that
//! none of them needs to know the level format. The one place that turns a level into the render
//! scene ([`render_scene`]), the parts into boxes for the renderer ([`part_boxes`],
//! [`parts_at_rest`]) and the markers into the detector's sizes ([`marker_sizes`]).
//!
//! Owns no state of its own but [`Field`], the level and its scene shared read-only by a run.

use crate::math::det;
use std::sync::Arc;

use bevy::prelude::Resource;
use glam::{DVec3, Vec2};

use crate::camera::scene::{
    Outline, PartBox, Scene, SceneBox, SceneMarker, decal_of, marker_cells,
};
use crate::level::{Level, LoadedLevel, PartKind};
use crate::math::rotation_fixed_zyx;
use crate::physics::Physics;
use crate::vision::MarkerSizes;

/// The level of a run and its render scene, shared read-only.
#[derive(Debug, Clone, Resource)]
pub struct Field {
    pub level: Arc<LoadedLevel>,
    pub scene: Arc<Scene>,
}

impl Field {
    pub fn new(level: Arc<LoadedLevel>) -> Self {
        let scene = Arc::new(render_scene(&level));
        Self { level, scene }
    }
}

/// The level as the renderer sees it: solids as boxes, markers as decals on the floor and on the
/// faces of the solids they are printed on, the printed outlines.
pub fn render_scene(l: &LoadedLevel) -> Scene {
    let lv = &l.level;
    let t = |p: (f64, f64, f64)| DVec3::new(p.0, p.1, p.2);
    let mut boxes: Vec<SceneBox> = lv
        .solids
        .iter()
        .map(|s| SceneBox::axis_aligned(t(s.min), t(s.max), s.albedo as f32))
        .collect();
    let mut markers = Vec::new();
    let mut floor_decals = Vec::new();
    for m in &lv.floor_markers {
        let code = l.dictionary.code(m.id).unwrap_or(0);
        let rotation = det::rot_z(m.rot_deg.to_radians());
        let centre = DVec3::new(m.centre.0, m.centre.1, 0.0);
        let sm = SceneMarker {
            id: m.id,
            size: m.size,
            centre,
            rotation,
            on_box: None,
            cells: marker_cells(l.dictionary, code),
        };
        floor_decals.push(decal_of(&sm));
        markers.push(sm);
    }
    for m in &lv.wall_markers {
        let code = l.dictionary.code(m.id).unwrap_or(0);
        let (rx, ry, rz) = m.rot_deg;
        let rotation = rotation_fixed_zyx(rx.to_radians(), ry.to_radians(), rz.to_radians());
        let centre = t(m.centre);
        let behind = centre - rotation.z_axis * 0.001;
        let on_box = lv
            .solids
            .iter()
            .position(|s| s.contains((behind.x, behind.y, behind.z), -1e-6));
        let sm = SceneMarker {
            id: m.id,
            size: m.size,
            centre,
            rotation,
            on_box,
            cells: marker_cells(l.dictionary, code),
        };
        if let Some(b) = on_box {
            let n = rotation.z_axis.as_vec3();
            let face = (0..6)
                .max_by(|&a, &b2| {
                    let da = boxes[b].face_normal(a).dot(n);
                    let db = boxes[b].face_normal(b2).dot(n);
                    da.total_cmp(&db)
                })
                .unwrap_or(0);
            boxes[b].face_decals[face].push(decal_of(&sm));
        }
        markers.push(sm);
    }
    let mut outlines = Vec::new();
    if let Some(f) = &lv.floor.frame {
        let outer = Vec2::new(f.size.0 as f32, f.size.1 as f32) / 2.0;
        outlines.push(Outline {
            centre: Vec2::ZERO,
            outer,
            inner: outer - Vec2::splat(f.line_width as f32),
        });
    }
    let w = lv.floor.slot_outline_width as f32;
    if w > 0.0 {
        for s in &lv.slots {
            // The printed line runs just inside the footprint (59 × 89 mm for 60 × 90).
            let outer =
                Vec2::new(s.footprint.0 as f32, s.footprint.1 as f32) / 2.0 - Vec2::splat(0.0005);
            outlines.push(Outline {
                centre: Vec2::new(s.centre.0 as f32, s.centre.1 as f32),
                outer,
                inner: outer - Vec2::splat(w),
            });
        }
    }
    let floor_half = Vec2::new(lv.floor.size.0 as f32, lv.floor.size.1 as f32) / 2.0;
    let mut scene = Scene {
        floor_half,
        floor_albedo: lv.floor.albedo as f32,
        surround_albedo: lv.floor.surround_albedo as f32,
        boxes: std::mem::take(&mut boxes),
        markers,
        floor_decals,
        outlines,
        grid_cell: 0.04,
        grid_inv: 0.0,
        grid_cols: 0,
        grid_rows: 0,
        grid_start: Vec::new(),
        grid_items: Vec::new(),
    };
    scene.build_grid();
    scene
}

/// The parts where the physics has them, as boxes for the renderer.
pub fn part_boxes(physics: &Physics) -> Vec<PartBox> {
    physics
        .parts
        .iter()
        .zip(physics.part_poses())
        .map(|(p, pose)| PartBox {
            centre: pose.centre,
            rotation: pose.rotation,
            half: p.half,
            albedo: part_albedo(p.kind),
        })
        .collect()
}

/// The level's parts at their spawn poses, as boxes (for a frame rendered without a run).
pub fn parts_at_rest(level: &LoadedLevel) -> Vec<PartBox> {
    part_boxes(&Physics::new(level, level.level.start_pose.into(), 0.01))
}

/// Grey level of a part type as the grayscale camera sees it (luminance of blue, green, red).
pub fn part_albedo(kind: PartKind) -> f32 {
    match kind {
        PartKind::Blue => 0.25,
        PartKind::Green => 0.55,
        PartKind::Red => 0.4,
    }
}

/// The side of every marker of the level, for the detector's pose estimates.
pub fn marker_sizes(level: &Level) -> MarkerSizes {
    let floor = level.floor_markers.iter().map(|m| (m.id, m.size));
    MarkerSizes::from_sizes(floor.chain(level.wall_markers.iter().map(|m| (m.id, m.size))))
}
