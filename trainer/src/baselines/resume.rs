//! Crash-safe checkpoints of the off-policy runs (SAC, DDPG), so a killed run resumes to
//! exactly what the uninterrupted run computes.
//!
//! # Segments
//!
//! A run is cut into segments of `checkpoint_every` agent steps. Every segment starts
//! from state derived from (run seed, stage, segment index) alone, as the recurrent
//! PPO's updates do (`crate::train`): the worlds are reseeded (the episodes in flight
//! end there, as a time limit: their last transitions bootstrap, none is terminal), and
//! so are the learner's sampling and noise generators and the warm-up generator. A
//! checkpoint, written at each segment boundary, therefore needs no world state and no
//! generator state: the learner's numbers, the replay buffer and the counters.
//!
//! # File
//!
//! `magic "PPOC" | version u32 | json_len u64 | json | arrays u64 | per array (len u64 |
//! f32 LE...) | counters u64 | u64 LE... | crc32c u32` (the CRC covers everything
//! before it). The JSON holds the configuration the run was started with and the
//! progress ([`Progress`]); the arrays are the learner's ([`Learnt`], in its own order)
//! followed by the replay buffer's five arrays; the counters are the learner's followed
//! by the replay ring's `len, head, pushed, capacity`. Files are written to a temporary
//! name, fsynced and renamed (`crate::checkpoint::write_atomic`); the newest two are
//! kept, and a torn or non-finite one is skipped in favour of the one before.

use crate::adam::Adam;
use crate::baselines::mlp::Mlp;
use crate::baselines::replay::ReplayParts;
use crate::baselines::{BaselineError, MetricsRow};
use crate::checkpoint::write_atomic;
use portpilot_protocol::crc32c::crc32c;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 4] = b"PPOC";
const VERSION: u32 = 1;
/// Checkpoints kept on disk (the newest and its predecessor).
pub const KEEP: usize = 2;

/// How an off-policy run uses checkpoints.
#[derive(Debug, Clone, Default)]
pub struct Resume {
    /// Directory of the run's checkpoints (`None`: none written, none read).
    pub dir: Option<PathBuf>,
    /// Continue from the newest valid checkpoint in `dir`, if there is one.
    pub resume: bool,
    /// Stop after this many segments in this sitting (for tests of resumption).
    pub max_segments_this_sitting: Option<u64>,
}

/// What a learner has learnt: its arrays (parameters, targets, optimiser moments) and
/// counters (optimiser steps, gradient steps), each in the learner's own fixed order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Learnt {
    /// Arrays of floats.
    pub arrays: Vec<Vec<f32>>,
    /// Counters.
    pub counters: Vec<u64>,
}

impl Learnt {
    /// Appends a network's parameters.
    pub(crate) fn push_net(&mut self, net: &Mlp) {
        self.arrays.push(net.params().to_vec());
    }

    /// Appends an optimiser's moments and step counter.
    pub(crate) fn push_adam(&mut self, adam: &Adam) {
        self.arrays.push(adam.state.m.clone());
        self.arrays.push(adam.state.v.clone());
        self.counters.push(adam.state.step);
    }

    /// Reads the arrays and counters back in the order they were pushed.
    pub(crate) fn reader(&self) -> LearntReader<'_> {
        LearntReader {
            l: self,
            array: 0,
            counter: 0,
        }
    }
}

/// Reads a [`Learnt`] back in push order, checking every length.
pub(crate) struct LearntReader<'a> {
    l: &'a Learnt,
    array: usize,
    counter: usize,
}

