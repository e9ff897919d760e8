//! The batched kernels: `forward` / `backward` over a minibatch of whole sequences, and
//! the single-step rollout kernel, sharing every layer function so that a step is
//! exactly the `T = 1` forward.
//!
//! Architecture invariant: after a [`Cache`] or [`StepWorkspace`] has been sized once,
//! forward, backward and step allocate nothing (the buffers are resized in place and
//! `faer`'s products with `Par::Seq` use no heap memory; `tests/alloc.rs` checks it).

use super::Dims;
use super::act::{sigmoid, tanh};
use super::arena::{Grads, Params};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

// ---------------------------------------------------------------------------------------
// Products. All operands are row-major slices.

/// `out [n, m] (+)= a [n, k] . w^T`, `w [m, k]` (a layer: rows times `W^T`).
fn mm_abt(out: &mut [f32], acc: Accum, a: &[f32], w: &[f32], n: usize, k: usize, m: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, n, m),
        acc,
        MatRef::from_row_major_slice(a, n, k),
        MatRef::from_row_major_slice(w, m, k).transpose(),
        1.0f32,
        Par::Seq,
    );
}

/// `out [n, m] (+)= a [n, k] . w`, `w [k, m]` (an input gradient: `d_Z . W`).
fn mm_ab(out: &mut [f32], acc: Accum, a: &[f32], w: &[f32], n: usize, k: usize, m: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, n, m),
        acc,
        MatRef::from_row_major_slice(a, n, k),
        MatRef::from_row_major_slice(w, k, m),
        1.0f32,
        Par::Seq,
    );
}

/// `out [m, k] += d^T . x`, `d [n, m]`, `x [n, k]` (a weight gradient over all rows).
fn mm_atb_add(out: &mut [f32], d: &[f32], x: &[f32], n: usize, m: usize, k: usize) {
    matmul(
        MatMut::from_row_major_slice_mut(out, m, k),
        Accum::Add,
        MatRef::from_row_major_slice(d, n, m).transpose(),
        MatRef::from_row_major_slice(x, n, k),
        1.0f32,
        Par::Seq,
    );
}

/// Every row of `out` (width `bias.len()`) set to `bias`.
fn fill_rows(out: &mut [f32], bias: &[f32]) {
    for row in out.chunks_exact_mut(bias.len()) {
        row.copy_from_slice(bias);
    }
}

/// `acc [m] += column sums of d [n, m]` (a bias gradient).
fn add_col_sums(acc: &mut [f32], d: &[f32]) {
    for row in d.chunks_exact(acc.len()) {
        acc.iter_mut().zip(row).for_each(|(a, x)| *a += x);
    }
}

/// `out = x . W^T + b` over `n` rows.
fn linear_forward(out: &mut [f32], x: &[f32], w: &[f32], b: &[f32], n: usize, k: usize) {
    fill_rows(out, b);
    mm_abt(out, Accum::Add, x, w, n, k, b.len());
}

fn tanh_inplace(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = tanh(*v));
}

fn sigmoid_inplace(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = sigmoid(*v));
}

/// `d *= 1 - y^2`: through `y = tanh(z)`, from `d_y` to `d_z`.
fn tanh_backward_inplace(d: &mut [f32], y: &[f32]) {
    d.iter_mut().zip(y).for_each(|(d, y)| *d *= 1.0 - y * y);
}

// ---------------------------------------------------------------------------------------
// LSTM cell, element-wise part.

