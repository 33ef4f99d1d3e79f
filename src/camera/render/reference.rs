//! The reference ray caster: the renderer as it was before the per-frame speed work (issue 26),
//! kept as the oracle of [`super::Renderer`] (tests/render.rs renders both and compares bytes)
//! and as the baseline of `rafsim bench render`. Straightforward on purpose: one ray per pixel
//! through every box of its screen tile, then 4 × 4 supersampling where neighbours differ.

use glam::{DMat3, DVec2, DVec3, Mat3, Vec3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{
    EDGE_THRESHOLD, Frame, HALL_LEVEL, HALL_RADIUS, LIGHT, RenderOptions, SUBSAMPLES, TILE,
    WHITE_LEVEL, gaussian_blur,
};
use crate::camera::CameraConfig;
use crate::camera::scene::{PartBox, Scene, SceneBox};
use crate::math::Pose2;

/// The reference renderer for one camera: owns the ray table and scratch buffers.
fn face_shade(n: Vec3) -> f32 {
    0.75 + 0.29 * n.dot(LIGHT)
}

pub struct ReferenceRenderer {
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
    tiles_y: usize,
}

impl ReferenceRenderer {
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
        Self {
            camera: camera.clone(),
            rays,
            base: vec![0.0; w * h],
            out: vec![0.0; w * h],
            tiles: vec![Vec::new(); tiles_x * tiles_y],
            tile_bounds,
            tiles_x,
            tiles_y,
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

        // Pass 1: one sample at each pixel centre; whole tiles at once where nothing varies.
        for ty in 0..self.tiles_y {
            for tx in 0..self.tiles_x {
                let t = ty * self.tiles_x + tx;
                let list = &self.tiles[t];
                let constant = if list.is_empty() {
                    constant_tile(scene, &view, &self.tile_bounds[t])
                } else {
                    None
                };
                for v in ty * TILE..((ty + 1) * TILE).min(h) {
                    let row = v * w;
                    let (u0, u1) = (tx * TILE, ((tx + 1) * TILE).min(w));
                    match constant {
                        Some(c) => self.base[row + u0..row + u1].fill(c),
                        None => {
                            for u in u0..u1 {
                                let [x, y] = self.rays[row + u];
                                self.base[row + u] = shade(scene, &boxes, list, &view, x, y);
                            }
                        }
                    }
                }
            }
        }

        // Pass 2: supersample pixels on edges.
        let mut out = std::mem::take(&mut self.out);
        out.copy_from_slice(&self.base);
        if opts.antialias {
            for v in 0..h {
                let row = v * w;
                for u in 0..w {
                    let i = row + u;
                    let b = self.base[i];
                    let differs = |j: usize| (self.base[j] - b).abs() > EDGE_THRESHOLD;
                    let edge = (u > 0 && differs(i - 1))
                        || (u + 1 < w && differs(i + 1))
                        || (v > 0 && differs(i - w))
                        || (v + 1 < h && differs(i + w));
                    if edge {
                        let list = &self.tiles[(v / TILE) * self.tiles_x + u / TILE];
                        out[i] = self.supersample(scene, &boxes, list, &view, u, v);
                    }
                }
            }
        }
        let frame = finish(&mut out, w, h, opts);
        self.out = out;
        frame
    }

    /// The mean of a 4 × 4 grid of samples over pixel (u, v). Its four corner samples go first;
    /// when they agree the pixel is taken as uniform (the edge that flagged it lies in the
    /// neighbour), which halves the cost of anti-aliasing.
    fn supersample(
        &self,
        scene: &Scene,
        boxes: &[FrameBox],
        list: &[u16],
        view: &View,
        u: usize,
        v: usize,
    ) -> f32 {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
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
        let sample = |sx: usize, sy: usize| {
            let (du, dv) = (offset(sx), offset(sy));
            shade(
                scene,
                boxes,
                list,
                view,
                x0 + du * ddu[0] + dv * ddv[0],
                y0 + du * ddu[1] + dv * ddv[1],
            )
        };
        let corners = [
            sample(0, 0),
            sample(n - 1, 0),
            sample(0, n - 1),
            sample(n - 1, n - 1),
        ];
        if corners.iter().all(|&c| c == corners[0]) {
            return corners[0];
        }
        let mut sum: f32 = corners.iter().sum();
        for sy in 0..n {
            for sx in 0..n {
                let corner = (sx == 0 || sx == n - 1) && (sy == 0 || sy == n - 1);
                if !corner {
                    sum += sample(sx, sy);
                }
            }
        }
        sum / (n * n) as f32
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
            if lo[0] > hi[0] {
                continue; // wholly behind the camera
            }
            let (lo, hi) = ([lo[0] as f32, lo[1] as f32], [hi[0] as f32, hi[1] as f32]);
            for (t, tb) in self.tiles.iter_mut().zip(&self.tile_bounds) {
                if lo[0] <= tb[2] && hi[0] >= tb[0] && lo[1] <= tb[3] && hi[1] >= tb[1] {
                    t.push(bi as u16);
                }
            }
        }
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
#[inline]
fn shade(scene: &Scene, boxes: &[FrameBox], list: &[u16], view: &View, x: f32, y: f32) -> f32 {
    let d = view.cz + view.cx * x + view.cy * y;
    let mut best_t = f32::INFINITY;
    let mut value = HALL_LEVEL;
    if d.z < 0.0 {
        let t = -view.o.z / d.z;
        let px = view.o.x + t * d.x;
        let py = view.o.y + t * d.y;
        if px.abs() < HALL_RADIUS && py.abs() < HALL_RADIUS {
            best_t = t;
            value = scene.floor_albedo_at(px, py);
        }
    }
    if list.is_empty() {
        return value;
    }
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
        value = Scene::face_albedo_at(b.src, face, p) * face_shade(b.src.face_normal(face));
    }
    value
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

/// Gain, blur, noise and quantisation, as the renderer did them (libm's `round`).
fn finish(img: &mut Vec<f32>, w: usize, h: usize, opts: &RenderOptions) -> Frame {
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
    Frame {
        width: w as u32,
        height: h as u32,
        pixels: img
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}
