//! `portpilot-onboard`: the deployable autopilot process.
//!
//! * `run`: joins the vessel's zenoh network, takes its orders (`Mission`) on
//!   `portpilot/<vessel>/mission` (asking for the active one at start), takes the latest
//!   `SensorFrame` on `portpilot/<vessel>/sensors`, ticks the autopilot on its own
//!   thread and publishes
//!   `Command` and `Status`; declares the liveliness token `portpilot/<vessel>/alive`;
//!   stops cleanly on SIGINT/SIGTERM and prints its final status as one JSON line.
//! * `echo`: answers every frame at once, without the autopilot (the bare-link
//!   baseline of SIL latency measurements).
//! * `bench`: replays realistic frames through the tick and prints its latency
//!   percentiles and the allocations counted inside the loop.
//! * `check`: validates a policy file and runs its self-test.

mod alloc;
mod bench;
mod echo;
mod run;
mod scene;
mod timing;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_onboard::failsafe::FailsafeConfig;
use portpilot_onboard::node::NetConfig;
use portpilot_protocol::TICK_PERIOD_NS;
use portpilot_protocol::policy::{Expect, Policy};

#[derive(Parser)]
#[command(
    name = "portpilot-onboard",
    version,
    about = "The onboard USV autopilot"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// When the tick runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Schedule {
    /// On absolute deadlines of the tick period, with the latest frame (deployment).
    Deadline,
    /// On each frame's arrival, with the sensor's clock as the autopilot's; a watchdog
    /// ticks with nothing when no frame comes (lockstep SIL, sensor-driven vessels).
    Frame,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the autopilot for one vessel over zenoh.
    Run(RunArgs),
    /// Answer every frame at once with a stop command from zenoh's callback, without the
    /// autopilot: the bare-link baseline of a latency measurement (`run`'s arguments;
    /// the policy is not loaded).
    Echo(RunArgs),
    /// Time the tick on realistic frames and count its allocations.
    Bench(BenchArgs),
    /// Validate a policy file (format, checksum, layout, tick, self-test).
    Check {
        /// The policy file.
        #[arg(long)]
        policy: PathBuf,
        /// The tick period the policy must have been trained at, ms.
        #[arg(long, default_value_t = TICK_PERIOD_NS / 1_000_000)]
        tick_ms: u64,
    },
}

/// `run`'s arguments.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The policy file.
    #[arg(long)]
    pub policy: PathBuf,
    /// The vessel this autopilot commands.
    #[arg(long)]
    pub vessel: u32,
    /// Tick period, ms; the policy file must have been trained at it.
    #[arg(long, default_value_t = TICK_PERIOD_NS / 1_000_000)]
    pub tick_ms: u64,
    /// When the tick runs.
    #[arg(long, value_enum, default_value_t = Schedule::Deadline)]
    pub schedule: Schedule,
    /// Frame schedule: tick with nothing after this long without a frame, ms
    /// (default: the tick period); 0 turns the watchdog off, for lockstep runs in which
    /// only the simulator's frames advance time.
    #[arg(long)]
    pub watchdog_ms: Option<u64>,
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh client mode (through a router) instead of peer mode.
    #[arg(long)]
    pub client: bool,
    /// Turn zenoh multicast scouting on.
    #[arg(long)]
    pub multicast: bool,
    /// Zenoh user name (user/password authentication). The password is never taken
    /// from the command line (every user of the computer can read that): it comes from
    /// `--password-file`, or else from the environment variable
    /// `PORTPILOT_ZENOH_PASSWORD`.
    #[arg(long)]
    pub user: Option<String>,
    /// A file whose first line is the zenoh password (keep it mode 0600).
    #[arg(long, requires = "user", value_name = "FILE")]
    pub password_file: Option<PathBuf>,
    /// A zenoh configuration file (JSON5) applied before the options above.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh's low-latency transport (the peer must use it too; QoS priorities off).
    #[arg(long)]
    pub low_latency: bool,
    /// Run under `SCHED_FIFO` at this priority (1-99) with every page locked in memory,
    /// ahead of all time-shared work on the computer (needs root or CAP_SYS_NICE and
    /// CAP_IPC_LOCK).
    #[arg(long, value_name = "PRIORITY")]
    pub realtime: Option<i32>,
    /// Map the policy's packed weights from one sealed memory file shared with every
    /// other autopilot of the host that runs the same policy and names this directory,
    /// which holds the link to it, so that their ticks read one cached copy; nobody can
    /// write or truncate that copy, and outputs are unchanged (it must equal the own copy
    /// bit for bit at attach, or it is refused with a warning).
    #[arg(long, value_name = "DIR")]
    pub share_weights: Option<PathBuf>,
    /// Let the policy command the vessel without the safety shield (comparisons only).
    #[arg(long)]
    pub no_shield: bool,
    /// Publish a Status every this many ticks (vessel i at the ticks k with k + i a
    /// multiple of it, so a fleet's statuses are spread over the ticks).
    #[arg(long, default_value_t = 1)]
    pub status_every: u64,
    /// Stop after this many ticks (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    pub max_ticks: Option<u64>,
}

/// The environment variable `run` and `echo` read the zenoh password from when no
/// `--password-file` is given.
pub const PASSWORD_ENV: &str = "PORTPILOT_ZENOH_PASSWORD";

impl RunArgs {
    /// The zenoh settings these arguments describe, with the password read from
    /// `--password-file` or [`PASSWORD_ENV`] when `--user` is given.
    pub fn net(&self) -> anyhow::Result<NetConfig> {
        let credentials = match &self.user {
            None => None,
            Some(user) => Some((user.clone(), self.password()?)),
        };
        Ok(NetConfig {
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            client: self.client,
            multicast: self.multicast,
            credentials,
            credentials_file: None,
            config_file: self.zenoh_config.clone(),
            low_latency: self.low_latency,
        })
    }