/// One step of the cell over the rows of a time step.
///
/// `gates [R, G]`: pre-activations `z = W_ih e + W_hh h + b` in, activations
/// `i, f, g, o` out. `c_prev [R, H]` in; `c`, `tanh_c`, `h` `[R, H]` out.
fn cell_forward(
    gates: &mut [f32],
    c_prev: &[f32],
    c: &mut [f32],
    tanh_c: &mut [f32],
    h: &mut [f32],
    hd: usize,
) {
    let rows = gates
        .chunks_exact_mut(4 * hd)
        .zip(c_prev.chunks_exact(hd))
        .zip(c.chunks_exact_mut(hd))
        .zip(tanh_c.chunks_exact_mut(hd))
        .zip(h.chunks_exact_mut(hd));
    // Simple passes over contiguous slices, each of which the compiler vectorises.
    for ((((z, cp), c), tc), h) in rows {
        let (zi, rest) = z.split_at_mut(hd);
        let (zf, rest) = rest.split_at_mut(hd);
        let (zg, zo) = rest.split_at_mut(hd);
        sigmoid_inplace(zi);
        sigmoid_inplace(zf);
        tanh_inplace(zg);
        sigmoid_inplace(zo);
        for ((((c, &cp), &i), &f), &g) in c.iter_mut().zip(cp).zip(&*zi).zip(&*zf).zip(&*zg) {
            *c = f * cp + i * g;
        }
        for (tc, &c) in tc.iter_mut().zip(&*c) {
            *tc = tanh(c);
        }
        for ((h, &tc), &o) in h.iter_mut().zip(&*tc).zip(&*zo) {
            *h = o * tc;
        }
    }
}

/// Backward of [`cell_forward`] for one row (`H` = `d_c.len()`).
///
/// In: `gates [G]` (activations), `tanh_c`, `c_prev`, `d_h_out` (from the heads),
/// `d_h_next` (from step `t + 1`), all `[H]`; `d_c [H]` holds `d c_t` from step `t + 1`
/// and is overwritten with `d c_{t-1}` (before the reset mask).
/// Out: `d_z [G]`, the gradient w.r.t. the gate pre-activations.
fn cell_backward(
    gates: &[f32],
    tanh_c: &[f32],
    c_prev: &[f32],
    d_h_out: &[f32],
    d_h_next: &[f32],
    d_c: &mut [f32],
    d_z: &mut [f32],
) {
    let hd = d_c.len();
    let (tc, cp, dho, dhn) = (
        &tanh_c[..hd],
        &c_prev[..hd],
        &d_h_out[..hd],
        &d_h_next[..hd],
    );
    let (ai, rest) = gates[..4 * hd].split_at(hd);
    let (af, rest) = rest.split_at(hd);
    let (ag, ao) = rest.split_at(hd);
    let (dzi, rest) = d_z[..4 * hd].split_at_mut(hd);
    let (dzf, rest) = rest.split_at_mut(hd);
    let (dzg, dzo) = rest.split_at_mut(hd);
    for j in 0..hd {
        let (i, f, g, o) = (ai[j], af[j], ag[j], ao[j]);
        let dh = dho[j] + dhn[j];
        let dcj = d_c[j] + dh * o * (1.0 - tc[j] * tc[j]);
        dzi[j] = dcj * g * i * (1.0 - i);
        dzf[j] = dcj * cp[j] * f * (1.0 - f);
        dzg[j] = dcj * i * (1.0 - g * g);
        dzo[j] = dh * tc[j] * o * (1.0 - o);
        d_c[j] = dcj * f;
    }
}

// ---------------------------------------------------------------------------------------
// Layers shared by the batched forward and the single step.

/// Encoder (if any) and input projection over `n` rows: `enc [n, E] = tanh(W_enc x + b_enc)`,
/// `gates [n, G] = W_ih e + b`, `e = enc` or `x`.
fn input_forward(p: &Params, x: &[f32], enc: &mut [f32], gates: &mut [f32], n: usize) {
    let d = p.dims();
    let w = p.views();
    if d.e > 0 {
        linear_forward(enc, x, w.w_enc, w.b_enc, n, d.i0);
        tanh_inplace(enc);
        linear_forward(gates, enc, w.w_ih, w.b_lstm, n, d.i);
    } else {
        linear_forward(gates, x, w.w_ih, w.b_lstm, n, d.i);
    }
}

/// `gates [r, G] += h_prev [r, H] . W_hh^T`, then the cell.
fn recurrent_forward(
    p: &Params,
    gates: &mut [f32],
    h_prev: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    tanh_c: &mut [f32],
    h: &mut [f32],
) {
    let d = p.dims();
    let r = h_prev.len() / d.h;
    mm_abt(gates, Accum::Add, h_prev, p.views().w_hh, r, d.h, d.g);
    cell_forward(gates, c_prev, c, tanh_c, h, d.h);
}

