//! Plain PPO, the paper's "PPO" baseline: a feed-forward actor-critic (no recurrence)
//! trained with the proposed method's PPO (GAE, clipped surrogate, clipped value loss,
//! entropy bonus, per-minibatch advantage normalisation, linear lr annealing, global
//! gradient-norm clipping, Adam) and no curriculum: it trains on one stage from the
//! start, the final stage `"3"` by default.
//!
//! Everything but the network and the curriculum is the proposed method's: the batch
//! simulator's observations, actions and reward; every rollout starts from worlds
//! seeded by (run seed, update index); the rollout buffer, [`compute_gae`] and
//! [`ppo_loss`] of [`crate::ppo`]; Adam and clipping of [`crate::adam`]; defaults taken
//! from [`TrainConfig::default`] (the paper's table). Minibatches are shuffled single
//! transitions rather than whole sequences, as a feed-forward network needs no state.
//!
//! # Network
//!
//! ```text
//! x [O] -> tanh(W1 x + b1) [128] -> tanh(W2 . + b2) [128] -> tanh(W3 . + b3) [128] = y
//! [mean | value] = W4 y + b4                 [A + 1]
//! std = exp(log_std)                         [A]      state-independent, learned
//! ```
//!
//! The trunk is the proposed network's encoder and its two fully connected layers
//! without the LSTM; the heads are its actor mean and critic, stacked as one output
//! layer of the [`Mlp`]. Initialisation as the proposed network's (orthogonal, gain
//! `sqrt 2` on the trunk, 0.01 on the mean rows, 1 on the value row, zero biases,
//! `log_std = init_log_std`). Parameters: trunk 14 080 + 16 512 + 16 512, heads
//! 258 + 129, log-std 2: 47 493, the proposed network's feed-forward part exactly.
//!
//! # Threads
//!
//! The simulator steps on `threads` threads; every minibatch's rows are split into
//! `threads` contiguous shards whose forward and backward run in parallel (each with its
//! own [`MlpCache`] and gradient buffer, summed in shard order), the loss in between on
//! the whole minibatch. A seeded run is deterministic for a given thread count.
//!
//! # Shape legend
//!
//! ```text
//! T = steps per slot in a rollout, N = agent slots, B = minibatch rows,
//! O = OBS_DIM, A = ACTION_DIM, W = A + 1 network outputs, P = network parameters
//! ```

use super::actor::{ActorHead, TrainedActor};
use super::mlp::{Activation, Init, Mlp, MlpCache};
use super::{BaselineError, MetricsRow, push_window, rate};
use crate::adam::{Adam, AdamConfig, clip_grad_norm};
use crate::config::TrainConfig;
use crate::net::{gaussian, orthogonal};
use crate::ppo::{LossConfig, LossStats, MinibatchData, Rollout, compute_gae, ppo_loss};
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM};
use portpilot_sim::batch::{Batch, episode_seed};
use portpilot_sim::reward::RewardConfig;
use portpilot_sim::world::{Outcome, WorldConfig};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

/// Salt of plain PPO's training worlds' seed stream.
const SALT_TRAIN: u64 = 0x0FF0_0000_0000_0003;

