//! The training run: shared recurrent PPO over the curriculum. One iteration reads
//! top-down: anneal lr -> collect a rollout from every USV of every world with the one
//! shared network -> GAE -> epochs x minibatches of whole sequences -> log -> curriculum
//! -> checkpoint.
//!
//! Every rollout starts from freshly seeded worlds (the seed derives from the run seed
//! and the update index), and every random draw of an update derives from the same
//! pair: a run killed after checkpoint `k` and resumed computes exactly what the
//! uninterrupted run computes after update `k`.

use crate::adam::{Adam, AdamConfig, AdamState};
use crate::checkpoint::{self, Checkpoint, RunState};
use crate::config::TrainConfig;
use crate::curriculum::Scheduler;
use crate::eval::SALT_TRAIN;
use crate::net::{InitConfig, ParamArena, StepWorkspace, TensorId, gaussian, reset_state};
use crate::ppo::{LossConfig, Rollout, Updater, compute_gae};
use anyhow::{Context, Result};
use portpilot_protocol::policy::{Policy, Provenance};
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM, ObservationLayout, TICK_PERIOD_NS};
use portpilot_sim::batch::{Batch, episode_seed};
use portpilot_sim::map::Map;
use portpilot_sim::world::WorldConfig;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Where the time of a run went, s.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct TimeSplit {
    /// Stepping the simulator (dynamics, traffic, sensing, reward).
    pub simulation_s: f64,
    /// Rollout inference (LSTM steps, sampling) and observation building.
    pub inference_s: f64,
    /// PPO updates (forward, backward, Adam).
    pub update_s: f64,
    /// Everything else (checkpoints, logging).
    pub other_s: f64,
}

/// The JSON summary of a finished run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// Command line.
    pub command: String,
    /// Seed.
    pub seed: u64,
    /// Agent steps trained.
    pub steps: u64,
    /// Updates run.
    pub updates: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Wall-clock seconds over all sittings.
    pub wall_s: f64,
    /// Agent steps per second of wall clock.
    pub steps_per_sec: f64,
    /// Time split of this sitting.
    pub time: TimeSplit,
    /// Stage at the end.
    pub final_stage: String,
    /// Windowed success rate at the end (current stage).
    pub final_success_rate: f64,
    /// Windowed collision rate at the end (current stage).
    pub final_collision_rate: f64,
    /// Stage transitions: (update, steps, stage entered, reason).
    pub transitions: Vec<(u64, u64, String, String)>,
    /// Policy file written.
    pub policy: String,
}

/// Options of a run beyond its configuration.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory (policy, metrics, summary, checkpoints).
    pub out: PathBuf,
    /// Continue from the newest valid checkpoint in `out/checkpoints`.
    pub resume: bool,
    /// The command line, for provenance.
    pub command: String,
    /// Stop after this many updates in this sitting (for tests of resumption).
    pub max_updates_this_sitting: Option<u64>,
    /// Print progress.
    pub verbose: bool,
}

/// The source revision the binary was built from, if known at build time.
pub fn git_rev() -> String {
    option_env!("PORTPILOT_GIT_REV")
        .unwrap_or("unknown")
        .to_string()
}

fn log_line(verbose: bool, s: &str) {
    if verbose {
        eprintln!("{s}");
    }
}

/// A training run, resumable.
pub struct Run {
    cfg: TrainConfig,
    opts: RunOptions,
    params: ParamArena,
    adam: Adam,
    state: RunState,
    maps: HashMap<String, Arc<Map>>,
    world: WorldConfig,
    spec: ActionSpec,
    time: TimeSplit,
}

