//! Fault injection between the simulator and the autopilots: what the network and the
//! sensors can do to a stream of frames, configured per run, seeded, and counted so the
//! counts can be compared with the onboard's `Status` counters.
//!
//! | fault | what happens to vessel `v`'s frame of tick `t` | what the onboard should count |
//! |---|---|---|
//! | `drop` | never delivered | `frames_missed` (once a later frame of the mission arrives) |
//! | `delay` | delivered `delay_ticks` later, before that tick's own frame | nothing (held over) unless later than the stale timeout |
//! | `duplicate` | delivered twice | `frames_out_of_order` (the repeat) |
//! | `reorder` | swapped with the next tick's frame | `frames_out_of_order` (the overtaken one) |
//! | `corrupt` | one bit flipped outside the magic | `frames_crc` |
//! | `freeze` | the frame of the window's first tick re-sent instead | `frames_out_of_order` per repeat, `stuck_events` |
//! | partition | nothing delivered and the vessel's commands ignored for the window | `frames_missed` (or `stale_events` in real time) |
//!
//! A plan is TOML:
//!
//! ```toml
//! seed = 3
//! [[fault]]
//! kind = "corrupt"      # drop | delay | duplicate | reorder | corrupt | freeze
//! rate = 0.02           # probability per frame, or ...
//! window = [40, 43]     # ... every frame of ticks 40..43 (half-open)
//! vessels = [1]         # default: every vessel
//! delay_ticks = 1       # delay only
//! [[partition]]
//! vessel = 2
//! from_tick = 100
//! ticks = 12
//! ```
//!
//! Ticks count from the start of the run (across episodes). At most one fault acts on a
//! frame: the first in plan order that fires.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use serde::Deserialize;

/// Kinds of frame fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// Never delivered.
    Drop,
    /// Delivered later.
    Delay,
    /// Delivered twice.
    Duplicate,
    /// Swapped with the next frame.
    Reorder,
    /// One bit flipped.
    Corrupt,
    /// The window's first frame re-sent instead.
    Freeze,
}

impl FaultKind {
    /// Every kind, in table order.
    pub const ALL: [Self; 6] = [
        Self::Drop,
        Self::Delay,
        Self::Duplicate,
        Self::Reorder,
        Self::Corrupt,
        Self::Freeze,
    ];

    /// The kind's name in plans and reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Drop => "drop",
            Self::Delay => "delay",
            Self::Duplicate => "duplicate",
            Self::Reorder => "reorder",
            Self::Corrupt => "corrupt",
            Self::Freeze => "freeze",
        }
    }
}

/// One fault rule.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultRule {
    /// What it does.
    pub kind: FaultKind,
    /// Probability per frame (with no window).
    #[serde(default)]
    pub rate: f64,
    /// Ticks `[from, to)` in which every frame is hit (instead of a rate).
    #[serde(default)]
    pub window: Option<[u64; 2]>,
    /// Vessels affected; empty: all.
    #[serde(default)]
    pub vessels: Vec<u32>,
    /// Delay, ticks (`delay` only; default 1).
    #[serde(default = "one")]
    pub delay_ticks: u64,
}

fn one() -> u64 {
    1
}

/// A network partition of one vessel.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    /// The vessel cut off.
    pub vessel: u32,
    /// First tick of the partition.
    pub from_tick: u64,
    /// Its length, ticks.
    pub ticks: u64,
}

/// A run's fault plan.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultPlan {
    /// Seed of the rate draws.
    #[serde(default)]
    pub seed: u64,
    /// Frame faults.
    #[serde(default)]
    pub fault: Vec<FaultRule>,
    /// Partitions.
    #[serde(default)]
    pub partition: Vec<Partition>,
}

impl FaultPlan {
    /// Parses and checks a TOML plan.
    pub fn from_toml(s: &str) -> Result<Self, String> {
        let p: Self = toml::from_str(s).map_err(|e| format!("fault plan: {e}"))?;
        p.check()?;
        Ok(p)
    }

