//! The baselines the paper compares against: the off-policy SAC ([`sac`]) and DDPG
//! ([`ddpg`]) with feed-forward MLPs ([`mlp`]) and a replay buffer ([`replay`]), and
//! plain PPO ([`ppo_mlp`]: feed-forward actor-critic, no curriculum), on the same batch
//! simulator, observation, action space and reward as the recurrent PPO. [`runner`]
//! trains any of them into a directory; the trained actor ([`TrainedActor`], file format
//! in [`actor`]) is a `crate::eval::Pilot`, so every method is evaluated by the one
//! `crate::eval::evaluate_pilot` on the same held-out episodes.
//!
//! Architecture invariant: the baselines see exactly what the proposed method sees —
//! `portpilot_sim::batch::Batch` observations built by `portpilot_protocol::observe`,
//! normalised actions in `[-1, 1]^2` scaled only by `ActionSpec`, and the simulator's
//! reward. Nothing here builds an observation or shapes a reward.
//!
//! # Capacity
//!
//! The proposed network (encoder 110 -> 128, LSTM 128, two linear layers of 128, Gaussian
//! head and value head, one shared trunk) has 179 205 parameters: encoder 14 208,
//! LSTM 131 584, fc1 16 512, fc2 16 512, actor mean 258, log-std 2, critic 129.
//! The baselines' defaults use three hidden layers of 128 (ReLU) per network:
//!
//! | network | shape | parameters |
//! |---|---|---|
//! | SAC actor | 110 -> 128 -> 128 -> 128 -> 4 (mean, log-std) | 47 748 |
//! | SAC critic (x2, + 2 targets) | 112 -> 128 -> 128 -> 128 -> 1 | 47 617 each |
//! | DDPG actor (+ target) | 110 -> 128 -> 128 -> 128 -> 2 | 47 490 |
//! | DDPG critic (+ target) | 112 -> 128 -> 128 -> 128 -> 1 | 47 617 |
//! | plain PPO trunk (tanh, shared) | 110 -> 128 -> 128 -> 128 | 47 232 |
//! | plain PPO heads | 128 -> 2 (mean) + 2 (log-std), 128 -> 1 (value) | 258 + 2 + 129 |
//!
//! So the policy path of each baseline (47 k) matches the proposed method's
//! feed-forward part (encoder + fc1 + fc2 + heads, 47 621) and lacks the LSTM's 131 k;
//! plain PPO is that feed-forward part exactly (47 621, actor and critic on one trunk as
//! in the proposed network). Trainable totals are 142 982 (SAC), 95 107 (DDPG) and
//! 47 621 (plain PPO). `sac::SacConfig::param_counts`, `ddpg::DdpgConfig::param_counts`
//! and `ppo_mlp::PpoMlpConfig::param_counts` compute them for any configuration.
//!
//! # Terminal states and timeouts
//!
//! The batch reports `done` for every end of a USV's episode. A timeout is a truncation:
//! the state is not terminal and its target bootstraps, `y = r + gamma Q(s', a')`; a
//! success, collision, grounding or departure from navigable water is terminal,
//! `y = r`. The outcome is read from the episode summaries the batch hands out in the
//! same step (`Batch::drain_finished`; a world's USVs share one timeout, so a timed-out
//! USV's summary always arrives in the step it timed out). The batch has already reset
//! the world by then, so the true last observation is gone: a timed-out transition
//! bootstraps from the observation before its last step (one 0.5 s tick earlier), an
//! approximation that is exact in the limit of slowly varying values. (Plain PPO
//! follows the proposed method instead: GAE ends every return at `done`.)

pub mod actor;
pub mod ddpg;
pub mod mlp;
pub mod ppo_mlp;
pub mod replay;
pub mod resume;
pub mod runner;
pub mod sac;

pub use actor::{ActorFile, ActorFileError, ActorHead, TrainedActor};
pub use resume::Resume;

use crate::eval::{Pilot, PilotInput};
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM};
use portpilot_sim::batch::{Batch, episode_seed};
use portpilot_sim::map::Map;
use portpilot_sim::metrics::UsvEpisode;
use portpilot_sim::stage::Stage;
use portpilot_sim::validate::{Interval, InvalidSetting, int, not_one_of, real};
use portpilot_sim::world::{Outcome, WorldConfig};
use rand::{Rng, RngExt};
use replay::Replay;
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;

