//! Deep deterministic policy gradient (Lillicrap et al. 2016): a deterministic actor with
//! `tanh` output, one critic, Polyak-averaged target actor and critic, and Gaussian or
//! Ornstein-Uhlenbeck exploration noise. The TD target uses the target actor's action
//! as is (no target-policy smoothing, no twin critics: that is TD3).
//!
//! # Shape legend
//!
//! ```text
//! B = minibatch rows, O = OBS_DIM, A = ACTION_DIM
//! actor:  [B, O] -> [B, A], a = tanh(.)
//! critic: [B, O + A] -> [B, 1]
//! ```

use super::mlp::{Activation, Init, Mlp, MlpCache};
use super::replay::{Minibatch, Replay};
use super::resume::{Learnt, Resume};
use super::sac::{ParamCounts, mlp_params};
use super::{
    ActorHead, BaselineError, MetricsRow, OffPolicy, RunSettings, TrainedActor, UpdateStats,
    fill_state_action,
};
use crate::adam::{Adam, AdamConfig};
use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_sim::reward::RewardConfig;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// Exploration noise added to the actor's action (then clipped to `[-1, 1]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Noise {
    /// Independent `N(0, sigma^2)` per step and dimension (CleanRL, TD3).
    Gaussian {
        /// Standard deviation, in normalised action units.
        sigma: f32,
    },
    /// Ornstein-Uhlenbeck per agent slot, `x += theta (0 - x) + sigma N(0, 1)` per tick
    /// (the DDPG paper's theta 0.15, sigma 0.2), reset at each episode start.
    OrnsteinUhlenbeck {
        /// Mean reversion per tick.
        theta: f32,
        /// Standard deviation of the per-tick innovation.
        sigma: f32,
    },
}

/// DDPG's hyperparameters; every field has a default, so a TOML file names only changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DdpgConfig {
    /// Seed of everything random in the run (worlds, initial weights, sampling, noise).
    pub seed: u64,
    /// Agent (USV decision) steps to train for. Default 5 M (the paper's budget).
    pub total_steps: u64,
    /// Stages trained on, in order (built-in names). Default: the curriculum
    /// `["1a", "1b", "2a", "2b", "3"]`; one name trains on that stage only.
    pub stages: Vec<String>,
    /// Success rate over the last `advance_window` episodes of a stage that moves to the
    /// next stage. Default 0.8.
    pub advance_success: f64,
    /// Episodes in the advancement window. Default 100.
    pub advance_window: usize,
    /// Parallel worlds. Default 8.
    pub n_envs: usize,
    /// Threads stepping the simulator. Default 2.
    pub threads: usize,
    /// Replay capacity, transitions. Default 1 000 000.
    pub buffer_size: usize,
    /// Minibatch rows per gradient step. Default 256.
    pub batch_size: usize,
    /// Agent steps of uniform random actions before learning starts. Default 10 000.
    pub learning_starts: u64,
    /// Gradient steps per batch step. Default 1.
    pub gradient_steps: usize,
    /// Discount. Default 0.99.
    pub gamma: f32,
    /// Polyak coefficient of both targets. Default 0.005.
    pub tau: f32,
    /// Actor learning rate. Default 1e-4 (the DDPG paper).
    pub actor_lr: f32,
    /// Critic learning rate. Default 1e-3 (the DDPG paper).
    pub critic_lr: f32,
    /// Gradient steps per actor (and target) update. Default 1.
    pub policy_frequency: usize,
    /// Exploration noise. Default Gaussian, sigma 0.1 (CleanRL's DDPG).
    pub noise: Noise,
    /// Factor on the simulator's reward inside the TD target. Default 1.
    pub reward_scale: f32,
    /// Hidden widths of actor and critic. Default `[128, 128, 128]`.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity. Default ReLU.
    pub activation: Activation,
    /// Weight initialisation of the hidden layers. Default `torch.nn.Linear`'s.
    pub init: Init,
    /// Bound of the uniform initialisation of both output layers. Default 3e-3 (the
    /// DDPG paper), so initial actions and Q values are near zero.
    pub last_layer_scale: f32,
    /// Adam's epsilon. Default 1e-8 (PyTorch's).
    pub adam_eps: f32,
    /// Agent steps between metrics rows. Default 10 000.
    pub log_every: u64,
    /// Agent steps per segment: each segment starts from worlds and generators seeded
    /// from the run seed and its index, and the run is checkpointed at each boundary
    /// (`crate::baselines::resume`). Default 100 000 (50 segments in 5 M steps).
    pub checkpoint_every: u64,
    /// Reward weights and variant (the proposed method's defaults).
    pub reward: RewardConfig,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            total_steps: 5_000_000,
            stages: portpilot_sim::stage::CURRICULUM
                .iter()
                .map(|s| s.to_string())
                .collect(),
            advance_success: 0.8,
            advance_window: 100,
            n_envs: 8,
            threads: 2,
            buffer_size: 1_000_000,
            batch_size: 256,
            learning_starts: 10_000,
            gradient_steps: 1,
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 1e-4,
            critic_lr: 1e-3,
            policy_frequency: 1,
            noise: Noise::Gaussian { sigma: 0.1 },
            reward_scale: 1.0,
            hidden: vec![128, 128, 128],
            activation: Activation::Relu,
            init: Init::FanInUniform,
            last_layer_scale: 3e-3,
            adam_eps: 1e-8,
            log_every: 10_000,
            checkpoint_every: 100_000,
            reward: RewardConfig::default(),
        }
    }
}

