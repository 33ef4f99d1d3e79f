//! The world as the renderer sees it: oriented boxes (solids and parts) and marker decals on the
//! floor and on box faces, in f32 for the per-pixel loop. Knows no level: [`crate::field`] builds a
//! scene from one, once per level; parts are added per frame from their current poses.

use glam::{DMat3, DVec3, Mat3, Vec2, Vec3};

/// Cells per marker side including the black border (5 × 5 bits + border).
pub const MARKER_CELLS: f32 = 7.0;
/// Half side of the printed paper around a wall marker, in cells (one white cell of quiet zone).
pub const QUIET_HALF: f32 = 4.5;
/// Reflectance of the black print.
pub const INK_ALBEDO: f32 = 0.05;
/// Reflectance of the white paper wall markers are printed on.
pub const PAPER_ALBEDO: f32 = 0.92;

/// A marker's pattern as a 7 × 7 mask: bit `r * 7 + c` set when cell (row r from the printed
/// top, column c from the left) is white. Border cells are black.
pub fn marker_cells(dict: &crate::aruco::Dictionary, code: u32) -> u64 {
    let mut mask = 0u64;
    for r in 0..5 {
        for c in 0..5 {
            if dict.bit(code, r, c) {
                mask |= 1 << ((r + 1) * 7 + c + 1);
            }
        }
    }
    mask
}

/// Albedo of a marker at marker-plane coordinates (u right, v up) measured in cells from its
/// centre, or `None` outside the black square.
#[inline]
pub fn marker_albedo(u: f32, v: f32, cells: u64) -> Option<f32> {
    if u.abs() >= 3.5 || v.abs() >= 3.5 {
        return None;
    }
    let c = (u + 3.5) as u32;
    let r = (3.5 - v) as u32;
    let white = (cells >> (r.min(6) * 7 + c.min(6))) & 1 == 1;
    Some(if white { PAPER_ALBEDO } else { INK_ALBEDO })
}

/// A marker in world coordinates (f64, for ground truth).
#[derive(Debug, Clone)]
pub struct SceneMarker {
    pub id: u32,
    pub size: f64,
    pub centre: DVec3,
    /// Columns: marker x (right), y (up as printed), z (out of the printed face), in the world.
    pub rotation: DMat3,
    /// Index of the box the marker is printed on (wall markers), `None` on the floor.
    pub on_box: Option<usize>,
    pub cells: u64,
}

/// A marker decal on a plane, for the per-pixel loop.
#[derive(Debug, Clone, Copy)]
pub struct Decal {
    pub centre: Vec3,
    pub ax: Vec3,
    pub ay: Vec3,
    /// 1 / cell size (1/m).
    pub inv_cell: f32,
    pub cells: u64,
}

/// A printed rectangular outline on the floor.
#[derive(Debug, Clone, Copy)]
pub struct Outline {
    pub centre: Vec2,
    pub outer: Vec2,
    pub inner: Vec2,
}

/// An oriented box.
#[derive(Debug, Clone)]
pub struct SceneBox {
    pub centre: Vec3,
    /// World-from-box rotation.
    pub axes: Mat3,
    pub half: Vec3,
    pub albedo: f32,
    /// Wall-marker decals on each face: index 2·axis + (0 for −, 1 for +).
    pub face_decals: [Vec<Decal>; 6],
}

impl SceneBox {
    pub fn axis_aligned(min: DVec3, max: DVec3, albedo: f32) -> Self {
        Self {
            centre: ((min + max) / 2.0).as_vec3(),
            axes: Mat3::IDENTITY,
            half: ((max - min) / 2.0).as_vec3(),
            albedo,
            face_decals: Default::default(),
        }
    }

    /// The 8 corners in the world.
    pub fn corners(&self) -> [Vec3; 8] {
        let mut out = [Vec3::ZERO; 8];
        for (i, o) in out.iter_mut().enumerate() {
            let s = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            *o = self.centre + self.axes * (s * self.half);
        }
        out
    }