/// The fully connected layers and both heads over `n` rows.
fn heads_forward(
    p: &Params,
    h: &[f32],
    y1: &mut [f32],
    y2: &mut [f32],
    mean: &mut [f32],
    value: &mut [f32],
) {
    let d = p.dims();
    let w = p.views();
    let n = h.len() / d.h;
    linear_forward(y1, h, w.w_fc1, w.b_fc1, n, d.h);
    tanh_inplace(y1);
    linear_forward(y2, y1, w.w_fc2, w.b_fc2, n, d.f1);
    tanh_inplace(y2);
    linear_forward(mean, y2, w.w_mu, w.b_mu, n, d.f2);
    linear_forward(value, y2, w.w_v, w.b_v, n, d.f2);
}

// ---------------------------------------------------------------------------------------
// Batched forward / backward.

/// A minibatch of whole sequences, time-major.
#[derive(Debug, Clone, Copy)]
pub struct Sequences<'a> {
    /// Time steps `T`.
    pub t: usize,
    /// Sequences `B`.
    pub b: usize,
    /// Observations `[T, B, I0]`.
    pub obs: &'a [f32],
    /// `[T, B]`: `obs[t, b]` starts a new episode, so `(h, c)` is reset to zero before
    /// this step (CleanRL's `(1 - done)` mask). No gradient flows across a reset.
    pub first: &'a [bool],
    /// Hidden state entering step 0, `[B, H]`.
    pub h0: &'a [f32],
    /// Cell state entering step 0, `[B, H]`.
    pub c0: &'a [f32],
}

/// What a forward pass returns (borrowed from its [`Cache`]).
#[derive(Debug, Clone, Copy)]
pub struct Outputs<'a> {
    /// Gaussian means `[T, B, A]`.
    pub mean: &'a [f32],
    /// Values `[T, B]`.
    pub value: &'a [f32],
    /// Hidden state after the last step, `h_T` `[B, H]`.
    pub h_last: &'a [f32],
    /// Cell state after the last step, `c_T` `[B, H]`.
    pub c_last: &'a [f32],
}

/// Gradients w.r.t. the initial state (borrowed from the [`Cache`]); zero for a sequence
/// whose step 0 is a reset.
#[derive(Debug, Clone, Copy)]
pub struct StateGrads<'a> {
    /// `d h0` `[B, H]`.
    pub d_h0: &'a [f32],
    /// `d c0` `[B, H]`.
    pub d_c0: &'a [f32],
}

/// Activations of a forward pass kept for its backward, and the backward's workspace.
/// Sized on first use; reused afterwards without allocating (for the same or smaller
/// `T * B`).
#[derive(Debug, Clone)]
pub struct Cache {
    dims: Dims,
    t: usize,
    b: usize,
    /// `[T, B, I0]` observations.
    x: Vec<f32>,
    /// `[T, B]` reset flags.
    first: Vec<bool>,
    /// `[T, B, E]` encoder output `tanh(W_enc x + b_enc)` (empty without an encoder).
    enc: Vec<f32>,
    /// `[T, B, G]` gate activations `i, f, g, o`.
    gates: Vec<f32>,
    /// `[T, B, H]` hidden state entering each step, after the reset mask.
    h_prev: Vec<f32>,
    /// `[T, B, H]` cell state entering each step, after the reset mask.
    c_prev: Vec<f32>,
    /// `[T, B, H]` cell state after each step.
    c: Vec<f32>,
    /// `[T, B, H]` `tanh(c)`.
    tanh_c: Vec<f32>,
    /// `[T, B, H]` hidden state after each step (input of `fc1`).
    h: Vec<f32>,
    /// `[T, B, F1]` `fc1` output.
    y1: Vec<f32>,
    /// `[T, B, F2]` `fc2` output.
    y2: Vec<f32>,
    /// `[T, B, A]` means.
    mean: Vec<f32>,
    /// `[T, B]` values.
    value: Vec<f32>,
    /// `[T, B, F2]` gradient at `fc2`'s output, then its pre-activation.
    d_y2: Vec<f32>,
    /// `[T, B, F1]` gradient at `fc1`'s output, then its pre-activation.
    d_y1: Vec<f32>,
    /// `[T, B, H]` gradient at `h` from the heads.
    d_h: Vec<f32>,
    /// `[T, B, G]` gradient at the gate pre-activations.
    d_z: Vec<f32>,
    /// `[T, B, E]` gradient at the encoder output, then its pre-activation.
    d_enc: Vec<f32>,
    /// `[B, H]` gradient at the hidden state entering the current step.
    d_h_next: Vec<f32>,
    /// `[B, H]` gradient at the cell state entering the current step.
    d_c_next: Vec<f32>,
    /// `[B, H]` scratch: `d_z_t . W_hh` before the reset mask.
    d_h_tmp: Vec<f32>,
}

