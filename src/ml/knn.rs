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

use super::MlError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
}

impl Knn {
    /// `x` holds rows of `d` features; `ys` a value per row for each target.
    pub fn fit(x: &[f64], d: usize, ys: &[Vec<f64>], k: usize) -> Result<Self, MlError> {
        let d = d.max(1);
        let n = x.len() / d;
        if let Some(y) = ys.iter().find(|y| y.len() != n) {
            return Err(format!("{} target values for {n} rows", y.len()).into());
        }
        if x.len() != n * d {
            return Err(format!("{} values for {n} rows of {d} features", x.len()).into());
        }
        if n == 0 || k == 0 {
            return Err(format!("k = {k} neighbours of {n} training rows").into());
        }
        if n > u32::MAX as usize {
            return Err(format!("{n} training rows: at most {}", u32::MAX).into());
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
        })
    }

    pub fn n_targets(&self) -> usize {
        self.ys.len()
    }

    /// Per target, the mean of each row's k nearest training rows' values; rows in parallel.
    pub fn predict(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let n = self.norms.len();
        let per_row: Vec<Vec<f64>> = x
            .par_chunks(self.n_features)
            .map_init(
                || vec![0.0f64; n],
                |dot, q| {
                    let nb = self.neighbours(q, dot);
                    self.ys
                        .iter()
                        .map(|y| {
                            nb.iter().map(|&(_, i)| y[i as usize]).sum::<f64>() / self.k as f64
                        })
                        .collect()
                },
            )
            .collect();
        (0..self.ys.len())
            .map(|t| per_row.iter().map(|r| r[t]).collect())
            .collect()
    }

    /// Whether this model is safe to use on rows of `n_features`: its sparse columns cover its
    /// rows and values, every stored row index is a training row, and every target has a value
    /// per training row.
    pub fn check(&self, n_features: usize) -> Result<(), String> {
        let n = self.norms.len();
        let bad = |what: &str| Err(format!("bad KNN model: {what}"));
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

#[cfg(test)]
mod tests {

    #[test]
    fn a_model_with_indices_out_of_range_is_refused() {
        let x = [1.0, 0.0, 0.0, 2.0, 3.0, 0.0];
        let good = Knn::fit(&x, 2, &[vec![1.0, 2.0, 3.0]], 2).unwrap();
        assert!(good.check(2).is_ok());
        assert!(good.check(3).unwrap_err().contains("features"));
        let mut bad = good.clone();
        bad.rows[0] = 7;
        assert!(bad.check(2).unwrap_err().contains("row it does not have"));
        let mut bad = good.clone();
        bad.col_ptr[1] = 99;
        assert!(bad.check(2).unwrap_err().contains("columns"));
        let mut bad = good.clone();
        bad.ys[0].pop();
        assert!(bad.check(2).unwrap_err().contains("targets"));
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

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Knn::fit(&[1.0, 2.0, 3.0, 4.0], 2, &[vec![1.0]], 5).is_err());
        assert!(Knn::fit(&[], 2, &[vec![]], 5).is_err());
        let m = Knn::fit(&[0.0, 1.0, 2.0, 0.0], 2, &[vec![1.0, 3.0]], 5).expect("fits");
        // k is capped at the number of rows.
        assert_eq!(m.predict(&[0.0, 0.0]), vec![vec![2.0]]);
    }
}
