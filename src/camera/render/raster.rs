//! The camera's frame as a 2D arrangement of projected polygons, rasterised with exact
//! (analytic) area coverage instead of casting rays (issue 26: the step that reaches the game's
//! speed).
//!
//! Every region of one value in this scene is a flat convex polygon: a box face and, on it, its
//! decals' paper square, black square and runs of white cells; on the floor, each marker's black
//! square and white runs, the printed outlines' strips, the sheet and the surround out to the
//! hall's radius. They are drawn front to back (a box's decals before its face, boxes in depth
//! order, the floor after every box, the hall into whatever is left), each into the pixels it
//! covers by the exact area it covers there, taken out of what the polygons in front left over
//! ("remaining coverage"). That is exact wherever a pixel holds at most two regions, or several
//! that all meet the front ones whole (a marker cell's edge, a box's silhouette, a thin outline);
//! only at a junction of three regions, where a back polygon's share lies partly behind a front
//! one, is the split between the back ones approximate — a few pixels a frame, by a fraction of
//! the contrast.
//!
//! Coverage per row is the signed-area accumulation of font rasterisers (font-rs, ab_glyph's
//! rasteriser: each edge adds the area it bounds to the cells it crosses, a running sum along the
//! row gives the coverage), run only over the cells the polygon's edges touch on that row; the
//! pixels between its two chains are filled at once. Written here rather than taken from
//! `ab_glyph_rasterizer` because that crate rasterises one shape into its own full-size buffer
//! (a pass over every pixel of its bounds per polygon, and no front-to-back composition); the
//! tests check the coverage against exact areas.
//!
//! A lens's distortion bends straight edges. A distorted camera's polygons are clipped in
//! undistorted normalised coordinates (x/z, y/z, where perspective keeps edges straight) to the
//! convex hull of the image's preimage, and each edge is cut into pieces (one per
//! [`LONG_PIECE`] px, each halved while its middle lies more than [`CHORD_TOLERANCE`] off its
//! chord: where the lens bends most, near the frame's corners, it is cut finest); the pieces'
//! ends are distorted into pixels and the polygon, no longer convex, is drawn as any other (the
//! signed-area coverage does not need convexity). A lens whose polynomial folds back inside that
//! hull keeps the ray caster ([`Rasteriser::new`] says `None`).

use glam::{DMat3, DVec2, DVec3};

use super::geometry::face_shade;
use super::{Frame, HALL_LEVEL, HALL_RADIUS, RenderOptions, finish};
use crate::camera::CameraConfig;
use crate::camera::scene::{
    Decal, INK_ALBEDO, MARKER_CELLS, PAPER_ALBEDO, PartBox, QUIET_HALF, Scene, SceneBox,
};

/// Nearest distance in front of the camera a polygon is kept at (m).
const NEAR: f64 = 1e-4;
/// Cells left of the image in the accumulation rows (the guard the polygons are clipped to
/// lies within them).
const PAD: usize = 3;
/// Coverage this close to 1 counts as whole (the running sum's rounding).
const WHOLE: f32 = 1.0 - 1e-5;
/// Farthest a distorted edge's chords may lie from the bent edge (px).
const CHORD_TOLERANCE: f64 = 1.0 / 128.0;
/// Longest a distorted edge's first pieces are (px), before halving where they bend.
const LONG_PIECE: f64 = 48.0;
/// How many times a piece is halved at most.
const MAX_HALVINGS: u32 = 8;

/// A renderer for one pinhole camera: its intrinsics and scratch buffers, reused across frames.
pub struct Rasteriser {
    camera: CameraConfig,
    w: usize,
    h: usize,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    /// Per pixel: the value gathered so far, and the coverage still free.
    acc: Vec<f32>,
    rem: Vec<f32>,
    /// Signed-area accumulation cells, `w + 2 PAD` a row.
    cells: Vec<f32>,
    /// Per row, the cells touched by the polygon being drawn: its downward and upward edges'
    /// (first, last), empty as (MAX, MIN).
    zones: Vec<[i32; 4]>,
    /// The frame's projected polygons in drawing order: their points (cell coordinates) and,
    /// per polygon, its end in `points` and its value.
    points: Vec<[f32; 2]>,
    polys: Vec<(usize, f32)>,
    /// A distorted camera's lens; `None` for a pinhole.
    lens: Option<Lens>,
}

/// What drawing through a distorted lens takes beside the camera: the region of normalised
/// coordinates whose image covers the frame and its guard.
struct Lens {
    /// The convex hull of the guard's preimage, as half-planes `n·p + d ≥ 0`.
    planes: Vec<(DVec2, f64)>,
}

