//! Round-trip latency of SIL runs in real time, read against the bare link.
//!
//! One measurement alternates *arms* block by block, so slow drifts of the host (other
//! load, thermal state) fall on every arm alike:
//!
//! * `echo`: one `portpilot-onboard echo` per vessel, answering every frame from zenoh's
//!   callback: the same topology, message sizes and key expressions as a SIL run, with
//!   nothing but zenoh and the network in the loop (the bare ping-pong);
//! * `autopilot`: one `portpilot-onboard run --schedule frame` per vessel (the real
//!   autopilot: decode, failsafe, LSTM, shield, encode);
//! * `recorded` (optional): the autopilot arm with the run recorded to MCAP.
//!
//! A round trip is timed on the simulator node from the publication of vessel i's frame
//! to the arrival of the command answering it (`sensor_seq`), so each vessel's time
//! starts at its own frame. The node's CPU time per arm is read from `/proc/self/stat`
//! and gives the recorder's cost.

use std::path::Path;

use serde::Serialize;

use crate::recording::SilRecorder;
use crate::sil::{self, Fleet};
use crate::simnode::{NodeConfig, Observer};

/// The `q` quantile (nearest rank) of sorted samples, µs.
pub fn percentile_us(sorted: &[u64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    Some(sorted[i.min(sorted.len() - 1)] as f64 / 1e3)
}

/// One arm's figures over all its blocks.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ArmReport {
    /// Arm name.
    pub arm: String,
    /// Simulator ticks run.
    pub ticks: u64,
    /// Sensor-to-command round trips timed.
    pub round_trips: usize,
    /// Ticks that started after the following deadline.
    pub missed_ticks: u64,
    /// Frames published whose answer was not timed: it arrived after the vessel's next
    /// frame was published, or not at all.
    pub unanswered: u64,
    /// Quantiles, µs.
    pub p50_us: Option<f64>,
    /// 90th percentile, µs.
    pub p90_us: Option<f64>,
    /// 99th percentile, µs.
    pub p99_us: Option<f64>,
    /// 99.9th percentile, µs.
    pub p999_us: Option<f64>,
    /// Largest, µs.
    pub max_us: Option<f64>,
    /// CPU seconds the simulator node's process spent in this arm.
    pub node_cpu_s: f64,
    /// Bytes recorded (the `recorded` arm).
    pub recorded_bytes: u64,
    /// Processes that crashed.
    pub crashed: usize,
    /// The autopilots' own tick computation, µs: the median over vessels and blocks of
    /// each autopilot's p50, and the largest of their p99s (none for `echo`).
    pub tick_compute_p50_us: Option<f64>,
    /// See `tick_compute_p50_us`.
    pub tick_compute_p99_us: Option<f64>,
    /// The same for the tick's computation plus its command's publication.
    pub tick_and_publish_p50_us: Option<f64>,
    /// See `tick_and_publish_p50_us`.
    pub tick_and_publish_p99_us: Option<f64>,
}

/// The figures of a measurement.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    /// Vessels.
    pub vessels: usize,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Blocks per arm.
    pub blocks: usize,
    /// Each arm.
    pub arms: Vec<ArmReport>,
    /// Autopilot p50 over echo p50.
    pub ratio_p50: Option<f64>,
    /// Autopilot p99 over echo p99.
    pub ratio_p99: Option<f64>,
}

/// CPU time (user + system) of this process so far, s.
pub fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    // `rest` starts at field 3, so field n is at index n - 3.
    (ticks(11) + ticks(12)) / 100.0
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Echo,
    Autopilot,
    Recorded,
}