fn size(v: &mut Vec<f32>, n: usize) {
    v.resize(n, 0.0);
}

impl Cache {
    /// An empty cache for networks of these dimensions.
    pub fn new(dims: Dims) -> Self {
        Self {
            dims,
            t: 0,
            b: 0,
            x: Vec::new(),
            first: Vec::new(),
            enc: Vec::new(),
            gates: Vec::new(),
            h_prev: Vec::new(),
            c_prev: Vec::new(),
            c: Vec::new(),
            tanh_c: Vec::new(),
            h: Vec::new(),
            y1: Vec::new(),
            y2: Vec::new(),
            mean: Vec::new(),
            value: Vec::new(),
            d_y2: Vec::new(),
            d_y1: Vec::new(),
            d_h: Vec::new(),
            d_z: Vec::new(),
            d_enc: Vec::new(),
            d_h_next: Vec::new(),
            d_c_next: Vec::new(),
            d_h_tmp: Vec::new(),
        }
    }

    /// A cache already sized for `t * b` rows.
    pub fn with_capacity(dims: Dims, t: usize, b: usize) -> Self {
        let mut c = Self::new(dims);
        c.resize(t, b);
        c
    }

    fn resize(&mut self, t: usize, b: usize) {
        let d = self.dims;
        let n = t * b;
        self.t = t;
        self.b = b;
        size(&mut self.x, n * d.i0);
        self.first.resize(n, false);
        size(&mut self.enc, n * d.e);
        size(&mut self.gates, n * d.g);
        for v in [
            &mut self.h_prev,
            &mut self.c_prev,
            &mut self.c,
            &mut self.tanh_c,
            &mut self.h,
            &mut self.d_h,
        ] {
            size(v, n * d.h);
        }
        size(&mut self.y1, n * d.f1);
        size(&mut self.y2, n * d.f2);
        size(&mut self.mean, n * d.a);
        size(&mut self.value, n);
        size(&mut self.d_y2, n * d.f2);
        size(&mut self.d_y1, n * d.f1);
        size(&mut self.d_z, n * d.g);
        size(&mut self.d_enc, n * d.e);
        for v in [&mut self.d_h_next, &mut self.d_c_next, &mut self.d_h_tmp] {
            size(v, b * d.h);
        }
    }

    /// Steps `T` of the last forward.
    pub fn t(&self) -> usize {
        self.t
    }

    /// Sequences `B` of the last forward.
    pub fn b(&self) -> usize {
        self.b
    }

    /// Gradients w.r.t. the initial state of the last [`backward`].
    pub fn state_grads(&self) -> StateGrads<'_> {
        StateGrads {
            d_h0: &self.d_h_next,
            d_c0: &self.d_c_next,
        }
    }

    /// The last forward's outputs.
    pub fn outputs(&self) -> Outputs<'_> {
        let hb = self.b * self.dims.h;
        let n = self.t * hb;
        Outputs {
            mean: &self.mean,
            value: &self.value,
            h_last: &self.h[n - hb..n],
            c_last: &self.c[n - hb..n],
        }
    }
}

