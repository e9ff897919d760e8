//! The one training configuration: every hyperparameter with a doc line, defaults = the
//! paper's table (batch 2048, buffer 40960, lr 3e-4, gamma 0.99, GAE lambda 0.95,
//! clip 0.2, LSTM hidden 128, 8 parallel environments, 5 M steps), loadable from TOML.

use portpilot_sim::reward::RewardConfig;
use portpilot_sim::validate::{Interval, InvalidSetting, int, not_one_of, real};
use serde::{Deserialize, Serialize};

/// Most agent steps a run may ask for (10^12: 200 000 times the paper's budget).
pub const MAX_TOTAL_STEPS: u64 = 1_000_000_000_000;

/// Most agent steps one rollout may hold (its buffers take about 0.5 KB per step).
pub const MAX_BUFFER_STEPS: u64 = 1 << 24;

/// Which algorithm a run trains (the proposed method and the comparison variants).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Curriculum {
    /// The paper's staged curriculum with success-gated advancement.
    #[default]
    Staged,
    /// No curriculum: train on the final stage from the start.
    None,
    /// Train on one stage only (stage-isolated ablation): `fixed_stage`.
    Fixed,
}

/// Whether the USVs share one network (the proposed method) or each slot has its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PolicySharing {
    /// One network drives every USV of every world and learns from all of them.
    #[default]
    Shared,
    /// Individual-policy ablation: one network per USV slot; slot `i` of every world is
    /// driven by network `i` and only its experience updates that network (with its own
    /// Adam state). There are as many networks as the most USVs of any stage the run
    /// trains on ([`TrainConfig::networks`]); in a stage with fewer USVs the networks of
    /// the absent slots wait (stages 1a, 1b train network 0 only).
    Individual,
}