/// Salt of the baselines' training worlds' seed stream (evaluation draws from
/// `portpilot_sim::plan::SALT_EVAL`'s, as for every method).
const SALT_TRAIN: u64 = 0x0FF0_0000_0000_0002;

/// Why a baseline run could not start.
#[derive(Debug, Clone, PartialEq)]
pub enum BaselineError {
    /// A stage name that is not a built-in stage.
    UnknownStage(String),
    /// A stage's map failed to load (the map error's text).
    Map(String),
    /// An unusable hyperparameter (which, and why).
    Config(String),
    /// An output could not be written (the path and the error's text).
    Io(String),
}

impl core::fmt::Display for BaselineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::UnknownStage(s) => write!(f, "unknown stage `{s}`"),
            Self::Map(e) => write!(f, "map: {e}"),
            Self::Config(e) => write!(f, "bad baseline configuration: {e}"),
            Self::Io(e) => write!(f, "writing outputs: {e}"),
        }
    }
}

impl std::error::Error for BaselineError {}

/// One logged interval of a baseline run (plain PPO: one row per update; its critic is
/// the value function and it has no temperature).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricsRow {
    /// Agent (USV decision) steps so far.
    pub steps: u64,
    /// Gradient steps so far.
    pub grad_steps: u64,
    /// USV-episodes finished so far.
    pub episodes: u64,
    /// Of those, episodes that timed out (off-policy: their last transition bootstraps).
    pub timeouts: u64,
    /// Index of the current stage in the run's stage list.
    pub stage: usize,
    /// Success rate over the last 100 finished episodes (0 before any).
    pub success_rate: f64,
    /// Collision (vessel, grounding, left water) rate over the last 100 episodes.
    pub collision_rate: f64,
    /// Mean undiscounted return of the last 100 episodes.
    pub mean_episode_reward: f64,
    /// Mean critic loss (MSE to the TD target; SAC: mean over both critics; plain PPO:
    /// the clipped value loss) of the interval's gradient steps.
    pub critic_loss: f64,
    /// Mean actor loss of the interval's actor updates (plain PPO: the clipped
    /// surrogate).
    pub actor_loss: f64,
    /// Entropy temperature at the end of the interval (DDPG, plain PPO: 0).
    pub alpha: f64,
    /// Mean `Q(s, a)` on the interval's replay minibatches (plain PPO: mean `V(s)` over
    /// the rollout).
    pub q_mean: f64,
    /// Agent steps per wall-clock second over the interval (collection and updates).
    pub steps_per_sec: f64,
    /// Gradient steps per wall-clock second over the interval.
    pub grad_steps_per_sec: f64,
    /// Seconds spent stepping the simulator and choosing actions so far.
    pub env_seconds: f64,
    /// Seconds spent in gradient steps so far.
    pub update_seconds: f64,
}

impl MetricsRow {
    /// The CSV header of [`MetricsRow::to_csv`].
    pub const CSV_HEADER: &'static str = "steps,grad_steps,episodes,timeouts,stage,success_rate,\
        collision_rate,mean_episode_reward,critic_loss,actor_loss,alpha,q_mean,\
        steps_per_sec,grad_steps_per_sec,env_seconds,update_seconds";

    /// The row as one CSV line (no newline), fields in [`MetricsRow::CSV_HEADER`] order.
    pub fn to_csv(&self) -> String {
        format!(
            "{},{},{},{},{},{:.4},{:.4},{:.6},{:.6e},{:.6e},{:.6e},{:.6e},{:.1},{:.1},{:.3},{:.3}",
            self.steps,
            self.grad_steps,
            self.episodes,
            self.timeouts,
            self.stage,
            self.success_rate,
            self.collision_rate,
            self.mean_episode_reward,
            self.critic_loss,
            self.actor_loss,
            self.alpha,
            self.q_mean,
            self.steps_per_sec,
            self.grad_steps_per_sec,
            self.env_seconds,
            self.update_seconds
        )
    }