/// Plain PPO's hyperparameters; every field has a default (the proposed method's,
/// [`TrainConfig::default`]), so a TOML file names only changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoMlpConfig {
    /// Seed of everything random in the run (worlds, initial weights, sampling, shuffling).
    pub seed: u64,
    /// Agent (USV decision) steps to train for. Default 5 M (the paper's budget).
    pub total_steps: u64,
    /// The one stage trained on (no curriculum). Default `"3"`, the final stage.
    pub stage: String,
    /// Parallel worlds. Default 8.
    pub n_envs: usize,
    /// Threads: the simulator steps and each minibatch's shards run on this many. Default 2.
    pub threads: usize,
    /// Agent steps per rollout (PPO buffer). Default 40960.
    pub buffer_size: usize,
    /// Transitions per minibatch. Default 2048.
    pub batch_size: usize,
    /// Passes over each rollout. Default 3.
    pub epochs: usize,
    /// Adam learning rate at the start. Default 3e-4.
    pub learning_rate: f32,
    /// Anneal the learning rate linearly to zero over the run. Default true.
    pub anneal_lr: bool,
    /// Discount. Default 0.99.
    pub gamma: f32,
    /// GAE lambda. Default 0.95.
    pub gae_lambda: f32,
    /// PPO clip range epsilon (policy and value). Default 0.2.
    pub clip: f32,
    /// Clip the value loss. Default true.
    pub clip_value_loss: bool,
    /// Value-loss coefficient. Default 0.5.
    pub vf_coef: f32,
    /// Entropy-bonus coefficient. Default 0.005.
    pub ent_coef: f32,
    /// Global gradient-norm clip. Default 0.5.
    pub max_grad_norm: f32,
    /// Normalise advantages per minibatch. Default true.
    pub norm_adv: bool,
    /// Widths of the shared trunk. Default `[128, 128, 128]` (encoder, fc1, fc2).
    pub hidden: Vec<usize>,
    /// Trunk nonlinearity. Default tanh (the proposed network's).
    pub activation: Activation,
    /// Initial log standard deviation of the Gaussian policy. Default -0.5.
    pub init_log_std: f32,
    /// Reward weights and variant (the proposed method's defaults).
    pub reward: RewardConfig,
}

impl Default for PpoMlpConfig {
    fn default() -> Self {
        let t = TrainConfig::default();
        Self {
            seed: t.seed,
            total_steps: t.total_steps,
            stage: "3".to_string(),
            n_envs: t.n_envs,
            threads: t.threads,
            buffer_size: t.buffer_size,
            batch_size: t.batch_size,
            epochs: t.epochs,
            learning_rate: t.learning_rate,
            anneal_lr: t.anneal_lr,
            gamma: t.gamma,
            gae_lambda: t.gae_lambda,
            clip: t.clip,
            clip_value_loss: t.clip_value_loss,
            vf_coef: t.vf_coef,
            ent_coef: t.ent_coef,
            max_grad_norm: t.max_grad_norm,
            norm_adv: t.norm_adv,
            hidden: vec![t.encoder as usize, t.fc[0] as usize, t.fc[1] as usize],
            activation: Activation::Tanh,
            init_log_std: t.init_log_std,
            reward: t.reward,
        }
    }
}

/// Trainable parameter counts of a plain-PPO configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PpoParamCounts {
    /// The shared trunk.
    pub trunk: usize,
    /// Actor mean head (`A` rows of the output layer).
    pub actor_mean: usize,
    /// Critic head (the output layer's value row).
    pub critic: usize,
    /// The state-independent log-std.
    pub log_std: usize,
    /// Everything trained.
    pub total: usize,
}

