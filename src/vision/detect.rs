//! The ArUco detector in pure Rust (no C: it builds for wasm32; natively, where rayon has
//! threads, its three threshold windows, the candidate groups' bit reading and the corner
//! refinement run side by side, with the same result). It follows OpenCV
//! 4.6's `aruco::detectMarkers` step by step, with OpenCV's default parameters, so the two can
//! be compared candidate for candidate:
//!
//! 1. adaptive threshold (mean over a window, minus 7, inverted) at windows 3, 13 and 23 px;
//! 2. outer borders of each binary image's components (Suzuki–Abe border following, as OpenCV's
//!    `findContours`, traced only for components large enough: `contours`), polygon approximation (Douglas–Peucker, ε = 3 % of the contour length,
//!    started as OpenCV starts it on closed curves, each vertex then moved to the true corner) to
//!    convex quadrilaterals, with perimeter, corner-distance and image-border limits;
//! 3. near-identical quads (from the different windows) grouped, the largest kept;
//! 4. each quad's perspective removed: the 7 × 7 cell grid sampled through the homography,
//!    Otsu's threshold on the cell means, the black border checked, the 5 × 5 bits looked up in
//!    the dictionary in all four rotations with error correction;
//! 5. nested and duplicate detections suppressed; corners refined to sub-pixel (gradient-based,
//!    as OpenCV's `cornerSubPix`; OpenCV's default is no refinement), or, on markers over 70 px
//!    a side, where the four fitted edge lines meet (as `CORNER_REFINE_CONTOUR`; blur and rounded
//!    print corners at that scale are wider than the gradient window).
//!
//! Written here because no maintained crate detects OpenCV's DICT_5X5 family; imageproc provides
//! the open-curve Douglas–Peucker step. The adaptive threshold is our own (a summed-area table)
//! to match OpenCV's exact semantics (rounded box mean, replicated border, `src ≤ mean − 7`),
//! which imageproc's `adaptive_threshold` does not. Known divergences: `docs/vision.md`.

use super::contours::{BitImage, outer_borders, pack_01};
use crate::math::det::DetMath;
use glam::DVec2;
use image::GrayImage;
use imageproc::geometry::approximate_polygon_dp;
use imageproc::point::Point;
use serde::{Deserialize, Serialize};

use super::geometry::{apply, homography, otsu};
use crate::aruco::Dictionary;

/// Detector parameters; the defaults are OpenCV 4.6's, except sub-pixel refinement (on here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorParams {
    pub adaptive_thresh_win_size_min: u32,
    pub adaptive_thresh_win_size_max: u32,
    pub adaptive_thresh_win_size_step: u32,
    pub adaptive_thresh_constant: f64,
    pub min_marker_perimeter_rate: f64,
    pub max_marker_perimeter_rate: f64,
    pub polygonal_approx_accuracy_rate: f64,
    pub min_corner_distance_rate: f64,
    pub min_distance_to_border: f64,
    pub min_marker_distance_rate: f64,
    /// Samples per cell side when reading bits.
    pub cell_samples: u32,
    pub perspective_remove_ignored_margin_per_cell: f64,
    pub max_erroneous_bits_in_border_rate: f64,
    pub min_otsu_std_dev: f64,
    /// Fraction of the dictionary's correction capacity used (OpenCV: 0.6 → 1 bit for 5 × 5).
    pub error_correction_rate: f64,
    pub corner_refinement: bool,
    pub corner_refinement_win_size: u32,
    pub corner_refinement_max_iterations: u32,
    pub corner_refinement_min_accuracy: f64,
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self {
            adaptive_thresh_win_size_min: 3,
            adaptive_thresh_win_size_max: 23,
            adaptive_thresh_win_size_step: 10,
            adaptive_thresh_constant: 7.0,
            min_marker_perimeter_rate: 0.03,
            max_marker_perimeter_rate: 4.0,
            polygonal_approx_accuracy_rate: 0.03,
            min_corner_distance_rate: 0.05,
            min_distance_to_border: 3.0,
            min_marker_distance_rate: 0.05,
            cell_samples: 4,
            perspective_remove_ignored_margin_per_cell: 0.13,
            max_erroneous_bits_in_border_rate: 0.35,
            min_otsu_std_dev: 5.0,
            error_correction_rate: 0.6,
            corner_refinement: true,
            corner_refinement_win_size: 5,
            corner_refinement_max_iterations: 30,
            corner_refinement_min_accuracy: 0.01,
        }
    }
}

/// A decoded marker: id, corners (printed top-left, top-right, bottom-right, bottom-left; OpenCV's
/// pixel convention) and how many bits were corrected.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub id: u32,
    pub corners: [DVec2; 4],
    pub hamming: u32,
}

/// A quadrilateral that may be a marker, corners clockwise in the image.
#[derive(Debug, Clone)]
struct Candidate {
    corners: [DVec2; 4],
    /// Contour length in pixels (OpenCV's `contour.size()`).
    perimeter: usize,
}

/// Detects markers of `dict` in `img`.
pub fn detect(img: &GrayImage, dict: &Dictionary, params: &DetectorParams) -> Vec<Detection> {
    detect_inner(img, dict, params, None)
}

/// [`detect`], and the candidates that were no marker of `dict` (OpenCV's `rejectedImgPoints`:
/// quadrilaterals whose bits did not decode), corners clockwise.
pub fn detect_with_rejected(
    img: &GrayImage,
    dict: &Dictionary,
    params: &DetectorParams,
) -> (Vec<Detection>, Vec<[DVec2; 4]>) {
    let mut rejected = Vec::new();
    let found = detect_inner(img, dict, params, Some(&mut rejected));
    (found, rejected)
}

fn detect_inner(
    img: &GrayImage,
    dict: &Dictionary,
    params: &DetectorParams,
    mut rejected: Option<&mut Vec<[DVec2; 4]>>,
) -> Vec<Detection> {
    let groups = filter_too_close(
        find_candidates(img, params),
        params.min_marker_distance_rate,
    );
    let max_bits =
        (f64::from(dict.max_correction_bits) * params.error_correction_rate).floor() as u32;
    // The first candidate that decodes and is framed as a marker is (dark border, light around
    // it); else the first that decodes. A marker printed on a sheet with a narrow margin, lying
    // on a darker table, also decodes from the sheet's outline: that outline has the sheet's
    // white inside it and the table outside.
    let read = |g: &Vec<Candidate>| {
        let mut first = None;
        for c in g {
            if let Some(d) = identify(img, c, dict, max_bits, params) {
                if framed(img, &c.corners, dict.marker_size + 2) {
                    return Some((d, c.perimeter));
                }
                first.get_or_insert((d, c.perimeter));
            }
        }
        first
    };
    let mut found: Vec<(Detection, usize)> = Vec::with_capacity(groups.len());
    for (g, read) in groups.iter().zip(each(&groups, read)) {
        match read {
            Some(d) => found.push(d),
            None => {
                if let (Some(r), Some(c)) = (rejected.as_deref_mut(), g.first()) {
                    r.push(c.corners);
                }
            }
        }
    }
    suppress_nested(&mut found);
    let mut out: Vec<Detection> = found.into_iter().map(|(d, _)| d).collect();
    if params.corner_refinement {
        let refine = |d: &Detection| {
            let mut d = d.clone();
            let side = (0..4)
                .map(|i| (d.corners[(i + 1) % 4] - d.corners[i]).length())
                .fold(f64::MAX, f64::min);
            let win =
                ((side / 7.0).floor() as i32).clamp(2, params.corner_refinement_win_size as i32);
            // A marker this large spans more than twice the corner window per cell: blur and
            // rounded print corners at that scale are wider than the window can see, so the
            // corners are where the edge lines meet instead.
            let lines = if side > 14.0 * f64::from(params.corner_refinement_win_size.max(1)) {
                edge_lines_corners(img, &d.corners)
            } else {
                None
            };
            match lines {
                Some(c) => d.corners = c,
                None => {
                    for c in &mut d.corners {
                        *c = refine_corner(img, *c, win, params);
                    }
                }
            }
            d
        };
        out = each(&out, refine);
    }
    out.sort_by_key(|d| d.id);
    out
}