impl Lens {
    /// `None` where the lens folds back inside the region or the undistortion does not
    /// converge there (the ray caster draws such a camera).
    fn new(camera: &CameraConfig) -> Option<Self> {
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        // A rectangle half a pixel outside the guard `fill_screen` clips to, 32 points a side:
        // between two of them the preimage's border lies far closer to its chord than that.
        let (x0, x1, y0, y1) = (-2.0, w + 1.0, -1.0, h);
        let n = 32;
        let mut border = Vec::with_capacity(4 * n);
        for k in 0..n {
            let t = k as f64 / n as f64;
            border.push(DVec2::new(x0 + (x1 - x0) * t, y0));
            border.push(DVec2::new(x1, y0 + (y1 - y0) * t));
            border.push(DVec2::new(x1 - (x1 - x0) * t, y1));
            border.push(DVec2::new(x0, y1 - (y1 - y0) * t));
        }
        let mut pre = Vec::with_capacity(border.len());
        for px in border {
            let p = camera.undistort_pixel(px);
            if !p.is_finite() || (camera.distort_normalized(p) - px).length() > 1e-6 {
                return None;
            }
            pre.push(p);
        }
        let hull = hull(pre);
        // r² is convex, so its largest value over the hull is at a vertex.
        let max_r2 = camera.max_radius2();
        if hull.len() < 3 || hull.iter().any(|p| p.length_squared() >= 0.98 * max_r2) {
            return None;
        }
        // The Jacobian's determinant stays positive (no local fold from the tangential
        // terms) on a grid over the hull's bounds.
        let (lo, hi) = hull.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        for i in 0..=16 {
            for j in 0..=16 {
                let p = lo + (hi - lo) * DVec2::new(f64::from(i) / 16.0, f64::from(j) / 16.0);
                let jac = camera.distort_jacobian(p);
                if p.length_squared() < max_r2
                    && jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0] <= 0.0
                {
                    return None;
                }
            }
        }
        let centre = hull.iter().copied().sum::<DVec2>() / hull.len() as f64;
        let planes = (0..hull.len())
            .map(|k| {
                let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
                let mut n = (b - a).perp();
                if n.dot(centre - a) < 0.0 {
                    n = -n;
                }
                (n, -n.dot(a))
            })
            .collect();
        Some(Self { planes })
    }

    /// The polygon `norm` (normalised coordinates) clipped to the lens's region, its edges cut
    /// into pieces and distorted, into `screen` (pixels).
    fn project(
        &self,
        cam: &CameraConfig,
        norm: &mut Vec<DVec2>,
        tmp: &mut Vec<DVec2>,
        screen: &mut Vec<DVec2>,
    ) {
        for &(n, d) in &self.planes {
            clip_plane(norm, |p: DVec2| n.dot(p) + d, tmp);
            if norm.len() < 3 {
                norm.clear();
                return;
            }
        }
        screen.clear();
        let Some(&first) = norm.first() else {
            return;
        };
        let mut pa = cam.distort_normalized(first);
        for k in 0..norm.len() {
            let (a, b) = (norm[k], norm[(k + 1) % norm.len()]);
            let pb = cam.distort_normalized(b);
            screen.push(pa);
            // A piece per LONG_PIECE px of chord at least (no bend hides between two ends
            // that close), each halved while its middle lies off its chord.
            let pieces = ((pb - pa).length() / LONG_PIECE).ceil().clamp(1.0, 64.0) as usize;
            let mut a0 = (a, pa);
            for i in 1..=pieces {
                let t = i as f64 / pieces as f64;
                let a1 = if i == pieces {
                    (b, pb)
                } else {
                    let q = a + (b - a) * t;
                    (q, cam.distort_normalized(q))
                };
                halve(cam, a0, a1, MAX_HALVINGS, screen);
                if i < pieces {
                    screen.push(a1.1);
                }
                a0 = a1;
            }
            pa = pb;
        }
    }
}

/// The points strictly between `a` and `b` (normalised, pixels) that keep every chord's middle
/// within [`CHORD_TOLERANCE`] of the bent edge, into `screen`.
fn halve(
    cam: &CameraConfig,
    a: (DVec2, DVec2),
    b: (DVec2, DVec2),
    depth: u32,
    screen: &mut Vec<DVec2>,
) {
    let m = (a.0 + b.0) * 0.5;
    let pm = cam.distort_normalized(m);
    if depth == 0 || (pm - (a.1 + b.1) * 0.5).length_squared() <= CHORD_TOLERANCE.powi(2) {
        return;
    }
    halve(cam, a, (m, pm), depth - 1, screen);
    screen.push(pm);
    halve(cam, (m, pm), b, depth - 1, screen);
}

/// One polygon of the frame, in the world, with its value.
struct Poly {
    pts: Vec<DVec3>,
    value: f32,
}

impl Rasteriser {
    /// `None` for a lens that folds back inside the frame (see the module's doc).
    pub fn new(camera: &CameraConfig) -> Option<Self> {
        let lens = if camera.has_distortion() {
            Some(Lens::new(camera)?)
        } else {
            None
        };
        let (w, h) = (camera.width as usize, camera.height as usize);
        Some(Self {
            camera: camera.clone(),
            w,
            h,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            acc: vec![0.0; w * h],
            rem: vec![1.0; w * h],
            cells: vec![0.0; (w + 2 * PAD) * h],
            zones: vec![[i32::MAX, i32::MIN, i32::MAX, i32::MIN]; h],
            points: Vec::new(),
            polys: Vec::new(),
            lens,
        })
    }

    /// Renders the view of a robot standing at `robot`, with `parts` where they are now (see
    /// [`Self::render_from`]).
    pub fn render(
        &mut self,
        scene: &Scene,
        parts: &[PartBox],
        robot: &crate::math::Pose2,
        opts: &RenderOptions,
    ) -> Option<Frame> {
        let (r_wc, c) = self.camera.world_pose(robot);
        self.render_from(scene, parts, &r_wc, c, opts)
    }

