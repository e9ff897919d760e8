//! The parameter arena: every tensor of `Architecture::tensor_specs()` in one contiguous
//! `Vec<f32>`, in that order, carved into named views; the same layout holds gradients
//! and optimiser moments. Orthogonal initialisation and policy-file conversion.
//!
//! Architecture invariant: the arena's order is the policy file's tensor order, taken
//! from `Architecture::tensor_specs()` and nowhere else.

use super::Dims;
use portpilot_protocol::ActionSpec;
use portpilot_protocol::ObservationLayout;
use portpilot_protocol::policy::{Architecture, Policy, PolicyError, Provenance};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use std::ops::Range;

/// One tensor of the network, named as in the policy file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TensorId {
    /// `encoder.weight` `[E, I0]`.
    EncoderWeight,
    /// `encoder.bias` `[E]`.
    EncoderBias,
    /// `lstm.weight_ih` `[G, I]`.
    LstmWeightIh,
    /// `lstm.weight_hh` `[G, H]`.
    LstmWeightHh,
    /// `lstm.bias` `[G]` (the combined bias).
    LstmBias,
    /// `fc1.weight` `[F1, H]`.
    Fc1Weight,
    /// `fc1.bias` `[F1]`.
    Fc1Bias,
    /// `fc2.weight` `[F2, F1]`.
    Fc2Weight,
    /// `fc2.bias` `[F2]`.
    Fc2Bias,
    /// `actor.mean.weight` `[A, F2]`.
    ActorMeanWeight,
    /// `actor.mean.bias` `[A]`.
    ActorMeanBias,
    /// `actor.log_std` `[A]`.
    ActorLogStd,
    /// `critic.weight` `[1, F2]`.
    CriticWeight,
    /// `critic.bias` `[1]`.
    CriticBias,
}

impl TensorId {
    /// Every tensor, in arena (and policy-file) order.
    pub const ALL: [Self; 14] = [
        Self::EncoderWeight,
        Self::EncoderBias,
        Self::LstmWeightIh,
        Self::LstmWeightHh,
        Self::LstmBias,
        Self::Fc1Weight,
        Self::Fc1Bias,
        Self::Fc2Weight,
        Self::Fc2Bias,
        Self::ActorMeanWeight,
        Self::ActorMeanBias,
        Self::ActorLogStd,
        Self::CriticWeight,
        Self::CriticBias,
    ];

    /// The tensor's name in the policy file.
    pub const fn name(self) -> &'static str {
        match self {
            Self::EncoderWeight => "encoder.weight",
            Self::EncoderBias => "encoder.bias",
            Self::LstmWeightIh => "lstm.weight_ih",
            Self::LstmWeightHh => "lstm.weight_hh",
            Self::LstmBias => "lstm.bias",
            Self::Fc1Weight => "fc1.weight",
            Self::Fc1Bias => "fc1.bias",
            Self::Fc2Weight => "fc2.weight",
            Self::Fc2Bias => "fc2.bias",
            Self::ActorMeanWeight => "actor.mean.weight",
            Self::ActorMeanBias => "actor.mean.bias",
            Self::ActorLogStd => "actor.log_std",
            Self::CriticWeight => "critic.weight",
            Self::CriticBias => "critic.bias",
        }
    }

    /// The tensor of a policy-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Where each tensor lives in an arena of one architecture.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    arch: Architecture,
    dims: Dims,
    /// Range of each tensor, indexed by `TensorId as usize`; empty for the encoder
    /// tensors when `E = 0`.
    ranges: [Range<usize>; 14],
    /// Shape of each tensor (`[out, in]` or `[len]`); empty when absent.
    shapes: [Vec<usize>; 14],
    len: usize,
}

impl Layout {
    /// The layout of `arch`: its `tensor_specs()` back to back.
    ///
    /// # Panics
    ///
    /// If `tensor_specs()` names a tensor this module does not know, or lists them out of
    /// [`TensorId::ALL`] order (both would be a change of the policy format that this
    /// module has not followed).
    pub fn new(arch: &Architecture) -> Self {
        let mut ranges: [Range<usize>; 14] = Default::default();
        let mut shapes: [Vec<usize>; 14] = Default::default();
        let mut offset = 0;
        let mut last = None;
        for (name, shape) in arch.tensor_specs() {
            let id = TensorId::from_name(name)
                .unwrap_or_else(|| panic!("policy format names unknown tensor `{name}`"));
            assert!(
                last.is_none_or(|l| l < id.index()),
                "policy format lists `{name}` out of arena order"
            );
            last = Some(id.index());
            let n: usize = shape.iter().product();
            ranges[id.index()] = offset..offset + n;
            shapes[id.index()] = shape;
            offset += n;
        }
        // Absent tensors (the encoder when E = 0) get an empty range at their place in
        // the order, so carving views front to back stays valid.
        let mut at = 0;
        for id in TensorId::ALL {
            let r = &mut ranges[id.index()];
            if r.start == r.end {
                *r = at..at;
            }
            at = r.end;
        }
        Self {
            arch: arch.clone(),
            dims: Dims::of(arch),
            ranges,
            shapes,
            len: offset,
        }
    }

