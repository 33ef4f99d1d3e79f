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

/// Outer borders with at least `min_len` and at most `max_len` points. `img` is row-major,
/// nonzero = foreground.
pub fn outer_borders(
    img: &[u8],
    w: usize,
    h: usize,
    min_len: usize,
    max_len: usize,
) -> Vec<Border> {
    let mut runs: Vec<Run> = Vec::new();
    let mut row_start = vec![0usize; h + 1];
    for y in 0..h {
        row_start[y] = runs.len();
        let row = &img[y * w..(y + 1) * w];
        let mut x = 0;
        while x < w {
            // Skip background eight pixels at a time.
            if x + 8 <= w && u64::from_ne_bytes(row[x..x + 8].try_into().unwrap_or([1; 8])) == 0 {
                x += 8;
                continue;
            }
            if row[x] != 0 {
                let x0 = x;
                while x < w && row[x] != 0 {
                    x += 1;
                }
                runs.push(Run {
                    y: y as i32,
                    x0: x0 as i32,
                    x1: x as i32 - 1,
                });
            } else {
                x += 1;
            }
        }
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
        if let Some(border) = trace(img, w, h, start, max_len)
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
fn trace(img: &[u8], w: usize, h: usize, start: (i32, i32), max_len: usize) -> Option<Border> {
    let fg = |p: (i32, i32)| {
        p.0 >= 0
            && p.1 >= 0
            && (p.0 as usize) < w
            && (p.1 as usize) < h
            && img[p.1 as usize * w + p.0 as usize] != 0
    };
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
        // 3.3: counter-clockwise around i3, starting after i2, for the first foreground pixel.
        let mut next = None;
        for k in 1..=8 {
            let d = (i2_dir_from_i3 + k) % 8;
            if fg(step(i3, d)) {
                next = Some(d);
                break;
            }
        }
        let d4 = next?;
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
        for case in 0..40 {
            let (w, h) = (40 + (rnd() % 40) as u32, 30 + (rnd() % 40) as u32);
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
            let mut ours = outer_borders(img.as_raw(), w as usize, h as usize, 1, usize::MAX);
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
