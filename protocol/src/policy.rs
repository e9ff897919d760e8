//! The policy-file format: a `safetensors` file (so numpy/torch open it) with required
//! metadata and a SHA-256 over everything that defines the policy; a writer and a
//! validating reader.
//!
//! Architecture invariant: this doc comment is the one place that fixes the network's
//! structure, the LSTM gate order and the weight layout. The trainer's batched kernels
//! and the onboard single-step reference both implement exactly this.
//!
//! # Network
//!
//! ```text
//! x  [I0]   observation (protocol::observe), I0 = obs_dim
//! e  = tanh(W_enc x + b_enc)              [E]    only if encoder_dim E > 0; else e = x
//! LSTM over e, hidden H, state (h, c), zero at episode start:
//!   z  = W_ih e + W_hh h + b              [4H]   gates stacked in the order i, f, g, o
//!   i  = sigmoid(z[0H..1H])   input gate
//!   f  = sigmoid(z[1H..2H])   forget gate
//!   g  = tanh   (z[2H..3H])   cell candidate
//!   o  = sigmoid(z[3H..4H])   output gate
//!   c' = f * c + i * g ;  h' = o * tanh(c')
//! y1 = tanh(W_fc1 h' + b_fc1)             [F1]
//! y2 = tanh(W_fc2 y1 + b_fc2)             [F2]
//! mean  = W_mu y2 + b_mu                  [A]    Gaussian mean, normalised action space
//! std   = exp(log_std)                    [A]    state-independent, learned
//! value = W_v y2 + b_v                    [1]
//! ```
//!
//! The deterministic (deployed) action is `mean`, clipped to `[-1, 1]` and scaled by the
//! file's [`ActionSpec`].
//!
//! An architecture with `memory = false` (the memoryless ablation) resets `(h, c)` to
//! zero before *every* step, so `h' = o * tanh(i * g)` depends on this tick's input
//! alone: the same layers as a feed-forward network.
//!
//! # Tensors
//!
//! All `F32`, little-endian, row-major; every weight is `[out, in]` (PyTorch `nn.Linear`
//! and `nn.LSTM` convention, so `weight_ih` loads into `torch.nn.LSTM.weight_ih_l0` and
//! `bias` into `bias_ih_l0` with `bias_hh_l0 = 0`):
//!
//! | name               | shape      |
//! |--------------------|------------|
//! | `encoder.weight`   | `[E, I0]` (only if E > 0) |
//! | `encoder.bias`     | `[E]`      |
//! | `lstm.weight_ih`   | `[4H, I]`, `I = E` or `I0` |
//! | `lstm.weight_hh`   | `[4H, H]`  |
//! | `lstm.bias`        | `[4H]` (the sum of PyTorch's two biases) |
//! | `fc1.weight`       | `[F1, H]`  |
//! | `fc1.bias`         | `[F1]`     |
//! | `fc2.weight`       | `[F2, F1]` |
//! | `fc2.bias`         | `[F2]`     |
//! | `actor.mean.weight`| `[A, F2]`  |
//! | `actor.mean.bias`  | `[A]`      |
//! | `actor.log_std`    | `[A]`      |
//! | `critic.weight`    | `[1, F2]`  |
//! | `critic.bias`      | `[1]`      |
//!
//! # Metadata (`__metadata__`, all values strings)
//!
//! | key | value |
//! |-----|-------|
//! | `portpilot.format_version` | [`FORMAT_VERSION`] in decimal |
//! | `portpilot.architecture` | JSON [`Architecture`] (with its derived layer list) |
//! | `portpilot.tick_period_ns` | decision period, decimal ns |
//! | `portpilot.observation_layout` | JSON [`ObservationLayout`] |
//! | `portpilot.action_spec` | JSON [`ActionSpec`] |
//! | `portpilot.provenance` | JSON [`Provenance`] (command, seed, steps, git revision) |
//! | `portpilot.sha256` | lowercase hex SHA-256, see below |
//!
//! The SHA-256 covers every other metadata entry (in key order: key, `0x00`, value,
//! `0x00`) and then every tensor in the table's order (name, `0x00`, rank and dims as
//! `u64` LE, the raw data). Any corruption of what defines the policy — weights,
//! shapes, architecture, layout, tick, action scaling, provenance — is therefore caught.
//!
//! # Refusals, in checking order
//!
//! unparsable file ([`PolicyError::Header`]) -> missing or unparsable metadata ->
//! format version -> architecture -> missing / unexpected tensors, dtype, shape ->
//! checksum -> non-finite values -> action scaling -> observation layout -> tick period.

