//! A trained feed-forward baseline policy ([`TrainedActor`]: SAC, DDPG or plain PPO),
//! acting deterministically as a [`Pilot`], and its file format ([`ActorFile`]).
//!
//! # The actor file
//!
//! ```text
//! offset  size  field
//! 0       4     magic "PPMA"
//! 4       4     version u32 LE (1)
//! 8       8     header_len u64 LE
//! 16      H     header: JSON ActorHeader (algo, head, layer sizes, activation,
//!               observation layout, action spec, provenance)
//! 16+H    8     n_params u64 LE (must equal the weights and biases of `sizes`)
//! 24+H    4n    parameters, f32 LE, the `Mlp` layout (W_l [out, in] row-major, then b_l)
//! 24+H+4n 4     crc32c u32 LE over every byte before it
//! ```
//!
//! Reading refuses, each with its own [`ActorFileError`]: another magic, another
//! version, a truncated file, a checksum mismatch (any flipped byte), an unparsable
//! header, layer sizes that do not fit the observation, the head or the parameter count,
//! a non-finite weight, an invalid action scaling, or an observation layout other than
//! the one this build's `observe` produces.

use super::mlp::{Activation, Init, Mlp, MlpCache};
use crate::eval::{Pilot, PilotInput};
use portpilot_protocol::crc32c::crc32c;
use portpilot_protocol::policy::Provenance;
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM, ObservationLayout};
use serde::{Deserialize, Serialize};

/// What the actor's output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorHead {
    /// `A` outputs, the action is their `tanh` (DDPG).
    Deterministic,
    /// `2A` outputs, mean then log-std pre-activations; the deterministic action is
    /// `tanh(mean)` (SAC).
    SquashedGaussian,
    /// `A + 1` outputs, the Gaussian mean then the state value (plain PPO's shared
    /// trunk); the deterministic action is the mean clipped to `[-1, 1]`, as the
    /// proposed policy's.
    GaussianValue,
}

impl ActorHead {
    /// Output width of a network with this head.
    pub fn outputs(self) -> usize {
        match self {
            Self::Deterministic => ACTION_DIM,
            Self::SquashedGaussian => 2 * ACTION_DIM,
            Self::GaussianValue => ACTION_DIM + 1,
        }
    }
}

/// A trained baseline policy, acting deterministically.
#[derive(Debug, Clone)]
pub struct TrainedActor {
    /// The actor network.
    net: Mlp,
    /// Its output layout.
    head: ActorHead,
    /// The scaling of its normalised actions.
    spec: ActionSpec,
    /// Forward buffers.
    cache: MlpCache,
}

impl TrainedActor {
    /// Wraps an actor network whose outputs follow `head` (actions scaled by the default
    /// [`ActionSpec`], as every baseline trains).
    ///
    /// # Panics
    ///
    /// If the network's widths do not match the observation, or its output width the head.
    pub fn new(net: Mlp, head: ActorHead) -> Self {
        assert_eq!(
            net.input_dim(),
            OBS_DIM,
            "actor input is not the observation"
        );
        assert_eq!(
            net.output_dim(),
            head.outputs(),
            "actor output does not match its head"
        );
        let cache = net.cache(64);
        Self {
            net,
            head,
            spec: ActionSpec::default(),
            cache,
        }
    }

    /// The actor network.
    pub fn net(&self) -> &Mlp {
        &self.net
    }

    /// The output layout.
    pub fn head(&self) -> ActorHead {
        self.head
    }

    /// The scaling of the actor's normalised actions.
    pub fn spec(&self) -> ActionSpec {
        self.spec
    }

    /// Deterministic actions `out_actions [n_agents, ACTION_DIM]` in `[-1, 1]` for
    /// `obs [n_agents, OBS_DIM]`.
    pub fn act(&mut self, obs: &[f32], n_agents: usize, out_actions: &mut [f32]) {
        let y = self.net.forward(obs, n_agents, &mut self.cache);
        let w = self.net.output_dim();
        for (row, out) in y
            .chunks_exact(w)
            .zip(out_actions.chunks_exact_mut(ACTION_DIM))
        {
            for (o, &m) in out.iter_mut().zip(&row[..ACTION_DIM]) {
                *o = match self.head {
                    ActorHead::Deterministic | ActorHead::SquashedGaussian => m.tanh(),
                    ActorHead::GaussianValue => m.clamp(-1.0, 1.0),
                };
            }
        }
    }
}

