//! Training any baseline (plain PPO, SAC, DDPG) into an output directory: the one entry
//! point of the command line and of studies.
//!
//! A finished run's directory holds `actor.ppma` (the trained actor, [`ActorFile`]),
//! `metrics.csv` (one [`MetricsRow`] per logged interval) and `summary.json`
//! ([`BaselineSummary`]). Baseline runs are not resumable: each file is written whole to
//! a temporary name and renamed into place, `summary.json` last, so its presence marks a
//! finished run ([`finished`]) and a killed run is simply redone.

use super::ddpg::{self, DdpgConfig};
use super::ppo_mlp::{self, PpoMlpConfig};
use super::sac::{self, SacConfig};
use super::{ActorFile, BaselineError, MetricsRow, TrainedActor, to_csv};
use crate::checkpoint::write_atomic;
use portpilot_protocol::policy::Provenance;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// File name of the trained actor in a run's directory.
pub const ACTOR_FILE: &str = "actor.ppma";
/// File name of the metrics rows in a run's directory.
pub const METRICS_FILE: &str = "metrics.csv";
/// File name of the summary in a run's directory (written last).
pub const SUMMARY_FILE: &str = "summary.json";

/// A baseline algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Plain PPO: feed-forward actor-critic, no curriculum ([`ppo_mlp`]).
    Ppo,
    /// Soft actor-critic ([`sac`]).
    Sac,
    /// Deep deterministic policy gradient ([`ddpg`]).
    Ddpg,
}

impl Algo {
    /// Every algorithm's command-line name.
    pub const NAMES: [&'static str; 3] = ["ppo", "sac", "ddpg"];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ppo => "ppo",
            Self::Sac => "sac",
            Self::Ddpg => "ddpg",
        }
    }

    /// The algorithm of a command-line name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "ppo" => Some(Self::Ppo),
            "sac" => Some(Self::Sac),
            "ddpg" => Some(Self::Ddpg),
            _ => None,
        }
    }
}

/// A baseline's configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum BaselineConfig {
    /// Plain PPO.
    Ppo(PpoMlpConfig),
    /// SAC.
    Sac(SacConfig),
    /// DDPG.
    Ddpg(DdpgConfig),
}

impl BaselineConfig {
    /// The algorithm's defaults (the paper's budget and table).
    pub fn default_for(algo: Algo) -> Self {
        match algo {
            Algo::Ppo => Self::Ppo(PpoMlpConfig::default()),
            Algo::Sac => Self::Sac(SacConfig::default()),
            Algo::Ddpg => Self::Ddpg(DdpgConfig::default()),
        }
    }

    /// The algorithm's configuration from TOML text (unknown keys refused).
    ///
    /// # Errors
    ///
    /// If the text is not valid TOML for that algorithm's configuration.
    pub fn from_toml(algo: Algo, text: &str) -> Result<Self, BaselineError> {
        Ok(match algo {
            Algo::Ppo => Self::Ppo(PpoMlpConfig::from_toml(text)?),
            Algo::Sac => Self::Sac(SacConfig::from_toml(text)?),
            Algo::Ddpg => Self::Ddpg(DdpgConfig::from_toml(text)?),
        })
    }

    /// The algorithm.
    pub fn algo(&self) -> Algo {
        match self {
            Self::Ppo(_) => Algo::Ppo,
            Self::Sac(_) => Algo::Sac,
            Self::Ddpg(_) => Algo::Ddpg,
        }
    }

    /// The run seed.
    pub fn seed(&self) -> u64 {
        match self {
            Self::Ppo(c) => c.seed,
            Self::Sac(c) => c.seed,
            Self::Ddpg(c) => c.seed,
        }
    }

    /// Sets the run seed.
    pub fn set_seed(&mut self, seed: u64) {
        match self {
            Self::Ppo(c) => c.seed = seed,
            Self::Sac(c) => c.seed = seed,
            Self::Ddpg(c) => c.seed = seed,
        }
    }

    /// The agent-step budget.
    pub fn total_steps(&self) -> u64 {
        match self {
            Self::Ppo(c) => c.total_steps,
            Self::Sac(c) => c.total_steps,
            Self::Ddpg(c) => c.total_steps,
        }
    }

    /// Sets the agent-step budget.
    pub fn set_total_steps(&mut self, steps: u64) {
        match self {
            Self::Ppo(c) => c.total_steps = steps,
            Self::Sac(c) => c.total_steps = steps,
            Self::Ddpg(c) => c.total_steps = steps,
        }
    }

    /// The configuration as JSON (recorded in the summary).
    pub fn to_json(&self) -> serde_json::Value {
        let v = match self {
            Self::Ppo(c) => serde_json::to_value(c),
            Self::Sac(c) => serde_json::to_value(c),
            Self::Ddpg(c) => serde_json::to_value(c),
        };
        v.unwrap_or(serde_json::Value::Null)
    }
}

/// The JSON summary of a finished baseline run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineSummary {
    /// Algorithm name (`ppo`, `sac`, `ddpg`).
    pub algo: String,
    /// Command line, for provenance.
    pub command: String,
    /// Seed.
    pub seed: u64,
    /// Agent steps trained.
    pub steps: u64,
    /// Gradient steps taken.
    pub grad_steps: u64,
    /// USV-episodes finished in training.
    pub episodes: u64,
    /// Wall-clock seconds of the run.
    pub wall_s: f64,
    /// Agent steps per second of wall clock.
    pub steps_per_sec: f64,
    /// Training success rate over the last 100 episodes at the end.
    pub final_success_rate: f64,
    /// Training collision rate over the last 100 episodes at the end.
    pub final_collision_rate: f64,
    /// Mean return of the last 100 training episodes at the end.
    pub final_mean_episode_reward: f64,
    /// The trained actor's file.
    pub actor: String,
    /// The metrics file.
    pub metrics: String,
    /// The configuration the run used.
    pub config: serde_json::Value,
}