    /// Renders from an explicit camera pose (R_world_cam, centre), as
    /// [`super::Renderer::render_from`] does; `None` where no drawing order of the boxes is
    /// right (two sunk into each other before the camera: the ray caster draws those).
    pub fn render_from(
        &mut self,
        scene: &Scene,
        parts: &[PartBox],
        r_wc: &DMat3,
        c: DVec3,
        opts: &RenderOptions,
    ) -> Option<Frame> {
        let part_boxes = Scene::part_boxes(parts);
        let boxes: Vec<&SceneBox> = scene.boxes.iter().chain(part_boxes.iter()).collect();
        let r_cw = r_wc.transpose();
        let order = depth_order(&boxes, &r_cw, c)?;
        self.points.clear();
        self.polys.clear();
        let mut poly = Poly {
            pts: Vec::with_capacity(16),
            value: 0.0,
        };
        let mut scratch = Scratch::default();
        for bi in order {
            let b = boxes[bi];
            for face in 0..6 {
                let n = b.face_normal(face).as_dvec3();
                let a = face / 2;
                let centre = b.centre.as_dvec3() + n * f64::from(b.half[a]);
                if n.dot(c - centre) <= 0.0 {
                    continue;
                }
                let shade = face_shade(b.face_normal(face));
                let (ua, va) = ((a + 1) % 3, (a + 2) % 3);
                let fu = b.axes.col(ua).as_dvec3();
                let fv = b.axes.col(va).as_dvec3();
                let (hu, hv) = (f64::from(b.half[ua]), f64::from(b.half[va]));
                let below = b.centre.z - b.half.dot(b.axes.row(2).abs()) < 0.0;
                for d in &b.face_decals[face] {
                    decal_polys(d, centre, n, QUIET_HALF, |pts, albedo| {
                        let local: Vec<DVec2> = pts
                            .iter()
                            .map(|p| DVec2::new((*p - centre).dot(fu), (*p - centre).dot(fv)))
                            .collect();
                        let clipped = clip_rect(&local, -hu, hu, -hv, hv, &mut scratch.a2);
                        poly.pts.clear();
                        poly.pts
                            .extend(clipped.iter().map(|q| centre + fu * q.x + fv * q.y));
                        poly.value = albedo * shade;
                        self.draw(&mut poly, below, &r_cw, c, &mut scratch);
                    });
                }
                poly.pts.clear();
                for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    poly.pts.push(centre + fu * (su * hu) + fv * (sv * hv));
                }
                poly.value = b.albedo * shade;
                self.draw(&mut poly, below, &r_cw, c, &mut scratch);
            }
        }
        // The floor: its print, the sheet, the surround.
        if c.z > 0.0 {
            let n = DVec3::Z;
            for d in &scene.floor_decals {
                let centre = DVec3::new(f64::from(d.centre.x), f64::from(d.centre.y), 0.0);
                decal_polys(d, centre, n, 3.5, |pts, albedo| {
                    poly.pts.clear();
                    poly.pts.extend_from_slice(pts);
                    poly.value = albedo;
                    self.draw(&mut poly, false, &r_cw, c, &mut scratch);
                });
            }
            for o in &scene.outlines {
                let (oc, out, inn) = (o.centre.as_dvec2(), o.outer.as_dvec2(), o.inner.as_dvec2());
                let strips = [
                    (-out.x, out.x, inn.y, out.y),
                    (-out.x, out.x, -out.y, -inn.y),
                    (-out.x, -inn.x, -inn.y, inn.y),
                    (inn.x, out.x, -inn.y, inn.y),
                ];
                for (x0, x1, y0, y1) in strips {
                    rect(&mut poly, oc + DVec2::new(x0, y0), oc + DVec2::new(x1, y1));
                    poly.value = INK_ALBEDO;
                    self.draw(&mut poly, false, &r_cw, c, &mut scratch);
                }
            }
            let half = scene.floor_half.as_dvec2();
            rect(&mut poly, -half, half);
            poly.value = scene.floor_albedo;
            self.draw(&mut poly, false, &r_cw, c, &mut scratch);
            let r = f64::from(HALL_RADIUS);
            rect(&mut poly, DVec2::splat(-r), DVec2::splat(r));
            poly.value = scene.surround_albedo;
            self.draw(&mut poly, false, &r_cw, c, &mut scratch);
        }
        self.composite();
        let mut out: Vec<f32> = self
            .acc
            .iter()
            .zip(&self.rem)
            .map(|(&a, &r)| a + HALL_LEVEL * r)
            .collect();
        Some(finish(&mut out, self.w, self.h, opts))
    }

    /// Clips `poly` (to the floor's upper side when `clip_floor`, to the near plane, to the
    /// image's guard), projects it and draws it into what is left of each pixel.
    fn draw(&mut self, poly: &mut Poly, clip_floor: bool, r_cw: &DMat3, c: DVec3, s: &mut Scratch) {
        if clip_floor {
            clip_plane(&mut poly.pts, |p| p.z, &mut s.a3);
        }
        s.cam.clear();
        s.cam.extend(poly.pts.iter().map(|p| *r_cw * (*p - c)));
        clip_plane(&mut s.cam, |p| p.z - NEAR, &mut s.a3);
        if s.cam.len() < 3 {
            return;
        }
        s.screen.clear();
        match &self.lens {
            None => {
                s.screen.extend(s.cam.iter().map(|p| {
                    DVec2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy)
                }))
            }
            Some(lens) => {
                s.norm.clear();
                s.norm
                    .extend(s.cam.iter().map(|p| DVec2::new(p.x / p.z, p.y / p.z)));
                lens.project(&self.camera, &mut s.norm, &mut s.a2, &mut s.screen);
            }
        }
        if s.screen.len() < 3 {
            return;
        }
        self.fill_screen(&s.screen, poly.value, &mut s.a2);
    }

    /// Draws the polygon `pts` (pixel coordinates: pixel (u, v)'s centre at (u, v)), clipped to
    /// a guard around the image, into what is left of each pixel.
    fn fill_screen(&mut self, pts: &[DVec2], value: f32, scratch: &mut Vec<DVec2>) {
        let off = DVec2::new(PAD as f64 + 0.5, 0.5);
        let (x_lo, x_hi) = (-1.5, self.w as f64 + 0.5);
        let (y_lo, y_hi) = (-0.5, self.h as f64 - 0.5);
        let pts = clip_rect(pts, x_lo, x_hi, y_lo, y_hi, scratch);
        if pts.len() < 3 {
            return;
        }
        let pts: Vec<[f32; 2]> = pts
            .iter()
            .map(|p| [(p.x + off.x) as f32, (p.y + off.y) as f32])
            .collect();
        self.fill(&pts, value);
    }

    /// Queues the polygon `pts` (cell coordinates: x + PAD + ½, y + ½) for [`Self::composite`].
    fn fill(&mut self, pts: &[[f32; 2]], value: f32) {
        self.points.extend_from_slice(pts);
        self.polys.push((self.points.len(), value));
    }

    /// Draws the queued polygons in order into what is left of each pixel, in bands of rows on
    /// the threads there are (one band on one thread, and on wasm32). A row's pixels depend on
    /// the polygons' crossings of that row alone, which every band computes the same way
    /// ([`line`] steps each edge from its top whatever the band), so the frame is the same
    /// bytes for any number of bands.
    fn composite(&mut self) {
        #[cfg(not(target_arch = "wasm32"))]
        let bands = rayon::current_num_threads().clamp(1, 8);
        #[cfg(target_arch = "wasm32")]
        let bands = 1;
        self.composite_in(bands);
    }

    /// [`Self::composite`] in `bands` bands of rows.
    fn composite_in(&mut self, bands: usize) {
        let (w, h) = (self.w, self.h);
        let stride = w + 2 * PAD;
        let rows = h.div_ceil(bands).max(1);
        let queue = Queue {
            points: &self.points,
            polys: &self.polys,
            stride,
            h,
        };
        let band = |(i, (((acc, rem), cells), zones)): (usize, Band)| {
            acc.fill(0.0);
            rem.fill(1.0);
            queue.draw_band(i * rows, acc, rem, cells, zones);
        };
        #[cfg(not(target_arch = "wasm32"))]
        if bands > 1 {
            use rayon::prelude::*;
            self.acc
                .par_chunks_mut(rows * w)
                .zip(self.rem.par_chunks_mut(rows * w))
                .zip(self.cells.par_chunks_mut(rows * stride))
                .zip(self.zones.par_chunks_mut(rows))
                .enumerate()
                .for_each(band);
            return;
        }
        self.acc
            .chunks_mut(rows * w)
            .zip(self.rem.chunks_mut(rows * w))
            .zip(self.cells.chunks_mut(rows * stride))
            .zip(self.zones.chunks_mut(rows))
            .enumerate()
            .for_each(band);
    }
}