impl PpoMlpConfig {
    /// Layer widths of the network: `O, hidden.., A + 1`.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![OBS_DIM];
        s.extend(&self.hidden);
        s.push(ActorHead::GaussianValue.outputs());
        s
    }

    /// Trainable parameter counts.
    pub fn param_counts(&self) -> PpoParamCounts {
        let mut trunk_sizes = vec![OBS_DIM];
        trunk_sizes.extend(&self.hidden);
        let trunk = super::sac::mlp_params(&trunk_sizes);
        let last = *trunk_sizes.last().unwrap_or(&OBS_DIM);
        let actor_mean = ACTION_DIM * last + ACTION_DIM;
        let critic = last + 1;
        PpoParamCounts {
            trunk,
            actor_mean,
            critic,
            log_std: ACTION_DIM,
            total: trunk + actor_mean + critic + ACTION_DIM,
        }
    }

    /// Reads a configuration from TOML text (unknown keys are refused).
    ///
    /// # Errors
    ///
    /// If the text is not valid TOML for this struct, or a field is out of range.
    pub fn from_toml(text: &str) -> Result<Self, BaselineError> {
        let cfg: Self = toml::from_str(text).map_err(|e| BaselineError::Config(e.to_string()))?;
        cfg.check()?;
        Ok(cfg)
    }

    /// Checks ranges and the stage.
    ///
    /// # Errors
    ///
    /// Which setting is unusable.
    pub fn check(&self) -> Result<(), BaselineError> {
        use portpilot_sim::validate::{Interval, int, real};
        int(
            "total_steps",
            self.total_steps,
            0,
            crate::config::MAX_TOTAL_STEPS,
        )?;
        let Some(stage) = portpilot_sim::stage::by_name(&self.stage) else {
            return Err(BaselineError::UnknownStage(self.stage.clone()));
        };
        stage.validate()?;
        int("n_envs", self.n_envs, 1, 1024)?;
        int("threads", self.threads, 1, 256)?;
        int("epochs", self.epochs, 1, 1000)?;
        int("batch_size", self.batch_size, 1, 1 << 24)?;
        int(
            "buffer_size",
            self.buffer_size,
            self.batch_size as u64,
            crate::config::MAX_BUFFER_STEPS,
        )?;
        real(
            "learning_rate",
            self.learning_rate,
            Interval::above(0.0, 1.0),
        )?;
        real("gamma", self.gamma, Interval::closed(0.0, 1.0))?;
        real("gae_lambda", self.gae_lambda, Interval::closed(0.0, 1.0))?;
        real("clip", self.clip, Interval::above(0.0, 1.0))?;
        real("vf_coef", self.vf_coef, Interval::closed(0.0, 1000.0))?;
        real("ent_coef", self.ent_coef, Interval::closed(0.0, 1.0))?;
        real(
            "max_grad_norm",
            self.max_grad_norm,
            Interval::above(0.0, 1e6),
        )?;
        super::check_widths("hidden", &self.hidden)?;
        real(
            "init_log_std",
            self.init_log_std,
            Interval::closed(-10.0, 2.0),
        )?;
        self.reward.validate().map_err(|e| e.within("reward"))?;
        Ok(())
    }

    fn loss(&self) -> LossConfig {
        LossConfig {
            clip: self.clip,
            clip_value_loss: self.clip_value_loss,
            vf_coef: self.vf_coef,
            ent_coef: self.ent_coef,
            norm_adv: self.norm_adv,
            imitation_coef: 0.0,
        }
    }
}

/// One thread's share of a minibatch: rows `b0..b1`, their forward buffers and gradient.
#[derive(Debug, Clone)]
struct Shard {
    b0: usize,
    b1: usize,
    cache: MlpCache,
    /// `[P]`.
    grads: Vec<f32>,
}

/// Runs `f(shard)` for every shard, shard 0 on the calling thread, the others on
/// scoped threads.
fn par_shards(shards: &mut [Shard], f: impl Fn(&mut Shard) + Sync) {
    match shards {
        [] => {}
        [one] => f(one),
        [first, rest @ ..] => std::thread::scope(|s| {
            let f = &f;
            for sh in rest.iter_mut() {
                s.spawn(move || f(sh));
            }
            f(first);
        }),
    }
}

/// The plain-PPO learner: network, optimisers and every buffer of an update.
#[derive(Debug, Clone)]
pub struct PpoMlp {
    cfg: PpoMlpConfig,
    /// `[O] -> hidden.. -> [A + 1]` (mean, value).
    net: Mlp,
    /// `[A]`.
    log_std: Vec<f32>,
    adam_net: Adam,
    adam_log_std: Adam,
    shards: Vec<Shard>,
    /// Rollout-step forward buffers (every agent slot).
    c_step: MlpCache,
    /// `[B, A]` actions of the minibatch.
    mb_actions: Vec<f32>,
    /// `[B]` rollout log-probabilities.
    mb_logp: Vec<f32>,
    /// `[B]` advantages.
    mb_adv: Vec<f32>,
    /// `[B]` returns.
    mb_returns: Vec<f32>,
    /// `[B]` rollout values.
    mb_values: Vec<f32>,
    /// `[B]` all true: minibatches hold valid transitions only.
    mb_valid: Vec<bool>,
    /// `[B, A]` means of the current network.
    mean: Vec<f32>,
    /// `[B]` values of the current network.
    value: Vec<f32>,
    /// `[B, A]`.
    d_mean: Vec<f32>,
    /// `[B]`.
    d_value: Vec<f32>,
    /// `[A]`.
    d_log_std: Vec<f32>,
    /// `[B, W]` upstream gradient at the network's output.
    d_out: Vec<f32>,
    /// `[P + A]` the gradient of every trained parameter (network, then log-std).
    grads: Vec<f32>,
    grad_steps: u64,
}

