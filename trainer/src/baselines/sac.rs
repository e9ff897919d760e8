//! Soft actor-critic (Haarnoja et al. 2018, "SAC with automatic entropy adjustment"):
//! twin Q critics with Polyak-averaged targets, a tanh-squashed Gaussian actor with the
//! change-of-variables log-probability correction, and automatic temperature tuning
//! towards the target entropy `-A`. Defaults follow CleanRL's `sac_continuous_action`
//! and Stable-Baselines3 (lr 3e-4, gamma 0.99, tau 0.005, batch 256, buffer 1e6).
//!
//! # Shape legend
//!
//! ```text
//! B = minibatch rows, O = OBS_DIM, A = ACTION_DIM
//! actor:  [B, O] -> [B, 2A]   (mean, log-std pre-activation)
//! critic: [B, O + A] -> [B, 1]
//! ```
//!
//! The actor's log-std is squashed into `[LOG_STD_MIN, LOG_STD_MAX]` by
//! `ls = min + (max - min) (tanh(x) + 1) / 2` (CleanRL's form); the action is
//! `a = tanh(u)`, `u = mean + exp(ls) eps`, and
//! `log pi(a) = sum_j [-eps_j^2 / 2 - ls_j - ln sqrt(2 pi) - ln(1 - a_j^2 + 1e-6)]`.

use super::mlp::{Activation, Init, Mlp, MlpCache};
use super::replay::{Minibatch, Replay};
use super::resume::{Learnt, Resume};
use super::{
    ActorHead, BaselineError, MetricsRow, OffPolicy, RunSettings, TrainedActor, UpdateStats,
    fill_state_action,
};
use crate::adam::{Adam, AdamConfig};
use crate::net::gaussian::LN_SQRT_2PI;
use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_sim::reward::RewardConfig;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// Lower bound of the actor's log-std.
pub const LOG_STD_MIN: f32 = -5.0;
/// Upper bound of the actor's log-std.
pub const LOG_STD_MAX: f32 = 2.0;
/// The `1e-6` inside `ln(1 - tanh(u)^2 + 1e-6)`.
const SQUASH_EPS: f32 = 1e-6;

/// SAC's hyperparameters; every field has a default, so a TOML file names only changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Seed of everything random in the run (worlds, initial weights, sampling, noise).
    pub seed: u64,
    /// Agent (USV decision) steps to train for. Default 5 M (the paper's budget).
    pub total_steps: u64,
    /// Stages trained on, in order (built-in names). Default: the curriculum
    /// `["1a", "1b", "2a", "2b", "3"]`; one name trains on that stage only.
    pub stages: Vec<String>,
    /// Success rate over the last `advance_window` episodes of a stage that moves to the
    /// next stage. Default 0.8 (the paper's gate).
    pub advance_success: f64,
    /// Episodes in the advancement window. Default 100.
    pub advance_window: usize,
    /// Parallel worlds. Default 8 (as the proposed method).
    pub n_envs: usize,
    /// Threads stepping the simulator. Default 2.
    pub threads: usize,
    /// Replay capacity, transitions. Default 1 000 000 (~0.8 GB of f32).
    pub buffer_size: usize,
    /// Minibatch rows per gradient step. Default 256.
    pub batch_size: usize,
    /// Agent steps of uniform random actions before learning starts. Default 10 000.
    pub learning_starts: u64,
    /// Gradient steps per batch step (one step of all worlds; `n_envs` agent steps for
    /// single-USV stages). Default 1.
    pub gradient_steps: usize,
    /// Discount. Default 0.99.
    pub gamma: f32,
    /// Polyak coefficient of the target critics. Default 0.005.
    pub tau: f32,
    /// Actor learning rate. Default 3e-4.
    pub actor_lr: f32,
    /// Critic learning rate. Default 3e-4.
    pub critic_lr: f32,
    /// Temperature learning rate (on `ln alpha`). Default 3e-4.
    pub alpha_lr: f32,
    /// Initial temperature alpha. Default 1 (`ln alpha = 0`, as CleanRL and SB3).
    pub init_alpha: f32,
    /// Tune alpha towards `target_entropy`; otherwise alpha stays `init_alpha`. Default true.
    pub autotune: bool,
    /// Target entropy of the squashed policy, nats; `None` = `-ACTION_DIM`. Default `None`.
    pub target_entropy: Option<f32>,
    /// Gradient steps per actor (and temperature) update. Default 1.
    pub policy_frequency: usize,
    /// Gradient steps per target-network update. Default 1.
    pub target_frequency: usize,
    /// Factor on the simulator's reward inside the TD target (the SAC paper's reward
    /// scale). Default 1.
    pub reward_scale: f32,
    /// Hidden widths of actor and critics. Default `[128, 128, 128]`.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity. Default ReLU.
    pub activation: Activation,
    /// Weight initialisation. Default `torch.nn.Linear`'s.
    pub init: Init,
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