impl Pilot for TrainedActor {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, _agent: usize) {
        // Feed-forward: nothing is remembered between ticks.
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        let n = input.obs.len() / OBS_DIM;
        TrainedActor::act(self, input.obs, n, actions);
    }
}

const MAGIC: &[u8; 4] = b"PPMA";
const VERSION: u32 = 1;

/// The JSON header of an actor file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActorHeader {
    algo: String,
    head: ActorHead,
    sizes: Vec<usize>,
    activation: Activation,
    observation_layout: ObservationLayout,
    action_spec: ActionSpec,
    provenance: Provenance,
}

/// Why an actor file was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ActorFileError {
    /// The file does not start with the actor magic `PPMA`.
    NotAnActorFile,
    /// A version this build does not read.
    UnsupportedVersion(u32),
    /// The file ends before its declared contents.
    Truncated,
    /// The CRC-32C trailer does not match (a torn or damaged file).
    ChecksumMismatch,
    /// The JSON header does not parse.
    BadHeader,
    /// The layer sizes do not fit the observation, the head, or the parameter count.
    BadShape,
    /// A weight is NaN or infinite (its index).
    NonFinite(usize),
    /// The action scaling is invalid.
    BadActionSpec,
    /// The actor was trained on another observation layout.
    LayoutMismatch,
}

impl core::fmt::Display for ActorFileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotAnActorFile => f.write_str("not a portpilot actor file (bad magic)"),
            Self::UnsupportedVersion(v) => write!(f, "actor file version {v} is not supported"),
            Self::Truncated => f.write_str("actor file truncated"),
            Self::ChecksumMismatch => f.write_str("actor file checksum mismatch (corrupt)"),
            Self::BadHeader => f.write_str("actor file header does not parse"),
            Self::BadShape => f.write_str("actor file layer sizes do not fit its contents"),
            Self::NonFinite(i) => write!(f, "actor file weight {i} is not finite"),
            Self::BadActionSpec => f.write_str("actor file action scaling is invalid"),
            Self::LayoutMismatch => f.write_str("actor was trained on another observation layout"),
        }
    }
}

impl std::error::Error for ActorFileError {}

/// A trained actor with what it was trained by: the content of an actor file.
#[derive(Debug, Clone)]
pub struct ActorFile {
    /// The policy.
    pub actor: TrainedActor,
    /// The algorithm that trained it (`"ppo"`, `"sac"`, `"ddpg"`).
    pub algo: String,
    /// Command, seed, steps and source revision of the training run.
    pub provenance: Provenance,
}

impl ActorFile {
    /// Whether `bytes` start like an actor file.
    pub fn sniff(bytes: &[u8]) -> bool {
        bytes.starts_with(MAGIC)
    }