    fn password(&self) -> anyhow::Result<String> {
        let pw = match &self.password_file {
            Some(path) => std::fs::read_to_string(path)
                .with_context(|| format!("cannot read the password file {}", path.display()))?
                .lines()
                .next()
                .unwrap_or("")
                .to_string(),
            None => std::env::var(PASSWORD_ENV).with_context(|| {
                format!("--user needs a password: give --password-file or set {PASSWORD_ENV}")
            })?,
        };
        anyhow::ensure!(!pw.is_empty(), "the zenoh password is empty");
        Ok(pw)
    }
}

/// `bench`'s arguments.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// The policy file.
    #[arg(long)]
    pub policy: PathBuf,
    /// Ticks to time (after a warm-up of a tenth as many).
    #[arg(long, default_value_t = 100_000)]
    pub ticks: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames to replay instead of the built-in scene: a file of concatenated
    /// `SensorFrame` wire messages for one vessel.
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Fill every frame of the built-in scene up with clutter plots (the tracker's worst
    /// case: a full plot list every tick).
    #[arg(long)]
    pub clutter_flood: bool,
    /// Before every tick, write this many MiB of other memory, so that each tick starts
    /// with the autopilot's weights and state out of the caches, as on a computer shared
    /// with other processes (0: the tick runs hot, back to back).
    #[arg(long, default_value_t = 0)]
    pub cold_mib: usize,
    /// Autopilots in this process, each with its own weights and frame stream, ticked
    /// in turn (as when one computer hosts this many vessels' autopilots); `--ticks`
    /// counts the ticks of all of them.
    #[arg(long, default_value_t = 1)]
    pub autopilots: usize,
    /// Map the policy's packed weights from one sealed memory file shared with every
    /// other autopilot of the host (and of this bench) that runs the same policy and
    /// names this directory, which holds the link to it, so that their ticks read one
    /// cached copy; nobody can write or truncate that copy, and outputs are unchanged (it
    /// must equal the own copy bit for bit at attach, or it is refused with a warning).
    #[arg(long, value_name = "DIR")]
    pub share_weights: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The autopilot configuration for a tick period.
pub fn autopilot_config(vessel: u32, tick_ms: u64, shield: bool) -> AutopilotConfig {
    let tick_period_ns = tick_ms * 1_000_000;
    AutopilotConfig {
        vessel_id: vessel,
        tick_period_ns,
        failsafe: FailsafeConfig::for_tick(tick_period_ns),
        shield_enabled: shield,
        ..AutopilotConfig::default()
    }
}

/// Shares `ap`'s packed weights through `dir` when one is given; a failure is reported
/// and leaves the autopilot on its own copy (the outputs are the same either way).
pub fn share_weights(ap: &mut Autopilot, dir: Option<&std::path::Path>) {
    if let Some(dir) = dir
        && let Err(e) = portpilot_onboard::shared_weights::share(ap, dir)
    {
        eprintln!("portpilot-onboard: {e}");
    }
}

/// Reads and loads a policy into an autopilot, with the file named in every error.
pub fn load(path: &PathBuf, config: AutopilotConfig) -> anyhow::Result<Autopilot> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot read policy {}", path.display()))?;
    Autopilot::new(&bytes, config)
        .map_err(|e| anyhow::anyhow!("policy {} refused: {e}", path.display()))
}

fn check(policy: &PathBuf, tick_ms: u64) -> anyhow::Result<()> {
    let bytes = std::fs::read(policy)
        .with_context(|| format!("cannot read policy {}", policy.display()))?;
    let tick_period_ns = tick_ms * 1_000_000;
    let expect = Expect {
        tick_period_ns: Some(tick_period_ns),
        ..Expect::default()
    };
    let p = Policy::from_bytes(&bytes, &expect)
        .map_err(|e| anyhow::anyhow!("policy {} refused: {e}", policy.display()))?;
    let ap = load(policy, autopilot_config(0, tick_ms, true))?;
    let g = ap.golden_report();
    let out = serde_json::json!({
        "policy": policy.display().to_string(),
        "ok": true,
        "layers": p.arch.layers,
        "tick_period_ns": p.tick_period_ns,
        "action": {
            "yaw_rate_max": p.action.yaw_rate_max,
            "surge_min": p.action.surge_min,
            "surge_max": p.action.surge_max,
        },
        "provenance": {
            "command": p.provenance.command,
            "seed": p.provenance.seed,
            "steps": p.provenance.steps,
            "git_rev": p.provenance.git_rev,
        },
        "self_test": {
            "first_mean": g.first_mean,
            "first_value": g.first_value,
            "last_mean": g.last_mean,
            "last_value": g.last_value,
        },
    });
    println!("{out}");
    Ok(())
}

/// Enters real-time scheduling when asked, before zenoh starts any thread, so that
/// every thread of the process inherits it.
fn realtime(args: &RunArgs) -> anyhow::Result<()> {
    if let Some(p) = args.realtime {
        portpilot_onboard::realtime::enter(p).context("--realtime")?;
    }
    Ok(())
}

fn main() -> ExitCode {
    portpilot_onboard::node::default_zenoh_runtime();
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Run(args) => realtime(&args).and_then(|()| run::run(&args)),
        Cmd::Echo(args) => realtime(&args).and_then(|()| echo::echo(&args)),
        Cmd::Bench(args) => bench::bench(&args),
        Cmd::Check { policy, tick_ms } => check(&policy, tick_ms),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("portpilot-onboard: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
