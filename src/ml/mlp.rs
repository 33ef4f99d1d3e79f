//! A multilayer-perceptron regressor with scikit-learn's `MLPRegressor` defaults: one hidden layer
//! of 100 ReLU units, Adam (lr 1e-3, β 0.9/0.999, ε 1e-8), L2 α = 1e-4, mini-batches of
//! min(200, n), up to 200 epochs, stopping after 10 epochs without a 1e-4 improvement of the
//! training loss; inputs standardised (as the issue asks), the target standardised too (so that
//! θ in degrees trains as well as x in metres).
//!
//! Written here: smartcore has no MLP, and the candidates (candle, a tiny unmaintained crate) are
//! either heavy or not maintained; this is a few hundred lines of plain Rust.
//!
//! Speed: the paper's inputs are 49 markers × 7, nearly all zero (an image sees about 5.5
//! markers), so the network reads only the non-zeros and folds the standardisation into the
//! first layer ([`Mlp::fit_many`]): the same network as the dense one (a test checks the weights
//! against a dense reference), about 9× fewer operations per row. The targets train in
//! parallel, and each mini-batch's two halves and its Adam step go to both cores when one is
//! free (θ trains about 3× as many epochs as x and y before its loss stops improving). The
//! results do not depend on which thread ran what.

// Numeric loops over parallel arrays read better indexed.
#![allow(clippy::needless_range_loop)]

use super::MlError;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    n_in: usize,
    hidden: usize,
    x_mean: Vec<f64>,
    x_std: Vec<f64>,
    y_mean: f64,
    y_std: f64,
    /// hidden × n_in, row-major.
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
    b2: f64,
    /// Epochs trained: 200, or fewer when the training loss stopped improving (scikit-learn's
    /// `n_iter_`).
    epochs: u32,
}

/// Training inputs divided by their standard deviation but not centred, non-zeros only (row
/// `r`'s are `idx`/`val[start[r]..start[r + 1]]`). The centring is folded into the first layer
/// (see [`Mlp::fit_many`]), so a row costs its non-zeros, not its width.
struct Sparse {
    start: Vec<usize>,
    idx: Vec<u32>,
    val: Vec<f64>,
}

impl Sparse {
    fn new(x: &[f64], d: usize, x_std: &[f64]) -> Self {
        let n = x.len() / d.max(1);
        let mut s = Sparse {
            start: Vec::with_capacity(n + 1),
            idx: Vec::new(),
            val: Vec::new(),
        };
        s.start.push(0);
        for row in x.chunks(d.max(1)) {
            for (j, v) in row.iter().enumerate() {
                if *v != 0.0 {
                    s.idx.push(j as u32);
                    s.val.push(v / x_std[j]);
                }
            }
            s.start.push(s.idx.len());
        }
        s
    }

    fn row(&self, r: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (a, b) = (self.start[r], self.start[r + 1]);
        self.idx[a..b]
            .iter()
            .zip(&self.val[a..b])
            .map(|(j, v)| (*j as usize, *v))
    }
}

