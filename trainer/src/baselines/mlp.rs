//! A plain multilayer perceptron for the off-policy baselines: batched forward and its
//! hand-written backward over `faer` matrix products, one flat parameter vector.
//!
//! Architecture invariant: once a [`MlpCache`] has seen its largest batch, forward and
//! backward allocate nothing (buffers are resized within their capacity and `faer`'s
//! products with `Par::Seq` use no heap memory).
//!
//! # Shape legend
//!
//! ```text
//! N   = rows of the batch
//! L   = linear layers (sizes.len() - 1)
//! D_l = width of layer l's input (D_0 = input dim), D_L = output dim
//! ```
//!
//! The parameters hold, layer after layer, `W_l [D_{l+1}, D_l]` (row-major, `[out, in]`
//! as `torch.nn.Linear`) followed by `b_l [D_{l+1}]`. Every hidden layer applies the
//! activation; the last layer is linear (squashing, if any, is the caller's).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use portpilot_protocol::mathf::tanh;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// The hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `max(0, x)` (the SAC and TD3/DDPG reference implementations' choice).
    #[default]
    Relu,
    /// `tanh(x)`, the workspace's branch-free `portpilot_protocol::mathf::tanh`
    /// (absolute error < 3e-7; a libm `tanh` would cost more than the matrix products).
    Tanh,
}

/// How weights are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// `torch.nn.Linear`'s default: weights and biases `U(-1/sqrt(in), 1/sqrt(in))`.
    #[default]
    FanInUniform,
    /// Glorot/Xavier uniform weights `U(-sqrt(6/(in+out)), +)`, zero biases.
    XavierUniform,
}

/// Row-major `out [n, m] (+)= x [n, k] . w^T`, `w [m, k]`.
fn mm_xwt(out: &mut [f32], acc: Accum, x: &[f32], w: &[f32], n: usize, k: usize, m: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, n, m),
        acc,
        MatRef::from_row_major_slice(x, n, k),
        MatRef::from_row_major_slice(w, m, k).transpose(),
        1.0f32,
        Par::Seq,
    );
}

/// Row-major `out [n, k] = d [n, m] . w`, `w [m, k]` (the input gradient of a layer).
fn mm_dw(out: &mut [f32], d: &[f32], w: &[f32], n: usize, m: usize, k: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, n, k),
        Accum::Replace,
        MatRef::from_row_major_slice(d, n, m),
        MatRef::from_row_major_slice(w, m, k),
        1.0f32,
        Par::Seq,
    );
}

/// Row-major `out [m, k] += d^T . x`, `d [n, m]`, `x [n, k]` (a weight gradient).
fn mm_dtx_add(out: &mut [f32], d: &[f32], x: &[f32], n: usize, m: usize, k: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, m, k),
        Accum::Add,
        MatRef::from_row_major_slice(d, n, m).transpose(),
        MatRef::from_row_major_slice(x, n, k),
        1.0f32,
        Par::Seq,
    );
}

/// A fully connected network `sizes[0] -> sizes[1] -> ... -> sizes[L]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Layer widths, input first, output last.
    sizes: Vec<usize>,
    /// Hidden nonlinearity.
    act: Activation,
    /// Every `W_l` then `b_l`, layer after layer.
    params: Vec<f32>,
    /// Start of `W_l` in `params`, per layer; `b_l` follows it.
    offsets: Vec<usize>,
}

/// Per-batch buffers of one [`Mlp`]: every layer's input (for the weight gradients) and
/// two ping-pong gradient buffers.
#[derive(Debug, Clone, Default)]
pub struct MlpCache {
    /// Rows of the latest forward.
    rows: usize,
    /// `x_l [N, D_l]` for `l = 0..=L`: the input, each hidden layer's activation, and
    /// the output.
    xs: Vec<Vec<f32>>,
    /// `d_x [N, max D_l]`, the gradient w.r.t. the current layer's output.
    d_a: Vec<f32>,
    /// `d_x [N, max D_l]`, the gradient w.r.t. the current layer's input.
    d_b: Vec<f32>,
}

impl MlpCache {
    /// Rows of the latest forward.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The latest forward's output, `[N, D_L]`.
    pub fn output(&self) -> &[f32] {
        self.xs.last().map_or(&[], |v| v.as_slice())
    }