/// One band's rows of `acc`, `rem`, `cells` and `zones`, as the zipped chunks give them.
type Band<'a> = (
    ((&'a mut [f32], &'a mut [f32]), &'a mut [f32]),
    &'a mut [[i32; 4]],
);

/// A frame's queued polygons, drawn band by band.
struct Queue<'a> {
    points: &'a [[f32; 2]],
    polys: &'a [(usize, f32)],
    stride: usize,
    h: usize,
}

impl Queue<'_> {
    /// Every polygon, in order, into the band of rows from `b0` (`zones.len()` of them): its
    /// edges accumulated into the band's cells, then its coverage composited row by row.
    fn draw_band(
        &self,
        b0: usize,
        acc: &mut [f32],
        rem: &mut [f32],
        cells: &mut [f32],
        zones: &mut [[i32; 4]],
    ) {
        let (stride, b1) = (self.stride, b0 + zones.len());
        let w = acc.len() / zones.len().max(1);
        let mut start = 0;
        for &(end, value) in self.polys {
            let pts = &self.points[start..end];
            start = end;
            let (mut y_lo, mut y_hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for p in pts {
                y_lo = y_lo.min(p[1]);
                y_hi = y_hi.max(p[1]);
            }
            let r0 = (y_lo.floor().max(0.0) as usize).min(self.h).max(b0);
            let r1 = (y_hi.ceil().max(0.0) as usize).min(self.h).min(b1);
            if r0 >= r1 {
                continue;
            }
            for z in &mut zones[r0 - b0..r1 - b0] {
                *z = [i32::MAX, i32::MIN, i32::MAX, i32::MIN];
            }
            for k in 0..pts.len() {
                let (p, q) = (pts[k], pts[(k + 1) % pts.len()]);
                line(cells, zones, stride, b0, self.h, p, q);
            }
            for v in r0..r1 {
                let z = zones[v - b0];
                let row = &mut cells[(v - b0) * stride..(v - b0 + 1) * stride];
                let px = (v - b0) * w;
                let acc = &mut acc[px..px + w];
                let rem = &mut rem[px..px + w];
                composite_row(row, acc, rem, z, value);
            }
        }
    }
}

/// Scratch vectors of one frame's clipping.
#[derive(Default)]
struct Scratch {
    cam: Vec<DVec3>,
    screen: Vec<DVec2>,
    norm: Vec<DVec2>,
    a2: Vec<DVec2>,
    a3: Vec<DVec3>,
}

/// The rectangle [lo, hi] of the floor (z = 0) into `poly`.
fn rect(poly: &mut Poly, lo: DVec2, hi: DVec2) {
    poly.pts.clear();
    for (x, y) in [(lo.x, lo.y), (hi.x, lo.y), (hi.x, hi.y), (lo.x, hi.y)] {
        poly.pts.push(DVec3::new(x, y, 0.0));
    }
}

