//! The batch-1, single-step reference of the policy network defined in the
//! `portpilot_protocol::policy` module doc (encoder `tanh` -> LSTM `i, f, g, o` -> `fc1`
//! `tanh` -> `fc2` `tanh` -> mean, value). Invariant: [`Network::new`] allocates every
//! buffer; [`Network::step`] and [`Network::reset`] never allocate, never panic and read
//! only memory laid out at construction.
//!
//! # Shape legend
//!
//! ```text
//! I0 = observation dim (OBS_DIM)        E  = encoder width (0: none)
//! I  = LSTM input width (E or I0)       H  = hidden size, G = 4H gates
//! F1, F2 = fully connected widths       A  = action dim (ACTION_DIM)
//! P  = PANEL output rows per panel      U  = P / 4 hidden units per LSTM panel
//! Xp = padded width of a buffer X (a multiple of P, or of U for H)
//! ```
//!
//! # Weight layout (this module's own; the file's is `[out, in]` row-major)
//!
//! A matrix-vector product `y = W x + b` is computed [`PANEL`] output rows at a time.
//! The rows of a panel are stored *input-major*: for input `k`, the `P` weights
//! `W[r0..r0+P, k]` are contiguous, so one step of the inner loop is one broadcast of
//! `x[k]` and `P / 8` fused multiply-adds over 8-wide vectors, with the `P` partial sums
//! held in registers for the whole row length — `P` dot products advancing together.
//! Rows past the layer's width are zero (padding), so widths need not divide `P`.
//!
//! The LSTM reads the concatenation `xh = [e ; h]` (`[Ip + Hp]`) through one stacked
//! matrix `[W_ih | W_hh]`, and its panels are **gate-interleaved**: panel `p` holds the
//! rows `i, f, g, o` (in that order, `U` rows each) of the hidden units
//! `p U .. (p + 1) U`. The cell update of those units runs straight from the panel's
//! registers, so the `4H` pre-activations never round-trip through memory. Padded
//! hidden units have all-zero weights and bias: `c` and `h` stay exactly 0 there.
//!
//! Activations are the workspace's one definition, `portpilot_protocol::mathf` (the
//! trainer uses the same functions): branch-free polynomial arithmetic, so the `tanh` of
//! a panel and the cell update of its `U` units compile to 8-wide vector code rather
//! than `5 U` libm calls, and a lane computes bit for bit what scalar code would.

use core::ops::Range;
use std::sync::Arc;

use crate::policy::LoadError;
use portpilot_protocol::mathf::{sigmoid, tanh};
use portpilot_protocol::policy::{Architecture, Policy};
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM};

/// Output rows per panel (`P`): eight 8-wide vectors of partial sums, enough
/// independent multiply-add chains to keep both FMA pipes of a core busy.
pub const PANEL: usize = 64;

/// Hidden units per LSTM panel (`U = P / 4`: four gates each).
pub const UNITS_PER_PANEL: usize = PANEL / 4;

/// One panel's worth of values.
type Lane = [f32; PANEL];

