//! The fault campaign: thousands of injected faults across the four places a deployed
//! system breaks, each checked for what surviving it means.
//!
//! | class | faults | survived means |
//! |---|---|---|
//! | sensor | a non-finite or out-of-range field, a frozen sensor, a frozen clock, a stamp far ahead, a dropout | failsafe within the kind's budget of ticks, then recovery once the stream is sound |
//! | network | a lost frame, a loss burst, one corrupted frame, a corruption burst, a duplicate, a late (overtaken) frame, a truncated message, another vessel's frame, a replayed old frame | the tolerable ones ridden out with no failsafe, the others failsafe within budget; always recovery |
//! | compute | a weight of the running network turned NaN (a memory fault), a stalled tick thread | failsafe on the very tick (the NaN), or resumption on the latest frame (the stall), then recovery |
//! | storage | a torn or bit-flipped checkpoint, recording or policy file, an unwritable checkpoint directory | an error, never a panic; the last good checkpoint and every complete recording chunk recovered, nothing else lost; a damaged policy refused |
//!
//! The autopilot is the real one (the shipped policy, the deadline schedule's `tick`) in
//! a closed loop with the simulator, fed the simulator's frames as wire bytes, with the
//! faults applied between the two. Field faults find the frame's fields by probing the
//! decoder (a NaN written into a 4-byte word is refused by name), not by offset. Every
//! kind is counted and the table printed; `PORTPILOT_FAULTS` sets the campaign's size
//! (default 2 100, the long run is `--ignored`).
#![allow(unsafe_code)] // The memory-fault model: weights behind an `UnsafeCell`.

use std::cell::UnsafeCell;
use std::collections::BTreeMap;
use std::io::Write;
use std::sync::Arc;

use portpilot_hil::record::read::read_recording_from;
use portpilot_hil::record::{RecordOptions, Recorder, RecordingInfo};
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig, FrameInput};
use portpilot_onboard::lstm::PackedWeights;
use portpilot_protocol::crc32c::crc32c;
use portpilot_protocol::wire::{HEADER_LEN, TRAILER_LEN, WireError, WireMessage};
use portpilot_protocol::{Command, Mission, Mode, SensorFrame, TICK_PERIOD_NS};
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{World, WorldConfig};
use portpilot_trainer::checkpoint::{self, Checkpoint, NetState, RunState};
use portpilot_trainer::config::TrainConfig;
use portpilot_trainer::curriculum::Scheduler;

const T: u64 = TICK_PERIOD_NS;

fn policy_bytes() -> Vec<u8> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/default.safetensors"
    );
    std::fs::read(path).expect("policies/default.safetensors is committed")
}

/// SplitMix64.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// The network's packed weights in memory that can be hit by a fault while the
/// autopilot runs (the model of a memory error; the deployed store is read-only).
#[derive(Debug)]
struct FaultyMemory {
    cells: Box<[UnsafeCell<f32>]>,
}

// SAFETY: the campaign is single-threaded: a cell is written only between ticks, when
// no slice handed out by `floats` is alive.
unsafe impl Sync for FaultyMemory {}
// SAFETY: as above.
unsafe impl Send for FaultyMemory {}

impl FaultyMemory {
    fn new(floats: &[f32]) -> Self {
        Self {
            cells: floats.iter().map(|&x| UnsafeCell::new(x)).collect(),
        }
    }
    /// Sets cell `i`, returning its previous value.
    fn hit(&self, i: usize, v: f32) -> f32 {
        let c = &self.cells[i % self.cells.len()];
        // SAFETY: see the `Sync` impl: no reference into the cells is alive.
        unsafe { std::mem::replace(&mut *c.get(), v) }
    }
}

impl PackedWeights for FaultyMemory {
    fn floats(&self) -> &[f32] {
        // SAFETY: `UnsafeCell<f32>` has the layout of `f32`; cells change only between
        // ticks, while no slice is alive.
        unsafe { std::slice::from_raw_parts(self.cells.as_ptr().cast::<f32>(), self.cells.len()) }
    }
}