/// `y += a · x`.
#[inline]
fn axpy(y: &mut [f64], a: f64, x: &[f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// Each input column's mean and standard deviation (1 for a constant column), for z = (x − μ)/σ.
fn input_scaling(x: &[f64], d: usize) -> (Vec<f64>, Vec<f64>) {
    let n = x.len() / d.max(1);
    let (mut mean, mut std) = (vec![0.0; d], vec![0.0; d]);
    for row in x.chunks(d.max(1)) {
        for j in 0..d {
            mean[j] += row[j] / n as f64;
        }
    }
    for row in x.chunks(d.max(1)) {
        for j in 0..d {
            std[j] += (row[j] - mean[j]).powi(2) / n as f64;
        }
    }
    for s in &mut std {
        *s = if *s > 1e-24 { s.sqrt() } else { 1.0 };
    }
    (mean, std)
}

/// The target's mean and standard deviation (at least 1e-12).
fn target_scaling(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let std = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
        .sqrt()
        .max(1e-12);
    (mean, std)
}

/// `len` weights drawn Glorot-uniform, as scikit-learn initialises a layer.
fn glorot(rng: &mut ChaCha8Rng, fan_in: usize, fan_out: usize, len: usize) -> Vec<f64> {
    let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
    let u = Uniform::new(-limit, limit)
        .unwrap_or_else(|_| Uniform::new(-1e-3, 1e-3).expect("valid range"));
    (0..len).map(|_| u.sample(rng)).collect()
}

/// scikit-learn's stopping rule: stop after 10 epochs in a row whose training loss is not
/// 1e-4 below the best so far.
struct EarlyStop {
    best: f64,
    stale: u32,
}

impl Default for EarlyStop {
    fn default() -> Self {
        EarlyStop {
            best: f64::INFINITY,
            stale: 0,
        }
    }
}

impl EarlyStop {
    /// Records an epoch's loss; true when training should stop.
    fn after(&mut self, loss: f64) -> bool {
        if loss > self.best - 1e-4 {
            self.stale += 1;
            if self.stale >= 10 {
                return true;
            }
        } else {
            self.stale = 0;
        }
        self.best = self.best.min(loss);
        false
    }
}

const HIDDEN: usize = 100;
/// scikit-learn's `max_iter`.
const MAX_EPOCHS: usize = 200;

/// Where the layers' parameters start in the one parameter vector (the first layer's weights
/// at 0).
#[derive(Clone, Copy)]
struct Offsets {
    o_b1: usize,
    o_w2: usize,
    o_b2: usize,
}

/// One half of a mini-batch's work: its gradient, loss and buffers.
struct Half {
    g: Vec<f64>,
    loss: f64,
    z: Vec<f64>,
    dz: Vec<f64>,
}

impl Half {
    fn new(np: usize) -> Self {
        Half {
            g: vec![0.0; np],
            loss: 0.0,
            z: vec![0.0; HIDDEN],
            dz: vec![0.0; HIDDEN],
        }
    }

    /// Forward and backward passes of `rows` into `self.g` (sparse inputs; the centring's
    /// share of the first layer's gradient is added by the caller, once per batch).
    fn backprop(
        &mut self,
        sp: &Sparse,
        ys: &[f64],
        rows: &[usize],
        p: &[f64],
        bias: &[f64],
        at: Offsets,
    ) {
        let h = HIDDEN;
        let Offsets { o_b1, o_w2, o_b2 } = at;
        let (wt, w2, b2) = (&p[..o_b1], &p[o_w2..o_b2], p[o_b2]);
        let (g, z, dz) = (&mut self.g, &mut self.z, &mut self.dz);
        g.iter_mut().for_each(|v| *v = 0.0);
        self.loss = 0.0;
        for &r in rows {
            z.copy_from_slice(bias);
            for (j, u) in sp.row(r) {
                axpy(z, u, &wt[j * h..(j + 1) * h]);
            }
            let mut out = b2;
            for k in 0..h {
                z[k] = z[k].max(0.0);
                out += w2[k] * z[k];
            }
            let e = out - ys[r];
            self.loss += 0.5 * e * e;
            // Backpropagation: output layer, then the hidden layer through ReLU.
            g[o_b2] += e;
            for k in 0..h {
                g[o_w2 + k] += e * z[k];
                dz[k] = if z[k] > 0.0 { e * w2[k] } else { 0.0 };
                g[o_b1 + k] += dz[k];
            }
            for (j, u) in sp.row(r) {
                axpy(&mut g[j * h..(j + 1) * h], u, dz);
            }
        }
    }
}

/// One Adam step's constants: the rates, the batch size `m` and the bias corrections.
struct Adam {
    lr: f64,
    b1: f64,
    b2: f64,
    eps: f64,
    alpha: f64,
    m: f64,
    c1: f64,
    c2: f64,
    at: Offsets,
}

impl Adam {
    /// Updates the parameters `p` (with L2 decay or not) from their gradient and moments: one
    /// branch-free loop, so that it vectorises.
    fn step(&self, decay: bool, p: &mut [f64], g: &[f64], m1: &mut [f64], m2: &mut [f64]) {
        let a = if decay { self.alpha } else { 0.0 };
        let n = p.len().min(g.len()).min(m1.len()).min(m2.len());
        let (p, g, m1, m2) = (&mut p[..n], &g[..n], &mut m1[..n], &mut m2[..n]);
        for i in 0..n {
            let gi = (g[i] + a * p[i]) / self.m;
            m1[i] = self.b1 * m1[i] + (1.0 - self.b1) * gi;
            m2[i] = self.b2 * m2[i] + (1.0 - self.b2) * gi * gi;
            p[i] -= self.lr * (m1[i] / self.c1) / ((m2[i] / self.c2).sqrt() + self.eps);
        }
    }

    /// One step for every parameter: the first layer's weights in two halves, one per core,
    /// the rest (biases and output weights, 201 of them) with the second.
    fn step_all(&self, p: &mut [f64], g: &[f64], m1: &mut [f64], m2: &mut [f64]) {
        let Offsets { o_b1, o_w2, o_b2 } = self.at;
        let mid = o_b1 / 2;
        let (pa, pb) = p.split_at_mut(mid);
        let (ga, gb) = g.split_at(mid);
        let (m1a, m1b) = m1.split_at_mut(mid);
        let (m2a, m2b) = m2.split_at_mut(mid);
        rayon::join(
            || self.step(true, pa, ga, m1a, m2a),
            || {
                let mut start = mid;
                let (mut p, mut g, mut m1, mut m2) = (pb, gb, m1b, m2b);
                for (end, decay) in [(o_b1, true), (o_w2, false), (o_b2, true), (o_b2 + 1, false)] {
                    let k = end - start;
                    let (p0, p1) = std::mem::take(&mut p).split_at_mut(k);
                    let (g0, g1) = g.split_at(k);
                    let (m10, m11) = std::mem::take(&mut m1).split_at_mut(k);
                    let (m20, m21) = std::mem::take(&mut m2).split_at_mut(k);
                    self.step(decay, p0, g0, m10, m20);
                    (p, g, m1, m2) = (p1, g1, m11, m21);
                    start = end;
                }
            },
        );
    }
}

/// A network's first parameters, Glorot-uniform as scikit-learn draws them (the first layer's
/// weights, its biases, the output weights, the output bias), laid out at `at`.
fn initial_params(rng: &mut ChaCha8Rng, d: usize, at: Offsets) -> Vec<f64> {
    let h = HIDDEN;
    let Offsets { o_b1, o_w2, o_b2 } = at;
    // Parameters in one vector: the first layer's weights by input (wt[j·h + k] is input j
    // to unit k, so a non-zero input adds one contiguous row), its biases, the output
    // weights, the output bias.
    let w1 = glorot(rng, d, h, h * d);
    let np = o_b2 + 1;
    let mut p = vec![0.0; np];
    for k in 0..h {
        for j in 0..d {
            p[j * h + k] = w1[k * d + j];
        }
    }
    p[o_b1..o_w2].copy_from_slice(&glorot(rng, d, h, h));
    p[o_w2..o_b2].copy_from_slice(&glorot(rng, h, 1, h));
    p[o_b2] = glorot(rng, h, 1, 1)[0];
    p
}

/// One network's training state: its data, its parameters `p`, Adam's moments and step count,
/// and the buffers of a mini-batch.
struct Training<'a> {
    sp: &'a Sparse,
    /// The standardised targets.
    ys: &'a [f64],
    /// μ/σ per input.
    shift: &'a [f64],
    at: Offsets,
    p: Vec<f64>,
    m1: Vec<f64>,
    m2: Vec<f64>,
    t: i32,
    bias: Vec<f64>,
    halves: [Half; 2],
}

impl Training<'_> {
    /// Trains on one mini-batch `chunk` (gradient, then an Adam step); returns its loss.
    fn batch(&mut self, chunk: &[usize]) -> f64 {
        let h = HIDDEN;
        let (lr, b1, b2, eps, alpha): (f64, f64, f64, f64, f64) = (1e-3, 0.9, 0.999, 1e-8, 1e-4);
        let at = self.at;
        let Offsets { o_b1, o_w2, .. } = at;
        let (sp, ys, shift) = (self.sp, self.ys, self.shift);
        let p = &mut self.p;
        let bias = &mut self.bias;
        // The effective bias b − W·(μ/σ).
        bias.copy_from_slice(&p[o_b1..o_w2]);
        for (j, s) in shift.iter().enumerate() {
            if *s != 0.0 {
                axpy(bias, -s, &p[j * h..(j + 1) * h]);
            }
        }
        // Each half of the batch into its own gradient, on both cores when the other
        // is free (the sum is the same whichever thread ran which half).
        let (first, second) = chunk.split_at(chunk.len() / 2);
        let [ha, hb] = &mut self.halves;
        let (pr, br) = (&p[..], &bias[..]);
        rayon::join(
            || ha.backprop(sp, ys, first, pr, br, at),
            || hb.backprop(sp, ys, second, pr, br, at),
        );
        let loss = ha.loss + hb.loss;
        let g = &mut ha.g;
        for (a, b) in g.iter_mut().zip(&hb.g) {
            *a += b;
        }
        // The centring's share of the first layer's gradient: −(μ/σ)·Σ δ.
        let (gw, gb) = g.split_at_mut(o_b1);
        for (j, s) in shift.iter().enumerate() {
            if *s != 0.0 {
                axpy(&mut gw[j * h..(j + 1) * h], -s, &gb[..h]);
            }
        }
        // Adam, with L2 on the weights (not the biases), as scikit-learn; element-wise,
        // so in two halves on both cores.
        self.t += 1;
        let adam = Adam {
            lr,
            b1,
            b2,
            eps,
            alpha,
            m: chunk.len() as f64,
            c1: 1.0 - b1.powi(self.t),
            c2: 1.0 - b2.powi(self.t),
            at,
        };
        adam.step_all(p, g, &mut self.m1, &mut self.m2);
        loss
    }
}

