//! What both renderers share: the per-camera ray table and its screen tiles, a frame's boxes
//! binned into them, the slab test, the view, a face's shading and the reference's constant
//! tiles. The fast renderer and the reference differ in how they shade pixels, not in these.

use glam::{DMat3, DVec2, DVec3, Mat3, Vec3};

use super::{HALL_LEVEL, LIGHT, TILE};
use crate::camera::CameraConfig;
use crate::camera::scene::{Scene, SceneBox};

pub(super) fn face_shade(n: Vec3) -> f32 {
    0.75 + 0.29 * n.dot(LIGHT)
}

/// Bounds (x min, y min, x max, y max) of the rays of pixels `us` × `vs` of a `w`-wide table.
pub(super) fn ray_bounds(
    rays: &[[f32; 2]],
    w: usize,
    us: std::ops::Range<usize>,
    vs: std::ops::Range<usize>,
) -> [f32; 4] {
    let mut b = [
        f32::INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    ];
    for v in vs {
        for u in us.clone() {
            let [x, y] = rays[v * w + u];
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    b
}

/// Whether two bounds (x min, y min, x max, y max) overlap.
#[inline]
pub(super) fn overlaps(a: &[f32; 4], b: &[f32; 4]) -> bool {
    a[0] <= b[2] && a[2] >= b[0] && a[1] <= b[3] && a[3] >= b[1]
}

/// A camera's ray table and screen tiles, and each frame's boxes binned into the tiles.
pub(super) struct Grid {
    /// Undistorted normalised coordinates (x/z, y/z) of each pixel centre.
    pub rays: Vec<[f32; 2]>,
    pub w: usize,
    pub h: usize,
    /// Per tile, this frame's boxes whose projection may cover it.
    pub tiles: Vec<Vec<u16>>,
    /// Per tile: bounds of its rays' normalised coordinates, including the neighbouring pixels
    /// that supersampling reaches into.
    pub tile_bounds: Vec<[f32; 4]>,
    pub tiles_x: usize,
    pub tiles_y: usize,
    /// This frame's boxes' projected bounds, as binned (empty bounds behind the camera).
    pub box_bounds: Vec<[f32; 4]>,
}

impl Grid {
    pub fn new(camera: &CameraConfig) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut rays = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let p = camera.undistort_pixel(DVec2::new(u as f64, v as f64));
                rays.push([p.x as f32, p.y as f32]);
            }
        }
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut tile_bounds = Vec::with_capacity(tiles_x * tiles_y);
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                tile_bounds.push(ray_bounds(
                    &rays,
                    w,
                    (tx * TILE).saturating_sub(1)..((tx + 1) * TILE + 1).min(w),
                    (ty * TILE).saturating_sub(1)..((ty + 1) * TILE + 1).min(h),
                ));
            }
        }
        Self {
            rays,
            w,
            h,
            tiles: vec![Vec::new(); tiles_x * tiles_y],
            tile_bounds,
            tiles_x,
            tiles_y,
            box_bounds: Vec::new(),
        }
    }

    /// The boxes of the tile that holds pixel (u, v).
    pub fn list(&self, u: usize, v: usize) -> &[u16] {
        &self.tiles[(v / TILE) * self.tiles_x + u / TILE]
    }

    /// Lists, per screen tile, the boxes whose projection may cover it. Works in undistorted
    /// normalised coordinates, where box edges stay straight: the box, clipped to the near plane,
    /// projects inside the bounds of its clipped vertices; tiles know their own bounds.
    pub fn bin_boxes(&mut self, boxes: &[FrameBox], r_wc: &DMat3, c: DVec3) {
        const NEAR: f64 = 1e-3;
        for t in &mut self.tiles {
            t.clear();
        }
        let r_cw = r_wc.transpose();
        self.box_bounds.clear();
        for (bi, b) in boxes.iter().enumerate() {
            let cam: Vec<DVec3> = b
                .corners
                .iter()
                .map(|p| r_cw * (p.as_dvec3() - c))
                .collect();
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            let mut add = |p: DVec3| {
                let (x, y) = (p.x / p.z, p.y / p.z);
                lo = [lo[0].min(x), lo[1].min(y)];
                hi = [hi[0].max(x), hi[1].max(y)];
            };
            for (i, p) in cam.iter().enumerate() {
                if p.z >= NEAR {
                    add(*p);
                }
                for bit in [1usize, 2, 4] {
                    let q = cam[i | bit];
                    if i & bit == 0 && (p.z >= NEAR) != (q.z >= NEAR) {
                        let t = (NEAR - p.z) / (q.z - p.z);
                        add(p.lerp(q, t));
                    }
                }
            }
            let (lo, hi) = ([lo[0] as f32, lo[1] as f32], [hi[0] as f32, hi[1] as f32]);
            self.box_bounds.push([lo[0], lo[1], hi[0], hi[1]]);
            if lo[0] > hi[0] {
                continue; // wholly behind the camera
            }
            let bounds = [lo[0], lo[1], hi[0], hi[1]];
            for (t, tb) in self.tiles.iter_mut().zip(&self.tile_bounds) {
                if overlaps(&bounds, tb) {
                    t.push(bi as u16);
                }
            }
        }
    }
}