/// Diagnostics of one update (means over its minibatches).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PpoUpdateStats {
    /// Mean losses and diagnostics.
    pub loss: LossStats,
    /// Mean gradient norm before clipping.
    pub grad_norm: f32,
    /// Minibatches run.
    pub minibatches: usize,
}

impl PpoMlp {
    /// A fresh learner for `cfg` (weights from `cfg.seed`).
    ///
    /// # Errors
    ///
    /// If a hyperparameter is unusable.
    pub fn new(cfg: &PpoMlpConfig) -> Result<Self, BaselineError> {
        cfg.check()?;
        let sizes = cfg.sizes();
        let mut net = Mlp::new(&sizes, cfg.activation, Init::FanInUniform, None, 0);
        init_orthogonal(&mut net, cfg.seed);
        let p = net.n_params();
        let b = cfg.batch_size;
        let threads = cfg.threads.max(1);
        let per = b.div_ceil(threads);
        let shards = (0..threads)
            .map(|j| Shard {
                b0: (j * per).min(b),
                b1: ((j + 1) * per).min(b),
                cache: net.cache(per),
                grads: vec![0.0; p],
            })
            .collect();
        Ok(Self {
            log_std: vec![cfg.init_log_std; ACTION_DIM],
            adam_net: Adam::new(p, AdamConfig::default()),
            adam_log_std: Adam::new(ACTION_DIM, AdamConfig::default()),
            shards,
            c_step: net.cache(cfg.n_envs * 4),
            mb_actions: vec![0.0; b * ACTION_DIM],
            mb_logp: vec![0.0; b],
            mb_adv: vec![0.0; b],
            mb_returns: vec![0.0; b],
            mb_values: vec![0.0; b],
            mb_valid: vec![true; b],
            mean: vec![0.0; b * ACTION_DIM],
            value: vec![0.0; b],
            d_mean: vec![0.0; b * ACTION_DIM],
            d_value: vec![0.0; b],
            d_log_std: vec![0.0; ACTION_DIM],
            d_out: vec![0.0; b * (ACTION_DIM + 1)],
            grads: vec![0.0; p + ACTION_DIM],
            grad_steps: 0,
            net,
            cfg: cfg.clone(),
        })
    }

    /// The network (`[O] -> hidden.. -> [A + 1]`, mean then value).
    pub fn net(&self) -> &Mlp {
        &self.net
    }

    /// The policy's log standard deviation `[A]`.
    pub fn log_std(&self) -> &[f32] {
        &self.log_std
    }

    /// Gradient steps (minibatches) taken.
    pub fn grad_steps(&self) -> u64 {
        self.grad_steps
    }

    /// The deterministic policy (the mean, clipped to `[-1, 1]`) of the current network.
    pub fn trained_actor(&self) -> TrainedActor {
        TrainedActor::new(self.net.clone(), ActorHead::GaussianValue)
    }

    /// Samples actions for every slot of `obs [n, O]` into `actions [n, A]`, writing
    /// their log-probabilities `logp [n]` and the values `values [n]`.
    fn act(
        &mut self,
        obs: &[f32],
        n: usize,
        rng: &mut Pcg64,
        actions: &mut [f32],
        logp: &mut [f32],
        values: &mut [f32],
    ) {
        let y = self.net.forward(obs, n, &mut self.c_step);
        let w = ACTION_DIM + 1;
        for a in 0..n {
            let row = &y[a * w..(a + 1) * w];
            let act = &mut actions[a * ACTION_DIM..(a + 1) * ACTION_DIM];
            gaussian::sample(&row[..ACTION_DIM], &self.log_std, rng, act);
            logp[a] = gaussian::log_prob(act, &row[..ACTION_DIM], &self.log_std);
            values[a] = row[ACTION_DIM];
        }
    }

