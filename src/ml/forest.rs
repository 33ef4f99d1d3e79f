//! Regression trees and forests in the manner of scikit-learn's `DecisionTreeRegressor` and
//! `RandomForestRegressor`: squared error, the best split over every feature (visited in a
//! random order per node, so ties go to a random feature), bootstrap by sample counts, grown
//! until pure or a single sample, features compared as `f32`, thresholds at midpoints between
//! values more than 1e-7 apart. Built for the paper's data: many rows of 343 mostly-zero features.
//!
//! Why not smartcore's (which the first version used): it trains the trees of a forest one after
//! another, and every node partitions a presorted index of *every* feature, so each tree level
//! costs rows × all features even where a feature is zero for every row (an absent marker's seven
//! zeros); on dataset A at 10 cm it took 1.2–1.3 × scikit-learn's time (docs/benchmarks.md), and
//! the paper's full A (≈ 570 k training rows) would have taken hours. Here:
//! - trees are independent rayon tasks (all targets × trees at once, both cores busy);
//! - the matrix is kept by column, non-zero entries only, each column sorted once by value; a
//!   tree filters that to its bootstrap sample and every split partitions each column's list
//!   stably, so the lists stay sorted and no node sorts anything;
//! - a node's zeros are never visited: their count and sums are the node's less the non-zero
//!   entries', and they sit in the sorted order where 0 falls;
//! - features found constant in a node (all zero, say) are dropped for its descendants;
//! - a column is read once per node (negatives forwards, positives backwards), and candidate
//!   splits are compared without dividing;
//! - a thread's working memory is reused from tree to tree ([`Scratch`]).
//!
//! `paper::split` hands the rows over in dataset (grid) order, so that a deep node's rows, near
//! poses, lie near each other. With that and the above, all of A trained in 495 s instead of
//! 668 s (docs/benchmarks.md; the share of each change was not isolated).
//!
//! Every tree's random stream is seeded by (seed, target, tree): the same forest whatever the
//! thread count or scheduling.

use super::MlError;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// scikit-learn's `FEATURE_THRESHOLD`: values closer than this are not split apart.
const FEATURE_THRESHOLD: f32 = 1e-7;
const LEAF: u32 = u32::MAX;
/// Marks an active feature found constant in a node.
const DROPPED: u32 = u32::MAX;

/// A non-zero entry of a column.
#[derive(Debug, Clone, Copy)]
struct Entry {
    row: u32,
    v: f32,
}

/// The training matrix, prepared once for every target and tree: row-major `f32` values, and by
/// column the non-zero entries sorted by value.
pub struct TrainData {
    n: usize,
    d: usize,
    values: Vec<f32>,
    /// Column `f`'s entries are `col_ptr[f]..col_ptr[f + 1]` of `cols`.
    col_ptr: Vec<usize>,
    cols: Vec<Entry>,
}

impl TrainData {
    /// `x` holds `n` rows of `d` features.
    pub fn new(x: &[f64], d: usize) -> Self {
        let d = d.max(1);
        let n = x.len() / d;
        let values: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let by_col: Vec<Vec<Entry>> = (0..d)
            .into_par_iter()
            .map(|f| {
                let mut c: Vec<Entry> = (0..n)
                    .filter_map(|i| {
                        let v = values[i * d + f];
                        // -0.0 counts as a zero, as it compares.
                        (v != 0.0).then_some(Entry { row: i as u32, v })
                    })
                    .collect();
                c.sort_by(|a, b| a.v.total_cmp(&b.v));
                c
            })
            .collect();
        let mut col_ptr = vec![0];
        let mut cols = Vec::with_capacity(by_col.iter().map(Vec::len).sum());
        for c in by_col {
            cols.extend(c);
            col_ptr.push(cols.len());
        }
        Self {
            n,
            d,
            values,
            col_ptr,
            cols,
        }
    }
}

/// Training parameters; [`Default`] is scikit-learn's regressor defaults.
#[derive(Debug, Clone, Copy)]
pub struct Params {
    pub n_trees: usize,
    pub bootstrap: bool,
    /// `None`: grown until pure (scikit-learn's `max_depth=None`).
    pub max_depth: Option<usize>,
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            n_trees: 100,
            bootstrap: true,
            max_depth: None,
            seed: 0,
        }
    }
}