    /// Checks every rule's parameters.
    pub fn check(&self) -> Result<(), String> {
        for (i, r) in self.fault.iter().enumerate() {
            if !(0.0..=1.0).contains(&r.rate) {
                return Err(format!("fault {i}: rate {} is not in [0, 1]", r.rate));
            }
            if let Some([a, b]) = r.window
                && a >= b
            {
                return Err(format!("fault {i}: window [{a}, {b}) is empty"));
            }
            if r.window.is_none() && r.rate == 0.0 {
                return Err(format!("fault {i}: neither a rate nor a window"));
            }
            if r.kind == FaultKind::Delay && r.delay_ticks == 0 {
                return Err(format!("fault {i}: delay_ticks must be at least 1"));
            }
        }
        for (i, p) in self.partition.iter().enumerate() {
            if p.ticks == 0 {
                return Err(format!("partition {i}: ticks must be at least 1"));
            }
        }
        Ok(())
    }

    /// Whether the plan does nothing.
    pub fn is_empty(&self) -> bool {
        self.fault.is_empty() && self.partition.is_empty()
    }
}

/// What was injected, per kind, over a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Injected {
    /// Frames dropped.
    pub drop: u64,
    /// Dropped frames followed by a delivered frame of the same mission (the ones the
    /// onboard can see as a gap in `seq`).
    pub drop_observable: u64,
    /// Frames delayed.
    pub delay: u64,
    /// Frames delivered twice.
    pub duplicate: u64,
    /// Frames overtaken by their successor.
    pub reorder: u64,
    /// Frames corrupted.
    pub corrupt: u64,
    /// Frames replaced by a frozen earlier one.
    pub freeze: u64,
    /// Frames lost to a partition.
    pub partitioned: u64,
    /// Partition-lost frames followed by a delivered frame of the same mission.
    pub partitioned_observable: u64,
    /// Commands ignored during a partition.
    pub commands_ignored: u64,
}

/// Most deliveries one vessel can receive in one tick (a delayed frame, a reordered
/// pair, a duplicate).
pub const MAX_DELIVERIES: usize = 4;

/// One vessel's frame stream under the plan.
#[derive(Debug, Clone)]
struct Stream {
    /// Frames held for later: `(deliver at tick, bytes)`.
    held: Vec<(u64, Vec<u8>)>,
    /// The frozen frame of an active freeze window.
    frozen: Option<Vec<u8>>,
    /// Mission of the last frame offered, and frames lost since the last delivered one.
    mission: Option<u32>,
    lost_drop: u64,
    lost_partition: u64,
}

/// Applies a [`FaultPlan`] to the frames of every vessel.
#[derive(Debug, Clone)]
pub struct Injector {
    plan: FaultPlan,
    rng: Pcg64,
    streams: Vec<Stream>,
    counts: Injected,
}