/// A box prepared for one frame: its bounds relative to the camera, in its own frame.
pub(super) struct FrameBox<'a> {
    pub src: &'a SceneBox,
    pub corners: [Vec3; 8],
    /// Box-from-world rotation; `None` for axis-aligned boxes (most of the level).
    pub rot_t: Option<Mat3>,
    /// Box min and max corners minus the camera centre, in the box frame.
    pub rel_min: Vec3,
    pub rel_max: Vec3,
}

impl<'a> FrameBox<'a> {
    pub fn new(src: &'a SceneBox, o: Vec3) -> Self {
        let aligned = src.axes == Mat3::IDENTITY;
        let rot_t = (!aligned).then(|| src.axes.transpose());
        let ol = match rot_t {
            Some(r) => r * (o - src.centre),
            None => o - src.centre,
        };
        Self {
            src,
            corners: src.corners(),
            rot_t,
            rel_min: -src.half - ol,
            rel_max: src.half - ol,
        }
    }

    /// Entry distance and face for the ray `o + t·d` (`inv` = 1/d, for aligned boxes).
    #[inline(always)]
    pub fn hit(&self, d: Vec3, inv: Vec3) -> Option<(f32, usize)> {
        let (inv, neg) = match self.rot_t {
            Some(r) => {
                let dl = r * d;
                (dl.recip(), dl.cmplt(Vec3::ZERO))
            }
            None => (inv, d.cmplt(Vec3::ZERO)),
        };
        let t1 = self.rel_min * inv;
        let t2 = self.rel_max * inv;
        let near = t1.min(t2);
        let far = t1.max(t2);
        let tmin = near.max_element();
        let tmax = far.min_element();
        if !(tmin <= tmax && tmin > 0.0) {
            return None;
        }
        let axis = if near.x == tmin {
            0
        } else if near.y == tmin {
            1
        } else {
            2
        };
        Some((tmin, 2 * axis + usize::from(neg.test(axis))))
    }
}

/// The camera of one frame: its centre and axes in the world.
pub(super) struct View {
    pub o: Vec3,
    pub cx: Vec3,
    pub cy: Vec3,
    pub cz: Vec3,
}

impl View {
    pub fn new(r_wc: &DMat3, c: DVec3) -> Self {
        Self {
            o: c.as_vec3(),
            cx: r_wc.x_axis.as_vec3(),
            cy: r_wc.y_axis.as_vec3(),
            cz: r_wc.z_axis.as_vec3(),
        }
    }
}

/// The value of every pixel of a tile without boxes when it provably has one: all its rays leave
/// upwards (the hall), or all land on the sheet in floor buckets with nothing printed. Exact: the
/// tile's rays lie in the rectangle `b` of normalised coordinates, whose floor footprint is the
/// convex quad of its corners' hits.
pub(super) fn constant_tile(scene: &Scene, view: &View, b: &[f32; 4]) -> Option<f32> {
    let corners = [(b[0], b[1]), (b[2], b[1]), (b[2], b[3]), (b[0], b[3])];
    let dirs = corners.map(|(x, y)| view.cz + view.cx * x + view.cy * y);
    if dirs.iter().all(|d| d.z >= 0.0) {
        return Some(HALL_LEVEL);
    }
    if !dirs.iter().all(|d| d.z < 0.0) {
        return None;
    }
    let (mut lo, mut hi) = (
        glam::Vec2::splat(f32::INFINITY),
        glam::Vec2::splat(f32::NEG_INFINITY),
    );
    for d in dirs {
        let t = -view.o.z / d.z;
        let p = glam::Vec2::new(view.o.x + t * d.x, view.o.y + t * d.y);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    scene.floor_is_plain(lo, hi).then_some(scene.floor_albedo)
}