/// One node: an internal node's feature, left child (the right one follows it) and threshold
/// (`x <= t` goes left); a leaf has `feature == LEAF` and its value in `t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Node {
    feature: u32,
    left: u32,
    t: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    nodes: Vec<Node>,
}

impl Tree {
    /// Fits one tree to `y` with per-row sample counts `w` (0 = out of the bag).
    /// `rng` orders the features searched at each node, as scikit-learn does: among equally good
    /// splits (common here: a marker's presence splits the same rows on any of its seven
    /// features) the first in that order wins.
    /// `scratch` is working memory that the next tree may reuse.
    pub fn fit(
        data: &TrainData,
        y: &[f64],
        w: &[u32],
        p: &Params,
        rng: &mut ChaCha8Rng,
        scratch: &mut Scratch,
    ) -> Tree {
        Builder::grow(data, y, w, p, rng, scratch)
    }

    pub fn predict_one(&self, x: &[f64]) -> f64 {
        self.walk(|f| x[f] as f32)
    }

    /// Predictions for every training row (as the tree saw them, in `f32`).
    pub fn predict_train(&self, data: &TrainData) -> Vec<f64> {
        data.values
            .chunks(data.d)
            .map(|r| self.walk(|f| r[f]))
            .collect()
    }

    /// Whether this tree is safe to walk on rows of `n_features`: at least one node, every
    /// internal node's feature in range and its children after it (so every walk ends at a leaf).
    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        if self.nodes.is_empty() {
            return Err(MlError::Corrupt("a tree without nodes".into()));
        }
        for (k, n) in self.nodes.iter().enumerate() {
            if n.feature == LEAF {
                continue;
            }
            let left = n.left as usize;
            if n.feature as usize >= n_features {
                return Err(MlError::Corrupt(format!(
                    "tree node {k} splits on feature {} of {n_features}",
                    n.feature
                )));
            }
            if left <= k || left + 1 >= self.nodes.len() {
                return Err(MlError::Corrupt(format!(
                    "tree node {k} has children {left} and {} (of {} nodes; they must follow it)",
                    left + 1,
                    self.nodes.len()
                )));
            }
        }
        Ok(())
    }

    fn walk(&self, x: impl Fn(usize) -> f32) -> f64 {
        let mut k = 0usize;
        loop {
            let n = self.nodes[k];
            if n.feature == LEAF {
                return f64::from(n.t);
            }
            k = n.left as usize + usize::from(x(n.feature as usize) > n.t);
        }
    }
}

/// A random forest: the mean of its trees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Forest {
    n_features: usize,
    trees: Vec<Tree>,
}

impl Forest {
    /// Fits forests for several targets at once (trees of all targets are parallel tasks).
    /// Target `t`'s random streams are `t`'s: [`Forest::fit_streams`] with streams 0, 1, ….
    pub fn fit_many(data: &TrainData, ys: &[&[f64]], p: &Params) -> Vec<Forest> {
        let streams: Vec<u64> = (0..ys.len() as u64).collect();
        Self::fit_streams(data, ys, &streams, p)
    }

    /// [`Forest::fit_many`] with target `t`'s random streams those of target `streams[t]`
    /// (its bootstrap samples and split candidates): a forest fitted here on a column is the one
    /// `fit_many` fits on that column at index `streams[t]`, so models that share a target can
    /// train it once.
    pub fn fit_streams(
        data: &TrainData,
        ys: &[&[f64]],
        streams: &[u64],
        p: &Params,
    ) -> Vec<Forest> {
        assert_eq!(ys.len(), streams.len(), "one stream per target");
        let jobs: Vec<(usize, usize)> = (0..ys.len())
            .flat_map(|t| (0..p.n_trees).map(move |k| (t, k)))
            .collect();
        let trees: Vec<Tree> = jobs
            .par_iter()
            .map_init(Scratch::default, |scratch, &(t, k)| {
                let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
                rng.set_stream((streams[t] << 32) | k as u64);
                let w = if p.bootstrap {
                    bootstrap_counts(data.n, &mut rng)
                } else {
                    vec![1; data.n]
                };
                Tree::fit(data, ys[t], &w, p, &mut rng, scratch)
            })
            .collect();
        let mut it = trees.into_iter();
        (0..ys.len())
            .map(|_| Forest {
                n_features: data.d,
                trees: it.by_ref().take(p.n_trees).collect(),
            })
            .collect()
    }

    pub fn predict_one(&self, x: &[f64]) -> f64 {
        self.trees.iter().map(|t| t.predict_one(x)).sum::<f64>() / self.trees.len().max(1) as f64
    }