/// Hyperparameters of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of everything random in the run.
    pub seed: u64,
    /// Agent (USV decision) steps to train for. Paper: 5 M.
    pub total_steps: u64,
    /// Parallel environments (worlds). Paper: 8.
    pub n_envs: usize,
    /// Agent steps per rollout (PPO buffer). Paper: 40960.
    pub buffer_size: usize,
    /// Agent steps per minibatch. Paper: 2048.
    pub batch_size: usize,
    /// Passes over each rollout. ML-Agents' default: 3.
    pub epochs: usize,
    /// Truncated-BPTT sequence length, steps; minibatches hold whole sequences.
    pub seq_len: usize,
    /// Adam learning rate at the start (annealed linearly to 0). Paper: 3e-4.
    pub learning_rate: f32,
    /// Anneal the learning rate linearly to zero over the run.
    pub anneal_lr: bool,
    /// Discount. Paper: 0.99.
    pub gamma: f32,
    /// GAE lambda. Paper: 0.95.
    pub gae_lambda: f32,
    /// PPO clip range epsilon (policy and value). Paper: 0.2.
    pub clip: f32,
    /// Clip the value loss (CleanRL's `clip_vloss`).
    pub clip_value_loss: bool,
    /// Value-loss coefficient.
    pub vf_coef: f32,
    /// Entropy-bonus coefficient (ML-Agents' beta default 5e-3).
    pub ent_coef: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// LSTM hidden size. Paper: 128.
    pub hidden: u32,
    /// The LSTM carries its state from step to step. `false` is the memoryless ablation:
    /// the state is reset before every step, in training and in every evaluation, so the
    /// same layers form a feed-forward network. Default `true`.
    pub memory: bool,
    /// MLP encoder width before the LSTM (0: none). The paper's encoder: 128.
    pub encoder: u32,
    /// Widths of the two fully connected layers after the LSTM.
    pub fc: [u32; 2],
    /// Initial log standard deviation of the Gaussian policy.
    pub init_log_std: f32,
    /// Threads: the simulator steps and the update's shards run on this many.
    pub threads: usize,
    /// Curriculum mode.
    pub curriculum: Curriculum,
    /// One shared network (the proposed method) or one network per USV slot.
    pub policy_sharing: PolicySharing,
    /// The stage of `Curriculum::None` / `Curriculum::Fixed` (name, e.g. `"3"`).
    pub fixed_stage: String,
    /// Success rate over the last `advance_window` episodes that advances a stage. Paper: 0.8.
    pub advance_success: f64,
    /// Episodes of the moving window that gates advancement. Paper: 100.
    pub advance_window: usize,
    /// Episode budget per curriculum stage (1a, 1b, 1c, 2a, 2b; the last stage runs to the end).
    pub stage_episode_budget: [u64; 5],
    /// Fraction of the worlds that, once the curriculum reaches its last stage, keep
    /// running earlier stages (`rehearse`, in turn), so the shared policy does not
    /// forget them (rehearsal). 0 disables. Default 0.5 (`docs/stage2.md`: it takes
    /// stage 2's collisions from 7.2-8.4 % to 4.5-5.3 % over two seeds).
    pub rehearsal: f64,
    /// The curriculum stages rehearsed, in turn over the rehearsing worlds. Default
    /// `["2b"]`, the dense-traffic stage: stage 1 needs no rehearsal (99 % and more
    /// without it), and a rehearsed 1b world holds one learning USV where 2b holds two.
    pub rehearse: Vec<String>,
    /// Updates between checkpoints.
    pub checkpoint_every: u64,
    /// Weight of the imitation term `teacher_coef * 0.5 * |mean - a_teacher|^2` (mean over
    /// the steps the teacher labelled) added to the PPO loss at the start of the run: the
    /// velocity-obstacle controller (`classical::VoPilot`), run on the same sensor frames
    /// and tracks as the learner, labels every step with the action it would take, and
    /// the actor's mean is drawn towards it (a DAgger-style teacher: the labels are on the
    /// learner's own states). It carries the COLREG manoeuvres (starboard alteration in
    /// head-on, passing astern in a give-way crossing, standing on) that the sparse
    /// outcome of a 600-tick episode cannot single out. 0 turns the teacher off (and its
    /// labelling cost with it). Default 1 (`docs/colreg.md`: the paper's reward alone,
    /// or with the early regulation terms, leaves give-way crossings at 10-20 % Rule 15).
    pub teacher_coef: f32,
    /// The imitation weight at the end of the run; the weight moves linearly with the
    /// steps from `teacher_coef` to this. Default 1 (constant).
    pub teacher_final: f32,
    /// Whether the teacher also labels the steps in which land, the map edge or an
    /// obstacle lies in the corridor of the goal bearing (`classical::Decision::
    /// goal_ground_cost` > 0). With `false` those steps carry no label and the way round
    /// land and buoys is left to the reward. Default true: without those labels the
    /// groundings of stages 2 and 3 doubled (`docs/colreg.md`).
    pub teacher_near_land: bool,
    /// Reward weights and variant.
    pub reward: RewardConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            total_steps: 5_000_000,
            n_envs: 8,
            buffer_size: 40_960,
            batch_size: 2048,
            epochs: 3,
            seq_len: 16,
            learning_rate: 3e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            clip_value_loss: true,
            vf_coef: 0.5,
            ent_coef: 0.005,
            max_grad_norm: 0.5,
            norm_adv: true,
            hidden: 128,
            memory: true,
            encoder: 128,
            fc: [128, 128],
            init_log_std: -0.5,
            threads: 2,
            curriculum: Curriculum::Staged,
            policy_sharing: PolicySharing::Shared,
            fixed_stage: "3".to_string(),
            advance_success: 0.8,
            advance_window: 100,
            stage_episode_budget: [2000, 2000, 2000, 3000, 3000],
            rehearsal: 0.5,
            rehearse: vec!["2b".to_string(), "1c".to_string()],
            checkpoint_every: 10,
            teacher_coef: 1.0,
            teacher_final: 1.0,
            teacher_near_land: true,
            reward: RewardConfig::default(),
        }
    }
}

/// Why a configuration was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError(pub String);

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

