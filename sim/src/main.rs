//! `portpilot-sim`: benchmark the simulator, render episodes, check scenario files.
//!
//! ```text
//! portpilot-sim bench  --stage 3 --threads 1 [--seconds 5] [--envs 16] [--json]
//! portpilot-sim render --stage 1b [--controller goal|random] [--seed 1] [--out ep.svg]
//! portpilot-sim check  FILE.toml
//! portpilot-sim sensors --stage 3 [--episodes 40] [--seed 1] [--sensors full] [--json]
//! ```

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use portpilot_protocol::ActionSpec;
use portpilot_sim::batch::Batch;
use portpilot_sim::render;
use portpilot_sim::sensor_quality;
use portpilot_sim::sensors::{SENSOR_PRESETS, SensorModel};
use portpilot_sim::stage;
use portpilot_sim::world::WorldConfig;
use rand::{RngExt, SeedableRng};
use std::sync::Arc;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "portpilot-sim", about = "The portpilot port simulator")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum Controller {
    /// Steers along its route (for the active leg's end) at cruise speed (no avoidance).
    Goal,
    /// Uniform random normalised actions.
    Random,
}

#[derive(Subcommand)]
enum Cmd {
    /// Vessel decision steps per second with random actions and sensing on.
    Bench {
        /// Stage name (1a, 1b, 2a, 2b, 3, 3-6v6, 3-12v12; 1/2/3 = 1b/2b/3).
        #[arg(long, default_value = "3")]
        stage: String,
        /// Threads stepping the worlds.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Measurement time, s.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Worlds in the batch.
        #[arg(long, default_value_t = 16)]
        envs: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Runs one episode and draws its trajectories over the map as SVG.
    Render {
        /// Stage name.
        #[arg(long, default_value = "1b")]
        stage: String,
        /// Controller of the USVs.
        #[arg(long, value_enum, default_value = "goal")]
        controller: Controller,
        /// Episode seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output SVG file.
        #[arg(long, default_value = "episode.svg")]
        out: std::path::PathBuf,
    },
    /// Writes generated harbour `seed` as a map file (`sim/src/harbour.rs`; training
    /// draws seeds below 32, the held-out harbours start at 1000000).
    Harbour {
        /// Harbour seed.
        #[arg(long)]
        seed: u64,
        /// Output TOML file (default: standard output).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
    },
    /// Validates a scenario file and prints what it contains, with each USV's route.
    Check {
        /// Scenario TOML file.
        file: std::path::PathBuf,
    },
    /// Tracker quality against the simulator's truth: RMSE, time to confirm, false and
    /// lost tracks (definitions in `sim/src/sensor_quality.rs`).
    Sensors {
        /// Stage names, comma-separated (1/2/3 = 1b/2b/3).
        #[arg(long, default_value = "1b,3")]
        stage: String,
        /// Episodes per stage (episode k from seed + k).
        #[arg(long, default_value_t = 40)]
        episodes: usize,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Sensor preset instead of the stage's (perfect, clean, full).
        #[arg(long)]
        sensors: Option<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

fn find_stage(name: &str) -> Result<&'static stage::Stage> {
    stage::by_name(name).with_context(|| {
        format!(
            "unknown stage `{name}` (known: {})",
            stage::names().join(", ")
        )
    })
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Bench {
            stage,
            threads,
            seconds,
            envs,
            seed,
            json,
        } => bench(&stage, threads, seconds, envs, seed, json),
        Cmd::Render {
            stage,
            controller,
            seed,
            out,
        } => {
            let st = find_stage(&stage)?;
            let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
            let cfg = WorldConfig::default();
            let ep = render::run_episode(
                st,
                map,
                &cfg,
                seed,
                match controller {
                    Controller::Goal => render::Control::Goal,
                    Controller::Random => render::Control::Random,
                },
            );
            std::fs::write(&out, render::svg(&ep))
                .with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "{}: stage {} seed {seed}: {} USV(s), {} target(s), {} ticks -> {}",
                st.map,
                st.name,
                ep.usv_tracks.len(),
                ep.target_tracks.len(),
                ep.ticks,
                out.display()
            );
            Ok(())
        }
        Cmd::Sensors {
            stage,
            episodes,
            seed,
            sensors,
            json,
        } => sensors_cmd(&stage, episodes, seed, sensors.as_deref(), json),
        Cmd::Harbour { seed, out } => {
            let text = portpilot_sim::harbour::toml(seed);
            portpilot_sim::harbour::generate(seed)
                .with_context(|| format!("generated harbour {seed} does not validate"))?;
            match out {
                Some(p) => {
                    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?
                }
                None => print!("{text}"),
            }
            Ok(())
        }
        Cmd::Check { file } => {
            let sc = portpilot_sim::scenario::from_file(&file)?;
            for (i, u) in sc.usvs.iter().enumerate() {
                let legs: Vec<String> = std::iter::once(u.start)
                    .chain(u.waypoints.iter().copied())
                    .chain(std::iter::once(u.goal))
                    .map(|(x, y)| format!("({x:.0}, {y:.0})"))
                    .collect();
                println!("usv[{i}] route: {}", legs.join(" -> "));
            }
            println!(
                "{}: scenario `{}` on map `{}`: {} USV(s), {} target(s), max {} ticks: OK",
                file.display(),
                sc.name,
                sc.map.name(),
                sc.usvs.len(),
                sc.targets.len(),
                sc.max_ticks
            );
            Ok(())
        }
    }
}