    /// Whether this forest is safe to use on rows of `n_features` ([`Tree::check`]).
    pub fn check(&self, n_features: usize) -> Result<(), MlError> {
        if self.n_features != n_features || self.trees.is_empty() {
            return Err(MlError::Corrupt(format!(
                "a forest of {} trees on {} features (the model takes {n_features})",
                self.trees.len(),
                self.n_features
            )));
        }
        self.trees.iter().try_for_each(|t| t.check(n_features))
    }

    /// Predictions for many rows: blocks of rows in parallel, tree by tree within a block (a
    /// tree's upper nodes stay in cache across the block's rows).
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        const BLOCK: usize = 128;
        let d = self.n_features.max(1);
        let n = self.trees.len().max(1) as f64;
        x.par_chunks(d * BLOCK)
            .flat_map_iter(|block| {
                let mut sum = vec![0.0; block.len() / d];
                for t in &self.trees {
                    for (s, r) in sum.iter_mut().zip(block.chunks(d)) {
                        *s += t.predict_one(r);
                    }
                }
                // The same sum in the same order as `predict_one`.
                sum.into_iter().map(move |s| s / n)
            })
            .collect()
    }
}

/// Bootstrap sample counts: `n` draws with replacement.
fn bootstrap_counts(n: usize, rng: &mut ChaCha8Rng) -> Vec<u32> {
    let mut w = vec![0u32; n];
    for _ in 0..n {
        w[rng.random_range(0..n)] += 1;
    }
    w
}

/// An active feature of a node: its column's entries in the node are `lists[start..end]`.
#[derive(Debug, Clone, Copy)]
struct Active {
    feature: u32,
    start: u32,
    end: u32,
}

/// A node waiting to be split.
struct Pending {
    node: usize,
    start: usize,
    end: usize,
    depth: usize,
    w: f64,
    wy: f64,
    features: Vec<Active>,
}

struct Split {
    feature: u32,
    threshold: f32,
    score: f64,
}

/// A tree's working memory, reused by the next tree grown on the same thread (on all of A it
/// is ≈ 250 MB, which a fresh allocation would have the kernel zero page by page).
#[derive(Default)]
pub struct Scratch {
    /// Per row: sample count and count × target.
    cw: Vec<(f64, f64)>,
    /// The in-bag rows, partitioned node by node.
    idx: Vec<u32>,
    tmp_idx: Vec<u32>,
    /// The in-bag entries of every column, partitioned node by node (sorted within a node).
    lists: Vec<Entry>,
    tmp_list: Vec<Entry>,
    left: Vec<bool>,
}

struct Builder<'a> {
    y: &'a [f64],
    p: &'a Params,
    rng: &'a mut ChaCha8Rng,
    s: &'a mut Scratch,
    nodes: Vec<Node>,
}

/// Reorders `v` stably so that the elements `is_left` come first; returns how many they are.
/// `tmp` is scratch space at least as long as `v`.
/// Branch-free: every element is written to both sides and only one side's cursor moves (which
/// side is as good as random, so a branch would be mispredicted half the time).
fn stable_partition<T: Copy>(v: &mut [T], tmp: &mut [T], is_left: impl Fn(&T) -> bool) -> usize {
    let tmp = &mut tmp[..v.len()];
    let (mut l, mut r) = (0, 0);
    for k in 0..v.len() {
        let e = v[k];
        let go = is_left(&e);
        // `l <= k`: the slot was read already (or is `e`'s own).
        v[l] = e;
        tmp[r] = e;
        l += usize::from(go);
        r += usize::from(!go);
    }
    v[l..].copy_from_slice(&tmp[..r]);
    l
}

/// scikit-learn's threshold: the midpoint, or the lower value where the midpoint rounds up to
/// the upper one.
fn threshold(lo: f32, hi: f32) -> f32 {
    let m = lo / 2.0 + hi / 2.0;
    if m >= hi || !m.is_finite() { lo } else { m }
}