/// What [`train_to_dir`] produced.
#[derive(Debug, Clone)]
pub struct BaselineOutput {
    /// The summary (also in `summary.json`).
    pub summary: BaselineSummary,
    /// Every metrics row (also in `metrics.csv`).
    pub rows: Vec<MetricsRow>,
    /// The trained actor's file: load it with `crate::eval::load_pilot`.
    pub actor_path: PathBuf,
    /// The trained actor.
    pub actor: TrainedActor,
}

/// One sitting of a run: the actor and the metrics rows so far, and whether the run
/// reached its step budget.
#[derive(Debug, Clone)]
pub struct Sitting {
    /// The trained (so far) policy.
    pub actor: TrainedActor,
    /// Every metrics row of the run so far.
    pub rows: Vec<MetricsRow>,
    /// Whether the run is complete.
    pub finished: bool,
}

/// The directory of a run's checkpoints under its output directory.
pub const CHECKPOINT_DIR: &str = "checkpoints";

/// Trains `cfg`'s algorithm and writes the run's files into `out` (created if needed):
/// the actor, the metrics, then the summary. `on_row` sees every metrics row as it is
/// logged; `command` is recorded as provenance. SAC and DDPG checkpoint into
/// `out/checkpoints` at every segment boundary ([`super::resume`]).
///
/// # Errors
///
/// If the configuration is unusable, a stage or map does not load, or an output cannot
/// be written.
pub fn train_to_dir(
    cfg: &BaselineConfig,
    out: &Path,
    command: &str,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<BaselineOutput, BaselineError> {
    train_to_dir_with(cfg, out, command, false, None, on_row)?
        .ok_or_else(|| BaselineError::Io("the run stopped before its end".into()))
}

/// [`train_to_dir`], continuing a killed SAC or DDPG run from its newest valid checkpoint
/// when `resume` (plain PPO has no checkpoints and starts afresh), and stopping after
/// `max_segments` segments of this sitting if given (then nothing but checkpoints is
/// written and the result is `None`). A resumed run ends exactly where the uninterrupted
/// one does.
///
/// # Errors
///
/// As [`train_to_dir`], and if a checkpoint was written by another configuration.
pub fn train_to_dir_with(
    cfg: &BaselineConfig,
    out: &Path,
    command: &str,
    resume: bool,
    max_segments: Option<u64>,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<Option<BaselineOutput>, BaselineError> {
    let io = |p: &Path, e: std::io::Error| BaselineError::Io(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let t0 = Instant::now();
    let ck = super::Resume {
        dir: Some(out.join(CHECKPOINT_DIR)),
        resume,
        max_segments_this_sitting: max_segments,
    };
    let sitting = match cfg {
        BaselineConfig::Ppo(c) => {
            let r = ppo_mlp::run_with(c, on_row)?;
            Sitting {
                actor: r.actor,
                rows: r.rows,
                finished: true,
            }
        }
        BaselineConfig::Sac(c) => sac::run_resumable(c, &ck, on_row)?,
        BaselineConfig::Ddpg(c) => ddpg::run_resumable(c, &ck, on_row)?,
    };
    if !sitting.finished {
        return Ok(None);
    }
    let (actor, rows) = (sitting.actor, sitting.rows);
    let wall_s = t0.elapsed().as_secs_f64();
    let last = rows.last();
    let steps = last.map_or(0, |r| r.steps);
    let file = ActorFile {
        actor,
        algo: cfg.algo().name().to_string(),
        provenance: Provenance {
            command: command.to_string(),
            seed: cfg.seed(),
            steps,
            git_rev: crate::train::git_rev(),
        },
    };
    let actor_path = out.join(ACTOR_FILE);
    write_atomic(&actor_path, &file.to_bytes()).map_err(|e| io(&actor_path, e))?;
    let metrics_path = out.join(METRICS_FILE);
    write_atomic(&metrics_path, to_csv(&rows).as_bytes()).map_err(|e| io(&metrics_path, e))?;
    let summary = BaselineSummary {
        algo: cfg.algo().name().to_string(),
        command: command.to_string(),
        seed: cfg.seed(),
        steps,
        grad_steps: last.map_or(0, |r| r.grad_steps),
        episodes: last.map_or(0, |r| r.episodes),
        wall_s,
        steps_per_sec: steps as f64 / wall_s.max(1e-9),
        final_success_rate: last.map_or(0.0, |r| r.success_rate),
        final_collision_rate: last.map_or(0.0, |r| r.collision_rate),
        final_mean_episode_reward: last.map_or(0.0, |r| r.mean_episode_reward),
        actor: actor_path.display().to_string(),
        metrics: metrics_path.display().to_string(),
        config: cfg.to_json(),
    };
    let summary_path = out.join(SUMMARY_FILE);
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| BaselineError::Io(format!("summary: {e}")))?;
    write_atomic(&summary_path, json.as_bytes()).map_err(|e| io(&summary_path, e))?;
    Ok(Some(BaselineOutput {
        summary,
        rows,
        actor_path,
        actor: file.actor,
    }))
}

/// The summary of the finished run in `out`, if there is one (its `summary.json` parses
/// and its actor file exists); `None` means the run is to be (re)done.
pub fn finished(out: &Path) -> Option<BaselineSummary> {
    let text = std::fs::read_to_string(out.join(SUMMARY_FILE)).ok()?;
    let s: BaselineSummary = serde_json::from_str(&text).ok()?;
    out.join(ACTOR_FILE).is_file().then_some(s)
}