impl Default for SacConfig {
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
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 1.0,
            autotune: true,
            target_entropy: None,
            policy_frequency: 1,
            target_frequency: 1,
            reward_scale: 1.0,
            hidden: vec![128, 128, 128],
            activation: Activation::Relu,
            init: Init::FanInUniform,
            adam_eps: 1e-8,
            log_every: 10_000,
            checkpoint_every: 100_000,
            reward: RewardConfig::default(),
        }
    }
}

/// Trainable parameter counts of a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamCounts {
    /// Actor.
    pub actor: usize,
    /// One critic (targets are copies and not counted).
    pub critic: usize,
    /// Everything trained (SAC: actor + 2 critics; DDPG: actor + critic).
    pub total: usize,
}

/// Weights and biases of an MLP of widths `sizes`.
pub(crate) fn mlp_params(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

impl SacConfig {
    /// Layer widths of the actor: `O, hidden.., 2A`.
    pub fn actor_sizes(&self) -> Vec<usize> {
        let mut s = vec![OBS_DIM];
        s.extend(&self.hidden);
        s.push(2 * ACTION_DIM);
        s
    }

    /// Layer widths of a critic: `O + A, hidden.., 1`.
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
            total: actor + 2 * critic,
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
        real("alpha_lr", self.alpha_lr, unit)?;
        real("init_alpha", self.init_alpha, Interval::above(0.0, 1000.0))?;
        if let Some(h) = self.target_entropy {
            real("target_entropy", h, Interval::closed(-100.0, 100.0))?;
        }
        int("policy_frequency", self.policy_frequency, 1, 1000)?;
        int("target_frequency", self.target_frequency, 1, 1000)?;
        real(
            "reward_scale",
            self.reward_scale,
            Interval::above(0.0, 1000.0),
        )?;
        super::check_widths("hidden", &self.hidden)?;
        real("adam_eps", self.adam_eps, unit)?;
        self.settings().check()
    }
}

/// Samples the squashed Gaussian of one actor row.
///
/// In: `head [2A]` (mean, log-std pre-activation) and `eps [A]` (standard normal draws).
/// Out: `a [A] = tanh(mean + exp(ls) eps)`; returns `log pi(a)`.
pub fn squashed_sample(head: &[f32], eps: &[f32], a: &mut [f32]) -> f32 {
    let n = a.len();
    let (mean, pre) = head.split_at(n);
    let mut logp = 0.0;
    for j in 0..n {
        let ls = log_std_of(pre[j]);
        let u = mean[j] + ls.exp() * eps[j];
        let t = u.tanh();
        a[j] = t;
        logp += -0.5 * eps[j] * eps[j] - ls - LN_SQRT_2PI - (1.0 - t * t + SQUASH_EPS).ln();
    }
    logp
}