    /// Ray hit: (t, face index) for the entry point with t > 0, ray `o + t d`.
    #[inline]
    pub fn intersect(&self, o: Vec3, d: Vec3) -> Option<(f32, usize)> {
        let rel = o - self.centre;
        let ol = self.axes.transpose() * rel;
        let dl = self.axes.transpose() * d;
        let mut tmin = f32::NEG_INFINITY;
        let mut tmax = f32::INFINITY;
        let mut face = 0usize;
        for a in 0..3 {
            let inv = 1.0 / dl[a];
            let t1 = (-self.half[a] - ol[a]) * inv;
            let t2 = (self.half[a] - ol[a]) * inv;
            let (near, far) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
            if near > tmin {
                tmin = near;
                face = 2 * a + usize::from(dl[a] < 0.0);
            }
            if far < tmax {
                tmax = far;
            }
        }
        (tmin <= tmax && tmin > 0.0).then_some((tmin, face))
    }

    /// Outward normal of a face, in the world.
    pub fn face_normal(&self, face: usize) -> Vec3 {
        let a = face / 2;
        let sign = if face % 2 == 1 { 1.0 } else { -1.0 };
        self.axes.col(a) * sign
    }
}

/// Everything static the renderer needs from a level.
#[derive(Debug, Clone)]
pub struct Scene {
    pub floor_half: Vec2,
    pub floor_albedo: f32,
    pub surround_albedo: f32,
    pub boxes: Vec<SceneBox>,
    pub markers: Vec<SceneMarker>,
    pub floor_decals: Vec<Decal>,
    pub outlines: Vec<Outline>,
    /// Floor bucket grid: cell size, columns, rows, and per bucket a list of floor items
    /// (index into `floor_decals`, or `outlines` offset by `floor_decals.len()`).
    pub grid_cell: f32,
    /// `1 / grid_cell`, set by [`Scene::build_grid`] (a division per floor lookup saved).
    pub grid_inv: f32,
    pub grid_cols: usize,
    pub grid_rows: usize,
    pub grid_start: Vec<u32>,
    pub grid_items: Vec<u32>,
}

/// A part (or any moving box) to draw this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartBox {
    pub centre: DVec3,
    pub rotation: DMat3,
    pub half: DVec3,
    pub albedo: f32,
}