/// A decal's polygons, front to back, each with its albedo: the runs of white cells of each
/// row, the black square, and (`outer` > 3.5: a wall marker's paper) the square of paper around
/// it. `centre` and `n` put the decal on its surface's plane.
fn decal_polys(
    d: &Decal,
    centre: DVec3,
    n: DVec3,
    outer: f32,
    mut emit: impl FnMut(&[DVec3], f32),
) {
    let cell = 1.0 / f64::from(d.inv_cell);
    let (ax, ay) = (d.ax.as_dvec3() * cell, d.ay.as_dvec3() * cell);
    let centre = {
        let c = d.centre.as_dvec3();
        c - n * n.dot(c - centre)
    };
    let quad = |u0: f64, u1: f64, v0: f64, v1: f64| {
        [
            centre + ax * u0 + ay * v0,
            centre + ax * u1 + ay * v0,
            centre + ax * u1 + ay * v1,
            centre + ax * u0 + ay * v1,
        ]
    };
    for r in 1..6u32 {
        let mut c = 1u32;
        while c < 6 {
            if (d.cells >> (r * 7 + c)) & 1 == 0 {
                c += 1;
                continue;
            }
            let start = c;
            while c < 6 && (d.cells >> (r * 7 + c)) & 1 == 1 {
                c += 1;
            }
            let (u0, u1) = (f64::from(start) - 3.5, f64::from(c) - 3.5);
            let (v0, v1) = (2.5 - f64::from(r), 3.5 - f64::from(r));
            emit(&quad(u0, u1, v0, v1), PAPER_ALBEDO);
        }
    }
    let half = MARKER_CELLS as f64 / 2.0;
    emit(&quad(-half, half, -half, half), INK_ALBEDO);
    if outer > 3.5 {
        let q = f64::from(outer);
        emit(&quad(-q, q, -q, q), PAPER_ALBEDO);
    }
}

/// The boxes, nearest first where their projections may overlap: of two boxes that a plane
/// normal to one of their axes separates (to within a few millimetres: touching boxes), the one
/// on the camera's side; Kahn's order over those pairs, ties broken by centre distance. `None`
/// where no order is right: two boxes that overlap on screen sunk into each other, or a cycle.
fn depth_order(boxes: &[&SceneBox], r_cw: &DMat3, c: DVec3) -> Option<Vec<usize>> {
    let n = boxes.len();
    let dist: Vec<f64> = boxes
        .iter()
        .map(|b| (b.centre.as_dvec3() - c).length())
        .collect();
    let corners: Vec<[DVec3; 8]> = boxes
        .iter()
        .map(|b| b.corners().map(|p| p.as_dvec3()))
        .collect();
    // Each box's outline on screen: the hull of the part of it before the near plane, in
    // normalised coordinates (empty: out of sight). Only boxes whose outlines overlap need an
    // order: separating planes between boxes that do not overlap on screen can order them in
    // a cycle.
    let hulls: Vec<Vec<DVec2>> = corners
        .iter()
        .map(|cs| {
            let cam = cs.map(|p| *r_cw * (p - c));
            let mut pts = Vec::with_capacity(12);
            let mut add = |q: DVec3| pts.push(DVec2::new(q.x / q.z, q.y / q.z));
            for (i, p) in cam.iter().enumerate() {
                if p.z >= NEAR {
                    add(*p);
                }
                for bit in [1usize, 2, 4] {
                    let q = cam[i | bit];
                    if i & bit == 0 && (p.z >= NEAR) != (q.z >= NEAR) {
                        add(p.lerp(q, (NEAR - p.z) / (q.z - p.z)));
                    }
                }
            }
            hull(pts)
        })
        .collect();
    let mut before = vec![Vec::new(); n];
    let mut indeg = vec![0usize; n];
    for i in 0..n {
        for j in i + 1..n {
            if apart(&hulls[i], &hulls[j]) {
                continue;
            }
            // No plane between them: sunk into each other, which no order of the two draws.
            let i_front = in_front(boxes[i], boxes[j], &corners[i], &corners[j], c)?;
            let (f, b) = if i_front { (i, j) } else { (j, i) };
            before[f].push(b);
            indeg[b] += 1;
        }
    }
    let mut done = vec![false; n];
    let mut order = Vec::with_capacity(n);
    for _ in 0..n {
        // The nearest box nothing unplaced is in front of; none in a cycle.
        let k = (0..n)
            .filter(|&k| !done[k] && indeg[k] == 0)
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))?;
        done[k] = true;
        order.push(k);
        for &b in &before[k] {
            indeg[b] -= 1;
        }
    }
    Some(order)
}

/// The convex hull of `pts`, counter-clockwise (Andrew's monotone chain).
fn hull(mut pts: Vec<DVec2>) -> Vec<DVec2> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut out: Vec<DVec2> = Vec::with_capacity(pts.len() + 1);
    for pass in 0..2 {
        let start = out.len();
        for &p in pts.iter() {
            while out.len() >= start + 2 && cross(out[out.len() - 2], out[out.len() - 1], p) <= 0.0
            {
                out.pop();
            }
            out.push(p);
        }
        out.pop();
        if pass == 0 {
            pts.reverse();
        }
    }
    out
}

/// Whether two convex polygons are apart: their extents along some edge's normal do not
/// overlap (touching counts as apart: either order then draws them right).
fn apart(a: &[DVec2], b: &[DVec2]) -> bool {
    let range = |p: &[DVec2], n: DVec2| {
        p.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                let d = n.dot(*v);
                (lo.min(d), hi.max(d))
            })
    };
    let separates = |p: &[DVec2], q: &[DVec2]| {
        (0..p.len()).any(|k| {
            let n = (p[(k + 1) % p.len()] - p[k]).perp();
            let ((p0, p1), (q0, q1)) = (range(p, n), range(q, n));
            q1 <= p0 || q0 >= p1
        })
    };
    a.len() < 3 || b.len() < 3 || separates(a, b) || separates(b, a)
}