impl TrainConfig {
    /// Parses a TOML file's text; unknown keys are refused with their line.
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(s).map_err(|e| ConfigError(format!("config: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Whether the run trains with the imitation teacher.
    pub fn has_teacher(&self) -> bool {
        self.teacher_coef > 0.0 || self.teacher_final > 0.0
    }

    /// The imitation weight after `steps` agent steps: linear from `teacher_coef` to
    /// `teacher_final` over `total_steps`.
    pub fn teacher_weight(&self, steps: u64) -> f32 {
        let f = (steps as f64 / self.total_steps.max(1) as f64).clamp(0.0, 1.0) as f32;
        self.teacher_coef + (self.teacher_final - self.teacher_coef) * f
    }

    /// Checks every field against its accepted range (the message names the field, its
    /// value and the range), the consistency of the sizes, and every stage the run will
    /// train on (its sensor model included).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check()
            .map_err(|e| ConfigError(format!("config: {e}")))
    }

    fn check(&self) -> Result<(), InvalidSetting> {
        use portpilot_protocol::policy::MAX_WIDTH;
        let w = u64::from(MAX_WIDTH);
        int("total_steps", self.total_steps, 0, MAX_TOTAL_STEPS)?;
        int("n_envs", self.n_envs, 1, 1024)?;
        int("threads", self.threads, 1, 256)?;
        int("epochs", self.epochs, 1, 1000)?;
        int("seq_len", self.seq_len, 1, 4096)?;
        int("batch_size", self.batch_size, self.seq_len as u64, 1 << 24)?;
        int(
            "buffer_size",
            self.buffer_size,
            self.batch_size as u64,
            MAX_BUFFER_STEPS,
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
            "teacher_coef",
            self.teacher_coef,
            Interval::closed(0.0, 100.0),
        )?;
        real(
            "teacher_final",
            self.teacher_final,
            Interval::closed(0.0, 100.0),
        )?;
        real(
            "max_grad_norm",
            self.max_grad_norm,
            Interval::above(0.0, 1e6),
        )?;
        int("hidden", self.hidden, 1, w)?;
        int("encoder", self.encoder, 0, w)?;
        int("fc[0]", self.fc[0], 1, w)?;
        int("fc[1]", self.fc[1], 1, w)?;
        real(
            "init_log_std",
            self.init_log_std,
            Interval::closed(-10.0, 2.0),
        )?;
        real(
            "advance_success",
            self.advance_success,
            Interval::closed(0.0, 1.0),
        )?;
        int("advance_window", self.advance_window, 1, 1_000_000)?;
        for (k, &b) in self.stage_episode_budget.iter().enumerate() {
            int(&format!("stage_episode_budget[{k}]"), b, 1, 1 << 40)?;
        }
        real("rehearsal", self.rehearsal, Interval::below(0.0, 1.0))?;
        if self.rehearsal > 0.0 && self.rehearse.is_empty() {
            return Err(not_one_of(
                "rehearse",
                "[]",
                "at least one curriculum stage when rehearsal > 0",
            ));
        }
        for (k, n) in self.rehearse.iter().enumerate() {
            if !portpilot_sim::stage::CURRICULUM.contains(&n.as_str()) {
                return Err(not_one_of(
                    &format!("rehearse[{k}]"),
                    format!("`{n}`"),
                    format!(
                        "a curriculum stage ({})",
                        portpilot_sim::stage::CURRICULUM.join(", ")
                    ),
                ));
            }
        }
        if self.curriculum != Curriculum::Staged
            && portpilot_sim::stage::by_name(&self.fixed_stage).is_none()
        {
            return Err(not_one_of(
                "fixed_stage",
                format!("`{}`", self.fixed_stage),
                format!("a stage ({})", portpilot_sim::stage::names().join(", ")),
            ));
        }
        int("checkpoint_every", self.checkpoint_every, 1, 1 << 40)?;
        self.reward.validate().map_err(|e| e.within("reward"))?;
        for name in self.stages().iter().chain(&self.rehearse) {
            if let Some(st) = portpilot_sim::stage::by_name(name) {
                st.validate()?;
            }
        }
        Ok(())
    }

    /// The stages the run trains on, in order (the curriculum's, or the one fixed stage).
    pub fn stages(&self) -> Vec<String> {
        match self.curriculum {
            Curriculum::Staged => portpilot_sim::stage::CURRICULUM
                .iter()
                .map(|s| s.to_string())
                .collect(),
            Curriculum::None | Curriculum::Fixed => vec![self.fixed_stage.clone()],
        }
    }

    /// Networks the run trains: 1 when shared; with individual policies, the most USVs
    /// of any stage it trains on (1a, 1b: 1; 2a, 2b: 2; 3: 4), rehearsed stages being
    /// curriculum stages too.
    pub fn networks(&self) -> usize {
        match self.policy_sharing {
            PolicySharing::Shared => 1,
            PolicySharing::Individual => self
                .stages()
                .iter()
                .filter_map(|n| portpilot_sim::stage::by_name(n))
                .map(|s| s.usvs)
                .max()
                .unwrap_or(1)
                .max(1),
        }
    }

    /// The network architecture of this configuration.
    pub fn architecture(&self) -> portpilot_protocol::policy::Architecture {
        let a = portpilot_protocol::policy::Architecture::new(
            portpilot_protocol::OBS_DIM as u32,
            self.encoder,
            self.hidden,
            self.fc,
            portpilot_protocol::ACTION_DIM as u32,
        );
        if self.memory { a } else { a.memoryless() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_toml_keeps_every_unnamed_default() {
        assert_eq!(TrainConfig::default().validate(), Ok(()));
        let cfg =
            TrainConfig::from_toml_str("rehearsal = 0.25\nrehearse = [\"2b\", \"1b\"]\n").unwrap();
        assert_eq!(cfg.rehearse, ["2b", "1b"]);
        assert_eq!(cfg.rehearsal, 0.25);
        assert_eq!(
            TrainConfig {
                rehearsal: 0.5,
                rehearse: TrainConfig::default().rehearse,
                ..cfg
            },
            TrainConfig::default()
        );
    }

    #[test]
    fn bad_settings_are_refused_with_what_is_wrong() {
        let err = |text: &str| TrainConfig::from_toml_str(text).unwrap_err().0;
        assert!(err("learning_rat = 1e-3\n").contains("learning_rat"));
        assert!(err("rehearse = [\"3-12v12\"]\n").contains("`3-12v12`"));
        assert!(err("rehearse = [\"3-12v12\"]\n").contains("a curriculum stage"));
        assert!(err("rehearse = [\"9z\"]\n").contains("`9z`"));
        assert!(err("rehearse = []\n").contains("rehearse"));
        assert!(
            err("rehearsal = 1.0\n")
                .contains("`rehearsal` = 1 is outside its accepted range [0, 1)")
        );
        // Without rehearsal the list is not needed.
        assert!(TrainConfig::from_toml_str("rehearsal = 0.0\nrehearse = []\n").is_ok());
    }

    /// Issue 19, item 3: settings that were accepted and wasted a run, or worse
    /// (`max_grad_norm = -0.5` flipped every gradient, `ent_coef = nan` trained NaN
    /// weights, `hidden = 5000` trained the whole run and failed at the final write), are
    /// refused before anything runs, with the field and its accepted range.
    #[test]
    fn settings_that_would_waste_a_run_are_refused_with_field_and_range() {
        let err = |text: &str| TrainConfig::from_toml_str(text).unwrap_err().0;
        let cases = [
            (
                "max_grad_norm = -0.5",
                "`max_grad_norm` = -0.5 is outside its accepted range (0, 1000000]",
            ),
            (
                "ent_coef = nan",
                "`ent_coef` = NaN is outside its accepted range [0, 1]",
            ),
            (
                "hidden = 5000",
                "`hidden` = 5000 is outside its accepted range [1, 4096]",
            ),
            (
                "learning_rate = inf",
                "`learning_rate` = inf is outside its accepted range (0, 1]",
            ),
            (
                "gamma = 1.5",
                "`gamma` = 1.5 is outside its accepted range [0, 1]",
            ),
            (
                "clip = 0.0",
                "`clip` = 0 is outside its accepted range (0, 1]",
            ),
            (
                "vf_coef = -1.0",
                "`vf_coef` = -1 is outside its accepted range [0, 1000]",
            ),
            ("init_log_std = nan", "`init_log_std` = NaN"),
            (
                "checkpoint_every = 0",
                "`checkpoint_every` = 0 is outside its accepted range [1,",
            ),
            (
                "batch_size = 8",
                "`batch_size` = 8 is outside its accepted range [16,",
            ),
            (
                "fc = [128, 0]",
                "`fc[1]` = 0 is outside its accepted range [1, 4096]",
            ),
            ("encoder = 9000", "`encoder` = 9000"),
            ("n_envs = 0", "`n_envs` = 0"),
            (
                "stage_episode_budget = [1, 0, 1, 1, 1]",
                "`stage_episode_budget[1]` = 0",
            ),
            ("[reward]\nlambda_prox = nan", "`reward.lambda_prox` = NaN"),
            (
                "[reward]\ncollision = 1.0",
                "`reward.collision` = 1 is outside its accepted range [-1000, 0]",
            ),
            ("[reward]\nd_min = -3.0", "`reward.d_min` = -3"),
        ];
        for (text, want) in cases {
            let e = err(text);
            assert!(e.contains(want), "{text:?}: {e}");
        }
        // Every refused value is named by the field that holds it.
        assert!(
            TrainConfig::from_toml_str("max_grad_norm = 0.5\nent_coef = 0.0\nhidden = 4096\n")
                .is_ok()
        );
    }
}