/// Forward over a minibatch of whole sequences, keeping in `cache` what [`backward`]
/// needs.
///
/// The encoder and the input projection `W_ih e` run as one product each over all
/// `T * B` rows; the recurrence is one `[B, H] x [H, G]` product per step; the fully
/// connected layers and heads again one product each over all rows.
///
/// # Panics
///
/// If a slice's length does not match `T`, `B` and the dimensions, or `T * B = 0`.
pub fn forward<'c>(p: &Params, seq: &Sequences<'_>, cache: &'c mut Cache) -> Outputs<'c> {
    let d = p.dims();
    assert_eq!(cache.dims, d, "cache built for other dimensions");
    let (t, b) = (seq.t, seq.b);
    let n = t * b;
    assert!(n > 0, "empty minibatch");
    assert_eq!(seq.obs.len(), n * d.i0, "obs is not [T, B, I0]");
    assert_eq!(seq.first.len(), n, "first is not [T, B]");
    assert_eq!(seq.h0.len(), b * d.h, "h0 is not [B, H]");
    assert_eq!(seq.c0.len(), b * d.h, "c0 is not [B, H]");
    cache.resize(t, b);
    let cc = &mut *cache;
    cc.x.copy_from_slice(seq.obs);
    cc.first.copy_from_slice(seq.first);

    input_forward(p, &cc.x, &mut cc.enc, &mut cc.gates, n);

    let (bh, bg) = (b * d.h, b * d.g);
    for s in 0..t {
        let rows = s * bh..(s + 1) * bh;
        // (h, c) entering step s: the previous step's, or the initial state, zeroed
        // where this step starts an episode.
        {
            let (done_h, _) = cc.h.split_at(s * bh);
            let (done_c, _) = cc.c.split_at(s * bh);
            let (src_h, src_c) = if s == 0 {
                (seq.h0, seq.c0)
            } else {
                (&done_h[(s - 1) * bh..], &done_c[(s - 1) * bh..])
            };
            let hp = &mut cc.h_prev[rows.clone()];
            let cp = &mut cc.c_prev[rows.clone()];
            let first = &cc.first[s * b..(s + 1) * b];
            for (k, &reset) in first.iter().enumerate() {
                let r = k * d.h..(k + 1) * d.h;
                if reset {
                    hp[r.clone()].fill(0.0);
                    cp[r].fill(0.0);
                } else {
                    hp[r.clone()].copy_from_slice(&src_h[r.clone()]);
                    cp[r.clone()].copy_from_slice(&src_c[r]);
                }
            }
        }
        recurrent_forward(
            p,
            &mut cc.gates[s * bg..(s + 1) * bg],
            &cc.h_prev[rows.clone()],
            &cc.c_prev[rows.clone()],
            &mut cc.c[rows.clone()],
            &mut cc.tanh_c[rows.clone()],
            &mut cc.h[rows],
        );
    }

    heads_forward(
        p,
        &cc.h,
        &mut cc.y1,
        &mut cc.y2,
        &mut cc.mean,
        &mut cc.value,
    );
    cache.outputs()
}

