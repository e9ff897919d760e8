//! Crash-safe checkpoints: weights, optimiser state, curriculum state and counters in one
//! file, written to a temporary name, fsynced, renamed into place and the directory
//! fsynced; every file carries a CRC-32C so a torn or corrupt one is detected and the
//! previous checkpoint used instead.
//!
//! Layout (version 2): `magic "PPCK" | version u32 | json_len u64 | json | nets u64 |
//! per network: (n_params u64 | adam_step u64 | params, Adam m, Adam v as f32 LE) |
//! crc32c u32` (the CRC covers everything before it). The JSON holds the configuration,
//! counters and curriculum; one shared network is `nets = 1`, individual policies one
//! entry per USV slot in slot order. Version 1 (one network: `json | n_f32 u64 |
//! n_params u64 | params, m, v`, its Adam step in the JSON) is still read.
//!
//! The RNG needs no state of its own: every rollout and every update derives its
//! generator from the run seed and the update index, so a resumed run draws exactly
//! what an uninterrupted one would.

use crate::config::TrainConfig;
use crate::curriculum::Scheduler;
use portpilot_protocol::crc32c::crc32c;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 4] = b"PPCK";
const VERSION: u32 = 2;
/// The single-network layout before individual policies existed.
const VERSION_1: u32 = 1;
/// Checkpoints kept on disk (the newest and its predecessor).
pub const KEEP: usize = 2;

/// Counters and curriculum of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// Configuration the run was started with.
    pub config: TrainConfig,
    /// Updates completed.
    pub updates: u64,
    /// Agent steps completed.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Adam step counter (of network 0; every network's is in [`NetState::adam_step`]).
    pub adam_step: u64,
    /// Curriculum.
    pub scheduler: Scheduler,
    /// Stage transitions so far: (update, steps, new stage, reason).
    pub transitions: Vec<(u64, u64, String, String)>,
    /// Wall-clock seconds spent before this checkpoint (over all sittings).
    pub elapsed_s: f64,
    /// The stage whose worlds were running and each world's episode counter: the one
    /// piece of world state an update's reseeding keeps (scripted encounters cycle on
    /// it), so a resumed run restores it onto the same stage's worlds. `None` in
    /// checkpoints written before it was kept.
    #[serde(default)]
    pub world_episodes: Option<(String, Vec<u64>)>,
}

/// One network's weights and optimiser state.
#[derive(Debug, Clone, PartialEq)]
pub struct NetState {
    /// Parameters.
    pub params: Vec<f32>,
    /// Adam first moments.
    pub adam_m: Vec<f32>,
    /// Adam second moments.
    pub adam_v: Vec<f32>,
    /// Adam steps taken.
    pub adam_step: u64,
}

/// A loaded checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Counters and curriculum.
    pub state: RunState,
    /// Every network, in slot order (one when shared).
    pub nets: Vec<NetState>,
}

/// Why a checkpoint could not be read.
#[derive(Debug)]
pub enum CheckpointError {
    /// The file could not be read.
    Io(std::io::Error),
    /// Not a checkpoint, truncated, or corrupt (the reason).
    Corrupt(&'static str),
}

impl core::fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "checkpoint unreadable: {e}"),
            Self::Corrupt(why) => write!(f, "checkpoint corrupt: {why}"),
        }
    }
}

impl std::error::Error for CheckpointError {}

