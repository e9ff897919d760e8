//! The `portpilot-onboard` binary over zenoh: a test peer listens on a free loopback
//! port, the autopilot process connects to it, declares its liveliness token, answers
//! every sensor frame with a command (frame schedule) or ticks on its own deadlines
//! (deadline schedule), publishes its status, counts a corrupted frame, and on SIGTERM
//! withdraws its token and exits cleanly with its final counters. The test peer is the
//! mission authority: it answers the autopilot's start-up query for its mission, and
//! puts missions. `check` and `bench` are exercised too.
#![cfg(feature = "node")]

mod common;

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command as Process, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::open_water;
use portpilot_onboard::node::{NetConfig, free_loopback_port};
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{
    Command, Mission, Mode, SensorFrame, Status, TICK_PERIOD_NS, WireMessage,
};
use zenoh::Wait;

const BIN: &str = env!("CARGO_BIN_EXE_portpilot-onboard");

fn policy() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../policies/default.safetensors")
}

fn wait_for(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ok() {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn frame(vessel: u32, seq: u64) -> Vec<u8> {
    let mut f: SensorFrame = open_water(seq, 1.5);
    f.vessel_id = vessel;
    let mut b = vec![0u8; SensorFrame::WIRE_LEN];
    f.encode(&mut b).unwrap();
    b
}

/// Mission 0 (the frames' number) for `vessel`, under `issue`.
fn mission(vessel: u32, number: u32, issue: u64) -> Vec<u8> {
    let mut b = vec![0u8; Mission::WIRE_LEN];
    Mission::direct(vessel, issue, number, 0.0, 400.0)
        .encode(&mut b)
        .unwrap();
    b
}

struct Peer {
    session: zenoh::Session,
    cmds: Arc<Mutex<Vec<Command>>>,
    statuses: Arc<Mutex<Vec<Status>>>,
    alive: Arc<Mutex<Vec<bool>>>,
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
    _queryable: zenoh::query::Queryable<()>,
    endpoint: String,
}

fn peer(vessel: u32) -> Peer {
    let (session, endpoint) =
        NetConfig::open_on_free_loopback_port(|ep| NetConfig::loopback_peer(Some(ep), vec![]))
            .unwrap();
    let cmds = Arc::new(Mutex::new(Vec::new()));
    let statuses = Arc::new(Mutex::new(Vec::new()));
    let alive = Arc::new(Mutex::new(Vec::new()));
    let c = Arc::clone(&cmds);
    let s = Arc::clone(&statuses);
    let a = Arc::clone(&alive);
    let subs = vec![
        session
            .declare_subscriber(keys::key(vessel, Topic::Cmd))
            .callback(move |x| {
                let cmd = Command::decode(&x.payload().to_bytes()).unwrap();
                c.lock().unwrap().push(cmd);
            })
            .wait()
            .unwrap(),
        session
            .declare_subscriber(keys::key(vessel, Topic::Status))
            .callback(move |x| {
                let st = Status::decode(&x.payload().to_bytes()).unwrap();
                s.lock().unwrap().push(st);
            })
            .wait()
            .unwrap(),
        session
            .liveliness()
            .declare_subscriber(keys::key(vessel, Topic::Alive))
            .history(true)
            .callback(move |x| {
                a.lock()
                    .unwrap()
                    .push(x.kind() == zenoh::sample::SampleKind::Put);
            })
            .wait()
            .unwrap(),
    ];
    // The mission authority's answer to the autopilot's start-up query.
    let answer = mission(vessel, 0, 1);
    let queryable = session
        .declare_queryable(keys::key(vessel, Topic::Mission))
        .callback(move |q| {
            q.reply(keys::key(vessel, Topic::Mission), answer.clone())
                .wait()
                .unwrap();
        })
        .wait()
        .unwrap();
    Peer {
        session,
        cmds,
        statuses,
        alive,
        _subs: subs,
        _queryable: queryable,
        endpoint,
    }
}

fn spawn(p: &Peer, vessel: u32, extra: &[&str]) -> std::process::Child {
    Process::new(BIN)
        .args([
            "run",
            "--vessel",
            &vessel.to_string(),
            "--connect",
            &p.endpoint,
        ])
        .arg("--policy")
        .arg(policy())
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn sigterm_and_collect(mut child: std::process::Child) -> serde_json::Value {
    let ok = Process::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "exit {status}: {err}");
    serde_json::from_str(out.lines().last().unwrap()).unwrap()
}

#[test]
fn frame_schedule_answers_every_frame_and_stops_cleanly_on_sigterm() {
    let vessel = 3;
    let p = peer(vessel);
    let child = spawn(&p, vessel, &["--schedule", "frame"]);
    let alive = Arc::clone(&p.alive);
    wait_for("the liveliness token", Duration::from_secs(30), || {
        alive.lock().unwrap().last() == Some(&true)
    });
    let publisher = p
        .session
        .declare_publisher(keys::key(vessel, Topic::Sensors))
        .wait()
        .unwrap();
    let n = 40u64;
    for seq in 1..=n {
        let mut b = frame(vessel, seq);
        if seq == 20 {
            b[100] ^= 0x08; // one corrupted frame: counted, held over
        }
        publisher.put(b).wait().unwrap();
        let cmds = Arc::clone(&p.cmds);
        wait_for("the answer", Duration::from_secs(10), || {
            cmds.lock().unwrap().len() as u64 >= seq
        });
    }
    let cmds = p.cmds.lock().unwrap().clone();
    assert_eq!(cmds.len() as u64, n, "one command per frame");
    for (k, c) in cmds.iter().enumerate() {
        assert_eq!(c.vessel_id, vessel);
        assert_eq!(c.seq, k as u64 + 1);
        assert!(c.yaw_rate.is_finite() && c.surge_speed.is_finite());
        assert_ne!(c.mode, Mode::Failsafe, "tick {k}: {c:?}");
    }
    // The frame clock: each command is stamped with its frame's source stamp.
    assert_eq!(cmds[0].stamp_ns, TICK_PERIOD_NS);
    assert_eq!(cmds[18].sensor_seq, 19);
    assert_eq!(cmds[19].sensor_seq, 19, "the corrupted frame is held over");
    let statuses = Arc::clone(&p.statuses);
    wait_for("statuses", Duration::from_secs(5), || {
        statuses.lock().unwrap().len() as u64 >= n
    });
    let last = *p.statuses.lock().unwrap().last().unwrap();
    assert_eq!((last.frames_crc, last.frames_ok), (1, n - 1));

    let fin = sigterm_and_collect(child);
    assert_eq!(fin["ticks"], n);
    assert_eq!(fin["frames_crc"], 1);
    assert_eq!(fin["frames_received"], n);
    assert_eq!(fin["publish_errors"], 0);
    // The mission came as the answer to the start-up query, before the first frame.
    assert_eq!(fin["missions_accepted"], 1, "{fin}");
    assert_eq!(fin["frames_foreign_mission"], 0, "{fin}");
    let alive = Arc::clone(&p.alive);
    wait_for("the token's withdrawal", Duration::from_secs(10), || {
        alive.lock().unwrap().last() == Some(&false)
    });
}

#[test]
fn deadline_schedule_ticks_on_its_own_and_goes_stale_without_frames() {
    let vessel = 0;
    let p = peer(vessel);
    let child = spawn(&p, vessel, &["--schedule", "deadline", "--tick-ms", "500"]);
    let alive = Arc::clone(&p.alive);
    wait_for("the liveliness token", Duration::from_secs(30), || {
        alive.lock().unwrap().last() == Some(&true)
    });
    let publisher = p
        .session
        .declare_publisher(keys::key(vessel, Topic::Sensors))
        .wait()
        .unwrap();
    let missions = p
        .session
        .declare_publisher(keys::key(vessel, Topic::Mission))
        .wait()
        .unwrap();
    // Frames for 3 s at 4 Hz (faster than the tick: only the latest is used). Half-way,
    // the mission authority orders mission 1, whose frames restart at seq 1; the
    // frames of mission 0 still sent after that are dropped as foreign.
    let t0 = Instant::now();
    let mut seq = 0;
    let mut changed = false;
    while t0.elapsed() < Duration::from_secs(3) {
        seq += 1;
        if !changed && t0.elapsed() >= Duration::from_millis(1500) {
            missions.put(mission(vessel, 1, 2)).wait().unwrap();
            changed = true;
            // One frame of the old voyage in flight.
            publisher.put(frame(vessel, seq)).wait().unwrap();
            seq = 1;
        }
        let mut f: SensorFrame = open_water(seq, 1.5);
        f.vessel_id = vessel;
        f.mission = u32::from(changed);
        let mut b = vec![0u8; SensorFrame::WIRE_LEN];
        f.encode(&mut b).unwrap();
        publisher.put(b).wait().unwrap();
        std::thread::sleep(Duration::from_millis(250));
    }
    // Then silence: the autopilot keeps ticking and goes stale.
    std::thread::sleep(Duration::from_millis(2500));
    let fin = sigterm_and_collect(child);
    let cmds = p.cmds.lock().unwrap().clone();
    let ticks = fin["ticks"].as_u64().unwrap();
    assert!(ticks >= 9, "{fin}");
    assert!(
        cmds.len() as u64 >= ticks - 1,
        "{} commands, {ticks} ticks",
        cmds.len()
    );
    assert!(
        cmds.iter()
            .any(|c| c.mode == Mode::Autonomous || c.mode == Mode::ShieldOverride)
    );
    let last = cmds.last().unwrap();
    assert_eq!(last.mode, Mode::Failsafe, "stale after the frames stopped");
    assert_eq!(fin["stale_events"], 1, "{fin}");
    assert_eq!(fin["overruns"], 0, "{fin}");
    assert_eq!(fin["missions_accepted"], 2, "{fin}");
    assert_eq!(fin["missions_refused"], 0, "{fin}");
    assert!(
        fin["frames_foreign_mission"].as_u64().unwrap() <= 1,
        "{fin}"
    );
    // Deadlines are absolute: tick k is stamped near k * 500 ms of the autopilot clock.
    for w in cmds.windows(2) {
        let dt = w[1].stamp_ns - w[0].stamp_ns;
        assert!(
            (300_000_000..700_000_000).contains(&dt),
            "ticks {} ms apart",
            dt / 1_000_000
        );
    }
}

#[test]
fn check_refuses_a_bad_policy_and_bench_reports_zero_allocations() {
    let out = Process::new(BIN)
        .args(["check", "--policy"])
        .arg(policy())
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], true);
    let bad = std::env::temp_dir().join(format!("pp-bad-{}.safetensors", std::process::id()));
    let mut bytes = std::fs::read(policy()).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&bad, &bytes).unwrap();
    let out = Process::new(BIN)
        .args(["check", "--policy"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("refused"), "{err}");
    let out = Process::new(BIN)
        .args(["run", "--vessel", "0", "--policy"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "run refuses to start on a bad policy"
    );
    let _ = std::fs::remove_file(&bad);
    let out = Process::new(BIN)
        .args(["bench", "--ticks", "3000", "--json", "--policy"])
        .arg(policy())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["allocations"], 0, "{v}");
    for k in ["p50_us", "p99_us", "p999_us", "max_us"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}: {v}");
    }
}