/// Backward of [`squashed_sample`] at fixed `eps` (the reparameterisation): given
/// `d_a [A]` (the loss's gradient w.r.t. the action) and `d_logp`, writes the gradient
/// w.r.t. the head's pre-activations into `d_head [2A]`. `a` is the sampled action.
pub fn squashed_backward(
    head: &[f32],
    eps: &[f32],
    a: &[f32],
    d_a: &[f32],
    d_logp: f32,
    d_head: &mut [f32],
) {
    let n = a.len();
    let (_, pre) = head.split_at(n);
    let (d_mean, d_pre) = d_head.split_at_mut(n);
    for j in 0..n {
        let t = pre[j].tanh();
        let ls = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (t + 1.0);
        let one_m = 1.0 - a[j] * a[j];
        // d logp / du = -d/du ln(1 - tanh(u)^2 + e) = 2 a (1 - a^2) / (1 - a^2 + e).
        let dlogp_du = 2.0 * a[j] * one_m / (one_m + SQUASH_EPS);
        let d_u = d_a[j] * one_m + d_logp * dlogp_du;
        d_mean[j] = d_u;
        let d_ls = d_u * ls.exp() * eps[j] - d_logp;
        d_pre[j] = d_ls * 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (1.0 - t * t);
    }
}

fn log_std_of(pre: f32) -> f32 {
    LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (pre.tanh() + 1.0)
}

/// The SAC learner: networks, optimisers and every buffer of a gradient step.
pub struct Sac {
    cfg: SacConfig,
    actor: Mlp,
    q: [Mlp; 2],
    q_target: [Mlp; 2],
    actor_adam: Adam,
    q_adam: [Adam; 2],
    alpha_adam: Adam,
    /// `[ln alpha]`.
    log_alpha: [f32; 1],
    target_entropy: f32,
    /// Gradient arenas, same layout as the networks' parameters.
    g_actor: Vec<f32>,
    g_q: [Vec<f32>; 2],
    c_actor: MlpCache,
    c_q: [MlpCache; 2],
    c_q_target: [MlpCache; 2],
    /// Exploration forward buffers (batch of all agent slots).
    c_explore: MlpCache,
    mb: Minibatch,
    /// `eps [B, A]`, `a [B, A]` of the latest policy sample.
    eps: Vec<f32>,
    a_pi: Vec<f32>,
    /// `log pi [B]` of the latest policy sample.
    logp: Vec<f32>,
    /// `y [B]`, the TD target.
    y: Vec<f32>,
    /// `d_q [B, 1]`.
    d_q: Vec<f32>,
    /// `d_x [B, O + A]` of each critic.
    d_in: [Vec<f32>; 2],
    /// `d_head [B, 2A]`.
    d_head: Vec<f32>,
    /// `eps [A]` for one exploration row.
    eps_row: Vec<f32>,
    rng: Pcg64,
    grad_steps: u64,
}

impl Sac {
    /// A fresh learner for `cfg` (weights from `cfg.seed`).
    ///
    /// # Errors
    ///
    /// If a hyperparameter is unusable.
    pub fn new(cfg: &SacConfig) -> Result<Self, BaselineError> {
        cfg.check()?;
        let seed = cfg.seed;
        let act = cfg.activation;
        let actor = Mlp::new(&cfg.actor_sizes(), act, cfg.init, None, seed ^ 0xA1);
        let q = [
            Mlp::new(&cfg.critic_sizes(), act, cfg.init, None, seed ^ 0xC1),
            Mlp::new(&cfg.critic_sizes(), act, cfg.init, None, seed ^ 0xC2),
        ];
        let q_target = q.clone();
        let adam = AdamConfig {
            eps: cfg.adam_eps,
            ..AdamConfig::default()
        };
        let b = cfg.batch_size;
        let n_explore = cfg.n_envs * 4;
        Ok(Self {
            actor_adam: Adam::new(actor.n_params(), adam),
            q_adam: [
                Adam::new(q[0].n_params(), adam),
                Adam::new(q[1].n_params(), adam),
            ],
            alpha_adam: Adam::new(1, adam),
            log_alpha: [cfg.init_alpha.ln()],
            target_entropy: cfg.target_entropy.unwrap_or(-(ACTION_DIM as f32)),
            g_actor: vec![0.0; actor.n_params()],
            g_q: [vec![0.0; q[0].n_params()], vec![0.0; q[1].n_params()]],
            c_actor: actor.cache(b),
            c_q: [q[0].cache(b), q[1].cache(b)],
            c_q_target: [q[0].cache(b), q[1].cache(b)],
            c_explore: actor.cache(n_explore),
            mb: Minibatch::new(b, OBS_DIM, ACTION_DIM),
            eps: vec![0.0; b * ACTION_DIM],
            a_pi: vec![0.0; b * ACTION_DIM],
            logp: vec![0.0; b],
            y: vec![0.0; b],
            d_q: vec![0.0; b],
            d_in: [
                vec![0.0; b * (OBS_DIM + ACTION_DIM)],
                vec![0.0; b * (OBS_DIM + ACTION_DIM)],
            ],
            d_head: vec![0.0; b * 2 * ACTION_DIM],
            eps_row: vec![0.0; ACTION_DIM],
            rng: Pcg64::seed_from_u64(seed ^ 0x5AC0_5AC0),
            grad_steps: 0,
            actor,
            q,
            q_target,
            cfg: cfg.clone(),
        })
    }