/// `f` of each item, in order; natively, where rayon has threads, items side by side (each
/// result depends on its item alone, so the same results either way).
fn each<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    #[cfg(not(target_arch = "wasm32"))]
    if rayon::current_num_threads() > 1 && items.len() > 1 {
        use rayon::prelude::*;
        return items.par_iter().map(f).collect();
    }
    items.iter().map(f).collect()
}

/// A summed-area table of the image padded by replicating its border, shared by every window
/// size of the adaptive threshold.
pub struct BoxSums {
    w: usize,
    h: usize,
    pad: usize,
    stride: usize,
    sat: Vec<u32>,
}

impl BoxSums {
    /// For windows up to `2 · pad + 1` pixels.
    pub fn new(img: &GrayImage, pad: usize) -> Self {
        Self::new_in(img, pad, Vec::new())
    }

    /// [`Self::new`] in `buf`'s memory (a frame's table is 1.3 MB: allocated and zeroed anew
    /// each frame, it cost as much as filling it); [`Self::into_buffer`] gives it back.
    pub fn new_in(img: &GrayImage, pad: usize, mut sat: Vec<u32>) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let raw = img.as_raw();
        let (pw, ph) = (w + 2 * pad, h + 2 * pad);
        let stride = pw + 1;
        // Every entry but the first row and column is written below: those are zeroed, the
        // rest of a reused buffer is taken as it is.
        sat.resize(stride * (ph + 1), 0);
        sat[..stride].fill(0);
        for row in sat.chunks_exact_mut(stride) {
            row[0] = 0;
        }
        let padded_row = |y: usize, out: &mut [u8]| {
            let sy = y.saturating_sub(pad).min(h - 1);
            let src = &raw[sy * w..(sy + 1) * w];
            out[..pad].fill(src[0]);
            out[pad..pad + w].copy_from_slice(src);
            out[pad + w..].fill(src[w - 1]);
        };
        let (mut p0, mut p1) = (vec![0u8; pw], vec![0u8; pw]);
        // Two rows at a time: each row's running sum is a chain of dependent additions, and
        // two independent chains run side by side (the same sums, so the same table).
        let mut y = 0;
        while y < ph {
            let two = y + 1 < ph;
            padded_row(y, &mut p0);
            if two {
                padded_row(y + 1, &mut p1);
            }
            let (above, rest) = sat.split_at_mut((y + 1) * stride);
            let above = &above[y * stride + 1..][..pw];
            let (here, next) = rest.split_at_mut(stride);
            let here = &mut here[1..1 + pw];
            if two {
                let next = &mut next[1..1 + pw];
                let (mut r0, mut r1) = (0u32, 0u32);
                for x in 0..pw {
                    r0 += u32::from(p0[x]);
                    r1 += u32::from(p1[x]);
                    let v = above[x] + r0;
                    here[x] = v;
                    next[x] = v + r1;
                }
                y += 2;
            } else {
                let mut r0 = 0u32;
                for x in 0..pw {
                    r0 += u32::from(p0[x]);
                    here[x] = above[x] + r0;
                }
                y += 1;
            }
        }
        Self {
            w,
            h,
            pad,
            stride,
            sat,
        }
    }

    /// The table's memory, for the next [`Self::new_in`].
    pub fn into_buffer(self) -> Vec<u32> {
        self.sat
    }

    /// OpenCV's adaptive threshold, `ADAPTIVE_THRESH_MEAN_C` + `THRESH_BINARY_INV`: 255 where the
    /// pixel is at least `c` below the mean of its `win × win` window (OpenCV's box filter rounds
    /// the mean half to even; the border is replicated).
    pub fn threshold(&self, img: &GrayImage, win: usize, c: f64) -> GrayImage {
        let bits = self.threshold_bits(img, win, c);
        GrayImage::from_fn(self.w as u32, self.h as u32, |x, y| {
            image::Luma([u8::from(bits.get(x as i32, y as i32)) * 255])
        })
    }

    /// [`Self::threshold`] as one bit per pixel.
    pub fn threshold_bits(&self, img: &GrayImage, win: usize, c: f64) -> BitImage {
        let r = win / 2;
        assert!(r <= self.pad, "window {win} exceeds the padding");
        let idelta = c.floor() as i32;
        let area = (win * win) as u64;
        // The test in f32 where every value it compares is an integer below 2^24 (OpenCV's
        // windows and constant: 23 px and 7 give at most 2^19), else in u64.
        let largest = (2 * 255 * area).max((2 * (255 + i64::from(idelta)).max(0) as u64) * area);
        let rows = |row: &RowBits| self.threshold_rows(img, win, row);
        if largest < 1 << 24 {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                return rows(&|r, _, words| unsafe {
                    row_bits_avx2(r, idelta, area as i32, words)
                });
            }
            let a = area as f32;
            rows(&|r, dst, words| {
                row_f32(r, idelta, a, dst);
                pack_01(dst, words);
            })
        } else {
            rows(&|r, dst, words| {
                for (x, d) in dst.iter_mut().enumerate() {
                    *d = u8::from(foreground_u64(r.sum(x), i32::from(r.src[x]) + idelta, area));
                }
                pack_01(dst, words);
            })
        }
    }

    /// The threshold of window `win`, each row's bits written by `row` (given a row of bytes
    /// to use on the way).
    fn threshold_rows(&self, img: &GrayImage, win: usize, row: &RowBits) -> BitImage {
        let raw = img.as_raw();
        let mut out = BitImage::new(self.w, self.h);
        let mut dst = vec![0u8; self.w];
        let off = self.pad - win / 2;
        let w = self.w;
        for y in 0..self.h {
            let top = &self.sat[(y + off) * self.stride + off..][..w + win];
            let bottom = &self.sat[(y + off + win) * self.stride + off..][..w + win];
            let r = Row {
                top_left: &top[..w],
                top_right: &top[win..],
                bottom_left: &bottom[..w],
                bottom_right: &bottom[win..],
                src: &raw[y * w..][..w],
            };
            row(r, &mut dst, out.row_words_mut(y));
        }
        out
    }
}

/// Writes one row of a threshold's bits (its words), given a row of bytes to use on the way.
type RowBits<'a> = dyn Fn(Row, &mut [u8], &mut [u64]) + 'a;

/// One row of the threshold: the summed-area table at each pixel's window corners (all as long
/// as the row) and the pixels.
#[derive(Clone, Copy)]
struct Row<'a> {
    top_left: &'a [u32],
    top_right: &'a [u32],
    bottom_left: &'a [u32],
    bottom_right: &'a [u32],
    src: &'a [u8],
}

impl Row<'_> {
    /// The window's sum at pixel `x`.
    #[inline(always)]
    fn sum(&self, x: usize) -> u32 {
        self.bottom_right[x] + self.top_left[x] - self.top_right[x] - self.bottom_left[x]
    }
}

/// A row's foreground bytes by [`foreground_f32`]; the loop vectorises (equal-length slices, no
/// branches).
#[inline(always)]
fn row_f32(r: Row, idelta: i32, area: f32, dst: &mut [u8]) {
    let n = dst.len();
    let (tl, tr, bl, br, src) = (
        &r.top_left[..n],
        &r.top_right[..n],
        &r.bottom_left[..n],
        &r.bottom_right[..n],
        &r.src[..n],
    );
    for x in 0..n {
        let sum = br[x] + tl[x] - tr[x] - bl[x];
        dst[x] = u8::from(foreground_f32(sum, i32::from(src[x]) + idelta, area));
    }
}

