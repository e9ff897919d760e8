//! `portpilot-trainer`: train the shared recurrent PPO policy over the curriculum (or an
//! ablation of it), train the comparison baselines, and evaluate any of them.
//!
//! ```text
//! portpilot-trainer train [--config F] [--out DIR] [--seed N] [--total-steps N] [--resume]
//! portpilot-trainer baseline --algo ppo|sac|ddpg [--config F] [--out DIR] [--seed N] [--total-steps N] [--resume]
//! portpilot-trainer study [--config F] [--out DIR] [--quick] [--method ID]...
//! portpilot-trainer eval --policy F (--stage S | --scenario FILE) --episodes N --seed S --json
//! portpilot-trainer eval --controller vo (--stage S | --scenario FILE) --episodes N --seed S --json
//! ```
//!
//! `eval --policy` takes any trained method's file: a policy file, an individual-policy
//! manifest (`policy.slots.json`) or a baseline's actor file (`actor.ppma`).

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use portpilot_trainer::baselines::runner::{self, Algo, BaselineConfig};
use portpilot_trainer::classical::{Controller, GoalSeeker, VoParams, VoPilot};
use portpilot_trainer::config::TrainConfig;
use portpilot_trainer::eval::{OnboardPilot, Source, evaluate_artefact, evaluate_pilot};
use portpilot_trainer::study::{Study, StudyConfig};
use portpilot_trainer::train::{Run, RunOptions};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "portpilot-trainer",
    about = "Shared recurrent PPO for port USVs"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Trains a policy (with no options: the built-in default, the paper's setup).
    Train {
        /// TOML configuration (every field optional; defaults = the paper's table).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Seed (overrides the configuration's).
        #[arg(long)]
        seed: Option<u64>,
        /// Agent steps (overrides the configuration's).
        #[arg(long)]
        total_steps: Option<u64>,
        /// Continue from the newest valid checkpoint in OUT/checkpoints.
        #[arg(long)]
        resume: bool,
        /// Stop after this many updates in this sitting (resume later with --resume).
        #[arg(long)]
        max_updates: Option<u64>,
    },
    /// Trains every method and ablation over several seeds, evaluates them on the
    /// held-out suites and writes OUT/report.md with CSVs and figures; resumable (run it
    /// again with the same settings to continue).
    Study {
        /// TOML study configuration (seeds, total_steps, eval_episodes, eval_seed,
        /// threads, methods, quick).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "runs/study")]
        out: PathBuf,
        /// Toy budgets that exercise the whole pipeline in about a minute.
        #[arg(long, conflicts_with = "config")]
        quick: bool,
        /// Only these methods (repeatable; default: all).
        #[arg(long = "method")]
        methods: Vec<String>,
        /// Training seeds (comma-separated; overrides the configuration's). A study may
        /// grow by seeds between sittings.
        #[arg(long, value_delimiter = ',')]
        seeds: Vec<u64>,
        /// Write the report from what is finished, running nothing.
        #[arg(long)]
        report_only: bool,
        /// Afterwards, copy the study's resumable state (configuration, evaluations, run
        /// records and metrics; no checkpoints, and only the proposed method's policies)
        /// to this directory, small enough to keep with the sources; continue from a copy
        /// of it with --out.
        #[arg(long, value_name = "DIR")]
        archive: Option<PathBuf>,
    },
    /// Trains a comparison baseline (plain PPO, SAC or DDPG) and writes its actor
    /// (`actor.ppma`), `metrics.csv` and `summary.json` (last) to OUT.
    Baseline {
        /// Algorithm: `ppo` (feed-forward, no curriculum), `sac` or `ddpg`.
        #[arg(long)]
        algo: String,
        /// TOML configuration of that algorithm (every field optional).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory (default `runs/<algo>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Seed (overrides the configuration's).
        #[arg(long)]
        seed: Option<u64>,
        /// Agent steps (overrides the configuration's).
        #[arg(long)]
        total_steps: Option<u64>,
        /// SAC, DDPG: continue from the newest valid checkpoint in OUT/checkpoints.
        #[arg(long)]
        resume: bool,
        /// SAC, DDPG: stop after this many segments in this sitting (resume later with
        /// --resume).
        #[arg(long)]
        max_segments: Option<u64>,
    },
    /// Evaluates a trained method deterministically (mean action), or a classical
    /// controller, and prints the metrics.
    Eval {
        /// A trained method's file: policy file, individual-policy manifest
        /// (`policy.slots.json`) or baseline actor file (`actor.ppma`).
        #[arg(
            long,
            required_unless_present = "controller",
            conflicts_with = "controller"
        )]
        policy: Option<PathBuf>,
        /// Classical controller instead of a policy: `vo` (velocity obstacles with COLREG
        /// preference) or `straight` (straight to the goal, no avoidance).
        #[arg(long)]
        controller: Option<String>,
        /// Stage (1, 2, 3 = 1b, 2b, 3; or 1a, 1b, 2a, 2b, 3, 3-6v6, 3-12v12).
        #[arg(long, conflicts_with = "scenario")]
        stage: Option<String>,
        /// Scenario file instead of a stage.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// USV-episodes to evaluate.
        #[arg(long, default_value_t = 500)]
        episodes: usize,
        /// Evaluation seed (its stream is disjoint from training's).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Run the policy through the onboard autopilot in process (wire decoding,
        /// failsafe, LSTM, safety shield), exactly as a SIL autopilot runs it.
        #[arg(long, requires = "policy")]
        onboard: bool,
        /// With `--onboard`: the autopilot's safety shield off.
        #[arg(long, requires = "onboard")]
        no_shield: bool,
        /// Print one JSON object (otherwise a short table).
        #[arg(long)]
        json: bool,
    },
}