    /// The temperature `alpha = exp(ln alpha)`.
    pub fn alpha(&self) -> f32 {
        self.log_alpha[0].exp()
    }

    /// The actor network.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The critics.
    pub fn critics(&self) -> &[Mlp; 2] {
        &self.q
    }

    /// The deterministic policy `tanh(mean)` of the current actor.
    pub fn trained_actor(&self) -> TrainedActor {
        TrainedActor::new(self.actor.clone(), ActorHead::SquashedGaussian)
    }

    /// Gradient steps taken.
    pub fn grad_steps(&self) -> u64 {
        self.grad_steps
    }

    /// Draws `eps`, samples the policy at `obs [B, O]` (actor forward into `c_actor`),
    /// writing `a_pi`, `logp`.
    fn sample_policy(&mut self, next: bool) {
        let b = self.mb.rows;
        let obs = if next {
            &self.mb.next_obs
        } else {
            &self.mb.obs
        };
        let head = self.actor.forward(obs, b, &mut self.c_actor);
        for e in self.eps.iter_mut() {
            *e = self.rng.sample(StandardNormal);
        }
        let w = 2 * ACTION_DIM;
        for r in 0..b {
            self.logp[r] = squashed_sample(
                &head[r * w..(r + 1) * w],
                &self.eps[r * ACTION_DIM..(r + 1) * ACTION_DIM],
                &mut self.a_pi[r * ACTION_DIM..(r + 1) * ACTION_DIM],
            );
        }
    }

