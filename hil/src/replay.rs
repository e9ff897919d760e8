//! Replay: the determinism contract `record(A) == replay(A)`.
//!
//! A recording holds, per vessel, the missions sent to its autopilot and the sensor
//! frames exactly as delivered to it (after fault injection), in the order they were
//! sent, and the commands it answered with, in order. Replay builds a fresh in-process
//! [`Autopilot`] per vessel and feeds it the missions ([`Autopilot::mission_bytes`]) and
//! the frames ([`Autopilot::tick_on_arrival`], the frame schedule the SIL autopilots
//! run) in recorded order, encodes each command and compares it byte for byte with the
//! recorded one.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, WireMessage};

use crate::record::read::read_recording;

/// The outcome of a replay.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ReplayReport {
    /// Vessels replayed.
    pub vessels: usize,
    /// Missions fed.
    pub missions: u64,
    /// Sensor frames fed.
    pub frames: u64,
    /// Commands compared.
    pub commands: u64,
    /// Commands that differ (or are missing on either side).
    pub mismatches: u64,
    /// The first differing command: `(vessel, index)`.
    pub first_mismatch: Option<(u32, u64)>,
    /// Whether the file was complete (a truncated file replays up to its last chunk).
    pub complete: bool,
}

/// Replays `recording` with `policy`, the autopilots' shield on or off as recorded.
pub fn replay(recording: &Path, policy: &Path, shield: bool) -> anyhow::Result<ReplayReport> {
    let rec = read_recording(recording)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", recording.display()))?;
    let bytes = std::fs::read(policy)
        .with_context(|| format!("cannot read policy {}", policy.display()))?;
    // Per vessel, the inputs in recorded order: `(is a mission, bytes)`.
    let mut inputs: BTreeMap<u32, Vec<(bool, &[u8])>> = BTreeMap::new();
    let mut commands: BTreeMap<u32, Vec<&[u8]>> = BTreeMap::new();
    for (topic, _, data) in rec.wire_messages() {
        match keys::parse(topic) {
            Some((v, Topic::Sensors)) => inputs.entry(v).or_default().push((false, data)),
            Some((v, Topic::Mission)) => inputs.entry(v).or_default().push((true, data)),
            Some((v, Topic::Cmd)) => commands.entry(v).or_default().push(data),
            _ => {}
        }
    }
    inputs.retain(|_, i| i.iter().any(|&(mission, _)| !mission));
    let mut report = ReplayReport {
        vessels: inputs.len(),
        complete: rec.is_complete(),
        ..ReplayReport::default()
    };
    let mut buf = vec![0u8; Command::WIRE_LEN];
    for (&v, ins) in &inputs {
        let cfg = AutopilotConfig {
            vessel_id: v,
            shield_enabled: shield,
            ..AutopilotConfig::default()
        };
        let mut ap = Autopilot::new(&bytes, cfg)
            .map_err(|e| anyhow::anyhow!("policy {} refused: {e}", policy.display()))?;
        let recorded = commands.get(&v).map_or(&[][..], Vec::as_slice);
        let frames = ins.iter().filter(|&&(mission, _)| !mission).count();
        // A truncated file may have lost the last commands; compare what both have.
        let n = if report.complete {
            frames.max(recorded.len())
        } else {
            frames.min(recorded.len())
        };
        let mut i = 0usize;
        for &(mission, bytes) in ins {
            if mission {
                ap.mission_bytes(bytes);
                report.missions += 1;
                continue;
            }
            if i >= n {
                break;
            }
            let cmd = ap.tick_on_arrival(bytes);
            let len = cmd.encode(&mut buf)?;
            report.frames += 1;
            report.commands += 1;
            if recorded.get(i).is_none_or(|r| *r != &buf[..len]) {
                report.mismatches += 1;
                report.first_mismatch.get_or_insert((v, i as u64));
            }
            i += 1;
        }
        if report.complete && recorded.len() > frames {
            report.mismatches += (recorded.len() - frames) as u64;
            report.first_mismatch.get_or_insert((v, frames as u64));
        }
    }
    Ok(report)
}
