//! The reference ray caster: the renderer as it was before the per-frame speed work (issue 26),
//! kept as the oracle of [`super::Renderer`] (tests/render.rs renders both and compares bytes)
//! and as the baseline of `rafsim bench render`. Straightforward on purpose: one ray per pixel
//! through every box of its screen tile, then 4 × 4 supersampling where neighbours differ. The
//! geometry both share (ray table, tiles and binning, slab test, constant tiles) is in
//! `geometry`; how pixels are shaded is this file's own.

use glam::{DMat3, DVec3};

use super::geometry::{FrameBox, Grid, View, constant_tile, face_shade};
use super::{
    EDGE_THRESHOLD, Frame, HALL_LEVEL, HALL_RADIUS, RenderOptions, SUBSAMPLES, TILE, effects,
};
use crate::camera::CameraConfig;
use crate::camera::scene::{PartBox, Scene};
use crate::math::Pose2;

/// The reference renderer for one camera: owns the ray table and scratch buffers.
pub struct ReferenceRenderer {
    camera: CameraConfig,
    grid: Grid,
    base: Vec<f32>,
    out: Vec<f32>,
}

impl ReferenceRenderer {
    pub fn new(camera: &CameraConfig) -> Self {
        let grid = Grid::new(camera);
        let n = grid.w * grid.h;
        Self {
            camera: camera.clone(),
            grid,
            base: vec![0.0; n],
            out: vec![0.0; n],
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
        let (w, h) = (self.grid.w, self.grid.h);
        self.grid.bin_boxes(&boxes, r_wc, c);
        let view = View::new(r_wc, c);
        let g = &self.grid;

        // Pass 1: one sample at each pixel centre; whole tiles at once where nothing varies.
        for ty in 0..g.tiles_y {
            for tx in 0..g.tiles_x {
                let t = ty * g.tiles_x + tx;
                let list = &g.tiles[t];
                let constant = if list.is_empty() {
                    constant_tile(scene, &view, &g.tile_bounds[t])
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
                                let [x, y] = g.rays[row + u];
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
                        let list = g.list(u, v);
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

/// Gain, blur, noise and quantisation, as the renderer did them (libm's `round`).
fn finish(img: &mut Vec<f32>, w: usize, h: usize, opts: &RenderOptions) -> Frame {
    effects(img, w, h, opts);
    Frame {
        width: w as u32,
        height: h as u32,
        pixels: img
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}