impl LearntReader<'_> {
    fn array(&mut self, len: usize) -> Result<&[f32], BaselineError> {
        let a = self
            .l
            .arrays
            .get(self.array)
            .filter(|a| a.len() == len)
            .ok_or_else(|| BaselineError::Config("checkpoint holds another network size".into()))?;
        self.array += 1;
        Ok(a)
    }

    /// The next counter.
    pub(crate) fn counter(&mut self) -> Result<u64, BaselineError> {
        let c = self
            .l
            .counters
            .get(self.counter)
            .copied()
            .ok_or_else(|| BaselineError::Config("checkpoint holds another learner".into()))?;
        self.counter += 1;
        Ok(c)
    }

    /// Restores the next array into `net`'s parameters.
    pub(crate) fn net(&mut self, net: &mut Mlp) -> Result<(), BaselineError> {
        let n = net.n_params();
        net.params_mut().copy_from_slice(self.array(n)?);
        Ok(())
    }

    /// Restores the next moments and counter into `adam`.
    pub(crate) fn adam(&mut self, adam: &mut Adam) -> Result<(), BaselineError> {
        let n = adam.state.m.len();
        adam.state.m.copy_from_slice(self.array(n)?);
        adam.state.v.copy_from_slice(self.array(n)?);
        adam.state.step = self.counter()?;
        Ok(())
    }

    /// Restores the next array into `out` (of the same length).
    pub(crate) fn floats(&mut self, out: &mut [f32]) -> Result<(), BaselineError> {
        out.copy_from_slice(self.array(out.len())?);
        Ok(())
    }

    /// Fails unless everything was read.
    pub(crate) fn done(&self) -> Result<(), BaselineError> {
        if self.array == self.l.arrays.len() && self.counter == self.l.counters.len() {
            Ok(())
        } else {
            Err(BaselineError::Config(
                "checkpoint holds another learner".into(),
            ))
        }
    }
}

/// The run's progress at a segment boundary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The configuration the run was started with (resuming needs the same).
    pub config: serde_json::Value,
    /// The segment about to start.
    pub segment: u64,
    /// Agent steps so far.
    pub steps: u64,
    /// Gradient steps so far.
    pub grad_steps: u64,
    /// Agent steps at which the next metrics row is due.
    pub next_log: u64,
    /// Index of the current stage.
    pub stage: usize,
    /// Episodes finished, and of those timed out.
    pub episodes: u64,
    /// Timed-out episodes.
    pub timeouts: u64,
    /// (success, collision) of the last 100 episodes, oldest first.
    pub outcomes: Vec<(bool, bool)>,
    /// Returns of the last 100 episodes, oldest first.
    pub returns: Vec<f64>,
    /// Successes in the current stage's advancement window, oldest first.
    pub stage_window: Vec<bool>,
    /// Metrics rows logged so far.
    pub rows: Vec<MetricsRow>,
    /// The open interval's sums: critic loss, actor loss, Q mean; and the counts of
    /// critic and actor updates.
    pub sums: (f64, f64, f64, u64, u64),
    /// Seconds spent stepping and updating so far (reported, not replayed).
    pub seconds: (f64, f64),
    /// Each world's episode counter (kept across a segment's reseeding; scripted
    /// encounters cycle on it), in world order.
    #[serde(default)]
    pub world_episodes: Vec<u64>,
}

/// A loaded checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct OffPolicyCheckpoint {
    /// Counters, windows, rows.
    pub progress: Progress,
    /// The learner.
    pub learnt: Learnt,
    /// The replay buffer.
    pub replay: ReplayParts,
}

fn corrupt(why: &str) -> BaselineError {
    BaselineError::Io(format!("checkpoint corrupt: {why}"))
}

