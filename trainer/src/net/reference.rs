//! An independent f64 forward of the network, written as naive loops straight from the
//! `portpilot_protocol::policy` module doc, one sequence and one step at a time. Used
//! only by tests: as the truth for the f32 kernels and, through central finite
//! differences, for their gradients.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas on purpose

use super::arena::{Layout, TensorId};

/// A minibatch in f64 (same shapes as `Sequences`).
pub struct RefInput {
    pub t: usize,
    pub b: usize,
    /// `[T, B, I0]`.
    pub obs: Vec<f64>,
    /// `[T, B]`.
    pub first: Vec<bool>,
    /// `[B, H]`.
    pub h0: Vec<f64>,
    /// `[B, H]`.
    pub c0: Vec<f64>,
}

/// Outputs of the reference forward.
pub struct RefOutput {
    /// `[T, B, A]`.
    pub mean: Vec<f64>,
    /// `[T, B]`.
    pub value: Vec<f64>,
    /// `[B, H]`.
    pub h_last: Vec<f64>,
    /// `[B, H]`.
    pub c_last: Vec<f64>,
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `y[o] = sum_k W[o][k] x[k] + b[o]`, `W` `[out, in]` row-major.
fn affine(w: &[f64], b: &[f64], x: &[f64]) -> Vec<f64> {
    let out = b.len();
    let inp = x.len();
    let mut y = vec![0.0; out];
    for o in 0..out {
        let mut s = b[o];
        for k in 0..inp {
            s += w[o * inp + k] * x[k];
        }
        y[o] = s;
    }
    y
}

/// The network over `input`, parameters `p` (a whole arena, f64) in `layout`.
pub fn forward(layout: &Layout, p: &[f64], input: &RefInput) -> RefOutput {
    let d = layout.dims();
    let w = |id: TensorId| &p[layout.range(id)];
    let (t, b, hd) = (input.t, input.b, d.h);
    let mut mean = vec![0.0; t * b * d.a];
    let mut value = vec![0.0; t * b];
    let mut h_last = vec![0.0; b * hd];
    let mut c_last = vec![0.0; b * hd];
    for bi in 0..b {
        let mut h = input.h0[bi * hd..(bi + 1) * hd].to_vec();
        let mut c = input.c0[bi * hd..(bi + 1) * hd].to_vec();
        for s in 0..t {
            let n = s * b + bi;
            if input.first[n] {
                h = vec![0.0; hd];
                c = vec![0.0; hd];
            }
            let x = &input.obs[n * d.i0..(n + 1) * d.i0];
            let e = if d.e > 0 {
                affine(w(TensorId::EncoderWeight), w(TensorId::EncoderBias), x)
                    .into_iter()
                    .map(f64::tanh)
                    .collect()
            } else {
                x.to_vec()
            };
            // z = W_ih e + W_hh h + b, gates i, f, g, o.
            let zx = affine(w(TensorId::LstmWeightIh), w(TensorId::LstmBias), &e);
            let zero = vec![0.0; 4 * hd];
            let zh = affine(w(TensorId::LstmWeightHh), &zero, &h);
            let mut c_new = vec![0.0; hd];
            let mut h_new = vec![0.0; hd];
            for j in 0..hd {
                let z = |gate: usize| zx[gate * hd + j] + zh[gate * hd + j];
                let i = sigmoid(z(0));
                let f = sigmoid(z(1));
                let g = z(2).tanh();
                let o = sigmoid(z(3));
                c_new[j] = f * c[j] + i * g;
                h_new[j] = o * c_new[j].tanh();
            }
            h = h_new;
            c = c_new;
            let y1: Vec<f64> = affine(w(TensorId::Fc1Weight), w(TensorId::Fc1Bias), &h)
                .into_iter()
                .map(f64::tanh)
                .collect();
            let y2: Vec<f64> = affine(w(TensorId::Fc2Weight), w(TensorId::Fc2Bias), &y1)
                .into_iter()
                .map(f64::tanh)
                .collect();
            let mu = affine(
                w(TensorId::ActorMeanWeight),
                w(TensorId::ActorMeanBias),
                &y2,
            );
            let v = affine(w(TensorId::CriticWeight), w(TensorId::CriticBias), &y2);
            mean[n * d.a..(n + 1) * d.a].copy_from_slice(&mu);
            value[n] = v[0];
        }
        h_last[bi * hd..(bi + 1) * hd].copy_from_slice(&h);
        c_last[bi * hd..(bi + 1) * hd].copy_from_slice(&c);
    }
    RefOutput {
        mean,
        value,
        h_last,
        c_last,
    }
}