/// Offers `best` the split of a node with sums `node` (weight, weighted target) between the
/// values `lo` and `hi` of feature `f`, its left side's sums being `left`: taken if better, or
/// with `ties` as good (never where the values are too close to split).
fn offer(
    best: &mut Option<Split>,
    ties: bool,
    node: (f64, f64),
    left: (f64, f64),
    f: u32,
    lo: f32,
    hi: f32,
) {
    if hi > lo + FEATURE_THRESHOLD {
        let (lw, lwy) = left;
        let (rw, rwy) = (node.0 - lw, node.1 - lwy);
        // scikit-learn's proxy lwy²/lw + rwy²/rw, compared as num / den without dividing
        // (both weights are positive): most candidates lose, and the divisions were the
        // costliest part of the search.
        let (num, den) = (lwy * lwy * rw + rwy * rwy * lw, lw * rw);
        let better = match best {
            None => true,
            Some(s) => num > s.score * den || (ties && num == s.score * den),
        };
        if better {
            *best = Some(Split {
                feature: f,
                threshold: threshold(lo, hi),
                score: num / den,
            });
        }
    }
}

impl<'a> Builder<'a> {
    /// Grows one tree on the rows of `data` with bootstrap counts `w` (targets `y`).
    fn grow(
        data: &'a TrainData,
        y: &'a [f64],
        w: &[u32],
        p: &'a Params,
        rng: &'a mut ChaCha8Rng,
        s: &'a mut Scratch,
    ) -> Tree {
        let root = Self::in_bag(data, y, w, s);
        let mut b = Builder {
            y,
            p,
            rng,
            s,
            nodes: Vec::new(),
        };
        b.nodes.push(Node {
            feature: LEAF,
            left: 0,
            t: 0.0,
        });
        b.split_all(root);
        Tree { nodes: b.nodes }
    }

    /// Fills the scratch with the in-bag rows and column entries of `w`; returns the root node,
    /// waiting to be split.
    fn in_bag(data: &TrainData, y: &[f64], w: &[u32], s: &mut Scratch) -> Pending {
        s.cw.clear();
        s.cw.extend(
            w.iter()
                .zip(y)
                .map(|(&c, &y)| (f64::from(c), f64::from(c) * y)),
        );
        s.idx.clear();
        s.idx
            .extend((0..data.n as u32).filter(|&i| w[i as usize] > 0));
        s.lists.clear();
        let mut features = Vec::with_capacity(data.d);
        for f in 0..data.d {
            let start = s.lists.len() as u32;
            s.lists.extend(
                data.cols[data.col_ptr[f]..data.col_ptr[f + 1]]
                    .iter()
                    .filter(|e| w[e.row as usize] > 0),
            );
            features.push(Active {
                feature: f as u32,
                start,
                end: s.lists.len() as u32,
            });
        }
        let (tw, twy) = s.idx.iter().fold((0.0, 0.0), |(a, b), &i| {
            let (c, cy) = s.cw[i as usize];
            (a + c, b + cy)
        });
        let end = s.idx.len();
        // Scratch contents are written before they are read: only the lengths matter.
        s.tmp_idx.resize(end, 0);
        s.tmp_list.resize(s.lists.len(), Entry { row: 0, v: 0.0 });
        s.left.resize(data.n, false);
        Pending {
            node: 0,
            start: 0,
            end,
            depth: 0,
            w: tw,
            wy: twy,
            features,
        }
    }

    /// Splits `root` and its descendants depth first, left before right, until each is a leaf.
    fn split_all(&mut self, root: Pending) {
        let mut stack = vec![root];
        while let Some(mut n) = stack.pop() {
            let leaf = Node {
                feature: LEAF,
                left: 0,
                t: (n.wy / n.w.max(1.0)) as f32,
            };
            self.nodes[n.node] = leaf;
            if n.end - n.start < 2
                || self.p.max_depth.is_some_and(|m| n.depth >= m)
                || self.pure(n.start, n.end)
            {
                continue;
            }
            let Some(s) = self.best_split(&mut n) else {
                continue;
            };
            let (mid, lw, lwy, right) = self.partition(&mut n, &s);
            let left = self.nodes.len();
            self.nodes[n.node] = Node {
                feature: s.feature,
                left: left as u32,
                t: s.threshold,
            };
            self.nodes.extend([leaf, leaf]);
            stack.push(Pending {
                node: left + 1,
                start: mid,
                end: n.end,
                depth: n.depth + 1,
                w: n.w - lw,
                wy: n.wy - lwy,
                features: right,
            });
            stack.push(Pending {
                node: left,
                start: n.start,
                end: mid,
                depth: n.depth + 1,
                w: lw,
                wy: lwy,
                features: n.features,
            });
        }
    }