impl Mlp {
    /// Trains on rows of `x` (n × d, row-major) and targets `y`.
    pub fn fit(x: &[f64], d: usize, y: &[f64], seed: u64) -> Self {
        Self::fit_many(x, d, &[y.to_vec()], seed).remove(0)
    }

    /// One network per target column, in parallel; target `i` is seeded by `seed + i`.
    ///
    /// The inputs are standardised, z = (x − μ)/σ, but the paper's features are mostly zeros
    /// (an absent marker's seven), which standardising makes dense. So the network sees
    /// u = x/σ, sparse, and the centring moves into the first layer:
    /// W·z + b = W·u + (b − W·(μ/σ)). Per mini-batch the effective bias is computed once; the
    /// gradient of W is Σ δ·uᵀ over the batch's non-zeros, less (μ/σ)·Σ δ. This is the same
    /// network and the same gradient as the dense one, at the cost of the non-zeros only.
    pub fn fit_many(x: &[f64], d: usize, ys: &[Vec<f64>], seed: u64) -> Vec<Self> {
        use rayon::prelude::*;
        let (x_mean, x_std) = input_scaling(x, d);
        let sparse = Sparse::new(x, d, &x_std);
        let scale = (&x_mean[..], &x_std[..]);
        ys.par_iter()
            .enumerate()
            .map(|(i, y)| {
                let seed = seed.wrapping_add(i as u64);
                Self::fit_one(&sparse, d, scale, y, seed, MAX_EPOCHS)
            })
            .collect()
    }