#[test]
fn a_python_zenoh_peer_sends_frames_and_receives_commands() {
    let have = Process::new("python3")
        .args(["-c", "import zenoh"])
        .status()
        .is_ok_and(|s| s.success());
    if !have {
        let forced = [
            "PORTPILOT_REQUIRE_PYTHON_ZENOH",
            "PORTPILOT_REQUIRE_INTEROP",
        ]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty() && x != "0"));
        assert!(
            !forced,
            "python3 with the PyPI eclipse-zenoh package is required here"
        );
        // Past libtest's output capture, so `cargo test` shows it.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED a_python_zenoh_peer_sends_frames_and_receives_commands: pip install \
             eclipse-zenoh==1.10.* (set PORTPILOT_REQUIRE_PYTHON_ZENOH=1 to make this a failure)"
        );
        return;
    }
    let vessel = 5;
    let n = 10u64;
    let path = std::env::temp_dir().join(format!("pp-frames-{}.bin", std::process::id()));
    let mut all = Vec::new();
    for seq in 1..=n {
        all.extend(frame(vessel, seq));
    }
    std::fs::write(&path, &all).unwrap();
    let mission_path = std::env::temp_dir().join(format!("pp-mission-{}.bin", std::process::id()));
    std::fs::write(&mission_path, mission(vessel, 0, 1)).unwrap();
    let port = free_loopback_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let child = Process::new(BIN)
        .args([
            "run",
            "--vessel",
            &vessel.to_string(),
            "--listen",
            &endpoint,
        ])
        .args(["--schedule", "frame", "--policy"])
        .arg(policy())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/py/zenoh_peer.py");
    let out = Process::new("python3")
        .arg(&script)
        .args([&endpoint, &vessel.to_string()])
        .arg(&path)
        .arg(SensorFrame::WIRE_LEN.to_string())
        .arg(&mission_path)
        .output()
        .unwrap();
    let fin = sigterm_and_collect(child);
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&mission_path);
    assert!(
        out.status.success(),
        "zenoh_peer.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cmds: Vec<Command> = v["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| {
            let hex = h.as_str().unwrap();
            let bytes: Vec<u8> = (0..hex.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                .collect();
            Command::decode(&bytes).unwrap()
        })
        .collect();
    assert!(cmds.len() as u64 >= n, "{v}");
    assert!(
        cmds.iter()
            .all(|c| c.vessel_id == vessel && c.mode != Mode::Failsafe)
    );
    assert_eq!(
        cmds.last().unwrap().sensor_seq,
        n,
        "the last frame was answered"
    );
    assert_eq!(fin["frames_ok"], n, "{fin}");
    assert!(fin["missions_accepted"].as_u64().unwrap() >= 1, "{fin}");
    assert_eq!(fin["missions_refused"], 0, "{fin}");
}

