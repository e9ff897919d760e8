//! The study: every method and ablation of the paper trained over several seeds,
//! evaluated on the same held-out episodes, and written up as `report.md` with CSVs of
//! every number and the figures (PNG and SVG).
//!
//! # Layout of a study directory
//!
//! ```text
//! DIR/study.json                     the study's settings and every method's resolved training
//!                                    configuration (a resumed study must match them exactly)
//! DIR/runs/<method>/seed<k>/         one training run (checkpoints, metrics.csv, summary.json, policy)
//! DIR/evals/<method>/seed<k>/<suite>.json   one evaluation (written atomically)
//! DIR/report.md, DIR/csv/*.csv, DIR/figures/*.{png,svg}
//! ```
//!
//! # Resumption
//!
//! Every training run and every evaluation is saved as it completes; a study started
//! again with the same configuration skips what is done. A recurrent-PPO run killed
//! mid-way continues from its last checkpoint (the run's own `--resume`); a baseline run
//! killed mid-way is redone (its files are written atomically at its end, so a partial
//! run leaves nothing that looks finished). The report is rebuilt from the saved files
//! each time, so it always shows everything finished so far.
//!
//! # Methods
//!
//! | id | what | trained on | evaluated on |
//! |---|---|---|---|
//! | `proposed` | shared LSTM actor-critic, recurrent PPO, curriculum | curriculum 1a..3 | every suite |
//! | `ppo` | plain PPO, MLP, no recurrence, no curriculum | stage 3 | every suite |
//! | `sac`, `ddpg` | off-policy MLP baselines | the curriculum stages in turn | every suite |
//! | `vo` | velocity obstacles with COLREG side preference (no training) | — | every suite |
//! | `individual` | one network per USV slot (ablation) | curriculum | every suite |
//! | `no_curriculum` | recurrent PPO on stage 3 from the start (ablation; also the stage-3-isolated run) | stage 3 | every suite |
//! | `colregs_only`, `distance_only` | reward ablations | curriculum | every suite |
//! | `stage1_only`, `stage2_only` | stage-isolated training (ablation) | 1b or 2b only | its own stage |
//!
//! Evaluation suites: stages `1`, `2`, `3` (= 1b, 2b, 3, the paper's table), and the
//! generalisation suite: the mirrored ports `1b-mirrored`, `2b-mirrored`,
//! `3-mirrored` (every coast reflected: an unseen geometry), and Rotterdam with 6 and
//! 12 USVs (`3-6v6`, `3-12v12`). Every suite runs on the evaluation seed stream, which
//! training never draws from, so every episode is unseen. The *generalisation score* of
//! a stage is the success rate on its mirrored port.

use crate::baselines::runner::{self, Algo, BaselineConfig};
use crate::checkpoint::write_atomic;
use crate::classical::{VoParams, VoPilot};
use crate::config::{Curriculum, TrainConfig};
use crate::eval::{Artefact, Source, evaluate_pilot};
use crate::train::{Run, RunOptions};
use anyhow::{Context, Result};
use portpilot_sim::metrics::Summary;
use portpilot_sim::reward::RewardVariant;
use portpilot_sim::validate::{InvalidSetting, int, not_one_of};
use portpilot_sim::world::WorldConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub mod report;
pub mod trajectory;

/// The paper's table and the generalisation suite.
pub const SUITES: [&str; 8] = [
    "1",
    "2",
    "3",
    "1b-mirrored",
    "2b-mirrored",
    "3-mirrored",
    "3-6v6",
    "3-12v12",
];

/// The multi-vessel suite (`portpilot_sim::scenario::MULTI_VESSEL_SUITE`): open-water
/// encounters with two and three simultaneously conflicting targets from different
/// sectors, evaluated for the proposed method and the velocity-obstacle controller.
pub const MULTI_SUITES: [&str; 6] = [
    "mv2-head-on-and-starboard-crosser",
    "mv2-starboard-and-port-crossers",
    "mv2-head-on-and-overtaken",
    "mv3-head-on-and-both-crossers",
    "mv3-starboard-bow-beam-and-port",
    "mv3-overtaking-starboard-and-astern",
];

