//! Blocks of pixels that provably show one value, so the renderer fills them without casting a
//! ray per pixel.
//!
//! A block's rays lie in a rectangle of undistorted normalised coordinates; the four rays
//! through its corners span a pyramid that holds every ray of the block. Surfaces are planar and
//! the regions of one value on them (a marker cell, a strip of an outline, plain floor or plain
//! wall) are convex, so where the four corner rays land in one region, every ray of the block
//! does. Which surface a ray meets first is proved the same way: the corner rays all enter one
//! face of one box, and every other box is farther from the camera than the farthest of those
//! four hits. Each test keeps a margin (a tenth of a millimetre for a face's edges and the floor,
//! a millimetre or a thousandth of a marker cell for regions of the print, a relative 1e-5 on
//! distances: thousands of times the floats' rounding) so that the per-pixel floats of
//! [`super::shade4`] cannot land elsewhere; the result is then the very value
//! `shade` computes, and the frames stay byte-identical to the reference ray caster's (tested).

use glam::{Vec2, Vec3};

use super::{FrameBox, HALL_LEVEL, HALL_RADIUS, View, face_shade};
use crate::camera::scene::{INK_ALBEDO, PAPER_ALBEDO, QUIET_HALF, Scene, marker_albedo};

/// Margin on the z component of a ray direction (the horizon).
const M_DIR: f32 = 1e-6;
/// Margin in the world (m).
const M_WORLD: f32 = 1e-4;
/// Margin in marker cells.
const M_CELL: f32 = 1e-3;
/// Relative margin on distances.
const M_REL: f32 = 1e-5;
/// Floor buckets a footprint may span before the block is left to per-pixel shading.
const MAX_BUCKETS: usize = 16;

/// Where a convex region of a surface stands against a convex footprint.
enum Fit {
    /// No point of the footprint lies in the region.
    Outside,
    /// Every point of the footprint lies in the region, which has this albedo.
    Inside(f32),
    /// Unknown or mixed.
    Mixed,
}

/// The one value every ray in the rectangle `b` (x min, y min, x max, y max of normalised
/// coordinates) would be shaded with by [`super::shade4`] over the boxes `list`, when provable.
/// `items` is scratch space.
pub(super) fn uniform(
    scene: &Scene,
    boxes: &[FrameBox],
    list: &[u16],
    view: &View,
    b: &[f32; 4],
    items: &mut Vec<u32>,
) -> Option<f32> {
    let corners = [(b[0], b[1]), (b[2], b[1]), (b[2], b[3]), (b[0], b[3])];
    let dirs = corners.map(|(x, y)| view.cz + view.cx * x + view.cy * y);
    if list.is_empty() {
        return floor_or_hall(scene, view, &dirs, items);
    }
    let (front, face, hits, dmax) = front_face(boxes, list, &dirs)?;
    // Every other box lies beyond the farthest hit, so none is met first.
    let reach = dmax * (1.0 + M_REL) + M_WORLD;
    for &bi in list {
        if usize::from(bi) != front && distance(&boxes[usize::from(bi)]) <= reach {
            return None;
        }
    }
    let world = hits.map(|t_d| view.o + t_d);
    // Above the floor: along a downward ray the face comes before the floor.
    if world.iter().any(|p| p.z <= M_WORLD) {
        return None;
    }
    let src = boxes[front].src;
    let mut albedo = src.albedo;
    for d in &src.face_decals[face] {
        let uv = world.map(|p| {
            let r = p - d.centre;
            Vec2::new(r.dot(d.ax) * d.inv_cell, r.dot(d.ay) * d.inv_cell)
        });
        if separated(&uv, Vec2::ZERO, Vec2::splat(QUIET_HALF)) {
            continue;
        }
        if !inside(&uv, Vec2::ZERO, Vec2::splat(QUIET_HALF)) {
            return None;
        }
        albedo = match marker_fit(&uv, d.cells) {
            Fit::Inside(a) => a,
            Fit::Outside => PAPER_ALBEDO,
            Fit::Mixed => return None,
        };
        break;
    }
    Some(albedo * face_shade(src.face_normal(face)))
}