    /// The latest forward's input, `[N, D_0]`.
    pub fn input(&self) -> &[f32] {
        self.xs.first().map_or(&[], |v| v.as_slice())
    }

    /// Mutable access to the input buffer `[rows, D_0]` (sized by [`Mlp::prepare`]), so
    /// a caller can assemble an input in place, then run [`Mlp::forward_prepared`].
    pub fn input_mut(&mut self) -> &mut [f32] {
        self.xs.first_mut().map_or(&mut [], |v| v.as_mut_slice())
    }
}

impl Mlp {
    /// A network of layer widths `sizes` (at least input and output), initialised by
    /// `init` from a PCG64 stream seeded with `seed`; when `last_scale` is given, the
    /// last layer's weights and biases are instead `U(-last_scale, last_scale)` (DDPG's
    /// `3e-3` output layer).
    ///
    /// # Panics
    ///
    /// If fewer than two widths are given or one is zero.
    pub fn new(
        sizes: &[usize],
        act: Activation,
        init: Init,
        last_scale: Option<f32>,
        seed: u64,
    ) -> Self {
        assert!(
            sizes.len() >= 2,
            "an MLP needs an input and an output width"
        );
        assert!(sizes.iter().all(|&s| s > 0), "MLP widths must be positive");
        let mut offsets = Vec::with_capacity(sizes.len() - 1);
        let mut n = 0;
        for w in sizes.windows(2) {
            offsets.push(n);
            n += w[0] * w[1] + w[1];
        }
        let mut params = vec![0.0f32; n];
        let mut rng = Pcg64::seed_from_u64(seed);
        let layers = sizes.len() - 1;
        for (l, (w, &off)) in sizes.windows(2).zip(&offsets).enumerate() {
            let (fan_in, fan_out) = (w[0], w[1]);
            let (wl, rest) = params[off..].split_at_mut(fan_in * fan_out);
            let bl = &mut rest[..fan_out];
            let (w_bound, b_bound) = match (last_scale, init) {
                (Some(s), _) if l + 1 == layers => (s, s),
                (_, Init::FanInUniform) => {
                    let b = 1.0 / (fan_in as f32).sqrt();
                    (b, b)
                }
                (_, Init::XavierUniform) => ((6.0 / (fan_in + fan_out) as f32).sqrt(), 0.0),
            };
            for v in wl.iter_mut() {
                *v = rng.random_range(-1.0f32..1.0) * w_bound;
            }
            for v in bl.iter_mut() {
                *v = rng.random_range(-1.0f32..1.0) * b_bound;
            }
        }
        Self {
            sizes: sizes.to_vec(),
            act,
            params,
            offsets,
        }
    }

    /// Layer widths, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The hidden-layer nonlinearity.
    pub fn activation(&self) -> Activation {
        self.act
    }

    /// Input width `D_0`.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width `D_L`.
    pub fn output_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Number of scalars (weights and biases).
    pub fn n_params(&self) -> usize {
        self.params.len()
    }

    /// Every parameter, layer after layer (`W_l` then `b_l`).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// Every parameter, mutable (optimiser steps).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// A cache sized for up to `max_rows` rows (larger batches grow it once).
    pub fn cache(&self, max_rows: usize) -> MlpCache {
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        MlpCache {
            rows: 0,
            xs: self
                .sizes
                .iter()
                .map(|&d| Vec::with_capacity(max_rows * d))
                .collect(),
            d_a: Vec::with_capacity(max_rows * widest),
            d_b: Vec::with_capacity(max_rows * widest),
        }
    }

    /// Sizes `cache` for `rows` rows (within its capacity, without allocating).
    pub fn prepare(&self, cache: &mut MlpCache, rows: usize) {
        if cache.xs.len() != self.sizes.len() {
            *cache = self.cache(rows);
        }
        cache.rows = rows;
        for (x, &d) in cache.xs.iter_mut().zip(&self.sizes) {
            x.resize(rows * d, 0.0);
        }
    }