/// Settings of a study, loadable from TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyConfig {
    /// Training seeds: every trained method runs once per seed.
    pub seeds: Vec<u64>,
    /// Agent steps per training run. Paper: 5 M.
    pub total_steps: u64,
    /// USV-episodes per evaluation suite and seed.
    pub eval_episodes: usize,
    /// Seed of the evaluation episodes (one stream for every method).
    pub eval_seed: u64,
    /// Threads.
    pub threads: usize,
    /// Methods to run (ids of the module table); empty: all.
    pub methods: Vec<String>,
    /// Toy budgets (small networks, short runs) for exercising the pipeline.
    pub quick: bool,
}

impl Default for StudyConfig {
    fn default() -> Self {
        Self {
            seeds: vec![1, 2, 3],
            total_steps: 5_000_000,
            eval_episodes: 200,
            eval_seed: 7,
            threads: 2,
            methods: Vec::new(),
            quick: false,
        }
    }
}

impl StudyConfig {
    /// The `--quick` settings: two seeds, toy budgets, a few episodes per suite.
    pub fn quick() -> Self {
        Self {
            seeds: vec![1, 2],
            total_steps: 12_288,
            eval_episodes: 4,
            quick: true,
            ..Self::default()
        }
    }

    /// Parses TOML text; unknown keys and values out of range are refused.
    pub fn from_toml_str(s: &str) -> Result<Self> {
        let c: Self = toml::from_str(s).context("study configuration")?;
        c.validate().context("study configuration")?;
        Ok(c)
    }

    /// Checks every field against its accepted range.
    ///
    /// # Errors
    ///
    /// The field, its value and its accepted range or set.
    pub fn validate(&self) -> std::result::Result<(), InvalidSetting> {
        if self.seeds.is_empty() {
            return Err(not_one_of("seeds", "[]", "at least one seed"));
        }
        int(
            "total_steps",
            self.total_steps,
            1,
            crate::config::MAX_TOTAL_STEPS,
        )?;
        int("eval_episodes", self.eval_episodes, 1, 10_000_000)?;
        int("threads", self.threads, 1, 256)?;
        // Method ids are checked against the method table by `methods`.
        Ok(())
    }
}

/// Where a method sits in the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// The paper's algorithm comparison.
    Comparison,
    /// A classical controller (no learning).
    Classical,
    /// An ablation of the proposed method.
    Ablation,
}

/// How a method is trained.
#[derive(Debug, Clone)]
pub enum Kind {
    /// Recurrent PPO (the proposed method and its ablations).
    Recurrent(Box<TrainConfig>),
    /// A feed-forward baseline.
    Baseline(Box<BaselineConfig>),
    /// The velocity-obstacle controller: nothing to train.
    Classical,
}

impl Kind {
    /// The resolved training configuration as JSON (`null` for the controller).
    ///
    /// # Errors
    ///
    /// Never in practice: every configuration serialises.
    pub fn config_json(&self) -> Result<serde_json::Value> {
        Ok(match self {
            Self::Recurrent(c) => serde_json::to_value(c)?,
            Self::Baseline(b) => match &**b {
                BaselineConfig::Ppo(c) => serde_json::to_value(c)?,
                BaselineConfig::Sac(c) => serde_json::to_value(c)?,
                BaselineConfig::Ddpg(c) => serde_json::to_value(c)?,
            },
            Self::Classical => serde_json::Value::Null,
        })
    }
}

/// One row of the study.
#[derive(Debug, Clone)]
pub struct Method {
    /// Identifier (directory name, CSV key).
    pub id: &'static str,
    /// Name in tables and legends.
    pub label: &'static str,
    /// Report section.
    pub group: Group,
    /// Training.
    pub kind: Kind,
    /// Suites it is evaluated on.
    pub suites: Vec<&'static str>,
}

impl Method {
    /// SAC or DDPG: replay-buffer learners whose gradient steps run on one core.
    pub fn off_policy(&self) -> bool {
        matches!(&self.kind, Kind::Baseline(b) if !matches!(**b, BaselineConfig::Ppo(_)))
    }
}

/// Shrinks a recurrent configuration to toy size.
fn quick_recurrent(c: &mut TrainConfig) {
    c.buffer_size = 2048;
    c.batch_size = 512;
    c.epochs = 2;
    c.hidden = 16;
    c.encoder = 16;
    c.fc = [16, 16];
    c.n_envs = 4;
    c.advance_window = 8;
    c.stage_episode_budget = [4, 4, 4, 4, 4];
    c.checkpoint_every = 2;
}