fn sensors_cmd(
    stages: &str,
    episodes: usize,
    seed: u64,
    preset: Option<&str>,
    json: bool,
) -> Result<()> {
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let model = match preset {
        None => None,
        Some(name) => Some(SensorModel::preset(name).with_context(|| {
            format!(
                "unknown sensor preset `{name}` (known: {})",
                SENSOR_PRESETS.join(", ")
            )
        })?),
    };
    let mut out = Vec::new();
    for name in stages.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let st = find_stage(name)?;
        let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
        let q = sensor_quality::evaluate(st, map, model, episodes, seed);
        if !json {
            println!(
                "stage {}: {} episodes, {} USV-ticks; position RMSE {:.2} m, velocity RMSE {:.2} m/s; \
                 confirmed after {:.1} s (median), {:.1} s (p90), {} of {} pairs never; \
                 false tracks {:.2} % (+ {:.2} % of departed vessels), lost {:.2} per 100 track-min, \
                 coverage {:.1} %",
                q.stage,
                q.episodes,
                q.usv_ticks,
                q.position_rmse_m,
                q.velocity_rmse_m_s,
                q.confirm_median_s,
                q.confirm_p90_s,
                q.never_confirmed,
                q.pairs,
                100.0 * q.false_track_rate,
                100.0 * q.departed_track_rate,
                q.lost_per_100_track_min,
                100.0 * q.coverage
            );
        }
        out.push(q);
    }
    if json {
        println!(
            "{}",
            serde_json::json!({ "seed": seed, "sensors": preset, "stages": out })
        );
    }
    Ok(())
}

