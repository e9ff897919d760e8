//! Policy loading: the file's bytes -> a validated [`Network`] that has passed its
//! golden-vector self-test. Invariant: a policy that reaches the tick has been refused for
//! every corruption `portpilot_protocol::policy` knows (each with its own
//! [`PolicyError`]), matches this build's observation layout, action dimension and the
//! caller's tick period, and produces finite, reproducible outputs.
//!
//! # The self-test ([`self_test`])
//!
//! The network is run from a zero state over [`GOLDEN_STEPS`] deterministic observations
//! ([`golden_observation`]: integer-hashed values in `[-1, 1]`, with every eighth step
//! saturated at `±MOTION_CLIP`, the largest magnitude `observe` produces). It checks:
//!
//! 1. every mean and value is finite;
//! 2. the state stays in its mathematical bounds: `|h| <= 1` and `c` finite
//!    (`|c_t| <= |c_{t-1}| + 1`, so a violation means broken arithmetic);
//! 3. [`Network::reset`] zeroes the state;
//! 4. a second run after the reset reproduces the first **bit for bit** (no hidden state
//!    outside `(h, c)`, no uninitialised memory, no dependence on the previous episode).
//!
//! The network is left reset. What the test does *not* check is what the outputs should
//! be — that is the trainer/onboard parity test's job; [`GoldenReport`] carries a few
//! outputs so tools can print and compare them.

use crate::lstm::Network;
use portpilot_protocol::observation::MOTION_CLIP;
use portpilot_protocol::policy::{Expect, Policy, PolicyError};
use portpilot_protocol::{ACTION_DIM, OBS_DIM, ObservationLayout};

/// Steps of the golden-vector self-test.
pub const GOLDEN_STEPS: usize = 32;

/// Why a policy could not be made into a running network.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LoadError {
    /// The policy file was refused by `portpilot_protocol::policy` (bad container,
    /// metadata, architecture, tensor, checksum, non-finite weight, action scaling,
    /// observation layout or tick period).
    Policy(PolicyError),
    /// The architecture's observation dimension is not this build's `OBS_DIM`.
    ObsDim {
        /// The file's `obs_dim`.
        file: u32,
        /// This build's `OBS_DIM`.
        build: u32,
    },
    /// The architecture's action dimension is not this build's `ACTION_DIM`.
    ActionDim {
        /// The file's `action_dim`.
        file: u32,
        /// This build's `ACTION_DIM`.
        build: u32,
    },
    /// The golden-vector self-test failed.
    SelfTest(SelfTestError),
    /// The autopilot configuration is unusable; the label names the parameter.
    Config(&'static str),
}

impl core::fmt::Display for LoadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Policy(e) => write!(f, "policy refused: {e}"),
            Self::ObsDim { file, build } => write!(
                f,
                "policy observation dimension {file}, this build needs {build}"
            ),
            Self::ActionDim { file, build } => {
                write!(
                    f,
                    "policy action dimension {file}, this build needs {build}"
                )
            }
            Self::SelfTest(e) => write!(f, "policy self-test failed: {e}"),
            Self::Config(what) => write!(f, "bad autopilot configuration: {what}"),
        }
    }
}

impl std::error::Error for LoadError {}

impl From<PolicyError> for LoadError {
    fn from(e: PolicyError) -> Self {
        Self::Policy(e)
    }
}

/// How the golden-vector self-test failed (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelfTestError {
    /// A mean or value was NaN or infinite at this step.
    NonFiniteOutput {
        /// Step of the golden sequence.
        step: usize,
    },
    /// The state left its bounds (`|h| > 1` or `c` non-finite) at this step.
    StateOutOfBounds {
        /// Step of the golden sequence.
        step: usize,
    },
    /// `reset` left a non-zero state.
    ResetIncomplete,
    /// The second run differed from the first at this step.
    NotReproducible {
        /// Step of the golden sequence.
        step: usize,
    },
}

impl core::fmt::Display for SelfTestError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteOutput { step } => write!(f, "non-finite output at step {step}"),
            Self::StateOutOfBounds { step } => {
                write!(f, "recurrent state out of bounds at step {step}")
            }
            Self::ResetIncomplete => write!(f, "reset left a non-zero state"),
            Self::NotReproducible { step } => {
                write!(f, "second run differs from the first at step {step}")
            }
        }
    }
}

