//! CPU renderer of the robot's camera: the level's floor, markers, walls and parts, drawn into
//! an 8-bit grayscale frame. Deterministic (same inputs → identical bytes, whatever the threads:
//! each pixel is computed from its own rays alone), seeded noise.
//!
//! Written here rather than on a GPU so that headless runs, CI and datasets get bit-identical
//! frames on any machine. The scene is small (one floor plane, a few dozen boxes), so it is a ray
//! caster: a per-camera table of undistorted ray directions (lens distortion costs nothing per
//! frame), the floor as a plane with a bucket grid of decals, boxes tested only in the screen
//! tiles their projected bounds cover, and anti-aliasing by adaptive supersampling (4 × 4
//! samples where neighbouring pixels differ).

use crate::math::det::DetMath;
use glam::{DMat3, DVec3, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

mod blocks;
mod geometry;
mod raster;
mod reference;
pub use raster::Rasteriser;
pub use reference::ReferenceRenderer;

use super::CameraConfig;
use super::scene::{PartBox, Scene};
use crate::math::Pose2;
use geometry::{FrameBox, Grid, View, constant_tile, face_shade, overlaps, ray_bounds};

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

/// A renderer for one camera: owns the ray table and scratch buffers (reused across frames).
/// Anti-aliased frames are drawn by the analytic-coverage rasteriser ([`Rasteriser`]), which
/// takes a quarter of the ray caster's time, through a distorted lens as well; a frame without
/// anti-aliasing, a view the rasteriser cannot order (boxes sunk into each other) and a lens
/// that folds back inside the frame are ray cast.
pub struct Renderer {
    camera: CameraConfig,
    raster: Option<Rasteriser>,
    grid: Grid,
    base: Vec<f32>,
    out: Vec<f32>,
    /// Per block of BLOCK × BLOCK pixels: the bounds of its own rays' coordinates.
    block_bounds: Vec<[f32; 4]>,
    blocks_x: usize,
}

impl Renderer {
    pub fn new(camera: &CameraConfig) -> Self {
        Self {
            raster: Rasteriser::new(camera),
            ..Self::ray_caster(camera)
        }
    }

    /// The ray caster alone (adaptive 4 × 4 supersampling, byte-identical to
    /// [`ReferenceRenderer`]): the rasteriser's baseline and fallback.
    pub fn ray_caster(camera: &CameraConfig) -> Self {
        let grid = Grid::new(camera);
        let (w, h) = (grid.w, grid.h);
        let (blocks_x, blocks_y) = (w.div_ceil(BLOCK), h.div_ceil(BLOCK));
        let mut block_bounds = Vec::with_capacity(blocks_x * blocks_y);
        for by in 0..blocks_y {
            for bx in 0..blocks_x {
                block_bounds.push(ray_bounds(
                    &grid.rays,
                    w,
                    bx * BLOCK..((bx + 1) * BLOCK).min(w),
                    by * BLOCK..((by + 1) * BLOCK).min(h),
                ));
            }
        }
        Self {
            camera: camera.clone(),
            raster: None,
            grid,
            base: vec![0.0; w * h],
            out: vec![0.0; w * h],
            block_bounds,
            blocks_x,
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
        if opts.antialias
            && let Some(raster) = self.raster.as_mut()
            && let Some(frame) = raster.render_from(scene, parts, r_wc, c, opts)
        {
            return frame;
        }
        let part_boxes = Scene::part_boxes(parts);
        let o = c.as_vec3();
        let boxes: Vec<FrameBox> = scene
            .boxes
            .iter()
            .chain(part_boxes.iter())
            .map(|b| FrameBox::new(b, o))
            .collect();
        let (w, h) = (self.grid.w, self.grid.h);
        self.grid.bin_boxes(&boxes, r_wc, c);
        let view = View::new(r_wc, c);
        let pass = Pass {
            scene,
            boxes: &boxes,
            view: &view,
            grid: &self.grid,
            block_bounds: &self.block_bounds,
            blocks_x: self.blocks_x,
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
                    .for_each_init(Vec::new, |flags, (v, row)| {
                        pass.edge_row(&base, v, row, flags)
                    });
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
                let mut flags = Vec::new();
                for (v, row) in out.chunks_mut(w).enumerate() {
                    pass.edge_row(&base, v, row, &mut flags);
                }
            }
        }
        let frame = finish(&mut out, w, h, opts);
        self.base = base;
        self.out = out;
        frame
    }
}

/// What one frame's passes read: the scene, this frame's boxes and view, the renderer's tables.
struct Pass<'a> {
    scene: &'a Scene,
    boxes: &'a [FrameBox<'a>],
    view: &'a View,
    grid: &'a Grid,
    block_bounds: &'a [[f32; 4]],
    blocks_x: usize,
}

