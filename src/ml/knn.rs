//! k-nearest-neighbour regression as scikit-learn's `KNeighborsRegressor` with its defaults:
//! k = 5, uniform weights, Euclidean distance, exact. At the paper's 343 features scikit-learn's
//! `algorithm='auto'` is brute force, with squared distances taken as ‖a‖² − 2 a·b + ‖b‖²; so is
//! this, over the non-zero features only: a row of approach 1 has the 7 features of each marker
//! it sees (≈ 5 of 49), so a query's dot products with every training row cost the lengths of
//! its non-zero features' columns, not rows × 343.
//!
//! Why not smartcore's `KNNRegressor` (the first version): it searches a cover tree, which on
//! this data is slower than brute force (5.3 ms per query at 5,697 training rows, a 5 cm A),
//! and it stores the matrix densely; on the paper's A (558 k training
//! rows × 343 features, 98 k queries) that is hours, and 1.5 GB per target.
//!
//! Several targets share one search (scikit-learn's multi-output `y`): the neighbours do not
//! depend on the target, so this is exactly the paper's three separate regressors, searched once.
//! Ties (equal distances) go to the lower training row, so predictions are deterministic.
//!
//! Approach 2's rows are dense and short (7 features), and a live localizer asks a few queries
//! a frame: there brute force spends its time on the whole training set per query (0.2 ms at
//! 32 k rows). Models of at most [`TREE_MAX_FEATURES`] features search a k-d tree instead
//! ([`KdTree`], built at first use, not stored in the model file), which only prunes: every
//! candidate it reaches is scored with the very floats of the brute-force search (the same dot
//! product in the same order), and a subtree is skipped only when its bounding box is farther
//! than the k-th best by a margin far above rounding, so the neighbours, their order and the
//! predictions are the same bits (tested against the brute-force search). A hand-written tree
//! rather than a crate (kiddo, kd-tree) because of that: their distances are not ours.

use super::MlError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Models of at most this many features search a k-d tree.
pub const TREE_MAX_FEATURES: usize = 16;
/// Training rows per leaf of the k-d tree.
const LEAF: usize = 16;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Knn {
    k: usize,
    n_features: usize,
    /// Column `f`'s non-zero entries are `col_ptr[f]..col_ptr[f + 1]` of `rows` and `vals`,
    /// in row order.
    col_ptr: Vec<usize>,
    rows: Vec<u32>,
    vals: Vec<f64>,
    /// ‖b‖² per training row.
    norms: Vec<f64>,
    /// Per target, per training row.
    ys: Vec<Vec<f64>>,
    /// The k-d tree of a model with few features, built at its first query.
    #[serde(skip)]
    tree: std::sync::OnceLock<KdTree>,
}

impl PartialEq for Knn {
    /// The model, not whether its search tree has been built yet.
    fn eq(&self, o: &Self) -> bool {
        (
            self.k,
            self.n_features,
            &self.col_ptr,
            &self.rows,
            &self.vals,
            &self.norms,
            &self.ys,
        ) == (
            o.k,
            o.n_features,
            &o.col_ptr,
            &o.rows,
            &o.vals,
            &o.norms,
            &o.ys,
        )
    }
}

/// A k-d tree over the training rows (dense copies, in tree order).
#[derive(Debug, Clone)]
struct KdTree {
    d: usize,
    /// Training row of each point, in tree order.
    order: Vec<u32>,
    /// The points' features, `d` per point, in tree order.
    points: Vec<f64>,
    /// Nodes: (first point, end point, left child, right child); children 0 for a leaf.
    nodes: Vec<(u32, u32, u32, u32)>,
    /// Per node, the bounding box's lower and upper corner, `d` values each.
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The largest ‖b‖², for the pruning margin.
    max_norm: f64,
}

