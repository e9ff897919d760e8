//! Software-in-the-loop end to end: the simulator node in lockstep on stage 3 (Rotterdam,
//! 4 USVs) against four real `portpilot-onboard` processes over loopback zenoh, recorded
//! to MCAP. Its metrics must equal `portpilot-trainer eval --onboard` (the same
//! autopilot in process, the same episodes) exactly; the recording must replay
//! byte-identically and pass the independent PyPI `mcap` reader with the expected
//! channels, schemas and message counts.
//!
//! Needs the `portpilot-onboard` binary built next to this test's executable, as
//! `cargo test --workspace` does.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use portpilot_hil::faults::FaultPlan;
use portpilot_hil::recording::SilRecorder;
use portpilot_hil::replay::replay;
use portpilot_hil::sil::{self, Fleet};
use portpilot_hil::simnode::{Clock, NodeConfig, Observer, WorldSource};
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::eval::{OnboardPilot, Source, evaluate_pilot};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn onboard_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap();
    let bin = dir.join("portpilot-onboard");
    assert!(
        bin.exists(),
        "{} is missing: build it with `cargo build -p portpilot-onboard` (cargo test --workspace does)",
        bin.display()
    );
    bin
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-sil-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn stage3() -> (&'static portpilot_sim::stage::Stage, WorldSource) {
    let st = portpilot_sim::stage::by_name("3").unwrap();
    let map = Arc::new(portpilot_sim::map::builtin(&st.map).unwrap());
    (st, WorldSource::Stage(st, map))
}

fn fleet(policy: &Path) -> Fleet {
    Fleet {
        onboard: onboard_bin(),
        policy: policy.to_path_buf(),
        schedule: "frame".into(),
        no_shield: false,
        extra_args: vec![],
        start_timeout: Duration::from_secs(60),
        security: None,
        echo: false,
        status_every: 1,
        low_latency: true,
        realtime: None,
        share_weights: true,
    }
}

/// Passes everything on to the recorder, and holds the simulator for longer than the
/// stale timeout (three tick periods) once, as a loaded machine may: in lockstep only the
/// simulator's frames advance time, so the run must not change.
struct Stall<'a> {
    inner: &'a mut SilRecorder,
    ticks: u64,
}

impl Observer for Stall<'_> {
    fn mission(&mut self, v: u32, t_ns: u64, b: &[u8]) {
        self.inner.mission(v, t_ns, b);
    }
    fn sensor(&mut self, v: u32, t_ns: u64, b: &[u8]) {
        self.inner.sensor(v, t_ns, b);
    }
    fn command(&mut self, v: u32, t_ns: u64, b: &[u8]) {
        self.inner.command(v, t_ns, b);
    }
    fn status(&mut self, v: u32, t_ns: u64, b: &[u8]) {
        self.inner.status(v, t_ns, b);
    }
    fn world(&mut self, t_ns: u64, w: &portpilot_sim::world::World) {
        self.inner.world(t_ns, w);
        self.ticks += 1;
        if self.ticks == 40 {
            std::thread::sleep(Duration::from_nanos(4 * portpilot_protocol::TICK_PERIOD_NS));
        }
    }
}

