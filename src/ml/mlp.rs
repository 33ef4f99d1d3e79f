//! A multilayer-perceptron regressor with scikit-learn's `MLPRegressor` defaults: one hidden layer
//! of 100 ReLU units, Adam (lr 1e-3, β 0.9/0.999, ε 1e-8), L2 α = 1e-4, mini-batches of
//! min(200, n), up to 200 epochs, stopping after 10 epochs without a 1e-4 improvement of the
//! training loss; inputs standardised (as the issue asks), the target standardised too (so that
//! θ in degrees trains as well as x in metres).
//!
//! Written here: smartcore has no MLP, and the candidates (candle, a tiny unmaintained crate) are
//! either heavy or not maintained; this is ~150 lines of plain Rust.

// Numeric loops over parallel arrays read better indexed.
#![allow(clippy::needless_range_loop)]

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
}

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
}

impl Mlp {
    /// Trains on rows of `x` (n × d, row-major) and targets `y`.
    pub fn fit(x: &[f64], d: usize, y: &[f64], seed: u64) -> Self {
        let n = y.len();
        let hidden = 100;
        let (mut x_mean, mut x_std) = (vec![0.0; d], vec![0.0; d]);
        for r in 0..n {
            for j in 0..d {
                x_mean[j] += x[r * d + j] / n as f64;
            }
        }
        for r in 0..n {
            for j in 0..d {
                x_std[j] += (x[r * d + j] - x_mean[j]).powi(2) / n as f64;
            }
        }
        for s in &mut x_std {
            *s = if *s > 1e-24 { s.sqrt() } else { 1.0 };
        }
        let y_mean = y.iter().sum::<f64>() / n as f64;
        let y_std = (y.iter().map(|v| (v - y_mean).powi(2)).sum::<f64>() / n as f64)
            .sqrt()
            .max(1e-12);
        let xs: Vec<f64> = (0..n * d)
            .map(|i| (x[i] - x_mean[i % d]) / x_std[i % d])
            .collect();
        let ys: Vec<f64> = y.iter().map(|v| (v - y_mean) / y_std).collect();

        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Glorot-uniform initialisation, as scikit-learn.
        let init = |rng: &mut ChaCha8Rng, fan_in: usize, fan_out: usize, len: usize| {
            let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
            let u = Uniform::new(-limit, limit)
                .unwrap_or_else(|_| Uniform::new(-1e-3, 1e-3).expect("valid range"));
            (0..len).map(|_| u.sample(rng)).collect::<Vec<f64>>()
        };
        let mut net = Mlp {
            n_in: d,
            hidden,
            w1: init(&mut rng, d, hidden, hidden * d),
            b1: init(&mut rng, d, hidden, hidden),
            w2: init(&mut rng, hidden, 1, hidden),
            b2: init(&mut rng, hidden, 1, 1)[0],
            x_mean,
            x_std,
            y_mean,
            y_std,
        };
        let n_params = hidden * d + hidden + hidden + 1;
        let mut adam = Adam::new(n_params);
        let (lr, b1, b2, eps, alpha): (f64, f64, f64, f64, f64) = (1e-3, 0.9, 0.999, 1e-8, 1e-4);
        let batch = n.clamp(1, 200);
        let mut order: Vec<usize> = (0..n).collect();
        let (mut best, mut stale) = (f64::INFINITY, 0);
        let mut h = vec![0.0; hidden];
        let mut grad = vec![0.0; n_params];
        for _epoch in 0..200 {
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
                let m = chunk.len() as f64;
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
            let loss = epoch_loss / n as f64;
            if loss > best - 1e-4 {
                stale += 1;
                if stale >= 10 {
                    break;
                }
            } else {
                stale = 0;
            }
            best = best.min(loss);
        }
        net
    }

    pub fn predict_one(&self, x: &[f64]) -> f64 {
        let d = self.n_in;
        let mut out = self.b2;
        for k in 0..self.hidden {
            let w = &self.w1[k * d..(k + 1) * d];
            let mut s = self.b1[k];
            for j in 0..d {
                s += w[j] * (x[j] - self.x_mean[j]) / self.x_std[j];
            }
            out += self.w2[k] * s.max(0.0);
        }
        out * self.y_std + self.y_mean
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