use crate::action::{ACTION_DIM, ActionSpec};
use crate::observation::ObservationLayout;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::HashMap;

/// Version of this file format.
pub const FORMAT_VERSION: u32 = 1;

const KEY_FORMAT: &str = "portpilot.format_version";
const KEY_ARCH: &str = "portpilot.architecture";
const KEY_TICK: &str = "portpilot.tick_period_ns";
const KEY_LAYOUT: &str = "portpilot.observation_layout";
const KEY_ACTION: &str = "portpilot.action_spec";
const KEY_PROVENANCE: &str = "portpilot.provenance";
const KEY_SHA: &str = "portpilot.sha256";

/// Largest accepted layer width: bounds memory before anything is allocated.
pub const MAX_WIDTH: u32 = 4096;

/// Network dimensions (see the module docs for the structure).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Architecture {
    /// Observation dimension `I0`.
    pub obs_dim: u32,
    /// Encoder width `E`; 0 means no encoder.
    pub encoder_dim: u32,
    /// LSTM hidden size `H`.
    pub hidden: u32,
    /// Widths `[F1, F2]` of the two fully connected layers after the LSTM.
    pub fc: [u32; 2],
    /// Action dimension `A`.
    pub action_dim: u32,
    /// Whether the LSTM carries its state from tick to tick (`true`, the policy), or
    /// starts every tick from the zero state (`false`: the memoryless ablation, a
    /// feed-forward network of the same layers). Default `true`.
    #[serde(default = "carries_state")]
    pub memory: bool,
    /// Derived layer list, e.g. `["encoder 106->128 tanh", "lstm 128->128", ...]`;
    /// must equal [`Architecture::layer_list`] of the dimensions above.
    pub layers: Vec<String>,
}

fn carries_state() -> bool {
    true
}

impl Architecture {
    /// An architecture with its layer list filled in.
    pub fn new(obs_dim: u32, encoder_dim: u32, hidden: u32, fc: [u32; 2], action_dim: u32) -> Self {
        let mut a = Self {
            obs_dim,
            encoder_dim,
            hidden,
            fc,
            action_dim,
            memory: true,
            layers: Vec::new(),
        };
        a.layers = a.layer_list();
        a
    }

    /// The same network with its LSTM state reset before every tick (no memory).
    pub fn memoryless(mut self) -> Self {
        self.memory = false;
        self.layers = self.layer_list();
        self
    }

    /// LSTM input width `I` (`E` with an encoder, else `I0`).
    pub fn lstm_input(&self) -> usize {
        if self.encoder_dim > 0 {
            self.encoder_dim as usize
        } else {
            self.obs_dim as usize
        }
    }

    /// The layer list these dimensions imply.
    pub fn layer_list(&self) -> Vec<String> {
        let mut l = Vec::new();
        if self.encoder_dim > 0 {
            l.push(format!(
                "encoder {}->{} tanh",
                self.obs_dim, self.encoder_dim
            ));
        }
        if self.memory {
            l.push(format!("lstm {}->{}", self.lstm_input(), self.hidden));
        } else {
            l.push(format!(
                "lstm {}->{} state reset every step",
                self.lstm_input(),
                self.hidden
            ));
        }
        l.push(format!("fc1 {}->{} tanh", self.hidden, self.fc[0]));
        l.push(format!("fc2 {}->{} tanh", self.fc[0], self.fc[1]));
        l.push(format!("actor.mean {}->{}", self.fc[1], self.action_dim));
        l.push(format!("actor.log_std {}", self.action_dim));
        l.push(format!("critic {}->1", self.fc[1]));
        l
    }