impl Scene {
    /// Indexes the floor decals and outlines in a bucket grid; call once the scene is filled.
    pub fn build_grid(&mut self) {
        let cell = self.grid_cell;
        self.grid_inv = 1.0 / cell;
        let cols = ((2.0 * self.floor_half.x / cell).ceil() as usize).max(1);
        let rows = ((2.0 * self.floor_half.y / cell).ceil() as usize).max(1);
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); cols * rows];
        let to_cell = |x: f32, y: f32| {
            (
                (((x + self.floor_half.x) / cell).floor().max(0.0) as usize).min(cols - 1),
                (((y + self.floor_half.y) / cell).floor().max(0.0) as usize).min(rows - 1),
            )
        };
        for (i, d) in self.floor_decals.iter().enumerate() {
            let r = 3.5 / d.inv_cell * (d.ax.x.abs() + d.ax.y.abs());
            let (c0, r0) = to_cell(d.centre.x - r, d.centre.y - r);
            let (c1, r1) = to_cell(d.centre.x + r, d.centre.y + r);
            for row in r0..=r1 {
                for col in c0..=c1 {
                    buckets[row * cols + col].push(i as u32);
                }
            }
        }
        let n = self.floor_decals.len() as u32;
        for (i, o) in self.outlines.iter().enumerate() {
            let (c0, r0) = to_cell(o.centre.x - o.outer.x, o.centre.y - o.outer.y);
            let (c1, r1) = to_cell(o.centre.x + o.outer.x, o.centre.y + o.outer.y);
            for row in r0..=r1 {
                for col in c0..=c1 {
                    // Skip buckets wholly inside the inner rectangle: nothing printed there.
                    let x0 = col as f32 * cell - self.floor_half.x - o.centre.x;
                    let y0 = row as f32 * cell - self.floor_half.y - o.centre.y;
                    let inside = x0 > -o.inner.x
                        && x0 + cell < o.inner.x
                        && y0 > -o.inner.y
                        && y0 + cell < o.inner.y;
                    if !inside {
                        buckets[row * cols + col].push(n + i as u32);
                    }
                }
            }
        }
        self.grid_cols = cols;
        self.grid_rows = rows;
        self.grid_start = Vec::with_capacity(cols * rows + 1);
        self.grid_items.clear();
        for b in &buckets {
            self.grid_start.push(self.grid_items.len() as u32);
            self.grid_items.extend_from_slice(b);
        }
        self.grid_start.push(self.grid_items.len() as u32);
    }

    /// Whether the floor rectangle [lo, hi] lies on the sheet with nothing printed in its buckets
    /// (a margin covers rounding at bucket edges).
    pub fn floor_is_plain(&self, lo: Vec2, hi: Vec2) -> bool {
        let m = 1e-4;
        let (lo, hi) = (lo - Vec2::splat(m), hi + Vec2::splat(m));
        if lo.x < -self.floor_half.x
            || lo.y < -self.floor_half.y
            || hi.x > self.floor_half.x
            || hi.y > self.floor_half.y
        {
            return false;
        }
        let inv = self.grid_inv;
        let c0 = (((lo.x + self.floor_half.x) * inv) as usize).min(self.grid_cols - 1);
        let c1 = (((hi.x + self.floor_half.x) * inv) as usize).min(self.grid_cols - 1);
        let r0 = (((lo.y + self.floor_half.y) * inv) as usize).min(self.grid_rows - 1);
        let r1 = (((hi.y + self.floor_half.y) * inv) as usize).min(self.grid_rows - 1);
        (r0..=r1).all(|r| {
            let (a, b) = (r * self.grid_cols + c0, r * self.grid_cols + c1 + 1);
            self.grid_start[a] == self.grid_start[b]
        })
    }

    /// Albedo of the floor at (x, y).
    #[inline]
    pub fn floor_albedo_at(&self, x: f32, y: f32) -> f32 {
        if x.abs() > self.floor_half.x || y.abs() > self.floor_half.y {
            return self.surround_albedo;
        }
        let inv = self.grid_inv;
        let col = (((x + self.floor_half.x) * inv) as usize).min(self.grid_cols - 1);
        let row = (((y + self.floor_half.y) * inv) as usize).min(self.grid_rows - 1);
        let b = row * self.grid_cols + col;
        let n = self.floor_decals.len() as u32;
        for &item in &self.grid_items[self.grid_start[b] as usize..self.grid_start[b + 1] as usize]
        {
            if item < n {
                let d = &self.floor_decals[item as usize];
                let rx = x - d.centre.x;
                let ry = y - d.centre.y;
                let u = (rx * d.ax.x + ry * d.ax.y) * d.inv_cell;
                let v = (rx * d.ay.x + ry * d.ay.y) * d.inv_cell;
                if let Some(a) = marker_albedo(u, v, d.cells) {
                    return a;
                }
            } else {
                let o = &self.outlines[(item - n) as usize];
                let dx = (x - o.centre.x).abs();
                let dy = (y - o.centre.y).abs();
                if dx < o.outer.x && dy < o.outer.y && !(dx < o.inner.x && dy < o.inner.y) {
                    return INK_ALBEDO;
                }
            }
        }
        self.floor_albedo
    }

    /// Albedo of face `face` of `b` at world point `p`.
    #[inline]
    pub fn face_albedo_at(b: &SceneBox, face: usize, p: Vec3) -> f32 {
        for d in &b.face_decals[face] {
            let r = p - d.centre;
            let u = r.dot(d.ax) * d.inv_cell;
            let v = r.dot(d.ay) * d.inv_cell;
            if u.abs() < QUIET_HALF && v.abs() < QUIET_HALF {
                return marker_albedo(u, v, d.cells).unwrap_or(PAPER_ALBEDO);
            }
        }
        b.albedo
    }

    /// Turns moving parts into boxes for this frame.
    pub fn part_boxes(parts: &[PartBox]) -> Vec<SceneBox> {
        parts
            .iter()
            .map(|p| SceneBox {
                centre: p.centre.as_vec3(),
                axes: p.rotation.as_mat3(),
                half: p.half.as_vec3(),
                albedo: p.albedo,
                face_decals: Default::default(),
            })
            .collect()
    }
}

/// The decal of a marker, for the per-pixel loop.
pub fn decal_of(m: &SceneMarker) -> Decal {
    Decal {
        centre: m.centre.as_vec3(),
        ax: m.rotation.x_axis.as_vec3(),
        ay: m.rotation.y_axis.as_vec3(),
        inv_cell: (MARKER_CELLS as f64 / m.size) as f32,
        cells: m.cells,
    }
}