    /// One gradient step on a minibatch drawn from `replay` (allocation-free): critics,
    /// then (every `policy_frequency` steps) actor and temperature, then (every
    /// `target_frequency` steps) the targets.
    ///
    /// # Panics
    ///
    /// If `replay` is empty.
    pub fn gradient_step(&mut self, replay: &Replay) -> UpdateStats {
        let b = self.mb.rows;
        replay.sample(&mut self.rng, &mut self.mb);
        let alpha = self.alpha();
        let (gamma, scale) = (self.cfg.gamma, self.cfg.reward_scale);

        // TD target: y = s r + gamma (1 - d) (min_i Q'_i(s', a') - alpha log pi(a'|s')).
        self.sample_policy(true);
        for i in 0..2 {
            let c = &mut self.c_q_target[i];
            self.q_target[i].prepare(c, b);
            fill_state_action(c.input_mut(), &self.mb.next_obs, &self.a_pi, b);
            self.q_target[i].forward_prepared(c);
        }
        {
            let (q1, q2) = (self.c_q_target[0].output(), self.c_q_target[1].output());
            for r in 0..b {
                let soft = q1[r].min(q2[r]) - alpha * self.logp[r];
                self.y[r] = scale * self.mb.rew[r] + gamma * (1.0 - self.mb.terminal[r]) * soft;
            }
        }

        // Critics: L_i = mean (Q_i(s, a) - y)^2.
        let mut critic_loss = 0.0f64;
        let mut q_mean = 0.0f64;
        for i in 0..2 {
            let c = &mut self.c_q[i];
            self.q[i].prepare(c, b);
            fill_state_action(c.input_mut(), &self.mb.obs, &self.mb.act, b);
            let q = self.q[i].forward_prepared(c);
            let mut loss = 0.0f64;
            for ((&q, &y), d) in q.iter().zip(&self.y).zip(self.d_q.iter_mut()) {
                let e = q - y;
                loss += f64::from(e * e);
                *d = 2.0 * e / b as f32;
                if i == 0 {
                    q_mean += f64::from(q);
                }
            }
            critic_loss += loss / b as f64;
            self.g_q[i].fill(0.0);
            self.q[i].backward(c, &self.d_q, Some(&mut self.g_q[i]), None);
            self.q_adam[i].step(self.q[i].params_mut(), &self.g_q[i], self.cfg.critic_lr);
        }

        self.grad_steps += 1;
        let mut actor_loss = None;
        if self
            .grad_steps
            .is_multiple_of(self.cfg.policy_frequency as u64)
        {
            actor_loss = Some(self.actor_step(alpha));
        }
        if self
            .grad_steps
            .is_multiple_of(self.cfg.target_frequency as u64)
        {
            for i in 0..2 {
                self.q_target[i].polyak_from(&self.q[i], self.cfg.tau);
            }
        }
        UpdateStats {
            critic_loss: critic_loss / 2.0,
            actor_loss,
            q_mean: q_mean / b as f64,
        }
    }

    /// Actor loss `mean(alpha log pi(a|s) - min_i Q_i(s, a))`, `a` reparameterised, its
    /// step, and the temperature's step; returns the actor loss.
    fn actor_step(&mut self, alpha: f32) -> f64 {
        let b = self.mb.rows;
        let inv_b = 1.0 / b as f32;
        self.sample_policy(false);
        for i in 0..2 {
            let c = &mut self.c_q[i];
            self.q[i].prepare(c, b);
            fill_state_action(c.input_mut(), &self.mb.obs, &self.a_pi, b);
            self.q[i].forward_prepared(c);
        }
        // d loss / d Q_i = -1/B on the row's smaller critic, 0 on the other.
        let mut loss = 0.0f64;
        for i in 0..2 {
            for r in 0..b {
                let (q1, q2) = (self.c_q[0].output()[r], self.c_q[1].output()[r]);
                let first = q1 <= q2;
                if i == 0 {
                    loss += f64::from(alpha * self.logp[r] - q1.min(q2));
                }
                self.d_q[r] = if first == (i == 0) { -inv_b } else { 0.0 };
            }
            self.q[i].backward(&mut self.c_q[i], &self.d_q, None, Some(&mut self.d_in[i]));
        }
        let w_in = OBS_DIM + ACTION_DIM;
        let w = 2 * ACTION_DIM;
        let head = self.c_actor.output();
        let mut d_a = [0.0f32; ACTION_DIM];
        for r in 0..b {
            for (j, d) in d_a.iter_mut().enumerate() {
                let k = r * w_in + OBS_DIM + j;
                *d = self.d_in[0][k] + self.d_in[1][k];
            }
            squashed_backward(
                &head[r * w..(r + 1) * w],
                &self.eps[r * ACTION_DIM..(r + 1) * ACTION_DIM],
                &self.a_pi[r * ACTION_DIM..(r + 1) * ACTION_DIM],
                &d_a,
                alpha * inv_b,
                &mut self.d_head[r * w..(r + 1) * w],
            );
        }
        self.g_actor.fill(0.0);
        self.actor.backward(
            &mut self.c_actor,
            &self.d_head,
            Some(&mut self.g_actor),
            None,
        );
        self.actor_adam
            .step(self.actor.params_mut(), &self.g_actor, self.cfg.actor_lr);

        // Temperature: L = -mean(ln alpha (log pi + H_target)), d L / d ln alpha below.
        if self.cfg.autotune {
            let mean: f32 = self.logp[..b]
                .iter()
                .map(|&l| l + self.target_entropy)
                .sum::<f32>()
                * inv_b;
            let grad = [-mean];
            self.alpha_adam
                .step(&mut self.log_alpha, &grad, self.cfg.alpha_lr);
        }
        loss / b as f64
    }
}