/// A few outputs of the self-test, for tools to print and compare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoldenReport {
    /// Mean at step 0.
    pub first_mean: [f32; ACTION_DIM],
    /// Value at step 0.
    pub first_value: f32,
    /// Mean at the last step.
    pub last_mean: [f32; ACTION_DIM],
    /// Value at the last step.
    pub last_value: f32,
}

/// A 64-bit mix (SplitMix64's finaliser): pure integer arithmetic, the same everywhere.
const fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Observation `step` of the golden sequence: values in `[-1, 1]` from an integer hash
/// of `(step, index)`; every eighth step (`step % 8 == 7`) is saturated at
/// `±MOTION_CLIP` with alternating signs. Bit-identical on every platform.
pub fn golden_observation(step: usize) -> [f32; OBS_DIM] {
    let mut o = [0.0f32; OBS_DIM];
    for (k, v) in o.iter_mut().enumerate() {
        if step % 8 == 7 {
            *v = if (k + step).is_multiple_of(2) {
                MOTION_CLIP
            } else {
                -MOTION_CLIP
            };
        } else {
            let h = mix(((step as u64) << 32) ^ k as u64 ^ 0x005E_ED0F_607D);
            *v = (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0;
        }
    }
    o
}

fn state_in_bounds(net: &Network) -> bool {
    net.hidden_state().iter().all(|h| h.abs() <= 1.0)
        && net.cell_state().iter().all(|c| c.is_finite())
}

/// Runs the golden-vector self-test (see the module docs); leaves the network reset.
pub fn self_test(net: &mut Network) -> Result<GoldenReport, SelfTestError> {
    let mut first = [[0.0f32; ACTION_DIM + 1]; GOLDEN_STEPS];
    net.reset();
    for (step, out) in first.iter_mut().enumerate() {
        let (mean, value) = net.step(&golden_observation(step));
        if !(mean.iter().all(|m| m.is_finite()) && value.is_finite()) {
            return Err(SelfTestError::NonFiniteOutput { step });
        }
        if !state_in_bounds(net) {
            return Err(SelfTestError::StateOutOfBounds { step });
        }
        for (o, v) in out.iter_mut().zip(mean.iter().chain([&value])) {
            *o = *v;
        }
    }
    net.reset();
    if !(net.hidden_state().iter().all(|&h| h == 0.0) && net.cell_state().iter().all(|&c| c == 0.0))
    {
        return Err(SelfTestError::ResetIncomplete);
    }
    for (step, want) in first.iter().enumerate() {
        let (mean, value) = net.step(&golden_observation(step));
        let same = mean
            .iter()
            .chain([&value])
            .zip(want)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            return Err(SelfTestError::NotReproducible { step });
        }
    }
    net.reset();
    let pick = |row: Option<&[f32; ACTION_DIM + 1]>| {
        let row = row.copied().unwrap_or([f32::NAN; ACTION_DIM + 1]);
        let mut mean = [0.0f32; ACTION_DIM];
        mean.iter_mut().zip(row).for_each(|(m, v)| *m = v);
        (mean, row.last().copied().unwrap_or(f32::NAN))
    };
    let (first_mean, first_value) = pick(first.first());
    let (last_mean, last_value) = pick(first.last());
    Ok(GoldenReport {
        first_mean,
        first_value,
        last_mean,
        last_value,
    })
}

/// Reads a policy file for this build: the protocol's validating reader with this
/// build's observation layout and the caller's decision period, then [`Network::new`]
/// and the [`self_test`]. Returns the network (reset) and the self-test's report.
pub fn load_with_report(
    bytes: &[u8],
    tick_period_ns: u64,
) -> Result<(Network, GoldenReport), LoadError> {
    let expect = Expect {
        layout: ObservationLayout::CURRENT,
        tick_period_ns: Some(tick_period_ns),
    };
    let policy = Policy::from_bytes(bytes, &expect)?;
    from_policy(&policy)
}

/// [`load_with_report`] without the report.
pub fn load(bytes: &[u8], tick_period_ns: u64) -> Result<Network, LoadError> {
    load_with_report(bytes, tick_period_ns).map(|(n, _)| n)
}

/// Builds and self-tests the network of an in-memory policy (which
/// [`Network::new`] validates). The layout and tick checks of a file are the caller's.
pub fn from_policy(policy: &Policy) -> Result<(Network, GoldenReport), LoadError> {
    let mut net = Network::new(policy)?;
    let report = self_test(&mut net).map_err(LoadError::SelfTest)?;
    Ok((net, report))
}