impl Pass<'_> {
    /// Pass 1 over tile row `ty` (`rows`: its pixel rows of the first-pass image): one sample
    /// at each pixel centre; whole tiles, then blocks, at once where they provably have one
    /// value (`blocks`). `sub` and `items` are scratch.
    fn tile_row(&self, ty: usize, rows: &mut [f32], sub: &mut Vec<u16>, items: &mut Vec<u32>) {
        let (scene, boxes, view, g) = (self.scene, self.boxes, self.view, self.grid);
        let w = g.w;
        let v_top = ty * TILE;
        let v_end = v_top + rows.len() / w;
        for tx in 0..g.tiles_x {
            let t = ty * g.tiles_x + tx;
            let list = &g.tiles[t];
            let tb = &g.tile_bounds[t];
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
                    sub.extend(
                        list.iter()
                            .copied()
                            .filter(|&bi| overlaps(&g.box_bounds[usize::from(bi)], bb)),
                    );
                    let (bu1, bv1) = ((bu + BLOCK).min(u1), (bv + BLOCK).min(v_end));
                    let uniform = blocks::uniform(scene, boxes, sub, view, bb, items);
                    for v in bv..bv1 {
                        let r = (v - v_top) * w;
                        match uniform {
                            Some(c) => rows[r + bu..r + bu1].fill(c),
                            None => {
                                // Four lanes; a narrower block at the frame's edge repeats its
                                // last pixel's ray and keeps only its own lanes.
                                let (mut xs, mut ys) = ([0.0; 4], [0.0; 4]);
                                for k in 0..4 {
                                    let [x, y] = g.rays[v * w + (bu + k).min(bu1 - 1)];
                                    xs[k] = x;
                                    ys[k] = y;
                                }
                                let vals = shade4(scene, boxes, sub, view, &xs, &ys);
                                rows[r + bu..r + bu1].copy_from_slice(&vals[..bu1 - bu]);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Pass 2 over pixel row `v`: pixels whose first-pass value differs from a neighbour's in
    /// `base` are supersampled into `row`. The row's pixels are flagged first, branch-free (a
    /// pixel compared with itself never differs, which stands in for a missing neighbour at
    /// the frame's edges), so that the scan vectorises; `flags` is scratch.
    fn edge_row(&self, base: &[f32], v: usize, row: &mut [f32], flags: &mut Vec<bool>) {
        let (w, h) = (self.grid.w, self.grid.h);
        let r = v * w;
        let cur = &base[r..r + w];
        let up = if v > 0 { &base[r - w..r] } else { cur };
        let down = if v + 1 < h {
            &base[r + w..r + 2 * w]
        } else {
            cur
        };
        let differs = |a: f32, b: f32| (a - b).abs() > EDGE_THRESHOLD;
        flags.clear();
        flags.resize(w, false);
        for u in 0..w {
            let b = cur[u];
            let (l, rr) = (cur[u.saturating_sub(1)], cur[(u + 1).min(w - 1)]);
            flags[u] = differs(l, b) | differs(rr, b) | differs(up[u], b) | differs(down[u], b);
        }
        for (u, (px, &edge)) in row.iter_mut().zip(flags.iter()).enumerate() {
            if edge {
                *px = self.supersample(self.grid.list(u, v), u, v);
            }
        }
    }

    /// The mean of a 4 × 4 grid of samples over pixel (u, v). Its four corner samples go first;
    /// when they agree the pixel is taken as uniform (the edge that flagged it lies in the
    /// neighbour), which halves the cost of anti-aliasing.
    fn supersample(&self, list: &[u16], u: usize, v: usize) -> f32 {
        let (scene, boxes, view) = (self.scene, self.boxes, self.view);
        let (w, h) = (self.grid.w, self.grid.h);
        let i = v * w + u;
        // Ray derivatives across the pixel from the neighbours' table entries.
        let at = |uu: usize, vv: usize| self.grid.rays[vv * w + uu];
        let (ul, ur) = (u.saturating_sub(1), (u + 1).min(w - 1));
        let (vu, vd) = (v.saturating_sub(1), (v + 1).min(h - 1));
        let (a, b) = (at(ur, v), at(ul, v));
        let span_u = (ur - ul) as f32;
        let ddu = [(a[0] - b[0]) / span_u, (a[1] - b[1]) / span_u];
        let (a, b) = (at(u, vd), at(u, vu));
        let span_v = (vd - vu) as f32;
        let ddv = [(a[0] - b[0]) / span_v, (a[1] - b[1]) / span_v];
        let [x0, y0] = self.grid.rays[i];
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
        let mut sum: f32 = corners.iter().sum();
        for g in INNER.chunks_exact(4) {
            for s in at_offsets([g[0], g[1], g[2], g[3]]) {
                sum += s;
            }
        }
        sum / (n * n) as f32
    }
}

/// Brightness (0..1 at gain 1) seen along four rays through normalised coordinates (xs, ys):
/// lane by lane the reference's `shade`, the same floats in another order (the boxes are tested
/// against the floor's distance first, and the floor's print is looked up only where no box is
/// in front), written over arrays so that the compiler can run the four lanes side by side (the
/// divisions and slab tests are most of a ray's cost).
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
    effects(img, w, h, opts);
    Frame {
        width: w as u32,
        height: h as u32,
        pixels: img.iter().map(|&v| quantise(v)).collect(),
    }
}

/// Gain, blur and noise, in place, before quantisation (both renderers' finish).
fn effects(img: &mut Vec<f32>, w: usize, h: usize, opts: &RenderOptions) {
    let scale = WHITE_LEVEL * opts.gain;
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
}

/// `v.round().clamp(0.0, 255.0) as u8` without libm's `roundf` (a call per pixel on baseline
/// x86-64) and without branches, so a frame's loop vectorises: clamped first (`max` takes NaN to
/// 0, as the cast does), then, below 2^23, a float's fraction `v - trunc(v)` is exact, so
/// comparing it with 0.5 rounds half away from zero as `round` does (254.5 and above clamp to
/// 255 either way: 255's fraction is 0).
#[inline(always)]
fn quantise(v: f32) -> u8 {
    // Not `clamp`: that keeps NaN, `max` takes it to 0.
    #[allow(clippy::manual_clamp)]
    let c = v.max(0.0).min(255.0);
    // SAFETY: `c` is finite and within 0..=255, so it fits an i32 (the checked cast's NaN and
    // range tests are what kept this loop scalar).
    let i: i32 = unsafe { c.to_int_unchecked() };
    (i + i32::from(c - i as f32 >= 0.5)) as u8
}

/// Separable Gaussian blur with clamped borders.
fn gaussian_blur(img: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).det_exp())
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