/// Issue 19, item 7: `run --password` put the password on the command line, where every
/// user of the computer reads it (`ps`, `/proc/<pid>/cmdline`). The option is gone; the
/// password comes from a file or the environment, and an authenticated link still
/// comes up with it.
#[test]
fn the_zenoh_password_never_appears_on_the_command_line() {
    let refused = Process::new(BIN)
        .args(["run", "--vessel", "0", "--policy", "p", "--user", "vessel0"])
        .args(["--password", "s3cret"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--password"));
    let missing = Process::new(BIN)
        .args(["run", "--vessel", "0", "--user", "vessel0"])
        .arg("--policy")
        .arg(policy())
        .args(["--connect", "tcp/127.0.0.1:9"])
        .env_remove("PORTPILOT_ZENOH_PASSWORD")
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(
        String::from_utf8_lossy(&missing.stderr).contains("PORTPILOT_ZENOH_PASSWORD"),
        "{}",
        String::from_utf8_lossy(&missing.stderr)
    );

    // A listener that authenticates against a dictionary.
    let dir = std::env::temp_dir().join(format!("pp-node-pw-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let secret = "e3b0c44298fc1c149afbf4c8996fb924";
    let dict = dir.join("dictionary.txt");
    std::fs::write(&dict, format!("vessel4:{secret}\n")).unwrap();
    let pw_file = dir.join("password");
    std::fs::write(&pw_file, format!("{secret}\n")).unwrap();
    let (session, endpoint) = NetConfig::open_on_free_loopback_port(|ep| NetConfig {
        credentials_file: Some(dict.clone()),
        ..NetConfig::loopback_peer(Some(ep), vec![])
    })
    .unwrap();
    let alive = Arc::new(Mutex::new(false));
    let a = Arc::clone(&alive);
    let _sub = session
        .liveliness()
        .declare_subscriber(keys::key(4, Topic::Alive))
        .history(true)
        .callback(move |x| *a.lock().unwrap() = x.kind() == zenoh::sample::SampleKind::Put)
        .wait()
        .unwrap();
    for (how, file) in [("file", Some(&pw_file)), ("environment", None)] {
        let mut c = Process::new(BIN);
        c.args([
            "run",
            "--vessel",
            "4",
            "--connect",
            &endpoint,
            "--user",
            "vessel4",
        ])
        .arg("--policy")
        .arg(policy())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        match file {
            Some(f) => {
                c.arg("--password-file").arg(f);
                c.env_remove("PORTPILOT_ZENOH_PASSWORD");
            }
            None => {
                c.env("PORTPILOT_ZENOH_PASSWORD", secret);
            }
        }
        let child = c.spawn().unwrap();
        let a = Arc::clone(&alive);
        wait_for(
            &format!("the authenticated link ({how})"),
            Duration::from_secs(30),
            || *a.lock().unwrap(),
        );
        let cmdline = std::fs::read(format!("/proc/{}/cmdline", child.id())).unwrap();
        assert!(
            !String::from_utf8_lossy(&cmdline).contains(secret),
            "{how}: the password is on the command line"
        );
        sigterm_and_collect(child);
        let a = Arc::clone(&alive);
        wait_for("the token withdrawn", Duration::from_secs(10), || {
            !*a.lock().unwrap()
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
}
