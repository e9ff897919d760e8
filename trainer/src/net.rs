//! The LSTM actor-critic of `portpilot_protocol::policy`, batched over whole sequences,
//! with its hand-written backward pass, over one flat parameter arena.
//!
//! Architecture invariant: the network's structure, gate order (`i, f, g, o`) and weight
//! layout (`[out, in]` row-major) are the ones the `portpilot_protocol::policy` module
//! doc defines; nothing here redefines them. [`Params::to_policy`] / [`Params::from_policy`]
//! move weights between the arena and a policy file without reordering a single value.
//!
//! # Shape legend
//!
//! ```text
//! B  = sequences in a minibatch (environment slots)
//! T  = time steps
//! N  = T * B rows, time-major: row n = t * B + b
//! I0 = observation dim (portpilot_protocol::OBS_DIM)
//! E  = encoder width (0: no encoder, the LSTM reads the observation)
//! I  = LSTM input width (E, or I0 without an encoder)
//! H  = LSTM hidden size
//! G  = 4H, the stacked gates i, f, g, o
//! F1, F2 = widths of the two fully connected layers
//! A  = action dim (portpilot_protocol::ACTION_DIM)
//! ```
//!
//! Every buffer is row-major with its shape written beside it; gradients are named
//! `d_*`. Kernels come in pairs: [`forward`] / [`backward`] over whole sequences (the
//! update), and [`StepWorkspace::step`] (the rollout), which is `forward` with `T = 1`.
//!
//! # Where the time goes
//!
//! Everything that does not depend on the recurrence is one matrix product over all
//! `N` rows: the encoder, the LSTM input projection `W_ih e`, both fully connected
//! layers and both heads, and in the backward every weight gradient
//! (`d_W = d_Z^T . X`) and every input gradient. Only `W_hh h` (one `[B, H] x [H, G]`
//! product per step, and its transpose in the backward) runs sequentially over `T`.
//! Products are `faer` matmuls with `Par::Seq`.
//!
//! # Threads
//!
//! Both cores are used by splitting the `B` sequences of a minibatch across threads
//! ([`ShardedNet`]): sequences are independent, so each shard runs the whole
//! forward/backward (including its own recurrence) on its slots with its own [`Cache`]
//! and gradient arena, and the gradients are summed. Splitting inside a product
//! (`faer`'s `Par::rayon`, not enabled) could not parallelise the sequential
//! `[B, H] x [H, G]` steps, which are too small to split profitably.
//! Measured (`tests/bench.rs`, B = 64, T = 16, E = H = F1 = F2 = 128, 1.06 GFLOP of
//! products per forward+backward; x86-64 baseline build, as the workspace compiles):
//!
//! | forward + backward | 1 thread | 2 threads |
//! |---|---|---|
//! | both cores idle | 19.5 ms (54 GFLOP/s) | 11.0 ms (96 GFLOP/s), 1.76x |
//! | other core busy (a test running) | 19.5 ms | 20.9 ms, 0.93x |
//!
//! So two shards pay when the update has the machine to itself (PPO alternates
//! collection and update) and cost ~7 % when something else holds the other core; the
//! thread count is the caller's choice. The rollout step ([`StepWorkspace::step`]) stays
//! single-threaded: 0.69 ms for B = 64 slots (10.7 us per slot), 15 us for B = 1.
//!
//! Element-wise work (~1 M `tanh`/`sigmoid` per minibatch forward) is a large share of
//! the forward because the workspace builds for the x86-64 baseline (SSE2, no FMA):
//! `faer` dispatches its products to AVX-512 at run time, our loops cannot. Built with
//! `-C target-cpu=native` the same benchmark gives forward 4.2 ms (11.5 ms baseline),
//! forward + backward 11.2 ms on 1 thread and 6.2 ms on 2, a rollout step of B = 64 in
//! 0.26 ms.

mod act;
mod arena;
pub mod gaussian;
mod lstm;
mod shard;

#[cfg(test)]
mod reference;
#[cfg(test)]
mod tests;

pub(crate) use arena::orthogonal;
pub use arena::{Grads, InitConfig, Layout, ParamArena, Params, TensorId, Views};
pub use lstm::{
    Cache, Outputs, Sequences, StateGrads, StepWorkspace, backward, forward, reset_state,
};
pub use shard::ShardedNet;

use portpilot_protocol::policy::Architecture;

/// The network's dimensions, as plain `usize`s (see the shape legend).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Observation dim `I0`.
    pub i0: usize,
    /// Encoder width `E` (0: no encoder).
    pub e: usize,
    /// LSTM input width `I` (`E`, or `I0` without an encoder).
    pub i: usize,
    /// Hidden size `H`.
    pub h: usize,
    /// Stacked gate width `G = 4H`.
    pub g: usize,
    /// First fully connected width `F1`.
    pub f1: usize,
    /// Second fully connected width `F2`.
    pub f2: usize,
    /// Action dim `A`.
    pub a: usize,
}

impl Dims {
    /// The dimensions of an architecture.
    pub fn of(arch: &Architecture) -> Self {
        let h = arch.hidden as usize;
        Self {
            i0: arch.obs_dim as usize,
            e: arch.encoder_dim as usize,
            i: arch.lstm_input(),
            h,
            g: 4 * h,
            f1: arch.fc[0] as usize,
            f2: arch.fc[1] as usize,
            a: arch.action_dim as usize,
        }
    }

    /// Multiply-add FLOPs (2 per multiply-add) of the matrix products of one forward
    /// pass over `rows` rows (`N = T * B`); the backward's products are about twice this.
    pub fn forward_flops(&self, rows: usize) -> f64 {
        let macs = self.i0 * self.e
            + self.i * self.g
            + self.h * self.g
            + self.h * self.f1
            + self.f1 * self.f2
            + self.f2 * (self.a + 1);
        2.0 * (rows * macs) as f64
    }

    /// FLOPs of the matrix products of one backward pass over `rows` rows: a weight
    /// gradient and an input gradient per layer, except the encoder (no input gradient).
    pub fn backward_flops(&self, rows: usize) -> f64 {
        2.0 * self.forward_flops(rows) - 2.0 * (rows * self.i0 * self.e) as f64
    }
}
