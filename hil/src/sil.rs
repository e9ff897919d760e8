//! SIL orchestration: the simulator node in this process, one `portpilot-onboard run`
//! process per USV, all on loopback zenoh in peer mode with multicast scouting off and
//! explicit endpoints (the node listens on a free port; every autopilot connects to
//! it). Liveliness tells the node who is up; at the end every child gets SIGTERM and is
//! waited for, and its final status line is collected.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use portpilot_onboard::node::NetConfig;

use crate::security::Security;
use crate::simnode::{Clock, NodeConfig, Observer, RunReport, SimNode};

/// How the autopilot processes are started.
#[derive(Debug, Clone)]
pub struct Fleet {
    /// The `portpilot-onboard` executable.
    pub onboard: PathBuf,
    /// The policy file every autopilot loads.
    pub policy: PathBuf,
    /// Autopilot schedule (`frame` for lockstep runs and latency measurements).
    pub schedule: String,
    /// Run the autopilots without their shield.
    pub no_shield: bool,
    /// Extra arguments for every autopilot (e.g. credentials).
    pub extra_args: Vec<String>,
    /// Zenoh's low-latency transport on the simulator and every autopilot.
    pub low_latency: bool,
    /// Run every autopilot under `SCHED_FIFO` at this priority, with memory locked
    /// (`portpilot-onboard run --realtime`). The simulator's process enters it itself
    /// (`portpilot_onboard::realtime::enter`), before opening its session.
    pub realtime: Option<i32>,
    /// Longest wait for every autopilot to come alive.
    pub start_timeout: Duration,
    /// Authentication and access control of the SIL network (none: open loopback).
    pub security: Option<Security>,
    /// Each autopilot publishes its `Status` every this many ticks (1 in lockstep
    /// runs, whose recordings keep every status).
    pub status_every: u64,
    /// Start `portpilot-onboard echo` (answers every frame at once, no autopilot)
    /// instead of `run`: the bare-link baseline of latency measurements.
    pub echo: bool,
    /// Every autopilot maps one shared copy of the policy's packed weights
    /// (`portpilot-onboard run --share-weights`) from a directory the run creates and
    /// removes ([`SharedDir`]), so the ticks that share a core read one cached copy.
    pub share_weights: bool,
}

/// A directory for the autopilots' shared weights, removed with everything in it on
/// drop: in `/dev/shm` (memory) when the host has it, else in the temporary directory.
pub struct SharedDir(PathBuf);

impl SharedDir {
    /// Creates a fresh directory, private to this user.
    ///
    /// # Errors
    ///
    /// If it cannot be created.
    pub fn create() -> anyhow::Result<Self> {
        use std::os::unix::fs::DirBuilderExt;
        use std::sync::atomic::{AtomicU64, Ordering};
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let shm = PathBuf::from("/dev/shm");
        let base = if shm.is_dir() {
            shm
        } else {
            std::env::temp_dir()
        };
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = base.join(format!("portpilot-sil-{}-{n}", std::process::id()));
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Self(dir))
    }

    /// The directory.
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for SharedDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Fleet {
    /// The `portpilot-onboard` next to the running executable (the cargo target
    /// directory layout), or `portpilot-onboard` on the `PATH`.
    pub fn default_onboard() -> PathBuf {
        std::env::current_exe()
            .ok()
            .and_then(|e| e.parent().map(|d| d.join("portpilot-onboard")))
            .filter(|p| p.exists())
            .unwrap_or_else(|| PathBuf::from("portpilot-onboard"))
    }
}

/// A finished SIL run.
#[derive(Debug)]
pub struct SilReport {
    /// The node's report.
    pub run: RunReport,
    /// Each autopilot's final status line (JSON), by vessel.
    pub autopilots: Vec<serde_json::Value>,
    /// Autopilots that exited with a failure or had to be killed.
    pub crashed: Vec<u32>,
}

struct Children(Vec<(u32, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Has the child sent SIGTERM (and so stop cleanly) when this process dies, however it
/// dies: a SIGKILLed simulator leaves no autopilot running on (Linux
/// `PR_SET_PDEATHSIG`). The child refuses to start if its parent is already gone.
#[allow(unsafe_code)] // std has no API for it: prctl in the child before exec.
fn die_with_parent(p: &mut Process) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id();
    // SAFETY: the closure runs in the child between fork and exec; it calls only
    // prctl and getppid, which are async-signal-safe, and allocates nothing.
    unsafe {
        p.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() as u32 != parent {
                return Err(std::io::Error::other("the simulator exited"));
            }
            Ok(())
        });
    }
}