fn quick_off_policy(hidden: &mut Vec<usize>, learning_starts: &mut u64, batch: &mut usize) {
    *hidden = vec![16, 16, 16];
    *learning_starts = 512;
    *batch = 64;
}

/// Every method of the study for `cfg` (filtered by `cfg.methods`), in report order.
///
/// # Errors
///
/// If `cfg.methods` names an unknown method.
pub fn methods(cfg: &StudyConfig) -> Result<Vec<Method>> {
    let all_suites = SUITES.to_vec();
    let with_multi: Vec<&'static str> = SUITES.iter().chain(&MULTI_SUITES).copied().collect();
    let recurrent = |f: &dyn Fn(&mut TrainConfig)| {
        let mut c = TrainConfig {
            total_steps: cfg.total_steps,
            threads: cfg.threads,
            ..TrainConfig::default()
        };
        if cfg.quick {
            quick_recurrent(&mut c);
        }
        f(&mut c);
        Kind::Recurrent(Box::new(c))
    };
    let baseline = |algo: Algo| {
        let mut b = BaselineConfig::default_for(algo);
        b.set_total_steps(cfg.total_steps);
        match &mut b {
            BaselineConfig::Ppo(c) => {
                c.threads = cfg.threads;
                if cfg.quick {
                    c.buffer_size = 2048;
                    c.batch_size = 512;
                    c.epochs = 2;
                    c.n_envs = 4;
                    c.hidden = vec![16, 16, 16];
                }
            }
            BaselineConfig::Sac(c) => {
                c.threads = cfg.threads;
                if cfg.quick {
                    quick_off_policy(&mut c.hidden, &mut c.learning_starts, &mut c.batch_size);
                    (c.log_every, c.advance_window, c.n_envs) = (2048, 8, 4);
                }
            }
            BaselineConfig::Ddpg(c) => {
                c.threads = cfg.threads;
                if cfg.quick {
                    quick_off_policy(&mut c.hidden, &mut c.learning_starts, &mut c.batch_size);
                    (c.log_every, c.advance_window, c.n_envs) = (2048, 8, 4);
                }
            }
        }
        Kind::Baseline(Box::new(b))
    };
    let m = |id, label, group, kind, suites: &[&'static str]| Method {
        id,
        label,
        group,
        kind,
        suites: suites.to_vec(),
    };
    let list = vec![
        m(
            "proposed",
            "Shared recurrent PPO + CL (proposed)",
            Group::Comparison,
            recurrent(&|_| {}),
            &with_multi,
        ),
        m(
            "sac",
            "SAC",
            Group::Comparison,
            baseline(Algo::Sac),
            &all_suites,
        ),
        m(
            "ddpg",
            "DDPG",
            Group::Comparison,
            baseline(Algo::Ddpg),
            &all_suites,
        ),
        m(
            "ppo",
            "PPO (MLP, no CL)",
            Group::Comparison,
            baseline(Algo::Ppo),
            &all_suites,
        ),
        m(
            "vo",
            "Velocity obstacles + COLREG",
            Group::Classical,
            Kind::Classical,
            &with_multi,
        ),
        m(
            "individual",
            "Individual-policy PPO",
            Group::Ablation,
            recurrent(&|c| c.policy_sharing = crate::config::PolicySharing::Individual),
            &all_suites,
        ),
        m(
            "no_curriculum",
            "No-curriculum PPO (= stage 3 only)",
            Group::Ablation,
            recurrent(&|c| {
                c.curriculum = Curriculum::None;
                c.fixed_stage = "3".into();
            }),
            &all_suites,
        ),
        m(
            "colregs_only",
            "COLREGs-only reward",
            Group::Ablation,
            recurrent(&|c| c.reward.variant = RewardVariant::ColregsOnly),
            &all_suites,
        ),
        m(
            "distance_only",
            "Distance-only reward",
            Group::Ablation,
            recurrent(&|c| c.reward.variant = RewardVariant::DistanceOnly),
            &all_suites,
        ),
        m(
            "memoryless",
            "No memory (LSTM state reset every step)",
            Group::Ablation,
            recurrent(&|c| c.memory = false),
            &all_suites,
        ),
        m(
            "stage1_only",
            "Stage 1 only",
            Group::Ablation,
            recurrent(&|c| {
                c.curriculum = Curriculum::Fixed;
                c.fixed_stage = "1b".into();
            }),
            &["1", "1b-mirrored"],
        ),
        m(
            "stage2_only",
            "Stage 2 only",
            Group::Ablation,
            recurrent(&|c| {
                c.curriculum = Curriculum::Fixed;
                c.fixed_stage = "2b".into();
            }),
            &["2", "2b-mirrored"],
        ),
    ];
    for want in &cfg.methods {
        anyhow::ensure!(
            list.iter().any(|m| m.id == want),
            "unknown method `{want}` (known: {})",
            list.iter().map(|m| m.id).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(list
        .into_iter()
        .filter(|m| cfg.methods.is_empty() || cfg.methods.iter().any(|w| w == m.id))
        .collect())
}

/// The saved result of one evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalRecord {
    /// Method id.
    pub method: String,
    /// Training seed (0 for an untrained controller).
    pub seed: u64,
    /// Suite.
    pub suite: String,
    /// The metrics.
    pub summary: Summary,
    /// Wall-clock seconds.
    pub wall_s: f64,
}

/// What a finished training run left.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainRecord {
    /// Method id.
    pub method: String,
    /// Seed.
    pub seed: u64,
    /// The file to evaluate.
    pub artefact: PathBuf,
    /// Wall-clock seconds over all sittings.
    pub wall_s: f64,
    /// Agent steps.
    pub steps: u64,
    /// The metrics CSV.
    pub metrics: PathBuf,
    /// Curriculum transitions: (steps, stage entered).
    pub transitions: Vec<(u64, String)>,
}