/// `a * b + c`: one fused instruction where the target has FMA, else a multiply and an
/// add (never the slow software `fmaf`).
#[inline(always)]
fn fma(a: f32, b: f32, c: f32) -> f32 {
    if cfg!(target_feature = "fma") {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `b + W x` for one panel: `w` is `[cols]` lanes (input-major), `x` is `[cols]`.
#[inline(always)]
fn panel_dot(w: &[Lane], b: &Lane, x: &[f32]) -> Lane {
    let mut acc = *b;
    for (wk, &xk) in w.iter().zip(x) {
        for (a, &wv) in acc.iter_mut().zip(wk) {
            *a = fma(wv, xk, *a);
        }
    }
    acc
}

/// The LSTM cell update of one panel's `U` units from their gate pre-activations `z`
/// (`[i | f | g | o]`, `U` each): `c' = s(f) c + s(i) tanh(g)`, `h' = s(o) tanh(c')`.
/// Fixed-size arrays throughout, so the loop is `U / 8` vector iterations.
#[inline(always)]
fn cell_update(z: &Lane, c: &mut [f32; UNITS_PER_PANEL], h: &mut [f32; UNITS_PER_PANEL]) {
    let (gates, _) = z.as_chunks::<UNITS_PER_PANEL>();
    if let [zi, zf, zg, zo] = gates {
        for (((((c, h), &zi), &zf), &zg), &zo) in c
            .iter_mut()
            .zip(h.iter_mut())
            .zip(zi)
            .zip(zf)
            .zip(zg)
            .zip(zo)
        {
            let cn = sigmoid(zf) * *c + sigmoid(zi) * tanh(zg);
            *c = cn;
            *h = sigmoid(zo) * tanh(cn);
        }
    }
}

/// `a . b` over the common length, eight partial sums.
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let (ac, ar) = a.as_chunks::<8>();
    let (bc, br) = b.as_chunks::<8>();
    let mut acc = [0.0f32; 8];
    for (x, y) in ac.iter().zip(bc) {
        for ((s, &xv), &yv) in acc.iter_mut().zip(x).zip(y) {
            *s = fma(xv, yv, *s);
        }
    }
    let tail: f32 = ar.iter().zip(br).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

/// `n` rounded up to a multiple of `m` (`m > 0`).
const fn round_up(n: usize, m: usize) -> usize {
    n.div_ceil(m) * m
}

/// A dense layer `y = W x + b` in panels (see the module docs): where its lanes sit in
/// the network's one block of packed weights.
#[derive(Debug, Clone)]
struct PanelLinear {
    /// Input width `K` the panels read.
    cols: usize,
    /// `[rows_p / P][K]` weight lanes.
    w: Range<usize>,
    /// `[rows_p / P]` bias lanes.
    b: Range<usize>,
}

impl PanelLinear {
    /// Packs `rows_p` (a multiple of [`PANEL`]) rows of `cols` inputs onto the end of
    /// `block`; `weight(r, k)` and `bias(r)` give the value of packed row `r` (zero for
    /// padding).
    fn pack(
        block: &mut Vec<Lane>,
        rows_p: usize,
        cols: usize,
        weight: impl Fn(usize, usize) -> f32,
        bias: impl Fn(usize) -> f32,
    ) -> Self {
        let panels = rows_p / PANEL;
        let w0 = block.len();
        for p in 0..panels {
            for k in 0..cols {
                block.push(core::array::from_fn(|lane| weight(p * PANEL + lane, k)));
            }
        }
        let b0 = block.len();
        for p in 0..panels {
            block.push(core::array::from_fn(|lane| bias(p * PANEL + lane)));
        }
        Self {
            cols,
            w: w0..b0,
            b: b0..block.len(),
        }
    }

    /// This layer's `(weight, bias)` lanes in the packed block.
    #[inline]
    fn lanes<'a>(&self, block: &'a [Lane]) -> (&'a [Lane], &'a [Lane]) {
        (
            block.get(self.w.clone()).unwrap_or(&[]),
            block.get(self.b.clone()).unwrap_or(&[]),
        )
    }

    /// `out = W x + b`, then `tanh` on every element (`out` is `[rows_p]`).
    #[inline]
    fn forward_tanh(&self, block: &[Lane], x: &[f32], out: &mut [f32]) {
        let (w, b) = self.lanes(block);
        let (out_lanes, _) = out.as_chunks_mut::<PANEL>();
        for ((pw, pb), o) in w.chunks_exact(self.cols).zip(b).zip(out_lanes) {
            let acc = panel_dot(pw, pb, x);
            for (o, &a) in o.iter_mut().zip(&acc) {
                *o = tanh(a);
            }
        }
    }
}

/// Read-only storage of a network's packed weights: every panel's weight and bias lanes
/// in one block of floats, in the layout of the module docs. The network's own
/// allocation (`Box<[f32]>`), or a mapping shared by every autopilot process of a host
/// that runs the same policy (`shared_weights`, feature `node`), so that they read one
/// copy through the caches rather than one each.
pub trait PackedWeights: Send + Sync + std::fmt::Debug {
    /// The packed floats.
    fn floats(&self) -> &[f32];
}

impl PackedWeights for Box<[f32]> {
    fn floats(&self) -> &[f32] {
        self
    }
}

/// [`Network::share_packed`] refused a store: its floats are not, bit for bit, the
/// network's packed weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedMismatch;

impl std::fmt::Display for PackedMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the shared weights differ from the policy's packed weights")
    }
}