    /// The row with its wall-clock fields zeroed: what a seeded run must reproduce.
    pub fn without_timing(&self) -> Self {
        Self {
            steps_per_sec: 0.0,
            grad_steps_per_sec: 0.0,
            env_seconds: 0.0,
            update_seconds: 0.0,
            ..self.clone()
        }
    }
}

/// Rows as a CSV document (header and one line per row).
pub fn to_csv(rows: &[MetricsRow]) -> String {
    let mut s = String::from(MetricsRow::CSV_HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&r.to_csv());
        s.push('\n');
    }
    s
}

/// Uniform random actions in `[-1, 1]^2` (the random-policy reference), as a [`Pilot`].
#[derive(Debug, Clone)]
pub struct RandomPilot {
    /// The generator.
    rng: rand_pcg::Pcg64,
}

impl RandomPilot {
    /// A random pilot seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: rand::SeedableRng::seed_from_u64(seed),
        }
    }
}

impl Pilot for RandomPilot {
    fn action_spec(&self) -> ActionSpec {
        ActionSpec::default()
    }

    fn reset(&mut self, _agent: usize) {}

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        let n = input.obs.len() / OBS_DIM;
        uniform_actions(&mut self.rng, &mut actions[..n * ACTION_DIM]);
    }
}

/// The [`RunSettings`] of an off-policy configuration (SAC's and DDPG's share these
/// field names and meanings; each keeps its own struct so its TOML refuses the other's
/// keys).
macro_rules! run_settings_of {
    ($cfg:expr) => {{
        let c = $cfg;
        $crate::baselines::RunSettings {
            seed: c.seed,
            total_steps: c.total_steps,
            stages: c.stages.clone(),
            advance_success: c.advance_success,
            advance_window: c.advance_window,
            n_envs: c.n_envs,
            threads: c.threads,
            buffer_size: c.buffer_size,
            batch_size: c.batch_size,
            learning_starts: c.learning_starts,
            gradient_steps: c.gradient_steps,
            log_every: c.log_every,
            checkpoint_every: c.checkpoint_every,
            world: portpilot_sim::world::WorldConfig {
                reward: c.reward,
                ..portpilot_sim::world::WorldConfig::default()
            },
        }
    }};
}
pub(crate) use run_settings_of;

/// What the run loop needs from the shared part of an algorithm's configuration.
#[derive(Debug, Clone)]
pub(crate) struct RunSettings {
    pub seed: u64,
    pub total_steps: u64,
    pub stages: Vec<String>,
    pub advance_success: f64,
    pub advance_window: usize,
    pub n_envs: usize,
    pub threads: usize,
    pub buffer_size: usize,
    pub batch_size: usize,
    pub learning_starts: u64,
    pub gradient_steps: usize,
    pub log_every: u64,
    pub checkpoint_every: u64,
    pub world: WorldConfig,
}

impl RunSettings {
    fn check(&self) -> Result<(), BaselineError> {
        use crate::config::MAX_TOTAL_STEPS;
        int("total_steps", self.total_steps, 0, MAX_TOTAL_STEPS)?;
        int("n_envs", self.n_envs, 1, 1024)?;
        int("threads", self.threads, 1, 256)?;
        int("batch_size", self.batch_size, 1, 1 << 16)?;
        int(
            "buffer_size",
            self.buffer_size,
            self.batch_size as u64,
            MAX_REPLAY_TRANSITIONS,
        )?;
        int(
            "learning_starts",
            self.learning_starts,
            0,
            self.total_steps.max(1),
        )?;
        int("gradient_steps", self.gradient_steps, 1, 1000)?;
        int("log_every", self.log_every, 1, 1 << 40)?;
        int("checkpoint_every", self.checkpoint_every, 1, 1 << 40)?;
        real(
            "advance_success",
            self.advance_success,
            Interval::closed(0.0, 1.0),
        )?;
        int("advance_window", self.advance_window, 1, 1_000_000)?;
        if self.stages.is_empty() {
            return Err(not_one_of("stages", "[]", "at least one stage").into());
        }
        for (k, name) in self.stages.iter().enumerate() {
            match portpilot_sim::stage::by_name(name) {
                Some(st) => st.validate()?,
                None => {
                    return Err(not_one_of(
                        &format!("stages[{k}]"),
                        format!("`{name}`"),
                        format!("a stage ({})", portpilot_sim::stage::names().join(", ")),
                    )
                    .into());
                }
            }
        }
        self.world
            .reward
            .validate()
            .map_err(|e| e.within("reward"))?;
        Ok(())
    }
}

