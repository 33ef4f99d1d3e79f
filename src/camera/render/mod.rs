//! CPU renderer of the robot's camera: the level's floor, markers, walls and parts, drawn into
//! an 8-bit grayscale frame. Deterministic (same inputs → identical bytes): single-threaded,
//! fixed evaluation order, seeded noise.
//!
//! Written here rather than on a GPU so that headless runs, CI and datasets get bit-identical
//! frames on any machine. The scene is small (one floor plane, a few dozen boxes), so it is a ray
//! caster: a per-camera table of undistorted ray directions (lens distortion costs nothing per
//! frame), the floor as a plane with a bucket grid of decals, boxes tested only in the screen
//! tiles their projected bounds cover, and anti-aliasing by adaptive supersampling (4 × 4
//! samples where neighbouring pixels differ).

use glam::{DMat3, DVec2, DVec3, Mat3, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

mod blocks;
mod reference;
pub use reference::ReferenceRenderer;

use super::CameraConfig;
use super::scene::{PartBox, Scene, SceneBox};
use crate::math::Pose2;

/// An 8-bit grayscale image, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

impl Frame {
    pub fn get(&self, x: u32, y: u32) -> u8 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Encodes as an 8-bit grayscale PNG.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new(&mut out);
        // Writing into a Vec cannot fail for a well-formed buffer.
        let _ = image::ImageEncoder::write_image(
            enc,
            &self.pixels,
            self.width,
            self.height,
            image::ExtendedColorType::L8,
        );
        out
    }
}

/// Image effects applied after shading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderOptions {
    /// Exposure gain (1 = nominal).
    pub gain: f32,
    /// Gaussian blur sigma (px); 0 = none.
    pub blur_sigma: f32,
    /// Gaussian pixel noise sigma (grey levels); 0 = none.
    pub noise_sigma: f32,
    /// Seed of the pixel noise.
    pub noise_seed: u64,
    /// Supersample edges (off only for benchmarks and tests of the raw pass).
    pub antialias: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            gain: 1.0,
            blur_sigma: 0.0,
            noise_sigma: 0.0,
            noise_seed: 0,
            antialias: true,
        }
    }
}

/// Grey level of full white at gain 1.
const WHITE_LEVEL: f32 = 250.0;
/// Grey level of rays that leave the field upwards (the hall).
const HALL_LEVEL: f32 = 0.35;
/// Past this distance (m) the hall floor gives way to the hall wall.
const HALL_RADIUS: f32 = 4.0;
/// Light direction for box shading (floor and tops get full light).
const LIGHT: Vec3 = Vec3::new(0.3, -0.4, 0.866);
const TILE: usize = 16;
/// Side of the blocks a tile is split into where it does not have one value as a whole.
const BLOCK: usize = 4;
/// Neighbouring first-pass values further apart than this (in 0..1 units) get supersampled.
const EDGE_THRESHOLD: f32 = 0.01;
const SUBSAMPLES: usize = 4;

fn face_shade(n: Vec3) -> f32 {
    0.75 + 0.29 * n.dot(LIGHT)
}

/// A renderer for one camera: owns the ray table and scratch buffers (reused across frames).
pub struct Renderer {
    camera: CameraConfig,
    /// Undistorted normalised coordinates (x/z, y/z) of each pixel centre.
    rays: Vec<[f32; 2]>,
    base: Vec<f32>,
    out: Vec<f32>,
    tiles: Vec<Vec<u16>>,
    /// Per tile: bounds (x min, y min, x max, y max) of its rays' normalised coordinates,
    /// including the neighbouring pixels that supersampling reaches into.
    tile_bounds: Vec<[f32; 4]>,
    tiles_x: usize,
    /// Per block of BLOCK × BLOCK pixels: the bounds of its own rays' coordinates.
    block_bounds: Vec<[f32; 4]>,
    blocks_x: usize,
    /// This frame's boxes' projected bounds (x min, y min, x max, y max), as binned.
    box_bounds: Vec<[f32; 4]>,
}