impl std::error::Error for PackedMismatch {}

/// A `[rows, cols]` row-major matrix view with zero outside: `at(r, k)`.
struct RowMajor<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
}

impl RowMajor<'_> {
    #[inline]
    fn at(&self, r: usize, k: usize) -> f32 {
        if r < self.rows && k < self.cols {
            self.data.get(r * self.cols + k).copied().unwrap_or(0.0)
        } else {
            0.0
        }
    }
}

/// The network's dimensions (the padded widths of the panel layout stay internal).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NetworkDims {
    /// Encoder width `E` (0: none).
    pub encoder: usize,
    /// LSTM input width `I`.
    pub lstm_input: usize,
    /// Hidden size `H`.
    pub hidden: usize,
    /// Fully connected widths `[F1, F2]`.
    pub fc: [usize; 2],
    /// Width of the LSTM-input part of `xh`: `Ep` with an encoder, else `I0`.
    xi: usize,
    /// Padded hidden size `Hp` (multiple of [`UNITS_PER_PANEL`]).
    hp: usize,
    /// Padded `F1`.
    f1p: usize,
    /// Padded `F2`.
    f2p: usize,
}

/// The policy network with its recurrent state, ready to step once per tick.
#[derive(Debug, Clone)]
pub struct Network {
    dims: NetworkDims,
    /// The state carries over between steps (`false`: reset before every step).
    memory: bool,
    action: ActionSpec,
    tick_period_ns: u64,
    log_std: [f32; ACTION_DIM],
    /// The packed weight and bias lanes of the four panel layers.
    packed: Arc<dyn PackedWeights>,
    /// Encoder `[Ep / P][I0]` lanes (`None` without an encoder).
    encoder: Option<PanelLinear>,
    /// Stacked, gate-interleaved LSTM `[4 Hp / P][Ip + Hp]` lanes.
    lstm: PanelLinear,
    fc1: PanelLinear,
    fc2: PanelLinear,
    /// `[A][F2p]` actor mean rows, zero-padded.
    mean_w: Box<[f32]>,
    /// `[A]`.
    mean_b: [f32; ACTION_DIM],
    /// `[F2p]` critic row, zero-padded.
    value_w: Box<[f32]>,
    value_b: f32,
    /// `[Ip + Hp]`: LSTM input `e` (or `x`) followed by the hidden state `h`.
    xh: Box<[f32]>,
    /// `[Hp]` cell state.
    c: Box<[f32]>,
    /// `[Hp]` next hidden state (written while `xh` still holds the previous one).
    h_next: Box<[f32]>,
    /// `[F1p]`.
    y1: Box<[f32]>,
    /// `[F2p]`.
    y2: Box<[f32]>,
}

fn tensor<'a>(p: &'a Policy, name: &'static str) -> Result<&'a [f32], LoadError> {
    p.tensor(name).ok_or(LoadError::Policy(
        portpilot_protocol::policy::PolicyError::MissingTensor(name),
    ))
}