impl OffPolicyCheckpoint {
    /// Whether every float is finite (a non-finite checkpoint is never written nor read).
    pub fn is_finite(&self) -> bool {
        self.learnt
            .arrays
            .iter()
            .chain(&self.replay.arrays)
            .all(|a| a.iter().all(|x| x.is_finite()))
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let json = serde_json::to_vec(&self.progress).unwrap_or_default();
        let arrays: Vec<&Vec<f32>> = self
            .learnt
            .arrays
            .iter()
            .chain(&self.replay.arrays)
            .collect();
        let r = &self.replay;
        let counters: Vec<u64> = self
            .learnt
            .counters
            .iter()
            .copied()
            .chain([r.len as u64, r.head as u64, r.pushed, r.capacity as u64])
            .collect();
        let floats: usize = arrays.iter().map(|a| a.len()).sum();
        let mut b = Vec::with_capacity(32 + json.len() + 8 * arrays.len() + 4 * floats);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.extend_from_slice(&(json.len() as u64).to_le_bytes());
        b.extend_from_slice(&json);
        b.extend_from_slice(&(arrays.len() as u64).to_le_bytes());
        for a in arrays {
            b.extend_from_slice(&(a.len() as u64).to_le_bytes());
            for v in a {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        b.extend_from_slice(&(counters.len() as u64).to_le_bytes());
        for c in counters {
            b.extend_from_slice(&c.to_le_bytes());
        }
        let crc = crc32c(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    /// Parses and verifies a file's bytes.
    ///
    /// # Errors
    ///
    /// [`BaselineError::Io`] naming what is wrong: not a checkpoint, torn (CRC), a length
    /// that does not add up, a non-finite float.
    pub fn from_bytes(b: &[u8]) -> Result<Self, BaselineError> {
        if b.len() < 24 || b.get(..4) != Some(&MAGIC[..]) {
            return Err(corrupt("not an off-policy checkpoint"));
        }
        let (body, tail) = b.split_at(b.len() - 4);
        let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
        if crc32c(body) != stored {
            return Err(corrupt("CRC mismatch (torn or damaged file)"));
        }
        let mut at = 4usize;
        let mut take = |n: usize| -> Result<&[u8], BaselineError> {
            let s = body
                .get(at..at.saturating_add(n))
                .ok_or_else(|| corrupt("short"))?;
            at += n;
            Ok(s)
        };
        let u64_of = |s: &[u8]| {
            let mut w = [0u8; 8];
            w.copy_from_slice(s);
            u64::from_le_bytes(w)
        };
        let mut version = [0u8; 4];
        version.copy_from_slice(take(4)?);
        if u32::from_le_bytes(version) != VERSION {
            return Err(corrupt("unknown version"));
        }
        let jl = usize::try_from(u64_of(take(8)?)).map_err(|_| corrupt("length"))?;
        let progress: Progress =
            serde_json::from_slice(take(jl)?).map_err(|_| corrupt("progress does not parse"))?;
        let n_arrays = u64_of(take(8)?);
        let mut arrays = Vec::new();
        for _ in 0..n_arrays {
            let len = usize::try_from(u64_of(take(8)?)).map_err(|_| corrupt("length"))?;
            let bytes = take(len.checked_mul(4).ok_or_else(|| corrupt("length"))?)?;
            arrays.push(
                bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect::<Vec<f32>>(),
            );
        }
        let n_counters = u64_of(take(8)?);
        let mut counters = Vec::new();
        for _ in 0..n_counters {
            counters.push(u64_of(take(8)?));
        }
        if at != body.len() || arrays.len() < 5 || counters.len() < 4 {
            return Err(corrupt("lengths do not add up"));
        }
        let rc = counters.split_off(counters.len() - 4);
        let replay_arrays = arrays.split_off(arrays.len() - 5);
        let mut it = replay_arrays.into_iter();
        let mut next = || it.next().unwrap_or_default();
        let size = |v: u64| usize::try_from(v).map_err(|_| corrupt("length"));
        let replay = ReplayParts {
            len: size(rc[0])?,
            head: size(rc[1])?,
            pushed: rc[2],
            capacity: size(rc[3])?,
            arrays: [next(), next(), next(), next(), next()],
        };
        let ck = Self {
            progress,
            learnt: Learnt { arrays, counters },
            replay,
        };
        if !ck.is_finite() {
            return Err(corrupt("non-finite weights or transitions"));
        }
        Ok(ck)
    }
}

fn path_of(dir: &Path, segment: u64) -> PathBuf {
    dir.join(format!("checkpoint-{segment:08}.ppoc"))
}

/// Checkpoint files in `dir`, newest first.
pub fn list(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "ppoc"))
        .collect();
    v.sort();
    v.reverse();
    v
}

/// Writes a checkpoint crash-safely and prunes all but the newest [`KEEP`]; a non-finite
/// one is refused and nothing is pruned.
///
/// # Errors
///
/// [`BaselineError::Io`] if it cannot be written or is non-finite.
pub fn save(dir: &Path, ck: &OffPolicyCheckpoint) -> Result<PathBuf, BaselineError> {
    if !ck.is_finite() {
        return Err(BaselineError::Io(
            "non-finite weights or transitions: checkpoint not written".into(),
        ));
    }
    let io = |p: &Path, e: std::io::Error| BaselineError::Io(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let path = path_of(dir, ck.progress.segment);
    write_atomic(&path, &ck.to_bytes()).map_err(|e| io(&path, e))?;
    for old in list(dir).into_iter().skip(KEEP) {
        let _ = std::fs::remove_file(old);
    }
    // Temporaries a kill left mid-write.
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if e.path().extension().is_some_and(|x| x == "tmp") {
            let _ = std::fs::remove_file(e.path());
        }
    }
    Ok(path)
}

/// The newest readable checkpoint of `dir`, reporting each one skipped.
pub fn load_latest(
    dir: &Path,
    mut skipped: impl FnMut(&Path, &BaselineError),
) -> Option<(PathBuf, OffPolicyCheckpoint)> {
    for p in list(dir) {
        let r = std::fs::read(&p)
            .map_err(|e| BaselineError::Io(e.to_string()))
            .and_then(|b| OffPolicyCheckpoint::from_bytes(&b));
        match r {
            Ok(ck) => return Some((p, ck)),
            Err(e) => skipped(&p, &e),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::replay::Replay;

    fn sample(segment: u64) -> OffPolicyCheckpoint {
        let mut replay = Replay::new(4, 3, 2);
        for k in 0..6 {
            let x = k as f32;
            replay.push(
                &[x, x + 0.5, -x],
                &[0.1, -0.1],
                x * 0.25,
                &[x; 3],
                k % 3 == 0,
            );
        }
        OffPolicyCheckpoint {
            progress: Progress {
                config: serde_json::json!({"seed": 1}),
                segment,
                steps: 6,
                grad_steps: 2,
                next_log: 10,
                stage: 0,
                episodes: 1,
                timeouts: 0,
                outcomes: vec![(true, false)],
                returns: vec![0.75],
                stage_window: vec![true],
                rows: Vec::new(),
                sums: (0.5, 0.25, 1.0 / 3.0, 2, 1),
                seconds: (0.1, 0.2),
                world_episodes: vec![4, 5],
            },
            learnt: Learnt {
                arrays: vec![vec![1.0, -2.0], vec![], vec![3.5]],
                counters: vec![7, 9],
            },
            replay: replay.to_parts(),
        }
    }

    #[test]
    fn round_trip_and_every_torn_or_flipped_file_refused() {
        let ck = sample(3);
        let b = ck.to_bytes();
        assert_eq!(OffPolicyCheckpoint::from_bytes(&b).unwrap(), ck);
        for n in [0, 3, 20, b.len() / 2, b.len() - 1] {
            assert!(
                OffPolicyCheckpoint::from_bytes(&b[..n]).is_err(),
                "torn at {n}"
            );
        }
        for i in (0..b.len()).step_by(7) {
            let mut c = b.clone();
            c[i] ^= 0x04;
            assert!(OffPolicyCheckpoint::from_bytes(&c).is_err(), "flip at {i}");
        }
        let mut r = Replay::new(4, 3, 2);
        r.restore(&ck.replay).unwrap();
        assert_eq!(r.to_parts(), ck.replay);
        assert!(Replay::new(5, 3, 2).restore(&ck.replay).is_err());
    }

    #[test]
    fn the_newest_valid_finite_checkpoint_is_resumed() {
        let dir = std::env::temp_dir().join(format!("pp-ppoc-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for s in 1..=3 {
            save(&dir, &sample(s)).unwrap();
        }
        assert_eq!(list(&dir).len(), KEEP);
        let mut bad = sample(4);
        bad.learnt.arrays[0][1] = f32::NAN;
        assert!(save(&dir, &bad).is_err());
        assert_eq!(list(&dir).len(), KEEP, "nothing pruned for a refused save");
        let newest = list(&dir)[0].clone();
        let b = std::fs::read(&newest).unwrap();
        std::fs::write(&newest, &b[..b.len() / 2]).unwrap();
        let mut skipped = 0;
        let (_, ck) = load_latest(&dir, |_, _| skipped += 1).unwrap();
        assert_eq!((ck.progress.segment, skipped), (2, 1));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