    /// Every tensor of this architecture, with its shape, in file order.
    pub fn tensor_specs(&self) -> Vec<(&'static str, Vec<usize>)> {
        let (i0, e, h) = (
            self.obs_dim as usize,
            self.encoder_dim as usize,
            self.hidden as usize,
        );
        let (f1, f2, a) = (
            self.fc[0] as usize,
            self.fc[1] as usize,
            self.action_dim as usize,
        );
        let mut s = Vec::with_capacity(14);
        if e > 0 {
            s.push(("encoder.weight", vec![e, i0]));
            s.push(("encoder.bias", vec![e]));
        }
        s.push(("lstm.weight_ih", vec![4 * h, self.lstm_input()]));
        s.push(("lstm.weight_hh", vec![4 * h, h]));
        s.push(("lstm.bias", vec![4 * h]));
        s.push(("fc1.weight", vec![f1, h]));
        s.push(("fc1.bias", vec![f1]));
        s.push(("fc2.weight", vec![f2, f1]));
        s.push(("fc2.bias", vec![f2]));
        s.push(("actor.mean.weight", vec![a, f2]));
        s.push(("actor.mean.bias", vec![a]));
        s.push(("actor.log_std", vec![a]));
        s.push(("critic.weight", vec![1, f2]));
        s.push(("critic.bias", vec![1]));
        s
    }

    fn check(&self) -> Result<(), PolicyError> {
        let widths = [
            self.obs_dim,
            self.hidden,
            self.fc[0],
            self.fc[1],
            self.action_dim,
        ];
        if widths.iter().any(|&w| w == 0 || w > MAX_WIDTH) || self.encoder_dim > MAX_WIDTH {
            return Err(PolicyError::BadArchitecture(
                "a layer width is 0 or above MAX_WIDTH",
            ));
        }
        if self.action_dim as usize != ACTION_DIM {
            return Err(PolicyError::BadArchitecture(
                "action_dim is not this build's ACTION_DIM",
            ));
        }
        if self.layers != self.layer_list() {
            return Err(PolicyError::BadArchitecture(
                "layer list does not match the dimensions",
            ));
        }
        Ok(())
    }
}

/// Where a policy came from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The command line that trained it.
    pub command: String,
    /// The training seed.
    pub seed: u64,
    /// Agent steps trained.
    pub steps: u64,
    /// Source revision of the trainer (`git describe`), or `"unknown"`.
    pub git_rev: String,
}

/// A policy: its metadata and its weights, in the tensor table's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// Dimensions.
    pub arch: Architecture,
    /// Decision period the policy was trained at, ns.
    pub tick_period_ns: u64,
    /// Observation layout the policy was trained with.
    pub layout: ObservationLayout,
    /// Scaling of the normalised action.
    pub action: ActionSpec,
    /// Training provenance.
    pub provenance: Provenance,
    /// `(name, values)` for every tensor of `arch.tensor_specs()`, in that order.
    pub tensors: Vec<(&'static str, Vec<f32>)>,
}

/// What the loader requires of a file beyond its own integrity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expect {
    /// The observation layout of this build.
    pub layout: ObservationLayout,
    /// The decision period the caller will run at, ns; `None` accepts the file's.
    pub tick_period_ns: Option<u64>,
}

impl Default for Expect {
    fn default() -> Self {
        Self {
            layout: ObservationLayout::CURRENT,
            tick_period_ns: Some(crate::TICK_PERIOD_NS),
        }
    }
}

/// A tensor shape in an error message (rank and up to four dimensions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// Number of dimensions.
    pub rank: usize,
    /// The first (up to) four dimensions; the rest zero.
    pub dims: [usize; 4],
}

impl Shape {
    fn of(dims: &[usize]) -> Self {
        let mut d = [0usize; 4];
        for (slot, &v) in d.iter_mut().zip(dims) {
            *slot = v;
        }
        Self {
            rank: dims.len(),
            dims: d,
        }
    }
}

impl core::fmt::Display for Shape {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "[")?;
        for (i, d) in self.dims.iter().take(self.rank.min(4)).enumerate() {
            if i > 0 {
                write!(f, ", ")?;
            }
            write!(f, "{d}")?;
        }
        if self.rank > 4 {
            write!(f, ", ...")?;
        }
        write!(f, "]")
    }
}

