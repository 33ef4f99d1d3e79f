//! Outer borders of the foreground components of a binary image, as OpenCV's `findContours`
//! (Suzuki–Abe border following, 8-connected foreground, no chain approximation) gives them, but
//! only for components that can be a marker.
//!
//! Written here rather than using imageproc's `find_contours` for speed: that one traces every
//! border of the image (holes too) and allocates each, and a noisy frame has thousands of specks.
//! Here components are labelled first from runs of foreground pixels (union–find), and only those
//! whose bounding box allows a border of at least `min_len` pixels are traced. A test checks the
//! result against imageproc's outer borders.

/// A traced outer border: its pixels in tracing order.
pub type Border = Vec<(i32, i32)>;

/// A binary image, one bit per pixel (bit x % 64 of word x / 64 of its row), so that runs of
/// foreground are found in time proportional to their number, not to the pixels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BitImage {
    pub w: usize,
    pub h: usize,
    words: usize,
    bits: Vec<u64>,
}

impl BitImage {
    pub fn new(w: usize, h: usize) -> Self {
        let words = w.div_ceil(64);
        Self {
            w,
            h,
            words,
            bits: vec![0; words * h],
        }
    }

    /// From bytes, nonzero = foreground.
    pub fn from_bytes(img: &[u8], w: usize, h: usize) -> Self {
        let mut b = Self::new(w, h);
        for y in 0..h {
            b.set_row(y, &img[y * w..(y + 1) * w]);
        }
        b
    }

    /// Sets row `y` from bytes (nonzero = foreground).
    pub fn set_row(&mut self, y: usize, row: &[u8]) {
        let out = &mut self.bits[y * self.words..(y + 1) * self.words];
        for (k, chunk) in row.chunks(64).enumerate() {
            let mut word = 0u64;
            for (j, &v) in chunk.iter().enumerate() {
                word |= u64::from(v != 0) << j;
            }
            out[k] = word;
        }
    }

    /// Sets row `y` from bytes that are exactly 0 or 1 ([`pack_01`]).
    pub fn set_row_01(&mut self, y: usize, row: &[u8]) {
        pack_01(row, &mut self.bits[y * self.words..(y + 1) * self.words]);
    }

    /// Row `y`'s words, to be written directly (bits past the width must stay 0).
    pub fn row_words_mut(&mut self, y: usize) -> &mut [u64] {
        &mut self.bits[y * self.words..(y + 1) * self.words]
    }

    #[inline]
    pub fn get(&self, x: i32, y: i32) -> bool {
        if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
            return false;
        }
        let (x, y) = (x as usize, y as usize);
        (self.bits[y * self.words + x / 64] >> (x % 64)) & 1 == 1
    }

    /// The 8 neighbours of (x, y) as bits, bit d for [`DIRS`]`[d]`; outside the image is
    /// background.
    #[inline(always)]
    fn neighbours(&self, x: i32, y: i32) -> u8 {
        if x >= 1 && y >= 1 && (x as usize) + 1 < self.w && (y as usize) + 1 < self.h {
            // Inside: bits x - 1 ..= x + 1 of three rows, each from its word and, where they
            // straddle two, the next.
            let (i, y) = (x as usize - 1, y as usize);
            let (word, bit) = (i / 64, (i % 64) as u32);
            let three = |row: usize| -> u32 {
                let words = &self.bits[row * self.words..][..self.words];
                let mut v = words[word] >> bit;
                if bit > 61 {
                    v |= words[word + 1] << (64 - bit);
                }
                (v & 7) as u32
            };
            return Self::gather(three(y - 1), three(y), three(y + 1));
        }
        // At the image's edges, each pixel by itself (outside is background).
        let three = |yy: i32| -> u32 {
            u32::from(self.get(x - 1, yy))
                | u32::from(self.get(x, yy)) << 1
                | u32::from(self.get(x + 1, yy)) << 2
        };
        Self::gather(three(y - 1), three(y), three(y + 1))
    }

    /// The neighbour bits from three rows' bits x - 1, x, x + 1 (as bits 0, 1, 2): one look-up.
    #[inline(always)]
    fn gather(up: u32, mid: u32, down: u32) -> u8 {
        GATHER[(up | mid << 3 | down << 6) as usize & 511]
    }

    /// Appends row `y`'s runs of foreground to `runs`.
    fn runs(&self, y: usize, runs: &mut Vec<Run>) {
        let row = &self.bits[y * self.words..(y + 1) * self.words];
        let mut open: Option<usize> = None; // start of a run still going at a word boundary
        for (k, &word) in row.iter().enumerate() {
            let base = k * 64;
            let mut pos = 0u32;
            while pos < 64 {
                let rest = word >> pos;
                if let Some(start) = open {
                    // Inside a run: it ends at the next zero bit.
                    let ones = rest.trailing_ones().min(64 - pos);
                    if pos + ones >= 64 {
                        break;
                    }
                    runs.push(Run {
                        y: y as i32,
                        x0: start as i32,
                        x1: (base + (pos + ones) as usize) as i32 - 1,
                    });
                    open = None;
                    pos += ones;
                } else {
                    if rest == 0 {
                        break;
                    }
                    pos += rest.trailing_zeros();
                    open = Some(base + pos as usize);
                }
            }
        }
        if let Some(start) = open {
            runs.push(Run {
                y: y as i32,
                x0: start as i32,
                x1: self.w as i32 - 1,
            });
        }
    }
}