/// Runs `blocks` blocks of each arm, `cfg.max_ticks` ticks each (required), with the
/// real-time clock of `cfg`. `record_dir`: also run the recorded arm, writing there.
///
/// # Errors
///
/// If a run fails to start or `cfg` has no tick limit.
pub fn measure(
    cfg: &NodeConfig,
    fleet: &Fleet,
    blocks: usize,
    record_dir: Option<&Path>,
    rate_hz: f64,
) -> anyhow::Result<LatencyReport> {
    let per_block = cfg
        .max_ticks
        .ok_or_else(|| anyhow::anyhow!("a latency measurement needs a tick limit"))?;
    let mut kinds = vec![(Kind::Echo, "echo"), (Kind::Autopilot, "autopilot")];
    if record_dir.is_some() {
        kinds.push((Kind::Recorded, "recorded"));
    }
    let mut samples: Vec<Vec<u64>> = vec![Vec::new(); kinds.len()];
    // Per arm: each autopilot's [compute p50, compute p99, with-publish p50, p99].
    let mut own: Vec<[Vec<f64>; 4]> = vec![Default::default(); kinds.len()];
    let mut arms: Vec<ArmReport> = kinds
        .iter()
        .map(|(_, n)| ArmReport {
            arm: (*n).to_string(),
            ..ArmReport::default()
        })
        .collect();
    let usvs = cfg.source.usvs();
    for b in 0..blocks {
        for (k, (kind, _)) in kinds.iter().enumerate() {
            let mut f = fleet.clone();
            f.echo = *kind == Kind::Echo;
            let mut rec = match (kind, record_dir) {
                (Kind::Recorded, Some(d)) => {
                    std::fs::create_dir_all(d)?;
                    let path = d.join(format!("latency-{b}.mcap"));
                    Some((SilRecorder::create(&path, cfg)?, path))
                }
                _ => None,
            };
            let cpu0 = process_cpu_s();
            let report = sil::run(
                cfg,
                &f,
                None,
                rec.as_mut().map(|(r, _)| r as &mut dyn Observer),
            )?;
            let arm = &mut arms[k];
            if let Some((r, path)) = rec {
                r.finish()?;
                arm.recorded_bytes += std::fs::metadata(&path).map_or(0, |m| m.len());
            }
            arm.node_cpu_s += process_cpu_s() - cpu0;
            arm.ticks += report.run.ticks;
            arm.missed_ticks += report.run.missed_ticks;
            arm.crashed += report.crashed.len();
            arm.unanswered += report
                .run
                .frames_published
                .saturating_sub(report.run.latencies_ns.len() as u64);
            samples[k].extend_from_slice(&report.run.latencies_ns);
            for a in &report.autopilots {
                let keys = [
                    ("tick_compute_us", "p50"),
                    ("tick_compute_us", "p99"),
                    ("tick_compute_and_send_us", "p50"),
                    ("tick_compute_and_send_us", "p99"),
                ];
                for (list, (h, q)) in own[k].iter_mut().zip(keys) {
                    if let Some(x) = a[h][q].as_f64() {
                        list.push(x);
                    }
                }
            }
            debug_assert!(report.run.ticks <= per_block);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let largest = |v: &[f64]| v.iter().copied().reduce(f64::max);
    for (arm, o) in arms.iter_mut().zip(own.iter_mut()) {
        arm.tick_compute_p50_us = median(&mut o[0]);
        arm.tick_compute_p99_us = largest(&o[1]);
        arm.tick_and_publish_p50_us = median(&mut o[2]);
        arm.tick_and_publish_p99_us = largest(&o[3]);
    }
    for (arm, s) in arms.iter_mut().zip(samples.iter_mut()) {
        s.sort_unstable();
        arm.round_trips = s.len();
        arm.p50_us = percentile_us(s, 0.5);
        arm.p90_us = percentile_us(s, 0.9);
        arm.p99_us = percentile_us(s, 0.99);
        arm.p999_us = percentile_us(s, 0.999);
        arm.max_us = s.last().map(|&m| m as f64 / 1e3);
    }
    let ratio = |f: fn(&ArmReport) -> Option<f64>| Some(f(&arms[1])? / f(&arms[0])?);
    Ok(LatencyReport {
        vessels: usvs,
        rate_hz,
        blocks,
        ratio_p50: ratio(|a| a.p50_us),
        ratio_p99: ratio(|a| a.p99_us),
        arms,
    })
}