/// The box in `list` whose one face all four rays enter (well inside its edges) nearest the
/// camera: its index, the face, each ray's hit as `t · d`, and the farthest hit's distance.
fn front_face(
    boxes: &[FrameBox],
    list: &[u16],
    dirs: &[Vec3; 4],
) -> Option<(usize, usize, [Vec3; 4], f32)> {
    let mut best: Option<(usize, usize, [Vec3; 4], f32)> = None;
    'boxes: for &bi in list {
        let b = &boxes[usize::from(bi)];
        let mut face = None;
        let mut hits = [Vec3::ZERO; 4];
        let mut dmax = 0.0f32;
        for (k, &d) in dirs.iter().enumerate() {
            let dl = match b.rot_t {
                Some(r) => r * d,
                None => d,
            };
            // The face this ray enters: the first plane it crosses into the box's slab on
            // some axis, with the crossing inside the other two slabs.
            let mut found = None;
            for a in 0..3 {
                let (plane, f) = if dl[a] > 0.0 {
                    (b.rel_min[a], 2 * a)
                } else if dl[a] < 0.0 {
                    (b.rel_max[a], 2 * a + 1)
                } else {
                    continue;
                };
                let t = plane / dl[a];
                if t <= 0.0 {
                    continue;
                }
                let q = dl * t;
                let ok = (0..3)
                    .filter(|&c| c != a)
                    .all(|c| q[c] > b.rel_min[c] + M_WORLD && q[c] < b.rel_max[c] - M_WORLD);
                if ok {
                    found = Some((f, t));
                    break;
                }
            }
            let Some((f, t)) = found else {
                continue 'boxes;
            };
            if face.is_some_and(|g| g != f) {
                continue 'boxes;
            }
            face = Some(f);
            hits[k] = d * t;
            dmax = dmax.max(hits[k].length());
        }
        let Some(face) = face else { continue };
        if best.as_ref().is_none_or(|b| dmax < b.3) {
            best = Some((usize::from(bi), face, hits, dmax));
        }
    }
    best
}

/// Distance from the camera to the nearest point of the box.
fn distance(b: &FrameBox) -> f32 {
    let gap = b.rel_min.max(Vec3::ZERO) + (-b.rel_max).max(Vec3::ZERO);
    gap.length()
}