impl Knn {
    /// `x` holds rows of `d` features; `ys` a value per row for each target.
    pub fn fit(x: &[f64], d: usize, ys: &[Vec<f64>], k: usize) -> Result<Self, MlError> {
        let d = d.max(1);
        let n = x.len() / d;
        if let Some(y) = ys.iter().find(|y| y.len() != n) {
            return Err(MlError::Shape(format!(
                "{} target values for {n} rows",
                y.len()
            )));
        }
        if x.len() != n * d {
            return Err(MlError::Shape(format!(
                "{} values for {n} rows of {d} features",
                x.len()
            )));
        }
        if n == 0 || k == 0 {
            return Err(MlError::Shape(format!(
                "k = {k} neighbours of {n} training rows"
            )));
        }
        if n > u32::MAX as usize {
            return Err(MlError::Shape(format!(
                "{n} training rows: at most {}",
                u32::MAX
            )));
        }
        let mut counts = vec![0usize; d];
        for r in x.chunks(d) {
            for (c, &v) in counts.iter_mut().zip(r) {
                *c += usize::from(v != 0.0);
            }
        }
        let mut col_ptr = Vec::with_capacity(d + 1);
        col_ptr.push(0);
        for c in &counts {
            col_ptr.push(col_ptr[col_ptr.len() - 1] + c);
        }
        let nnz = col_ptr[d];
        let (mut rows, mut vals) = (vec![0u32; nnz], vec![0.0; nnz]);
        let mut next = col_ptr[..d].to_vec();
        for (i, r) in x.chunks(d).enumerate() {
            for (f, &v) in r.iter().enumerate() {
                if v != 0.0 {
                    rows[next[f]] = i as u32;
                    vals[next[f]] = v;
                    next[f] += 1;
                }
            }
        }
        let norms = x.chunks(d).map(|r| r.iter().map(|v| v * v).sum()).collect();
        Ok(Knn {
            k: k.min(n),
            n_features: d,
            col_ptr,
            rows,
            vals,
            norms,
            ys: ys.to_vec(),
            tree: Default::default(),
        })
    }

    /// The training rows as dense rows, from the sparse columns.
    fn dense(&self) -> Vec<f64> {
        let d = self.n_features;
        let mut x = vec![0.0; self.norms.len() * d];
        for f in 0..d {
            for j in self.col_ptr[f]..self.col_ptr[f + 1] {
                x[self.rows[j] as usize * d + f] = self.vals[j];
            }
        }
        x
    }

    fn tree(&self) -> Option<&KdTree> {
        (self.n_features <= TREE_MAX_FEATURES).then(|| {
            self.tree
                .get_or_init(|| KdTree::build(&self.dense(), self.n_features, &self.norms))
        })
    }

    pub fn n_targets(&self) -> usize {
        self.ys.len()
    }

    /// Per target, the mean of each row's k nearest training rows' values; rows in parallel
    /// (a few rows, as a live localizer asks, on the calling thread).
    pub fn predict(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let n = self.norms.len();
        let mean = |nb: Vec<(f64, u32)>| -> Vec<f64> {
            self.ys
                .iter()
                .map(|y| nb.iter().map(|&(_, i)| y[i as usize]).sum::<f64>() / self.k as f64)
                .collect()
        };
        let rows = x.len() / self.n_features.max(1);
        let per_row: Vec<Vec<f64>> = match self.tree() {
            Some(tree) if rows < 64 => x
                .chunks(self.n_features)
                .map(|q| mean(self.tree_neighbours(tree, q)))
                .collect(),
            Some(tree) => x
                .par_chunks(self.n_features)
                .map(|q| mean(self.tree_neighbours(tree, q)))
                .collect(),
            None => x
                .par_chunks(self.n_features)
                .map_init(|| vec![0.0f64; n], |dot, q| mean(self.neighbours(q, dot)))
                .collect(),
        };
        (0..self.ys.len())
            .map(|t| per_row.iter().map(|r| r[t]).collect())
            .collect()
    }

