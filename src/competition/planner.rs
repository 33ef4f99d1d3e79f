//! Paths for the autopilot: an occupancy grid of the level's floor (solids and parts standing in
//! slots, inflated by the robot's footprint radius), A* over it (8-connected, integer costs,
//! ties broken by cell index so a plan is the same on every machine), then shortened by line of
//! sight. The grid knows only the map and what the factory server says stands where, never the
//! parts' true poses.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::DVec2;

use crate::level::Level;

/// An axis-aligned rectangle on the floor: (min, max).
pub type Rect = (DVec2, DVec2);

/// Free and blocked cells of the floor for a robot of a given radius.
#[derive(Debug, Clone)]
pub struct Grid {
    origin: DVec2,
    cell: f64,
    cols: usize,
    rows: usize,
    blocked: Vec<bool>,
}

fn rect_distance(p: DVec2, r: &Rect) -> f64 {
    let q = p.clamp(r.0, r.1);
    (p - q).length()
}

impl Grid {
    /// The floor sheet of `level` (less `radius` at its edges, where the markers end), with the
    /// level's solids and `extra` rectangles grown by `radius`.
    pub fn new(level: &Level, radius: f64, cell: f64, extra: &[Rect]) -> Self {
        let half = DVec2::new(level.floor.size.0, level.floor.size.1) / 2.0;
        let cols = ((2.0 * half.x) / cell).ceil() as usize;
        let rows = ((2.0 * half.y) / cell).ceil() as usize;
        let mut obstacles: Vec<Rect> = level
            .solids
            .iter()
            .map(|s| (DVec2::new(s.min.0, s.min.1), DVec2::new(s.max.0, s.max.1)))
            .collect();
        obstacles.extend_from_slice(extra);
        let mut g = Self {
            origin: -half,
            cell,
            cols,
            rows,
            blocked: vec![false; cols * rows],
        };
        for r in 0..rows {
            for c in 0..cols {
                let p = g.centre(c, r);
                let off_sheet = p.x.abs() > half.x - radius || p.y.abs() > half.y - radius;
                g.blocked[r * cols + c] =
                    off_sheet || obstacles.iter().any(|o| rect_distance(p, o) < radius);
            }
        }
        g
    }

    fn centre(&self, c: usize, r: usize) -> DVec2 {
        self.origin + DVec2::new((c as f64 + 0.5) * self.cell, (r as f64 + 0.5) * self.cell)
    }

    fn cell_of(&self, p: DVec2) -> Option<(usize, usize)> {
        let q = (p - self.origin) / self.cell;
        (q.x >= 0.0 && q.y >= 0.0 && (q.x as usize) < self.cols && (q.y as usize) < self.rows)
            .then_some((q.x as usize, q.y as usize))
    }

    /// Whether a point is free.
    pub fn free(&self, p: DVec2) -> bool {
        self.cell_of(p)
            .is_some_and(|(c, r)| !self.blocked[r * self.cols + c])
    }

    /// Whether the straight segment a → b crosses only free cells.
    pub fn line_free(&self, a: DVec2, b: DVec2) -> bool {
        let n = ((b - a).length() / (self.cell * 0.5)).ceil().max(1.0) as usize;
        (0..=n).all(|k| self.free(a.lerp(b, k as f64 / n as f64)))
    }

    /// The nearest free cell's centre to `p` (itself when free).
    fn nearest_free(&self, p: DVec2) -> Option<usize> {
        let (c0, r0) = self.cell_of(p.clamp(
            self.origin,
            self.origin + DVec2::new(self.cols as f64, self.rows as f64) * self.cell - 1e-9,
        ))?;
        let mut best: Option<(f64, usize)> = None;
        for radius in 0..self.cols.max(self.rows) {
            for r in r0.saturating_sub(radius)..=(r0 + radius).min(self.rows - 1) {
                for c in c0.saturating_sub(radius)..=(c0 + radius).min(self.cols - 1) {
                    let i = r * self.cols + c;
                    if !self.blocked[i] {
                        let d = (self.centre(c, r) - p).length_squared();
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, i));
                        }
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|(_, i)| i)
    }

    /// A collision-free path from `from` to `to` (both included), shortened by line of sight;
    /// `None` when the goal cannot be reached. A start or goal inside an obstacle's margin is
    /// left through (or reached from) the nearest free cell.
    pub fn plan(&self, from: DVec2, to: DVec2) -> Option<Vec<DVec2>> {
        let start = self.nearest_free(from)?;
        let goal = self.nearest_free(to)?;
        let n = self.blocked.len();
        let mut g = vec![u32::MAX; n];
        let mut came = vec![usize::MAX; n];
        let (gc, gr) = (goal % self.cols, goal / self.cols);
        let h = |i: usize| {
            let (c, r) = (i % self.cols, i / self.cols);
            let (dx, dy) = (c.abs_diff(gc) as u32, r.abs_diff(gr) as u32);
            10 * dx.max(dy) + 4 * dx.min(dy)
        };
        let mut open = BinaryHeap::new();
        g[start] = 0;
        open.push(Reverse((h(start), start)));
        while let Some(Reverse((_, i))) = open.pop() {
            if i == goal {
                break;
            }
            let (c, r) = ((i % self.cols) as i64, (i / self.cols) as i64);
            for (dc, dr, cost) in [
                (1, 0, 10),
                (-1, 0, 10),
                (0, 1, 10),
                (0, -1, 10),
                (1, 1, 14),
                (1, -1, 14),
                (-1, 1, 14),
                (-1, -1, 14),
            ] {
                let (nc, nr) = (c + dc, r + dr);
                if nc < 0 || nr < 0 || nc >= self.cols as i64 || nr >= self.rows as i64 {
                    continue;
                }
                let j = nr as usize * self.cols + nc as usize;
                if self.blocked[j] {
                    continue;
                }
                let ng = g[i] + cost;
                if ng < g[j] {
                    g[j] = ng;
                    came[j] = i;
                    open.push(Reverse((ng + h(j), j)));
                }
            }
        }
        if g[goal] == u32::MAX {
            return None;
        }
        let mut cells = vec![goal];
        while let Some(&last) = cells.last() {
            if last == start {
                break;
            }
            cells.push(came[last]);
        }
        cells.reverse();
        let mut raw: Vec<DVec2> = vec![from];
        raw.extend(
            cells
                .iter()
                .map(|&i| self.centre(i % self.cols, i / self.cols)),
        );
        raw.push(to);
        // Line of sight: from each kept point jump to the farthest point visible from it.
        let mut path = vec![raw[0]];
        let mut k = 0;
        while k + 1 < raw.len() {
            let mut next = k + 1;
            for j in (k + 1..raw.len()).rev() {
                if self.line_free(raw[k], raw[j]) {
                    next = j;
                    break;
                }
            }
            path.push(raw[next]);
            k = next;
        }
        Some(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_around_a_machine_and_not_through_it() {
        let level = crate::level::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/levels/robotatfactory4.ron"
        )))
        .unwrap();
        let grid = Grid::new(&level.level, 0.09, 0.01, &[]);
        // Machine A's wall stands between these two points.
        let (a, b) = (DVec2::new(-0.6, -0.05), DVec2::new(-0.1, -0.05));
        assert!(!grid.line_free(a, b));
        let path = grid.plan(a, b).expect("a way around");
        assert!(path.len() >= 3);
        for w in path.windows(2) {
            assert!(grid.line_free(w[0], w[1]), "{w:?}");
        }
        let length: f64 = path.windows(2).map(|w| (w[1] - w[0]).length()).sum();
        assert!(length < 1.5, "{length}");
    }
}