    fn pure(&self, start: usize, end: usize) -> bool {
        let first = self.y[self.s.idx[start] as usize];
        self.s.idx[start + 1..end]
            .iter()
            .all(|&i| self.y[i as usize] == first)
    }

    /// The best split of a node; drops features found constant in it from `n.features`.
    ///
    /// Candidates are judged in ascending order of threshold, feature by feature, the first of
    /// equal scores winning (scikit-learn's order). Each column is read once: its negative
    /// entries forwards (left sums grow from nothing), its positive ones backwards (right sums
    /// grow from nothing; the left side is the node less them), so the zeros' sums, which sit
    /// between, are never needed.
    fn best_split(&mut self, n: &mut Pending) -> Option<Split> {
        n.features.shuffle(self.rng);
        let unique = n.end - n.start;
        let node = (n.w, n.wy);
        let cw = &self.s.cw;
        let mut best: Option<Split> = None;
        for a in n.features.iter_mut() {
            let seg = &self.s.lists[a.start as usize..a.end as usize];
            let zeros = unique - seg.len();
            if seg.is_empty() || (zeros == 0 && seg[0].v == seg[seg.len() - 1].v) {
                a.feature = DROPPED;
                continue;
            }
            let f = a.feature;
            let (mut lw, mut lwy) = (0.0, 0.0);
            let mut j = 0;
            while j < seg.len() && seg[j].v < 0.0 {
                let e = seg[j];
                if j > 0 {
                    offer(&mut best, false, node, (lw, lwy), f, seg[j - 1].v, e.v);
                }
                let (c, cy) = cw[e.row as usize];
                lw += c;
                lwy += cy;
                j += 1;
            }
            let (neg, pos) = seg.split_at(j);
            if zeros > 0
                && let Some(last) = neg.last()
            {
                offer(&mut best, false, node, (lw, lwy), f, last.v, 0.0);
            }
            // The positive side, visited backwards: ties go to the later visit (the earlier
            // threshold), and the side's best must beat everything before it outright.
            let mut side: Option<Split> = None;
            let (mut rw, mut rwy) = (0.0, 0.0);
            for j in (0..pos.len()).rev() {
                let e = pos[j];
                let (c, cy) = cw[e.row as usize];
                rw += c;
                rwy += cy;
                let lo = match j {
                    0 if zeros > 0 => Some(0.0),
                    0 => neg.last().map(|e| e.v),
                    _ => Some(pos[j - 1].v),
                };
                if let Some(lo) = lo {
                    offer(&mut side, true, node, (n.w - rw, n.wy - rwy), f, lo, e.v);
                }
            }
            if let Some(s) = side
                && best.as_ref().is_none_or(|b| s.score > b.score)
            {
                best = Some(s);
            }
        }
        n.features.retain(|a| a.feature != DROPPED);
        best
    }

    /// Splits the node's rows and every active column's entries stably by `x[f] <= t`: the left
    /// part stays in place (`n.features` become the left child's), the right part follows.
    /// Returns the row boundary, the left side's weight and weighted target sum, and the right
    /// child's features.
    fn partition(&mut self, n: &mut Pending, s: &Split) -> (usize, f64, f64, Vec<Active>) {
        let sc = &mut *self.s;
        let zero_left = 0.0 <= s.threshold;
        for &i in &sc.idx[n.start..n.end] {
            sc.left[i as usize] = zero_left;
        }
        if let Some(a) = n.features.iter().find(|a| a.feature == s.feature) {
            for e in &sc.lists[a.start as usize..a.end as usize] {
                sc.left[e.row as usize] = e.v <= s.threshold;
            }
        }
        let left = &sc.left;
        let mid = n.start
            + stable_partition(&mut sc.idx[n.start..n.end], &mut sc.tmp_idx, |&i| {
                left[i as usize]
            });
        let (lw, lwy) = sc.idx[n.start..mid].iter().fold((0.0, 0.0), |(w, wy), &i| {
            let (c, cy) = sc.cw[i as usize];
            (w + c, wy + cy)
        });
        let mut right = Vec::with_capacity(n.features.len());
        for a in &mut n.features {
            let seg = &mut sc.lists[a.start as usize..a.end as usize];
            let l =
                a.start + stable_partition(seg, &mut sc.tmp_list, |e| left[e.row as usize]) as u32;
            right.push(Active {
                feature: a.feature,
                start: l,
                end: a.end,
            });
            a.end = l;
        }
        (mid, lw, lwy, right)
    }
}