impl Network {
    /// Builds the network of a policy: checks it (tensor names, sizes, finiteness, the
    /// observation and action dimensions of this build) and packs its weights into the
    /// panel layout. Every buffer `step` uses is allocated and touched here.
    pub fn new(policy: &Policy) -> Result<Self, LoadError> {
        policy.validate().map_err(LoadError::Policy)?;
        let arch: &Architecture = &policy.arch;
        if arch.obs_dim as usize != OBS_DIM {
            return Err(LoadError::ObsDim {
                file: arch.obs_dim,
                build: OBS_DIM as u32,
            });
        }
        if arch.action_dim as usize != ACTION_DIM {
            return Err(LoadError::ActionDim {
                file: arch.action_dim,
                build: ACTION_DIM as u32,
            });
        }
        let e = arch.encoder_dim as usize;
        let i = arch.lstm_input();
        let h = arch.hidden as usize;
        let [f1, f2] = [arch.fc[0] as usize, arch.fc[1] as usize];
        let xi = if e > 0 { round_up(e, PANEL) } else { OBS_DIM };
        let hp = round_up(h, UNITS_PER_PANEL);
        let (f1p, f2p) = (round_up(f1, PANEL), round_up(f2, PANEL));
        let dims = NetworkDims {
            encoder: e,
            lstm_input: i,
            hidden: h,
            fc: [f1, f2],
            xi,
            hp,
            f1p,
            f2p,
        };

        let mut block: Vec<Lane> = Vec::new();
        let encoder = if e > 0 {
            let w = RowMajor {
                data: tensor(policy, "encoder.weight")?,
                rows: e,
                cols: OBS_DIM,
            };
            let b = tensor(policy, "encoder.bias")?;
            Some(PanelLinear::pack(
                &mut block,
                xi,
                OBS_DIM,
                |r, k| w.at(r, k),
                |r| b.get(r).copied().unwrap_or(0.0),
            ))
        } else {
            None
        };

        let w_ih = RowMajor {
            data: tensor(policy, "lstm.weight_ih")?,
            rows: 4 * h,
            cols: i,
        };
        let w_hh = RowMajor {
            data: tensor(policy, "lstm.weight_hh")?,
            rows: 4 * h,
            cols: h,
        };
        let b_lstm = tensor(policy, "lstm.bias")?;
        // Packed row r -> (gate, unit) -> file row gate * H + unit, or None for padding.
        let file_row = |r: usize| -> Option<usize> {
            let (p, lane) = (r / PANEL, r % PANEL);
            let gate = lane / UNITS_PER_PANEL;
            let unit = p * UNITS_PER_PANEL + lane % UNITS_PER_PANEL;
            (unit < h).then_some(gate * h + unit)
        };
        let lstm = PanelLinear::pack(
            &mut block,
            4 * hp,
            xi + hp,
            |r, k| match file_row(r) {
                Some(fr) if k < xi => w_ih.at(fr, k),
                Some(fr) => w_hh.at(fr, k - xi),
                None => 0.0,
            },
            |r| {
                file_row(r)
                    .and_then(|fr| b_lstm.get(fr).copied())
                    .unwrap_or(0.0)
            },
        );

        let mut dense = |wn: &'static str,
                         bn: &'static str,
                         rows: usize,
                         cols: usize,
                         rows_p: usize,
                         cols_p: usize| {
            let w = RowMajor {
                data: tensor(policy, wn)?,
                rows,
                cols,
            };
            let b = tensor(policy, bn)?;
            Ok::<_, LoadError>(PanelLinear::pack(
                &mut block,
                rows_p,
                cols_p,
                |r, k| w.at(r, k),
                |r| b.get(r).copied().unwrap_or(0.0),
            ))
        };
        let fc1 = dense("fc1.weight", "fc1.bias", f1, h, f1p, hp)?;
        let fc2 = dense("fc2.weight", "fc2.bias", f2, f1, f2p, f1p)?;

        let mw = RowMajor {
            data: tensor(policy, "actor.mean.weight")?,
            rows: ACTION_DIM,
            cols: f2,
        };
        let mut mean_w = vec![0.0f32; ACTION_DIM * f2p];
        for (a, row) in mean_w.chunks_exact_mut(f2p).enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = mw.at(a, k);
            }
        }
        let mut mean_b = [0.0f32; ACTION_DIM];
        for (v, &b) in mean_b.iter_mut().zip(tensor(policy, "actor.mean.bias")?) {
            *v = b;
        }
        let mut log_std = [0.0f32; ACTION_DIM];
        for (v, &s) in log_std.iter_mut().zip(tensor(policy, "actor.log_std")?) {
            *v = s;
        }
        let cw = tensor(policy, "critic.weight")?;
        let mut value_w = vec![0.0f32; f2p];
        for (v, &w) in value_w.iter_mut().zip(cw) {
            *v = w;
        }
        let value_b = tensor(policy, "critic.bias")?
            .first()
            .copied()
            .unwrap_or(0.0);

        let mut net = Self {
            dims,
            memory: arch.memory,
            action: policy.action,
            tick_period_ns: policy.tick_period_ns,
            log_std,
            packed: Arc::new(block.into_flattened().into_boxed_slice()),
            encoder,
            lstm,
            fc1,
            fc2,
            mean_w: mean_w.into_boxed_slice(),
            mean_b,
            value_w: value_w.into_boxed_slice(),
            value_b,
            xh: vec![0.0; xi + hp].into_boxed_slice(),
            c: vec![0.0; hp].into_boxed_slice(),
            h_next: vec![0.0; hp].into_boxed_slice(),
            y1: vec![0.0; f1p].into_boxed_slice(),
            y2: vec![0.0; f2p].into_boxed_slice(),
        };
        // One throwaway step touches every page `step` reads or writes (zeroed
        // allocations may still be unmapped) and brings the code and weights into
        // cache, so the first real tick takes no page faults; the reset then restores
        // the zero state, which every buffer's next use starts from.
        net.step(&[0.0; OBS_DIM]);
        net.reset();
        Ok(net)
    }

    /// Zeroes the recurrent state `(h, c)`: the state at an episode start.
    pub fn reset(&mut self) {
        self.xh.iter_mut().for_each(|v| *v = 0.0);
        self.c.iter_mut().for_each(|v| *v = 0.0);
    }

    /// One tick: reads the observation, updates `(h, c)` and returns the Gaussian mean
    /// (normalised action space, unclipped) and the value estimate. Allocation-free.
    /// Non-finite results are returned as they are, for the caller to judge.
    pub fn step(&mut self, obs: &[f32; OBS_DIM]) -> ([f32; ACTION_DIM], f32) {
        if !self.memory {
            self.reset();
        }
        let xi = self.dims.xi;
        let (block, _) = self.packed.floats().as_chunks::<PANEL>();
        {
            let (x_in, _) = self.xh.split_at_mut(xi.min(self.xh.len()));
            match &self.encoder {
                Some(enc) => enc.forward_tanh(block, obs, x_in),
                None => x_in.iter_mut().zip(obs).for_each(|(d, &s)| *d = s),
            }
        }

        // LSTM: one gate-interleaved panel per UNITS_PER_PANEL hidden units.
        let xh: &[f32] = &self.xh;
        let (c_units, _) = self.c.as_chunks_mut::<UNITS_PER_PANEL>();
        let (h_units, _) = self.h_next.as_chunks_mut::<UNITS_PER_PANEL>();
        let (lstm_w, lstm_b) = self.lstm.lanes(block);
        let panels = lstm_w
            .chunks_exact(self.lstm.cols)
            .zip(lstm_b)
            .zip(c_units)
            .zip(h_units);
        for (((pw, pb), c), h_next) in panels {
            let z = panel_dot(pw, pb, xh);
            cell_update(&z, c, h_next);
        }
        if let Some(h) = self.xh.get_mut(xi..) {
            h.iter_mut().zip(&*self.h_next).for_each(|(d, &s)| *d = s);
        }

        let h = self.xh.get(xi..).unwrap_or(&[]);
        self.fc1.forward_tanh(block, h, &mut self.y1);
        self.fc2.forward_tanh(block, &self.y1, &mut self.y2);
        let mut mean = self.mean_b;
        for (m, row) in mean.iter_mut().zip(self.mean_w.chunks_exact(self.dims.f2p)) {
            *m += dot(row, &self.y2);
        }
        let value = self.value_b + dot(&self.value_w, &self.y2);
        (mean, value)
    }

    /// The hidden state `h` `[H]` after the latest step.
    pub fn hidden_state(&self) -> &[f32] {
        let (xi, h) = (self.dims.xi, self.dims.hidden);
        self.xh.get(xi..xi + h).unwrap_or(&[])
    }

    /// The cell state `c` `[H]` after the latest step.
    pub fn cell_state(&self) -> &[f32] {
        self.c.get(..self.dims.hidden).unwrap_or(&[])
    }

    /// The network's dimensions.
    pub fn dims(&self) -> NetworkDims {
        self.dims
    }

    /// The action scaling recorded in the policy file.
    pub fn action_spec(&self) -> ActionSpec {
        self.action
    }

    /// The decision period recorded in the policy file, ns.
    pub fn tick_period_ns(&self) -> u64 {
        self.tick_period_ns
    }

    /// The packed weights [`Network::step`] reads (see [`PackedWeights`]).
    pub fn packed(&self) -> &[f32] {
        self.packed.floats()
    }

    /// Reads the packed weights from `store` from now on, provided its floats are the
    /// current ones bit for bit (so every output stays the same); otherwise refuses and
    /// keeps the current store.
    ///
    /// # Errors
    ///
    /// [`PackedMismatch`] if the floats differ in length or in any bit.
    pub fn share_packed(&mut self, store: Arc<dyn PackedWeights>) -> Result<(), PackedMismatch> {
        let (a, b) = (self.packed.floats(), store.floats());
        if a.len() != b.len() || a.iter().zip(b).any(|(x, y)| x.to_bits() != y.to_bits()) {
            return Err(PackedMismatch);
        }
        // The comparison has read every page of the new store.
        self.packed = store;
        Ok(())
    }

    /// The policy's learned `log_std` (not used by the deterministic action).
    pub fn log_std(&self) -> [f32; ACTION_DIM] {
        self.log_std
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The vectorised cell update computes, lane by lane, the bits of the scalar
    /// formula evaluated one unit at a time (the replay contract does not depend on the
    /// vector width).
    #[test]
    fn cell_update_is_the_scalar_formula_bit_for_bit() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32 * 24.0 - 12.0
        };
        for _ in 0..2000 {
            let z: Lane = core::array::from_fn(|_| next());
            let c0: [f32; UNITS_PER_PANEL] = core::array::from_fn(|_| next() * 0.2);
            let (mut c, mut h) = (c0, [0.0f32; UNITS_PER_PANEL]);
            cell_update(&z, &mut c, &mut h);
            for j in 0..UNITS_PER_PANEL {
                let g = |q: usize| std::hint::black_box(z[q * UNITS_PER_PANEL + j]);
                let cn = sigmoid(g(1)) * std::hint::black_box(c0[j]) + sigmoid(g(0)) * tanh(g(2));
                let hn = sigmoid(g(3)) * tanh(std::hint::black_box(cn));
                assert_eq!(
                    (c[j].to_bits(), h[j].to_bits()),
                    (cn.to_bits(), hn.to_bits())
                );
            }
        }
    }

    #[test]
    fn panel_layout_constants() {
        assert_eq!(PANEL % 8, 0);
        assert_eq!(UNITS_PER_PANEL * 4, PANEL);
        assert_eq!(round_up(98, PANEL), 128);
        assert_eq!(round_up(128, PANEL), 128);
        assert_eq!(round_up(1, UNITS_PER_PANEL), UNITS_PER_PANEL);
    }
}