impl Checkpoint {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let json = serde_json::to_vec(&self.state).unwrap_or_default();
        let n: usize = self
            .nets
            .iter()
            .map(|k| k.params.len() + k.adam_m.len() + k.adam_v.len())
            .sum();
        let mut b = Vec::with_capacity(28 + json.len() + 16 * self.nets.len() + 4 * n);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.extend_from_slice(&(json.len() as u64).to_le_bytes());
        b.extend_from_slice(&json);
        b.extend_from_slice(&(self.nets.len() as u64).to_le_bytes());
        for k in &self.nets {
            b.extend_from_slice(&(k.params.len() as u64).to_le_bytes());
            b.extend_from_slice(&k.adam_step.to_le_bytes());
            for v in k.params.iter().chain(&k.adam_m).chain(&k.adam_v) {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        let crc = crc32c(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parses and verifies a file's bytes (version 2, or a version-1 single network).
    pub fn from_bytes(b: &[u8]) -> Result<Self, CheckpointError> {
        let bad = CheckpointError::Corrupt;
        if b.len() < 32 || &b[..4] != MAGIC {
            return Err(bad("not a portpilot checkpoint"));
        }
        let (body, tail) = b.split_at(b.len() - 4);
        let stored = u32::from_le_bytes(tail.try_into().map_err(|_| bad("short"))?);
        if crc32c(body) != stored {
            return Err(bad("CRC mismatch (torn or damaged file)"));
        }
        let u32_at = |o: usize| {
            body.get(o..o + 4)
                .map(|s| u32::from_le_bytes(s.try_into().unwrap_or_default()))
        };
        let u64_at = |o: usize| {
            body.get(o..o + 8)
                .map(|s| u64::from_le_bytes(s.try_into().unwrap_or_default()))
        };
        let version = u32_at(4).ok_or(bad("short"))?;
        if version != VERSION && version != VERSION_1 {
            return Err(bad("unknown version"));
        }
        let jl = u64_at(8).ok_or(bad("short"))? as usize;
        let json = body
            .get(16..16usize.saturating_add(jl))
            .ok_or(bad("short"))?;
        let state: RunState =
            serde_json::from_slice(json).map_err(|_| bad("state does not parse"))?;
        let o = 16 + jl;
        let floats = |data: &[u8]| -> Vec<f32> {
            data.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        if version == VERSION_1 {
            let n = u64_at(o).ok_or(bad("short"))? as usize;
            let np = u64_at(o + 8).ok_or(bad("short"))? as usize;
            let data = body.get(o + 16..).ok_or(bad("short"))?;
            if data.len() != 4 * n || np > n || !(n - np).is_multiple_of(2) {
                return Err(bad("data length"));
            }
            let vals = floats(data);
            let nm = (n - np) / 2;
            let net = NetState {
                params: vals[..np].to_vec(),
                adam_m: vals[np..np + nm].to_vec(),
                adam_v: vals[np + nm..].to_vec(),
                adam_step: state.adam_step,
            };
            return Ok(Self {
                state,
                nets: vec![net],
            });
        }
        let count = u64_at(o).ok_or(bad("short"))?;
        let mut at = o + 8;
        let mut nets = Vec::new();
        for _ in 0..count {
            let np = u64_at(at).ok_or(bad("short"))? as usize;
            let adam_step = u64_at(at + 8).ok_or(bad("short"))?;
            let len = np.checked_mul(12).ok_or(bad("data length"))?;
            let data = body
                .get(at + 16..(at + 16).saturating_add(len))
                .ok_or(bad("data length"))?;
            let vals = floats(data);
            nets.push(NetState {
                params: vals[..np].to_vec(),
                adam_m: vals[np..2 * np].to_vec(),
                adam_v: vals[2 * np..].to_vec(),
                adam_step,
            });
            at += 16 + len;
        }
        if at != body.len() || nets.is_empty() {
            return Err(bad("data length"));
        }
        let ck = Self { state, nets };
        if !ck.is_finite() {
            return Err(bad("non-finite weights or optimiser state"));
        }
        Ok(ck)
    }
}

/// Writes `bytes` to `path` crash-safely: temp file, fsync, rename, fsync directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = path.with_extension("tmp");
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path)?;
    File::open(dir)?.sync_all()?;
    Ok(())
}

fn ckpt_path(dir: &Path, updates: u64) -> PathBuf {
    dir.join(format!("checkpoint-{updates:08}.ppck"))
}

/// Checkpoint files in `dir`, newest first.
pub fn list(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "ppck"))
        .collect();
    v.sort();
    v.reverse();
    v
}

impl Checkpoint {
    /// Whether every weight and optimiser moment is finite: a non-finite checkpoint
    /// passes its CRC but can only train NaN, so it is never written nor resumed from.
    pub fn is_finite(&self) -> bool {
        self.nets.iter().all(|k| {
            k.params
                .iter()
                .chain(&k.adam_m)
                .chain(&k.adam_v)
                .all(|x| x.is_finite())
        })
    }
}

/// Saves a checkpoint and prunes all but the newest [`KEEP`]. A non-finite checkpoint
/// is refused (an `InvalidData` error) and nothing is pruned, so the last finite ones
/// stay.
pub fn save(dir: &Path, ck: &Checkpoint) -> std::io::Result<PathBuf> {
    if !ck.is_finite() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "non-finite weights or optimiser state: checkpoint not written",
        ));
    }
    fs::create_dir_all(dir)?;
    let path = ckpt_path(dir, ck.state.updates);
    write_atomic(&path, &ck.to_bytes())?;
    for old in list(dir).into_iter().skip(KEEP) {
        let _ = fs::remove_file(old);
    }
    // Temporaries a kill left mid-write.
    for e in fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.path().extension().is_some_and(|x| x == "tmp") {
            let _ = fs::remove_file(e.path());
        }
    }
    Ok(path)
}