/// Floor-only blocks: the hall above the horizon, the surround beyond the sheet, or one region
/// of the sheet's print.
fn floor_or_hall(
    scene: &Scene,
    view: &View,
    dirs: &[Vec3; 4],
    items: &mut Vec<u32>,
) -> Option<f32> {
    if dirs.iter().all(|d| d.z > M_DIR) {
        return Some(HALL_LEVEL);
    }
    if !dirs.iter().all(|d| d.z < -M_DIR) {
        return None;
    }
    let foot = dirs.map(|d| {
        let t = -view.o.z / d.z;
        Vec2::new(view.o.x + t * d.x, view.o.y + t * d.y)
    });
    if !inside(&foot, Vec2::ZERO, Vec2::splat(HALL_RADIUS)) {
        return None;
    }
    let half = scene.floor_half;
    if separated(&foot, Vec2::ZERO, half) {
        return Some(scene.surround_albedo);
    }
    if !inside(&foot, Vec2::ZERO, half) {
        return None;
    }
    // The print: the items of every bucket the footprint's bounds touch, in the buckets' order
    // (ascending), the first that is not clear of the footprint decides.
    let (mut lo, mut hi) = (foot[0], foot[0]);
    for p in &foot[1..] {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let inv = scene.grid_inv;
    let cell = |v: f32, h: f32, n: usize| (((v + h) * inv) as usize).min(n - 1);
    let (c0, c1) = (
        cell(lo.x - M_WORLD, half.x, scene.grid_cols),
        cell(hi.x + M_WORLD, half.x, scene.grid_cols),
    );
    let (r0, r1) = (
        cell(lo.y - M_WORLD, half.y, scene.grid_rows),
        cell(hi.y + M_WORLD, half.y, scene.grid_rows),
    );
    if (c1 - c0 + 1) * (r1 - r0 + 1) > MAX_BUCKETS {
        return None;
    }
    items.clear();
    for r in r0..=r1 {
        let (a, b) = (r * scene.grid_cols + c0, r * scene.grid_cols + c1 + 1);
        items.extend_from_slice(
            &scene.grid_items[scene.grid_start[a] as usize..scene.grid_start[b] as usize],
        );
    }
    items.sort_unstable();
    items.dedup();
    let n = scene.floor_decals.len() as u32;
    for &item in items.iter() {
        let fit = if item < n {
            let d = &scene.floor_decals[item as usize];
            let uv = foot.map(|p| {
                let (rx, ry) = (p.x - d.centre.x, p.y - d.centre.y);
                Vec2::new(
                    (rx * d.ax.x + ry * d.ax.y) * d.inv_cell,
                    (rx * d.ay.x + ry * d.ay.y) * d.inv_cell,
                )
            });
            marker_fit(&uv, d.cells)
        } else {
            let o = &scene.outlines[(item - n) as usize];
            let rel = foot.map(|p| p - o.centre);
            if separated(&rel, Vec2::ZERO, o.outer) || inside(&rel, Vec2::ZERO, o.inner) {
                Fit::Outside
            } else if inside(&rel, Vec2::ZERO, o.outer)
                && (rel.iter().all(|p| p.x > o.inner.x + M_WORLD)
                    || rel.iter().all(|p| p.x < -o.inner.x - M_WORLD)
                    || rel.iter().all(|p| p.y > o.inner.y + M_WORLD)
                    || rel.iter().all(|p| p.y < -o.inner.y - M_WORLD))
            {
                Fit::Inside(INK_ALBEDO)
            } else {
                Fit::Mixed
            }
        };
        match fit {
            Fit::Outside => {}
            Fit::Inside(a) => return Some(a),
            Fit::Mixed => return None,
        }
    }
    Some(scene.floor_albedo)
}

/// A marker's square of 7 × 7 cells (coordinates in cells from its centre) against a footprint.
fn marker_fit(uv: &[Vec2; 4], cells: u64) -> Fit {
    let half = Vec2::splat(3.5);
    if separated(uv, Vec2::ZERO, half) {
        return Fit::Outside;
    }
    if !inside(uv, Vec2::ZERO, half) {
        return Fit::Mixed;
    }
    // One cell: the same column and row for every corner, clear of the cell's edges.
    let cell = |p: Vec2| {
        let (cu, cv) = (p.x + 3.5, 3.5 - p.y);
        let clear = |c: f32| c - c.floor() > M_CELL && c.floor() + 1.0 - c > M_CELL;
        (clear(cu) && clear(cv)).then_some((cu.floor(), cv.floor()))
    };
    let Some(c0) = cell(uv[0]) else {
        return Fit::Mixed;
    };
    if uv[1..].iter().any(|&p| cell(p) != Some(c0)) {
        return Fit::Mixed;
    }
    let centre = (uv[0] + uv[1] + uv[2] + uv[3]) / 4.0;
    marker_albedo(centre.x, centre.y, cells).map_or(Fit::Mixed, Fit::Inside)
}

/// Whether all points lie beyond one side of the rectangle `centre ± half`, by the margin (the
/// larger of the world's and the cell's: coordinates are in metres or in cells).
fn separated(p: &[Vec2; 4], centre: Vec2, half: Vec2) -> bool {
    let m = M_WORLD.max(M_CELL);
    p.iter().all(|q| q.x - centre.x >= half.x + m)
        || p.iter().all(|q| q.x - centre.x <= -half.x - m)
        || p.iter().all(|q| q.y - centre.y >= half.y + m)
        || p.iter().all(|q| q.y - centre.y <= -half.y - m)
}

/// Whether all points lie inside the rectangle `centre ± half`, by the margin.
fn inside(p: &[Vec2; 4], centre: Vec2, half: Vec2) -> bool {
    let m = M_WORLD.max(M_CELL);
    p.iter()
        .all(|q| (q.x - centre.x).abs() < half.x - m && (q.y - centre.y).abs() < half.y - m)
}
