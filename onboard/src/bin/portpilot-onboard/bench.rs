//! `bench`: the tick timed on realistic input, with allocations counted.
//!
//! Each tick gets the next frame as wire bytes (the deployed path: decode, failsafe,
//! tracker, observation, LSTM step, shield), from the closed-loop transit of [`crate::scene`] or
//! from a file of recorded frames. Only the `tick` call is timed and only it runs with
//! the allocation counter on; a deliberate allocation at the end proves the counter
//! live. The bench is each autopilot's mission authority too: before a frame of a
//! mission the autopilot has not been given, it hands over that mission (untimed), as
//! a simulator would at an episode start.

use std::time::Instant;

use anyhow::Context;
use portpilot_onboard::autopilot::FrameInput;
use portpilot_protocol::{Command, Mission, Mode, SensorFrame, WireMessage};

use crate::alloc::{allocations, count_on_this_thread};
use crate::scene::Scene;
use crate::{BenchArgs, autopilot_config, load, share_weights};

enum Source {
    Scene(Box<Scene>),
    File { bytes: Vec<u8>, next: usize },
}

impl Source {
    /// Writes the next frame's bytes into `buf`.
    fn next(&mut self, last: &Command, buf: &mut [u8]) -> anyhow::Result<()> {
        match self {
            Self::Scene(s) => {
                s.step(last).encode(buf)?;
            }
            Self::File { bytes, next } => {
                let n = SensorFrame::WIRE_LEN;
                let frames = bytes.len() / n;
                let k = *next % frames;
                buf.copy_from_slice(&bytes[k * n..(k + 1) * n]);
                *next += 1;
            }
        }
        Ok(())
    }
}

fn percentile(sorted: &[u64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)] as f64 / 1e3
}

/// Runs the bench and prints its figures.
pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.ticks > 0, "--ticks must be positive");
    anyhow::ensure!(args.autopilots > 0, "--autopilots must be positive");
    let frames = frames(args)?;
    let mut fleet = Vec::with_capacity(args.autopilots);
    for i in 0..args.autopilots {
        let src = match &frames {
            None => Source::Scene(Box::new(Scene::new(
                args.seed + i as u64,
                args.clutter_flood,
            ))),
            Some(bytes) => Source::File {
                bytes: bytes.clone(),
                next: 0,
            },
        };
        let mut ap = load(&args.policy, autopilot_config(0, 500, true))?;
        share_weights(&mut ap, args.share_weights.as_deref());
        fleet.push((ap, src, Command::default()));
    }
    let warmup = (args.ticks / 10).max(100);
    let mut times = Vec::with_capacity(args.ticks);
    let mut buf = vec![0u8; SensorFrame::WIRE_LEN];
    let (mut overrides, mut failsafe) = (0u64, 0u64);
    // The eviction buffer; one write per cache line of it before each tick.
    let mut evict = vec![0u8; args.cold_mib << 20];
    let before = allocations();
    for k in 0..warmup + args.ticks {
        let (ap, src, last) = &mut fleet[k % args.autopilots];
        src.next(last, &mut buf)?;
        if let Ok(f) = SensorFrame::decode(&buf)
            && ap.mission().is_none_or(|m| m.mission != f.mission)
        {
            let issue = ap.mission().map_or(1, |m| m.issue + 1);
            let m = Mission::direct(f.vessel_id, issue, f.mission, f.goal_x, f.goal_y);
            ap.set_mission(&m);
        }
        for line in evict.chunks_exact_mut(64) {
            line[0] = line[0].wrapping_add(1);
        }
        std::hint::black_box(&mut evict);
        let now_ns = (k / args.autopilots) as u64 * 500_000_000;
        count_on_this_thread(true);
        let t0 = Instant::now();
        let cmd = ap.tick(now_ns, FrameInput::Bytes(&buf));
        let dt = t0.elapsed();
        count_on_this_thread(false);
        *last = cmd;
        if k >= warmup {
            times.push(dt.as_nanos() as u64);
            overrides += u64::from(cmd.mode == Mode::ShieldOverride);
            failsafe += u64::from(cmd.mode == Mode::Failsafe);
        }
    }
    let in_loop = allocations() - before;
    report(args, times, in_loop, before, overrides, failsafe)
}

/// The recorded frames of `--frames`, checked (`None`: the built-in scene).
fn frames(args: &BenchArgs) -> anyhow::Result<Option<Vec<u8>>> {
    Ok(match &args.frames {
        None => None,
        Some(path) => {
            let bytes = std::fs::read(path)
                .with_context(|| format!("cannot read frames {}", path.display()))?;
            let n = SensorFrame::WIRE_LEN;
            anyhow::ensure!(
                !bytes.is_empty() && bytes.len() % n == 0,
                "{}: {} bytes is not a whole number of {n}-byte SensorFrames",
                path.display(),
                bytes.len()
            );
            Some(bytes)
        }
    })
}

fn report(
    args: &BenchArgs,
    mut times: Vec<u64>,
    in_loop: u64,
    before: u64,
    overrides: u64,
    failsafe: u64,
) -> anyhow::Result<()> {
    // The counter is live: one deliberate allocation with counting on is seen.
    count_on_this_thread(true);
    let probe = std::hint::black_box(vec![0u8; 64]);
    count_on_this_thread(false);
    drop(probe);
    anyhow::ensure!(
        allocations() - before == in_loop + 1,
        "the allocation counter is not live"
    );
    times.sort_unstable();
    let mean = times.iter().sum::<u64>() as f64 / times.len() as f64 / 1e3;
    let out = serde_json::json!({
        "ticks": args.ticks,
        "cold_mib": args.cold_mib,
        "autopilots": args.autopilots,
        "shared_weights": args.share_weights.is_some(),
        "source": match &args.frames {
            None => format!("scene seed {}", args.seed),
            Some(p) => p.display().to_string(),
        },
        "p50_us": percentile(&times, 0.5),
        "p99_us": percentile(&times, 0.99),
        "p999_us": percentile(&times, 0.999),
        "max_us": percentile(&times, 1.0),
        "mean_us": mean,
        "allocations": in_loop,
        "shield_override_ticks": overrides,
        "failsafe_ticks": failsafe,
    });
    if args.json {
        println!("{out}");
    } else {
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}