/// Backward through the last [`forward`] held in `cache` (BPTT over the whole sequence;
/// no gradient crosses a reset), given the loss's gradients w.r.t. the outputs.
/// **Adds** the parameter gradients into `grads` (zero it first for a fresh minibatch)
/// and returns the gradients w.r.t. `h0` and `c0`.
///
/// `d_mean [T, B, A]`, `d_value [T, B]`, `d_log_std [A]` (the loss's direct dependence
/// on `log_std`, which the network passes through unchanged).
///
/// Weight gradients are one product per layer over all `T * B` rows after the sweep.
///
/// # Panics
///
/// If a slice's length does not match the cached forward, or `grads` belongs to other
/// dimensions.
pub fn backward<'c>(
    p: &Params,
    cache: &'c mut Cache,
    d_mean: &[f32],
    d_value: &[f32],
    d_log_std: &[f32],
    grads: &mut Grads,
) -> StateGrads<'c> {
    let d = p.dims();
    assert_eq!(cache.dims, d, "cache built for other dimensions");
    assert_eq!(grads.dims(), d, "gradient arena of other dimensions");
    let (t, b) = (cache.t, cache.b);
    let n = t * b;
    assert!(n > 0, "backward before forward");
    assert_eq!(d_mean.len(), n * d.a, "d_mean is not [T, B, A]");
    assert_eq!(d_value.len(), n, "d_value is not [T, B]");
    assert_eq!(d_log_std.len(), d.a, "d_log_std is not [A]");
    let w = p.views();
    let g = grads.views_mut();
    let cc = &mut *cache;

    g.log_std
        .iter_mut()
        .zip(d_log_std)
        .for_each(|(a, x)| *a += x);

    // Heads: mean = y2 W_mu^T + b_mu, value = y2 W_v^T + b_v.
    mm_atb_add(g.w_mu, d_mean, &cc.y2, n, d.a, d.f2);
    add_col_sums(g.b_mu, d_mean);
    mm_atb_add(g.w_v, d_value, &cc.y2, n, 1, d.f2);
    add_col_sums(g.b_v, d_value);
    mm_ab(&mut cc.d_y2, Accum::Replace, d_mean, w.w_mu, n, d.a, d.f2);
    mm_ab(&mut cc.d_y2, Accum::Add, d_value, w.w_v, n, 1, d.f2);

    // fc2: y2 = tanh(y1 W_fc2^T + b_fc2).
    tanh_backward_inplace(&mut cc.d_y2, &cc.y2);
    mm_atb_add(g.w_fc2, &cc.d_y2, &cc.y1, n, d.f2, d.f1);
    add_col_sums(g.b_fc2, &cc.d_y2);
    mm_ab(
        &mut cc.d_y1,
        Accum::Replace,
        &cc.d_y2,
        w.w_fc2,
        n,
        d.f2,
        d.f1,
    );

    // fc1: y1 = tanh(h W_fc1^T + b_fc1).
    tanh_backward_inplace(&mut cc.d_y1, &cc.y1);
    mm_atb_add(g.w_fc1, &cc.d_y1, &cc.h, n, d.f1, d.h);
    add_col_sums(g.b_fc1, &cc.d_y1);
    mm_ab(&mut cc.d_h, Accum::Replace, &cc.d_y1, w.w_fc1, n, d.f1, d.h);

    // BPTT, last step first. d_h_next / d_c_next: gradient at the state entering step
    // s + 1, already masked by that step's resets.
    cc.d_h_next.fill(0.0);
    cc.d_c_next.fill(0.0);
    let (bh, bg) = (b * d.h, b * d.g);
    for s in (0..t).rev() {
        let rows = s * bh..(s + 1) * bh;
        let grows = s * bg..(s + 1) * bg;
        let per_row = cc.gates[grows.clone()]
            .chunks_exact(d.g)
            .zip(cc.d_z[grows.clone()].chunks_exact_mut(d.g))
            .zip(cc.tanh_c[rows.clone()].chunks_exact(d.h))
            .zip(cc.c_prev[rows.clone()].chunks_exact(d.h))
            .zip(cc.d_h[rows].chunks_exact(d.h))
            .zip(cc.d_h_next.chunks_exact(d.h))
            .zip(cc.d_c_next.chunks_exact_mut(d.h));
        for ((((((a, dz), tc), cp), dho), dhn), dc) in per_row {
            cell_backward(a, tc, cp, dho, dhn, dc, dz);
        }
        mm_ab(
            &mut cc.d_h_tmp,
            Accum::Replace,
            &cc.d_z[grows],
            w.w_hh,
            b,
            d.g,
            d.h,
        );
        let first = &cc.first[s * b..(s + 1) * b];
        for (k, &reset) in first.iter().enumerate() {
            let r = k * d.h..(k + 1) * d.h;
            if reset {
                cc.d_h_next[r.clone()].fill(0.0);
                cc.d_c_next[r].fill(0.0);
            } else {
                cc.d_h_next[r.clone()].copy_from_slice(&cc.d_h_tmp[r]);
            }
        }
    }

    // LSTM weights, one product each over all rows.
    let inp: &[f32] = if d.e > 0 { &cc.enc } else { &cc.x };
    mm_atb_add(g.w_ih, &cc.d_z, inp, n, d.g, d.i);
    mm_atb_add(g.w_hh, &cc.d_z, &cc.h_prev, n, d.g, d.h);
    add_col_sums(g.b_lstm, &cc.d_z);

    // Encoder: enc = tanh(x W_enc^T + b_enc).
    if d.e > 0 {
        mm_ab(&mut cc.d_enc, Accum::Replace, &cc.d_z, w.w_ih, n, d.g, d.i);
        tanh_backward_inplace(&mut cc.d_enc, &cc.enc);
        mm_atb_add(g.w_enc, &cc.d_enc, &cc.x, n, d.e, d.i0);
        add_col_sums(g.b_enc, &cc.d_enc);
    }

    StateGrads {
        d_h0: &cache.d_h_next,
        d_c0: &cache.d_c_next,
    }
}