/// The float words of a frame's body, found by probing the decoder.
fn float_words(template: &[u8]) -> Vec<usize> {
    (HEADER_LEN..template.len() - TRAILER_LEN)
        .step_by(4)
        .filter(|&at| {
            let mut b = template.to_vec();
            b[at..at + 4].copy_from_slice(&f32::NAN.to_bits().to_le_bytes());
            reseal(&mut b);
            matches!(SensorFrame::decode(&b), Err(WireError::NonFinite(_)))
        })
        .collect()
}

fn reseal(b: &mut [u8]) {
    let n = b.len() - TRAILER_LEN;
    let crc = crc32c(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
}

/// One fault kind: its class, name, ticks it lasts, and the failsafe budget (`Some(b)`:
/// the vessel must be in failsafe at most `b` ticks after the fault starts; `None`: it
/// must ride the fault out without one).
#[derive(Debug, Clone, Copy)]
struct Kind {
    class: &'static str,
    name: &'static str,
    ticks: u64,
    budget: Option<u64>,
}

const KINDS: [Kind; 17] = [
    Kind {
        class: "sensor",
        name: "non-finite field",
        ticks: 1,
        budget: Some(0),
    },
    Kind {
        class: "sensor",
        name: "field out of range",
        ticks: 1,
        budget: Some(0),
    },
    Kind {
        class: "sensor",
        name: "frozen sensor (same frame)",
        ticks: 5,
        budget: Some(3),
    },
    Kind {
        class: "sensor",
        name: "frozen clock (same stamp)",
        ticks: 5,
        budget: Some(3),
    },
    Kind {
        class: "sensor",
        name: "stamp an hour ahead",
        ticks: 1,
        budget: Some(0),
    },
    Kind {
        class: "sensor",
        name: "dropout (6 ticks)",
        ticks: 6,
        budget: Some(3),
    },
    Kind {
        class: "network",
        name: "one frame lost",
        ticks: 1,
        budget: None,
    },
    Kind {
        class: "network",
        name: "loss burst (8 frames)",
        ticks: 8,
        budget: Some(3),
    },
    Kind {
        class: "network",
        name: "one frame corrupted",
        ticks: 1,
        budget: None,
    },
    Kind {
        class: "network",
        name: "corruption burst (3 frames)",
        ticks: 3,
        budget: Some(2),
    },
    Kind {
        class: "network",
        name: "duplicate",
        ticks: 1,
        budget: None,
    },
    Kind {
        class: "network",
        name: "late frame (overtaken in flight)",
        ticks: 2,
        budget: None,
    },
    Kind {
        class: "network",
        name: "truncated message",
        ticks: 1,
        budget: None,
    },
    Kind {
        class: "network",
        name: "another vessel's frame",
        ticks: 1,
        budget: None,
    },
    Kind {
        class: "network",
        name: "replayed old frame",
        ticks: 1,
        budget: Some(0),
    },
    Kind {
        class: "compute",
        name: "weight turned NaN",
        ticks: 1,
        budget: Some(0),
    },
    Kind {
        class: "compute",
        name: "tick thread stalled (5 periods)",
        ticks: 5,
        budget: None,
    },
];

/// Ticks after a fault ends within which the vessel must be back out of failsafe: the
/// stale timeout and the recovery count, with a tick of margin.
const RECOVERY_TICKS: u64 = 3 + 4 + 2;

#[derive(Default)]
struct Tally {
    counts: BTreeMap<(&'static str, &'static str), u64>,
    /// Worst ticks from a fault's start to its failsafe, per kind.
    worst: BTreeMap<&'static str, u64>,
}

impl Tally {
    fn add(&mut self, class: &'static str, name: &'static str) {
        *self.counts.entry((class, name)).or_insert(0) += 1;
    }
    fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}

/// Runs autopilot faults until `n` are injected.
fn autopilot_faults(n: u64, rng: &mut Rng, tally: &mut Tally) {
    let bytes = policy_bytes();
    let stages = ["2b", "3", "1b"];
    let mut injected = 0u64;
    let mut episode = 0u64;
    while injected < n {
        let st = portpilot_sim::stage::by_name(stages[episode as usize % 3]).unwrap();
        let map = Arc::new(portpilot_sim::map::builtin(&st.map).unwrap());
        let mut w = World::new(st, map, WorldConfig::default(), 1000 + episode);
        episode += 1;
        let mut ap = Autopilot::new(&bytes, AutopilotConfig::default()).unwrap();
        let memory = Arc::new(FaultyMemory::new(ap.network().packed()));
        ap.share_packed_weights(Arc::clone(&memory) as Arc<dyn PackedWeights>)
            .unwrap();
        let mut frame = SensorFrame::default();
        let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
        let mut history: Vec<Vec<u8>> = Vec::new();
        let mut words: Vec<usize> = Vec::new();
        let mut tick = 0u64;
        // The fault in progress: (kind, start tick), and when the vessel first failed safe.
        let mut active: Option<(Kind, u64)> = None;
        let mut failsafe_at: Option<u64> = None;
        let mut recover_by: Option<u64> = None;
        let mut held: Option<Vec<u8>> = None;
        let mut poisoned: Option<(usize, f32)> = None;
        let mut cmd = Command::default();
        while w.usvs[0].active && tick < 3000 && injected < n {
            tick += 1;
            w.sense(0, &mut frame);
            frame.vessel_id = 0;
            // The campaign is the vessel's mission authority: the voyage's orders first.
            if ap.mission().is_none_or(|m| m.mission != frame.mission) {
                let issue = ap.mission().map_or(1, |m| m.issue + 1);
                let m = Mission::direct(0, issue, frame.mission, frame.goal_x, frame.goal_y);
                ap.set_mission(&m);
            }
            frame.encode(&mut wire).unwrap();
            if words.is_empty() {
                words = float_words(&wire);
            }
            history.push(wire.clone());
            // Start a fault when the vessel is sound again (and has a history to replay).
            if active.is_none()
                && recover_by.is_none()
                && tick > 30
                && !ap.failsafe().is_latched()
                && rng.below(3) == 0
            {
                let k = KINDS[rng.below(KINDS.len() as u64) as usize];
                active = Some((k, tick));
                failsafe_at = None;
            }
            let mut input: Option<Vec<u8>> = Some(wire.clone());
            let mut now = tick * T;
            if let Some((k, start)) = active {
                let i = tick - start;
                match k.name {
                    "non-finite field" | "field out of range" => {
                        let at = words[rng.below(words.len() as u64) as usize];
                        let v = if k.name == "non-finite field" {
                            [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][rng.below(3) as usize]
                        } else {
                            1e30 * if rng.below(2) == 0 { 1.0 } else { -1.0 }
                        };
                        let mut b = wire.clone();
                        b[at..at + 4].copy_from_slice(&v.to_bits().to_le_bytes());
                        reseal(&mut b);
                        input = Some(b);
                    }
                    "frozen sensor (same frame)" => {
                        let f = held.get_or_insert_with(|| history[history.len() - 2].clone());
                        input = Some(f.clone());
                    }
                    "frozen clock (same stamp)" => {
                        // New sequence numbers, the stamp of the last frame before it.
                        let before = &history[(start - 1) as usize - 1];
                        let mut f = frame;
                        f.stamp_ns = portpilot_protocol::wire::peek_header(before)
                            .unwrap()
                            .stamp_ns;
                        f.encode(&mut wire).unwrap();
                        input = Some(wire.clone());
                    }
                    "stamp an hour ahead" => {
                        let mut f = frame;
                        f.stamp_ns += 3_600_000_000_000;
                        f.encode(&mut wire).unwrap();
                        input = Some(wire.clone());
                    }
                    "dropout (6 ticks)" | "one frame lost" | "loss burst (8 frames)" => {
                        input = None;
                    }
                    "one frame corrupted" | "corruption burst (3 frames)" => {
                        let mut b = wire.clone();
                        let bit = rng.below((b.len() * 8 - 32) as u64) as usize + 32;
                        b[bit / 8] ^= 1 << (bit % 8);
                        input = Some(b);
                    }
                    "duplicate" => input = Some(history[history.len() - 2].clone()),
                    "late frame (overtaken in flight)" => {
                        // The previous frame arrives after this one.
                        if i == 1 {
                            input = Some(history[history.len() - 3].clone());
                        }
                    }
                    "truncated message" => {
                        let cut = rng.below(wire.len() as u64) as usize;
                        input = Some(wire[..cut].to_vec());
                    }
                    "another vessel's frame" => {
                        let mut f = frame;
                        f.vessel_id = 1 + rng.below(8) as u32;
                        f.encode(&mut wire).unwrap();
                        input = Some(wire.clone());
                    }
                    "replayed old frame" => {
                        // From 20 to 30 ticks back: beyond the reorder window.
                        let back = history.len() - 21 - rng.below(10) as usize;
                        input = Some(history[back].clone());
                    }
                    "weight turned NaN" => {
                        let i = rng.below(ap.network().packed().len() as u64) as usize;
                        poisoned = Some((i, memory.hit(i, f32::NAN)));
                    }
                    "tick thread stalled (5 periods)" => {
                        // No tick runs until the stall ends; then the latest frame.
                        if i + 1 < k.ticks {
                            w.step(&[demand(&cmd)]);
                            continue;
                        }
                        now = tick * T;
                    }
                    other => panic!("unhandled fault {other}"),
                }
            }
            let c = ap.tick(
                now,
                match &input {
                    Some(b) => FrameInput::Bytes(b),
                    None => FrameInput::Nothing,
                },
            );
            assert!(c.validate().is_ok(), "tick {tick}: invalid command {c:?}");
            if let Some((i, v)) = poisoned.take() {
                memory.hit(i, v);
            }
            cmd = c;
            if let Some((k, start)) = active {
                let off = tick - start;
                if c.mode == Mode::Failsafe && failsafe_at.is_none() {
                    failsafe_at = Some(off);
                }
                if off + 1 == k.ticks {
                    // The fault is over (every budget lies inside it): its verdict.
                    match (k.budget, failsafe_at) {
                        (Some(b), Some(at)) => {
                            assert!(at <= b, "{}: failsafe after {at} ticks > {b}", k.name);
                            let worst = tally.worst.entry(k.name).or_insert(0);
                            *worst = (*worst).max(at);
                        }
                        (Some(b), None) => {
                            panic!(
                                "{}: no failsafe within {b} ticks (episode {episode})",
                                k.name
                            )
                        }
                        (None, Some(at)) => {
                            panic!("{}: failsafe at {at} for a tolerable fault", k.name)
                        }
                        (None, None) => {}
                    }
                    tally.add(k.class, k.name);
                    injected += 1;
                    active = None;
                    held = None;
                    recover_by = Some(tick + RECOVERY_TICKS);
                }
            } else if let Some(by) = recover_by {
                if c.mode != Mode::Failsafe {
                    recover_by = None;
                } else {
                    assert!(tick <= by, "no recovery by tick {by} (episode {episode})");
                }
            }
            w.step(&[demand(&c)]);
        }
    }
}

fn tally_count(t: &Tally, name: &str) -> u64 {
    t.counts
        .iter()
        .filter(|((_, n), _)| *n == name)
        .map(|(_, c)| c)
        .sum()
}

fn demand(c: &Command) -> Demand {
    Demand {
        yaw_rate: f64::from(c.yaw_rate),
        surge: f64::from(c.surge_speed),
    }
}

/// A small run's checkpoint.
fn checkpoint_of(updates: u64, rng: &mut Rng) -> Checkpoint {
    let cfg = TrainConfig::default();
    let floats = |n: usize, rng: &mut Rng| -> Vec<f32> {
        (0..n)
            .map(|_| (rng.below(2000) as f32 - 1000.0) * 1e-3)
            .collect()
    };
    Checkpoint {
        state: RunState {
            scheduler: Scheduler::new(&cfg),
            config: cfg,
            updates,
            steps: updates * 40_960,
            episodes: updates * 7,
            adam_step: updates * 60,
            transitions: Vec::new(),
            elapsed_s: updates as f64,
            world_episodes: None,
        },
        nets: vec![NetState {
            params: floats(300, rng),
            adam_m: floats(300, rng),
            adam_v: floats(300, rng).iter().map(|x| x.abs()).collect(),
            adam_step: updates * 60,
        }],
    }
}

/// A `Write` into a buffer the test keeps.
#[derive(Clone, Default)]
struct Shared(std::rc::Rc<std::cell::RefCell<Vec<u8>>>);

impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Storage faults until `n` are injected.
fn storage_faults(n: u64, rng: &mut Rng, tally: &mut Tally) {
    let dir = std::env::temp_dir().join(format!("portpilot-faults-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // A recording of real frames and commands, in small chunks.
    let map = portpilot_sim::map::builtin("singapore").unwrap();
    let vessels = [0u32];
    let buf = Shared::default();
    let opts = RecordOptions {
        chunk_bytes: 8 * 1024,
        ..RecordOptions::default()
    };
    let chunk = opts.chunk_bytes as u64;
    let mut rec = Recorder::new(buf.clone(), &RecordingInfo::new(&map, &vessels), opts).unwrap();
    let mut sent: Vec<Vec<u8>> = Vec::new();
    for k in 1..=600u64 {
        let f = SensorFrame {
            seq: k,
            stamp_ns: k * T,
            goal_x: 100.0,
            ..SensorFrame::default()
        };
        let mut b = vec![0u8; SensorFrame::WIRE_LEN];
        f.encode(&mut b).unwrap();
        rec.record_sensor(0, k * T, &b).unwrap();
        sent.push(b);
    }
    rec.finish().unwrap();
    let file = buf.0.borrow().clone();
    // A small policy file (the shipped one's tensors, so it loads and self-tests).
    let policy = policy_bytes();
    let mut injected = 0;
    let mut ck_round = 0u64;
    while injected < n {
        injected += 1;
        match rng.below(6) {
            0 | 1 => {
                // Checkpoints: two good ones, the newest damaged.
                ck_round += 1;
                let d = dir.join(format!("ck-{ck_round}"));
                let older = checkpoint_of(10, rng);
                let newer = checkpoint_of(20, rng);
                checkpoint::save(&d, &older).unwrap();
                let p = checkpoint::save(&d, &newer).unwrap();
                let mut b = std::fs::read(&p).unwrap();
                let name = if rng.below(2) == 0 {
                    b.truncate(rng.below(b.len() as u64) as usize);
                    "torn checkpoint"
                } else {
                    let bit = rng.below(b.len() as u64 * 8) as usize;
                    b[bit / 8] ^= 1 << (bit % 8);
                    "bit-flipped checkpoint"
                };
                std::fs::write(&p, &b).unwrap();
                tally.add("storage", name);
                let (_, got) =
                    checkpoint::load_latest(&d, |_, _| {}).expect("a checkpoint survives");
                assert_eq!(got, older, "{name}: the last good checkpoint, intact");
                let _ = std::fs::remove_dir_all(&d);
            }
            2 | 3 => {
                let mut b = file.clone();
                let name = if rng.below(2) == 0 {
                    b.truncate(rng.below(b.len() as u64) as usize);
                    "torn recording"
                } else {
                    let bit = rng.below(b.len() as u64 * 8) as usize;
                    b[bit / 8] ^= 1 << (bit % 8);
                    "bit-flipped recording"
                };
                tally.add("storage", name);
                // Not MCAP at all (the magic gone) is an error, not a panic.
                if let Ok(r) = read_recording_from(&b[..], false) {
                    let got: Vec<&[u8]> = r.wire_messages().map(|(_, _, m)| m).collect();
                    assert!(got.len() <= sent.len());
                    for (g, s) in got.iter().zip(&sent) {
                        assert_eq!(g, s, "{name}: a recovered message differs");
                    }
                    if name == "torn recording" {
                        // All but the chunk in progress at the cut.
                        let lost: u64 = sent[got.len()..].iter().map(|m| m.len() as u64).sum();
                        let tail = file.len() as u64 - b.len() as u64;
                        assert!(lost <= tail + chunk + 512, "lost {lost} bytes of frames");
                    }
                }
            }
            4 => {
                let mut b = policy.clone();
                let name = if rng.below(2) == 0 {
                    b.truncate(rng.below(b.len() as u64) as usize);
                    "torn policy file"
                } else {
                    let bit = rng.below(b.len() as u64 * 8) as usize;
                    b[bit / 8] ^= 1 << (bit % 8);
                    "bit-flipped policy file"
                };
                tally.add("storage", name);
                if let Ok(ap) = Autopilot::new(&b, AutopilotConfig::default()) {
                    // Only a flip outside every checked byte (JSON padding) may load, and
                    // then it is the same network.
                    let good = Autopilot::new(&policy, AutopilotConfig::default()).unwrap();
                    assert_eq!(ap.network().packed(), good.network().packed(), "{name}");
                }
            }
            _ => {
                // Checkpoints into a "directory" that is a file: an error, nothing else.
                tally.add("storage", "unwritable checkpoint directory");
                let blocker = dir.join(format!("file-{injected}"));
                std::fs::create_dir_all(&dir).unwrap();
                std::fs::write(&blocker, b"not a directory").unwrap();
                assert!(checkpoint::save(&blocker.join("ck"), &checkpoint_of(1, rng)).is_err());
                let _ = std::fs::remove_file(&blocker);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn campaign(total: u64, seed: u64) -> Tally {
    let mut rng = Rng(seed);
    let mut tally = Tally::default();
    let storage = total / 5;
    autopilot_faults(total - storage, &mut rng, &mut tally);
    storage_faults(storage, &mut rng, &mut tally);
    let mut s = format!("fault campaign: {} faults\n", tally.total());
    let mut by_class: BTreeMap<&str, u64> = BTreeMap::new();
    for ((class, name), n) in &tally.counts {
        *by_class.entry(class).or_insert(0) += n;
        let worst = tally
            .worst
            .get(name)
            .map_or(String::new(), |w| format!(" (failsafe within {w} ticks)"));
        s.push_str(&format!("  {class:<8} {name:<34} {n:>6}{worst}\n"));
    }
    for (class, n) in &by_class {
        s.push_str(&format!("  {class:<8} total {n:>34}\n"));
    }
    let _ = std::io::stderr().write_all(s.as_bytes());
    tally
}

fn size() -> u64 {
    std::env::var("PORTPILOT_FAULTS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(2_100)
}

/// Issue 19: at least 2 000 injected faults across sensor, network, compute and storage,
/// every kind at least 20 times, each survived.
#[test]
fn two_thousand_faults_across_sensor_network_compute_and_storage_are_survived() {
    let t = campaign(size(), 19);
    assert!(t.total() >= 2_000, "{}", t.total());
    for class in ["sensor", "network", "compute", "storage"] {
        let n: u64 = t
            .counts
            .iter()
            .filter(|((c, _), _)| *c == class)
            .map(|(_, n)| n)
            .sum();
        assert!(n >= 100, "{class}: {n}");
    }
    for k in KINDS {
        assert!(tally_count(&t, k.name) >= 20, "{}: {:?}", k.name, t.counts);
    }
}

/// The long campaign whose figures are in the README (run with `--ignored`).
#[test]
#[ignore = "long: 20 000 faults (PORTPILOT_FAULTS sets the count)"]
fn a_long_fault_campaign_is_survived() {
    let n = std::env::var("PORTPILOT_FAULTS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(20_000);
    let t = campaign(n, 2026);
    assert!(t.total() >= n);
}