    fn fit_one(
        sp: &Sparse,
        d: usize,
        scale: (&[f64], &[f64]),
        y: &[f64],
        seed: u64,
        epochs: usize,
    ) -> Self {
        let (x_mean, x_std) = scale;
        let n = y.len();
        let h = HIDDEN;
        let (y_mean, y_std) = target_scaling(y);
        let ys: Vec<f64> = y.iter().map(|v| (v - y_mean) / y_std).collect();
        // μ/σ per input: what the sparse inputs leave out of the centring.
        let shift: Vec<f64> = (0..d).map(|j| x_mean[j] / x_std[j]).collect();

        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (o_b1, o_w2, o_b2) = (d * h, d * h + h, d * h + 2 * h);
        let at = Offsets { o_b1, o_w2, o_b2 };
        let p = initial_params(&mut rng, d, at);
        let np = o_b2 + 1;
        let mut tr = Training {
            sp,
            ys: &ys,
            shift: &shift,
            at,
            p,
            m1: vec![0.0; np],
            m2: vec![0.0; np],
            t: 0,
            bias: vec![0.0; h],
            halves: [Half::new(np), Half::new(np)],
        };
        let batch = n.clamp(1, 200);
        let mut order: Vec<usize> = (0..n).collect();
        let mut stop = EarlyStop::default();
        let mut trained = 0;
        for _epoch in 0..epochs {
            trained += 1;
            order.shuffle(&mut rng);
            let mut epoch_loss = 0.0;
            for chunk in order.chunks(batch) {
                epoch_loss += tr.batch(chunk);
            }
            if stop.after(epoch_loss / n as f64) {
                break;
            }
        }
        let p = tr.p;
        let mut w1 = vec![0.0; h * d];
        for k in 0..h {
            for j in 0..d {
                w1[k * d + j] = p[j * h + k];
            }
        }
        Mlp {
            n_in: d,
            hidden: h,
            x_mean: x_mean.to_vec(),
            x_std: x_std.to_vec(),
            y_mean,
            y_std,
            w1,
            b1: p[o_b1..o_w2].to_vec(),
            w2: p[o_w2..o_b2].to_vec(),
            b2: p[o_b2],
            epochs: trained,
        }
    }