// ---------------------------------------------------------------------------------------
// Rollout step.

/// Zeroes the state of every slot that starts a new episode: `first [B]`, `h`, `c`
/// `[B, H]`. Call before [`StepWorkspace::step`], as [`forward`] does internally.
pub fn reset_state(first: &[bool], h: &mut [f32], c: &mut [f32]) {
    let hd = h.len() / first.len().max(1);
    for ((&reset, h), c) in first
        .iter()
        .zip(h.chunks_exact_mut(hd.max(1)))
        .zip(c.chunks_exact_mut(hd.max(1)))
    {
        if reset {
            h.fill(0.0);
            c.fill(0.0);
        }
    }
}

/// Workspace of the single-step rollout kernel for `B` slots; allocation-free after
/// construction.
#[derive(Debug, Clone)]
pub struct StepWorkspace {
    dims: Dims,
    b: usize,
    /// `[B, E]` encoder output.
    enc: Vec<f32>,
    /// `[B, G]` gates.
    gates: Vec<f32>,
    /// `[B, H]` cell state entering the step.
    c_prev: Vec<f32>,
    /// `[B, H]` `tanh(c)`.
    tanh_c: Vec<f32>,
    /// `[B, F1]`.
    y1: Vec<f32>,
    /// `[B, F2]`.
    y2: Vec<f32>,
    /// `[B, A]` means.
    mean: Vec<f32>,
    /// `[B]` values.
    value: Vec<f32>,
}

impl StepWorkspace {
    /// A workspace for `b` slots of a network of these dimensions.
    pub fn new(dims: Dims, b: usize) -> Self {
        Self {
            dims,
            b,
            enc: vec![0.0; b * dims.e],
            gates: vec![0.0; b * dims.g],
            c_prev: vec![0.0; b * dims.h],
            tanh_c: vec![0.0; b * dims.h],
            y1: vec![0.0; b * dims.f1],
            y2: vec![0.0; b * dims.f2],
            mean: vec![0.0; b * dims.a],
            value: vec![0.0; b],
        }
    }

    /// Slots `B`.
    pub fn b(&self) -> usize {
        self.b
    }

    /// One step for every slot: `obs [B, I0]`; `h`, `c` `[B, H]` are read and replaced by
    /// the new state. Returns `(mean [B, A], value [B])`. No reset happens here: zero the
    /// state of slots that start an episode first ([`reset_state`]).
    ///
    /// The same layer functions, in the same order, as [`forward`] with `T = 1`, so the
    /// results are identical to it.
    ///
    /// # Panics
    ///
    /// If a slice's length does not match `B` and the dimensions.
    pub fn step(
        &mut self,
        p: &Params,
        obs: &[f32],
        h: &mut [f32],
        c: &mut [f32],
    ) -> (&[f32], &[f32]) {
        let d = p.dims();
        assert_eq!(self.dims, d, "workspace built for other dimensions");
        let b = self.b;
        assert_eq!(obs.len(), b * d.i0, "obs is not [B, I0]");
        assert_eq!(h.len(), b * d.h, "h is not [B, H]");
        assert_eq!(c.len(), b * d.h, "c is not [B, H]");
        input_forward(p, obs, &mut self.enc, &mut self.gates, b);
        self.c_prev.copy_from_slice(c);
        // h is only read by the recurrent product, which completes before the cell
        // writes the new h.
        let d_h = d.h;
        mm_abt(&mut self.gates, Accum::Add, h, p.views().w_hh, b, d_h, d.g);
        cell_forward(&mut self.gates, &self.c_prev, c, &mut self.tanh_c, h, d_h);
        heads_forward(
            p,
            h,
            &mut self.y1,
            &mut self.y2,
            &mut self.mean,
            &mut self.value,
        );
        (&self.mean, &self.value)
    }
}