/// Most transitions a replay buffer may hold (about 0.8 KB each: 2^24 is 13 GB).
pub const MAX_REPLAY_TRANSITIONS: u64 = 1 << 24;

/// Checks a list of hidden widths: at least one, each in `[1, MAX_WIDTH]`.
pub(crate) fn check_widths(field: &str, hidden: &[usize]) -> Result<(), InvalidSetting> {
    if hidden.is_empty() {
        return Err(not_one_of(field, "[]", "at least one width"));
    }
    let w = u64::from(portpilot_protocol::policy::MAX_WIDTH);
    for (k, &h) in hidden.iter().enumerate() {
        int(&format!("{field}[{k}]"), h, 1, w)?;
    }
    Ok(())
}

impl From<InvalidSetting> for BaselineError {
    fn from(e: InvalidSetting) -> Self {
        Self::Config(e.to_string())
    }
}

/// What one gradient step reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Critic loss (MSE to the TD target; SAC: mean over both critics).
    pub critic_loss: f64,
    /// Actor loss, when the step updated the actor.
    pub actor_loss: Option<f64>,
    /// Mean `Q(s, a)` of the minibatch (SAC: the first critic).
    pub q_mean: f64,
}

/// An off-policy learner driven by [`train`].
pub(crate) trait OffPolicy {
    /// Exploration actions for `obs [n, OBS_DIM]` (`first[a]`: slot `a` starts an episode).
    fn explore(&mut self, obs: &[f32], first: &[bool], n: usize, out: &mut [f32]);
    /// One gradient step on a minibatch drawn from `replay`.
    fn update(&mut self, replay: &Replay) -> UpdateStats;
    /// The current temperature (0 when the method has none).
    fn alpha(&self) -> f64;
    /// Restarts every random stream from `seed` and every noise process from rest: the
    /// start of a segment (see [`train`]).
    fn reseed(&mut self, seed: u64);
    /// Everything it has learnt: parameters, targets, optimiser state, counters.
    fn learnt(&self) -> resume::Learnt;
    /// Restores [`OffPolicy::learnt`]'s output.
    ///
    /// # Errors
    ///
    /// If the shapes do not fit this learner's configuration.
    fn restore(&mut self, l: &resume::Learnt) -> Result<(), BaselineError>;
}

/// The batch simulator with the bookkeeping off-policy learning needs: transitions into
/// the replay buffer, terminal-vs-timeout flags, episode windows, curriculum advance.
struct Collector {
    stages: Vec<&'static Stage>,
    stage: usize,
    maps: HashMap<String, Arc<Map>>,
    settings: RunSettings,
    batch: Batch,
    /// `s [agents, OBS_DIM]` before the latest step.
    obs_before: Vec<f32>,
    /// Return of each slot's running episode, `[agents]`.
    ep_return: Vec<f64>,
    /// Whether the slot's USV timed out in the latest step, `[agents]`.
    timed_out: Vec<bool>,
    finished: Vec<UsvEpisode>,
    /// Outcomes (success, collision) of the last 100 episodes.
    outcomes: VecDeque<(bool, bool)>,
    /// Returns of the last 100 episodes.
    returns: VecDeque<f64>,
    /// Successes in the current stage's advancement window.
    stage_window: VecDeque<bool>,
    episodes: u64,
    /// Episodes that ended in a timeout (bootstrapped), over the run.
    timeouts: u64,
}

