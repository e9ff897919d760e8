//! Real kills, not simulated ones: `portpilot-trainer train` SIGKILLed at random moments
//! and resumed, over and over, reaches the uninterrupted run's result bit for bit; and a
//! `portpilot-hil sil --record` process SIGKILLed mid-run leaves a recording whose every
//! complete chunk the independent PyPI `mcap` reader reads, and no orphaned autopilot.
//!
//! Needs the `portpilot-trainer`, `portpilot-hil` and `portpilot-onboard` binaries built
//! next to this test's executable, as `cargo test --workspace` does. The long campaign is
//! `--ignored` (`PORTPILOT_KILLS` sets its kill count, default 100).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use portpilot_protocol::policy::{Expect, Policy};

fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap();
    let b = dir.join(name);
    assert!(
        b.exists(),
        "{} is missing: build it with `cargo build --workspace` (cargo test --workspace does)",
        b.display()
    );
    b
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-kill-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// SplitMix64, for the kill moments (seeded: a failing campaign can be rerun).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A small curriculum run: every stage of the curriculum in turn (tiny episode budgets),
/// a checkpoint after every update.
fn config(dir: &Path, updates: u64) -> PathBuf {
    let path = dir.join("config.toml");
    std::fs::write(
        &path,
        format!(
            "total_steps = {}\nn_envs = 2\nbuffer_size = 2048\nbatch_size = 512\nepochs = 2\n\
             hidden = 16\nencoder = 16\nfc = [16, 16]\nthreads = 1\ncheckpoint_every = 1\n\
             advance_window = 8\nstage_episode_budget = [6, 6, 6, 6, 6]\n",
            updates * 2048
        ),
    )
    .unwrap();
    path
}

fn train(cfg: &Path, out: &Path, resume: bool) -> Command {
    let mut c = Command::new(bin("portpilot-trainer"));
    c.arg("train")
        .arg("--config")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if resume {
        c.arg("--resume");
    }
    c
}

/// The newest checkpoint's update count in `out` (0 if none).
fn checkpointed(out: &Path) -> u64 {
    portpilot_trainer::checkpoint::list(&out.join("checkpoints"))
        .first()
        .and_then(|p| {
            let name = p.file_stem()?.to_str()?;
            name.strip_prefix("checkpoint-")?.parse().ok()
        })
        .unwrap_or(0)
}

/// What a finished run wrote that must not depend on how often it was killed: the
/// policy's tensors and step count, the summary's counters, and every metrics row
/// without its timing columns.
#[derive(Debug, PartialEq)]
struct Outcome {
    tensors: Vec<(&'static str, Vec<u32>)>,
    steps: u64,
    summary: Vec<serde_json::Value>,
    rows: Vec<String>,
}

fn outcome(out: &Path) -> Outcome {
    let p = Policy::from_bytes(
        &std::fs::read(out.join("policy.safetensors")).unwrap(),
        &Expect::default(),
    )
    .unwrap();
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let summary = [
        "steps",
        "updates",
        "episodes",
        "final_stage",
        "final_success_rate",
        "final_collision_rate",
        "transitions",
    ]
    .iter()
    .map(|k| s[*k].clone())
    .collect();
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let rows = csv
        .lines()
        .map(|l| l.split(',').take(14).collect::<Vec<_>>().join(","))
        .collect();
    Outcome {
        tensors: p
            .tensors
            .iter()
            .map(|(n, v)| (*n, v.iter().map(|x| x.to_bits()).collect()))
            .collect(),
        steps: p.provenance.steps,
        summary,
        rows,
    }
}

/// Runs the configuration straight through, then again with `kills` SIGKILLs at random
/// moments, each followed by `--resume`, and a last sitting left to finish. Returns the
/// checkpointed update at each kill.
fn kill_campaign(updates: u64, kills: usize, seed: u64) -> Vec<u64> {
    let dir = tmp(&format!("train-{seed}"));
    let cfg = config(&dir, updates);
    let straight = dir.join("straight");
    let t0 = Instant::now();
    let st = train(&cfg, &straight, false).status().unwrap();
    assert!(st.success(), "the uninterrupted run failed");
    // Kill moments spread over about three updates' time after a (re)start (a sitting
    // also spends some of it starting up, so runs advance by under two updates a kill).
    let per_update = t0.elapsed().as_secs_f64() / updates as f64;
    let killed = dir.join("killed");
    let mut rng = Rng(seed);
    let mut at = Vec::new();
    let mut sittings = 0;
    while at.len() < kills {
        sittings += 1;
        assert!(sittings < 50 * kills, "the run made no progress");
        let mut child = train(&cfg, &killed, sittings > 1).spawn().unwrap();
        let wait = Duration::from_secs_f64(rng.unit() * 3.0 * per_update);
        std::thread::sleep(wait);
        if child.try_wait().unwrap().is_some() {
            // It finished before its kill moment: start over from an earlier point.
            panic!("the run finished after {} kills; lengthen it", at.len());
        }
        child.kill().unwrap();
        let status = child.wait().unwrap();
        assert!(!status.success(), "SIGKILLed");
        at.push(checkpointed(&killed));
    }
    let st = train(&cfg, &killed, true).status().unwrap();
    assert!(st.success(), "the last sitting failed");
    assert_eq!(
        outcome(&straight),
        outcome(&killed),
        "the resumed run differs from the uninterrupted one (kills at updates {at:?})"
    );
    let _ = std::fs::remove_dir_all(&dir);
    at
}

/// Issue 19, item 9: resumption was tested only by stopping a run cleanly and tearing a
/// checkpoint. A real `portpilot-trainer train` process, SIGKILLed twenty times at
/// random moments across a run and resumed each time, writes exactly the policy,
/// summary and metrics of the run that was never interrupted.
#[test]
fn twenty_sigkills_of_a_training_run_resume_to_the_uninterrupted_result() {
    let at = kill_campaign(90, 20, 19);
    let _ = writeln!(std::io::stderr(), "kills at checkpointed updates {at:?}");
    let spread = at.iter().collect::<std::collections::BTreeSet<_>>().len();
    assert!(spread >= 5, "kills bunched at {at:?}");
}

/// The long campaign whose figures are in the README (run with `--ignored`).
#[test]
#[ignore = "long: PORTPILOT_KILLS (default 100) SIGKILLs across a 400-update run"]
fn a_long_sigkill_campaign_resumes_to_the_uninterrupted_result() {
    let kills = std::env::var("PORTPILOT_KILLS")
        .ok()
        .and_then(|k| k.parse().ok())
        .unwrap_or(100);
    let t0 = Instant::now();
    let at = kill_campaign(400, kills, 2026);
    let _ = writeln!(
        std::io::stderr(),
        "{kills} SIGKILLs, resumed bit for bit, in {:.0} s; checkpointed updates at the kills: {at:?}",
        t0.elapsed().as_secs_f64()
    );
}

/// The autopilot processes a process has started (its direct children).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        if let Ok(s) = std::fs::read_to_string(t.path().join("children")) {
            out.extend(s.split_whitespace().filter_map(|p| p.parse::<u32>().ok()));
        }
    }
    out
}