/// A row's foreground as bits, eight pixels an instruction (AVX2), the test of
/// [`foreground_f32`] in exact i32 arithmetic (where `threshold_bits` takes the f32 test, every
/// value is below 2^24), each eight lanes' signs gathered by `movemask` straight into the row's
/// words: no bytes in between. Chosen at run time where the CPU has AVX2; the same bits as
/// [`row_f32`] packed (a test), so the same on any CPU.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn row_bits_avx2(r: Row, idelta: i32, area: i32, words: &mut [u64]) {
    use std::arch::x86_64::*;
    let n = r.src.len();
    let (tl, tr, bl, br) = (
        &r.top_left[..n],
        &r.top_right[..n],
        &r.bottom_left[..n],
        &r.bottom_right[..n],
    );
    let words = &mut words[..n.div_ceil(64)];
    words.fill(0);
    let (delta, area_v, one, zero) = (
        _mm256_set1_epi32(idelta),
        _mm256_set1_epi32(area),
        _mm256_set1_epi32(1),
        _mm256_setzero_si256(),
    );
    // The foreground of pixels x..x + 8 as the low 8 bits.
    let eight = |x: usize| -> u64 {
        debug_assert!(x + 8 <= n);
        // SAFETY: x + 8 <= n, and every slice read has n entries.
        let (sum, src) = unsafe {
            let load = |s: &[u32]| _mm256_loadu_si256(s.as_ptr().add(x).cast::<__m256i>());
            let sum = _mm256_sub_epi32(
                _mm256_sub_epi32(_mm256_add_epi32(load(br), load(tl)), load(tr)),
                load(bl),
            );
            let src =
                _mm256_cvtepu8_epi32(_mm_loadl_epi64(r.src.as_ptr().add(x).cast::<__m128i>()));
            (sum, src)
        };
        let lhs = _mm256_slli_epi32::<1>(sum);
        let k = _mm256_add_epi32(src, delta);
        let twice_less = _mm256_max_epi32(_mm256_sub_epi32(_mm256_slli_epi32::<1>(k), one), zero);
        let rhs = _mm256_mullo_epi32(twice_less, area_v);
        let even = _mm256_cmpeq_epi32(_mm256_and_si256(k, one), zero);
        let fg = _mm256_or_si256(
            _mm256_or_si256(_mm256_cmpgt_epi32(one, k), _mm256_cmpgt_epi32(lhs, rhs)),
            _mm256_and_si256(_mm256_cmpeq_epi32(lhs, rhs), even),
        );
        _mm256_movemask_ps(_mm256_castsi256_ps(fg)) as u32 as u64
    };
    let full = n / 8;
    for b in 0..full {
        let x = 8 * b;
        words[x / 64] |= eight(x) << (x % 64);
    }
    for x in 8 * full..n {
        let k = i32::from(r.src[x]) + idelta;
        if foreground_u64(r.sum(x), k, area as u64) {
            words[x / 64] |= 1 << (x % 64);
        }
    }
}

/// Whether a pixel is foreground: round(sum / area) ≥ k (OpenCV's box mean rounds half to
/// even), without dividing: round(s/a) ≥ k ⇔ 2s > (2k − 1)a, or 2s = (2k − 1)a and k is even.
/// In f32, exact where every value is an integer below 2^24 (`threshold_bits` checks): f32
/// because baseline x86-64 (SSE2) multiplies four f32 in one instruction and four u32 only in
/// five. Branch-free, so the pixel loop vectorises.
#[inline(always)]
fn foreground_f32(sum: u32, k: i32, area: f32) -> bool {
    let lhs = (2 * sum) as i32 as f32;
    let rhs = (2 * k - 1).max(0) as f32 * area;
    (k <= 0) | (lhs > rhs) | ((lhs == rhs) & (k & 1 == 0))
}

/// [`foreground_f32`] in u64, exact for any window and constant.
#[inline(always)]
fn foreground_u64(sum: u32, k: i32, area: u64) -> bool {
    let lhs = 2 * u64::from(sum);
    let rhs = (2 * i64::from(k) - 1).max(0) as u64 * area;
    (k <= 0) | (lhs > rhs) | ((lhs == rhs) & (k & 1 == 0))
}

/// One adaptive threshold (see [`BoxSums::threshold`]).
pub fn adaptive_threshold(img: &GrayImage, win: u32, c: f64) -> GrayImage {
    BoxSums::new(img, win as usize / 2).threshold(img, win as usize, c)
}