/// A study directory.
pub struct Study {
    /// The directory.
    pub dir: PathBuf,
    /// Its configuration.
    pub cfg: StudyConfig,
    /// Print progress.
    pub verbose: bool,
}

fn log(verbose: bool, s: &str) {
    if verbose {
        eprintln!("study: {s}");
    }
}

impl Study {
    /// Opens (or creates) `dir` for `cfg`. A directory holding another configuration's
    /// study is refused, so runs of different budgets never mix.
    ///
    /// # Errors
    ///
    /// If the directory cannot be written or holds a different study.
    pub fn open(dir: &Path, cfg: StudyConfig, verbose: bool) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join("study.json");
        // Methods and seeds may grow between sittings; budgets may not change.
        let mut saved = cfg.clone();
        saved.methods.clear();
        saved.seeds.clear();
        // With every method's resolved training configuration (reward weights included),
        // so a study is never continued by a version whose defaults have moved.
        let mut value = serde_json::to_value(&saved)?;
        let resolved: serde_json::Map<String, serde_json::Value> = methods(&saved)?
            .iter()
            .map(|m| Ok((m.id.to_string(), m.kind.config_json()?)))
            .collect::<Result<_>>()?;
        value["resolved"] = serde_json::Value::Object(resolved);
        let json = serde_json::to_string_pretty(&value)?;
        match std::fs::read_to_string(&path) {
            Ok(old) => {
                // Compared as written, field by field: a field a later version added is
                // a difference, not something to fill in with today's default.
                let old: serde_json::Value = serde_json::from_str(&old)
                    .with_context(|| format!("{} is not a study configuration", path.display()))?;
                anyhow::ensure!(
                    old == value,
                    "{} holds a study with another configuration ({}); use another --out",
                    dir.display(),
                    path.display()
                );
            }
            Err(_) => write_atomic(&path, json.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?,
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            cfg,
            verbose,
        })
    }

    fn run_dir(&self, m: &Method, seed: u64) -> PathBuf {
        self.dir.join("runs").join(m.id).join(format!("seed{seed}"))
    }

    fn eval_path(&self, m: &str, seed: u64, suite: &str) -> PathBuf {
        self.dir
            .join("evals")
            .join(m)
            .join(format!("seed{seed}"))
            .join(format!("{suite}.json"))
    }

    /// The training seeds of a method (one pseudo-seed, 0, for an untrained controller).
    pub fn seeds_of(&self, m: &Method) -> Vec<u64> {
        match m.kind {
            Kind::Classical => vec![0],
            _ => self.cfg.seeds.clone(),
        }
    }

    /// The record of `m`'s finished run with `seed`, if there is one: its paths resolved
    /// against the run's directory, so a study directory can be moved or archived. A run
    /// whose artefact was pruned from an archive still counts as finished once every suite
    /// of its method has a saved evaluation.
    pub fn finished_run(&self, m: &Method, seed: u64) -> Option<TrainRecord> {
        let dir = self.run_dir(m, seed);
        let t = std::fs::read_to_string(dir.join("study-run.json")).ok()?;
        let mut r: TrainRecord = serde_json::from_str(&t).ok()?;
        r.artefact = dir.join(&r.artefact);
        r.metrics = dir.join(&r.metrics);
        let evaluated = m
            .suites
            .iter()
            .all(|s| self.eval_path(m.id, seed, s).is_file());
        (r.artefact.is_file() || evaluated).then_some(r)
    }

    /// A saved evaluation, if there is one.
    pub fn saved_eval(&self, m: &str, seed: u64, suite: &str) -> Option<EvalRecord> {
        let t = std::fs::read_to_string(self.eval_path(m, seed, suite)).ok()?;
        serde_json::from_str(&t).ok()
    }

    /// Trains `m` with `seed` unless it is done; what the run left.
    ///
    /// # Errors
    ///
    /// If the run fails.
    pub fn train(&self, m: &Method, seed: u64) -> Result<Option<TrainRecord>> {
        let out = self.run_dir(m, seed);
        let record_path = out.join("study-run.json");
        if let Some(r) = self.finished_run(m, seed) {
            return Ok(Some(r));
        }
        let command = format!(
            "portpilot-trainer study --out {} (method {}, seed {seed})",
            self.dir.display(),
            m.id
        );
        let record = match &m.kind {
            Kind::Classical => return Ok(None),
            Kind::Recurrent(c) => {
                let mut c = (**c).clone();
                c.seed = seed;
                let resume = out.join("checkpoints").is_dir();
                log(
                    self.verbose,
                    &format!(
                        "training {} seed {seed} ({} steps){}",
                        m.id,
                        c.total_steps,
                        if resume { ", resuming" } else { "" }
                    ),
                );
                let mut run = Run::new(
                    c,
                    RunOptions {
                        out: out.clone(),
                        resume,
                        command,
                        max_updates_this_sitting: None,
                        verbose: false,
                    },
                )?;
                let s = run.run()?;
                TrainRecord {
                    method: m.id.to_string(),
                    seed,
                    artefact: PathBuf::from(&s.policy),
                    wall_s: s.wall_s,
                    steps: s.steps,
                    metrics: out.join("metrics.csv"),
                    transitions: s
                        .transitions
                        .iter()
                        .map(|(_, steps, stage, _)| (*steps, stage.clone()))
                        .collect(),
                }
            }
            Kind::Baseline(b) => {
                let mut b = (**b).clone();
                b.set_seed(seed);
                let s = match runner::finished(&out) {
                    Some(s) => s,
                    None => {
                        log(
                            self.verbose,
                            &format!("training {} seed {seed} ({} steps)", m.id, b.total_steps()),
                        );
                        // A killed SAC or DDPG run continues from its checkpoint.
                        runner::train_to_dir_with(&b, &out, &command, true, None, &mut |_| {})?
                            .context("a baseline run stopped before its end")?
                            .summary
                    }
                };
                TrainRecord {
                    method: m.id.to_string(),
                    seed,
                    artefact: PathBuf::from(&s.actor),
                    wall_s: s.wall_s,
                    steps: s.steps,
                    metrics: PathBuf::from(&s.metrics),
                    transitions: Vec::new(),
                }
            }
        };
        // Saved with paths relative to the run's directory.
        let relative = |p: &Path| p.strip_prefix(&out).unwrap_or(p).to_path_buf();
        let saved = TrainRecord {
            artefact: relative(&record.artefact),
            metrics: relative(&record.metrics),
            ..record.clone()
        };
        write_atomic(
            &record_path,
            serde_json::to_string_pretty(&saved)?.as_bytes(),
        )?;
        Ok(Some(record))
    }

    /// Trains the unfinished off-policy runs (SAC, DDPG) that seed index `k` is about to
    /// need, `cfg.threads` at a time, once the other methods' runs of seed `k` are
    /// finished: their gradient steps run on one core, so one run alone leaves the other
    /// core idle. When no other method has runs left at later seeds, the later seeds'
    /// off-policy runs join the same queue, so the cores stay busy to the end.
    ///
    /// # Errors
    ///
    /// The first failing run's error, after the runs in progress have finished.
    fn train_off_policy_runs(&self, order: &[&Method], k: usize) -> Result<()> {
        let pending = |m: &Method, j: usize| {
            self.seeds_of(m).get(j).is_some_and(|&s| {
                !matches!(m.kind, Kind::Classical) && self.finished_run(m, s).is_none()
            })
        };
        let (fast, slow): (Vec<&Method>, Vec<&Method>) =
            order.iter().copied().partition(|m| !m.off_policy());
        if fast.iter().any(|m| pending(m, k)) {
            return Ok(());
        }
        let max_seeds = self.cfg.seeds.len();
        let later_fast = (k + 1..max_seeds).any(|j| fast.iter().any(|m| pending(m, j)));
        let last = if later_fast { k + 1 } else { max_seeds };
        let queue: Vec<(&Method, u64)> = (k..last)
            .flat_map(|j| {
                slow.iter()
                    .filter(move |m| pending(m, j))
                    .map(move |m| (*m, self.seeds_of(m)[j]))
            })
            .collect();
        let jobs = self.cfg.threads.min(queue.len());
        if jobs < 2 {
            return Ok(());
        }
        log(
            self.verbose,
            &format!("training {} off-policy runs, {jobs} at a time", queue.len()),
        );
        let next = std::sync::Mutex::new(queue.into_iter());
        let failed: std::sync::Mutex<Option<anyhow::Error>> = std::sync::Mutex::new(None);
        std::thread::scope(|sc| {
            for _ in 0..jobs {
                sc.spawn(|| {
                    loop {
                        if failed.lock().map_or(true, |f| f.is_some()) {
                            return;
                        }
                        let Some((m, seed)) = next.lock().ok().and_then(|mut q| q.next()) else {
                            return;
                        };
                        if let (Err(e), Ok(mut f)) = (self.train(m, seed), failed.lock()) {
                            f.get_or_insert(e);
                        }
                    }
                });
            }
        });
        match failed.into_inner() {
            Ok(Some(e)) => Err(e),
            _ => Ok(()),
        }
    }

    /// Evaluates `m` (trained with `seed`, artefact `artefact`) on `suite` unless done.
    ///
    /// # Errors
    ///
    /// If the artefact does not load or the suite is unknown.
    pub fn evaluate(
        &self,
        m: &Method,
        seed: u64,
        artefact: Option<&Path>,
        suite: &str,
    ) -> Result<EvalRecord> {
        let path = self.eval_path(m.id, seed, suite);
        if let Some(r) = self.saved_eval(m.id, seed, suite) {
            return Ok(r);
        }
        let src = match portpilot_sim::stage::by_name(suite) {
            Some(stage) => Source::Stage(stage),
            None => Source::Scenario(std::sync::Arc::new(
                portpilot_sim::scenario::builtin(suite)
                    .with_context(|| format!("unknown suite `{suite}`"))?
                    .with_context(|| format!("built-in scenario `{suite}`"))?,
            )),
        };
        let usvs = src.usvs();
        let world = WorldConfig::default();
        let t0 = Instant::now();
        let (summary, _) = match (&m.kind, artefact) {
            (Kind::Classical, _) => evaluate_pilot(
                |n| Ok(VoPilot::new(VoParams::default(), Default::default(), n)),
                &src,
                self.cfg.eval_episodes,
                self.cfg.eval_seed,
                self.cfg.threads,
                &world,
            )?,
            (_, Some(a)) => {
                let art = Artefact::load(a)?;
                evaluate_pilot(
                    |n| art.pilot(n, usvs),
                    &src,
                    self.cfg.eval_episodes,
                    self.cfg.eval_seed,
                    self.cfg.threads,
                    &world,
                )?
            }
            (_, None) => anyhow::bail!("{} seed {seed}: nothing to evaluate", m.id),
        };
        let r = EvalRecord {
            method: m.id.to_string(),
            seed,
            suite: suite.to_string(),
            summary,
            wall_s: t0.elapsed().as_secs_f64(),
        };
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d)?;
        }
        write_atomic(&path, serde_json::to_string_pretty(&r)?.as_bytes())?;
        log(
            self.verbose,
            &format!(
                "evaluated {} seed {seed} on {suite}: success {:.1} %, collision {:.1} %",
                m.id,
                100.0 * r.summary.success_rate,
                100.0 * r.summary.collision_rate
            ),
        );
        Ok(r)
    }

    /// Copies the study's resumable state to `dest`: the configuration, every saved
    /// evaluation, and each finished run's record, summary and metrics — without
    /// checkpoints, runs still in progress, and trained artefacts except the proposed
    /// method's (which the report's trajectory figures replay). `study --out` on a copy of
    /// `dest` continues the study and rewrites the same report. Returns the number of
    /// files copied.
    ///
    /// # Errors
    ///
    /// If a file cannot be read or written.
    pub fn archive(&self, dest: &Path) -> Result<usize> {
        fn copy(from: &Path, to: &Path, n: &mut usize) -> Result<()> {
            if let Some(d) = to.parent() {
                std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            }
            std::fs::copy(from, to)
                .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
            *n += 1;
            Ok(())
        }
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
            for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
                let p = e?.path();
                if p.is_dir() {
                    if p.file_name().is_some_and(|n| n != "checkpoints") {
                        walk(&p, out)?;
                    }
                } else {
                    out.push(p);
                }
            }
            Ok(())
        }
        anyhow::ensure!(
            dest != self.dir,
            "the archive must go to another directory than the study"
        );
        let mut n = 0;
        copy(
            &self.dir.join("study.json"),
            &dest.join("study.json"),
            &mut n,
        )?;
        let mut files = Vec::new();
        for sub in ["evals", "runs"] {
            let d = self.dir.join(sub);
            if d.is_dir() {
                walk(&d, &mut files)?;
            }
        }
        files.sort();
        for f in files {
            let rel = f.strip_prefix(&self.dir)?;
            // A run still in progress (no record yet) is left out: resuming retrains it.
            let run_dir: PathBuf = rel.components().take(3).collect();
            let unfinished =
                rel.starts_with("runs") && !self.dir.join(run_dir).join("study-run.json").is_file();
            if unfinished {
                continue;
            }
            let kept = match rel.components().nth(1) {
                _ if rel.starts_with("evals") => true,
                Some(m) if m.as_os_str() == "proposed" => true,
                _ => f.file_name().is_some_and(|n| {
                    n == "study-run.json" || n == "summary.json" || n == "metrics.csv"
                }),
            };
            if kept {
                copy(&f, &dest.join(rel), &mut n)?;
            }
        }
        Ok(n)
    }

    /// Runs everything not yet done (with `report_only`, nothing: the report shows what
    /// is finished), then writes the report. Returns the report's path.
    ///
    /// # Errors
    ///
    /// If a run, an evaluation or the report fails.
    pub fn run(&self, report_only: bool) -> Result<PathBuf> {
        let t0 = Instant::now();
        let methods = methods(&self.cfg)?;
        let mut trained: BTreeMap<(String, u64), TrainRecord> = BTreeMap::new();
        let mut evals: Vec<EvalRecord> = Vec::new();
        // Seed-major order, so a study stopped early has every method at its first
        // seeds; within a seed the off-policy baselines (the slowest runs) come last.
        let order: Vec<&Method> = methods
            .iter()
            .filter(|m| !m.off_policy())
            .chain(methods.iter().filter(|m| m.off_policy()))
            .collect();
        let max_seeds = self.cfg.seeds.len();
        for k in 0..max_seeds {
            if !report_only {
                self.train_off_policy_runs(&order, k)?;
            }
            for &m in &order {
                let Some(&seed) = self.seeds_of(m).get(k) else {
                    continue;
                };
                let rec = if report_only {
                    match self.finished_run(m, seed) {
                        Some(r) => Some(r),
                        None if matches!(m.kind, Kind::Classical) => None,
                        None => continue,
                    }
                } else {
                    self.train(m, seed)?
                };
                if report_only {
                    for suite in &m.suites {
                        if let Some(e) = self.saved_eval(m.id, seed, suite) {
                            evals.push(e);
                        }
                    }
                    if let Some(r) = rec {
                        trained.insert((m.id.to_string(), seed), r);
                    }
                    continue;
                }
                if let Some(r) = &rec {
                    trained.insert((m.id.to_string(), seed), r.clone());
                }
                for suite in &m.suites {
                    evals.push(self.evaluate(
                        m,
                        seed,
                        rec.as_ref().map(|r| r.artefact.as_path()),
                        suite,
                    )?);
                }
            }
        }
        log(
            self.verbose,
            &format!(
                "this sitting: {:.0} s; writing the report",
                t0.elapsed().as_secs_f64()
            ),
        );
        report::write(self, &methods, &trained, &evals)
    }
}
