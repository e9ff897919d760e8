//! Security of the SIL network: with the simulator's user/password dictionary and access
//! list on, a command published by anyone but vessel i's autopilot never reaches the
//! simulator node, and so is never applied; a mission published by anyone but the
//! simulator never reaches an autopilot; a peer without credentials gets no session.
//! The same publications on an open network do arrive (the control that shows the
//! check can fail).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use portpilot_hil::faults::FaultPlan;
use portpilot_hil::security::Security;
use portpilot_hil::sil::{self, Fleet};
use portpilot_hil::simnode::{Clock, NodeConfig, Observer, WorldSource};
use portpilot_onboard::node::{NetConfig, free_loopback_port};
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::wire::WireMessage;
use portpilot_protocol::{Command, Mission, Mode, Status};
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::eval::{OnboardPilot, Source, evaluate_pilot};
use zenoh::Wait;

/// Sequence numbers at and above this mark a forged command.
const FORGED: u64 = 1 << 60;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-sec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn forged(vessel: u32, n: u64) -> Vec<u8> {
    let c = Command {
        vessel_id: vessel,
        seq: FORGED + n,
        stamp_ns: 0,
        sensor_seq: FORGED + n,
        yaw_rate: 0.3,
        surge_speed: 0.0,
        mode: Mode::Autonomous,
        reasons: Default::default(),
    };
    let mut b = vec![0u8; Command::WIRE_LEN];
    c.encode(&mut b).unwrap();
    b
}

fn peer(connect: &str, config: Option<&Path>) -> NetConfig {
    NetConfig {
        config_file: config.map(Path::to_path_buf),
        ..NetConfig::loopback_peer(None, vec![connect.to_string()])
    }
}

/// Counts the commands the listening node receives, by (key vessel, forged?), and the
/// forged missions it receives: every autopilot's only link is to that node, so what
/// does not reach it reaches no autopilot. (Secured, the access list stops a vessel's
/// mission twice: no vessel link may put one, and none is told of a mission subscriber
/// but its own.)
#[derive(Default)]
struct Seen {
    legit: [AtomicU64; 2],
    forged: [AtomicU64; 2],
    missions: AtomicU64,
}

/// A mission that would take vessel `vessel` off its voyage, under an issue above any
/// the simulator gives.
fn forged_mission(vessel: u32) -> Vec<u8> {
    let m = Mission::direct(vessel, FORGED, 4_000_000_000, 0.0, 0.0);
    let mut b = vec![0u8; Mission::WIRE_LEN];
    m.encode(&mut b).unwrap();
    b
}