impl DdpgConfig {
    /// Layer widths of the actor: `O, hidden.., A`.
    pub fn actor_sizes(&self) -> Vec<usize> {
        let mut s = vec![OBS_DIM];
        s.extend(&self.hidden);
        s.push(ACTION_DIM);
        s
    }

    /// Layer widths of the critic: `O + A, hidden.., 1`.
    pub fn critic_sizes(&self) -> Vec<usize> {
        let mut s = vec![OBS_DIM + ACTION_DIM];
        s.extend(&self.hidden);
        s.push(1);
        s
    }

    /// Trainable parameter counts.
    pub fn param_counts(&self) -> ParamCounts {
        let actor = mlp_params(&self.actor_sizes());
        let critic = mlp_params(&self.critic_sizes());
        ParamCounts {
            actor,
            critic,
            total: actor + critic,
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

    fn settings(&self) -> RunSettings {
        super::run_settings_of!(self)
    }

    /// Checks every field against its accepted range (the shared run settings, the
    /// reward and the stages included).
    ///
    /// # Errors
    ///
    /// [`BaselineError::Config`] naming the field, its value and the range.
    pub fn check(&self) -> Result<(), BaselineError> {
        use portpilot_sim::validate::{Interval, int, real};
        let unit = Interval::above(0.0, 1.0);
        real("gamma", self.gamma, unit)?;
        real("tau", self.tau, unit)?;
        real("actor_lr", self.actor_lr, unit)?;
        real("critic_lr", self.critic_lr, unit)?;
        int("policy_frequency", self.policy_frequency, 1, 1000)?;
        match self.noise {
            Noise::Gaussian { sigma } => {
                real("noise.sigma", sigma, Interval::closed(0.0, 10.0))?;
            }
            Noise::OrnsteinUhlenbeck { theta, sigma } => {
                real("noise.theta", theta, Interval::closed(0.0, 1.0))?;
                real("noise.sigma", sigma, Interval::closed(0.0, 10.0))?;
            }
        }
        real(
            "reward_scale",
            self.reward_scale,
            Interval::above(0.0, 1000.0),
        )?;
        super::check_widths("hidden", &self.hidden)?;
        real("last_layer_scale", self.last_layer_scale, unit)?;
        real("adam_eps", self.adam_eps, unit)?;
        self.settings().check()
    }
}

/// The DDPG learner: networks, optimisers and every buffer of a gradient step.
pub struct Ddpg {
    cfg: DdpgConfig,
    actor: Mlp,
    actor_target: Mlp,
    q: Mlp,
    q_target: Mlp,
    actor_adam: Adam,
    q_adam: Adam,
    g_actor: Vec<f32>,
    g_q: Vec<f32>,
    c_actor: MlpCache,
    c_actor_target: MlpCache,
    c_q: MlpCache,
    c_q_target: MlpCache,
    c_explore: MlpCache,
    mb: Minibatch,
    /// `a [B, A]` of the latest actor forward (after `tanh`).
    a_pi: Vec<f32>,
    /// `y [B]`.
    y: Vec<f32>,
    /// `d_q [B, 1]`.
    d_q: Vec<f32>,
    /// `d_x [B, O + A]`.
    d_in: Vec<f32>,
    /// `d_out [B, A]` of the actor's pre-`tanh` output.
    d_out: Vec<f32>,
    /// Ornstein-Uhlenbeck state per agent slot, `[agents, A]`.
    ou: Vec<f32>,
    rng: Pcg64,
    grad_steps: u64,
}

impl Ddpg {
    /// A fresh learner for `cfg` (weights from `cfg.seed`; targets start as copies).
    ///
    /// # Errors
    ///
    /// If a hyperparameter is unusable.
    pub fn new(cfg: &DdpgConfig) -> Result<Self, BaselineError> {
        cfg.check()?;
        let (seed, act, last) = (cfg.seed, cfg.activation, Some(cfg.last_layer_scale));
        let actor = Mlp::new(&cfg.actor_sizes(), act, cfg.init, last, seed ^ 0xA1);
        let q = Mlp::new(&cfg.critic_sizes(), act, cfg.init, last, seed ^ 0xC1);
        let adam = AdamConfig {
            eps: cfg.adam_eps,
            ..AdamConfig::default()
        };
        let b = cfg.batch_size;
        Ok(Self {
            actor_adam: Adam::new(actor.n_params(), adam),
            q_adam: Adam::new(q.n_params(), adam),
            g_actor: vec![0.0; actor.n_params()],
            g_q: vec![0.0; q.n_params()],
            c_actor: actor.cache(b),
            c_actor_target: actor.cache(b),
            c_q: q.cache(b),
            c_q_target: q.cache(b),
            c_explore: actor.cache(cfg.n_envs * 4),
            mb: Minibatch::new(b, OBS_DIM, ACTION_DIM),
            a_pi: vec![0.0; b * ACTION_DIM],
            y: vec![0.0; b],
            d_q: vec![0.0; b],
            d_in: vec![0.0; b * (OBS_DIM + ACTION_DIM)],
            d_out: vec![0.0; b * ACTION_DIM],
            ou: Vec::new(),
            rng: Pcg64::seed_from_u64(seed ^ 0xDD96_DD96),
            grad_steps: 0,
            actor_target: actor.clone(),
            q_target: q.clone(),
            actor,
            q,
            cfg: cfg.clone(),
        })
    }

    /// The actor network.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The critic.
    pub fn critic(&self) -> &Mlp {
        &self.q
    }

    /// The deterministic policy `tanh(actor(s))`.
    pub fn trained_actor(&self) -> TrainedActor {
        TrainedActor::new(self.actor.clone(), ActorHead::Deterministic)
    }

    /// Gradient steps taken.
    pub fn grad_steps(&self) -> u64 {
        self.grad_steps
    }

    /// One gradient step on a minibatch drawn from `replay` (allocation-free).
    ///
    /// # Panics
    ///
    /// If `replay` is empty.
    pub fn gradient_step(&mut self, replay: &Replay) -> UpdateStats {
        let b = self.mb.rows;
        let inv_b = 1.0 / b as f32;
        replay.sample(&mut self.rng, &mut self.mb);
        let (gamma, scale) = (self.cfg.gamma, self.cfg.reward_scale);

        // TD target: y = s r + gamma (1 - d) Q'(s', tanh(mu'(s'))).
        let out = self
            .actor_target
            .forward(&self.mb.next_obs, b, &mut self.c_actor_target);
        for (a, &o) in self.a_pi.iter_mut().zip(out) {
            *a = o.tanh();
        }
        self.q_target.prepare(&mut self.c_q_target, b);
        fill_state_action(
            self.c_q_target.input_mut(),
            &self.mb.next_obs,
            &self.a_pi,
            b,
        );
        let qt = self.q_target.forward_prepared(&mut self.c_q_target);
        let it = self
            .y
            .iter_mut()
            .zip(qt)
            .zip(&self.mb.rew)
            .zip(&self.mb.terminal);
        for (((y, &qt), &r), &d) in it {
            *y = scale * r + gamma * (1.0 - d) * qt;
        }

        // Critic: mean (Q(s, a) - y)^2.
        self.q.prepare(&mut self.c_q, b);
        fill_state_action(self.c_q.input_mut(), &self.mb.obs, &self.mb.act, b);
        let q = self.q.forward_prepared(&mut self.c_q);
        let (mut loss, mut q_mean) = (0.0f64, 0.0f64);
        for ((&q, &y), d) in q.iter().zip(&self.y).zip(self.d_q.iter_mut()) {
            let e = q - y;
            loss += f64::from(e * e);
            q_mean += f64::from(q);
            *d = 2.0 * e * inv_b;
        }
        self.g_q.fill(0.0);
        self.q
            .backward(&mut self.c_q, &self.d_q, Some(&mut self.g_q), None);
        self.q_adam
            .step(self.q.params_mut(), &self.g_q, self.cfg.critic_lr);

        self.grad_steps += 1;
        let mut actor_loss = None;
        if self
            .grad_steps
            .is_multiple_of(self.cfg.policy_frequency as u64)
        {
            actor_loss = Some(self.actor_step());
            self.actor_target.polyak_from(&self.actor, self.cfg.tau);
            self.q_target.polyak_from(&self.q, self.cfg.tau);
        }
        UpdateStats {
            critic_loss: loss / b as f64,
            actor_loss,
            q_mean: q_mean / b as f64,
        }
    }

    /// Actor loss `-mean Q(s, tanh(mu(s)))` and its step; returns the loss.
    fn actor_step(&mut self) -> f64 {
        let b = self.mb.rows;
        let inv_b = 1.0 / b as f32;
        let out = self.actor.forward(&self.mb.obs, b, &mut self.c_actor);
        for (a, &o) in self.a_pi.iter_mut().zip(out) {
            *a = o.tanh();
        }
        self.q.prepare(&mut self.c_q, b);
        fill_state_action(self.c_q.input_mut(), &self.mb.obs, &self.a_pi, b);
        let q = self.q.forward_prepared(&mut self.c_q);
        let loss = -q.iter().map(|&v| f64::from(v)).sum::<f64>() / b as f64;
        self.d_q.fill(-inv_b);
        self.q
            .backward(&mut self.c_q, &self.d_q, None, Some(&mut self.d_in));
        let w_in = OBS_DIM + ACTION_DIM;
        for r in 0..b {
            for j in 0..ACTION_DIM {
                let a = self.a_pi[r * ACTION_DIM + j];
                self.d_out[r * ACTION_DIM + j] = self.d_in[r * w_in + OBS_DIM + j] * (1.0 - a * a);
            }
        }
        self.g_actor.fill(0.0);
        self.actor.backward(
            &mut self.c_actor,
            &self.d_out,
            Some(&mut self.g_actor),
            None,
        );
        self.actor_adam
            .step(self.actor.params_mut(), &self.g_actor, self.cfg.actor_lr);
        loss
    }
}

impl OffPolicy for Ddpg {
    fn explore(&mut self, obs: &[f32], first: &[bool], n: usize, out: &mut [f32]) {
        let y = self.actor.forward(obs, n, &mut self.c_explore);
        if self.ou.len() != n * ACTION_DIM {
            self.ou = vec![0.0; n * ACTION_DIM];
        }
        for r in 0..n {
            if first.get(r).copied().unwrap_or(false) {
                self.ou[r * ACTION_DIM..(r + 1) * ACTION_DIM].fill(0.0);
            }
            for j in 0..ACTION_DIM {
                let k = r * ACTION_DIM + j;
                let z: f32 = self.rng.sample(StandardNormal);
                let noise = match self.cfg.noise {
                    Noise::Gaussian { sigma } => sigma * z,
                    Noise::OrnsteinUhlenbeck { theta, sigma } => {
                        self.ou[k] += -theta * self.ou[k] + sigma * z;
                        self.ou[k]
                    }
                };
                out[k] = (y[k].tanh() + noise).clamp(-1.0, 1.0);
            }
        }
    }

    fn update(&mut self, replay: &Replay) -> UpdateStats {
        self.gradient_step(replay)
    }

    fn alpha(&self) -> f64 {
        0.0
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = Pcg64::seed_from_u64(seed ^ 0xDD96_DD96);
        self.ou.fill(0.0);
    }

    fn learnt(&self) -> Learnt {
        let mut l = Learnt::default();
        for net in [&self.actor, &self.actor_target, &self.q, &self.q_target] {
            l.push_net(net);
        }
        l.push_adam(&self.actor_adam);
        l.push_adam(&self.q_adam);
        l.counters.push(self.grad_steps);
        l
    }

    fn restore(&mut self, l: &Learnt) -> Result<(), BaselineError> {
        let mut r = l.reader();
        for net in [
            &mut self.actor,
            &mut self.actor_target,
            &mut self.q,
            &mut self.q_target,
        ] {
            r.net(net)?;
        }
        r.adam(&mut self.actor_adam)?;
        r.adam(&mut self.q_adam)?;
        self.grad_steps = r.counter()?;
        r.done()
    }
}

/// A finished DDPG run.
#[derive(Debug, Clone)]
pub struct DdpgRun {
    /// The trained policy (deterministic: `tanh(actor(s))`).
    pub actor: TrainedActor,
    /// One row per logged interval.
    pub rows: Vec<MetricsRow>,
}

/// Trains DDPG for `cfg.total_steps` agent steps on `cfg.stages`.
///
/// # Errors
///
/// If the configuration is unusable, a stage is unknown or its map does not load.
pub fn run(cfg: &DdpgConfig) -> Result<DdpgRun, BaselineError> {
    run_with(cfg, &mut |_| {})
}

/// [`run`], calling `on_row` with every metrics row as it is logged (progress).
///
/// # Errors
///
/// As [`run`].
pub fn run_with(
    cfg: &DdpgConfig,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<DdpgRun, BaselineError> {
    let run = run_resumable(cfg, &Resume::default(), on_row)?;
    Ok(DdpgRun {
        actor: run.actor,
        rows: run.rows,
    })
}

/// [`run_with`] with checkpoints (`crate::baselines::resume`): resumed from the newest
/// one when `ck` asks, and possibly stopped early at a segment boundary
/// (`Resume::max_segments_this_sitting`; then `finished` is false).
///
/// # Errors
///
/// As [`run`], and if a checkpoint cannot be written or was written by another
/// configuration.
pub fn run_resumable(
    cfg: &DdpgConfig,
    ck: &Resume,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<super::runner::Sitting, BaselineError> {
    let mut ddpg = Ddpg::new(cfg)?;
    let config = serde_json::to_value(cfg).map_err(|e| BaselineError::Config(e.to_string()))?;
    let t = super::train(cfg.settings(), &config, &mut ddpg, 0x3A3A_0002, ck, on_row)?;
    Ok(super::runner::Sitting {
        actor: ddpg.trained_actor(),
        rows: t.rows,
        finished: t.finished,
    })
}