    /// The values `out [n]` of `obs [n, O]`.
    fn values(&mut self, obs: &[f32], n: usize, out: &mut [f32]) {
        let y = self.net.forward(obs, n, &mut self.c_step);
        let w = ACTION_DIM + 1;
        for (o, row) in out.iter_mut().zip(y.chunks_exact(w)) {
            *o = row[ACTION_DIM];
        }
    }

    /// `epochs` passes of minibatch updates over the rollout's valid transitions
    /// (shuffled by `rng`) at learning rate `lr`.
    pub fn update(&mut self, r: &Rollout, lr: f32, rng: &mut Pcg64) -> PpoUpdateStats {
        let mut order: Vec<usize> = (0..r.t * r.n).filter(|&i| r.valid[i]).collect();
        let b = self.cfg.batch_size;
        let mut stats = PpoUpdateStats::default();
        for _ in 0..self.cfg.epochs {
            order.shuffle(rng);
            for ids in order.chunks_exact(b) {
                let (ls, norm) = self.minibatch(r, ids, lr);
                stats.minibatches += 1;
                stats.grad_norm += norm;
                stats.loss.accumulate(&ls);
            }
        }
        let k = stats.minibatches.max(1) as f32;
        stats.grad_norm /= k;
        stats.loss.average(k);
        stats
    }

    /// One gradient step on the rollout transitions `ids` (`B` of them, time-major
    /// indices `t N + n`); returns the loss terms and the gradient norm before clipping.
    fn minibatch(&mut self, r: &Rollout, ids: &[usize], lr: f32) -> (LossStats, f32) {
        let (a_dim, w) = (ACTION_DIM, ACTION_DIM + 1);
        let net = &self.net;
        // Forward, rows split over the shards.
        par_shards(&mut self.shards, |sh| {
            let rows = sh.b1 - sh.b0;
            if rows == 0 {
                return;
            }
            net.prepare(&mut sh.cache, rows);
            let x = sh.cache.input_mut();
            for (j, &i) in ids[sh.b0..sh.b1].iter().enumerate() {
                x[j * OBS_DIM..(j + 1) * OBS_DIM]
                    .copy_from_slice(&r.obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
            }
            net.forward_prepared(&mut sh.cache);
        });
        for sh in &self.shards {
            let y = sh.cache.output();
            for (j, row) in (sh.b0..sh.b1).zip(y.chunks_exact(w)) {
                self.mean[j * a_dim..(j + 1) * a_dim].copy_from_slice(&row[..a_dim]);
                self.value[j] = row[a_dim];
            }
        }
        for (j, &i) in ids.iter().enumerate() {
            self.mb_actions[j * a_dim..(j + 1) * a_dim]
                .copy_from_slice(&r.actions[i * a_dim..(i + 1) * a_dim]);
            self.mb_logp[j] = r.logp[i];
            self.mb_adv[j] = r.adv[i];
            self.mb_returns[j] = r.returns[i];
            self.mb_values[j] = r.values[i];
        }
        let mb = MinibatchData {
            actions: &self.mb_actions,
            logp_old: &self.mb_logp,
            adv: &self.mb_adv,
            returns: &self.mb_returns,
            values_old: &self.mb_values,
            valid: &self.mb_valid,
            teacher: &[],
            teacher_valid: &[],
        };
        let ls = ppo_loss(
            &self.cfg.loss(),
            &mb,
            &self.mean,
            &self.value,
            &self.log_std,
            &mut self.d_mean,
            &mut self.d_value,
            &mut self.d_log_std,
        );
        for (j, row) in self.d_out.chunks_exact_mut(w).enumerate() {
            row[..a_dim].copy_from_slice(&self.d_mean[j * a_dim..(j + 1) * a_dim]);
            row[a_dim] = self.d_value[j];
        }
        // Backward, same shards.
        let d_out = &self.d_out;
        par_shards(&mut self.shards, |sh| {
            sh.grads.fill(0.0);
            if sh.b1 > sh.b0 {
                net.backward(
                    &mut sh.cache,
                    &d_out[sh.b0 * w..sh.b1 * w],
                    Some(&mut sh.grads),
                    None,
                );
            }
        });
        let p = self.net.n_params();
        let (g_net, g_ls) = self.grads.split_at_mut(p);
        g_net.copy_from_slice(&self.shards[0].grads);
        for sh in &self.shards[1..] {
            g_net.iter_mut().zip(&sh.grads).for_each(|(g, s)| *g += s);
        }
        g_ls.copy_from_slice(&self.d_log_std);
        let norm = clip_grad_norm(&mut self.grads, self.cfg.max_grad_norm);
        let (g_net, g_ls) = self.grads.split_at(p);
        self.adam_net.step(self.net.params_mut(), g_net, lr);
        self.adam_log_std.step(&mut self.log_std, g_ls, lr);
        self.grad_steps += 1;
        (ls, norm)
    }
}

/// Orthogonal initialisation as the proposed network's: gain `sqrt 2` on the trunk's
/// weights, 0.01 on the output layer's mean rows, 1 on its value row, zero biases;
/// matrices drawn in layer order from one PCG64 stream seeded by `seed`.
fn init_orthogonal(net: &mut Mlp, seed: u64) {
    let sizes = net.sizes().to_vec();
    let layers = sizes.len() - 1;
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x0A11_0001);
    let params = net.params_mut();
    let mut off = 0;
    for l in 0..layers {
        let (k, m) = (sizes[l], sizes[l + 1]);
        let (w, rest) = params[off..].split_at_mut(m * k);
        if l + 1 < layers {
            orthogonal(w, m, k, std::f32::consts::SQRT_2, &mut rng);
        } else {
            let (mean_rows, value_row) = w.split_at_mut(ACTION_DIM * k);
            orthogonal(mean_rows, ACTION_DIM, k, 0.01, &mut rng);
            orthogonal(value_row, 1, k, 1.0, &mut rng);
        }
        rest[..m].fill(0.0);
        off += m * k + m;
    }
}