/// The mission number carried in a SensorFrame's wire bytes (body offset 0).
fn wire_mission(bytes: &[u8]) -> Option<u32> {
    let at = portpilot_protocol::wire::HEADER_LEN;
    let b = bytes.get(at..at + 4)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

impl Injector {
    /// An injector for `vessels` vessels.
    pub fn new(plan: FaultPlan, vessels: usize) -> Self {
        let rng = Pcg64::seed_from_u64(plan.seed ^ 0xFA17_0000_0000_0000);
        Self {
            plan,
            rng,
            streams: vec![
                Stream {
                    held: Vec::new(),
                    frozen: None,
                    mission: None,
                    lost_drop: 0,
                    lost_partition: 0,
                };
                vessels
            ],
            counts: Injected::default(),
        }
    }

    /// What was injected so far.
    pub fn counts(&self) -> Injected {
        self.counts
    }

    /// Whether `vessel` is partitioned at `tick` (its commands are ignored too).
    pub fn partitioned(&self, vessel: u32, tick: u64) -> bool {
        self.plan
            .partition
            .iter()
            .any(|p| p.vessel == vessel && (p.from_tick..p.from_tick + p.ticks).contains(&tick))
    }

    /// Counts a command ignored because of a partition.
    pub fn note_ignored_command(&mut self) {
        self.counts.commands_ignored += 1;
    }

    fn fires(&mut self, rule: usize, vessel: u32, tick: u64) -> bool {
        let Some(r) = self.plan.fault.get(rule) else {
            return false;
        };
        if !r.vessels.is_empty() && !r.vessels.contains(&vessel) {
            return false;
        }
        match r.window {
            Some([a, b]) => (a..b).contains(&tick),
            None => {
                let rate = r.rate;
                self.rng.random::<f64>() < rate
            }
        }
    }

    /// The deliveries for `vessel`'s frame `bytes` of `tick`, in order, into `out`
    /// (cleared first). An empty `out` means nothing reaches the vessel this tick.
    pub fn deliver(&mut self, vessel: u32, tick: u64, bytes: &[u8], out: &mut Vec<Vec<u8>>) {
        out.clear();
        let partitioned = self.partitioned(vessel, tick);
        let Some(v) = usize::try_from(vessel)
            .ok()
            .filter(|&v| v < self.streams.len())
        else {
            out.push(bytes.to_vec());
            return;
        };
        let mission = wire_mission(bytes);
        if self.streams[v].mission != mission {
            // A new mission: earlier losses can no longer show as a gap.
            let s = &mut self.streams[v];
            s.mission = mission;
            s.lost_drop = 0;
            s.lost_partition = 0;
            s.frozen = None;
        }
        // Frames held for this tick go first.
        let mut i = 0;
        while i < self.streams[v].held.len() {
            if self.streams[v].held[i].0 <= tick {
                let (_, b) = self.streams[v].held.remove(i);
                if !partitioned {
                    out.push(b);
                }
            } else {
                i += 1;
            }
        }
        if partitioned {
            self.counts.partitioned += 1;
            self.streams[v].lost_partition += 1;
            return;
        }
        // Draw every rule (so the random stream does not depend on which fired), then
        // apply the first that fired.
        let n = self.plan.fault.len();
        let mut fired = None;
        for rule in 0..n {
            if self.fires(rule, vessel, tick) && fired.is_none() {
                fired = Some(rule);
            }
        }
        let kind = fired.and_then(|r| self.plan.fault.get(r).map(|r| (r.kind, r.delay_ticks)));
        if kind.map(|k| k.0) != Some(FaultKind::Freeze) {
            self.streams[v].frozen = None;
        }
        match kind {
            None => out.push(bytes.to_vec()),
            Some((FaultKind::Drop, _)) => {
                self.counts.drop += 1;
                self.streams[v].lost_drop += 1;
            }
            Some((FaultKind::Delay, d)) => {
                self.counts.delay += 1;
                self.streams[v].held.push((tick + d, bytes.to_vec()));
            }
            Some((FaultKind::Duplicate, _)) => {
                self.counts.duplicate += 1;
                out.push(bytes.to_vec());
                out.push(bytes.to_vec());
            }
            Some((FaultKind::Reorder, _)) => {
                // Held one tick and delivered after that tick's own frame.
                self.counts.reorder += 1;
                self.streams[v]
                    .held
                    .push((u64::MAX - tick - 1, bytes.to_vec()));
            }
            Some((FaultKind::Corrupt, _)) => {
                self.counts.corrupt += 1;
                let mut b = bytes.to_vec();
                let lo = 4; // past the magic, so the CRC is what catches it
                let span = b.len().saturating_sub(lo).max(1);
                let bit = self.rng.random_range(0..span * 8);
                if let Some(byte) = b.get_mut(lo + bit / 8) {
                    *byte ^= 1 << (bit % 8);
                }
                out.push(b);
            }
            Some((FaultKind::Freeze, _)) => match &self.streams[v].frozen {
                Some(f) => {
                    self.counts.freeze += 1;
                    out.push(f.clone());
                }
                None => {
                    // The window's first frame goes through and is the one repeated.
                    self.streams[v].frozen = Some(bytes.to_vec());
                    out.push(bytes.to_vec());
                }
            },
        }
        // A reordered frame from the previous tick follows this tick's own frame.
        let mut i = 0;
        while i < self.streams[v].held.len() {
            let due = self.streams[v].held[i].0;
            if due >= u64::MAX / 2 && u64::MAX - due - 1 < tick {
                let (_, b) = self.streams[v].held.remove(i);
                out.push(b);
            } else {
                i += 1;
            }
        }
        if !out.is_empty() {
            let s = &mut self.streams[v];
            self.counts.drop_observable += s.lost_drop;
            self.counts.partitioned_observable += s.lost_partition;
            s.lost_drop = 0;
            s.lost_partition = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use portpilot_protocol::{SensorFrame, WireMessage};

    fn frame(seq: u64) -> Vec<u8> {
        let f = SensorFrame {
            vessel_id: 0,
            seq,
            stamp_ns: seq * 500_000_000,
            ..SensorFrame::default()
        };
        let mut b = vec![0u8; SensorFrame::WIRE_LEN];
        f.encode(&mut b).unwrap();
        b
    }

    fn seqs(out: &[Vec<u8>]) -> Vec<u64> {
        out.iter()
            .map(|b| {
                portpilot_protocol::wire::peek_header(b)
                    .map(|h| h.seq)
                    .unwrap_or(u64::MAX)
            })
            .collect()
    }

    fn run(plan: &str, ticks: u64) -> (Vec<Vec<u64>>, Injected) {
        let mut inj = Injector::new(FaultPlan::from_toml(plan).unwrap(), 1);
        let mut out = Vec::new();
        let mut all = Vec::new();
        for t in 0..ticks {
            inj.deliver(0, t, &frame(t + 1), &mut out);
            all.push(seqs(&out));
        }
        (all, inj.counts())
    }

    #[test]
    fn every_kind_does_what_the_table_says() {
        let w = |k: &str| format!("[[fault]]\nkind = \"{k}\"\nwindow = [2, 3]\n");
        let (d, c) = run(&w("drop"), 5);
        assert_eq!(d, vec![vec![1], vec![2], vec![], vec![4], vec![5]]);
        assert_eq!((c.drop, c.drop_observable), (1, 1));
        let (d, _) = run(&w("delay"), 5);
        assert_eq!(d, vec![vec![1], vec![2], vec![], vec![3, 4], vec![5]]);
        let (d, _) = run(&w("duplicate"), 4);
        assert_eq!(d, vec![vec![1], vec![2], vec![3, 3], vec![4]]);
        let (d, _) = run(&w("reorder"), 5);
        assert_eq!(d, vec![vec![1], vec![2], vec![], vec![4, 3], vec![5]]);
        let (d, c) = run(&w("corrupt"), 4);
        assert_eq!(c.corrupt, 1);
        assert_eq!(d[2].len(), 1);
        let (d, c) = run("[[fault]]\nkind = \"freeze\"\nwindow = [1, 4]\n", 6);
        assert_eq!(
            d,
            vec![vec![1], vec![2], vec![2], vec![2], vec![5], vec![6]]
        );
        assert_eq!(c.freeze, 2);
    }

    #[test]
    fn a_corrupted_frame_fails_its_crc() {
        let mut inj = Injector::new(
            FaultPlan::from_toml("[[fault]]\nkind = \"corrupt\"\nrate = 1.0\n").unwrap(),
            1,
        );
        let mut out = Vec::new();
        for t in 0..200 {
            inj.deliver(0, t, &frame(t + 1), &mut out);
            let r = SensorFrame::decode(&out[0]);
            assert!(
                matches!(r, Err(portpilot_protocol::WireError::CrcMismatch { .. })),
                "{r:?}"
            );
        }
    }

    #[test]
    fn partitions_drop_everything_and_rates_are_seeded() {
        let (d, c) = run("[[partition]]\nvessel = 0\nfrom_tick = 1\nticks = 2\n", 4);
        assert_eq!(d, vec![vec![1], vec![], vec![], vec![4]]);
        assert_eq!((c.partitioned, c.partitioned_observable), (2, 2));
        let plan = "seed = 5\n[[fault]]\nkind = \"drop\"\nrate = 0.3\n";
        let (a, ca) = run(plan, 400);
        let (b, _) = run(plan, 400);
        assert_eq!(a, b, "same seed, same faults");
        assert!((80..160).contains(&ca.drop), "{}", ca.drop);
    }

    #[test]
    fn bad_plans_are_refused_with_the_rule_named() {
        for (p, want) in [
            ("[[fault]]\nkind = \"drop\"\nrate = 2.0\n", "fault 0: rate"),
            (
                "[[fault]]\nkind = \"drop\"\n",
                "neither a rate nor a window",
            ),
            ("[[fault]]\nkind = \"drop\"\nwindow = [3, 3]\n", "is empty"),
            (
                "[[fault]]\nkind = \"melt\"\nrate = 0.1\n",
                "unknown variant",
            ),
            (
                "[[partition]]\nvessel = 1\nfrom_tick = 0\nticks = 0\n",
                "partition 0",
            ),
        ] {
            let e = FaultPlan::from_toml(p).unwrap_err();
            assert!(e.contains(want), "{p:?}: {e}");
        }
    }
}