#[cfg(test)]
impl Forest {
    /// A forest whose one tree points back up to its root: what a buggy writer could save.
    pub(crate) fn cyclic(n_features: usize) -> Self {
        let split = |left| Node {
            feature: 0,
            left,
            t: 0.5,
        };
        Forest {
            n_features,
            trees: vec![Tree {
                nodes: vec![split(1), split(0), split(0)],
            }],
        }
    }
}

#[cfg(test)]
mod tests {

    fn node(feature: u32, left: u32) -> Node {
        Node {
            feature,
            left,
            t: 0.5,
        }
    }

    #[test]
    fn a_tree_that_could_not_be_walked_safely_is_refused() {
        let leaf = node(LEAF, 0);
        let good = Tree {
            nodes: vec![node(1, 1), leaf, leaf],
        };
        assert!(good.check(2).is_ok());
        assert!(
            good.check(1)
                .unwrap_err()
                .to_string()
                .contains("feature 1 of 1")
        );
        // A child pointing back up the tree would walk forever.
        let cycle = Tree {
            nodes: vec![node(0, 1), node(0, 0), leaf],
        };
        assert!(
            cycle
                .check(2)
                .unwrap_err()
                .to_string()
                .contains("must follow it")
        );
        let out = Tree {
            nodes: vec![node(0, 5), leaf, leaf],
        };
        assert!(
            out.check(2)
                .unwrap_err()
                .to_string()
                .contains("children 5 and 6")
        );
        assert!(Tree { nodes: vec![] }.check(2).is_err());
    }

    use super::*;

    fn grid(n: usize) -> (Vec<f64>, Vec<f64>) {
        // y = a step in x0 plus a ramp in x1; x2 constant; x3 mostly zero, negative or positive.
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            let (a, b) = ((i % 17) as f64 / 17.0, (i / 17) as f64 / (n / 17) as f64);
            let c = [0.0, 0.0, 0.0, -1.0, 2.0][i % 5];
            x.extend([a, b, 3.0, c]);
            y.push(if a > 0.5 { 1.0 } else { 0.0 } + 2.0 * b + 0.5 * c);
        }
        (x, y)
    }

    #[test]
    fn a_tree_without_bootstrap_fits_its_training_rows() {
        let (x, y) = grid(400);
        let data = TrainData::new(&x, 4);
        let p = Params {
            n_trees: 1,
            bootstrap: false,
            ..Params::default()
        };
        let f = &Forest::fit_many(&data, &[&y], &p)[0];
        for (r, &t) in x.chunks(4).zip(&y) {
            assert!((f.predict_one(r) - t).abs() < 1e-5);
        }
    }

    #[test]
    fn a_stump_splits_the_best_feature_at_the_midpoint() {
        // y depends only on x1 (zero for half the rows, 1 or 2 for the rest).
        let x = [0.0, 0.0, 5.0, 1.0, 5.0, 2.0, 7.0, 0.0];
        let y = [0.0, 1.0, 1.0, 0.0];
        let data = TrainData::new(&x, 2);
        let p = Params {
            n_trees: 1,
            bootstrap: false,
            max_depth: Some(1),
            ..Params::default()
        };
        let t = &Forest::fit_many(&data, &[&y], &p)[0].trees[0];
        assert_eq!(t.nodes.len(), 3);
        assert_eq!((t.nodes[0].feature, t.nodes[0].t), (1, 0.5));
    }

    #[test]
    fn constant_features_never_split_and_forests_are_deterministic() {
        let (x, y) = grid(2000);
        let data = TrainData::new(&x, 4);
        let p = Params {
            n_trees: 10,
            ..Params::default()
        };
        let a = Forest::fit_many(&data, &[&y, &y], &p);
        assert_eq!(a, Forest::fit_many(&data, &[&y, &y], &p));
        assert_ne!(a[0], a[1], "each target's trees have their own streams");
        let b = Forest::fit_streams(&data, &[&y], &[1], &p);
        assert_eq!(b[0], a[1], "stream 1 alone grows target 1's forest");
        for t in &a[0].trees {
            assert!(t.nodes.iter().all(|n| n.feature != 2));
        }
        let err = x
            .chunks(4)
            .zip(&y)
            .map(|(r, t)| (a[0].predict_one(r) - t).abs())
            .sum::<f64>()
            / y.len() as f64;
        assert!(err < 0.01, "{err}");
    }
}