/// Bytes that are exactly 0 or 1 as the bits of `out`'s words (bit x % 64 of word x / 64),
/// eight at a time: the multiplication gathers the low bit of each byte of a little-endian
/// word into its top byte, in order.
pub fn pack_01(row: &[u8], out: &mut [u64]) {
    for (k, chunk) in row.chunks(64).enumerate() {
        #[cfg(target_arch = "x86_64")]
        if let Ok(bytes) = <&[u8; 64]>::try_from(chunk) {
            out[k] = pack_64_sse2(bytes);
            continue;
        }
        let mut word = 0u64;
        let mut eights = chunk.chunks_exact(8);
        for (j, e) in eights.by_ref().enumerate() {
            let v = u64::from_le_bytes([e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7]]);
            word |= (v.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * j);
        }
        let done = chunk.len() - eights.remainder().len();
        for (j, &v) in eights.remainder().iter().enumerate() {
            word |= u64::from(v) << (done + j);
        }
        out[k] = word;
    }
}

/// [`BitImage::neighbours`]'s bits from the 3 × 3 block's rows (bits 0-2 the row above, 3-5
/// the pixel's, 6-8 the one below; west to east), in [`DIRS`]' order.
const GATHER: [u8; 512] = {
    let mut t = [0u8; 512];
    let mut i = 0;
    while i < 512 {
        let (up, mid, down) = (i & 7, i >> 3 & 7, i >> 6 & 7);
        // E 0, NE 1, N 2, NW 3, W 4, SW 5, S 6, SE 7.
        let m = (mid >> 2 & 1)
            | (up >> 2 & 1) << 1
            | (up >> 1 & 1) << 2
            | (up & 1) << 3
            | (mid & 1) << 4
            | (down & 1) << 5
            | (down >> 1 & 1) << 6
            | (down >> 2 & 1) << 7;
        t[i] = m as u8;
        i += 1;
    }
    t
};

/// 64 bytes that are exactly 0 or 1 as the bits of a word, sixteen at a time: shifted left by
/// 7, each byte's low bit is its sign bit, which `movemask` gathers (SSE2: every x86-64 has it).
#[cfg(target_arch = "x86_64")]
#[inline]
fn pack_64_sse2(bytes: &[u8; 64]) -> u64 {
    use std::arch::x86_64::{__m128i, _mm_loadu_si128, _mm_movemask_epi8, _mm_slli_epi16};
    let mut word = 0u64;
    for (j, sixteen) in bytes.chunks_exact(16).enumerate() {
        // SAFETY: `sixteen` is 16 readable bytes (the load is unaligned), and SSE2 is part of
        // every x86-64 CPU.
        let bits = unsafe {
            let v = _mm_loadu_si128(sixteen.as_ptr().cast::<__m128i>());
            _mm_movemask_epi8(_mm_slli_epi16::<7>(v)) as u32 as u64
        };
        word |= bits << (16 * j);
    }
    word
}