    /// The file's bytes (layout in the module doc).
    pub fn to_bytes(&self) -> Vec<u8> {
        let net = self.actor.net();
        let header = ActorHeader {
            algo: self.algo.clone(),
            head: self.actor.head(),
            sizes: net.sizes().to_vec(),
            activation: net.activation(),
            observation_layout: ObservationLayout::CURRENT,
            action_spec: self.actor.spec(),
            provenance: self.provenance.clone(),
        };
        let json = serde_json::to_vec(&header).unwrap_or_default();
        let params = net.params();
        let mut b = Vec::with_capacity(28 + json.len() + 4 * params.len());
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.extend_from_slice(&(json.len() as u64).to_le_bytes());
        b.extend_from_slice(&json);
        b.extend_from_slice(&(params.len() as u64).to_le_bytes());
        for v in params {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let crc = crc32c(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Reads and validates an actor file's bytes.
    pub fn from_bytes(b: &[u8]) -> Result<Self, ActorFileError> {
        use ActorFileError as E;
        if !Self::sniff(b) {
            return Err(E::NotAnActorFile);
        }
        let u64_at = |o: usize| {
            b.get(o..o.checked_add(8)?)
                .and_then(|s| s.try_into().ok())
                .map(u64::from_le_bytes)
        };
        let version = b
            .get(4..8)
            .and_then(|s| s.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or(E::Truncated)?;
        if version != VERSION {
            return Err(E::UnsupportedVersion(version));
        }
        if b.len() < 28 {
            return Err(E::Truncated);
        }
        let (body, tail) = b.split_at(b.len() - 4);
        let crc = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
        let jl = usize::try_from(u64_at(8).ok_or(E::Truncated)?).map_err(|_| E::Truncated)?;
        let json_end = 16usize.checked_add(jl).ok_or(E::Truncated)?;
        let n = u64_at(json_end).ok_or(E::Truncated)?;
        let data_len = usize::try_from(n)
            .ok()
            .and_then(|n| n.checked_mul(4))
            .ok_or(E::Truncated)?;
        let end = json_end
            .checked_add(8)
            .and_then(|x| x.checked_add(data_len))
            .ok_or(E::Truncated)?;
        match end.cmp(&body.len()) {
            core::cmp::Ordering::Greater => return Err(E::Truncated),
            core::cmp::Ordering::Less => return Err(E::BadShape),
            core::cmp::Ordering::Equal => {}
        }
        if crc32c(body) != crc {
            return Err(E::ChecksumMismatch);
        }
        let header: ActorHeader =
            serde_json::from_slice(&body[16..json_end]).map_err(|_| E::BadHeader)?;
        let s = &header.sizes;
        let shape_ok = s.len() >= 2
            && s.iter().all(|&w| w > 0 && w <= 1 << 16)
            && s[0] == OBS_DIM
            && s[s.len() - 1] == header.head.outputs()
            && s.windows(2).map(|w| w[0] * w[1] + w[1]).sum::<usize>() == data_len / 4;
        if !shape_ok {
            return Err(E::BadShape);
        }
        let params: Vec<f32> = body[json_end + 8..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            return Err(E::NonFinite(i));
        }
        if !header.action_spec.is_valid() {
            return Err(E::BadActionSpec);
        }
        if header.observation_layout != ObservationLayout::CURRENT {
            return Err(E::LayoutMismatch);
        }
        let mut net = Mlp::new(s, header.activation, Init::FanInUniform, None, 0);
        net.params_mut().copy_from_slice(&params);
        let mut actor = TrainedActor::new(net, header.head);
        actor.spec = header.action_spec;
        Ok(Self {
            actor,
            algo: header.algo,
            provenance: header.provenance,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ActorFile {
        let net = Mlp::new(
            &[OBS_DIM, 16, ACTION_DIM + 1],
            Activation::Tanh,
            Init::XavierUniform,
            None,
            3,
        );
        ActorFile {
            actor: TrainedActor::new(net, ActorHead::GaussianValue),
            algo: "ppo".into(),
            provenance: Provenance {
                command: "test".into(),
                seed: 3,
                steps: 10,
                git_rev: "unknown".into(),
            },
        }
    }

    #[test]
    fn actor_files_round_trip_and_refuse_every_corruption() {
        let f = sample();
        let b = f.to_bytes();
        let g = ActorFile::from_bytes(&b).unwrap();
        assert_eq!(g.actor.net(), f.actor.net());
        assert_eq!(
            (g.actor.head(), g.algo.as_str()),
            (ActorHead::GaussianValue, "ppo")
        );
        assert_eq!(g.provenance, f.provenance);
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x04;
            assert!(ActorFile::from_bytes(&c).is_err(), "flip at {i} accepted");
        }
        for cut in [0, 3, 10, 30, b.len() / 2, b.len() - 1] {
            assert!(
                ActorFile::from_bytes(&b[..cut]).is_err(),
                "cut at {cut} accepted"
            );
        }
        let mut c = b.clone();
        c[4] = 9;
        assert_eq!(
            ActorFile::from_bytes(&c).unwrap_err(),
            ActorFileError::UnsupportedVersion(9)
        );
        assert_eq!(
            ActorFile::from_bytes(b"not an actor").unwrap_err(),
            ActorFileError::NotAnActorFile
        );
    }

    #[test]
    fn a_non_finite_weight_is_refused_even_with_a_valid_checksum() {
        let mut f = sample();
        let mut net = f.actor.net().clone();
        net.params_mut()[5] = f32::NAN;
        f.actor = TrainedActor::new(net, ActorHead::GaussianValue);
        assert_eq!(
            ActorFile::from_bytes(&f.to_bytes()).unwrap_err(),
            ActorFileError::NonFinite(5)
        );
    }
}