fn terminate(pid: u32) {
    // SIGTERM through kill(1): std has no signal API and the child handles SIGTERM.
    let _ = Process::new("kill")
        .args(["-TERM", &pid.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

/// Runs a SIL session: node settings `node` (its network fields are overwritten with a
/// fresh loopback endpoint unless `listen` is given), `fleet` of autopilots, one per
/// USV of the node's worlds.
pub fn run(
    cfg: &NodeConfig,
    fleet: &Fleet,
    net: Option<NetConfig>,
    observer: Option<&mut dyn Observer>,
) -> anyhow::Result<SilReport> {
    let usvs = cfg.source.usvs();
    if let Some(sec) = &fleet.security {
        anyhow::ensure!(
            sec.vessels as usize >= usvs,
            "the SIL credentials cover {} vessels, the worlds have {usvs}",
            sec.vessels
        );
    }
    let prepare = |mut n: NetConfig| {
        n.low_latency |= fleet.low_latency;
        if let Some(sec) = &fleet.security {
            n.config_file = Some(sec.simulator_config());
        }
        n
    };
    let (session, endpoint) = match net {
        Some(n) => {
            let n = prepare(n);
            let endpoint =
                n.listen.first().cloned().ok_or_else(|| {
                    anyhow::anyhow!("the simulator node must listen on an endpoint")
                })?;
            (n.open()?, endpoint)
        }
        None => NetConfig::open_on_free_loopback_port(|ep| {
            prepare(NetConfig::loopback_peer(Some(ep), vec![]))
        })?,
    };
    let node = SimNode::new(session, usvs)?;
    // Declared before the children, so it is removed after they are stopped.
    let shared = match fleet.share_weights && !fleet.echo {
        true => Some(SharedDir::create()?),
        false => None,
    };
    let mut children = Children(Vec::with_capacity(usvs));
    for v in 0..usvs as u32 {
        let mut p = Process::new(&fleet.onboard);
        p.args([
            if fleet.echo { "echo" } else { "run" },
            "--vessel",
            &v.to_string(),
            "--connect",
            &endpoint,
        ])
        .arg("--policy")
        .arg(&fleet.policy)
        .args(["--schedule", &fleet.schedule])
        .args(["--status-every", &fleet.status_every.max(1).to_string()])
        .args(&fleet.extra_args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        if fleet.no_shield {
            p.arg("--no-shield");
        }
        if matches!(cfg.clock, Clock::Lockstep { .. }) && fleet.schedule == "frame" {
            // The simulator's frames are the only clock: a vessel waiting on a slow
            // neighbour's command must not tick on its own.
            p.args(["--watchdog-ms", "0"]);
        }
        if let Some(sec) = &fleet.security {
            p.arg("--zenoh-config").arg(sec.vessel_config(v));
        }
        if fleet.low_latency {
            p.arg("--low-latency");
        }
        if let Some(prio) = fleet.realtime {
            p.args(["--realtime", &prio.to_string()]);
        }
        if let Some(dir) = &shared {
            p.arg("--share-weights").arg(dir.path());
        }
        die_with_parent(&mut p);
        let child = p
            .spawn()
            .with_context(|| format!("cannot start {}", fleet.onboard.display()))?;
        children.0.push((v, child));
    }
    let vessels: Vec<u32> = (0..usvs as u32).collect();
    if let Err(e) = node.wait_alive(&vessels, fleet.start_timeout) {
        let mut why = String::new();
        for (v, c) in &mut children.0 {
            if let Ok(Some(st)) = c.try_wait() {
                let mut err = String::new();
                if let Some(s) = c.stderr.as_mut() {
                    let _ = s.read_to_string(&mut err);
                }
                why.push_str(&format!("\n  autopilot {v} exited ({st}): {}", err.trim()));
            }
        }
        return Err(e.context(format!("SIL start-up failed{why}")));
    }
    let run = node.run(cfg, observer);
    // Stop every child cleanly, whatever the run's outcome.
    for (_, c) in &children.0 {
        terminate(c.id());
    }
    let mut autopilots = Vec::with_capacity(usvs);
    let mut crashed = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    for (v, c) in &mut children.0 {
        let status = loop {
            match c.try_wait()? {
                Some(s) => break Some(s),
                None if Instant::now() > deadline => break None,
                None => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        let mut out = String::new();
        if let Some(s) = c.stdout.as_mut() {
            let _ = s.read_to_string(&mut out);
        }
        match status {
            Some(s) if s.success() => {
                let line = out.lines().last().unwrap_or("{}");
                autopilots.push(
                    serde_json::from_str(line)
                        .with_context(|| format!("autopilot {v}'s final line: {line:?}"))?,
                );
            }
            _ => {
                crashed.push(*v);
                autopilots.push(serde_json::Value::Null);
            }
        }
    }
    node.close()?;
    Ok(SilReport {
        run: run?,
        autopilots,
        crashed,
    })
}