    /// Whether this model is safe to use on rows of `n_features`: its sparse columns cover its
    /// rows and values, every stored row index is a training row, and every target has a value
    /// per training row.
    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        let n = self.norms.len();
        let bad = |what: &str| Err(MlError::Corrupt(format!("bad KNN model: {what}")));
        if self.n_features != n_features {
            return bad(&format!(
                "{} features (the model takes {n_features})",
                self.n_features
            ));
        }
        if self.k == 0 || n == 0 {
            return bad(&format!("k = {} of {n} training rows", self.k));
        }
        if self.col_ptr.len() != n_features + 1
            || self.col_ptr.first() != Some(&0)
            || self.col_ptr.windows(2).any(|w| w[0] > w[1])
            || self.col_ptr.last() != Some(&self.rows.len())
            || self.rows.len() != self.vals.len()
        {
            return bad("its columns do not cover its stored values");
        }
        if self.rows.iter().any(|&r| r as usize >= n) {
            return bad("a stored value of a row it does not have");
        }
        if self.ys.is_empty() || self.ys.iter().any(|y| y.len() != n) {
            return bad("targets do not have one value per training row");
        }
        Ok(())
    }

    /// [`Knn::neighbours`] through the tree: the same list, the same floats.
    fn tree_neighbours(&self, tree: &KdTree, q: &[f64]) -> Vec<(f64, u32)> {
        let d = tree.d;
        let qn: f64 = q.iter().map(|v| v * v).sum();
        // Far above the rounding of ‖b‖² − 2 a·b against the true ‖a − b‖² − ‖a‖².
        let margin = 1e-9 * (qn + tree.max_norm) + 1e-300;
        let mut best: Vec<(f64, u32)> = Vec::with_capacity(self.k + 1);
        // Nodes to visit with the squared distance from q to their bounding box, taken once.
        let mut stack = vec![(0u32, tree.box_gap(0, q))];
        while let Some((node, lb)) = stack.pop() {
            let ni = node as usize;
            if best.len() == self.k && lb - qn > best[self.k - 1].0 + margin {
                continue;
            }
            let (start, end, left, right) = tree.nodes[ni];
            if left == 0 {
                for p in start as usize..end as usize {
                    let row = tree.order[p];
                    let b = &tree.points[p * d..(p + 1) * d];
                    // As `neighbours` accumulates it: feature by feature, stored values only.
                    let mut dot = 0.0;
                    for (&a, &v) in q.iter().zip(b) {
                        if a != 0.0 && v != 0.0 {
                            dot += a * v;
                        }
                    }
                    let s = self.norms[row as usize] - 2.0 * dot;
                    let key = (s, row);
                    if best.len() < self.k || key < best[self.k - 1] {
                        let at = best.partition_point(|&b| b < key);
                        best.insert(at, key);
                        best.truncate(self.k);
                    }
                }
                continue;
            }
            // The nearer child last, so it is searched first.
            let (gl, gr) = (tree.box_gap(left, q), tree.box_gap(right, q));
            if gl <= gr {
                stack.extend([(right, gr), (left, gl)]);
            } else {
                stack.extend([(left, gl), (right, gr)]);
            }
        }
        best
    }

    /// The k nearest training rows of `q`, nearest first, as (‖b‖² − 2 a·b, row). `dot` is
    /// zeroed working space of one value per training row, zeroed again on return.
    fn neighbours(&self, q: &[f64], dot: &mut [f64]) -> Vec<(f64, u32)> {
        for (f, &a) in q.iter().enumerate() {
            if a != 0.0 {
                let (s, e) = (self.col_ptr[f], self.col_ptr[f + 1]);
                for (&r, &v) in self.rows[s..e].iter().zip(&self.vals[s..e]) {
                    dot[r as usize] += a * v;
                }
            }
        }
        // ‖a‖² is the same for every row: ranking by ‖b‖² − 2 a·b is ranking by distance.
        let mut best: Vec<(f64, u32)> = Vec::with_capacity(self.k + 1);
        let mut worst = f64::INFINITY;
        for (i, (&nb, d)) in self.norms.iter().zip(dot.iter_mut()).enumerate() {
            let s = nb - 2.0 * *d;
            *d = 0.0;
            if best.len() < self.k || s < worst {
                let at = best.partition_point(|&(b, _)| b <= s);
                best.insert(at, (s, i as u32));
                best.truncate(self.k);
                if best.len() == self.k {
                    worst = best[self.k - 1].0;
                }
            }
        }
        best
    }
}