fn bench(
    stage: &str,
    threads: usize,
    seconds: f64,
    envs: usize,
    seed: u64,
    json: bool,
) -> Result<()> {
    let st = find_stage(stage)?;
    if envs == 0 || threads == 0 {
        bail!("--envs and --threads must be at least 1");
    }
    let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
    let plan = plan_cost(st, &map, seed);
    let mut batch = Batch::new(
        st,
        map,
        &WorldConfig::default(),
        ActionSpec::default(),
        envs,
        threads,
        seed,
    );
    let n = batch.n_agents();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut actions = vec![0.0f32; n * 2];
    let mut finished = Vec::new();
    // Warm-up, then measure.
    for _ in 0..20 {
        actions
            .iter_mut()
            .for_each(|a| *a = rng.random_range(-1.0..1.0));
        batch.step(&actions);
    }
    let t0 = Instant::now();
    let cpu0 = process_cpu_seconds();
    let (mut steps, mut agent_steps) = (0u64, 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..10 {
            actions
                .iter_mut()
                .for_each(|a| *a = rng.random_range(-1.0..1.0));
            batch.step(&actions);
            agent_steps += batch.valid.iter().filter(|&&v| v).count() as u64;
            steps += 1;
        }
    }
    let el = t0.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    batch.drain_finished(&mut finished);
    let per_sec = agent_steps as f64 / el;
    // Per CPU-second: what one fully available core does, whatever else the machine runs.
    let per_cpu_sec = cpu.filter(|&c| c > 0.0).map(|c| agent_steps as f64 / c);
    if json {
        println!(
            "{}",
            serde_json::json!({
                "stage": st.name,
                "threads": threads,
                "envs": envs,
                "usvs_per_env": st.usvs,
                "targets_per_env": st.targets,
                "seconds": el,
                "batch_steps": steps,
                "vessel_steps": agent_steps,
                "vessel_steps_per_sec": per_sec,
                "vessel_steps_per_sec_per_thread": per_sec / threads as f64,
                "cpu_seconds": cpu,
                "vessel_steps_per_cpu_second": per_cpu_sec,
                "episodes_finished": finished.len(),
                "plan_us_median": plan.median_us,
                "plan_us_p99": plan.p99_us,
                "plan_us_max": plan.max_us,
                "plan_routed_share": plan.routed_share,
                "plans": plan.n,
            })
        );
    } else {
        println!(
            "stage {}: {:.0} vessel decision steps/s on {threads} thread(s) ({:.0} per thread, {:.0} per CPU-second; {} envs x {} USVs; {} episodes finished)",
            st.name,
            per_sec,
            per_sec / threads as f64,
            per_cpu_sec.unwrap_or(f64::NAN),
            envs,
            st.usvs,
            finished.len()
        );
        println!(
            "route planning: {} plans, median {:.0} us, p99 {:.0} us, max {:.0} us; {:.0} % need waypoints",
            plan.n,
            plan.median_us,
            plan.p99_us,
            plan.max_us,
            100.0 * plan.routed_share
        );
    }
    Ok(())
}

/// What planning a route costs at episode start on a stage's map(s).
struct PlanCost {
    n: usize,
    median_us: f64,
    p99_us: f64,
    max_us: f64,
    routed_share: f64,
}

/// Plans 400 routes between the stage's zones (drawn as episodes draw them; a
/// generated-harbour stage over its pool) with one reused planner, as a world does.
fn plan_cost(st: &stage::Stage, map: &Arc<portpilot_sim::map::Map>, seed: u64) -> PlanCost {
    use portpilot_sim::routing::{PlanConfig, Planner};
    let maps: Vec<Arc<portpilot_sim::map::Map>> = match portpilot_sim::harbour::pool_of(&st.map) {
        Some(pool) => pool.to_vec(),
        None => vec![Arc::clone(map)],
    };
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x91A7);
    let mut planner = Planner::new();
    for m in &maps {
        planner.reserve(m);
    }
    let cfg = PlanConfig::default();
    let mut times = Vec::new();
    let mut routed = 0usize;
    for k in 0..400 {
        let Some(m) = maps.get(k % maps.len()) else {
            break;
        };
        let routes = m.routes();
        let Some(r) = routes.get(rng.random_range(0..routes.len().max(1))) else {
            continue;
        };
        let (Some(za), Some(zb)) = (m.zone(&r.start), m.zone(&r.goal)) else {
            continue;
        };
        let (Some(s), Some(g)) = (
            m.sample_in_zone(za, &mut rng, 8.0, 20),
            m.sample_in_zone(zb, &mut rng, 8.0, 20),
        ) else {
            continue;
        };
        let t = Instant::now();
        let p = planner.plan(m, s, g, &cfg);
        times.push(t.elapsed().as_secs_f64() * 1e6);
        routed += usize::from(p.is_ok_and(|p| !p.waypoints().is_empty()));
    }
    times.sort_by(f64::total_cmp);
    let at = |q: f64| {
        times
            .get(((times.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    PlanCost {
        n: times.len(),
        median_us: at(0.5),
        p99_us: at(0.99),
        max_us: times.last().copied().unwrap_or(f64::NAN),
        routed_share: routed as f64 / times.len().max(1) as f64,
    }
}

/// CPU time (user + system) of this process, s, from `/proc/self/stat`; `None` where
/// that is not available.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let mut it = rest.split_whitespace().skip(11);
    let utime: f64 = it.next()?.parse().ok()?;
    let stime: f64 = it.next()?.parse().ok()?;
    // Linux reports them in clock ticks of USER_HZ, 100 on every mainstream build.
    Some((utime + stime) / 100.0)
}