impl OffPolicy for Sac {
    fn explore(&mut self, obs: &[f32], _first: &[bool], n: usize, out: &mut [f32]) {
        let head = self.actor.forward(obs, n, &mut self.c_explore);
        let w = 2 * ACTION_DIM;
        for r in 0..n {
            for e in self.eps_row.iter_mut() {
                *e = self.rng.sample(StandardNormal);
            }
            squashed_sample(
                &head[r * w..(r + 1) * w],
                &self.eps_row,
                &mut out[r * ACTION_DIM..(r + 1) * ACTION_DIM],
            );
        }
    }

    fn update(&mut self, replay: &Replay) -> UpdateStats {
        self.gradient_step(replay)
    }

    fn alpha(&self) -> f64 {
        f64::from(Sac::alpha(self))
    }

    fn reseed(&mut self, seed: u64) {
        self.rng = Pcg64::seed_from_u64(seed ^ 0x5AC0_5AC0);
    }

    fn learnt(&self) -> Learnt {
        let mut l = Learnt::default();
        for net in [
            &self.actor,
            &self.q[0],
            &self.q[1],
            &self.q_target[0],
            &self.q_target[1],
        ] {
            l.push_net(net);
        }
        for adam in [
            &self.actor_adam,
            &self.q_adam[0],
            &self.q_adam[1],
            &self.alpha_adam,
        ] {
            l.push_adam(adam);
        }
        l.arrays.push(self.log_alpha.to_vec());
        l.counters.push(self.grad_steps);
        l
    }

    fn restore(&mut self, l: &Learnt) -> Result<(), BaselineError> {
        let mut r = l.reader();
        r.net(&mut self.actor)?;
        let [q0, q1] = &mut self.q;
        let [t0, t1] = &mut self.q_target;
        for net in [q0, q1, t0, t1] {
            r.net(net)?;
        }
        let [a0, a1] = &mut self.q_adam;
        for adam in [&mut self.actor_adam, a0, a1, &mut self.alpha_adam] {
            r.adam(adam)?;
        }
        r.floats(&mut self.log_alpha)?;
        self.grad_steps = r.counter()?;
        r.done()
    }
}

/// A finished SAC run.
#[derive(Debug, Clone)]
pub struct SacRun {
    /// The trained policy (deterministic: `tanh(mean)`).
    pub actor: TrainedActor,
    /// One row per logged interval.
    pub rows: Vec<MetricsRow>,
}

/// Trains SAC for `cfg.total_steps` agent steps on `cfg.stages`.
///
/// # Errors
///
/// If the configuration is unusable, a stage is unknown or its map does not load.
pub fn run(cfg: &SacConfig) -> Result<SacRun, BaselineError> {
    run_with(cfg, &mut |_| {})
}

/// [`run`], calling `on_row` with every metrics row as it is logged (progress).
///
/// # Errors
///
/// As [`run`].
pub fn run_with(
    cfg: &SacConfig,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<SacRun, BaselineError> {
    let run = run_resumable(cfg, &Resume::default(), on_row)?;
    Ok(SacRun {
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
    cfg: &SacConfig,
    ck: &Resume,
    on_row: &mut dyn FnMut(&MetricsRow),
) -> Result<super::runner::Sitting, BaselineError> {
    let mut sac = Sac::new(cfg)?;
    let config = serde_json::to_value(cfg).map_err(|e| BaselineError::Config(e.to_string()))?;
    let t = super::train(cfg.settings(), &config, &mut sac, 0x3A3A_0001, ck, on_row)?;
    Ok(super::runner::Sitting {
        actor: sac.trained_actor(),
        rows: t.rows,
        finished: t.finished,
    })
}