/// Whether `a` is in front of `b` seen from `c`, where a plane normal to one of their axes
/// separates them (to within a few millimetres of contact); `None` when none does, or when
/// they cannot overlap on screen.
fn in_front(
    a: &SceneBox,
    b: &SceneBox,
    ca: &[DVec3; 8],
    cb: &[DVec3; 8],
    c: DVec3,
) -> Option<bool> {
    const SLACK: f64 = 3e-3;
    let span = |pts: &[DVec3; 8], n: DVec3| {
        pts.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let d = p.dot(n);
                (lo.min(d), hi.max(d))
            })
    };
    let mut best: Option<(f64, bool)> = None;
    for m in [&a.axes, &b.axes] {
        for k in 0..3 {
            let n = m.col(k).as_dvec3();
            let (a0, a1) = span(ca, n);
            let (b0, b1) = span(cb, n);
            let cn = c.dot(n);
            // The gap between the two along n (negative: they overlap by that much).
            let (gap, a_low) = if a1 - b0 < b1 - a0 {
                (b0 - a1, true)
            } else {
                (a0 - b1, false)
            };
            if gap < -SLACK || best.is_some_and(|(g, _)| g >= gap) {
                continue;
            }
            let mid = if a_low {
                (a1 + b0) / 2.0
            } else {
                (b1 + a0) / 2.0
            };
            // a lies below the plane when a_low; the camera on a's side sees a first.
            let a_front = (cn < mid) == a_low;
            best = Some((gap, a_front));
        }
    }
    best.map(|(_, f)| f)
}

/// Sutherland–Hodgman against the half-space `side(p) ≥ 0`, in place (`out` is scratch); points
/// in 2D or 3D.
fn clip_plane<P>(pts: &mut Vec<P>, side: impl Fn(P) -> f64, out: &mut Vec<P>)
where
    P: Copy
        + std::ops::Add<Output = P>
        + std::ops::Sub<Output = P>
        + std::ops::Mul<f64, Output = P>,
{
    if pts.iter().all(|&p| side(p) >= 0.0) {
        return;
    }
    out.clear();
    for k in 0..pts.len() {
        let (p, q) = (pts[k], pts[(k + 1) % pts.len()]);
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            out.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    std::mem::swap(pts, out);
}

/// `pts` clipped to the rectangle [x0, x1] × [y0, y1] (`out` holds the result).
fn clip_rect<'a>(
    pts: &[DVec2],
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    out: &'a mut Vec<DVec2>,
) -> &'a [DVec2] {
    out.clear();
    out.extend_from_slice(pts);
    let inside = pts
        .iter()
        .all(|p| p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1);
    if inside {
        return out;
    }
    let mut tmp = Vec::with_capacity(pts.len() + 4);
    let planes: [(DVec2, f64); 4] = [
        (DVec2::X, -x0),
        (-DVec2::X, x1),
        (DVec2::Y, -y0),
        (-DVec2::Y, y1),
    ];
    for (n, d) in planes {
        clip_plane(out, |p: DVec2| p.dot(n) + d, &mut tmp);
        if out.is_empty() {
            break;
        }
    }
    out
}

/// Adds the signed area the edge p → q bounds to the cells it crosses, row by row (font-rs's
/// `draw_line`), and widens each row's zone of touched cells for the edge's direction; `cells`
/// and `zones` hold the band of rows from `b0`, and the edge is stepped from its top row
/// whatever the band, so each row gets the same crossings in any band.
fn line(
    cells: &mut [f32],
    zones: &mut [[i32; 4]],
    stride: usize,
    b0: usize,
    h: usize,
    p: [f32; 2],
    q: [f32; 2],
) {
    if p[1] == q[1] {
        return;
    }
    let (dir, p, q, zi) = if p[1] < q[1] {
        (1.0f32, p, q, 0)
    } else {
        (-1.0f32, q, p, 2)
    };
    let dxdy = (q[0] - p[0]) / (q[1] - p[1]);
    let mut x = p[0];
    let y0 = p[1].max(0.0) as usize;
    let y1 = (q[1].ceil().max(0.0) as usize).min(h).min(b0 + zones.len());
    for y in y0..y1 {
        let dy = ((y + 1) as f32).min(q[1]) - (y as f32).max(p[1]);
        let xnext = x + dxdy * dy;
        if y < b0 {
            x = xnext;
            continue;
        }
        let z = &mut zones[y - b0];
        let start = (y - b0) * stride;
        let d = dy * dir;
        let (x0, x1) = if x < xnext { (x, xnext) } else { (xnext, x) };
        let x0f = x0.floor();
        let x0i = x0f as usize;
        let x1c = x1.ceil();
        let x1i = x1c as usize;
        let last = if x1i <= x0i + 1 {
            let xmf = 0.5 * (x + xnext) - x0f;
            cells[start + x0i] += d - d * xmf;
            cells[start + x0i + 1] += d * xmf;
            x0i + 1
        } else {
            let s = (x1 - x0).recip();
            let x0frac = x0 - x0f;
            let a0 = 0.5 * s * (1.0 - x0frac) * (1.0 - x0frac);
            let x1frac = x1 - x1c + 1.0;
            let am = 0.5 * s * x1frac * x1frac;
            cells[start + x0i] += d * a0;
            if x1i == x0i + 2 {
                cells[start + x0i + 1] += d * (1.0 - a0 - am);
            } else {
                let a1 = s * (1.5 - x0frac);
                cells[start + x0i + 1] += d * (a1 - a0);
                for xi in x0i + 2..x1i - 1 {
                    cells[start + xi] += d * s;
                }
                let a2 = a1 + (x1i - x0i - 3) as f32 * s;
                cells[start + x1i - 1] += d * (1.0 - a2 - am);
            }
            cells[start + x1i] += d * am;
            x1i
        };
        z[zi] = z[zi].min(x0i as i32);
        z[zi + 1] = z[zi + 1].max(last as i32);
        x = xnext;
    }
}