impl Renderer {
    pub fn new(camera: &CameraConfig) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut rays = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let p = camera.undistort_pixel(DVec2::new(u as f64, v as f64));
                rays.push([p.x as f32, p.y as f32]);
            }
        }
        let tiles_x = w.div_ceil(TILE);
        let tiles_y = h.div_ceil(TILE);
        let mut tile_bounds = Vec::with_capacity(tiles_x * tiles_y);
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let mut b = [
                    f32::INFINITY,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::NEG_INFINITY,
                ];
                for v in (ty * TILE).saturating_sub(1)..((ty + 1) * TILE + 1).min(h) {
                    for u in (tx * TILE).saturating_sub(1)..((tx + 1) * TILE + 1).min(w) {
                        let [x, y] = rays[v * w + u];
                        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                    }
                }
                tile_bounds.push(b);
            }
        }
        let (blocks_x, blocks_y) = (w.div_ceil(BLOCK), h.div_ceil(BLOCK));
        let mut block_bounds = Vec::with_capacity(blocks_x * blocks_y);
        for by in 0..blocks_y {
            for bx in 0..blocks_x {
                let mut b = [
                    f32::INFINITY,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::NEG_INFINITY,
                ];
                for v in by * BLOCK..((by + 1) * BLOCK).min(h) {
                    for u in bx * BLOCK..((bx + 1) * BLOCK).min(w) {
                        let [x, y] = rays[v * w + u];
                        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                    }
                }
                block_bounds.push(b);
            }
        }
        Self {
            camera: camera.clone(),
            rays,
            base: vec![0.0; w * h],
            out: vec![0.0; w * h],
            tiles: vec![Vec::new(); tiles_x * tiles_y],
            tile_bounds,
            tiles_x,
            block_bounds,
            blocks_x,
            box_bounds: Vec::new(),
        }
    }

    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    /// Renders the view of a robot standing at `robot`, with `parts` where they are now.
    pub fn render(
        &mut self,
        scene: &Scene,
        parts: &[PartBox],
        robot: &Pose2,
        opts: &RenderOptions,
    ) -> Frame {
        let (r_wc, c) = self.camera.world_pose(robot);
        self.render_from(scene, parts, &r_wc, c, opts)
    }

    /// Renders from an explicit camera pose (R_world_cam, centre).
    pub fn render_from(
        &mut self,
        scene: &Scene,
        parts: &[PartBox],
        r_wc: &DMat3,
        c: DVec3,
        opts: &RenderOptions,
    ) -> Frame {
        let part_boxes = Scene::part_boxes(parts);
        let o = c.as_vec3();
        let boxes: Vec<FrameBox> = scene
            .boxes
            .iter()
            .chain(part_boxes.iter())
            .map(|b| FrameBox::new(b, o))
            .collect();
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        self.bin_boxes(&boxes, r_wc, c);
        let view = View {
            o: c.as_vec3(),
            cx: r_wc.x_axis.as_vec3(),
            cy: r_wc.y_axis.as_vec3(),
            cz: r_wc.z_axis.as_vec3(),
        };

        let pass = Pass {
            scene,
            boxes: &boxes,
            view: &view,
            rays: &self.rays,
            tiles: &self.tiles,
            tile_bounds: &self.tile_bounds,
            tiles_x: self.tiles_x,
            block_bounds: &self.block_bounds,
            blocks_x: self.blocks_x,
            box_bounds: &self.box_bounds,
            w,
            h,
        };
        let mut base = std::mem::take(&mut self.base);
        let mut out = std::mem::take(&mut self.out);
        // Pass 1 by rows of tiles, pass 2 by rows of pixels: each pixel depends on nothing
        // else, so the frame is the same whatever the threads.
        #[cfg(not(target_arch = "wasm32"))]
        {
            use rayon::prelude::*;
            base.par_chunks_mut(w * TILE).enumerate().for_each_init(
                || (Vec::new(), Vec::new()),
                |(sub, items), (ty, rows)| pass.tile_row(ty, rows, sub, items),
            );
            out.copy_from_slice(&base);
            if opts.antialias {
                out.par_chunks_mut(w)
                    .enumerate()
                    .for_each(|(v, row)| pass.edge_row(&base, v, row));
            }
        }
        #[cfg(target_arch = "wasm32")]
        {
            let (mut sub, mut items) = (Vec::new(), Vec::new());
            for (ty, rows) in base.chunks_mut(w * TILE).enumerate() {
                pass.tile_row(ty, rows, &mut sub, &mut items);
            }
            out.copy_from_slice(&base);
            if opts.antialias {
                for (v, row) in out.chunks_mut(w).enumerate() {
                    pass.edge_row(&base, v, row);
                }
            }
        }
        let frame = finish(&mut out, w, h, opts);
        self.base = base;
        self.out = out;
        frame
    }

    /// Lists, per screen tile, the boxes whose projection may cover it. Works in undistorted
    /// normalised coordinates, where box edges stay straight: the box, clipped to the near plane,
    /// projects inside the bounds of its clipped vertices; tiles know their own bounds.
    fn bin_boxes(&mut self, boxes: &[FrameBox], r_wc: &DMat3, c: DVec3) {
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
            for (t, tb) in self.tiles.iter_mut().zip(&self.tile_bounds) {
                if lo[0] <= tb[2] && hi[0] >= tb[0] && lo[1] <= tb[3] && hi[1] >= tb[1] {
                    t.push(bi as u16);
                }
            }
        }
    }
}