fn main() -> Result<()> {
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    let cmd = Cli::parse().cmd.unwrap_or(Cmd::Train {
        config: None,
        out: PathBuf::from("runs/default"),
        seed: None,
        total_steps: None,
        resume: false,
        max_updates: None,
    });
    match cmd {
        Cmd::Train {
            config,
            out,
            seed,
            total_steps,
            resume,
            max_updates,
        } => {
            let mut cfg = match &config {
                Some(p) => {
                    let s = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    TrainConfig::from_toml_str(&s).with_context(|| format!("in {}", p.display()))?
                }
                None => TrainConfig::default(),
            };
            if let Some(s) = seed {
                cfg.seed = s;
            }
            if let Some(n) = total_steps {
                cfg.total_steps = n;
            }
            let opts = RunOptions {
                out,
                resume,
                command,
                max_updates_this_sitting: max_updates,
                verbose: true,
            };
            let mut run = Run::new(cfg, opts)?;
            let s = run.run()?;
            eprintln!(
                "trained {} steps in {:.1} s ({:.0} steps/s): simulation {:.1} s, inference {:.1} s, update {:.1} s; final stage {}, success {:.1} %; policy {}",
                s.steps,
                s.wall_s,
                s.steps_per_sec,
                s.time.simulation_s,
                s.time.inference_s,
                s.time.update_s,
                s.final_stage,
                100.0 * s.final_success_rate,
                s.policy
            );
            Ok(())
        }
        Cmd::Study {
            config,
            out,
            quick,
            methods,
            seeds,
            report_only,
            archive,
        } => {
            let mut cfg = match (&config, quick) {
                (Some(p), _) => {
                    let s = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    StudyConfig::from_toml_str(&s).with_context(|| format!("in {}", p.display()))?
                }
                (None, true) => StudyConfig::quick(),
                (None, false) => StudyConfig::default(),
            };
            if !methods.is_empty() {
                cfg.methods = methods;
            }
            if !seeds.is_empty() {
                cfg.seeds = seeds;
            }
            let study = Study::open(&out, cfg, true)?;
            let report = study.run(report_only)?;
            eprintln!("report: {}", report.display());
            if let Some(dest) = archive {
                let n = study.archive(&dest)?;
                eprintln!("archive: {n} files in {}", dest.display());
            }
            Ok(())
        }
        Cmd::Baseline {
            algo,
            config,
            out,
            seed,
            total_steps,
            resume,
            max_segments,
        } => {
            let a = Algo::by_name(&algo).with_context(|| {
                format!(
                    "unknown algorithm `{algo}` (known: {})",
                    Algo::NAMES.join(", ")
                )
            })?;
            let mut cfg = match &config {
                Some(p) => {
                    let s = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    BaselineConfig::from_toml(a, &s)
                        .with_context(|| format!("in {}", p.display()))?
                }
                None => BaselineConfig::default_for(a),
            };
            if let Some(s) = seed {
                cfg.set_seed(s);
            }
            if let Some(n) = total_steps {
                cfg.set_total_steps(n);
            }
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(a.name()));
            let total = cfg.total_steps();
            let o = runner::train_to_dir_with(
                &cfg,
                &out,
                &command,
                resume,
                max_segments,
                &mut |r| {
                    eprintln!(
                        "{:>9} steps ({:5.1} %) | success {:5.1} % collision {:5.1} % | return {:+.3} | {:.0} steps/s",
                        r.steps,
                        100.0 * r.steps as f64 / total.max(1) as f64,
                        100.0 * r.success_rate,
                        100.0 * r.collision_rate,
                        r.mean_episode_reward,
                        r.steps_per_sec
                    );
                },
            )?;
            let Some(o) = o else {
                eprintln!(
                    "stopped after {} segment(s), checkpointed in {}: continue with --resume",
                    max_segments.unwrap_or(0),
                    out.join(runner::CHECKPOINT_DIR).display()
                );
                return Ok(());
            };
            let s = &o.summary;
            eprintln!(
                "{} trained {} steps in {:.1} s ({:.0} steps/s); success {:.1} %; actor {}",
                s.algo,
                s.steps,
                s.wall_s,
                s.steps_per_sec,
                100.0 * s.final_success_rate,
                s.actor
            );
            Ok(())
        }
        Cmd::Eval {
            policy,
            controller,
            stage,
            scenario,
            episodes,
            seed,
            threads,
            onboard,
            no_shield,
            json,
        } => {
            let src = match (stage, scenario) {
                (Some(s), None) => {
                    Source::Stage(portpilot_sim::stage::by_name(&s).with_context(|| {
                        format!(
                            "unknown stage `{s}` (known: {})",
                            portpilot_sim::stage::names().join(", ")
                        )
                    })?)
                }
                (None, Some(f)) => {
                    Source::Scenario(Arc::new(portpilot_sim::scenario::from_file(&f)?))
                }
                _ => bail!("give exactly one of --stage or --scenario"),
            };
            let cfg = portpilot_sim::world::WorldConfig::default();
            let (summary, _) = match (policy, controller) {
                (Some(policy), None) if onboard => {
                    let bytes = std::fs::read(&policy)
                        .with_context(|| format!("reading {}", policy.display()))?;
                    let usvs = match &src {
                        Source::Stage(s) => s.usvs,
                        Source::Scenario(s) => s.usvs.len(),
                    };
                    evaluate_pilot(
                        |n| OnboardPilot::new(&bytes, n, usvs, !no_shield),
                        &src,
                        episodes,
                        seed,
                        threads,
                        &cfg,
                    )?
                }
                (Some(policy), None) => {
                    evaluate_artefact(&policy, &src, episodes, seed, threads, &cfg)?
                }
                (None, Some(name)) => {
                    let spec = portpilot_protocol::ActionSpec::default();
                    let params = VoParams::default();
                    match Controller::by_name(&name).with_context(|| {
                        format!(
                            "unknown controller `{name}` (known: {})",
                            Controller::NAMES.join(", ")
                        )
                    })? {
                        Controller::Vo => evaluate_pilot(
                            |n| Ok(VoPilot::new(params, spec, n)),
                            &src,
                            episodes,
                            seed,
                            threads,
                            &cfg,
                        )?,
                        Controller::Straight => evaluate_pilot(
                            |_| Ok(GoalSeeker::new(params, spec)),
                            &src,
                            episodes,
                            seed,
                            threads,
                            &cfg,
                        )?,
                    }
                }
                _ => bail!("give exactly one of --policy or --controller"),
            };
            if json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            }
            Ok(())
        }
    }
}