/// Opens a listening "simulator" session (secured or open), a session for each
/// vessel's legitimate autopilot and one impostor authenticated as vessel 1 that
/// publishes on vessel 0's command key; returns what the listener saw.
fn exchange(secure: bool) -> (Arc<Seen>, bool) {
    let dir = tmp(if secure { "acl" } else { "open" });
    let sec = Security::generate(&dir, 2).unwrap();
    let (sim, ep) = NetConfig::open_on_free_loopback_port(|ep| NetConfig {
        config_file: secure.then(|| sec.simulator_config()),
        ..NetConfig::loopback_peer(Some(ep), vec![])
    })
    .unwrap();
    let seen = Arc::new(Seen::default());
    let s2 = Arc::clone(&seen);
    let _sub = sim
        .declare_subscriber(keys::key_all(Topic::Cmd))
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let Some((v, Topic::Cmd)) = keys::parse(sample.key_expr().as_str()) else {
                return;
            };
            let Ok(c) = Command::decode(&bytes) else {
                return;
            };
            let v = (v as usize).min(1);
            if c.seq >= FORGED {
                s2.forged[v].fetch_add(1, Ordering::Relaxed);
            } else {
                s2.legit[v].fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .unwrap();
    let (c0, c1) = (sec.vessel_config(0), sec.vessel_config(1));
    let creds = |c| secure.then_some(c);
    let vessel0 = peer(&ep, creds(c0.as_path())).open().unwrap();
    let vessel1 = peer(&ep, creds(c1.as_path())).open().unwrap();
    let s3 = Arc::clone(&seen);
    let _missions = sim
        .declare_subscriber(keys::key_all(Topic::Mission))
        .callback(move |_| {
            s3.missions.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    // A peer with vessel 0's user name and a wrong password.
    let bad = dir.join("bad.json5");
    std::fs::write(
        &bad,
        r#"{ transport: { auth: { usrpwd: { user: "vessel0", password: "guess" } } },
             connect: { exit_on_failure: true, timeout_ms: 2000 } }"#,
    )
    .unwrap();
    let intruder_opened = peer(&ep, Some(&bad)).open().is_ok();

    let p0 = vessel0
        .declare_publisher(keys::key(0, Topic::Cmd))
        .wait()
        .unwrap();
    let p1 = vessel1
        .declare_publisher(keys::key(1, Topic::Cmd))
        .wait()
        .unwrap();
    let impostor = vessel1
        .declare_publisher(keys::key(0, Topic::Cmd))
        .wait()
        .unwrap();
    let mission_impostor = vessel1
        .declare_publisher(keys::key(0, Topic::Mission))
        .wait()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut n = 0u64;
    // Publish until each legitimate stream has delivered 50 commands.
    while (seen.legit[0].load(Ordering::Relaxed) < 50 || seen.legit[1].load(Ordering::Relaxed) < 50)
        && Instant::now() < deadline
    {
        let mut legit = forged(0, 0);
        Command {
            seq: n + 1,
            ..Command::decode(&legit).unwrap()
        }
        .encode(&mut legit)
        .unwrap();
        p0.put(legit.clone()).wait().unwrap();
        let mut l1 = legit.clone();
        Command {
            vessel_id: 1,
            ..Command::decode(&legit).unwrap()
        }
        .encode(&mut l1)
        .unwrap();
        p1.put(l1).wait().unwrap();
        impostor.put(forged(0, n)).wait().unwrap();
        mission_impostor.put(forged_mission(0)).wait().unwrap();
        n += 1;
        std::thread::sleep(Duration::from_millis(2));
    }
    // Let anything in flight land.
    std::thread::sleep(Duration::from_millis(300));
    let _ = std::fs::remove_dir_all(&dir);
    (seen, intruder_opened)
}

#[test]
fn the_access_list_drops_an_impostors_commands_and_refuses_bad_credentials() {
    let (seen, intruder) = exchange(true);
    assert!(
        seen.legit[0].load(Ordering::Relaxed) >= 50,
        "vessel 0's own commands arrive"
    );
    assert!(
        seen.legit[1].load(Ordering::Relaxed) >= 50,
        "vessel 1's own commands arrive"
    );
    assert_eq!(
        seen.forged[0].load(Ordering::Relaxed),
        0,
        "vessel 1 published on vessel 0's key: nothing may arrive"
    );
    assert!(!intruder, "a wrong password must not get a session");
    assert_eq!(
        seen.missions.load(Ordering::Relaxed),
        0,
        "vessel 1 published a mission for vessel 0: it may not pass the simulator"
    );

    // The control: on an open network the same impostor's commands do arrive.
    let (open, _) = exchange(false);
    assert!(open.legit[0].load(Ordering::Relaxed) >= 50);
    assert!(
        open.forged[0].load(Ordering::Relaxed) > 0,
        "without the access list the impostor reaches the node"
    );
    assert!(
        open.missions.load(Ordering::Relaxed) > 0,
        "without the access list the impostor's missions reach the simulator"
    );
}

/// Counts the commands the simulator node hands to its observer, forged or not, and
/// holds the run until the impostor is provably linked and flooding.
struct Watch {
    forged: Arc<AtomicU64>,
    legit: Arc<AtomicU64>,
    /// The impostor's own status (which the access list lets through) has arrived: its
    /// link to the simulator is up.
    linked: Arc<AtomicBool>,
    published: Arc<AtomicU64>,
    ticks: u64,
    last: u64,
}

impl Observer for Watch {
    fn mission(&mut self, _: u32, _: u64, _: &[u8]) {}
    fn sensor(&mut self, _: u32, _: u64, _: &[u8]) {}
    fn command(&mut self, _: u32, _: u64, bytes: &[u8]) {
        if let Ok(c) = Command::decode(bytes) {
            let n = if c.seq >= FORGED {
                &self.forged
            } else {
                &self.legit
            };
            n.fetch_add(1, Ordering::Relaxed);
        }
    }
    fn status(&mut self, _: u32, _: u64, bytes: &[u8]) {
        if Status::decode(bytes).is_ok_and(|s| s.seq >= FORGED) {
            self.linked.store(true, Ordering::Relaxed);
        }
    }
    fn world(&mut self, _: u64, _: &portpilot_sim::world::World) {
        self.ticks += 1;
        let wait = |ok: &dyn Fn() -> bool, secs: u64| {
            let end = Instant::now() + Duration::from_secs(secs);
            while !ok() && Instant::now() < end {
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        if self.ticks <= 20 {
            // At least five forged commands over the proven link between consecutive
            // ticks (the first wait covers the impostor's link coming up). The
            // autopilots' watchdogs are off in lockstep, so holding the tick here
            // changes nothing in the run.
            let last = self.last;
            let secs = if self.ticks == 1 { 30 } else { 5 };
            wait(&|| self.published.load(Ordering::Relaxed) >= last + 5, secs);
            self.last = self.published.load(Ordering::Relaxed);
        }
    }
}

#[test]
fn a_secured_sil_run_is_untouched_by_an_impostor_flooding_commands() {
    let policy = root().join("policies/default.safetensors");
    let st = portpilot_sim::stage::by_name("2a").unwrap();
    assert_eq!(st.usvs, 2);
    let map = Arc::new(portpilot_sim::map::builtin(&st.map).unwrap());
    let (episodes, seed) = (4, 5);
    let cfg = NodeConfig {
        source: WorldSource::Stage(st, map),
        episodes,
        seed,
        world: WorldConfig::default(),
        clock: Clock::Lockstep {
            timeout: Duration::from_secs(10),
        },
        faults: FaultPlan::default(),
        max_ticks: None,
    };
    let dir = tmp("sil");
    let sec = Security::generate(&dir, 2).unwrap();
    let port = free_loopback_port().unwrap();
    let ep = format!("tcp/127.0.0.1:{port}");
    let exe = std::env::current_exe().unwrap();
    let onboard = exe
        .parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("portpilot-onboard");
    assert!(onboard.exists(), "{} is missing", onboard.display());
    let fleet = Fleet {
        onboard,
        policy: policy.clone(),
        schedule: "frame".into(),
        no_shield: false,
        extra_args: vec![],
        start_timeout: Duration::from_secs(60),
        security: Some(sec.clone()),
        echo: false,
        status_every: 1,
        low_latency: true,
        realtime: None,
        share_weights: true,
    };

    // The impostor: vessel 1's valid credentials, forging vessel 0's commands at up to 2 kHz
    // for the whole run. It counts what it forges only once its link is proven up, by
    // vessel 1's sensor frames (which the access list lets it read) reaching it.
    let stop = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let imp = {
        let (stop, published) = (Arc::clone(&stop), Arc::clone(&published));
        let cfg = peer(&ep, Some(&sec.vessel_config(1)));
        std::thread::spawn(move || {
            let s = cfg.open().unwrap();
            let up = Arc::new(AtomicBool::new(false));
            let up2 = Arc::clone(&up);
            let _sensors = s
                .declare_subscriber(keys::key(1, Topic::Sensors))
                .callback(move |_| up2.store(true, Ordering::Relaxed))
                .wait()
                .unwrap();
            let p = s
                .declare_publisher(keys::key(0, Topic::Cmd))
                .wait()
                .unwrap();
            let st = s
                .declare_publisher(keys::key(1, Topic::Status))
                .wait()
                .unwrap();
            // Missions for both vessels, its own included: only the simulator may give one.
            let missions = [0, 1].map(|v| {
                s.declare_publisher(keys::key(v, Topic::Mission))
                    .wait()
                    .unwrap()
            });
            let mut mark = vec![0u8; Status::WIRE_LEN];
            Status {
                vessel_id: 1,
                seq: FORGED,
                ..Status::default()
            }
            .encode(&mut mark)
            .unwrap();
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) {
                p.put(forged(0, n)).wait().unwrap();
                st.put(mark.clone()).wait().unwrap();
                for (v, m) in missions.iter().enumerate() {
                    m.put(forged_mission(v as u32)).wait().unwrap();
                }
                if up.load(Ordering::Relaxed) {
                    published.fetch_add(1, Ordering::Relaxed);
                }
                n += 1;
                std::thread::sleep(Duration::from_micros(500));
            }
        })
    };
    let (forged_seen, legit_seen) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let linked = Arc::new(AtomicBool::new(false));
    let mut watch = Watch {
        forged: Arc::clone(&forged_seen),
        legit: Arc::clone(&legit_seen),
        linked: Arc::clone(&linked),
        published: Arc::clone(&published),
        ticks: 0,
        last: 0,
    };
    let report = sil::run(
        &cfg,
        &fleet,
        Some(NetConfig::loopback_peer(Some(ep), vec![])),
        Some(&mut watch as &mut dyn Observer),
    );
    stop.store(true, Ordering::Relaxed);
    imp.join().unwrap();
    let report = report.unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(report.crashed.is_empty(), "crashed: {:?}", report.crashed);
    assert!(
        linked.load(Ordering::Relaxed),
        "the impostor's link to the simulator was up"
    );
    assert!(
        published.load(Ordering::Relaxed) >= 100,
        "the impostor flooded over its proven link during the run"
    );
    assert!(
        legit_seen.load(Ordering::Relaxed) > 100,
        "the autopilots' commands arrived"
    );
    assert_eq!(
        forged_seen.load(Ordering::Relaxed),
        0,
        "no forged command reached the node"
    );
    assert_eq!(report.run.refused_commands, 0);
    assert_eq!(report.run.lockstep_timeouts, 0);
    // Every autopilot took exactly the simulator's missions, one per episode, and never
    // saw a forged one (it would have been accepted: its issue is above theirs).
    for (v, st) in &report.run.statuses {
        assert_eq!(st.missions_refused, 0, "vessel {v}");
        assert_eq!(st.frames_foreign_mission, 0, "vessel {v}");
    }
    assert_eq!(report.run.missions_sent, report.run.episodes.len() as u64);

    // The run is exactly the in-process autopilot's on the same episodes.
    let bytes = std::fs::read(&policy).unwrap();
    let (reference, ref_eps) = evaluate_pilot(
        |n| OnboardPilot::new(&bytes, n, 2, true),
        &Source::Stage(st),
        episodes,
        seed,
        2,
        &WorldConfig::default(),
    )
    .unwrap();
    assert_eq!(report.run.summary, reference);
    assert_eq!(report.run.episodes, ref_eps);
}