    /// The architecture.
    pub fn arch(&self) -> &Architecture {
        &self.arch
    }

    /// The dimensions.
    pub fn dims(&self) -> Dims {
        self.dims
    }

    /// Total number of scalars.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the arena holds no scalar (never, for a valid architecture).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Range of a tensor in the arena (empty if the architecture lacks it).
    pub fn range(&self, id: TensorId) -> Range<usize> {
        self.ranges[id.index()].clone()
    }

    /// Shape of a tensor (`[out, in]` for weights, `[len]` for vectors; empty if absent).
    pub fn shape(&self, id: TensorId) -> &[usize] {
        &self.shapes[id.index()]
    }

    /// Whether the architecture has this tensor.
    pub fn has(&self, id: TensorId) -> bool {
        !self.shapes[id.index()].is_empty()
    }
}

/// Named views of every tensor of an arena; `S` is `&[f32]` or `&mut [f32]`.
/// The encoder views are empty when `E = 0`.
#[derive(Debug)]
pub struct Views<S> {
    /// `W_enc` `[E, I0]`.
    pub w_enc: S,
    /// `b_enc` `[E]`.
    pub b_enc: S,
    /// `W_ih` `[G, I]`, gate blocks `i, f, g, o` of `H` rows each.
    pub w_ih: S,
    /// `W_hh` `[G, H]`.
    pub w_hh: S,
    /// `b` `[G]`, the combined LSTM bias.
    pub b_lstm: S,
    /// `W_fc1` `[F1, H]`.
    pub w_fc1: S,
    /// `b_fc1` `[F1]`.
    pub b_fc1: S,
    /// `W_fc2` `[F2, F1]`.
    pub w_fc2: S,
    /// `b_fc2` `[F2]`.
    pub b_fc2: S,
    /// `W_mu` `[A, F2]`.
    pub w_mu: S,
    /// `b_mu` `[A]`.
    pub b_mu: S,
    /// `log_std` `[A]`.
    pub log_std: S,
    /// `W_v` `[1, F2]`.
    pub w_v: S,
    /// `b_v` `[1]`.
    pub b_v: S,
}

/// One flat `Vec<f32>` holding every tensor of an architecture, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamArena {
    layout: Layout,
    data: Vec<f32>,
}

/// The network's weights.
pub type Params = ParamArena;
/// Gradients of a scalar loss w.r.t. [`Params`], same layout.
pub type Grads = ParamArena;

/// Initialisation choices; every default is what CleanRL's PPO (`layer_init`) uses,
/// except the forget-gate bias.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitConfig {
    /// Orthogonal gain of the encoder and both fully connected layers. Default `sqrt 2`
    /// (the tanh/ReLU hidden-layer gain of CleanRL's `layer_init`).
    pub hidden_gain: f32,
    /// Orthogonal gain of `W_ih` and `W_hh` (each initialised as one whole matrix, as
    /// CleanRL's `ppo_atari_lstm` does). Default 1.
    pub lstm_gain: f32,
    /// Orthogonal gain of the actor mean, default 0.01: the initial policy is close to
    /// `N(0, std)` whatever the observation, so early exploration is not biased.
    pub actor_gain: f32,
    /// Orthogonal gain of the critic, default 1.
    pub critic_gain: f32,
    /// Forget-gate slice of the LSTM bias, default 1: the cell remembers by default at
    /// the start of training (Jozefowicz et al. 2015); the other gates' biases are 0.
    pub forget_bias: f32,
    /// Initial `log_std` of every action dimension, default -0.5 (std ~0.61 in the
    /// normalised `[-1, 1]` action space).
    pub log_std: f32,
}