impl KdTree {
    /// Squared distance from `q` to node `node`'s bounding box (0 inside it).
    fn box_gap(&self, node: u32, q: &[f64]) -> f64 {
        let (d, ni) = (self.d, node as usize);
        (0..d)
            .map(|f| {
                let g = (self.lo[ni * d + f] - q[f])
                    .max(q[f] - self.hi[ni * d + f])
                    .max(0.0);
                g * g
            })
            .sum()
    }

    /// Splits at the median of the widest dimension down to leaves of [`LEAF`] points.
    fn build(x: &[f64], d: usize, norms: &[f64]) -> Self {
        let n = norms.len();
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut t = KdTree {
            d,
            order: Vec::new(),
            points: Vec::new(),
            nodes: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            max_norm: norms.iter().copied().fold(0.0, f64::max),
        };
        t.node(x, &mut order, 0, n);
        t.points = order
            .iter()
            .flat_map(|&r| x[r as usize * d..(r as usize + 1) * d].iter().copied())
            .collect();
        t.order = order;
        t
    }

    fn node(&mut self, x: &[f64], order: &mut [u32], start: usize, end: usize) -> u32 {
        let d = self.d;
        let id = self.nodes.len();
        self.nodes.push((start as u32, end as u32, 0, 0));
        let (mut lo, mut hi) = (vec![f64::INFINITY; d], vec![f64::NEG_INFINITY; d]);
        for &r in &order[start..end] {
            for f in 0..d {
                let v = x[r as usize * d + f];
                lo[f] = lo[f].min(v);
                hi[f] = hi[f].max(v);
            }
        }
        let widest = (0..d)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        self.lo.extend_from_slice(&lo);
        self.hi.extend_from_slice(&hi);
        if end - start > LEAF && hi[widest] > lo[widest] {
            let mid = (start + end) / 2;
            order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                x[a as usize * d + widest]
                    .total_cmp(&x[b as usize * d + widest])
                    .then(a.cmp(&b))
            });
            let left = self.node(x, order, start, mid);
            let right = self.node(x, order, mid, end);
            self.nodes[id].2 = left;
            self.nodes[id].3 = right;
        }
        id as u32
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_model_with_indices_out_of_range_is_refused() {
        let x = [1.0, 0.0, 0.0, 2.0, 3.0, 0.0];
        let good = Knn::fit(&x, 2, &[vec![1.0, 2.0, 3.0]], 2).unwrap();
        assert!(good.check(2).is_ok());
        assert!(good.check(3).unwrap_err().to_string().contains("features"));
        let mut bad = good.clone();
        bad.rows[0] = 7;
        assert!(
            bad.check(2)
                .unwrap_err()
                .to_string()
                .contains("row it does not have")
        );
        let mut bad = good.clone();
        bad.col_ptr[1] = 99;
        assert!(bad.check(2).unwrap_err().to_string().contains("columns"));
        let mut bad = good.clone();
        bad.ys[0].pop();
        assert!(bad.check(2).unwrap_err().to_string().contains("targets"));
        let mut bad = good;
        bad.k = 0;
        assert!(bad.check(2).is_err());
    }

    use super::*;

    /// The plain definition: every distance, sorted, ties to the lower row.
    fn brute(x: &[f64], d: usize, y: &[f64], q: &[f64], k: usize) -> f64 {
        let mut dist: Vec<(f64, usize)> = x
            .chunks(d)
            .enumerate()
            .map(|(i, r)| (r.iter().zip(q).map(|(a, b)| (a - b).powi(2)).sum(), i))
            .collect();
        dist.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        dist[..k].iter().map(|&(_, i)| y[i]).sum::<f64>() / k as f64
    }

    #[test]
    fn sparse_search_finds_the_same_neighbours_as_all_distances() {
        // Sparse rows as approach 1's: groups of 3 features present or all zero.
        let (d, n) = (12, 300);
        let mut x = Vec::new();
        let mut y = Vec::new();
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as f64 / (1u64 << 31) as f64
        };
        for _ in 0..n + 40 {
            for _ in 0..d / 3 {
                let on = rnd() < 0.4;
                for _ in 0..3 {
                    x.push(if on { rnd() * 2.0 - 1.0 } else { 0.0 });
                }
            }
            y.push(rnd());
        }
        let (train, test) = x.split_at(n * d);
        let y2: Vec<f64> = y[..n].iter().map(|v| 10.0 - v).collect();
        let m = Knn::fit(train, d, &[y[..n].to_vec(), y2.clone()], 5).expect("fits");
        let got = m.predict(test);
        for (k, q) in test.chunks(d).enumerate() {
            for (t, yt) in [&y[..n], &y2[..]].into_iter().enumerate() {
                let want = brute(train, d, yt, q, 5);
                assert!((got[t][k] - want).abs() < 1e-12, "{} vs {want}", got[t][k]);
            }
        }
    }

    /// Dense rows of few features: the tree's neighbours and predictions are the brute-force
    /// search's, bit for bit, with ties (repeated rows) and zeros among the features.
    #[test]
    fn tree_search_gives_the_brute_force_predictions_bit_for_bit() {
        let (d, n) = (7, 3000);
        let mut s = 11u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as f64 / (1u64 << 31) as f64
        };
        let mut x = Vec::new();
        for i in 0..n + 200 {
            for f in 0..d {
                // Coarse values repeat (ties); some features zero.
                let v = if f == 0 {
                    (i % 9) as f64
                } else {
                    (rnd() * 40.0).round() / 10.0 - 2.0
                };
                x.push(if rnd() < 0.05 { 0.0 } else { v });
            }
        }
        let y: Vec<f64> = (0..n).map(|_| rnd()).collect();
        let (train, test) = x.split_at(n * d);
        let m = Knn::fit(train, d, std::slice::from_ref(&y), 5).expect("fits");
        let tree = m.tree().expect("a tree for 7 features");
        let mut dot = vec![0.0; n];
        let mut rows = 0;
        for q in test.chunks(d).chain(train.chunks(d).take(100)) {
            assert_eq!(m.tree_neighbours(tree, q), m.neighbours(q, &mut dot));
            rows += 1;
        }
        // And through predict, in a batch (parallel) and one by one.
        let batch = m.predict(test);
        for (i, q) in test.chunks(d).enumerate() {
            let nb = m.neighbours(q, &mut dot);
            let want = nb.iter().map(|&(_, r)| y[r as usize]).sum::<f64>() / 5.0;
            assert_eq!(batch[0][i].to_bits(), want.to_bits());
            assert_eq!(m.predict(q)[0][0].to_bits(), want.to_bits());
        }
        assert_eq!(rows, 300);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Knn::fit(&[1.0, 2.0, 3.0, 4.0], 2, &[vec![1.0]], 5).is_err());
        assert!(Knn::fit(&[], 2, &[vec![]], 5).is_err());
        let m = Knn::fit(&[0.0, 1.0, 2.0, 0.0], 2, &[vec![1.0, 3.0]], 5).expect("fits");
        // k is capped at the number of rows.
        assert_eq!(m.predict(&[0.0, 0.0]), vec![vec![2.0]]);
    }
}