/// One row of a polygon: the running sum over its touched cells (clearing them) gives each
/// pixel's coverage; between its two zones the coverage stays what the first left it.
fn composite_row(row: &mut [f32], acc: &mut [f32], rem: &mut [f32], z: [i32; 4], value: f32) {
    let (mut a, mut b) = ((z[0], z[1]), (z[2], z[3]));
    if a.0 > a.1 && b.0 > b.1 {
        return;
    }
    if b.0 < a.0 {
        std::mem::swap(&mut a, &mut b);
    }
    let w = acc.len() as i32;
    let put = |acc: &mut [f32], rem: &mut [f32], i: i32, cov: f32| {
        let u = i - PAD as i32;
        if (0..w).contains(&u) && cov > 0.0 {
            let u = u as usize;
            let take = cov.min(rem[u]);
            acc[u] += value * take;
            rem[u] -= take;
        }
    };
    let mut s = 0.0f32;
    for i in a.0..=a.1 {
        s += row[i as usize];
        row[i as usize] = 0.0;
        put(acc, rem, i, s.abs().min(1.0));
    }
    if b.0 > b.1 {
        return;
    }
    let cov = s.abs().min(1.0);
    let (g0, g1) = ((a.1 + 1 - PAD as i32).max(0), (b.0 - PAD as i32).min(w));
    if g0 < g1 && cov > 0.0 {
        let (acc, rem) = (
            &mut acc[g0 as usize..g1 as usize],
            &mut rem[g0 as usize..g1 as usize],
        );
        if cov >= WHOLE {
            for (a, r) in acc.iter_mut().zip(rem.iter_mut()) {
                *a += value * *r;
                *r = 0.0;
            }
        } else {
            for (a, r) in acc.iter_mut().zip(rem.iter_mut()) {
                let take = cov.min(*r);
                *a += value * take;
                *r -= take;
            }
        }
    }
    for i in (a.1 + 1).max(b.0)..=b.1 {
        s += row[i as usize];
        row[i as usize] = 0.0;
        put(acc, rem, i, s.abs().min(1.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::det::DetMath;

    /// Coverage of a polygon drawn alone on an empty frame (remaining coverage all 1).
    fn coverage(w: usize, h: usize, pts: &[[f32; 2]]) -> Vec<f32> {
        let cam = CameraConfig {
            width: w as u32,
            height: h as u32,
            ..CameraConfig::simtwo()
        };
        let mut r = Rasteriser::new(&cam).unwrap();
        let pts: Vec<DVec2> = pts
            .iter()
            .map(|p| DVec2::new(p[0].into(), p[1].into()))
            .collect();
        r.fill_screen(&pts, 1.0, &mut Vec::new());
        r.composite_in(1);
        assert!(r.cells.iter().all(|&c| c == 0.0), "cells left behind");
        r.acc
    }

    /// Overlapping polygons of every slope, some reaching out of the frame, drawn in 1 to 7
    /// bands of rows: the same bits in every pixel (the band a row falls in changes nothing).
    #[test]
    fn any_number_of_bands_draws_the_same_bits() {
        let cam = CameraConfig {
            width: 64,
            height: 48,
            ..CameraConfig::simtwo()
        };
        let mut seed = 7u64;
        let mut rnd = |lo: f64, hi: f64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
        };
        let polys: Vec<(Vec<DVec2>, f32)> = (0..40)
            .map(|_| {
                let (cx, cy, r) = (rnd(-10.0, 74.0), rnd(-10.0, 58.0), rnd(0.3, 30.0));
                let n = 3 + (rnd(0.0, 4.0) as usize);
                let a0 = rnd(0.0, 6.3);
                let pts = (0..n)
                    .map(|k| {
                        let a = a0 + k as f64 * std::f64::consts::TAU / n as f64;
                        DVec2::new(cx + r * a.det_cos(), cy + 0.7 * r * a.det_sin())
                    })
                    .collect();
                (pts, rnd(0.0, 1.0) as f32)
            })
            .collect();
        let draw = |bands: usize| {
            let mut r = Rasteriser::new(&cam).unwrap();
            for (pts, v) in &polys {
                r.fill_screen(pts, *v, &mut Vec::new());
            }
            r.composite_in(bands);
            let bits: Vec<u32> = r.acc.iter().chain(&r.rem).map(|v| v.to_bits()).collect();
            bits
        };
        let one = draw(1);
        assert!(one.iter().any(|&b| b != 0), "nothing drawn");
        for bands in 2..=7 {
            assert_eq!(draw(bands), one, "{bands} bands");
        }
    }

    /// A lens whose polynomial folds back inside the frame is left to the ray caster; the
    /// Raspberry Pi's is drawn.
    #[test]
    fn only_lenses_that_do_not_fold_in_the_frame_are_rasterised() {
        assert!(Rasteriser::new(&CameraConfig::rpi_v2()).is_some());
        let folding = CameraConfig {
            distortion: [-0.9, 0.0, 0.0, 0.0, 0.0],
            ..CameraConfig::simtwo()
        };
        assert!(folding.max_radius2() < 1.0, "the case must fold");
        assert!(Rasteriser::new(&folding).is_none());
    }

    /// A straight edge across a distorted frame becomes chords whose ends lie on the bent
    /// edge and whose middles lie within the tolerance of it, cut finest near the frame's
    /// edge where the lens bends most; a polygon leaving the lens's region is clipped to it.
    #[test]
    fn distorted_edges_follow_their_bend() {
        let cam = CameraConfig::rpi_v2();
        let lens = Lens::new(&cam).expect("the RPi lens");
        // A long thin triangle from far left to far right across the top of the frame, and a
        // point far outside the region.
        let (a, b, c) = (
            DVec2::new(-0.7, -0.35),
            DVec2::new(0.7, -0.35),
            DVec2::new(0.0, 9.0),
        );
        let mut norm = vec![a, b, c];
        let (mut tmp, mut screen) = (Vec::new(), Vec::new());
        lens.project(&cam, &mut norm, &mut tmp, &mut screen);
        assert!(screen.len() > 20, "{} points", screen.len());
        assert!(norm.iter().all(|p| p.y < 2.0), "not clipped: {norm:?}");
        // The pieces of the edge a b (those whose preimage lies on it), in order along it:
        // chords within the tolerance of the bent edge.
        let undist = |x: DVec2| cam.undistort_pixel(x);
        let mut on_ab: Vec<DVec2> = screen
            .iter()
            .copied()
            .filter(|&p| (undist(p).y + 0.35).abs() < 1e-9)
            .collect();
        on_ab.sort_by(|p, q| p.x.total_cmp(&q.x));
        assert!(on_ab.len() > 10, "{} points on the edge", on_ab.len());
        assert!(
            on_ab[0].x < -1.0 && on_ab[on_ab.len() - 1].x > 640.0,
            "{on_ab:?}"
        );
        for pair in on_ab.windows(2) {
            let (p, q) = (pair[0], pair[1]);
            let mid = cam.distort_normalized((undist(p) + undist(q)) * 0.5);
            let off = (mid - (p + q) * 0.5).length();
            assert!(
                off <= CHORD_TOLERANCE,
                "chord {p} {q} {off} px from the edge"
            );
        }
    }

    /// Area of `pts` ∩ the pixel square centred on (u, v), by clipping.
    fn exact(pts: &[[f32; 2]], u: usize, v: usize) -> f64 {
        let p: Vec<DVec2> = pts
            .iter()
            .map(|p| DVec2::new(p[0].into(), p[1].into()))
            .collect();
        let (x, y) = (u as f64, v as f64);
        let mut out = Vec::new();
        let q = clip_rect(&p, x - 0.5, x + 0.5, y - 0.5, y + 0.5, &mut out);
        let mut a = 0.0;
        for k in 0..q.len() {
            let (a0, a1) = (q[k], q[(k + 1) % q.len()]);
            a += a0.x * a1.y - a1.x * a0.y;
        }
        (a / 2.0).abs()
    }

    /// Every pixel's coverage is the exact area of the polygon in it: triangles, thin slivers,
    /// polygons thinner than a row, either winding, reaching out of the frame.
    #[test]
    fn coverage_is_the_exact_area_in_each_pixel() {
        let (w, h) = (40, 30);
        let cases: Vec<Vec<[f32; 2]>> = vec![
            vec![[3.2, 2.7], [30.9, 5.1], [12.3, 25.6]],
            vec![[12.3, 25.6], [30.9, 5.1], [3.2, 2.7]],
            vec![[5.0, 10.1], [35.0, 10.3], [35.0, 10.6], [5.0, 10.55]],
            vec![[20.1, 1.0], [20.4, 1.0], [21.9, 28.0], [21.6, 28.0]],
            vec![[-5.0, -3.0], [50.0, 4.0], [45.0, 40.0], [-2.0, 33.0]],
            vec![[7.5, 7.5], [17.5, 7.5], [17.5, 17.5], [7.5, 17.5]],
            vec![
                [10.0, 3.0],
                [14.0, 6.0],
                [12.0, 20.0],
                [8.0, 22.0],
                [6.0, 9.0],
            ],
        ];
        for pts in cases {
            let got = coverage(w, h, &pts);
            for v in 0..h {
                for u in 0..w {
                    let e = exact(&pts, u, v);
                    let g = f64::from(got[v * w + u]);
                    assert!((g - e).abs() < 2e-5, "{pts:?} pixel ({u}, {v}): {g} vs {e}");
                }
            }
        }
    }

    /// Two polygons sharing an edge cover the pixels along it whole, between them.
    #[test]
    fn neighbours_sum_to_whole_pixels() {
        let cam = CameraConfig {
            width: 30,
            height: 20,
            ..CameraConfig::simtwo()
        };
        let mut r = Rasteriser::new(&cam).unwrap();
        let p = |x: f64, y: f64| DVec2::new(x, y);
        let (a, b, c, d) = (p(2.0, 1.3), p(27.2, 4.9), p(25.0, 18.1), p(4.4, 15.2));
        let m = p(13.7, 9.1);
        let mut s = Vec::new();
        r.fill_screen(&[a, b, m], 0.25, &mut s);
        r.fill_screen(&[b, c, m], 0.5, &mut s);
        r.fill_screen(&[c, d, m], 0.75, &mut s);
        r.fill_screen(&[d, a, m], 1.0, &mut s);
        r.composite_in(1);
        // Pixels well inside the quad a b c d are covered whole by the four.
        for v in 6..13 {
            for u in 10..18 {
                let i = v * 30 + u;
                assert!(r.rem[i].abs() < 1e-5, "({u}, {v}) left {}", r.rem[i]);
            }
        }
    }
}
