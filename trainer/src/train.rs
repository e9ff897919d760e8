//! The training run: shared recurrent PPO over the curriculum. One iteration reads
//! top-down: anneal lr -> collect a rollout from every USV of every world with the one
//! shared network -> GAE -> epochs x minibatches of whole sequences -> log -> curriculum
//! -> checkpoint.
//!
//! The individual-policy ablation (`PolicySharing::Individual`) runs the same iteration
//! with one network per USV slot ([`crate::sharing`]): slot `i` of every world is driven
//! by network `i`, and each network is updated, with its own Adam state, on its slots'
//! sequences only. It writes one policy file per slot (`policy.slot<i>.safetensors`) and
//! a manifest listing them ([`SLOTS_MANIFEST`]) instead of `policy.safetensors`.
//!
//! Every rollout starts from freshly seeded worlds (the seed derives from the run seed
//! and the update index), and every random draw of an update derives from the same
//! pair: a run killed after checkpoint `k` and resumed computes exactly what the
//! uninterrupted run computes after update `k`.

use crate::adam::{Adam, AdamConfig, AdamState};
use crate::checkpoint::{self, Checkpoint, NetState, RunState};
use crate::classical::{VoParams, VoPilot};
use crate::config::{PolicySharing, TrainConfig};
use crate::curriculum::Scheduler;
use crate::eval::{PilotInput, SALT_TRAIN};
use crate::net::{InitConfig, ParamArena, TensorId, gaussian, reset_state};
use crate::ppo::{LossConfig, Rollout, UpdateStats, Updater, compute_gae};
use crate::sharing::{PartitionedStep, SlotPartition};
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
    /// The imitation teacher's labelling (`TrainConfig::teacher_coef`).
    pub teacher_s: f64,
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
    /// Policy file written (individual policies: the manifest of the slots' files).
    pub policy: String,
    /// Individual policies: the policy file of each slot's network, in slot order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub slot_policies: Vec<String>,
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
    /// The networks: one when shared, one per USV slot with individual policies.
    nets: Vec<ParamArena>,
    /// Each network's optimiser.
    adams: Vec<Adam>,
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
        let mut nets: Vec<ParamArena> = (0..cfg.networks())
            .map(|k| ParamArena::init_with(&arch, &init, net_seed(cfg.seed, k)))
            .collect();
        let mut adams: Vec<Adam> = nets
            .iter()
            .map(|p| Adam::new(p.as_slice().len(), AdamConfig::default()))
            .collect();
        let mut state = RunState {
            config: cfg.clone(),
            updates: 0,
            steps: 0,
            episodes: 0,
            adam_step: 0,
            scheduler: Scheduler::new(&cfg),
            transitions: Vec::new(),
            elapsed_s: 0.0,
            world_episodes: None,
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
                    if ck.nets.len() != nets.len() {
                        anyhow::bail!(
                            "checkpoint {} holds {} network(s), this run trains {}",
                            p.display(),
                            ck.nets.len(),
                            nets.len()
                        );
                    }
                    let n = nets[0].as_slice().len();
                    if ck
                        .nets
                        .iter()
                        .any(|k| k.params.len() != n || k.adam_m.len() != n || k.adam_v.len() != n)
                    {
                        anyhow::bail!("checkpoint {} holds another network size", p.display());
                    }
                    adams.clear();
                    for (params, k) in nets.iter_mut().zip(ck.nets) {
                        params.as_mut_slice().copy_from_slice(&k.params);
                        adams.push(Adam::from_state(
                            AdamConfig::default(),
                            AdamState {
                                m: k.adam_m,
                                v: k.adam_v,
                                step: k.adam_step,
                            },
                        ));
                    }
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
            nets,
            adams,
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
        let earlier: Vec<&'static portpilot_sim::stage::Stage> = self
            .cfg
            .rehearse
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

    /// The current policy as a policy file (individual policies: network 0's).
    pub fn policy(&self) -> Policy {
        self.policy_of(&self.nets[0])
    }

    /// Every network's current policy, in slot order (one when shared).
    pub fn policies(&self) -> Vec<Policy> {
        self.nets.iter().map(|p| self.policy_of(p)).collect()
    }

    fn policy_of(&self, params: &ParamArena) -> Policy {
        params.to_policy(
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

    fn checkpoint(&self, current: Option<&StageBuffers>) -> Result<()> {
        let mut state = self.state.clone();
        state.adam_step = self.adams[0].state.step;
        state.world_episodes = current.map(|c| (c.stage.clone(), c.batch.episode_indices()));
        let nets = self
            .nets
            .iter()
            .zip(&self.adams)
            .map(|(p, a)| NetState {
                params: p.as_slice().to_vec(),
                adam_m: a.state.m.clone(),
                adam_v: a.state.v.clone(),
                adam_step: a.state.step,
            })
            .collect();
        let ck = Checkpoint { state, nets };
        checkpoint::save(&self.opts.out.join("checkpoints"), &ck).context("writing checkpoint")?;
        Ok(())
    }

    /// Trains to `total_steps` (or the sitting's update limit); writes the outputs.
    pub fn run(&mut self) -> Result<RunSummary> {
        std::fs::create_dir_all(&self.opts.out)
            .with_context(|| format!("creating {}", self.opts.out.display()))?;
        let metrics_path = self.opts.out.join("metrics.csv");
        // A resumed run drops the rows logged after its checkpoint: they are redone. Only
        // whole rows are kept (a kill may have torn the last one anywhere, even inside its
        // update number), each update once, in order.
        if let Ok(old) = std::fs::read_to_string(&metrics_path) {
            let done = self.state.updates;
            let mut kept = String::new();
            let mut next = 1u64;
            for (i, l) in old.split_inclusive('\n').enumerate() {
                let Some(row) = l.strip_suffix('\n') else {
                    break;
                };
                if i == 0 {
                    kept.push_str(l);
                    continue;
                }
                let whole = row.split(',').count() == METRICS_COLUMNS;
                let update = row.split(',').next().and_then(|u| u.parse::<u64>().ok());
                if whole && update == Some(next) && next <= done {
                    kept.push_str(l);
                    next += 1;
                }
            }
            checkpoint::write_atomic(&metrics_path, kept.as_bytes())?;
        }
        let mut metrics = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&metrics_path)?;
        if metrics.metadata()?.len() == 0 {
            metrics.write_all(format!("{METRICS_HEADER}\n").as_bytes())?;
        }
        let sitting = Instant::now();
        let elapsed0 = self.state.elapsed_s;
        let tty = std::io::stderr().is_terminal();
        let l = self.cfg.seq_len;
        let d = self.nets[0].dims();
        let mut current: Option<StageBuffers> = None;
        let mut finished = Vec::new();
        let mut sitting_updates = 0u64;
        let loss_cfg = LossConfig {
            clip: self.cfg.clip,
            clip_value_loss: self.cfg.clip_value_loss,
            vf_coef: self.cfg.vf_coef,
            ent_coef: self.cfg.ent_coef,
            norm_adv: self.cfg.norm_adv,
            imitation_coef: 0.0,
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
            if current.as_ref().is_none_or(|c| c.stage != stage_name) {
                let st = portpilot_sim::stage::by_name(&stage_name)
                    .with_context(|| format!("unknown stage {stage_name}"))?;
                let mut batch = self.batch_for(st)?;
                // Resumed on the stage the checkpoint's worlds were running: carry on
                // their episode counts, as the uninterrupted run's worlds do.
                if let Some((s, counts)) = self.state.world_episodes.take()
                    && s == stage_name
                {
                    batch.set_episode_indices(&counts);
                }
                let n = batch.n_agents();
                let t = (self.cfg.buffer_size.div_ceil(n)).div_ceil(l) * l;
                let rollout = Rollout::new(t, n, l, d.h);
                let mb_seqs = (self.cfg.batch_size / l).max(1);
                let updater = Updater::new(&self.nets[0], self.cfg.threads, mb_seqs, l);
                let part = SlotPartition::new(
                    self.cfg.policy_sharing,
                    self.nets.len(),
                    batch.n_envs,
                    batch.usvs_per_env,
                );
                let sequences = (0..part.networks())
                    .map(|k| part.sequences(k, t / l))
                    .collect();
                let step = PartitionedStep::new(d, part);
                let teacher = self
                    .cfg
                    .has_teacher()
                    .then(|| VoPilot::new(VoParams::default(), self.spec, n));
                current = Some(StageBuffers {
                    stage: stage_name.clone(),
                    batch,
                    rollout,
                    updater,
                    step,
                    sequences,
                    teacher,
                });
            }
            let Some(StageBuffers {
                batch,
                rollout: r,
                updater,
                step: ws,
                sequences,
                teacher,
                ..
            }) = current.as_mut()
            else {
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
            let log_stds: Vec<Vec<f32>> = self
                .nets
                .iter()
                .map(|p| p.tensor(TensorId::ActorLogStd).to_vec())
                .collect();
            let (mut sim_s, mut inf_s, mut teach_s) = (0.0f64, 0.0f64, 0.0f64);
            let mut reward_sum = 0.0f64;
            let net_of: Vec<usize> = (0..n).map(|a| ws.partition().net_of(a)).collect();
            let memory = self.cfg.memory;
            for t in 0..r.t {
                if t % l == 0 {
                    let k = (t / l) * n * d.h;
                    r.h0[k..k + n * d.h].copy_from_slice(&h);
                    r.c0[k..k + n * d.h].copy_from_slice(&c);
                }
                let row = t * n;
                if memory {
                    reset_state(&batch.first, &mut h, &mut c);
                    r.first[row..row + n].copy_from_slice(&batch.first);
                } else {
                    // The memoryless ablation: every step starts from the zero state.
                    h.fill(0.0);
                    c.fill(0.0);
                    r.first[row..row + n].fill(true);
                }
                r.obs[row * OBS_DIM..(row + n) * OBS_DIM].copy_from_slice(&batch.obs);
                if let Some(vo) = teacher.as_mut() {
                    let tt = Instant::now();
                    // Labelled where the goal bearing is clear of land and obstacles,
                    // or everywhere with `teacher_near_land`.
                    let labelled = &mut r.teacher_valid[row..row + n];
                    vo.act_split(
                        &PilotInput {
                            obs: &batch.obs,
                            frames: &batch.frames,
                            tracks: &batch.tracks,
                            routes: &batch.routes,
                        },
                        &batch.first,
                        &mut r.teacher[row * ACTION_DIM..(row + n) * ACTION_DIM],
                        labelled,
                        self.cfg.threads,
                    );
                    if self.cfg.teacher_near_land {
                        labelled.fill(true);
                    }
                    teach_s += tt.elapsed().as_secs_f64();
                }
                let ti = Instant::now();
                let (mean, value) = ws.step(&self.nets, &batch.obs, &mut h, &mut c);
                for a in 0..n {
                    let log_std = &log_stds[net_of[a]];
                    let m = &mean[a * ACTION_DIM..(a + 1) * ACTION_DIM];
                    let act = &mut actions[a * ACTION_DIM..(a + 1) * ACTION_DIM];
                    gaussian::sample(m, log_std, &mut rng, act);
                    r.logp[row + a] = gaussian::log_prob(act, m, log_std);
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
            if memory {
                reset_state(&batch.first, &mut h, &mut c);
            } else {
                h.fill(0.0);
                c.fill(0.0);
            }
            let (_, value) = ws.step(&self.nets, &batch.obs, &mut h, &mut c);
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
            let mut per_net = Vec::with_capacity(self.nets.len());
            for ((params, adam), ids) in self.nets.iter_mut().zip(&mut self.adams).zip(&*sequences)
            {
                if ids.is_empty() {
                    continue;
                }
                per_net.push(updater.update_sequences(
                    params,
                    adam,
                    r,
                    ids,
                    &LossConfig {
                        imitation_coef: self.cfg.teacher_weight(self.state.steps),
                        ..loss_cfg
                    },
                    self.cfg.epochs,
                    lr,
                    self.cfg.max_grad_norm,
                    |o| o.shuffle(&mut shuffle_rng),
                ));
            }
            let stats = combine(&per_net);
            self.stop_if_diverged(&stats)?;
            let upd_s = tu.elapsed().as_secs_f64();
            self.time.simulation_s += sim_s;
            self.time.inference_s += inf_s;
            self.time.update_s += upd_s;
            self.time.teacher_s += teach_s;
            self.state.steps += valid_steps;
            self.state.updates += 1;
            sitting_updates += 1;
            let iter_s = t_iter.elapsed().as_secs_f64();
            let sps = valid_steps as f64 / iter_s.max(1e-9);
            // 4. Log.
            let sch = &self.state.scheduler;
            // One write per row: a kill leaves whole rows and at most one torn last one.
            let row = format!(
                "{},{},{},{},{:.4},{:.4},{:.5},{:.5},{:.5},{:.4},{:.5},{:.4},{:.4},{:.3e},{:.0},{:.3},{:.3},{:.3}\n",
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
            );
            metrics.write_all(row.as_bytes())?;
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
                self.checkpoint(current.as_ref())?;
                self.time.other_s += tc.elapsed().as_secs_f64();
            }
        }
        if self.opts.verbose && tty {
            eprintln!();
        }
        self.state.elapsed_s = elapsed0 + sitting.elapsed().as_secs_f64();
        self.checkpoint(current.as_ref())?;
        let (policy_path, slot_policies) = self.write_policies()?;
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
            slot_policies: slot_policies
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
        };
        checkpoint::write_atomic(
            &self.opts.out.join("summary.json"),
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )?;
        Ok(summary)
    }

    /// Stops the run (an error naming what went non-finite, and the checkpoint that is
    /// kept) when this update's loss or gradients, or any network's weights or
    /// optimiser state, are not finite: a NaN network passes every CRC, and saving it
    /// would prune the last good checkpoints.
    fn stop_if_diverged(&self, stats: &UpdateStats) -> Result<()> {
        let what = stats.non_finite.or_else(|| {
            let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
            self.nets.iter().zip(&self.adams).find_map(|(p, a)| {
                if !finite(p.as_slice()) {
                    Some("weights")
                } else if !(finite(&a.state.m) && finite(&a.state.v)) {
                    Some("optimiser state")
                } else {
                    None
                }
            })
        });
        let Some(what) = what else {
            return Ok(());
        };
        let ck = self.opts.out.join("checkpoints");
        let kept = match checkpoint::list(&ck).first() {
            Some(p) => format!("the last finite checkpoint, {}, is kept", p.display()),
            None => "no checkpoint had been written".to_string(),
        };
        anyhow::bail!(
            "training diverged at update {}: the {what} went non-finite; stopped without saving ({kept}). Lower learning_rate or check the configuration",
            self.state.updates + 1
        )
    }

    /// Writes the policy file (shared), or each slot's policy file and their manifest
    /// (individual); returns the path to load and the slots' files.
    fn write_policies(&self) -> Result<(PathBuf, Vec<PathBuf>)> {
        if self.cfg.policy_sharing == PolicySharing::Shared {
            let path = policy_path(&self.opts.out);
            checkpoint::write_atomic(&path, &self.policy().to_bytes()?)?;
            return Ok((path, Vec::new()));
        }
        let mut files = Vec::with_capacity(self.nets.len());
        for (k, p) in self.policies().iter().enumerate() {
            let path = self.opts.out.join(slot_policy_name(k));
            checkpoint::write_atomic(&path, &p.to_bytes()?)?;
            files.push(path);
        }
        let manifest = SlotsManifest {
            format: SLOTS_FORMAT.to_string(),
            slots: (0..self.nets.len()).map(slot_policy_name).collect(),
        };
        let path = self.opts.out.join(SLOTS_MANIFEST);
        checkpoint::write_atomic(&path, serde_json::to_string_pretty(&manifest)?.as_bytes())?;
        Ok((path, files))
    }

    /// Counters of the run so far.
    pub fn state(&self) -> &RunState {
        &self.state
    }

    /// The parameters (individual policies: network 0's).
    pub fn params(&self) -> &ParamArena {
        &self.nets[0]
    }

    /// Every network's parameters, in slot order (one when shared).
    pub fn networks(&self) -> &[ParamArena] {
        &self.nets
    }
}

/// The worlds and buffers of the current stage (rebuilt on a stage change).
struct StageBuffers {
    stage: String,
    batch: Batch,
    rollout: Rollout,
    updater: Updater,
    /// The rollout step of the networks over the batch's slots.
    step: PartitionedStep,
    /// Each network's rollout sequences (`Rollout` sequence ids).
    sequences: Vec<Vec<usize>>,
    /// The imitation teacher over the batch's slots, when the run has one.
    teacher: Option<VoPilot>,
}

/// Initialisation seed of network `k` (network 0, the shared one, takes the run seed).
fn net_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// One update's diagnostics over the networks that were updated: their means, weighted
/// by minibatches (a single network's as they are).
fn combine(per_net: &[UpdateStats]) -> UpdateStats {
    if let [one] = per_net {
        return *one;
    }
    let total: usize = per_net.iter().map(|s| s.minibatches).sum();
    let mut out = UpdateStats {
        minibatches: total,
        non_finite: per_net.iter().find_map(|s| s.non_finite),
        ..UpdateStats::default()
    };
    let w = |s: &UpdateStats| s.minibatches as f32 / total.max(1) as f32;
    for s in per_net {
        let k = w(s);
        out.grad_norm += k * s.grad_norm;
        out.loss.pg_loss += k * s.loss.pg_loss;
        out.loss.v_loss += k * s.loss.v_loss;
        out.loss.entropy += k * s.loss.entropy;
        out.loss.approx_kl += k * s.loss.approx_kl;
        out.loss.clipfrac += k * s.loss.clipfrac;
        out.loss.n += s.loss.n;
    }
    out
}

/// The header of `metrics.csv`.
pub const METRICS_HEADER: &str = "update,steps,stage,episodes,success_rate,collision_rate,mean_reward,pg_loss,v_loss,entropy,approx_kl,clipfrac,grad_norm,lr,steps_per_sec,sim_s,infer_s,update_s";

/// Columns of a `metrics.csv` row.
const METRICS_COLUMNS: usize = 18;

/// The output directory's policy path.
pub fn policy_path(out: &Path) -> PathBuf {
    out.join("policy.safetensors")
}

/// File name of the individual-policy manifest in a run's output directory.
pub const SLOTS_MANIFEST: &str = "policy.slots.json";

/// The `format` value of an individual-policy manifest.
pub const SLOTS_FORMAT: &str = "portpilot.individual_policies.v1";

/// File name of slot `k`'s policy in a run's output directory.
pub fn slot_policy_name(k: usize) -> String {
    format!("policy.slot{k}.safetensors")
}

/// The individual-policy manifest: one policy file per USV slot, slot `i` of every
/// world driven by `slots[i]` (file names relative to the manifest's directory).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotsManifest {
    /// Always [`SLOTS_FORMAT`].
    pub format: String,
    /// Policy file of each slot's network, in slot order.
    pub slots: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Curriculum;

    fn tiny() -> TrainConfig {
        TrainConfig {
            total_steps: 8 * 2048,
            n_envs: 2,
            buffer_size: 2048,
            batch_size: 512,
            epochs: 1,
            hidden: 8,
            encoder: 0,
            fc: [8, 8],
            curriculum: Curriculum::Fixed,
            fixed_stage: "1a".into(),
            checkpoint_every: 1,
            ..TrainConfig::default()
        }
    }

    /// Issue 19, item 3: a run whose weights go non-finite used to train on, saving NaN
    /// checkpoints that passed their CRC and pruned the good ones. It stops at the first
    /// non-finite update, saying what diverged, and the last finite checkpoint stays.
    #[test]
    fn a_run_that_goes_non_finite_stops_and_keeps_its_last_finite_checkpoint() {
        let out = std::env::temp_dir().join(format!("portpilot-diverge-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let opts = |resume, max| RunOptions {
            out: out.clone(),
            resume,
            command: "test".into(),
            max_updates_this_sitting: max,
            verbose: false,
        };
        Run::new(tiny(), opts(false, Some(2)))
            .unwrap()
            .run()
            .unwrap();
        let ck_dir = out.join("checkpoints");
        let before = checkpoint::list(&ck_dir);
        // The first sitting's outputs go; the failed sitting must not write new ones.
        std::fs::remove_file(policy_path(&out)).unwrap();
        let mut run = Run::new(tiny(), opts(true, None)).unwrap();
        assert_eq!(run.state().updates, 2);
        // One of Adam's second moments goes NaN (as an overflowing gradient leaves it):
        // the next step writes NaN into a weight.
        run.adams[0].state.v[0] = f32::NAN;
        let e = run.run().unwrap_err().to_string();
        assert!(e.contains("diverged at update 3"), "{e}");
        assert!(e.contains("checkpoint-00000002.ppck"), "{e}");
        assert_eq!(
            checkpoint::list(&ck_dir),
            before,
            "no checkpoint written or pruned"
        );
        let (_, ck) = checkpoint::load_latest(&ck_dir, |_, _| {}).unwrap();
        assert!(ck.is_finite() && ck.state.updates == 2);
        assert!(
            !policy_path(&out).exists(),
            "no policy written from NaN weights"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}