impl Default for InitConfig {
    fn default() -> Self {
        Self {
            hidden_gain: std::f32::consts::SQRT_2,
            lstm_gain: 1.0,
            actor_gain: 0.01,
            critic_gain: 1.0,
            forget_bias: 1.0,
            log_std: -0.5,
        }
    }
}

/// Fills `out` (`[rows, cols]` row-major) with `gain` times a random orthogonal matrix:
/// orthonormal rows if `rows <= cols`, else orthonormal columns. The Q factor of the QR
/// decomposition of a Gaussian matrix (taken on its tall orientation), computed in f64
/// by Gram-Schmidt with re-orthogonalisation; Gram-Schmidt's R has a positive diagonal,
/// which is the sign correction that makes Q Haar-distributed.
pub(crate) fn orthogonal(out: &mut [f32], rows: usize, cols: usize, gain: f32, rng: &mut Pcg64) {
    let (n, k) = if rows >= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    // q: k columns of length n, stored column after column.
    let mut q: Vec<f64> = (0..n * k).map(|_| rng.sample(StandardNormal)).collect();
    for j in 0..k {
        let (done, rest) = q.split_at_mut(j * n);
        let v = &mut rest[..n];
        loop {
            for _pass in 0..2 {
                for qi in done.chunks_exact(n) {
                    let r: f64 = qi.iter().zip(v.iter()).map(|(a, b)| a * b).sum();
                    v.iter_mut().zip(qi).for_each(|(x, a)| *x -= r * a);
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-6 {
                v.iter_mut().for_each(|x| *x /= norm);
                break;
            }
            // A Gaussian column in the span of the previous ones: probability zero,
            // but redraw rather than divide by ~0.
            v.iter_mut().for_each(|x| *x = rng.sample(StandardNormal));
        }
    }
    let g = f64::from(gain);
    for r in 0..rows {
        for c in 0..cols {
            // Tall: W[r][c] = Q[r][c] (column c of q). Wide: W = Q^T, W[r][c] = Q[c][r].
            let v = if rows >= cols {
                q[c * n + r]
            } else {
                q[r * n + c]
            };
            out[r * cols + c] = (g * v) as f32;
        }
    }
}

impl ParamArena {
    /// An arena of zeros for `arch`.
    pub fn zeros(arch: &Architecture) -> Self {
        let layout = Layout::new(arch);
        let data = vec![0.0; layout.len()];
        Self { layout, data }
    }

    /// An arena of zeros with this arena's layout (gradients, moments).
    pub fn zeros_like(&self) -> Self {
        Self {
            layout: self.layout.clone(),
            data: vec![0.0; self.data.len()],
        }
    }

    /// Freshly initialised weights with [`InitConfig::default`].
    pub fn init(arch: &Architecture, seed: u64) -> Self {
        Self::init_with(arch, &InitConfig::default(), seed)
    }

    /// Freshly initialised weights: orthogonal weight matrices with the configured gains,
    /// zero biases except the LSTM forget gate, constant `log_std`. Tensors are drawn in
    /// arena order from one PCG64 stream seeded with `seed`.
    pub fn init_with(arch: &Architecture, cfg: &InitConfig, seed: u64) -> Self {
        let mut p = Self::zeros(arch);
        let mut rng = Pcg64::seed_from_u64(seed);
        let d = p.layout.dims();
        let weights = [
            (TensorId::EncoderWeight, cfg.hidden_gain),
            (TensorId::LstmWeightIh, cfg.lstm_gain),
            (TensorId::LstmWeightHh, cfg.lstm_gain),
            (TensorId::Fc1Weight, cfg.hidden_gain),
            (TensorId::Fc2Weight, cfg.hidden_gain),
            (TensorId::ActorMeanWeight, cfg.actor_gain),
            (TensorId::CriticWeight, cfg.critic_gain),
        ];
        for (id, gain) in weights {
            if !p.layout.has(id) {
                continue;
            }
            let (rows, cols) = (p.layout.shape(id)[0], p.layout.shape(id)[1]);
            orthogonal(p.tensor_mut(id), rows, cols, gain, &mut rng);
        }
        p.tensor_mut(TensorId::LstmBias)[d.h..2 * d.h].fill(cfg.forget_bias);
        p.tensor_mut(TensorId::ActorLogStd).fill(cfg.log_std);
        p
    }

    /// The layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The dimensions.
    pub fn dims(&self) -> Dims {
        self.layout.dims()
    }

    /// Every scalar, in arena order.
    pub fn as_slice(&self) -> &[f32] {
        &self.data
    }

    /// Every scalar, mutable (optimiser steps, clipping).
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// One tensor.
    pub fn tensor(&self, id: TensorId) -> &[f32] {
        &self.data[self.layout.range(id)]
    }

    /// One tensor, mutable.
    pub fn tensor_mut(&mut self, id: TensorId) -> &mut [f32] {
        let r = self.layout.range(id);
        &mut self.data[r]
    }

    /// Named views of every tensor.
    pub fn views(&self) -> Views<&[f32]> {
        let mut rest: &[f32] = &self.data;
        let mut take = |id: TensorId| {
            let (a, b) = rest.split_at(self.layout.range(id).len());
            rest = b;
            a
        };
        Views {
            w_enc: take(TensorId::EncoderWeight),
            b_enc: take(TensorId::EncoderBias),
            w_ih: take(TensorId::LstmWeightIh),
            w_hh: take(TensorId::LstmWeightHh),
            b_lstm: take(TensorId::LstmBias),
            w_fc1: take(TensorId::Fc1Weight),
            b_fc1: take(TensorId::Fc1Bias),
            w_fc2: take(TensorId::Fc2Weight),
            b_fc2: take(TensorId::Fc2Bias),
            w_mu: take(TensorId::ActorMeanWeight),
            b_mu: take(TensorId::ActorMeanBias),
            log_std: take(TensorId::ActorLogStd),
            w_v: take(TensorId::CriticWeight),
            b_v: take(TensorId::CriticBias),
        }
    }

    /// Named mutable views of every tensor, all at once (disjoint borrows).
    pub fn views_mut(&mut self) -> Views<&mut [f32]> {
        let layout = &self.layout;
        let mut rest: &mut [f32] = &mut self.data;
        let mut take = |id: TensorId| {
            let (a, b) = std::mem::take(&mut rest).split_at_mut(layout.range(id).len());
            rest = b;
            a
        };
        Views {
            w_enc: take(TensorId::EncoderWeight),
            b_enc: take(TensorId::EncoderBias),
            w_ih: take(TensorId::LstmWeightIh),
            w_hh: take(TensorId::LstmWeightHh),
            b_lstm: take(TensorId::LstmBias),
            w_fc1: take(TensorId::Fc1Weight),
            b_fc1: take(TensorId::Fc1Bias),
            w_fc2: take(TensorId::Fc2Weight),
            b_fc2: take(TensorId::Fc2Bias),
            w_mu: take(TensorId::ActorMeanWeight),
            b_mu: take(TensorId::ActorMeanBias),
            log_std: take(TensorId::ActorLogStd),
            w_v: take(TensorId::CriticWeight),
            b_v: take(TensorId::CriticBias),
        }
    }

    /// Sets every scalar to zero (before accumulating a minibatch's gradients).
    pub fn fill_zero(&mut self) {
        self.data.fill(0.0);
    }

    /// `self += other`, element-wise.
    ///
    /// # Panics
    ///
    /// If the layouts differ.
    pub fn add_assign(&mut self, other: &Self) {
        assert_eq!(self.layout, other.layout, "arena layouts differ");
        self.data
            .iter_mut()
            .zip(&other.data)
            .for_each(|(a, b)| *a += b);
    }

    /// The policy (file contents) of these weights, tensors in file order.
    pub fn to_policy(
        &self,
        tick_period_ns: u64,
        layout: ObservationLayout,
        action: ActionSpec,
        provenance: Provenance,
    ) -> Policy {
        let arch = self.layout.arch().clone();
        let tensors = arch
            .tensor_specs()
            .into_iter()
            .map(|(name, _)| {
                let v = TensorId::from_name(name)
                    .map(|id| self.tensor(id).to_vec())
                    .unwrap_or_default();
                (name, v)
            })
            .collect();
        Policy {
            arch,
            tick_period_ns,
            layout,
            action,
            provenance,
            tensors,
        }
    }

    /// The weights of a policy; refuses (with the protocol's error) a policy whose
    /// tensors do not match its architecture.
    pub fn from_policy(policy: &Policy) -> Result<Self, PolicyError> {
        policy.validate()?;
        let mut p = Self::zeros(&policy.arch);
        for id in TensorId::ALL {
            if !p.layout.has(id) {
                continue;
            }
            let src = policy
                .tensor(id.name())
                .ok_or(PolicyError::MissingTensor(id.name()))?;
            p.tensor_mut(id).copy_from_slice(src);
        }
        Ok(p)
    }
}