/// A finished plain-PPO run.
#[derive(Debug, Clone)]
pub struct PpoRun {
    /// The trained policy (deterministic: the mean, clipped to `[-1, 1]`).
    pub actor: TrainedActor,
    /// The policy's final log standard deviation `[A]`.
    pub log_std: Vec<f32>,
    /// One row per update.
    pub rows: Vec<MetricsRow>,
}

/// Trains plain PPO for `cfg.total_steps` agent steps on `cfg.stage`.
///
/// # Errors
///
/// If the configuration is unusable, the stage is unknown or its map does not load.
pub fn run(cfg: &PpoMlpConfig) -> Result<PpoRun, BaselineError> {
    run_with(cfg, &mut |_| {})
}

/// [`run`], calling `on_row` with every metrics row as it is logged (progress).
///
/// # Errors
///
/// As [`run`].
pub fn run_with(
    cfg: &PpoMlpConfig,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<PpoRun, BaselineError> {
    let mut learner = PpoMlp::new(cfg)?;
    let stage = portpilot_sim::stage::by_name(&cfg.stage)
        .ok_or_else(|| BaselineError::UnknownStage(cfg.stage.clone()))?;
    let map = Arc::new(
        portpilot_sim::map::builtin(&stage.map).map_err(|e| BaselineError::Map(e.to_string()))?,
    );
    let world = WorldConfig {
        reward: cfg.reward,
        ..WorldConfig::default()
    };
    let mut batch = Batch::new(
        stage,
        map,
        &world,
        ActionSpec::default(),
        cfg.n_envs,
        cfg.threads,
        episode_seed(cfg.seed ^ SALT_TRAIN, 0, 0),
    );
    let n = batch.n_agents();
    let t_len = cfg.buffer_size.div_ceil(n);
    let mut r = Rollout::new(t_len, n, 1, 0);
    let mut actions = vec![0.0f32; n * ACTION_DIM];
    let mut ep_return = vec![0.0f64; n];
    let mut finished = Vec::with_capacity(n * 8);
    let mut outcomes: VecDeque<(bool, bool)> = VecDeque::with_capacity(101);
    let mut returns: VecDeque<f64> = VecDeque::with_capacity(101);
    let (mut steps, mut episodes, mut timeouts, mut update) = (0u64, 0u64, 0u64, 0u64);
    let (mut env_s, mut upd_s) = (0.0f64, 0.0f64);
    let mut rows = Vec::new();
    while steps < cfg.total_steps {
        let t_iter = Instant::now();
        let grads_before = learner.grad_steps;
        // 1. Anneal the learning rate.
        let frac = 1.0 - steps as f32 / cfg.total_steps as f32;
        let lr = if cfg.anneal_lr {
            cfg.learning_rate * frac.max(0.0)
        } else {
            cfg.learning_rate
        };
        // 2. Collect a rollout from freshly seeded worlds.
        let seed_u = episode_seed(cfg.seed ^ SALT_TRAIN, 0, update);
        batch.reseed(seed_u);
        ep_return.fill(0.0);
        let mut rng = Pcg64::seed_from_u64(seed_u ^ 0xA5A5);
        for t in 0..t_len {
            let row = t * n;
            r.obs[row * OBS_DIM..(row + n) * OBS_DIM].copy_from_slice(&batch.obs);
            r.first[row..row + n].copy_from_slice(&batch.first);
            learner.act(
                &batch.obs,
                n,
                &mut rng,
                &mut actions,
                &mut r.logp[row..row + n],
                &mut r.values[row..row + n],
            );
            r.actions[row * ACTION_DIM..(row + n) * ACTION_DIM].copy_from_slice(&actions);
            batch.step(&actions);
            r.rewards[row..row + n].copy_from_slice(&batch.rewards);
            r.dones[row..row + n].copy_from_slice(&batch.done);
            r.valid[row..row + n].copy_from_slice(&batch.valid);
            for a in (0..n).filter(|&a| batch.valid[a]) {
                ep_return[a] += f64::from(batch.rewards[a]);
                if batch.done[a] {
                    push_window(&mut returns, ep_return[a], 100);
                    ep_return[a] = 0.0;
                }
            }
            batch.drain_finished(&mut finished);
            for e in finished.drain(..) {
                episodes += 1;
                if e.outcome == Outcome::Timeout {
                    timeouts += 1;
                }
                push_window(
                    &mut outcomes,
                    (e.outcome == Outcome::Success, e.outcome.is_collision()),
                    100,
                );
            }
        }
        learner.values(&batch.obs, n, &mut r.last_value);
        compute_gae(&mut r, cfg.gamma, cfg.gae_lambda);
        let valid_steps = r.valid_steps() as u64;
        let v_sum: f64 = r
            .values
            .iter()
            .zip(&r.valid)
            .filter(|(_, v)| **v)
            .map(|(x, _)| f64::from(*x))
            .sum();
        let t_upd = Instant::now();
        env_s += (t_upd - t_iter).as_secs_f64();
        // 3. The update.
        let mut shuffle_rng = Pcg64::seed_from_u64(seed_u ^ 0x5A5A);
        let st = learner.update(&r, lr, &mut shuffle_rng);
        upd_s += t_upd.elapsed().as_secs_f64();
        steps += valid_steps;
        update += 1;
        // 4. Log.
        let dt = t_iter.elapsed().as_secs_f64().max(1e-9);
        let row = MetricsRow {
            steps,
            grad_steps: learner.grad_steps,
            episodes,
            timeouts,
            stage: 0,
            success_rate: rate(outcomes.iter().map(|o| o.0)),
            collision_rate: rate(outcomes.iter().map(|o| o.1)),
            mean_episode_reward: if returns.is_empty() {
                0.0
            } else {
                returns.iter().sum::<f64>() / returns.len() as f64
            },
            critic_loss: f64::from(st.loss.v_loss),
            actor_loss: f64::from(st.loss.pg_loss),
            alpha: 0.0,
            q_mean: v_sum / valid_steps.max(1) as f64,
            steps_per_sec: valid_steps as f64 / dt,
            grad_steps_per_sec: (learner.grad_steps - grads_before) as f64 / dt,
            env_seconds: env_s,
            update_seconds: upd_s,
        };
        on_row(&row);
        rows.push(row);
    }
    Ok(PpoRun {
        actor: learner.trained_actor(),
        log_std: learner.log_std.clone(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_capacity_is_the_proposed_networks_feed_forward_part() {
        let cfg = PpoMlpConfig::default();
        let c = cfg.param_counts();
        assert_eq!(
            (c.trunk, c.actor_mean, c.critic, c.log_std),
            (47_232, 258, 129, 2)
        );
        assert_eq!(c.total, 47_621);
        let net = PpoMlp::new(&cfg).unwrap();
        assert_eq!(net.net().n_params() + net.log_std().len(), c.total);
        assert_eq!(cfg.sizes(), vec![OBS_DIM, 128, 128, 128, ACTION_DIM + 1]);
    }

    #[test]
    fn defaults_are_the_papers_table_and_toml_refuses_unknown_keys() {
        let c = PpoMlpConfig::default();
        assert_eq!(
            (c.batch_size, c.buffer_size, c.n_envs, c.stage.as_str()),
            (2048, 40_960, 8, "3")
        );
        assert_eq!(
            (c.learning_rate, c.gamma, c.gae_lambda, c.clip),
            (3e-4, 0.99, 0.95, 0.2)
        );
        let c = PpoMlpConfig::from_toml("stage = \"1a\"\nhidden = [64, 64]\n").unwrap();
        assert_eq!((c.stage.as_str(), c.hidden.len()), ("1a", 2));
        assert!(PpoMlpConfig::from_toml("curriculum = \"staged\"").is_err());
        let bad = PpoMlpConfig {
            stage: "9z".into(),
            ..PpoMlpConfig::default()
        };
        assert!(PpoMlp::new(&bad).is_err());
    }

    /// The sharded minibatch step equals the single-threaded one up to the order of the
    /// gradient sum.
    #[test]
    fn sharded_updates_match_a_single_thread() {
        let base = PpoMlpConfig {
            hidden: vec![16, 16],
            batch_size: 64,
            buffer_size: 128,
            n_envs: 2,
            epochs: 2,
            ..PpoMlpConfig::default()
        };
        let (t, n) = (64, 2);
        let mut r = Rollout::new(t, n, 1, 0);
        let mut g = Pcg64::seed_from_u64(4);
        use rand::RngExt;
        for v in r.obs.iter_mut() {
            *v = g.random_range(-1.0f32..1.0);
        }
        for v in r.actions.iter_mut() {
            *v = g.random_range(-1.0f32..1.0);
        }
        for k in 0..t * n {
            r.valid[k] = k % 7 != 3;
            r.dones[k] = k % 29 == 0;
            r.rewards[k] = g.random_range(-0.1f32..0.1);
            r.values[k] = g.random_range(-0.5f32..0.5);
            r.logp[k] = g.random_range(-3.0f32..-1.0);
        }
        compute_gae(&mut r, 0.99, 0.95);
        let mut one = PpoMlp::new(&PpoMlpConfig {
            threads: 1,
            ..base.clone()
        })
        .unwrap();
        let mut two = PpoMlp::new(&PpoMlpConfig { threads: 2, ..base }).unwrap();
        let s1 = one.update(&r, 1e-3, &mut Pcg64::seed_from_u64(9));
        let s2 = two.update(&r, 1e-3, &mut Pcg64::seed_from_u64(9));
        // 110 valid transitions: one full minibatch of 64 per epoch.
        assert_eq!(s1.minibatches, 2);
        assert!((s1.loss.pg_loss - s2.loss.pg_loss).abs() < 1e-5);
        let worst = one
            .net()
            .params()
            .iter()
            .zip(two.net().params())
            .map(|(a, b)| (a - b).abs())
            // A NaN difference must fail the check (`f32::max` would drop it).
            .fold(0.0f32, |w, d| if d.is_nan() || d > w { d } else { w });
        assert!(worst < 1e-5, "1 vs 2 threads: {worst:e}");
        let fresh = PpoMlp::new(&PpoMlpConfig {
            threads: 1,
            ..PpoMlpConfig {
                hidden: vec![16, 16],
                batch_size: 64,
                buffer_size: 128,
                ..PpoMlpConfig::default()
            }
        })
        .unwrap();
        assert_ne!(
            one.net().params(),
            fresh.net().params(),
            "the update moved nothing"
        );
    }
}