    /// Forward over `x [rows, D_0]`; returns the output `[rows, D_L]` (also kept in the
    /// cache for [`Mlp::backward`]).
    pub fn forward<'c>(&self, x: &[f32], rows: usize, cache: &'c mut MlpCache) -> &'c [f32] {
        self.prepare(cache, rows);
        cache
            .input_mut()
            .copy_from_slice(&x[..rows * self.input_dim()]);
        self.forward_prepared(cache)
    }

    /// Forward over the input already written into the cache (after [`Mlp::prepare`]).
    pub fn forward_prepared<'c>(&self, cache: &'c mut MlpCache) -> &'c [f32] {
        let n = cache.rows;
        let layers = self.sizes.len() - 1;
        for l in 0..layers {
            let (k, m) = (self.sizes[l], self.sizes[l + 1]);
            let off = self.offsets[l];
            let w = &self.params[off..off + m * k];
            let b = &self.params[off + m * k..off + m * k + m];
            let (head, tail) = cache.xs.split_at_mut(l + 1);
            let x = &head[l];
            let y = &mut tail[0];
            for row in y.chunks_exact_mut(m) {
                row.copy_from_slice(b);
            }
            mm_xwt(y, Accum::Add, x, w, n, k, m);
            if l + 1 < layers {
                match self.act {
                    Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
                    Activation::Tanh => y.iter_mut().for_each(|v| *v = tanh(*v)),
                }
            }
        }
        cache.output()
    }

    /// Backward of the latest forward in `cache`, for the upstream gradient
    /// `d_out [rows, D_L]`. Adds the parameter gradients into `grads` (same layout as
    /// [`Mlp::params`]) when given, and writes the input gradient `[rows, D_0]` into
    /// `d_in` when given. With neither, does nothing.
    pub fn backward(
        &self,
        cache: &mut MlpCache,
        d_out: &[f32],
        mut grads: Option<&mut [f32]>,
        d_in: Option<&mut [f32]>,
    ) {
        if grads.is_none() && d_in.is_none() {
            return;
        }
        let n = cache.rows;
        let layers = self.sizes.len() - 1;
        let out_w = self.output_dim();
        cache.d_a.clear();
        cache.d_a.extend_from_slice(&d_out[..n * out_w]);
        for l in (0..layers).rev() {
            let (k, m) = (self.sizes[l], self.sizes[l + 1]);
            let off = self.offsets[l];
            // cache.d_a holds d_z of layer l ([n, m], after the activation's backward).
            if let Some(g) = grads.as_deref_mut() {
                let (gw, gb) = g[off..off + m * k + m].split_at_mut(m * k);
                mm_dtx_add(gw, &cache.d_a, &cache.xs[l], n, m, k);
                for row in cache.d_a.chunks_exact(m) {
                    gb.iter_mut().zip(row).for_each(|(a, d)| *a += d);
                }
            }
            if l == 0 && d_in.is_none() {
                break;
            }
            let w = &self.params[off..off + m * k];
            cache.d_b.resize(n * k, 0.0);
            mm_dw(&mut cache.d_b, &cache.d_a, w, n, m, k);
            if l > 0 {
                // Through the activation of layer l - 1, whose output is x_l.
                let x = &cache.xs[l];
                match self.act {
                    Activation::Relu => cache
                        .d_b
                        .iter_mut()
                        .zip(x)
                        .for_each(|(d, &y)| *d = if y > 0.0 { *d } else { 0.0 }),
                    Activation::Tanh => cache
                        .d_b
                        .iter_mut()
                        .zip(x)
                        .for_each(|(d, &y)| *d *= 1.0 - y * y),
                }
            }
            std::mem::swap(&mut cache.d_a, &mut cache.d_b);
        }
        if let Some(d) = d_in {
            // After the last swap, d_a holds the gradient w.r.t. the input.
            let k = self.input_dim();
            d[..n * k].copy_from_slice(&cache.d_a[..n * k]);
        }
    }

    /// Polyak averaging towards `src`: `p = (1 - tau) p + tau p_src`.
    ///
    /// # Panics
    ///
    /// If the two networks differ in shape.
    pub fn polyak_from(&mut self, src: &Mlp, tau: f32) {
        assert_eq!(
            self.sizes, src.sizes,
            "Polyak averaging between different shapes"
        );
        self.params
            .iter_mut()
            .zip(&src.params)
            .for_each(|(p, &s)| *p += tau * (s - *p));
    }
}