#[derive(Clone, Copy)]
struct Run {
    y: i32,
    x0: i32,
    x1: i32,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

/// Outer borders with at least `min_len` and at most `max_len` points.
pub fn outer_borders(img: &BitImage, min_len: usize, max_len: usize) -> Vec<Border> {
    let h = img.h;
    let mut runs: Vec<Run> = Vec::new();
    let mut row_start = vec![0usize; h + 1];
    for (y, start) in row_start.iter_mut().take(h).enumerate() {
        *start = runs.len();
        img.runs(y, &mut runs);
    }
    row_start[h] = runs.len();
    let mut parent: Vec<u32> = (0..runs.len() as u32).collect();
    for y in 1..h {
        let (prev, cur) = (
            row_start[y - 1]..row_start[y],
            row_start[y]..row_start[y + 1],
        );
        let mut j = prev.start;
        for i in cur {
            let r = runs[i];
            // Previous-row runs touching this one, 8-connected: x ranges within one pixel.
            while j < prev.end && runs[j].x1 < r.x0 - 1 {
                j += 1;
            }
            let mut k = j;
            while k < prev.end && runs[k].x0 <= r.x1 + 1 {
                let (a, b) = (find(&mut parent, i as u32), find(&mut parent, k as u32));
                if a != b {
                    // The root is the earliest run: the component's raster-first pixel.
                    let (lo, hi) = (a.min(b), a.max(b));
                    parent[hi as usize] = lo;
                }
                k += 1;
            }
        }
    }
    // Bounding boxes per root.
    let mut bbox: Vec<(i32, i32, i32, i32)> =
        vec![(i32::MAX, i32::MAX, i32::MIN, i32::MIN); runs.len()];
    for (i, &r) in runs.iter().enumerate() {
        let root = find(&mut parent, i as u32) as usize;
        let b = &mut bbox[root];
        *b = (b.0.min(r.x0), b.1.min(r.y), b.2.max(r.x1), b.3.max(r.y));
    }
    let mut out = Vec::new();
    for (i, b) in bbox.iter().enumerate() {
        if parent[i] != i as u32 {
            continue;
        }
        let extent = (b.2 - b.0).max(b.3 - b.1) as usize;
        // An outer border visits its component's extremes and comes back: at least 2 · extent.
        if 2 * extent < min_len {
            continue;
        }
        let start = (runs[i].x0, runs[i].y);
        if let Some(border) = trace(img, start, max_len)
            && border.len() >= min_len
        {
            out.push(border);
        }
    }
    out
}

/// Neighbour offsets, counter-clockwise on screen (y down) starting east.
const DIRS: [(i32, i32); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Suzuki–Abe outer border following from the raster-first pixel `start` of a component (its
/// west neighbour is background). Gives up past `max_len` points.
fn trace(img: &BitImage, start: (i32, i32), max_len: usize) -> Option<Border> {
    let fg = |p: (i32, i32)| img.get(p.0, p.1);
    let step = |p: (i32, i32), d: usize| (p.0 + DIRS[d].0, p.1 + DIRS[d].1);
    // 3.1: from the west neighbour, clockwise around the start for the first foreground pixel.
    let west = 4usize;
    let mut found = None;
    for k in 0..8 {
        let d = (west + 8 - k) % 8; // clockwise = decreasing index
        if fg(step(start, d)) {
            found = Some(d);
            break;
        }
    }
    let Some(d1) = found else {
        return Some(vec![start]); // isolated pixel
    };
    let i1 = step(start, d1);
    let (mut i2_dir_from_i3, mut i3) = (d1, start); // direction from i3 to i2
    let mut border = vec![start];
    loop {
        // 3.3: counter-clockwise around i3, starting after i2, for the first foreground pixel:
        // the neighbours' bits turned so that the one after i2 is bit 0.
        let around = img
            .neighbours(i3.0, i3.1)
            .rotate_right(((i2_dir_from_i3 + 1) % 8) as u32);
        if around == 0 {
            return None;
        }
        let d4 = (i2_dir_from_i3 + 1 + around.trailing_zeros() as usize) % 8;
        let i4 = step(i3, d4);
        // 3.5: back at the start, about to repeat the first move.
        if i4 == start && i3 == i1 {
            break;
        }
        // i4 becomes the new i3; i2 is the old i3, seen from i4.
        i2_dir_from_i3 = (d4 + 4) % 8;
        i3 = i4;
        border.push(i3);
        if border.len() > max_len {
            return None;
        }
    }
    // The loop pushes the start again before stopping; OpenCV's contour lists it once.
    if border.len() > 1 && border.last() == Some(&start) {
        border.pop();
    }
    Some(border)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_zero_one_bytes_matches_the_plain_loop() {
        let mut seed = 99u64;
        for w in [1usize, 7, 8, 63, 64, 65, 130, 640] {
            let row: Vec<u8> = (0..w)
                .map(|_| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (seed >> 63) as u8
                })
                .collect();
            let (mut a, mut b) = (BitImage::new(w, 1), BitImage::new(w, 1));
            a.set_row(0, &row);
            b.set_row_01(0, &row);
            assert_eq!(a, b, "width {w}");
        }
    }
    /// Each neighbour bit is the pixel in that direction, at the image's edges and where the
    /// three pixels of a row straddle two words.
    #[test]
    fn neighbour_bits_are_the_neighbours() {
        let mut seed = 5u64;
        for w in [1usize, 2, 63, 64, 65, 129] {
            let h = 4;
            let bytes: Vec<u8> = (0..w * h)
                .map(|_| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    (seed >> 62) as u8 & 1
                })
                .collect();
            let img = BitImage::from_bytes(&bytes, w, h);
            for y in -1..=h as i32 {
                for x in -1..=w as i32 {
                    let m = img.neighbours(x, y);
                    for (d, (dx, dy)) in DIRS.iter().enumerate() {
                        assert_eq!(
                            m >> d & 1 == 1,
                            img.get(x + dx, y + dy),
                            "w {w} ({x}, {y}) d {d}"
                        );
                    }
                }
            }
        }
    }

    use image::GrayImage;
    use imageproc::contours::{BorderType, find_contours};

    #[test]
    fn same_outer_borders_as_imageproc_on_random_blobs() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for case in 0..60 {
            // Widths around and past 64 exercise runs that cross words.
            let (w, h) = (40 + (rnd() % 100) as u32, 30 + (rnd() % 40) as u32);
            // Random rectangles and specks.
            let mut img = GrayImage::new(w, h);
            for _ in 0..(3 + rnd() % 12) {
                let (x0, y0) = ((rnd() % u64::from(w)) as u32, (rnd() % u64::from(h)) as u32);
                let (rw, rh) = (1 + (rnd() % 15) as u32, 1 + (rnd() % 15) as u32);
                let v = if rnd() % 4 == 0 { 0 } else { 255 };
                for y in y0..(y0 + rh).min(h) {
                    for x in x0..(x0 + rw).min(w) {
                        img.put_pixel(x, y, image::Luma([v]));
                    }
                }
            }
            let mut theirs: Vec<Vec<(i32, i32)>> = find_contours::<i32>(&img)
                .into_iter()
                .filter(|c| c.border_type == BorderType::Outer)
                .map(|c| c.points.iter().map(|p| (p.x, p.y)).collect())
                .collect();
            let bits = BitImage::from_bytes(img.as_raw(), w as usize, h as usize);
            let mut ours = outer_borders(&bits, 1, usize::MAX);
            // Same borders: compare as sorted point lists (start and direction may differ).
            // imageproc skips components touching the image edge; the detector rejects those.
            let (wi, hi) = (w as i32, h as i32);
            let norm = |v: &mut Vec<Vec<(i32, i32)>>| {
                v.retain(|b| {
                    b.iter()
                        .all(|&(x, y)| x > 0 && y > 0 && x < wi - 1 && y < hi - 1)
                });
                for b in v.iter_mut() {
                    b.sort();
                }
                v.sort();
            };
            norm(&mut theirs);
            norm(&mut ours);
            assert_eq!(ours, theirs, "case {case}");
        }
    }
}
