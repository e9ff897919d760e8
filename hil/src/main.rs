//! `portpilot-hil`: software- and hardware-in-the-loop runs.
//!
//! ```text
//! portpilot-hil sil (--stage S | --scenario F) --policy P --episodes N [--seed S]
//!               [--clock lockstep|realtime] [--rate-hz R] [--faults F.toml]
//!               [--record run.mcap] [--json]
//! portpilot-hil latency [--stage 3-12v12] --policy P [--rate-hz 10] [--ticks-per-block N]
//!                       [--blocks B] [--record-dir D] [--json]
//! portpilot-hil replay run.mcap --policy P
//! portpilot-hil nmea --vessel ID --input tcp://HOST:PORT|DEVICE (--map M | --origin-lat A
//!                    --origin-lon B) [--goal-x X --goal-y Y] --connect ENDPOINT ...
//! ```

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use portpilot_hil::faults::FaultPlan;
use portpilot_hil::sil::{self, Fleet};
use portpilot_hil::simnode::{Clock, NodeConfig, WorldSource};
use portpilot_sim::world::WorldConfig;

#[derive(Parser)]
#[command(
    name = "portpilot-hil",
    version,
    about = "SIL and HIL runs for portpilot"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ClockArg {
    Lockstep,
    Realtime,
}

#[derive(Subcommand)]
enum Cmd {
    /// The simulator node and one autopilot process per USV over loopback zenoh.
    Sil(SilArgs),
    /// Re-run a recording's sensor frames through an in-process autopilot and check
    /// that every command is byte-identical to the recorded one.
    Replay {
        /// The recording.
        recording: PathBuf,
        /// The policy the recorded autopilots ran.
        #[arg(long)]
        policy: PathBuf,
        /// The recorded autopilots ran without their shield.
        #[arg(long)]
        no_shield: bool,
    },
    /// Round-trip latency in real time: autopilots against the bare-link echo (and
    /// optionally with recording), alternating block by block.
    Latency(LatencyArgs),
    /// Bridge an NMEA 0183 stream (heading, rate of turn, position, AIS) to a vessel's
    /// sensor topic, and its autopilot's commands back to HTC sentences.
    Nmea(NmeaArgs),
}