impl Collector {
    fn new(settings: RunSettings) -> Result<Self, BaselineError> {
        let stages = settings
            .stages
            .iter()
            .map(|s| {
                portpilot_sim::stage::by_name(s)
                    .ok_or_else(|| BaselineError::UnknownStage(s.clone()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut maps = HashMap::new();
        let batch = Self::make_batch(&settings, &mut maps, stages[0], 0)?;
        let n = batch.n_agents();
        Ok(Self {
            stages,
            stage: 0,
            maps,
            obs_before: vec![0.0; n * OBS_DIM],
            ep_return: vec![0.0; n],
            timed_out: vec![false; n],
            finished: Vec::with_capacity(n * 8),
            outcomes: VecDeque::with_capacity(101),
            returns: VecDeque::with_capacity(101),
            stage_window: VecDeque::with_capacity(settings.advance_window + 1),
            episodes: 0,
            timeouts: 0,
            batch,
            settings,
        })
    }

    fn make_batch(
        s: &RunSettings,
        maps: &mut HashMap<String, Arc<Map>>,
        stage: &'static Stage,
        index: usize,
    ) -> Result<Batch, BaselineError> {
        let map = match maps.get(&stage.map) {
            Some(m) => Arc::clone(m),
            None => {
                let m = Arc::new(
                    portpilot_sim::map::builtin(&stage.map)
                        .map_err(|e| BaselineError::Map(e.to_string()))?,
                );
                maps.insert(stage.map.clone(), Arc::clone(&m));
                m
            }
        };
        let seed = episode_seed(s.seed ^ SALT_TRAIN, index as u64, 0);
        Ok(Batch::new(
            stage,
            map,
            &s.world,
            ActionSpec::default(),
            s.n_envs,
            s.threads,
            seed,
        ))
    }

    fn n_agents(&self) -> usize {
        self.batch.n_agents()
    }

    /// Steps the worlds with `actions`, stores every real transition in `replay`, and
    /// returns how many it stored.
    fn step(&mut self, actions: &[f32], replay: &mut Replay) -> u64 {
        let n = self.n_agents();
        self.obs_before
            .copy_from_slice(&self.batch.obs[..n * OBS_DIM]);
        self.batch.step(actions);
        self.timed_out.fill(false);
        self.batch.drain_finished(&mut self.finished);
        let usvs = self.batch.usvs_per_env;
        // A world's summaries arrive together, in USV order.
        let mut seen_env = usize::MAX;
        let mut i = 0;
        for e in &self.finished {
            if e.env != seen_env {
                seen_env = e.env;
                i = 0;
            }
            let slot = e.env * usvs + i;
            i += 1;
            if e.outcome == Outcome::Timeout {
                self.timeouts += 1;
                if let Some(t) = self.timed_out.get_mut(slot) {
                    *t = true;
                }
            }
            push_window(
                &mut self.outcomes,
                (e.outcome == Outcome::Success, e.outcome.is_collision()),
                100,
            );
            push_window(
                &mut self.stage_window,
                e.outcome == Outcome::Success,
                self.settings.advance_window,
            );
            self.episodes += 1;
        }
        self.finished.clear();
        let mut stored = 0;
        for a in 0..n {
            if !self.batch.valid[a] {
                continue;
            }
            let r = self.batch.rewards[a];
            let s = &self.obs_before[a * OBS_DIM..(a + 1) * OBS_DIM];
            let act = &actions[a * ACTION_DIM..(a + 1) * ACTION_DIM];
            let done = self.batch.done[a];
            let timeout = done && self.timed_out[a];
            let next = if done {
                s
            } else {
                &self.batch.obs[a * OBS_DIM..(a + 1) * OBS_DIM]
            };
            replay.push(s, act, r, next, done && !timeout);
            stored += 1;
            self.ep_return[a] += f64::from(r);
            if done {
                push_window(&mut self.returns, self.ep_return[a], 100);
                self.ep_return[a] = 0.0;
            }
        }
        stored
    }

    /// Moves to the next stage when the current one's window is full and its success
    /// rate reaches the threshold; returns whether it did.
    fn maybe_advance(&mut self) -> Result<bool, BaselineError> {
        let w = &self.stage_window;
        if self.stage + 1 >= self.stages.len() || w.len() < self.settings.advance_window {
            return Ok(false);
        }
        let rate = w.iter().filter(|&&s| s).count() as f64 / w.len() as f64;
        if rate < self.settings.advance_success {
            return Ok(false);
        }
        self.stage += 1;
        self.batch = Self::make_batch(
            &self.settings,
            &mut self.maps,
            self.stages[self.stage],
            self.stage,
        )?;
        let n = self.batch.n_agents();
        self.obs_before = vec![0.0; n * OBS_DIM];
        self.ep_return = vec![0.0; n];
        self.timed_out = vec![false; n];
        self.stage_window.clear();
        Ok(true)
    }

    /// Starts segment `k`: the worlds of the current stage, the learner's generators and
    /// (returned) the warm-up generator, all seeded from the run seed and `k`. Episodes
    /// in flight end here, as at a time limit (their stored transitions bootstrap).
    fn begin_segment(
        &mut self,
        k: u64,
        learner: &mut dyn OffPolicy,
        warmup_salt: u64,
    ) -> rand_pcg::Pcg64 {
        let seed = segment_seed(self.settings.seed, k);
        self.batch.reseed(episode_seed(
            self.settings.seed ^ SALT_TRAIN ^ SALT_SEGMENT,
            self.stage as u64,
            k,
        ));
        self.ep_return.fill(0.0);
        self.timed_out.fill(false);
        learner.reseed(seed);
        rand::SeedableRng::seed_from_u64(seed ^ warmup_salt)
    }

    /// Takes up the counters and windows of a checkpoint, on its stage's worlds.
    fn restore(&mut self, p: &resume::Progress) -> Result<(), BaselineError> {
        if p.stage >= self.stages.len() {
            return Err(BaselineError::Config(
                "checkpoint stage index beyond the run's stages".into(),
            ));
        }
        if p.stage != self.stage {
            self.stage = p.stage;
            self.batch = Self::make_batch(
                &self.settings,
                &mut self.maps,
                self.stages[self.stage],
                self.stage,
            )?;
            let n = self.batch.n_agents();
            self.obs_before = vec![0.0; n * OBS_DIM];
            self.ep_return = vec![0.0; n];
            self.timed_out = vec![false; n];
        }
        self.batch.set_episode_indices(&p.world_episodes);
        self.outcomes = p.outcomes.iter().copied().collect();
        self.returns = p.returns.iter().copied().collect();
        self.stage_window = p.stage_window.iter().copied().collect();
        (self.episodes, self.timeouts) = (p.episodes, p.timeouts);
        Ok(())
    }

    fn success_rate(&self) -> f64 {
        rate(self.outcomes.iter().map(|o| o.0))
    }

    fn collision_rate(&self) -> f64 {
        rate(self.outcomes.iter().map(|o| o.1))
    }

    fn mean_return(&self) -> f64 {
        if self.returns.is_empty() {
            0.0
        } else {
            self.returns.iter().sum::<f64>() / self.returns.len() as f64
        }
    }
}

fn push_window<T>(w: &mut VecDeque<T>, v: T, cap: usize) {
    if w.len() == cap {
        w.pop_front();
    }
    w.push_back(v);
}

fn rate(it: impl ExactSizeIterator<Item = bool>) -> f64 {
    let n = it.len();
    if n == 0 {
        return 0.0;
    }
    it.filter(|&b| b).count() as f64 / n as f64
}

/// Uniform random actions in `[-1, 1]` (the warm-up before `learning_starts`).
pub(crate) fn uniform_actions<R: Rng + ?Sized>(rng: &mut R, out: &mut [f32]) {
    for a in out.iter_mut() {
        *a = rng.random_range(-1.0f32..=1.0);
    }
}

/// What a sitting of [`train`] ends with.
#[derive(Debug, Clone)]
pub(crate) struct Trained {
    /// Every metrics row of the run so far.
    pub rows: Vec<MetricsRow>,
    /// Whether the run reached `total_steps` (else the sitting stopped at a segment
    /// boundary, checkpointed, as `Resume::max_segments_this_sitting` asked).
    pub finished: bool,
}

/// Salt of the segments' world seeds.
const SALT_SEGMENT: u64 = 0x5E6E_0000_0000_0001;

/// The seed of segment `k` of a run seeded `seed` (learners and warm-up salt it).
pub(crate) fn segment_seed(seed: u64, k: u64) -> u64 {
    seed.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The shared training loop: warm-up with uniform actions, then explore with the
/// learner's policy and take `gradient_steps` gradient steps per batch step; log every
/// `log_every` agent steps. The run is cut into segments of `checkpoint_every` agent
/// steps ([`resume`]): each starts from worlds, learner generators and a warm-up
/// generator seeded from (run seed, stage, segment), and a checkpoint is written at
/// each boundary when `ck.dir` is set, so a killed run resumed from it reproduces the
/// uninterrupted one exactly. `config` is the run's configuration (a resumed run must
/// have the same); `warmup_salt` salts the warm-up generator.
pub(crate) fn train(
    settings: RunSettings,
    config: &serde_json::Value,
    learner: &mut dyn OffPolicy,
    warmup_salt: u64,
    ck: &Resume,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<Trained, BaselineError> {
    settings.check()?;
    let mut env = Collector::new(settings.clone())?;
    let mut replay = Replay::new(settings.buffer_size, OBS_DIM, ACTION_DIM);
    let mut rows = Vec::new();
    let (mut steps, mut grad_steps) = (0u64, 0u64);
    let mut next_log = settings.log_every;
    let (mut env_s, mut upd_s) = (0.0f64, 0.0f64);
    // Interval accumulators.
    let (mut c_sum, mut a_sum, mut q_sum) = (0.0f64, 0.0f64, 0.0f64);
    let (mut c_n, mut a_n) = (0u64, 0u64);
    let mut segment = 0u64;
    if let (Some(dir), true) = (&ck.dir, ck.resume)
        && let Some((path, c)) = resume::load_latest(dir, |p, e| {
            eprintln!("skipping checkpoint {}: {e}", p.display());
        })
    {
        let p = &c.progress;
        if p.config != *config {
            return Err(BaselineError::Config(format!(
                "checkpoint {} was written with another configuration; resume with the same settings",
                path.display()
            )));
        }
        learner.restore(&c.learnt)?;
        replay
            .restore(&c.replay)
            .map_err(|e| BaselineError::Config(format!("{}: {e}", path.display())))?;
        env.restore(p)?;
        (segment, steps, grad_steps, next_log) = (p.segment, p.steps, p.grad_steps, p.next_log);
        rows.clone_from(&p.rows);
        (c_sum, a_sum, q_sum, c_n, a_n) = p.sums;
        (env_s, upd_s) = p.seconds;
    }
    let mut warmup = env.begin_segment(segment, learner, warmup_salt);
    let mut actions = vec![0.0f32; env.n_agents() * ACTION_DIM];
    let mut sitting_segments = 0u64;
    let (mut t_last, mut steps_last, mut grads_last) = (Instant::now(), steps, grad_steps);
    while steps < settings.total_steps {
        if steps >= (segment + 1).saturating_mul(settings.checkpoint_every) {
            segment += 1;
            sitting_segments += 1;
            if let Some(dir) = &ck.dir {
                let c = resume::OffPolicyCheckpoint {
                    progress: resume::Progress {
                        config: config.clone(),
                        segment,
                        steps,
                        grad_steps,
                        next_log,
                        stage: env.stage,
                        episodes: env.episodes,
                        timeouts: env.timeouts,
                        outcomes: env.outcomes.iter().copied().collect(),
                        returns: env.returns.iter().copied().collect(),
                        stage_window: env.stage_window.iter().copied().collect(),
                        rows: rows.clone(),
                        sums: (c_sum, a_sum, q_sum, c_n, a_n),
                        seconds: (env_s, upd_s),
                        world_episodes: env.batch.episode_indices(),
                    },
                    learnt: learner.learnt(),
                    replay: replay.to_parts(),
                };
                resume::save(dir, &c)?;
            }
            if ck
                .max_segments_this_sitting
                .is_some_and(|m| sitting_segments >= m)
            {
                return Ok(Trained {
                    rows,
                    finished: false,
                });
            }
            warmup = env.begin_segment(segment, learner, warmup_salt);
        }
        let t0 = Instant::now();
        let n = env.n_agents();
        if actions.len() != n * ACTION_DIM {
            actions = vec![0.0; n * ACTION_DIM];
        }
        if steps < settings.learning_starts {
            uniform_actions(&mut warmup, &mut actions);
        } else {
            learner.explore(
                &env.batch.obs[..n * OBS_DIM],
                &env.batch.first,
                n,
                &mut actions,
            );
        }
        steps += env.step(&actions, &mut replay);
        let t1 = Instant::now();
        env_s += (t1 - t0).as_secs_f64();
        if steps >= settings.learning_starts && replay.len() >= settings.batch_size {
            for _ in 0..settings.gradient_steps {
                let st = learner.update(&replay);
                grad_steps += 1;
                c_sum += st.critic_loss;
                q_sum += st.q_mean;
                c_n += 1;
                if let Some(a) = st.actor_loss {
                    a_sum += a;
                    a_n += 1;
                }
            }
            upd_s += t1.elapsed().as_secs_f64();
        }
        env.maybe_advance()?;
        if steps >= next_log || steps >= settings.total_steps {
            while next_log <= steps {
                next_log += settings.log_every;
            }
            let dt = t_last.elapsed().as_secs_f64().max(1e-9);
            let mean = |s: f64, k: u64| if k == 0 { 0.0 } else { s / k as f64 };
            rows.push(MetricsRow {
                steps,
                grad_steps,
                episodes: env.episodes,
                timeouts: env.timeouts,
                stage: env.stage,
                success_rate: env.success_rate(),
                collision_rate: env.collision_rate(),
                mean_episode_reward: env.mean_return(),
                critic_loss: mean(c_sum, c_n),
                actor_loss: mean(a_sum, a_n),
                alpha: learner.alpha(),
                q_mean: mean(q_sum, c_n),
                steps_per_sec: (steps - steps_last) as f64 / dt,
                grad_steps_per_sec: (grad_steps - grads_last) as f64 / dt,
                env_seconds: env_s,
                update_seconds: upd_s,
            });
            if let Some(r) = rows.last() {
                on_row(r);
            }
            (c_sum, a_sum, q_sum, c_n, a_n) = (0.0, 0.0, 0.0, 0, 0);
            (t_last, steps_last, grads_last) = (Instant::now(), steps, grad_steps);
        }
    }
    Ok(Trained {
        rows,
        finished: true,
    })
}

/// Writes `[obs_r, act_r]` rows into a critic's input `x [rows, O + A]`.
pub(crate) fn fill_state_action(x: &mut [f32], obs: &[f32], act: &[f32], rows: usize) {
    let w = OBS_DIM + ACTION_DIM;
    for r in 0..rows {
        let row = &mut x[r * w..(r + 1) * w];
        row[..OBS_DIM].copy_from_slice(&obs[r * OBS_DIM..(r + 1) * OBS_DIM]);
        row[OBS_DIM..].copy_from_slice(&act[r * ACTION_DIM..(r + 1) * ACTION_DIM]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Random driving on stage 1a with a short timeout: every episode end is stored
    /// once, timeouts as non-terminal transitions that bootstrap from the observation
    /// before the last step, every other outcome as terminal.
    #[test]
    fn timeouts_bootstrap_and_other_episode_ends_are_terminal() {
        let settings = RunSettings {
            seed: 3,
            total_steps: 0,
            stages: vec!["1a".into()],
            advance_success: 0.8,
            advance_window: 100,
            n_envs: 8,
            threads: 2,
            buffer_size: 20_000,
            batch_size: 1,
            learning_starts: 0,
            gradient_steps: 1,
            log_every: 1,
            checkpoint_every: 1 << 40,
            world: WorldConfig::default(),
        };
        let mut env = Collector::new(settings).unwrap();
        let mut replay = Replay::new(20_000, OBS_DIM, ACTION_DIM);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
        let mut actions = vec![0.0f32; env.n_agents() * ACTION_DIM];
        let mut stored = 0;
        while stored < 18_000 {
            uniform_actions(&mut rng, &mut actions);
            stored += env.step(&actions, &mut replay);
        }
        let (mut terminal, mut stand_in) = (0u64, 0u64);
        for k in 0..replay.len() {
            let (s, _, _, s2, term) = replay.get(k);
            if term {
                terminal += 1;
            } else if s == s2 {
                stand_in += 1;
            }
        }
        assert!(env.timeouts > 0, "no timeout in {} episodes", env.episodes);
        assert!(
            terminal > 0,
            "no terminal outcome in {} episodes",
            env.episodes
        );
        assert_eq!(terminal + env.timeouts, env.episodes);
        assert_eq!(stand_in, env.timeouts);
    }
}