#[test]
fn lockstep_sil_equals_in_process_eval_replays_identically_and_reads_back() {
    let policy = root().join("policies/default.safetensors");
    let (st, src) = stage3();
    assert_eq!(st.usvs, 4);
    let episodes = 8;
    let seed = 11;
    let cfg = NodeConfig {
        source: src,
        episodes,
        seed,
        world: WorldConfig::default(),
        clock: Clock::Lockstep {
            timeout: Duration::from_secs(10),
        },
        faults: FaultPlan::default(),
        max_ticks: None,
    };
    let path = tmp("lockstep.mcap");
    let mut rec = SilRecorder::create(&path, &cfg).unwrap();
    let mut stall = Stall {
        inner: &mut rec,
        ticks: 0,
    };
    let report = sil::run(
        &cfg,
        &fleet(&policy),
        None,
        Some(&mut stall as &mut dyn Observer),
    )
    .unwrap();
    let written = rec.finish().unwrap();
    assert!(report.crashed.is_empty(), "crashed: {:?}", report.crashed);
    assert_eq!(report.run.lockstep_timeouts, 0, "every frame was answered");
    assert_eq!(report.run.refused_commands, 0);
    assert_eq!(report.run.non_finite_commands, 0);

    // The same autopilot in process, the same episodes: the same metrics, exactly.
    let bytes = std::fs::read(&policy).unwrap();
    let (reference, ref_eps) = evaluate_pilot(
        |n| OnboardPilot::new(&bytes, n, 4, true),
        &Source::Stage(st),
        episodes,
        seed,
        2,
        &WorldConfig::default(),
    )
    .unwrap();
    assert_eq!(report.run.episodes.len(), ref_eps.len());
    assert_eq!(report.run.summary, reference);
    assert_eq!(report.run.episodes, ref_eps);
    assert!(reference.episodes >= 8);

    // Every autopilot ran clean: one tick per frame, no failsafe, and every episode's
    // mission (sent by the node before the episode's first frame) taken in time.
    let sent = report.run.missions_sent;
    assert_eq!(
        sent,
        report.run.episodes.len() as u64,
        "a mission per USV-episode"
    );
    for (v, a) in report.autopilots.iter().enumerate() {
        assert_eq!(a["frames_crc"], 0, "vessel {v}: {a}");
        assert_eq!(a["failsafe_ticks"], 0, "vessel {v}: {a}");
        assert_eq!(a["frames_missed"], 0, "vessel {v}: {a}");
        assert_eq!(a["ticks"], a["frames_ok"], "vessel {v}: {a}");
        assert_eq!(a["missions_accepted"], sent / 4, "vessel {v}: {a}");
        assert_eq!(a["missions_refused"], 0, "vessel {v}: {a}");
        assert_eq!(a["frames_foreign_mission"], 0, "vessel {v}: {a}");
    }

    // record(A) == replay(A), the missions fed in their recorded place.
    let r = replay(&path, &policy, true).unwrap();
    assert!(r.complete);
    assert_eq!(r.vessels, 4);
    assert_eq!(r.missions, sent, "{r:?}");
    assert!(r.commands > 1000, "{r:?}");
    assert_eq!(r.mismatches, 0, "{r:?}");

    // The independent reader: channels, schemas, counts.
    let script = root().join("hil/tests/read_mcap.py");
    let have = std::process::Command::new("python3")
        .args(["-c", "import mcap"])
        .status()
        .is_ok_and(|s| s.success());
    if !have {
        let forced = ["PORTPILOT_REQUIRE_PYTHON_MCAP", "PORTPILOT_REQUIRE_INTEROP"]
            .iter()
            .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty() && x != "0"));
        assert!(
            !forced,
            "python3 with the PyPI mcap package is required here"
        );
        // Past libtest's output capture, so `cargo test` shows it.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED the PyPI mcap check of the SIL recording: pip install mcap==1.* \
             (set PORTPILOT_REQUIRE_PYTHON_MCAP=1 to make this a failure)"
        );
        return;
    }
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_mcap.py failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let channels = v["channels"].as_array().unwrap();
    let count = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .map_or(0, |c| c["count"].as_u64().unwrap())
    };
    for vessel in 0..4 {
        let s = format!("portpilot/{vessel}/sensors");
        let c = format!("portpilot/{vessel}/cmd");
        assert_eq!(count(&s), written.count(&s), "{s}");
        assert_eq!(count(&c), written.count(&c), "{c}");
        assert_eq!(count(&s), count(&c), "one command per frame in lockstep");
        assert!(count(&s) > 100);
        let m = format!("portpilot/{vessel}/mission");
        assert_eq!(count(&m), written.count(&m), "{m}");
        assert_eq!(count(&m), sent / 4, "{m}");
        let radar = channels.iter().find(|ch| {
            ch["schema_name"] == "foxglove.LaserScan"
                && ch["topic"]
                    .as_str()
                    .is_some_and(|t| t.contains(&format!("vessel_{vessel}")))
        });
        assert!(radar.is_some(), "vessel {vessel} has a LaserScan channel");
    }
    for schema in [
        "foxglove.SceneUpdate",
        "foxglove.FrameTransform",
        "foxglove.LocationFix",
        "foxglove.LaserScan",
        "foxglove.Log",
    ] {
        assert!(
            channels.iter().any(|c| c["schema_name"] == schema),
            "no {schema} channel"
        );
    }
    assert_eq!(v["errors"].as_array().map_or(0, Vec::len), 0, "{v}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn injected_faults_are_survived_or_counted_by_the_onboard_exactly() {
    let policy = root().join("policies/default.safetensors");
    let (_, src) = stage3();
    // One kind of fault per vessel, so each autopilot's counters can be checked against
    // the injector's counts.
    let plan = FaultPlan::from_toml(
        r#"
seed = 4
[[fault]]
kind = "reorder"
window = [40, 41]
vessels = [0]
[[fault]]
kind = "duplicate"
rate = 0.03
vessels = [0]
[[fault]]
kind = "freeze"
window = [60, 64]
vessels = [1]
[[fault]]
kind = "corrupt"
rate = 0.03
vessels = [1]
[[fault]]
kind = "drop"
rate = 0.03
vessels = [2]
[[partition]]
vessel = 3
from_tick = 30
ticks = 8
"#,
    )
    .unwrap();
    let cfg = NodeConfig {
        source: src,
        episodes: 4,
        seed: 5,
        world: WorldConfig::default(),
        clock: Clock::Lockstep {
            timeout: Duration::from_secs(10),
        },
        faults: plan,
        max_ticks: None,
    };
    let report = sil::run(&cfg, &fleet(&policy), None, None).unwrap();
    let inj = report.run.injected;
    assert!(report.crashed.is_empty(), "crashed: {:?}", report.crashed);
    assert_eq!(report.run.non_finite_commands, 0);
    assert_eq!(report.run.lockstep_timeouts, 0);
    assert!(
        inj.duplicate > 0 && inj.corrupt > 0 && inj.drop > 0,
        "{inj:?}"
    );
    assert_eq!(
        (inj.reorder, inj.freeze, inj.partitioned),
        (1, 3, 8),
        "{inj:?}"
    );
    let ap = |v: usize, k: &str| report.autopilots[v][k].as_u64().unwrap();
    // Vessel 0: a reordered pair shows as one gap and one late frame; duplicates as
    // repeats. Neither is a fault.
    assert_eq!(ap(0, "frames_out_of_order"), inj.reorder + inj.duplicate);
    assert_eq!(ap(0, "frames_missed"), inj.reorder);
    assert_eq!(ap(0, "stale_events") + ap(0, "stuck_events"), 0);
    // Vessel 1: every corrupted frame fails its CRC (and leaves a gap, unless it was
    // its voyage's last); the freeze repeats one frame three times (stuck) and hides
    // the three it replaced.
    assert_eq!(ap(1, "frames_crc"), inj.corrupt);
    assert_eq!(ap(1, "stuck_events"), 1);
    assert_eq!(ap(1, "frames_out_of_order"), inj.freeze);
    let missed = ap(1, "frames_missed");
    assert!(
        missed <= inj.freeze + inj.corrupt && missed + 4 >= inj.freeze + inj.corrupt,
        "{missed} missed, {inj:?}"
    );
    // Vessel 2: every drop that a later frame of the same voyage reveals is a gap.
    assert_eq!(ap(2, "frames_missed"), inj.drop_observable);
    // Vessel 3: the partition is a gap of its length.
    assert_eq!(ap(3, "frames_missed"), inj.partitioned_observable);
    assert_eq!(inj.partitioned_observable, 8);
    for v in 0..4 {
        assert_eq!(ap(v, "policy_non_finite"), 0);
    }
    assert!(report.run.summary.episodes >= 4);
}