impl Run {
    /// A new run, or the resumed one when `opts.resume` finds a checkpoint.
    pub fn new(cfg: TrainConfig, opts: RunOptions) -> Result<Self> {
        cfg.validate()?;
        let arch = cfg.architecture();
        let init = InitConfig {
            log_std: cfg.init_log_std,
            ..InitConfig::default()
        };
        let mut params = ParamArena::init_with(&arch, &init, cfg.seed);
        let mut adam = Adam::new(params.as_slice().len(), AdamConfig::default());
        let mut state = RunState {
            config: cfg.clone(),
            updates: 0,
            steps: 0,
            episodes: 0,
            adam_step: 0,
            scheduler: Scheduler::new(&cfg),
            transitions: Vec::new(),
            elapsed_s: 0.0,
        };
        let ck_dir = opts.out.join("checkpoints");
        if opts.resume {
            let loaded = checkpoint::load_latest(&ck_dir, |p, e| {
                eprintln!("skipping checkpoint {}: {e}", p.display());
            });
            match loaded {
                Some((p, ck)) => {
                    if ck.state.config != cfg {
                        anyhow::bail!(
                            "checkpoint {} was written with another configuration; resume with the same --config/--seed/--total-steps",
                            p.display()
                        );
                    }
                    if ck.params.len() != params.as_slice().len() {
                        anyhow::bail!("checkpoint {} holds another network size", p.display());
                    }
                    params.as_mut_slice().copy_from_slice(&ck.params);
                    adam = Adam::from_state(
                        AdamConfig::default(),
                        AdamState {
                            m: ck.adam_m,
                            v: ck.adam_v,
                            step: ck.state.adam_step,
                        },
                    );
                    log_line(
                        opts.verbose,
                        &format!(
                            "resuming from {} at update {}, {} steps",
                            p.display(),
                            ck.state.updates,
                            ck.state.steps
                        ),
                    );
                    state = ck.state;
                }
                None => log_line(
                    opts.verbose,
                    "no checkpoint to resume from: starting afresh",
                ),
            }
        }
        let world = WorldConfig {
            reward: cfg.reward,
            ..WorldConfig::default()
        };
        Ok(Self {
            cfg,
            opts,
            params,
            adam,
            state,
            maps: HashMap::new(),
            world,
            spec: ActionSpec::default(),
            time: TimeSplit::default(),
        })
    }

    fn map(&mut self, name: &str) -> Result<Arc<Map>> {
        if let Some(m) = self.maps.get(name) {
            return Ok(Arc::clone(m));
        }
        let m = Arc::new(portpilot_sim::map::builtin(name)?);
        self.maps.insert(name.to_string(), Arc::clone(&m));
        Ok(m)
    }

    /// The worlds of a stage; in the curriculum's last stage a `rehearsal` share of them
    /// runs the earlier stages' hardest sub-stages.
    fn batch_for(&mut self, st: &'static portpilot_sim::stage::Stage) -> Result<Batch> {
        let n_rehearse = if self.cfg.curriculum == crate::config::Curriculum::Staged
            && self.state.scheduler.is_last()
        {
            (self.cfg.rehearsal * self.cfg.n_envs as f64).round() as usize
        } else {
            0
        };
        let earlier: Vec<&'static portpilot_sim::stage::Stage> = REHEARSED
            .iter()
            .filter_map(|n| portpilot_sim::stage::by_name(n))
            .collect();
        let mut plan = Vec::with_capacity(self.cfg.n_envs);
        for e in 0..self.cfg.n_envs {
            let s = if e < n_rehearse {
                earlier.get(e % earlier.len().max(1)).copied().unwrap_or(st)
            } else {
                st
            };
            plan.push((s, self.map(&s.map)?));
        }
        let usvs = plan.iter().map(|(s, _)| s.usvs).max().unwrap_or(st.usvs);
        let world = self.world.clone();
        Ok(Batch::with_worlds(
            usvs,
            self.spec,
            self.cfg.n_envs,
            self.cfg.threads,
            0,
            |e, seed| {
                let (s, m) = &plan[e];
                portpilot_sim::world::World::new(s, Arc::clone(m), world.clone(), seed)
            },
        ))
    }

    /// The current policy as a policy file.
    pub fn policy(&self) -> Policy {
        self.params.to_policy(
            TICK_PERIOD_NS,
            ObservationLayout::CURRENT,
            self.spec,
            Provenance {
                command: self.opts.command.clone(),
                seed: self.cfg.seed,
                steps: self.state.steps,
                git_rev: git_rev(),
            },
        )
    }