/// Whether `pid` is still a running `portpilot-onboard` (not a reused pid, not a zombie).
fn autopilot_alive(pid: u32) -> bool {
    let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let zombie = stat
        .rsplit(')')
        .next()
        .is_some_and(|r| r.trim_start().starts_with('Z'));
    String::from_utf8_lossy(&cmd).contains("portpilot-onboard") && !zombie
}

/// Issue 19, item 9: MCAP crash safety was tested with `mem::forget` inside the
/// process. A real `portpilot-hil sil --record` process is SIGKILLed at random moments
/// of its run: the unfinished file is read by the independent PyPI `mcap` stream
/// reader, every complete chunk of it (CRC-checked), with exactly the messages our reader
/// recovers, and no autopilot process outlives the simulator that started it.
#[test]
fn a_sigkilled_sil_recording_keeps_every_complete_chunk_for_the_pypi_reader() {
    let have = Command::new("python3")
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
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED the PyPI reading of SIGKILLed recordings: pip install mcap==1.* \
             (set PORTPILOT_REQUIRE_PYTHON_MCAP=1 to make this a failure)"
        );
        return;
    }
    let dir = tmp("sil");
    let mut rng = Rng(9);
    for k in 0..3u64 {
        let path = dir.join(format!("run-{k}.mcap"));
        let mut child = Command::new(bin("portpilot-hil"))
            .args(["sil", "--stage", "2b", "--episodes", "400", "--seed"])
            .arg((k + 1).to_string())
            .arg("--policy")
            .arg(root().join("policies/default.safetensors"))
            .arg("--onboard")
            .arg(bin("portpilot-onboard"))
            .arg("--record")
            .arg(&path)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Kill somewhere between 2 and 6 chunks (256 KiB each) into the file.
        let at = ((2.0 + 4.0 * rng.unit()) * 256.0 * 1024.0) as u64;
        let t0 = Instant::now();
        let mut pilots = Vec::new();
        while std::fs::metadata(&path).map_or(0, |m| m.len()) < at {
            assert!(
                t0.elapsed() < Duration::from_secs(300),
                "the recording does not grow"
            );
            assert!(
                child.try_wait().unwrap().is_none(),
                "the SIL run ended early"
            );
            if pilots.is_empty() {
                pilots = children(child.id());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(!pilots.is_empty(), "no autopilot process seen");
        let t0 = Instant::now();
        while pilots.iter().any(|&p| autopilot_alive(p)) {
            assert!(
                t0.elapsed() < Duration::from_secs(15),
                "autopilots {pilots:?} outlived the SIGKILLed simulator"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let ours = portpilot_hil::record::read::read_recording(&path).unwrap();
        assert!(!ours.is_complete(), "a killed recording is unfinished");
        let out = Command::new("python3")
            .arg(root().join("hil/tests/read_torn_mcap.py"))
            .arg(&path)
            .output()
            .unwrap();
        let report = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "read_torn_mcap.py: {report} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_str(&report).unwrap();
        assert_eq!(v["messages"].as_u64(), Some(ours.total()), "{v}");
        assert!(ours.total() > 1000, "{v}");
        for c in &ours.channels {
            assert_eq!(
                v["channels"][&c.topic].as_u64().unwrap_or(0),
                c.count,
                "{}",
                c.topic
            );
        }
        let _ = writeln!(
            std::io::stderr(),
            "kill {k} at {} bytes: {} messages in complete chunks, read by both readers",
            std::fs::metadata(&path).map_or(0, |m| m.len()),
            ours.total()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