/// Loads the newest readable checkpoint of `dir`, reporting each one skipped.
pub fn load_latest(
    dir: &Path,
    mut skipped: impl FnMut(&Path, &CheckpointError),
) -> Option<(PathBuf, Checkpoint)> {
    for p in list(dir) {
        match fs::read(&p)
            .map_err(CheckpointError::Io)
            .and_then(|b| Checkpoint::from_bytes(&b))
        {
            Ok(ck) => return Some((p, ck)),
            Err(e) => skipped(&p, &e),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(updates: u64) -> Checkpoint {
        Checkpoint {
            state: RunState {
                config: TrainConfig::default(),
                updates,
                steps: updates * 40960,
                episodes: 12,
                adam_step: updates * 60,
                scheduler: Scheduler::new(&TrainConfig::default()),
                transitions: vec![(3, 122_880, "1b".into(), "proficient".into())],
                elapsed_s: 12.5,
                world_episodes: Some(("1b".into(), vec![3, 4])),
            },
            nets: vec![NetState {
                params: vec![1.0, -2.5, 3.25],
                adam_m: vec![0.1, 0.2, 0.3],
                adam_v: vec![0.01, 0.02, 0.03],
                adam_step: updates * 60,
            }],
        }
    }

    /// A version-1 file (one network), as written before individual policies.
    fn version_1_bytes(json: &[u8], k: &NetState) -> Vec<u8> {
        let n = k.params.len() * 3;
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION_1.to_le_bytes());
        b.extend_from_slice(&(json.len() as u64).to_le_bytes());
        b.extend_from_slice(json);
        b.extend_from_slice(&(n as u64).to_le_bytes());
        b.extend_from_slice(&(k.params.len() as u64).to_le_bytes());
        for v in k.params.iter().chain(&k.adam_m).chain(&k.adam_v) {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let crc = crc32c(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    #[test]
    fn version_1_single_network_checkpoints_still_load() {
        let ck = sample(4);
        let mut json: serde_json::Value = serde_json::to_value(&ck.state).unwrap();
        // A version-1 run state knows nothing of policy sharing: it reads as shared.
        json["config"]
            .as_object_mut()
            .unwrap()
            .remove("policy_sharing");
        let json = serde_json::to_vec(&json).unwrap();
        let b = version_1_bytes(&json, &ck.nets[0]);
        assert_eq!(Checkpoint::from_bytes(&b).unwrap(), ck);
    }

    #[test]
    fn several_networks_round_trip_each_with_its_own_optimiser_state() {
        let mut ck = sample(7);
        ck.state.config.policy_sharing = crate::config::PolicySharing::Individual;
        ck.nets.push(NetState {
            params: vec![4.0, 5.0, 6.0],
            adam_m: vec![0.4, 0.5, 0.6],
            adam_v: vec![0.04, 0.05, 0.06],
            adam_step: 17,
        });
        let b = ck.to_bytes();
        assert_eq!(Checkpoint::from_bytes(&b).unwrap(), ck);
        assert!(Checkpoint::from_bytes(&b[..b.len() - 13]).is_err());
    }

    #[test]
    fn round_trip_and_corruption_detected() {
        let ck = sample(5);
        let b = ck.to_bytes();
        assert_eq!(Checkpoint::from_bytes(&b).unwrap(), ck);
        for i in (0..b.len()).step_by(3) {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert!(Checkpoint::from_bytes(&c).is_err(), "flip at {i} accepted");
        }
        assert!(Checkpoint::from_bytes(&b[..b.len() - 1]).is_err());
    }

    #[test]
    fn a_corrupt_newest_checkpoint_falls_back_to_the_previous() {
        let dir = std::env::temp_dir().join(format!("portpilot-ckpt-test-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        save(&dir, &sample(1)).unwrap();
        save(&dir, &sample(2)).unwrap();
        save(&dir, &sample(3)).unwrap();
        assert_eq!(list(&dir).len(), KEEP, "older checkpoints pruned");
        // Tear the newest.
        let newest = list(&dir)[0].clone();
        let b = fs::read(&newest).unwrap();
        fs::write(&newest, &b[..b.len() / 2]).unwrap();
        let mut skipped = Vec::new();
        let (p, ck) = load_latest(&dir, |p, _| skipped.push(p.to_path_buf())).unwrap();
        assert_eq!(ck.state.updates, 2);
        assert_eq!(skipped, vec![newest]);
        assert!(p.to_string_lossy().contains("00000002"));
        let _ = fs::remove_dir_all(&dir);
    }

    /// Issue 19, item 3: NaN weights pass the CRC, and with two checkpoints kept two NaN
    /// saves used to prune the last good ones. A non-finite checkpoint is neither
    /// written (nothing is pruned) nor resumed from.
    #[test]
    fn a_non_finite_checkpoint_is_never_written_and_never_resumed_from() {
        let dir = std::env::temp_dir().join(format!("portpilot-ckpt-nan-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        save(&dir, &sample(1)).unwrap();
        save(&dir, &sample(2)).unwrap();
        for (k, poison) in [f32::NAN, f32::INFINITY].into_iter().enumerate() {
            let mut bad = sample(3 + k as u64);
            bad.nets[0].adam_v[k] = poison;
            let e = save(&dir, &bad).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        }
        let kept: Vec<String> = list(&dir)
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            kept,
            ["checkpoint-00000002.ppck", "checkpoint-00000001.ppck"]
        );
        // A NaN checkpoint written by an older build is skipped on resume.
        let mut bad = sample(9);
        bad.nets[0].params[1] = f32::NAN;
        fs::write(dir.join("checkpoint-00000009.ppck"), bad.to_bytes()).unwrap();
        let mut skipped = 0;
        let (_, ck) = load_latest(&dir, |_, _| skipped += 1).unwrap();
        assert_eq!((ck.state.updates, skipped), (2, 1));
        let _ = fs::remove_dir_all(&dir);
    }
}