    fn checkpoint(&self) -> Result<()> {
        let st = self.adam.state.clone();
        let mut state = self.state.clone();
        state.adam_step = st.step;
        let ck = Checkpoint {
            state,
            params: self.params.as_slice().to_vec(),
            adam_m: st.m,
            adam_v: st.v,
        };
        checkpoint::save(&self.opts.out.join("checkpoints"), &ck).context("writing checkpoint")?;
        Ok(())
    }

    /// Trains to `total_steps` (or the sitting's update limit); writes the outputs.
    pub fn run(&mut self) -> Result<RunSummary> {
        std::fs::create_dir_all(&self.opts.out)
            .with_context(|| format!("creating {}", self.opts.out.display()))?;
        let metrics_path = self.opts.out.join("metrics.csv");
        // A resumed run drops the rows logged after its checkpoint: they are redone.
        if let Ok(old) = std::fs::read_to_string(&metrics_path) {
            let done = self.state.updates;
            let kept: String = old
                .lines()
                .enumerate()
                .filter(|(i, l)| {
                    *i == 0
                        || l.split(',')
                            .next()
                            .and_then(|u| u.parse::<u64>().ok())
                            .is_some_and(|u| u <= done)
                })
                .map(|(_, l)| format!("{l}\n"))
                .collect();
            checkpoint::write_atomic(&metrics_path, kept.as_bytes())?;
        }
        let mut metrics = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&metrics_path)?;
        if metrics.metadata()?.len() == 0 {
            writeln!(
                metrics,
                "update,steps,stage,episodes,success_rate,collision_rate,mean_reward,pg_loss,v_loss,entropy,approx_kl,clipfrac,grad_norm,lr,steps_per_sec,sim_s,infer_s,update_s"
            )?;
        }
        let sitting = Instant::now();
        let elapsed0 = self.state.elapsed_s;
        let tty = std::io::stderr().is_terminal();
        let l = self.cfg.seq_len;
        let d = self.params.dims();
        let mut current: Option<(String, Batch, Rollout, Updater, StepWorkspace)> = None;
        let mut finished = Vec::new();
        let mut sitting_updates = 0u64;
        let loss_cfg = LossConfig {
            clip: self.cfg.clip,
            clip_value_loss: self.cfg.clip_value_loss,
            vf_coef: self.cfg.vf_coef,
            ent_coef: self.cfg.ent_coef,
            norm_adv: self.cfg.norm_adv,
        };
        while self.state.steps < self.cfg.total_steps {
            if self
                .opts
                .max_updates_this_sitting
                .is_some_and(|m| sitting_updates >= m)
            {
                break;
            }
            let t_iter = Instant::now();
            let u = self.state.updates;
            // 1. Anneal the learning rate.
            let frac = 1.0 - self.state.steps as f32 / self.cfg.total_steps as f32;
            let lr = if self.cfg.anneal_lr {
                self.cfg.learning_rate * frac.max(0.0)
            } else {
                self.cfg.learning_rate
            };
            // 2. The stage's worlds (rebuilt on a stage change) on this update's seed.
            let stage_name = self.state.scheduler.stage().to_string();
            if current.as_ref().is_none_or(|c| c.0 != stage_name) {
                let st = portpilot_sim::stage::by_name(&stage_name)
                    .with_context(|| format!("unknown stage {stage_name}"))?;
                let batch = self.batch_for(st)?;
                let n = batch.n_agents();
                let t = (self.cfg.buffer_size.div_ceil(n)).div_ceil(l) * l;
                let rollout = Rollout::new(t, n, l, d.h);
                let mb_seqs = (self.cfg.batch_size / l).max(1);
                let updater = Updater::new(&self.params, self.cfg.threads, mb_seqs, l);
                let ws = StepWorkspace::new(d, n);
                current = Some((stage_name.clone(), batch, rollout, updater, ws));
            }
            let Some((_, batch, r, updater, ws)) = current.as_mut() else {
                continue;
            };
            let seed_u = episode_seed(self.cfg.seed ^ SALT_TRAIN, 0, u);
            let t0 = Instant::now();
            batch.reseed(seed_u);
            self.time.simulation_s += t0.elapsed().as_secs_f64();
            let mut rng = Pcg64::seed_from_u64(seed_u ^ 0xA5A5);
            let n = r.n;
            let (mut h, mut c) = (vec![0.0f32; n * d.h], vec![0.0f32; n * d.h]);
            let mut actions = vec![0.0f32; n * ACTION_DIM];
            let log_std = self.params.tensor(TensorId::ActorLogStd).to_vec();
            let (mut sim_s, mut inf_s) = (0.0f64, 0.0f64);
            let mut reward_sum = 0.0f64;
            for t in 0..r.t {
                let ti = Instant::now();
                if t % l == 0 {
                    let k = (t / l) * n * d.h;
                    r.h0[k..k + n * d.h].copy_from_slice(&h);
                    r.c0[k..k + n * d.h].copy_from_slice(&c);
                }
                reset_state(&batch.first, &mut h, &mut c);
                let row = t * n;
                r.obs[row * OBS_DIM..(row + n) * OBS_DIM].copy_from_slice(&batch.obs);
                r.first[row..row + n].copy_from_slice(&batch.first);
                let (mean, value) = ws.step(&self.params, &batch.obs, &mut h, &mut c);
                for a in 0..n {
                    let m = &mean[a * ACTION_DIM..(a + 1) * ACTION_DIM];
                    let act = &mut actions[a * ACTION_DIM..(a + 1) * ACTION_DIM];
                    gaussian::sample(m, &log_std, &mut rng, act);
                    r.logp[row + a] = gaussian::log_prob(act, m, &log_std);
                    r.values[row + a] = value[a];
                }
                r.actions[row * ACTION_DIM..(row + n) * ACTION_DIM].copy_from_slice(&actions);
                let ts = Instant::now();
                inf_s += (ts - ti).as_secs_f64();
                batch.step(&actions);
                sim_s += ts.elapsed().as_secs_f64();
                r.rewards[row..row + n].copy_from_slice(&batch.rewards);
                r.dones[row..row + n].copy_from_slice(&batch.done);
                r.valid[row..row + n].copy_from_slice(&batch.valid);
                reward_sum += batch
                    .rewards
                    .iter()
                    .zip(&batch.valid)
                    .filter(|(_, v)| **v)
                    .map(|(x, _)| f64::from(*x))
                    .sum::<f64>();
            }
            // Bootstrap values of the observation after the last step.
            let ti = Instant::now();
            reset_state(&batch.first, &mut h, &mut c);
            let (_, value) = ws.step(&self.params, &batch.obs, &mut h, &mut c);
            r.last_value.copy_from_slice(value);
            compute_gae(r, self.cfg.gamma, self.cfg.gae_lambda);
            inf_s += ti.elapsed().as_secs_f64();
            let valid_steps = r.valid_steps() as u64;
            // Curriculum bookkeeping from the episodes this rollout finished.
            batch.drain_finished(&mut finished);
            for e in finished.drain(..) {
                self.state.episodes += 1;
                self.state.scheduler.record(
                    e.outcome == portpilot_sim::world::Outcome::Success,
                    e.outcome.is_collision(),
                );
            }
            // 3. The update.
            let tu = Instant::now();
            let mut shuffle_rng = Pcg64::seed_from_u64(seed_u ^ 0x5A5A);
            let stats = updater.update(
                &mut self.params,
                &mut self.adam,
                r,
                &loss_cfg,
                self.cfg.epochs,
                lr,
                self.cfg.max_grad_norm,
                |o| o.shuffle(&mut shuffle_rng),
            );
            let upd_s = tu.elapsed().as_secs_f64();
            self.time.simulation_s += sim_s;
            self.time.inference_s += inf_s;
            self.time.update_s += upd_s;
            self.state.steps += valid_steps;
            self.state.updates += 1;
            sitting_updates += 1;
            let iter_s = t_iter.elapsed().as_secs_f64();
            let sps = valid_steps as f64 / iter_s.max(1e-9);
            // 4. Log.
            let sch = &self.state.scheduler;
            writeln!(
                metrics,
                "{},{},{},{},{:.4},{:.4},{:.5},{:.5},{:.5},{:.4},{:.5},{:.4},{:.4},{:.3e},{:.0},{:.3},{:.3},{:.3}",
                self.state.updates,
                self.state.steps,
                stage_name,
                self.state.episodes,
                sch.success_rate(),
                sch.collision_rate(),
                reward_sum / valid_steps.max(1) as f64,
                stats.loss.pg_loss,
                stats.loss.v_loss,
                stats.loss.entropy,
                stats.loss.approx_kl,
                stats.loss.clipfrac,
                stats.grad_norm,
                lr,
                sps,
                sim_s,
                inf_s,
                upd_s
            )?;
            let pct = 100.0 * self.state.steps as f64 / self.cfg.total_steps as f64;
            let line = format!(
                "update {:4} | {:>9} steps ({pct:5.1} %) | stage {:>3} | success {:5.1} % collision {:5.1} % | reward/step {:+.4} | kl {:.4} | {:.0} steps/s",
                self.state.updates,
                self.state.steps,
                stage_name,
                100.0 * sch.success_rate(),
                100.0 * sch.collision_rate(),
                reward_sum / valid_steps.max(1) as f64,
                stats.loss.approx_kl,
                sps
            );
            if self.opts.verbose {
                if tty {
                    let bar = (pct / 5.0) as usize;
                    eprint!(
                        "\r[{}{}] {line}",
                        "#".repeat(bar.min(20)),
                        ".".repeat(20 - bar.min(20))
                    );
                } else {
                    eprintln!("{line}");
                }
            }
            // 5. Curriculum.
            if let Some(reason) = self.state.scheduler.maybe_advance() {
                let entered = self.state.scheduler.stage().to_string();
                let why = match reason {
                    crate::curriculum::AdvanceReason::Proficient => "proficient",
                    crate::curriculum::AdvanceReason::Budget => "budget",
                };
                if self.opts.verbose {
                    if tty {
                        eprintln!();
                    }
                    eprintln!(
                        "stage {stage_name} -> {entered} at update {} ({} steps): {why}",
                        self.state.updates, self.state.steps
                    );
                }
                self.state.transitions.push((
                    self.state.updates,
                    self.state.steps,
                    entered,
                    why.to_string(),
                ));
            }
            // 6. Checkpoint.
            self.state.elapsed_s = elapsed0 + sitting.elapsed().as_secs_f64();
            if self
                .state
                .updates
                .is_multiple_of(self.cfg.checkpoint_every.max(1))
            {
                let tc = Instant::now();
                self.checkpoint()?;
                self.time.other_s += tc.elapsed().as_secs_f64();
            }
        }
        if self.opts.verbose && tty {
            eprintln!();
        }
        self.state.elapsed_s = elapsed0 + sitting.elapsed().as_secs_f64();
        self.checkpoint()?;
        let policy_path = self.opts.out.join("policy.safetensors");
        let bytes = self.policy().to_bytes()?;
        checkpoint::write_atomic(&policy_path, &bytes)?;
        let sch = &self.state.scheduler;
        let summary = RunSummary {
            command: self.opts.command.clone(),
            seed: self.cfg.seed,
            steps: self.state.steps,
            updates: self.state.updates,
            episodes: self.state.episodes,
            wall_s: self.state.elapsed_s,
            steps_per_sec: self.state.steps as f64 / self.state.elapsed_s.max(1e-9),
            time: self.time,
            final_stage: sch.stage().to_string(),
            final_success_rate: sch.success_rate(),
            final_collision_rate: sch.collision_rate(),
            transitions: self.state.transitions.clone(),
            policy: policy_path.display().to_string(),
        };
        checkpoint::write_atomic(
            &self.opts.out.join("summary.json"),
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )?;
        Ok(summary)
    }

    /// Counters of the run so far.
    pub fn state(&self) -> &RunState {
        &self.state
    }

    /// The parameters.
    pub fn params(&self) -> &ParamArena {
        &self.params
    }
}

/// Stages the last curriculum stage rehearses, in turn.
const REHEARSED: [&str; 2] = ["2b", "1b"];

/// The output directory's policy path.
pub fn policy_path(out: &Path) -> PathBuf {
    out.join("policy.safetensors")
}