/// Why a policy file was refused (or could not be written).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PolicyError {
    /// Not a readable safetensors file (truncated, bad header, bad offsets); the label
    /// says which check of the container failed.
    Header(&'static str),
    /// A required metadata entry is absent.
    MissingMetadata(&'static str),
    /// A metadata entry is present but does not parse.
    BadMetadata(&'static str),
    /// The file's format version is not this build's.
    UnsupportedFormat(u32),
    /// The architecture's dimensions are unusable or inconsistent.
    BadArchitecture(&'static str),
    /// A tensor the architecture needs is absent.
    MissingTensor(&'static str),
    /// The file holds tensors the architecture does not define.
    UnexpectedTensors(usize),
    /// A tensor is not `F32`.
    WrongDtype(&'static str),
    /// A tensor's shape is not the architecture's.
    WrongShape {
        /// The tensor.
        tensor: &'static str,
        /// The shape the architecture implies.
        expected: Shape,
        /// The shape in the file.
        got: Shape,
    },
    /// The SHA-256 in the metadata does not match the content.
    ChecksumMismatch,
    /// A weight is NaN or infinite.
    NonFinite {
        /// The tensor.
        tensor: &'static str,
        /// Flat index of the first bad value.
        index: usize,
    },
    /// The action scaling is not finite and increasing.
    BadActionSpec,
    /// The file's observation layout differs from this build's.
    LayoutMismatch {
        /// The file's layout.
        file: ObservationLayout,
        /// This build's layout.
        build: ObservationLayout,
    },
    /// The file's decision period differs from the caller's.
    TickMismatch {
        /// The file's period, ns.
        file_ns: u64,
        /// The caller's period, ns.
        expected_ns: u64,
    },
}

impl core::fmt::Display for PolicyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Header(what) => write!(f, "not a valid safetensors policy file: {what}"),
            Self::MissingMetadata(k) => write!(f, "policy file lacks metadata `{k}`"),
            Self::BadMetadata(k) => write!(f, "policy metadata `{k}` does not parse"),
            Self::UnsupportedFormat(v) => {
                write!(
                    f,
                    "policy format version {v} (this build reads {FORMAT_VERSION})"
                )
            }
            Self::BadArchitecture(why) => write!(f, "bad policy architecture: {why}"),
            Self::MissingTensor(t) => write!(f, "policy file lacks tensor `{t}`"),
            Self::UnexpectedTensors(n) => {
                write!(
                    f,
                    "policy file holds {n} tensor(s) the architecture does not define"
                )
            }
            Self::WrongDtype(t) => write!(f, "tensor `{t}` is not F32"),
            Self::WrongShape {
                tensor,
                expected,
                got,
            } => {
                write!(
                    f,
                    "tensor `{tensor}` has shape {got}, architecture needs {expected}"
                )
            }
            Self::ChecksumMismatch => write!(
                f,
                "policy SHA-256 does not match its content: file is corrupt"
            ),
            Self::NonFinite { tensor, index } => {
                write!(
                    f,
                    "tensor `{tensor}` holds a non-finite value at index {index}"
                )
            }
            Self::BadActionSpec => write!(f, "policy action scaling is not finite and increasing"),
            Self::LayoutMismatch { file, build } => write!(
                f,
                "observation layout mismatch: file {file:?}, this build {build:?}"
            ),
            Self::TickMismatch {
                file_ns,
                expected_ns,
            } => write!(
                f,
                "tick period mismatch: policy trained at {} ms, running at {} ms",
                *file_ns as f64 / 1e6,
                *expected_ns as f64 / 1e6
            ),
        }
    }
}

impl std::error::Error for PolicyError {}

fn header_label(e: &safetensors::SafeTensorError) -> &'static str {
    use safetensors::SafeTensorError as E;
    match e {
        E::InvalidHeader(_) => "header is not UTF-8",
        E::InvalidHeaderDeserialization(_) | E::JsonError(_) => "header is not valid JSON",
        E::HeaderTooLarge => "header too large",
        E::HeaderTooSmall => "file shorter than its header length field",
        E::InvalidHeaderLength => "header length field exceeds the file",
        E::TensorNotFound(_) => "tensor not found",
        E::TensorInvalidInfo => "tensor dtype/shape/offsets disagree",
        E::InvalidOffset(_) => "tensor offsets invalid",
        E::InvalidTensorView(..) => "tensor size does not match its shape",
        E::MetadataIncompleteBuffer => "tensor data does not cover the file (truncated?)",
        E::ValidationOverflow => "tensor shape overflows",
        E::MisalignedSlice => "misaligned tensor",
        _ => "unreadable container",
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// SHA-256 over the metadata entries (except the checksum) and the tensors.
fn digest(meta: &HashMap<String, String>, tensors: &[(&str, &[usize], &[u8])]) -> String {
    let mut h = Sha256::new();
    let mut keys: Vec<&String> = meta.keys().filter(|k| k.as_str() != KEY_SHA).collect();
    keys.sort();
    for k in keys {
        h.update(k.as_bytes());
        h.update([0u8]);
        h.update(meta.get(k).map(String::as_bytes).unwrap_or_default());
        h.update([0u8]);
    }
    for (name, shape, data) in tensors {
        h.update(name.as_bytes());
        h.update([0u8]);
        h.update((shape.len() as u64).to_le_bytes());
        for &d in *shape {
            h.update((d as u64).to_le_bytes());
        }
        h.update(data);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The file with its JSON header's keys in sorted order. The safetensors writer keeps
/// metadata in a hash map, whose order changes from run to run; sorted, the same
/// policy always has the same bytes. The header's length is unchanged (the same entries,
/// compact, padded with spaces to its old length), so every data offset stays valid.
fn canonical(mut file: Vec<u8>) -> Vec<u8> {
    let Some(len) = file
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
    else {
        return file;
    };
    let Some(header) = file.get(8..8 + len) else {
        return file;
    };
    // serde_json's map is ordered by key.
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(header) else {
        return file;
    };
    let Ok(mut sorted) = serde_json::to_vec(&value) else {
        return file;
    };
    if sorted.len() > len {
        return file;
    }
    sorted.resize(len, b' ');
    if let Some(dst) = file.get_mut(8..8 + len) {
        dst.copy_from_slice(&sorted);
    }
    file
}

fn json<T: Serialize>(v: &T) -> String {
    // Serialising these plain structs cannot fail; an empty string would be refused on read.
    serde_json::to_string(v).unwrap_or_default()
}

impl Policy {
    /// The values of a tensor by name.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.tensors
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Checks that the tensors match the architecture in names, order, sizes and
    /// finiteness, and that the metadata is consistent.
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.arch.check()?;
        let specs = self.arch.tensor_specs();
        if self.tensors.len() > specs.len() {
            return Err(PolicyError::UnexpectedTensors(
                self.tensors.len() - specs.len(),
            ));
        }
        for (name, shape) in &specs {
            let Some(v) = self.tensor(name) else {
                return Err(PolicyError::MissingTensor(name));
            };
            let n: usize = shape.iter().product();
            if v.len() != n {
                return Err(PolicyError::WrongShape {
                    tensor: name,
                    expected: Shape::of(shape),
                    got: Shape::of(&[v.len()]),
                });
            }
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(PolicyError::NonFinite {
                    tensor: name,
                    index,
                });
            }
        }
        if !self.action.is_valid() {
            return Err(PolicyError::BadActionSpec);
        }
        Ok(())
    }

    /// Writes the policy file's bytes; refuses an inconsistent or non-finite policy.
    pub fn to_bytes(&self) -> Result<Vec<u8>, PolicyError> {
        self.validate()?;
        Ok(self.encode())
    }

    /// Serialises without validation (the writer validates first; tests use this to
    /// build corrupt files with a correct checksum).
    fn encode(&self) -> Vec<u8> {
        let mut meta = HashMap::new();
        meta.insert(KEY_FORMAT.to_string(), FORMAT_VERSION.to_string());
        meta.insert(KEY_ARCH.to_string(), json(&self.arch));
        meta.insert(KEY_TICK.to_string(), self.tick_period_ns.to_string());
        meta.insert(KEY_LAYOUT.to_string(), json(&self.layout));
        meta.insert(KEY_ACTION.to_string(), json(&self.action));
        meta.insert(KEY_PROVENANCE.to_string(), json(&self.provenance));
        let specs = self.arch.tensor_specs();
        let bytes: Vec<(&'static str, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(name, v)| {
                let shape = specs
                    .iter()
                    .find(|(n, s)| n == name && s.iter().product::<usize>() == v.len())
                    .map(|(_, s)| s.clone())
                    .unwrap_or_else(|| vec![v.len()]);
                (*name, shape, f32_bytes(v))
            })
            .collect();
        let refs: Vec<(&str, &[usize], &[u8])> = bytes
            .iter()
            .map(|(n, s, d)| (*n, s.as_slice(), d.as_slice()))
            .collect();
        meta.insert(KEY_SHA.to_string(), digest(&meta, &refs));
        let views: Vec<(&str, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .filter_map(|(n, s, d)| {
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), d)
                    .ok()
                    .map(|v| (*n, v))
            })
            .collect();
        canonical(safetensors::serialize(views, Some(meta)).unwrap_or_default())
    }

    /// Reads and validates a policy file's bytes.
    pub fn from_bytes(bytes: &[u8], expect: &Expect) -> Result<Self, PolicyError> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| PolicyError::Header(header_label(&e)))?;
        let (_, md) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| PolicyError::Header(header_label(&e)))?;
        let meta = md.metadata().clone().unwrap_or_default();
        let get = |k: &'static str| meta.get(k).ok_or(PolicyError::MissingMetadata(k));
        let format: u32 = get(KEY_FORMAT)?
            .parse()
            .map_err(|_| PolicyError::BadMetadata(KEY_FORMAT))?;
        let arch_s = get(KEY_ARCH)?;
        let tick_s = get(KEY_TICK)?;
        let layout_s = get(KEY_LAYOUT)?;
        let action_s = get(KEY_ACTION)?;
        let prov_s = get(KEY_PROVENANCE)?;
        let sha = get(KEY_SHA)?;
        if format != FORMAT_VERSION {
            return Err(PolicyError::UnsupportedFormat(format));
        }
        let arch: Architecture =
            serde_json::from_str(arch_s).map_err(|_| PolicyError::BadMetadata(KEY_ARCH))?;
        let tick_period_ns: u64 = tick_s
            .parse()
            .map_err(|_| PolicyError::BadMetadata(KEY_TICK))?;
        let layout: ObservationLayout =
            serde_json::from_str(layout_s).map_err(|_| PolicyError::BadMetadata(KEY_LAYOUT))?;
        let action: ActionSpec =
            serde_json::from_str(action_s).map_err(|_| PolicyError::BadMetadata(KEY_ACTION))?;
        let provenance: Provenance =
            serde_json::from_str(prov_s).map_err(|_| PolicyError::BadMetadata(KEY_PROVENANCE))?;
        arch.check()?;

        let specs = arch.tensor_specs();
        let n_file = st.len();
        let mut views = Vec::with_capacity(specs.len());
        for (name, shape) in &specs {
            let view = st
                .tensor(name)
                .map_err(|_| PolicyError::MissingTensor(name))?;
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(PolicyError::WrongDtype(name));
            }
            if view.shape() != shape.as_slice() {
                return Err(PolicyError::WrongShape {
                    tensor: name,
                    expected: Shape::of(shape),
                    got: Shape::of(view.shape()),
                });
            }
            views.push((*name, view));
        }
        if n_file > specs.len() {
            return Err(PolicyError::UnexpectedTensors(n_file - specs.len()));
        }
        let refs: Vec<(&str, &[usize], &[u8])> = views
            .iter()
            .map(|(n, v)| (*n, v.shape(), v.data()))
            .collect();
        if digest(&meta, &refs) != *sha {
            return Err(PolicyError::ChecksumMismatch);
        }
        let mut tensors = Vec::with_capacity(views.len());
        for (name, view) in &views {
            let (chunks, _) = view.data().as_chunks::<4>();
            let values: Vec<f32> = chunks.iter().map(|c| f32::from_le_bytes(*c)).collect();
            if let Some(index) = values.iter().position(|x| !x.is_finite()) {
                return Err(PolicyError::NonFinite {
                    tensor: name,
                    index,
                });
            }
            tensors.push((*name, values));
        }
        if !action.is_valid() {
            return Err(PolicyError::BadActionSpec);
        }
        if layout != expect.layout {
            return Err(PolicyError::LayoutMismatch {
                file: layout,
                build: expect.layout,
            });
        }
        if let Some(expected_ns) = expect.tick_period_ns
            && tick_period_ns != expected_ns
        {
            return Err(PolicyError::TickMismatch {
                file_ns: tick_period_ns,
                expected_ns,
            });
        }
        Ok(Self {
            arch,
            tick_period_ns,
            layout,
            action,
            provenance,
            tensors,
        })
    }
}

#[cfg(test)]
mod tests;