fn find_candidates(img: &GrayImage, p: &DetectorParams) -> Vec<Candidate> {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let max_dim = w.max(h);
    let min_perimeter = (p.min_marker_perimeter_rate * max_dim) as usize;
    let max_perimeter = (p.max_marker_perimeter_rate * max_dim) as usize;
    let mut out = Vec::new();
    if img.width() < 3 || img.height() < 3 {
        return out;
    }
    thread_local! {
        // The summed-area table's memory, kept from frame to frame on each thread.
        static SAT: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let buf = SAT.with(|b| std::mem::take(&mut *b.borrow_mut()));
    let sums = BoxSums::new_in(img, p.adaptive_thresh_win_size_max as usize / 2, buf);
    let mut wins = Vec::new();
    let mut win = p.adaptive_thresh_win_size_min.max(3) | 1;
    while win <= p.adaptive_thresh_win_size_max {
        wins.push(win as usize);
        win += p.adaptive_thresh_win_size_step.max(1);
    }
    let of_window = |&win: &usize| {
        let binary = sums.threshold_bits(img, win, p.adaptive_thresh_constant);
        let mut out = Vec::new();
        // Markers are dark squares on light ground: their outline is an outer border.
        for border in outer_borders(&binary, min_perimeter, max_perimeter) {
            let points: Vec<Point<i32>> = border.iter().map(|&(x, y)| Point::new(x, y)).collect();
            let n = points.len();
            let approx = approximate_closed(&points, n as f64 * p.polygonal_approx_accuracy_rate);
            if approx.len() != 4 {
                continue;
            }
            let approx = polish(&points, &approx);
            if let Some(corners) = quad(&approx, n, w, h, p) {
                out.push(Candidate {
                    corners,
                    perimeter: n,
                });
            }
        }
        out
    };
    // The windows side by side where there are threads (natively), their candidates joined in
    // window order either way, so the detections do not depend on the threads.
    out.extend(each(&wins, of_window).into_iter().flatten());
    SAT.with(|b| *b.borrow_mut() = sums.into_buffer());
    out
}

/// Douglas–Peucker on a closed contour, as OpenCV's `approxPolyDP(closed = true)` starts it: from
/// two far-apart points (the point farthest from the first, then the point farthest from that),
/// simplifying both arcs between them with imageproc's open-curve DP. imageproc's own closed mode
/// simplifies from the contour's first point to its last (two neighbouring pixels: a degenerate
/// chord) and keeps the first point as a vertex, which turns clean squares into pentagons.
fn approximate_closed(points: &[Point<i32>], epsilon: f64) -> Vec<Point<i32>> {
    let n = points.len();
    if n < 4 {
        return points.to_vec();
    }
    let d2 = |a: Point<i32>, b: Point<i32>| {
        let (dx, dy) = (f64::from(a.x - b.x), f64::from(a.y - b.y));
        dx * dx + dy * dy
    };
    let farthest = |from: usize| {
        (0..n)
            .max_by(|&i, &j| d2(points[from], points[i]).total_cmp(&d2(points[from], points[j])))
            .unwrap_or(0)
    };
    let a = farthest(0);
    let b = farthest(a);
    let (a, b) = (a.min(b), a.max(b));
    if a == b {
        return vec![points[a]];
    }
    let arc1: Vec<Point<i32>> = points[a..=b].to_vec();
    let arc2: Vec<Point<i32>> = points[b..]
        .iter()
        .chain(points[..=a].iter())
        .copied()
        .collect();
    let mut out = approximate_polygon_dp(&arc1, epsilon, false);
    out.pop();
    let mut second = approximate_polygon_dp(&arc2, epsilon, false);
    second.pop();
    out.extend(second);
    out
}

/// Moves each of the four vertices to the contour point farthest from the line through its two
/// neighbours, between them: the true corner. Douglas–Peucker may leave a vertex partway along an
/// edge next to a blunt (foreshortened) corner; OpenCV's `approxPolyDP` splits the contour
/// differently and does not always agree with imageproc's, so this makes the result independent
/// of where the split fell.
fn polish(contour: &[Point<i32>], approx: &[Point<i32>]) -> Vec<Point<i32>> {
    let n = contour.len();
    let mut idx: Vec<usize> = approx
        .iter()
        .filter_map(|a| contour.iter().position(|c| c == a))
        .collect();
    if idx.len() != 4 {
        return approx.to_vec();
    }
    let pt = |i: usize| DVec2::new(f64::from(contour[i].x), f64::from(contour[i].y));
    for _ in 0..2 {
        for k in 0..4 {
            let (prev, next) = (idx[(k + 3) % 4], idx[(k + 1) % 4]);
            let (a, b) = (pt(prev), pt(next));
            let dir = (b - a).normalize_or_zero();
            let mut best = (f64::NEG_INFINITY, idx[k]);
            let mut i = (prev + 1) % n;
            while i != next {
                let d = (pt(i) - a).perp_dot(dir).abs();
                if d > best.0 {
                    best = (d, i);
                }
                i = (i + 1) % n;
            }
            idx[k] = best.1;
        }
    }
    idx.iter().map(|&i| contour[i]).collect()
}

/// A convex quadrilateral from an approximated contour, clockwise in the image, or `None`.
fn quad(approx: &[Point<i32>], n: usize, w: f64, h: f64, p: &DetectorParams) -> Option<[DVec2; 4]> {
    if approx.len() != 4 {
        return None;
    }
    let c: Vec<DVec2> = approx
        .iter()
        .map(|q| DVec2::new(f64::from(q.x), f64::from(q.y)))
        .collect();
    let cross = |i: usize| {
        let (a, b, d) = (c[i], c[(i + 1) % 4], c[(i + 2) % 4]);
        (b - a).perp_dot(d - b)
    };
    let signs: Vec<f64> = (0..4).map(cross).collect();
    if !(signs.iter().all(|&s| s > 0.0) || signs.iter().all(|&s| s < 0.0)) {
        return None;
    }
    let min_dist = (0..4)
        .map(|i| (c[(i + 1) % 4] - c[i]).length())
        .fold(f64::MAX, f64::min);
    if min_dist < n as f64 * p.min_corner_distance_rate {
        return None;
    }
    let b = p.min_distance_to_border;
    if c.iter()
        .any(|q| q.x < b || q.y < b || q.x > w - 1.0 - b || q.y > h - 1.0 - b)
    {
        return None;
    }
    let mut corners = [c[0], c[1], c[2], c[3]];
    // Clockwise in image coordinates (y down) means a positive cross product.
    if (corners[1] - corners[0]).perp_dot(corners[2] - corners[0]) < 0.0 {
        corners.swap(1, 3);
    }
    Some(corners)
}

fn area(c: &[DVec2; 4]) -> f64 {
    0.5 * (0..4)
        .map(|i| c[i].perp_dot(c[(i + 1) % 4]))
        .sum::<f64>()
        .abs()
}

/// Groups candidates whose corners nearly coincide (OpenCV's `minMarkerDistanceRate`). Each group
/// is ordered by area, largest first (OpenCV keeps only the largest; we fall back to the next
/// when it does not decode).
fn filter_too_close(cands: Vec<Candidate>, rate: f64) -> Vec<Vec<Candidate>> {
    let n = cands.len();
    let mut group: Vec<usize> = (0..n).collect();
    fn root(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            let min_perimeter = cands[i].perimeter.min(cands[j].perimeter) as f64;
            let limit = (min_perimeter * rate).powi(2);
            let close = (0..4).any(|shift| {
                let d: f64 = (0..4)
                    .map(|c| {
                        (cands[i].corners[(c + shift) % 4] - cands[j].corners[c]).length_squared()
                    })
                    .sum::<f64>()
                    / 4.0;
                d < limit
            });
            if close {
                let (a, b) = (root(&mut group, i), root(&mut group, j));
                group[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<Candidate>> =
        std::collections::BTreeMap::new();
    for (i, c) in cands.iter().enumerate() {
        let r = root(&mut group, i);
        groups.entry(r).or_default().push(c.clone());
    }
    groups
        .into_values()
        .map(|mut g| {
            g.sort_by(|a, b| area(&b.corners).total_cmp(&area(&a.corners)));
            g
        })
        .collect()
}

/// Bilinear sample with clamped borders: [`sample_inside`] where the clamps cannot act (the
/// same bits, without them), else [`sample_clamped`].
#[inline(always)]
fn sample(img: &GrayImage, p: DVec2) -> f64 {
    let (w, h) = (img.width(), img.height());
    if p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(w) - 1.0 && p.y < f64::from(h) - 1.0 {
        sample_inside(img.as_raw(), w as usize, p)
    } else {
        sample_clamped(img, p)
    }
}

/// Bilinear sample with clamped borders, at any point.
fn sample_clamped(img: &GrayImage, p: DVec2) -> f64 {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let x = p.x.clamp(0.0, (w - 1) as f64);
    let y = p.y.clamp(0.0, (h - 1) as f64);
    // Non-negative after the clamp: truncation is floor (and no libm call).
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let raw = img.as_raw();
    let g = |xx: usize, yy: usize| f64::from(raw[yy * w + xx]);
    let top = g(x0, y0) * (1.0 - fx) + g(x1, y0) * fx;
    let bottom = g(x0, y1) * (1.0 - fx) + g(x1, y1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// [`sample`] at a point `p` with `0 <= p.x < width - 1` and `0 <= p.y < height - 1`, where its
/// clamps change nothing: the same arithmetic on the same pixels, without the clamps.
#[inline(always)]
fn sample_inside(raw: &[u8], stride: usize, p: DVec2) -> f64 {
    let (x0, y0) = (p.x as usize, p.y as usize);
    let (fx, fy) = (p.x - x0 as f64, p.y - y0 as f64);
    let i = y0 * stride + x0;
    let g = |i: usize| f64::from(raw[i]);
    let top = g(i) * (1.0 - fx) + g(i + 1) * fx;
    let bottom = g(i + stride) * (1.0 - fx) + g(i + stride + 1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// The central-difference gradient at `at` of the image that `s` samples.
#[inline(always)]
fn gradient(at: DVec2, s: impl Fn(DVec2) -> f64) -> (f64, f64) {
    (
        (s(at + DVec2::X) - s(at - DVec2::X)) * 0.5,
        (s(at + DVec2::Y) - s(at - DVec2::Y)) * 0.5,
    )
}

/// Reads the candidate's cells and looks the bits up.
fn identify(
    img: &GrayImage,
    cand: &Candidate,
    dict: &Dictionary,
    max_bits: u32,
    p: &DetectorParams,
) -> Option<Detection> {
    let cells = dict.marker_size + 2;
    let side = cells as f64;
    let square = [
        DVec2::ZERO,
        DVec2::new(side, 0.0),
        DVec2::new(side, side),
        DVec2::new(0.0, side),
    ];
    let h = homography(&square, &cand.corners)?;
    let k = p.cell_samples.max(1) as usize;
    let m = p.perspective_remove_ignored_margin_per_cell;
    // Each sample's offset in its cell, past the margin (the same for every cell).
    let within: Vec<f64> = (0..k)
        .map(|j| (j as f64 + 0.5) / k as f64 * (1.0 - 2.0 * m))
        .collect();
    let mut means = Vec::with_capacity(cells * cells);
    for r in 0..cells {
        for c in 0..cells {
            let mut sum = 0.0;
            for &di in &within {
                for &dj in &within {
                    let (u, v) = (c as f64 + m + dj, r as f64 + m + di);
                    sum += sample(img, apply(&h, DVec2::new(u, v)));
                }
            }
            means.push(sum / (k * k) as f64);
        }
    }
    let mean = means.iter().sum::<f64>() / means.len() as f64;
    let std = (means.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / means.len() as f64).sqrt();
    if std < p.min_otsu_std_dev {
        return None;
    }
    let thr = otsu(&means)?;
    let white = |r: usize, c: usize| means[r * cells + c] > thr;
    let mut border_errors = 0;
    for r in 0..cells {
        for c in 0..cells {
            if (r == 0 || c == 0 || r == cells - 1 || c == cells - 1) && white(r, c) {
                border_errors += 1;
            }
        }
    }
    let n = dict.marker_size;
    let max_border = ((n * n) as f64 * p.max_erroneous_bits_in_border_rate) as usize;
    if border_errors > max_border {
        return None;
    }
    let mut code = 0u32;
    for r in 0..n {
        for c in 0..n {
            code = (code << 1) | u32::from(white(r + 1, c + 1));
        }
    }
    let found = dict.identify(code, max_bits)?;
    // The observed grid is the printed one turned `rotation` quarter turns clockwise, so the
    // printed top-left sits at candidate corner `rotation`.
    let k = found.rotation as usize;
    let corners = std::array::from_fn(|j| cand.corners[(j + k) % 4]);
    Some(Detection {
        id: found.id,
        corners,
        hamming: found.hamming,
    })
}

/// Side `k` of the quad `corners` (from corner k to k + 1) about its `centre`: its ends, length
/// and unit normal pointing out of the quad.
fn side(corners: &[DVec2; 4], k: usize, centre: DVec2) -> (DVec2, DVec2, f64, DVec2) {
    let (a, b) = (corners[k], corners[(k + 1) % 4]);
    let len = (b - a).length();
    let u = (b - a) / len;
    let n = u.perp();
    let n = if n.dot(a - centre) < 0.0 { -n } else { n };
    (a, b, len, n)
}

/// Whether the quad `corners` has a dark frame inside its sides and light outside them, as a
/// marker's outline has (its black border in its quiet zone): the mean of samples a quarter of
/// a cell inside each side is below the mean of those a quarter of a cell outside.
fn framed(img: &GrayImage, corners: &[DVec2; 4], cells: usize) -> bool {
    let centre = corners.iter().copied().sum::<DVec2>() / 4.0;
    let (mut inside, mut outside) = (0.0, 0.0);
    for k in 0..4 {
        let (a, b, len, n) = side(corners, k, centre);
        let reach = len / (4 * cells) as f64;
        for t in [0.25, 0.5, 0.75] {
            let p = a + (b - a) * t;
            inside += sample(img, p - n * reach);
            outside += sample(img, p + n * reach);
        }
    }
    inside < outside
}

fn contains(poly: &[DVec2; 4], p: DVec2) -> bool {
    (0..4).all(|i| (poly[(i + 1) % 4] - poly[i]).perp_dot(p - poly[i]) >= 0.0)
}

/// Drops detections nested inside a larger one (a marker's inner square read as another) and
/// repeated detections of one marker.
fn suppress_nested(found: &mut Vec<(Detection, usize)>) {
    found.sort_by_key(|f| std::cmp::Reverse(f.1));
    let mut kept: Vec<(Detection, usize)> = Vec::new();
    for (d, per) in found.drain(..) {
        let centre = d.corners.iter().copied().sum::<DVec2>() / 4.0;
        if kept.iter().any(|(k, _)| contains(&k.corners, centre)) {
            continue;
        }
        kept.push((d, per));
    }
    *found = kept;
}

/// The corners of a large marker as the intersections of its four edge lines (the idea of
/// OpenCV's `CORNER_REFINE_CONTOUR`, with sub-pixel edge points): along the middle 60 % of each
/// side the image is sampled across the edge, the edge point is where it crosses half way from
/// the dark border to the light quiet zone, and a line is fitted to those points by
/// total least squares, once more without the points more than 3 median residuals off. `None`
/// (keep the gradient refinement) when too few edge points are found or a corner would move by
/// more than a tenth of the side.
fn edge_lines_corners(img: &GrayImage, corners: &[DVec2; 4]) -> Option<[DVec2; 4]> {
    // Twice: the contour's corners sit inside rounded or blurred ones, so its sides run a few
    // pixels inside the edges; the second pass samples across the first pass's lines, centred.
    let first = edge_lines_pass(img, corners, corners)?;
    edge_lines_pass(img, &first, corners)
}

/// One pass of [`edge_lines_corners`] along the sides of `corners`; `None` where a corner would
/// be more than a tenth of a side from `start`'s.
fn edge_lines_pass(
    img: &GrayImage,
    corners: &[DVec2; 4],
    start: &[DVec2; 4],
) -> Option<[DVec2; 4]> {
    let mut lines = [(DVec2::ZERO, DVec2::ZERO); 4];
    let centre = corners.iter().copied().sum::<DVec2>() / 4.0;
    for (k, line) in lines.iter_mut().enumerate() {
        // n outward: dark (the border) to light (the quiet zone).
        let (a, b, len, n) = side(corners, k, centre);
        // Less than a cell (a seventh of the side), so the profile stays on this edge.
        let reach = (len * 0.05).max(3.0);
        let step = 0.5;
        let count = (2.0 * reach / step) as usize;
        let samples = ((len * 0.6) as usize).clamp(8, 64);
        let mut points = Vec::with_capacity(samples);
        let mut profile = vec![0.0; count + 1];
        for s in 0..samples {
            let t = 0.2 + 0.6 * (s as f64 + 0.5) / samples as f64;
            let p = a + (b - a) * t;
            for (i, v) in profile.iter_mut().enumerate() {
                *v = sample(img, p + n * (i as f64 * step - reach));
            }
            let diff = |i: usize| profile[i + 1] - profile[i];
            let Some(best) = (0..count).max_by(|&i, &j| diff(i).total_cmp(&diff(j))) else {
                continue;
            };
            if diff(best) <= 0.0 {
                continue;
            }
            // Where the profile crosses half way from dark to light, nearest the steepest step:
            // where a blur symmetric about the edge puts the edge, and where the slope is
            // steepest, so the grey levels' rounding moves it least.
            let (lo, hi) = profile
                .iter()
                .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
            if hi - lo < 20.0 {
                continue;
            }
            let mid = 0.5 * (lo + hi);
            let crosses = |i: usize| profile[i] <= mid && profile[i + 1] > mid;
            let Some(i) = (0..count)
                .filter(|&i| crosses(i))
                .min_by_key(|&i| i.abs_diff(best))
            else {
                continue;
            };
            let frac = (mid - profile[i]) / (profile[i + 1] - profile[i]);
            let at = (i as f64 + frac) * step - reach;
            points.push(p + n * at);
        }
        *line = fit_line(&points)?;
    }
    let mut out = *start;
    for k in 0..4 {
        let (p1, d1) = lines[(k + 3) % 4];
        let (p2, d2) = lines[k];
        let den = d1.perp_dot(d2);
        if den.abs() < 1e-6 {
            return None;
        }
        let t = (p2 - p1).perp_dot(d2) / den;
        let c = p1 + d1 * t;
        let side = (start[(k + 1) % 4] - start[k]).length();
        if !c.is_finite() || (c - start[k]).length() > 0.1 * side {
            return None;
        }
        out[k] = c;
    }
    Some(out)
}

/// A line through `points` by total least squares (a point on it and its direction), refitted
/// without the points more than 3 median residuals (at least half a pixel) away.
fn fit_line(points: &[DVec2]) -> Option<(DVec2, DVec2)> {
    let fit = |pts: &[DVec2]| -> Option<(DVec2, DVec2)> {
        if pts.len() < 6 {
            return None;
        }
        let m = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in pts {
            let d = *p - m;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        let angle = 0.5 * (2.0 * sxy).det_atan2(sxx - syy);
        Some((m, DVec2::new(angle.det_cos(), angle.det_sin())))
    };
    let (m, d) = fit(points)?;
    let residual = |p: &DVec2| (*p - m).perp_dot(d).abs();
    let mut r: Vec<f64> = points.iter().map(residual).collect();
    r.sort_by(f64::total_cmp);
    let limit = (3.0 * r[r.len() / 2]).max(0.5);
    let kept: Vec<DVec2> = points
        .iter()
        .copied()
        .filter(|p| residual(p) <= limit)
        .collect();
    fit(&kept)
}

/// Gradient-based sub-pixel corner refinement (the method of OpenCV's `cornerSubPix`): the corner
/// is the point to which every nearby image gradient is orthogonal.
fn refine_corner(img: &GrayImage, start: DVec2, win: i32, p: &DetectorParams) -> DVec2 {
    let mut q = start;
    let inv_w2 = 1.0 / f64::from(win * win);
    // The window's Gaussian weights, the same for every iteration (as OpenCV's mask).
    let weights: Vec<(DVec2, f64)> = (-win..=win)
        .flat_map(|j| (-win..=win).map(move |i| DVec2::new(f64::from(i), f64::from(j))))
        .map(|o| (o, (-(o.length_squared()) * inv_w2).det_exp()))
        .collect();
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let (raw, stride) = (img.as_raw().as_slice(), img.width() as usize);
    // Every gradient sample lies within `win + 1` of `q` (and the sums' rounding far less than
    // the spare pixel): where that square is inside the image, the grid can hold them.
    let reach = f64::from(win) + 2.0;
    let mut grid = SampleGrid::new(win + 1);
    for _ in 0..p.corner_refinement_max_iterations {
        let (mut a, mut b, mut c, mut bb1, mut bb2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let inside = q.x - reach >= 0.0
            && q.x + reach < w - 1.0
            && q.y - reach >= 0.0
            && q.y + reach < h - 1.0;
        let shared = inside && grid.fill(raw, stride, q);
        for &(o, m) in &weights {
            let (gx, gy) = if shared {
                grid.gradient(o.x as i32, o.y as i32)
            } else {
                gradient(q + o, |p| sample(img, p))
            };
            let (gxx, gxy, gyy) = (gx * gx * m, gx * gy * m, gy * gy * m);
            a += gxx;
            b += gxy;
            c += gyy;
            bb1 += gxx * o.x + gxy * o.y;
            bb2 += gxy * o.x + gyy * o.y;
        }
        let det = a * c - b * b;
        if det.abs() < 1e-9 {
            break;
        }
        let step = DVec2::new(c * bb1 - b * bb2, a * bb2 - b * bb1) / det;
        q += step;
        if step.length() < p.corner_refinement_min_accuracy {
            break;
        }
    }
    if (q - start).length() > f64::from(win) {
        start
    } else {
        q
    }
}

/// The bilinear samples of an image at `q + (i, j)` for every integer offset within `reach`
/// of `q`, each [`sample_inside`]'s bits: the gradients of [`refine_corner`]'s window read
/// four samples each at those points (`(q + o) ± X`, `± Y`), which this computes once per
/// point, and every point's horizontal step once per row.
///
/// The same bits only where `q + o ± 1` is exactly `q + (o ± 1)` for every offset: true when
/// `q.x + k` and `q.y + k` are exact for every |k| ≤ `reach`, which [`Self::fill`] checks (it
/// fails within `reach` below a power of two, where adding rounds off `q`'s last bit). There
/// each point's fraction is `q`'s own, so the horizontal interpolation of a row is shared by
/// the two rows of points that read it.
struct SampleGrid {
    reach: i32,
    side: usize,
    /// Row `r`, column `c`: the sample at `q + (c − reach, r − reach)`.
    values: Vec<f64>,
    /// Horizontal interpolations, one row more than `values`.
    rows: Vec<f64>,
}

impl SampleGrid {
    fn new(reach: i32) -> Self {
        let side = (2 * reach + 1) as usize;
        Self {
            reach,
            side,
            values: vec![0.0; side * side],
            rows: vec![0.0; (side + 1) * side],
        }
    }

    /// Samples around `q` (the caller has checked that `q ± (reach + 1)` lies inside the
    /// image, minus its last pixel); `false`, nothing filled, where the offsets are not exact.
    fn fill(&mut self, raw: &[u8], stride: usize, q: DVec2) -> bool {
        let k = f64::from(self.reach);
        // Positive and finite here (inside the image): the same exponent at q and q + reach
        // means no addition of |k| <= reach rounds (below q the spacing only gets finer).
        let same_binade = |v: f64| (v + k).to_bits() >> 52 == v.to_bits() >> 52;
        if !(same_binade(q.x) && same_binade(q.y)) {
            return false;
        }
        let (x0, y0) = (q.x as usize, q.y as usize);
        // Exact: q and its integer part are within a factor of two (q >= 1 inside the window).
        let (fx, fy) = (q.x - x0 as f64, q.y - y0 as f64);
        let r = self.reach as usize;
        let (left, top) = (x0 - r, y0 - r);
        let side = self.side;
        for (row, out) in self.rows.chunks_exact_mut(side).enumerate() {
            let line = &raw[(top + row) * stride + left..][..side + 1];
            for (c, v) in out.iter_mut().enumerate() {
                *v = f64::from(line[c]) * (1.0 - fx) + f64::from(line[c + 1]) * fx;
            }
        }
        for (row, out) in self.values.chunks_exact_mut(side).enumerate() {
            let (upper, lower) = (
                &self.rows[row * side..][..side],
                &self.rows[(row + 1) * side..][..side],
            );
            for c in 0..side {
                out[c] = upper[c] * (1.0 - fy) + lower[c] * fy;
            }
        }
        true
    }

    /// [`gradient`] at `q + (i, j)`, |i|, |j| < reach.
    #[inline(always)]
    fn gradient(&self, i: i32, j: i32) -> (f64, f64) {
        let at = |di: i32, dj: i32| {
            self.values[(j + dj + self.reach) as usize * self.side + (i + di + self.reach) as usize]
        };
        ((at(1, 0) - at(-1, 0)) * 0.5, (at(0, 1) - at(0, -1)) * 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::det;

    /// The threshold by its definition, one pixel at a time.
    fn reference(img: &GrayImage, win: i64, c: i64) -> GrayImage {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let r = win / 2;
        GrayImage::from_fn(w as u32, h as u32, |x, y| {
            let mut sum = 0i64;
            for dy in -r..=r {
                for dx in -r..=r {
                    let xx = (i64::from(x) + dx).clamp(0, w - 1) as u32;
                    let yy = (i64::from(y) + dy).clamp(0, h - 1) as u32;
                    sum += i64::from(img.get_pixel(xx, yy).0[0]);
                }
            }
            let mean = (sum as f64 / (win * win) as f64).round_ties_even() as i64;
            let v = i64::from(img.get_pixel(x, y).0[0]);
            image::Luma([if v - mean <= -c { 255 } else { 0 }])
        })
    }

    #[test]
    fn adaptive_threshold_matches_its_definition() {
        let img = GrayImage::from_fn(37, 23, |x, y| {
            image::Luma([((x * 37 + y * 101 + x * y * 7) % 256) as u8])
        });
        for win in [3u32, 13, 23] {
            assert_eq!(
                adaptive_threshold(&img, win, 7.0),
                reference(&img, i64::from(win), 7),
                "window {win}"
            );
        }
    }

    /// The unclamped sample gives the clamped one's bits wherever it may be used, up to the
    /// image's last pixel but one, at integer and fractional positions.
    #[test]
    fn samples_inside_the_image_are_the_clamped_samples() {
        let img = GrayImage::from_fn(37, 23, |x, y| {
            image::Luma([((x * 71 + y * 43 + (x ^ y) * 13) % 256) as u8])
        });
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (raw, stride) = (img.as_raw().as_slice(), 37);
        let mut points: Vec<DVec2> = (0..2000)
            .map(|_| DVec2::new(next() * 35.999, next() * 21.999))
            .collect();
        points.extend([DVec2::ZERO, DVec2::new(35.0, 21.0), DVec2::new(35.5, 0.25)]);
        for p in points {
            assert_eq!(
                sample_inside(raw, stride, p).to_bits(),
                sample_clamped(&img, p).to_bits(),
                "{p}"
            );
        }
    }

    /// The AVX2 build of a threshold row gives the plain (SSE2, wasm32) build's bits, on rows
    /// of every width around the vector lengths, at each of OpenCV's windows; and a summed-area
    /// table built in a reused buffer is the fresh one.
    #[test]
    fn every_build_of_the_threshold_row_gives_the_same_bytes() {
        let img = GrayImage::from_fn(97, 41, |x, y| {
            image::Luma([((x * 53 + y * 29 + (x ^ y) * 11) % 256) as u8])
        });
        let fresh = BoxSums::new(&img, 11);
        let reused = BoxSums::new_in(&img, 11, vec![7; fresh.sat.len() + 5]);
        assert_eq!(fresh.sat, reused.sat);
        for win in [3usize, 13, 23] {
            let off = fresh.pad - win / 2;
            let a = (win * win) as f32;
            for y in 0..img.height() as usize {
                for n in [1usize, 7, 8, 9, 31, 64, 97] {
                    let top = &fresh.sat[(y + off) * fresh.stride + off..][..n + win];
                    let bottom = &fresh.sat[(y + off + win) * fresh.stride + off..][..n + win];
                    let r = Row {
                        top_left: &top[..n],
                        top_right: &top[win..],
                        bottom_left: &bottom[..n],
                        bottom_right: &bottom[win..],
                        src: &img.as_raw()[y * 97..][..n],
                    };
                    let mut plain = vec![9u8; n];
                    row_f32(r, 7, a, &mut plain);
                    #[cfg(target_arch = "x86_64")]
                    if std::arch::is_x86_feature_detected!("avx2") {
                        let mut packed = vec![0u64; n.div_ceil(64)];
                        pack_01(&plain, &mut packed);
                        let mut wide = vec![!0u64; n.div_ceil(64) + 1];
                        // SAFETY: the CPU has AVX2 (checked just above).
                        unsafe { row_bits_avx2(r, 7, win as i32 * win as i32, &mut wide) };
                        assert_eq!(
                            wide[..packed.len()],
                            packed,
                            "window {win}, row {y}, width {n}"
                        );
                    }
                    assert!(plain.iter().all(|&b| b <= 1));
                }
            }
        }
    }

    /// The foreground test in f32 and in u64 against its definition (the rounded mean, half to
    /// even, at least k) for every window sum and pixel value of OpenCV's three windows and
    /// constant 7, and of a large window beyond f32's exact range (u64 only).
    #[test]
    fn the_foreground_test_is_the_rounded_mean_for_every_sum() {
        let definition = |sum: u32, k: i32, area: u32| {
            (f64::from(sum) / f64::from(area)).round_ties_even() as i64 >= i64::from(k)
        };
        for win in [3u32, 13, 23, 301] {
            let area = win * win;
            let f32_exact = 2 * (255 + 7) * u64::from(area) < 1 << 24;
            assert_eq!(f32_exact, win <= 23, "window {win}");
            // Every sum for OpenCV's windows; for the large one, the sums either side of each
            // rounding boundary (2s = (2k − 1)a).
            let sums: Vec<u32> = if f32_exact {
                (0..=255 * area).collect()
            } else {
                (0..=262u32)
                    .flat_map(|k| {
                        let b = ((2 * k).saturating_sub(1) * area) / 2;
                        b.saturating_sub(2)..=(b + 2).min(255 * area)
                    })
                    .collect()
            };
            for sum in sums {
                for v in 0..=255i32 {
                    let k = v + 7;
                    let want = definition(sum, k, area);
                    assert_eq!(
                        foreground_u64(sum, k, u64::from(area)),
                        want,
                        "{win} {sum} {v}"
                    );
                    if f32_exact {
                        assert_eq!(foreground_f32(sum, k, area as f32), want, "{win} {sum} {v}");
                    }
                }
            }
        }
    }

    #[test]
    fn blank_and_tiny_images_give_nothing() {
        let d = crate::aruco::dict_5x5_100();
        assert!(detect(&GrayImage::new(2, 2), d, &DetectorParams::default()).is_empty());
        assert!(
            detect(
                &GrayImage::from_pixel(64, 48, image::Luma([128])),
                d,
                &DetectorParams::default()
            )
            .is_empty()
        );
    }

    /// A marker drawn through the homography `h` (marker cells, 7 × 7, to pixels), its corners
    /// rounded with radius `round` cells, 4 × 4 supersampled, then blurred with `sigma` px.
    fn photo(w: u32, h: u32, id: u32, hm: glam::DMat3, round: f64, sigma: f32) -> GrayImage {
        imageproc::filter::gaussian_blur_f32(&paint(w, h, &[(id, hm)], round, None, None), sigma)
    }

    /// Markers `(id, homography from marker cells to pixels)` printed on white paper (230; ink
    /// 25), corners rounded with radius `round` cells, 4 × 4 supersampled; only the pixels
    /// within each marker's bounds are sampled. With a `lens`, the photo is taken through it:
    /// each sample's pixel goes through [`Lens::ideal`] before the homography. With a `sheet`
    /// `(margin, table)`, each marker lies on a sheet with `margin` cells of paper around it, on a
    /// table of grey `table`; without, white paper is everywhere.
    fn paint(
        w: u32,
        h: u32,
        markers: &[(u32, glam::DMat3)],
        round: f64,
        lens: Option<&Lens>,
        sheet: Option<(f64, f64)>,
    ) -> GrayImage {
        let d = crate::aruco::dict_5x5_100();
        let (margin, table) = sheet.unwrap_or((0.0, 230.0));
        let mut img = GrayImage::from_pixel(w, h, image::Luma([table as u8]));
        for &(id, hm) in markers {
            let code = d.code(id).unwrap();
            let inv = hm.inverse();
            let (lo_c, hi_c) = (-margin, 7.0 + margin);
            let corners = [(lo_c, lo_c), (hi_c, lo_c), (hi_c, hi_c), (lo_c, hi_c)].map(|(u, v)| {
                let p = hm * glam::DVec3::new(u, v, 1.0);
                let p = DVec2::new(p.x / p.z, p.y / p.z);
                lens.map_or(p, |l| l.image(p))
            });
            let lo = corners.iter().fold(DVec2::MAX, |a, c| a.min(*c)).floor() - 2.0;
            let hi = corners.iter().fold(DVec2::MIN, |a, c| a.max(*c)).ceil() + 2.0;
            let (x0, y0) = (lo.x.max(0.0) as u32, lo.y.max(0.0) as u32);
            let (x1, y1) = ((hi.x as u32).min(w - 1), (hi.y as u32).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let mut sum = 0.0f64;
                    for sy in 0..4 {
                        for sx in 0..4 {
                            let px = f64::from(x) + (f64::from(sx) + 0.5) / 4.0 - 0.5;
                            let py = f64::from(y) + (f64::from(sy) + 0.5) / 4.0 - 0.5;
                            let q = DVec2::new(px, py);
                            let q = lens.map_or(q, |l| l.ideal(q));
                            let m = inv * glam::DVec3::new(q.x, q.y, 1.0);
                            let (u, v) = (m.x / m.z, m.y / m.z);
                            let inside = (0.0..7.0).contains(&u) && (0.0..7.0).contains(&v) && {
                                // Rounded corners: outside the quarter circle in each corner square.
                                let cu = u.clamp(round, 7.0 - round);
                                let cv = v.clamp(round, 7.0 - round);
                                (u - cu).det_hypot(v - cv) <= round
                            };
                            let on_sheet = sheet.is_none()
                                || ((-margin..7.0 + margin).contains(&u)
                                    && (-margin..7.0 + margin).contains(&v));
                            let white = !inside || {
                                let (col, row) = (u.floor() as usize, v.floor() as usize);
                                (1..6).contains(&col)
                                    && (1..6).contains(&row)
                                    && d.bit(code, row - 1, col - 1)
                            };
                            sum += match (white, on_sheet) {
                                (false, _) => 25.0,
                                (true, true) => 230.0,
                                (true, false) => table,
                            };
                        }
                    }
                    img.put_pixel(x, y, image::Luma([(sum / 16.0).round() as u8]));
                }
            }
        }
        img
    }

    /// Barrel distortion about `centre`: a pixel `p` of the photo sees the ideal (pinhole)
    /// point `centre + (p - centre)(1 + k r²)`, r in units of the focal length `f`.
    struct Lens {
        centre: DVec2,
        f: f64,
        k: f64,
    }

    impl Lens {
        fn ideal(&self, p: DVec2) -> DVec2 {
            let d = (p - self.centre) / self.f;
            self.centre + (p - self.centre) * (1.0 + self.k * d.length_squared())
        }

        /// Where the ideal point `q` lies in the photo (`ideal`'s inverse, by fixed point).
        fn image(&self, q: DVec2) -> DVec2 {
            let mut p = q;
            for _ in 0..100 {
                let d = (p - self.centre) / self.f;
                p = self.centre + (q - self.centre) / (1.0 + self.k * d.length_squared());
            }
            p
        }
    }

    /// Motion blur: the mean of the image shifted to `2·half + 1` points along `dir` (a unit
    /// vector), each shift rounded to whole pixels, borders clamped.
    fn motion_blur(img: &GrayImage, dir: DVec2, half: i32) -> GrayImage {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let shifts: Vec<(i64, i64)> = (-half..=half)
            .map(|k| {
                let s = dir * f64::from(k);
                (s.x.round() as i64, s.y.round() as i64)
            })
            .collect();
        let n = shifts.len() as u32;
        GrayImage::from_fn(w as u32, h as u32, |x, y| {
            let sum: u32 = shifts
                .iter()
                .map(|&(dx, dy)| {
                    let xx = (i64::from(x) + dx).clamp(0, w - 1) as u32;
                    let yy = (i64::from(y) + dy).clamp(0, h - 1) as u32;
                    u32::from(img.get_pixel(xx, yy).0[0])
                })
                .sum();
            image::Luma([((sum + n / 2) / n) as u8])
        })
    }

    /// The homography taking the unit square's corners (0,0), (7,0), (7,7), (0,7) to `q`.
    fn to_quad(q: [DVec2; 4]) -> glam::DMat3 {
        // Solve the 8 unknowns of H (h33 = 1) from the four correspondences.
        let src = [(0.0, 0.0), (7.0, 0.0), (7.0, 7.0), (0.0, 7.0)];
        let mut a = [[0.0f64; 9]; 8];
        for (i, ((u, v), p)) in src.iter().zip(q).enumerate() {
            a[2 * i] = [*u, *v, 1.0, 0.0, 0.0, 0.0, -u * p.x, -v * p.x, p.x];
            a[2 * i + 1] = [0.0, 0.0, 0.0, *u, *v, 1.0, -u * p.y, -v * p.y, p.y];
        }
        for c in 0..8 {
            let piv = (c..8)
                .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
                .unwrap();
            a.swap(c, piv);
            for r in 0..8 {
                if r != c {
                    let f = a[r][c] / a[c][c];
                    let pivot = a[c];
                    for (x, p) in a[r].iter_mut().zip(pivot).skip(c) {
                        *x -= f * p;
                    }
                }
            }
        }
        let h: Vec<f64> = (0..8).map(|i| a[i][8] / a[i][i]).collect();
        glam::DMat3::from_cols_array(&[h[0], h[3], h[6], h[1], h[4], h[7], h[2], h[5], 1.0])
    }

    /// Issue #13: on a large, blurred marker with rounded corners the corner is where the edge
    /// lines meet, not on the rounded contour (cornerSubPix's fixed window cannot reach it: 8.8
    /// px off on the first case before; within 0.09 px now).
    #[test]
    fn large_blurred_markers_with_rounded_corners_get_the_edge_lines_intersection() {
        let d = crate::aruco::dict_5x5_100();
        let quads = [
            // Square, turned 12°, 600 px a side.
            {
                let c = DVec2::new(450.0, 420.0);
                let (s, a) = (300.0 * std::f64::consts::SQRT_2, 12f64.to_radians());
                [0.0f64, 1.0, 2.0, 3.0].map(|k| {
                    let t = a - 3.0 * std::f64::consts::FRAC_PI_4 + k * std::f64::consts::FRAC_PI_2;
                    c + s * DVec2::new(t.det_cos(), t.det_sin())
                })
            },
            // Seen in perspective, 520 to 700 px a side.
            [
                DVec2::new(130.3, 140.7),
                DVec2::new(790.2, 95.4),
                DVec2::new(760.8, 700.1),
                DVec2::new(170.6, 640.9),
            ],
        ];
        for (n, q) in quads.into_iter().enumerate() {
            for (round, sigma) in [(0.25, 6.0), (0.4, 9.0)] {
                let img = photo(900, 820, 7, to_quad(q), round, sigma);
                let found = detect(&img, d, &DetectorParams::default());
                assert_eq!(found.len(), 1, "quad {n}, round {round}, blur {sigma}");
                assert_eq!(found[0].id, 7);
                for (c, want) in found[0].corners.iter().zip(q) {
                    let err = (*c - want).length();
                    assert!(
                        err < 0.25,
                        "quad {n}, round {round}, blur {sigma}: corner {c} is {err:.2} px from {want}"
                    );
                }
            }
        }
    }

    /// The six markers of the 12 MP photographs: each one's id and its four corners in the
    /// image (turned, the far side narrowed as on a tilted sheet).
    fn twelve_megapixel_layout() -> Vec<(u32, [DVec2; 4])> {
        // (id, centre, side px, turn °, perspective squeeze of the far side)
        let layout = [
            (3, (700.0, 650.0), 230.0, 8.0, 0.92),
            (11, (2000.0, 600.0), 300.0, -21.0, 1.0),
            (25, (3300.0, 700.0), 400.0, 37.0, 0.85),
            (40, (800.0, 2200.0), 360.0, -44.0, 0.95),
            (57, (2000.0, 2300.0), 260.0, 63.0, 0.8),
            (88, (3250.0, 2250.0), 330.0, 15.0, 0.9),
        ];
        layout
            .iter()
            .map(|&(id, (cx, cy), side, turn, squeeze)| {
                let (s, c) = f64::to_radians(turn).det_sin_cos();
                let half = side / 2.0;
                // The far (top) side narrowed by `squeeze`, as a marker on a tilted sheet.
                let local = [
                    (-half * squeeze, -half),
                    (half * squeeze, -half),
                    (half, half),
                    (-half, half),
                ];
                (
                    id,
                    local.map(|(x, y)| DVec2::new(cx + c * x - s * y, cy + s * x + c * y)),
                )
            })
            .collect()
    }

    /// Issue #26: a 12 MP photograph of six markers 230–400 px across, seen in perspective,
    /// print corners rounded, under Gaussian blur of σ 2–5 px and under motion blur, on white
    /// paper, through a wide lens, and on sheets with a margin of paper on a darker table: every
    /// marker found, every corner within 1 px of the truth (where its edges meet). Where the
    /// sheet's margin (0.3 cells, 10 px) is narrower than the blur's reach (σ 5, or the motion
    /// blur), the corner is still the marker's (not the sheet's, 20–30 px out) but up to 3 px off:
    /// the profile across the edge never reaches the paper's white, so its half-way level lies
    /// low.
    #[test]
    fn twelve_megapixel_photos_with_blur_get_corners_within_a_pixel() {
        let d = crate::aruco::dict_5x5_100();
        let (w, h) = (4000u32, 3000u32);
        let markers = twelve_megapixel_layout();
        let homographies: Vec<(u32, glam::DMat3)> =
            markers.iter().map(|(id, q)| (*id, to_quad(*q))).collect();
        // A phone's wide lens (f 3,200 px): the markers' edges bow by up to ~2 px.
        let lens = Lens {
            centre: DVec2::new(2000.0, 1500.0),
            f: 3200.0,
            k: 0.08,
        };
        // (what, print corner radius in cells, lens, sheet margin in cells and table grey, px)
        let cases = [
            ("on paper", 0.12, None, None, 1.0),
            ("on paper, rounder", 0.3, None, None, 1.0),
            ("through the lens", 0.2, Some(&lens), None, 1.0),
            (
                "sheet of 1 cell on grey",
                0.2,
                None,
                Some((1.0, 110.0)),
                1.0,
            ),
            (
                "sheet of 0.5 cell on dark",
                0.2,
                None,
                Some((0.5, 70.0)),
                1.0,
            ),
            (
                "sheet of 0.3 cell on dark",
                0.2,
                None,
                Some((0.3, 70.0)),
                3.0,
            ),
        ];
        // Where the tolerance is 3 px, the light blur (σ 2 alone) still has to reach 1 px.
        let tolerance_of = |tolerance: f64, blur: &str| {
            if blur == "gaussian σ 2" {
                1.0
            } else {
                tolerance
            }
        };
        for (case, round, lens, sheet, tolerance) in cases {
            let markers: Vec<(u32, [DVec2; 4])> = markers
                .iter()
                .map(|(id, q)| (*id, q.map(|c| lens.map_or(c, |l| l.image(c)))))
                .collect();
            let sharp = paint(w, h, &homographies, round, lens, sheet);
            let shots = [
                (
                    "gaussian σ 2",
                    imageproc::filter::gaussian_blur_f32(&sharp, 2.0),
                ),
                (
                    "gaussian σ 5",
                    imageproc::filter::gaussian_blur_f32(&sharp, 5.0),
                ),
                (
                    "motion 15 px at 30° + σ 2",
                    imageproc::filter::gaussian_blur_f32(
                        &motion_blur(&sharp, det::from_angle(30f64.to_radians()), 7),
                        2.0,
                    ),
                ),
            ];
            for (blur, img) in &shots {
                let found = detect(img, d, &DetectorParams::default());
                let ids: Vec<u32> = found.iter().map(|f| f.id).collect();
                assert_eq!(ids, vec![3, 11, 25, 40, 57, 88], "{case}, {blur}");
                let mut worst = 0.0f64;
                for (f, (_, truth)) in found.iter().zip(&markers) {
                    for (c, want) in f.corners.iter().zip(truth) {
                        let err = (*c - *want).length();
                        worst = worst.max(err);
                        assert!(
                            err < tolerance_of(tolerance, blur),
                            "{case}, {blur}: marker {}'s corner {c} is {err:.2} px from {want}",
                            f.id
                        );
                    }
                }
                eprintln!("{case}, {blur}: worst corner {worst:.2} px");
            }
        }
    }
}