/// What one frame's passes read: the scene, this frame's boxes and view, the renderer's tables.
struct Pass<'a> {
    scene: &'a Scene,
    boxes: &'a [FrameBox<'a>],
    view: &'a View,
    rays: &'a [[f32; 2]],
    tiles: &'a [Vec<u16>],
    tile_bounds: &'a [[f32; 4]],
    tiles_x: usize,
    block_bounds: &'a [[f32; 4]],
    blocks_x: usize,
    box_bounds: &'a [[f32; 4]],
    w: usize,
    h: usize,
}

impl Pass<'_> {
    /// Pass 1 over tile row `ty` (`rows`: its pixel rows of the first-pass image): one sample
    /// at each pixel centre; whole tiles, then blocks, at once where they provably have one
    /// value (`blocks`). `sub` and `items` are scratch.
    fn tile_row(&self, ty: usize, rows: &mut [f32], sub: &mut Vec<u16>, items: &mut Vec<u32>) {
        let (scene, boxes, view, w) = (self.scene, self.boxes, self.view, self.w);
        let v_top = ty * TILE;
        let v_end = v_top + rows.len() / w;
        for tx in 0..self.tiles_x {
            let t = ty * self.tiles_x + tx;
            let list = &self.tiles[t];
            let tb = &self.tile_bounds[t];
            let constant = if list.is_empty() {
                constant_tile(scene, view, tb)
            } else {
                None
            }
            .or_else(|| blocks::uniform(scene, boxes, list, view, tb, items));
            let (u0, u1) = (tx * TILE, ((tx + 1) * TILE).min(w));
            if let Some(c) = constant {
                for v in v_top..v_end {
                    let r = (v - v_top) * w;
                    rows[r + u0..r + u1].fill(c);
                }
                continue;
            }
            for bv in (v_top..v_end).step_by(BLOCK) {
                for bu in (u0..u1).step_by(BLOCK) {
                    let bb = &self.block_bounds[(bv / BLOCK) * self.blocks_x + bu / BLOCK];
                    sub.clear();
                    sub.extend(list.iter().copied().filter(|&bi| {
                        let o = &self.box_bounds[usize::from(bi)];
                        o[0] <= bb[2] && o[2] >= bb[0] && o[1] <= bb[3] && o[3] >= bb[1]
                    }));
                    let (bu1, bv1) = ((bu + BLOCK).min(u1), (bv + BLOCK).min(v_end));
                    let uniform = blocks::uniform(scene, boxes, sub, view, bb, items);
                    for v in bv..bv1 {
                        let r = (v - v_top) * w;
                        match uniform {
                            Some(c) => rows[r + bu..r + bu1].fill(c),
                            None if bu1 - bu == 4 => {
                                let at = v * w + bu;
                                let rays = &self.rays[at..at + 4];
                                let xs = [rays[0][0], rays[1][0], rays[2][0], rays[3][0]];
                                let ys = [rays[0][1], rays[1][1], rays[2][1], rays[3][1]];
                                rows[r + bu..r + bu1]
                                    .copy_from_slice(&shade4(scene, boxes, sub, view, &xs, &ys));
                            }
                            None => {
                                for u in bu..bu1 {
                                    let [x, y] = self.rays[v * w + u];
                                    rows[r + u] = shade(scene, boxes, sub, view, x, y);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Pass 2 over pixel row `v`: pixels whose first-pass value differs from a neighbour's in
    /// `base` are supersampled into `row`.
    fn edge_row(&self, base: &[f32], v: usize, row: &mut [f32]) {
        let (w, h) = (self.w, self.h);
        let r = v * w;
        for (u, px) in row.iter_mut().enumerate() {
            let i = r + u;
            let b = base[i];
            let differs = |j: usize| (base[j] - b).abs() > EDGE_THRESHOLD;
            let edge = (u > 0 && differs(i - 1))
                || (u + 1 < w && differs(i + 1))
                || (v > 0 && differs(i - w))
                || (v + 1 < h && differs(i + w));
            if edge {
                let list = &self.tiles[(v / TILE) * self.tiles_x + u / TILE];
                *px = self.supersample(list, u, v);
            }
        }
    }

    /// The mean of a 4 × 4 grid of samples over pixel (u, v). Its four corner samples go first;
    /// when they agree the pixel is taken as uniform (the edge that flagged it lies in the
    /// neighbour), which halves the cost of anti-aliasing.
    fn supersample(&self, list: &[u16], u: usize, v: usize) -> f32 {
        let (scene, boxes, view) = (self.scene, self.boxes, self.view);
        let (w, h) = (self.w, self.h);
        let i = v * w + u;
        // Ray derivatives across the pixel from the neighbours' table entries.
        let at = |uu: usize, vv: usize| self.rays[vv * w + uu];
        let (ul, ur) = (u.saturating_sub(1), (u + 1).min(w - 1));
        let (vu, vd) = (v.saturating_sub(1), (v + 1).min(h - 1));
        let (a, b) = (at(ur, v), at(ul, v));
        let span_u = (ur - ul) as f32;
        let ddu = [(a[0] - b[0]) / span_u, (a[1] - b[1]) / span_u];
        let (a, b) = (at(u, vd), at(u, vu));
        let span_v = (vd - vu) as f32;
        let ddv = [(a[0] - b[0]) / span_v, (a[1] - b[1]) / span_v];
        let [x0, y0] = self.rays[i];
        let n = SUBSAMPLES;
        let offset = |k: usize| (k as f32 + 0.5) / n as f32 - 0.5;
        let at_offsets = |pts: [(usize, usize); 4]| {
            let mut xs = [0.0; 4];
            let mut ys = [0.0; 4];
            for (k, (sx, sy)) in pts.into_iter().enumerate() {
                let (du, dv) = (offset(sx), offset(sy));
                xs[k] = x0 + du * ddu[0] + dv * ddv[0];
                ys[k] = y0 + du * ddu[1] + dv * ddv[1];
            }
            shade4(scene, boxes, list, view, &xs, &ys)
        };
        let corners = at_offsets([(0, 0), (n - 1, 0), (0, n - 1), (n - 1, n - 1)]);
        if corners.iter().all(|&c| c == corners[0]) {
            return corners[0];
        }
        // The other twelve, four at a time, summed in the reference's order.
        const _: () = assert!(SUBSAMPLES == 4);
        const INNER: [(usize, usize); 12] = [
            (1, 0),
            (2, 0),
            (0, 1),
            (1, 1),
            (2, 1),
            (3, 1),
            (0, 2),
            (1, 2),
            (2, 2),
            (3, 2),
            (1, 3),
            (2, 3),
        ];
        let mut inner = [0.0f32; 12];
        for g in 0..3 {
            let pts = [
                INNER[4 * g],
                INNER[4 * g + 1],
                INNER[4 * g + 2],
                INNER[4 * g + 3],
            ];
            inner[4 * g..4 * g + 4].copy_from_slice(&at_offsets(pts));
        }
        let mut sum: f32 = corners.iter().sum();
        for v in inner {
            sum += v;
        }
        sum / (n * n) as f32
    }
}

/// A box prepared for one frame: its bounds relative to the camera, in its own frame.
struct FrameBox<'a> {
    src: &'a SceneBox,
    corners: [Vec3; 8],
    /// Box-from-world rotation; `None` for axis-aligned boxes (most of the level).
    rot_t: Option<Mat3>,
    /// Box min and max corners minus the camera centre, in the box frame.
    rel_min: Vec3,
    rel_max: Vec3,
}

impl<'a> FrameBox<'a> {
    fn new(src: &'a SceneBox, o: Vec3) -> Self {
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
    fn hit(&self, d: Vec3, inv: Vec3) -> Option<(f32, usize)> {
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

struct View {
    o: Vec3,
    cx: Vec3,
    cy: Vec3,
    cz: Vec3,
}

/// Brightness (0..1 at gain 1) seen along the ray through normalised coordinates (x, y).
/// The same value as the reference's `shade`, in another order: the boxes are tested against
/// the floor's distance first, and the floor's print is looked up only where no box is in front.
#[inline]
fn shade(scene: &Scene, boxes: &[FrameBox], list: &[u16], view: &View, x: f32, y: f32) -> f32 {
    let d = view.cz + view.cx * x + view.cy * y;
    let mut best_t = f32::INFINITY;
    let mut floor = None;
    if d.z < 0.0 {
        let t = -view.o.z / d.z;
        let px = view.o.x + t * d.x;
        let py = view.o.y + t * d.y;
        if px.abs() < HALL_RADIUS && py.abs() < HALL_RADIUS {
            best_t = t;
            floor = Some((px, py));
        }
    }
    if !list.is_empty() {
        let inv = d.recip();
        let mut hit: Option<(&FrameBox, usize)> = None;
        for &bi in list {
            let b = &boxes[bi as usize];
            if let Some((t, face)) = b.hit(d, inv)
                && t < best_t
            {
                best_t = t;
                hit = Some((b, face));
            }
        }
        if let Some((b, face)) = hit {
            let p = view.o + d * best_t;
            return Scene::face_albedo_at(b.src, face, p) * face_shade(b.src.face_normal(face));
        }
    }
    match floor {
        Some((px, py)) => scene.floor_albedo_at(px, py),
        None => HALL_LEVEL,
    }
}

/// [`shade`] for four rays at once: the same floats lane by lane (every operation is the
/// scalar one, written over arrays so that the compiler can run the four lanes side by side:
/// the divisions and slab tests are most of a ray's cost).
#[inline]
fn shade4(
    scene: &Scene,
    boxes: &[FrameBox],
    list: &[u16],
    view: &View,
    xs: &[f32; 4],
    ys: &[f32; 4],
) -> [f32; 4] {
    let (o, cx, cy, cz) = (view.o, view.cx, view.cy, view.cz);
    let mut dx = [0.0f32; 4];
    let mut dy = [0.0f32; 4];
    let mut dz = [0.0f32; 4];
    for k in 0..4 {
        dx[k] = cz.x + cx.x * xs[k] + cy.x * ys[k];
        dy[k] = cz.y + cx.y * xs[k] + cy.y * ys[k];
        dz[k] = cz.z + cx.z * xs[k] + cy.z * ys[k];
    }
    let mut best_t = [f32::INFINITY; 4];
    let mut on_floor = [false; 4];
    let mut fx = [0.0f32; 4];
    let mut fy = [0.0f32; 4];
    for k in 0..4 {
        let t = -o.z / dz[k];
        let px = o.x + t * dx[k];
        let py = o.y + t * dy[k];
        let ok = dz[k] < 0.0 && px.abs() < HALL_RADIUS && py.abs() < HALL_RADIUS;
        on_floor[k] = ok;
        best_t[k] = if ok { t } else { f32::INFINITY };
        fx[k] = px;
        fy[k] = py;
    }
    let mut hit_box = [u16::MAX; 4];
    let mut hit_face = [0usize; 4];
    if !list.is_empty() {
        let mut ix = [0.0f32; 4];
        let mut iy = [0.0f32; 4];
        let mut iz = [0.0f32; 4];
        for k in 0..4 {
            ix[k] = 1.0 / dx[k];
            iy[k] = 1.0 / dy[k];
            iz[k] = 1.0 / dz[k];
        }
        for &bi in list {
            let b = &boxes[usize::from(bi)];
            for k in 0..4 {
                let d = Vec3::new(dx[k], dy[k], dz[k]);
                if let Some((t, face)) = b.hit(d, Vec3::new(ix[k], iy[k], iz[k]))
                    && t < best_t[k]
                {
                    best_t[k] = t;
                    hit_box[k] = bi;
                    hit_face[k] = face;
                }
            }
        }
    }
    let mut out = [0.0f32; 4];
    for k in 0..4 {
        out[k] = if hit_box[k] != u16::MAX {
            let b = &boxes[usize::from(hit_box[k])];
            let d = Vec3::new(dx[k], dy[k], dz[k]);
            let p = o + d * best_t[k];
            let face = hit_face[k];
            Scene::face_albedo_at(b.src, face, p) * face_shade(b.src.face_normal(face))
        } else if on_floor[k] {
            scene.floor_albedo_at(fx[k], fy[k])
        } else {
            HALL_LEVEL
        };
    }
    out
}

/// The value of every pixel of a tile without boxes when it provably has one: all its rays leave
/// upwards (the hall), or all land on the sheet in floor buckets with nothing printed. Exact: the
/// tile's rays lie in the rectangle `b` of normalised coordinates, whose floor footprint is the
/// convex quad of its corners' hits.
fn constant_tile(scene: &Scene, view: &View, b: &[f32; 4]) -> Option<f32> {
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

/// Gain, blur, noise and quantisation.
fn finish(img: &mut Vec<f32>, w: usize, h: usize, opts: &RenderOptions) -> Frame {
    let scale = WHITE_LEVEL * opts.gain;
    if opts.blur_sigma <= 0.0 && opts.noise_sigma <= 0.0 {
        // Gain and quantisation in one pass (the same floats).
        return Frame {
            width: w as u32,
            height: h as u32,
            pixels: img.iter().map(|&v| quantise(v * scale)).collect(),
        };
    }
    for p in img.iter_mut() {
        *p *= scale;
    }
    if opts.blur_sigma > 0.0 {
        *img = gaussian_blur(img, w, h, opts.blur_sigma);
    }
    if opts.noise_sigma > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.noise_seed);
        if let Ok(n) = Normal::new(0.0f32, opts.noise_sigma) {
            for p in img.iter_mut() {
                *p += n.sample(&mut rng);
            }
        }
    }
    Frame {
        width: w as u32,
        height: h as u32,
        pixels: img.iter().map(|&v| quantise(v)).collect(),
    }
}

/// `v.round().clamp(0.0, 255.0) as u8` without libm's `roundf` (a call per pixel on baseline
/// x86-64): below 2^23 a float's fraction `v - trunc(v)` is exact, so comparing it with 0.5
/// rounds half away from zero as `round` does. NaN gives 0, as the cast does.
#[inline(always)]
fn quantise(v: f32) -> u8 {
    if v >= 254.5 {
        255
    } else if v > 0.0 {
        let i = v as u32;
        (i + u32::from(v - i as f32 >= 0.5)) as u8
    } else {
        0
    }
}

/// Separable Gaussian blur with clamped borders.
fn gaussian_blur(img: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f32 = kernel.iter().sum();
    let kernel: Vec<f32> = kernel.iter().map(|k| k / norm).collect();
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let xx = (x as isize + k as isize - r).clamp(0, w as isize - 1) as usize;
                s += kv * img[y * w + xx];
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (k, kv) in kernel.iter().enumerate() {
                let yy = (y as isize + k as isize - r).clamp(0, h as isize - 1) as usize;
                s += kv * tmp[yy * w + x];
            }
            out[y * w + x] = s;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::quantise;

    /// `quantise` is `round`, clamp and cast, on every value a frame can hold and beyond:
    /// each step of a quarter grey level, the halves and their neighbouring floats, negative
    /// values, the bounds, infinities and NaN.
    #[test]
    fn quantise_is_round_clamp_and_cast() {
        let reference = |v: f32| v.round().clamp(0.0, 255.0) as u8;
        let mut values: Vec<f32> = (-40..1200).map(|i| i as f32 * 0.25).collect();
        for k in -2..260 {
            let half = k as f32 + 0.5;
            values.extend([half, half.next_down(), half.next_up()]);
        }
        values.extend([
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MAX,
            -0.0,
            1e-30,
        ]);
        for v in values {
            assert_eq!(quantise(v), reference(v), "{v}");
        }
    }
}