fn nmea_cmd(a: &NmeaArgs) -> anyhow::Result<()> {
    use portpilot_hil::nmea_node::{NmeaNodeConfig, run};
    use portpilot_onboard::node::NetConfig;
    use std::sync::atomic::AtomicBool;
    let origin = match (&a.map, a.origin_lat, a.origin_lon) {
        (Some(m), _, _) => portpilot_sim::map::builtin(m)?.origin(),
        (None, Some(lat_deg), Some(lon_deg)) => {
            portpilot_protocol::geo::GeoOrigin { lat_deg, lon_deg }
        }
        _ => anyhow::bail!("give --map or both --origin-lat and --origin-lon"),
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("cannot install the signal handlers")?;
    }
    let cfg = NmeaNodeConfig {
        vessel: a.vessel,
        input: a.input.clone(),
        origin,
        goal: (a.goal_x, a.goal_y),
        rate_hz: a.rate_hz,
        max_seconds: a.max_seconds,
        contact_range_m: a.contact_range_m,
    };
    let net = NetConfig {
        connect: a.connect.clone(),
        listen: a.listen.clone(),
        ..NetConfig::default()
    };
    let report = run(&cfg, &net, &stop)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

#[derive(clap::Args)]
struct NmeaArgs {
    /// The vessel whose sensors the stream describes.
    #[arg(long)]
    vessel: u32,
    /// `tcp://HOST:PORT` (commands are written back to it) or a device/file path.
    #[arg(long)]
    input: String,
    /// Take the local frame's geodetic origin from a builtin map (los_angeles, singapore,
    /// rotterdam)...
    #[arg(long, conflicts_with_all = ["origin_lat", "origin_lon"])]
    map: Option<String>,
    /// ... or give it: latitude, degrees north.
    #[arg(long, requires = "origin_lon", allow_hyphen_values = true)]
    origin_lat: Option<f64>,
    /// Longitude, degrees east.
    #[arg(long, requires = "origin_lat", allow_hyphen_values = true)]
    origin_lon: Option<f64>,
    /// Goal east of the origin, m.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    goal_x: f32,
    /// Goal north of the origin, m.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    goal_y: f32,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 2.0)]
    rate_hz: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    max_seconds: Option<f64>,
    /// AIS reports farther than this are left out of the frames, m.
    #[arg(long, default_value_t = 1000.0)]
    contact_range_m: f32,
    /// Zenoh endpoint to connect to (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable).
    #[arg(long)]
    listen: Vec<String>,
}

#[derive(clap::Args)]
struct SilArgs {
    /// Stage (1, 2, 3 or a sub-stage name such as 2b or 3-12v12).
    #[arg(long, conflicts_with = "scenario")]
    stage: Option<String>,
    /// A scenario file.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The policy every autopilot loads.
    #[arg(long)]
    policy: PathBuf,
    /// USV-episodes to run.
    #[arg(long, default_value_t = 8)]
    episodes: usize,
    /// Evaluation seed (the same episodes as `portpilot-trainer eval --seed`).
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Tick pacing.
    #[arg(long, value_enum, default_value_t = ClockArg::Lockstep)]
    clock: ClockArg,
    /// Real-time tick rate, Hz (default: the policy's 2 Hz, i.e. true real time).
    #[arg(long, default_value_t = 2.0)]
    rate_hz: f64,
    /// Lockstep: longest wait for a vessel's answer, ms.
    #[arg(long, default_value_t = 2000)]
    timeout_ms: u64,
    /// A fault plan (TOML).
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Record the run to this MCAP file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Stop after this many ticks.
    #[arg(long)]
    max_ticks: Option<u64>,
    /// The `portpilot-onboard` executable (default: next to this one).
    #[arg(long)]
    onboard: Option<PathBuf>,
    /// Autopilots without their shield.
    #[arg(long)]
    no_shield: bool,
    /// Secure the SIL network: fresh per-vessel user/password credentials and an access
    /// list on the simulator (only vessel i's autopilot may command vessel i). The files
    /// are created afresh (mode 0600; never over an existing file or through a link) in
    /// this directory, which is created (mode 0700) if absent and must otherwise be
    /// yours and closed to others, and they are removed when the run ends.
    #[arg(long, value_name = "DIR")]
    secure: Option<PathBuf>,
    /// Zenoh's standard unicast transport (a transmit task per link, QoS priorities)
    /// instead of the low-latency one, which writes each publication from the publishing
    /// thread.
    #[arg(long)]
    standard_transport: bool,
    /// Run the simulator and every autopilot under `SCHED_FIFO` at this priority (1-99)
    /// with memory locked, as on a real-time vessel computer (needs root or CAP_SYS_NICE
    /// and CAP_IPC_LOCK).
    #[arg(long, value_name = "PRIORITY")]
    realtime: Option<i32>,
    /// Every autopilot packs its own copy of the policy's weights, instead of all of
    /// them mapping one shared copy (`portpilot-onboard run --share-weights`).
    #[arg(long)]
    own_weights: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct LatencyArgs {
    /// Stage (default: Rotterdam with 12 USVs).
    #[arg(long, default_value = "3-12v12")]
    stage: String,
    /// The policy every autopilot loads.
    #[arg(long)]
    policy: PathBuf,
    /// Tick rate, Hz.
    #[arg(long, default_value_t = 10.0)]
    rate_hz: f64,
    /// Simulator ticks per block.
    #[arg(long, default_value_t = 500)]
    ticks_per_block: u64,
    /// Blocks per arm.
    #[arg(long, default_value_t = 2)]
    blocks: usize,
    /// Evaluation seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Also run the autopilots with the run recorded to MCAP files in this directory.
    #[arg(long)]
    record_dir: Option<PathBuf>,
    /// Each autopilot's `Status` rate: every this many ticks (10: once a second at 10 Hz).
    #[arg(long, default_value_t = 10)]
    status_every: u64,
    /// Zenoh's standard unicast transport (a transmit task per link, QoS priorities)
    /// instead of the low-latency one, which writes each publication from the publishing
    /// thread.
    #[arg(long)]
    standard_transport: bool,
    /// Hold the kernel's PM QoS CPU latency at 0 for the measurement (`/dev/cpu_dma_latency`):
    /// idle CPUs poll instead of halting, the usual real-time host setting. Needs write
    /// access to the device.
    #[arg(long)]
    idle_poll: bool,
    /// The `portpilot-onboard` executable (default: next to this one).
    #[arg(long)]
    onboard: Option<PathBuf>,
    /// Run the simulator and every autopilot under `SCHED_FIFO` at this priority (1-99)
    /// with memory locked, as on a real-time vessel computer (needs root or CAP_SYS_NICE
    /// and CAP_IPC_LOCK).
    #[arg(long, value_name = "PRIORITY")]
    realtime: Option<i32>,
    /// Every autopilot packs its own copy of the policy's weights, instead of all of
    /// them mapping one shared copy (`portpilot-onboard run --share-weights`).
    #[arg(long)]
    own_weights: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn latency_cmd(a: &LatencyArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.rate_hz > 0.0, "--rate-hz must be positive");
    anyhow::ensure!(
        a.blocks > 0 && a.ticks_per_block > 0,
        "--blocks and --ticks-per-block must be positive"
    );
    enter_realtime(a.realtime)?;
    let cfg = NodeConfig {
        source: source(Some(&a.stage), None)?,
        episodes: usize::MAX / 4,
        seed: a.seed,
        world: WorldConfig::default(),
        clock: Clock::Realtime {
            period: Duration::from_secs_f64(1.0 / a.rate_hz),
        },
        faults: FaultPlan::default(),
        max_ticks: Some(a.ticks_per_block),
    };
    let fleet = Fleet {
        onboard: a.onboard.clone().unwrap_or_else(Fleet::default_onboard),
        policy: a.policy.clone(),
        schedule: "frame".into(),
        no_shield: false,
        extra_args: vec![],
        start_timeout: Duration::from_secs(30),
        security: None,
        echo: false,
        status_every: a.status_every,
        low_latency: !a.standard_transport,
        realtime: a.realtime,
        share_weights: !a.own_weights,
    };
    // The request holds while the file stays open.
    let _qos = if a.idle_poll {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .context("--idle-poll: cannot open /dev/cpu_dma_latency")?;
        f.write_all(&0i32.to_ne_bytes())
            .context("--idle-poll: cannot write /dev/cpu_dma_latency")?;
        Some(f)
    } else {
        None
    };
    let r = portpilot_hil::latency::measure(
        &cfg,
        &fleet,
        a.blocks,
        a.record_dir.as_deref(),
        a.rate_hz,
    )?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("{}", serde_json::to_string_pretty(&r)?);
    }
    let crashed: usize = r.arms.iter().map(|a| a.crashed).sum();
    anyhow::ensure!(crashed == 0, "{crashed} processes crashed");
    Ok(())
}

fn source(stage: Option<&str>, scenario: Option<&PathBuf>) -> anyhow::Result<WorldSource> {
    match (stage, scenario) {
        (Some(s), None) => {
            let st = portpilot_sim::stage::by_name(s)
                .ok_or_else(|| anyhow::anyhow!("unknown stage {s:?}"))?;
            let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
            Ok(WorldSource::Stage(st, map))
        }
        (None, Some(path)) => {
            let sc = portpilot_sim::scenario::from_file(path)
                .map_err(|e| anyhow::anyhow!("scenario {}: {e}", path.display()))?;
            Ok(WorldSource::Scenario(Arc::new(sc)))
        }
        _ => anyhow::bail!("give exactly one of --stage and --scenario"),
    }
}

use portpilot_hil::latency::percentile_us;

/// Puts this process under `SCHED_FIFO` before it opens its zenoh session, so that
/// every thread it starts inherits the policy.
fn enter_realtime(priority: Option<i32>) -> anyhow::Result<()> {
    if let Some(p) = priority {
        portpilot_onboard::realtime::enter(p).context("--realtime")?;
    }
    Ok(())
}

fn sil_cmd(a: &SilArgs) -> anyhow::Result<()> {
    enter_realtime(a.realtime)?;
    let src = source(a.stage.as_deref(), a.scenario.as_ref())?;
    let faults = match &a.faults {
        Some(p) => FaultPlan::from_toml(
            &std::fs::read_to_string(p)
                .with_context(|| format!("cannot read fault plan {}", p.display()))?,
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        None => FaultPlan::default(),
    };
    anyhow::ensure!(a.rate_hz > 0.0, "--rate-hz must be positive");
    let clock = match a.clock {
        ClockArg::Lockstep => Clock::Lockstep {
            timeout: Duration::from_millis(a.timeout_ms),
        },
        ClockArg::Realtime => Clock::Realtime {
            period: Duration::from_secs_f64(1.0 / a.rate_hz),
        },
    };
    let cfg = NodeConfig {
        source: src,
        episodes: a.episodes,
        seed: a.seed,
        world: WorldConfig::default(),
        clock,
        faults,
        max_ticks: a.max_ticks,
    };
    let fleet = Fleet {
        onboard: a.onboard.clone().unwrap_or_else(Fleet::default_onboard),
        policy: a.policy.clone(),
        schedule: "frame".into(),
        no_shield: a.no_shield,
        extra_args: vec![],
        start_timeout: Duration::from_secs(30),
        security: match &a.secure {
            Some(dir) => Some(portpilot_hil::security::Security::generate(
                dir,
                cfg.source.usvs() as u32,
            )?),
            None => None,
        },
        echo: false,
        status_every: 1,
        low_latency: !a.standard_transport,
        realtime: a.realtime,
        share_weights: !a.own_weights,
    };
    let mut recorder = match &a.record {
        Some(path) => Some(portpilot_hil::recording::SilRecorder::create(path, &cfg)?),
        None => None,
    };
    let report = sil::run(
        &cfg,
        &fleet,
        None,
        recorder
            .as_mut()
            .map(|r| r as &mut dyn portpilot_hil::simnode::Observer),
    )?;
    if let Some(r) = recorder {
        r.finish()?;
    }
    let mut lat = report.run.latencies_ns.clone();
    lat.sort_unstable();
    let mut out = serde_json::to_value(&report.run.summary)?;
    out["sil"] = serde_json::json!({
        "ticks": report.run.ticks,
        "lockstep_timeouts": report.run.lockstep_timeouts,
        "missed_ticks": report.run.missed_ticks,
        "refused_commands": report.run.refused_commands,
        "non_finite_commands": report.run.non_finite_commands,
        "round_trip_p50_us": percentile_us(&lat, 0.5),
        "round_trip_p99_us": percentile_us(&lat, 0.99),
        "round_trips": lat.len(),
        "injected": report.run.injected,
        "autopilots": report.autopilots,
        "crashed": report.crashed,
    });
    if a.json {
        println!("{out}");
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    anyhow::ensure!(
        report.crashed.is_empty(),
        "autopilots {:?} crashed",
        report.crashed
    );
    Ok(())
}

fn main() -> ExitCode {
    portpilot_onboard::node::default_zenoh_runtime();
    let cli = Cli::parse();
    let r = match &cli.cmd {
        Cmd::Sil(a) => sil_cmd(a),
        Cmd::Nmea(a) => nmea_cmd(a),
        Cmd::Latency(a) => latency_cmd(a),
        Cmd::Replay {
            recording,
            policy,
            no_shield,
        } => portpilot_hil::replay::replay(recording, policy, !*no_shield).and_then(|r| {
            println!("{}", serde_json::to_string(&r)?);
            anyhow::ensure!(r.mismatches == 0, "{} commands differ", r.mismatches);
            Ok(())
        }),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("portpilot-hil: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