    /// That the network's parts fit together and take `n_in` inputs (a model file's MLP is
    /// checked before use, so a bad one is an error, not a panic).
    pub fn check(&self, n_in: usize) -> Result<(), MlError> {
        let (d, h) = (self.n_in, self.hidden);
        if d != n_in
            || self.x_mean.len() != d
            || self.x_std.len() != d
            || self.w1.len() != d.saturating_mul(h)
            || self.b1.len() != h
            || self.w2.len() != h
        {
            return Err(MlError::Corrupt(format!(
                "bad MLP: {d} inputs × {h} hidden units with {} / {} / {} / {} / {} values \
                 (the model takes {n_in} features)",
                self.x_mean.len(),
                self.x_std.len(),
                self.w1.len(),
                self.b1.len(),
                self.w2.len()
            )));
        }
        Ok(())
    }

    /// Epochs trained (at most 200).
    pub fn epochs(&self) -> u32 {
        self.epochs
    }

    pub fn predict_one(&self, x: &[f64]) -> f64 {
        self.predict(x)[0]
    }

    /// One prediction per row of `x` (n × n_in). The standardisation is folded into the first
    /// layer once per call, so each row costs its non-zero inputs.
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        let (d, h) = (self.n_in, self.hidden);
        let mut wt = vec![0.0; d * h];
        let mut bias = self.b1.clone();
        for k in 0..h {
            for j in 0..d {
                let w = self.w1[k * d + j] / self.x_std[j];
                wt[j * h + k] = w;
                bias[k] -= w * self.x_mean[j];
            }
        }
        let mut z = vec![0.0; h];
        x.chunks(d.max(1))
            .map(|row| {
                z.copy_from_slice(&bias);
                for (j, v) in row.iter().enumerate() {
                    if *v != 0.0 {
                        axpy(&mut z, *v, &wt[j * h..(j + 1) * h]);
                    }
                }
                let s: f64 = z.iter().zip(&self.w2).map(|(a, w)| a.max(0.0) * w).sum();
                (self.b2 + s) * self.y_std + self.y_mean
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    struct Adam {
        m: Vec<f64>,
        v: Vec<f64>,
        t: i32,
    }

    impl Adam {
        fn new(n: usize) -> Self {
            Self {
                m: vec![0.0; n],
                v: vec![0.0; n],
                t: 0,
            }
        }

        /// One Adam step of every parameter of `net`, from the gradient `grad` of a batch of `m`.
        fn update(&mut self, net: &mut Mlp, grad: &[f64], m: f64) {
            let (hidden, d, n_params) = (net.hidden, net.n_in, grad.len());
            let (lr, b1, b2, eps, alpha): (f64, f64, f64, f64, f64) =
                (1e-3, 0.9, 0.999, 1e-8, 1e-4);
            let adam = self;
            adam.t += 1;
            let (c1, c2) = (1.0 - b1.powi(adam.t), 1.0 - b2.powi(adam.t));
            let mut i = 0;
            let mut update = |p: &mut f64, g: f64, decay: bool| {
                let g = g / m + if decay { alpha * *p / m } else { 0.0 };
                adam.m[i] = b1 * adam.m[i] + (1.0 - b1) * g;
                adam.v[i] = b2 * adam.v[i] + (1.0 - b2) * g * g;
                *p -= lr * (adam.m[i] / c1) / ((adam.v[i] / c2).sqrt() + eps);
                i += 1;
            };
            for (p, g) in net.w1.iter_mut().zip(&grad[..hidden * d]) {
                update(p, *g, true);
            }
            for (p, g) in net
                .b1
                .iter_mut()
                .zip(&grad[hidden * d..hidden * d + hidden])
            {
                update(p, *g, false);
            }
            for (p, g) in net
                .w2
                .iter_mut()
                .zip(&grad[hidden * d + hidden..hidden * d + 2 * hidden])
            {
                update(p, *g, true);
            }
            let gb = grad[n_params - 1];
            update(&mut net.b2, gb, false);
        }
    }

    /// The dense network as first written (standardised inputs, row-major weights): the
    /// reference the sparse training must match.
    fn dense_fit(x: &[f64], d: usize, y: &[f64], seed: u64, epochs: usize) -> Mlp {
        let n = y.len();
        let hidden = 100;
        let (x_mean, x_std) = input_scaling(x, d);
        let (y_mean, y_std) = target_scaling(y);
        let xs: Vec<f64> = (0..n * d)
            .map(|i| (x[i] - x_mean[i % d]) / x_std[i % d])
            .collect();
        let ys: Vec<f64> = y.iter().map(|v| (v - y_mean) / y_std).collect();

        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut net = Mlp {
            n_in: d,
            hidden,
            w1: glorot(&mut rng, d, hidden, hidden * d),
            b1: glorot(&mut rng, d, hidden, hidden),
            w2: glorot(&mut rng, hidden, 1, hidden),
            b2: glorot(&mut rng, hidden, 1, 1)[0],
            x_mean,
            x_std,
            y_mean,
            y_std,
            epochs: epochs as u32,
        };
        let n_params = hidden * d + hidden + hidden + 1;
        let mut adam = Adam::new(n_params);
        let batch = n.clamp(1, 200);
        let mut order: Vec<usize> = (0..n).collect();
        let mut stop = EarlyStop::default();
        let mut h = vec![0.0; hidden];
        let mut grad = vec![0.0; n_params];
        for _epoch in 0..epochs {
            order.shuffle(&mut rng);
            let mut epoch_loss = 0.0;
            for chunk in order.chunks(batch) {
                grad.iter_mut().for_each(|g| *g = 0.0);
                for &r in chunk {
                    let xr = &xs[r * d..(r + 1) * d];
                    for k in 0..hidden {
                        let w = &net.w1[k * d..(k + 1) * d];
                        h[k] = (net.b1[k] + w.iter().zip(xr).map(|(a, b)| a * b).sum::<f64>())
                            .max(0.0);
                    }
                    let out = net.b2 + net.w2.iter().zip(&h).map(|(a, b)| a * b).sum::<f64>();
                    let e = out - ys[r];
                    epoch_loss += 0.5 * e * e;
                    // Backpropagation: output layer, then the hidden layer through ReLU.
                    let (gw1, rest) = grad.split_at_mut(hidden * d);
                    let (gb1, rest) = rest.split_at_mut(hidden);
                    let (gw2, gb2) = rest.split_at_mut(hidden);
                    gb2[0] += e;
                    for k in 0..hidden {
                        gw2[k] += e * h[k];
                        if h[k] > 0.0 {
                            let dk = e * net.w2[k];
                            gb1[k] += dk;
                            for (g, xv) in gw1[k * d..(k + 1) * d].iter_mut().zip(xr) {
                                *g += dk * xv;
                            }
                        }
                    }
                }
                adam.update(&mut net, &grad, chunk.len() as f64);
            }
            if stop.after(epoch_loss / n as f64) {
                break;
            }
        }
        net
    }

    /// Dense predictions with the standardisation as written, z = (x − μ)/σ.
    fn dense_predict(m: &Mlp, x: &[f64]) -> f64 {
        let d = m.n_in;
        let mut out = m.b2;
        for k in 0..m.hidden {
            let mut s = m.b1[k];
            for j in 0..d {
                s += m.w1[k * d + j] * (x[j] - m.x_mean[j]) / m.x_std[j];
            }
            out += m.w2[k] * s.max(0.0);
        }
        out * m.y_std + m.y_mean
    }

    /// Rows like the paper's: blocks of features that are all zero when their marker is absent,
    /// so the means are far from zero and the sparse path's centring matters.
    fn sparse_rows(n: usize, d: usize) -> (Vec<f64>, Vec<f64>) {
        let mut x = vec![0.0; n * d];
        let mut y = vec![0.0; n];
        for r in 0..n {
            for j in 0..d {
                let h = (r * 7919 + j * 104_729) % 1000;
                if (r + j / 3) % 3 != 0 {
                    x[r * d + j] = h as f64 / 250.0 + 1.0;
                }
            }
            y[r] = x[r * d] - 0.5 * x[r * d + 4] + 0.1 * x[r * d + 7] * x[r * d + 1];
        }
        (x, y)
    }

    #[test]
    fn a_network_that_does_not_fit_together_is_an_error() {
        let (x, y) = sparse_rows(40, 9);
        let m = Mlp::fit(&x, 9, &y, 0);
        assert!(m.check(9).is_ok());
        assert!(
            m.check(8)
                .unwrap_err()
                .to_string()
                .contains("takes 8 features")
        );
        let mut bad = m.clone();
        bad.w2.pop();
        assert!(bad.check(9).unwrap_err().to_string().contains("bad MLP"));
    }

    #[test]
    fn sparse_training_is_the_dense_network() {
        let (n, d) = (450, 9);
        let (x, y) = sparse_rows(n, d);
        for epochs in [1, 5] {
            let dense = dense_fit(&x, d, &y, 3, epochs);
            let (x_mean, x_std) = (dense.x_mean.clone(), dense.x_std.clone());
            let sp = Sparse::new(&x, d, &x_std);
            let ours = Mlp::fit_one(&sp, d, (&x_mean, &x_std), &y, 3, epochs);
            let worst = ours
                .w1
                .iter()
                .zip(&dense.w1)
                .chain(ours.w2.iter().zip(&dense.w2))
                .chain(ours.b1.iter().zip(&dense.b1))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "{epochs} epochs: weights differ by {worst}");
            let p = ours.predict(&x);
            for r in 0..n {
                let row = &x[r * d..(r + 1) * d];
                assert!((p[r] - dense_predict(&dense, row)).abs() < 1e-9);
                assert!((p[r] - dense_predict(&ours, row)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn learns_a_smooth_function() {
        let n = 400;
        let x: Vec<f64> = (0..n * 2)
            .map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0)
            .collect();
        let y: Vec<f64> = (0..n)
            .map(|r| 3.0 * x[2 * r] - 2.0 * x[2 * r + 1] * x[2 * r + 1] + 1.0)
            .collect();
        let m = Mlp::fit(&x, 2, &y, 1);
        let err: f64 = (0..n)
            .map(|r| (m.predict_one(&x[2 * r..2 * r + 2]) - y[r]).abs())
            .sum::<f64>()
            / n as f64;
        assert!(err < 0.1, "mean abs error {err}");
    }
}
