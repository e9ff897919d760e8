//! Zero allocations in the tick: a counting global allocator watches >= 100 000 ticks
//! that go through every failsafe cause, every shield outcome and every mission path (the
//! ticks before the first mission, mission changes by message, a refused older mission,
//! frames of another mission), on a small policy that
//! can be driven to a non-finite output and on a hidden-128 policy, over both the wire
//! path and the in-process path; then a deliberate allocation proves the counter live.
#![allow(unsafe_code)] // the global allocator, and only here

mod common;

use common::{
    boxed_in, clutter, config, head_on, mission, open_water, plot_flood, quay_ahead, random_policy,
    trigger_policy,
};
use portpilot_onboard::autopilot::{Autopilot, FrameInput};
use portpilot_protocol::messages::SensorFrame;
use portpilot_protocol::{Command, Mission, Mode, Reasons, TICK_PERIOD_NS, WireMessage};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Counting is per thread, so the test harness's own threads do not interfere.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator; the bookkeeping
// touches only an atomic and a const-initialised thread-local, neither of which allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::Relaxed) - before)
}

/// What one scripted tick feeds.
#[derive(Clone, Copy)]
enum Step {
    Open,
    HeadOn,
    Quay,
    Boxed,
    Clutter,
    Flood,
    Nothing,
    Crc,
    Truncated,
    WrongVessel,
    Invalid,
    Backwards,
    Repeat,
    /// A new mission (message), then the first frame of its voyage.
    NewMission,
    /// A mission message of an older issue (refused), then an open-water frame.
    OldMission,
    /// A frame tagged with another mission than the active one.
    Foreign,
}

/// One cycle of the script: every cause, each followed by enough good frames to
/// recover (the release tick included).
const CYCLE: &[(Step, u32)] = &[
    // Before the first mission (first cycle): foreign frames, NO_MISSION.
    (Step::Open, 2),
    (Step::NewMission, 1),
    (Step::Open, 5),
    (Step::Foreign, 2),
    (Step::OldMission, 1),
    (Step::Open, 5),
    (Step::HeadOn, 3),
    (Step::Quay, 3),
    (Step::Boxed, 3),
    (Step::Nothing, 4),
    (Step::Open, 5),
    (Step::Crc, 3),
    (Step::Open, 5),
    (Step::Truncated, 2),
    (Step::WrongVessel, 1),
    (Step::Open, 5),
    (Step::Invalid, 1),
    (Step::Open, 5),
    (Step::Backwards, 1),
    (Step::Open, 5),
    (Step::Repeat, 3),
    (Step::Open, 5),
    (Step::Clutter, 1),
    (Step::Open, 5),
    (Step::Flood, 6),
    (Step::Open, 5),
];

struct Driver {
    seq: u64,
    tick: u64,
    wire: [u8; SensorFrame::WIRE_LEN],
    mission_wire: [u8; Mission::WIRE_LEN],
    in_process: bool,
    /// The mission number and issue last given.
    mission: u32,
    issue: u64,
}

impl Driver {
    /// Builds this step's frame (on the stack), then ticks both autopilots with it.
    fn step(&mut self, step: Step, aps: &mut [&mut Autopilot; 2]) -> [Command; 2] {
        let now = self.tick * TICK_PERIOD_NS;
        self.tick += 1;
        let order = match step {
            Step::NewMission => {
                self.mission += 1;
                self.issue += 1;
                self.seq = 0;
                Some(Mission {
                    vessel_id: 1,
                    ..mission(self.mission, self.issue)
                })
            }
            Step::OldMission => Some(mission(self.mission.wrapping_sub(1), self.issue - 1)),
            _ => None,
        };
        if let Some(m) = order {
            for ap in aps.iter_mut() {
                if self.in_process {
                    ap.set_mission(&m);
                } else {
                    let n = m.encode(&mut self.mission_wire).unwrap_or(0);
                    ap.mission_bytes(&self.mission_wire[..n]);
                }
            }
        }
        let frame = match step {
            Step::Repeat => Some(open_water(self.seq, 2.0)),
            Step::Backwards => {
                self.seq = self.seq.saturating_sub(10).max(1);
                Some(open_water(self.seq, 2.0))
            }
            Step::Nothing => None,
            _ => {
                self.seq += 1;
                let s = self.seq;
                Some(match step {
                    Step::HeadOn => head_on(s, 2.0, 60.0, 2.0),
                    Step::Quay => quay_ahead(s, 2.0, 15.0),
                    Step::Boxed => boxed_in(s, 2.5, 4.0, false),
                    Step::Clutter => clutter(s),
                    Step::Flood => plot_flood(s),
                    Step::WrongVessel => SensorFrame {
                        vessel_id: 9,
                        ..open_water(s, 2.0)
                    },
                    Step::Invalid => SensorFrame {
                        goal_y: f32::NAN,
                        ..open_water(s, 2.0)
                    },
                    Step::Foreign => SensorFrame {
                        mission: self.mission.wrapping_add(100),
                        ..open_water(s, 2.0)
                    },
                    _ => open_water(s, 2.0),
                })
            }
        };
        let frame = frame.map(|f| SensorFrame {
            mission: if matches!(step, Step::Foreign) {
                f.mission
            } else {
                self.mission
            },
            ..f
        });
        let mut out = [Command::default(); 2];
        for (ap, o) in aps.iter_mut().zip(out.iter_mut()) {
            *o = match frame {
                None => ap.tick(now, FrameInput::Nothing),
                Some(f) if self.in_process && !matches!(step, Step::Crc | Step::Truncated) => {
                    ap.tick_frame(now, &f)
                }
                Some(f) => {
                    let n = f.encode_unvalidated(&mut self.wire).unwrap_or(0);
                    if matches!(step, Step::Crc) {
                        self.wire[200] ^= 0x01;
                    }
                    let len = if matches!(step, Step::Truncated) {
                        n - 3
                    } else {
                        n
                    };
                    ap.tick(now, FrameInput::Bytes(&self.wire[..len]))
                }
            };
            let _ = ap.status();
        }
        out
    }
}

#[test]
fn the_tick_never_allocates_on_any_path() {
    // Construction allocates (outside the counted region). No mission yet: the
    // script gives the first.
    let mut small = Autopilot::from_policy(&trigger_policy(), config()).unwrap();
    let mut big =
        Autopilot::from_policy(&random_policy(128, 128, [128, 128], 4), config()).unwrap();
    let mut driver = Driver {
        seq: 0,
        tick: 0,
        wire: [0u8; SensorFrame::WIRE_LEN],
        mission_wire: [0u8; Mission::WIRE_LEN],
        in_process: false,
        mission: 0,
        issue: 0,
    };
    let mut seen = [Reasons::NONE; 2];
    let mut modes = [[false; 3]; 2];
    let mut ticks = 0u64;
    let (_, allocations) = counted(|| {
        let mut aps = [&mut small, &mut big];
        while ticks < 100_000 {
            for &(step, n) in CYCLE {
                for _ in 0..n {
                    let cmds = driver.step(step, &mut aps);
                    for (k, c) in cmds.iter().enumerate() {
                        seen[k] = seen[k].with(c.reasons);
                        modes[k][c.mode as usize] = true;
                        assert!(c.yaw_rate.is_finite() && c.surge_speed.is_finite());
                    }
                    ticks += 1;
                }
            }
            driver.in_process = !driver.in_process;
        }
    });
    assert_eq!(
        allocations, 0,
        "the tick allocated {allocations} times in {ticks} ticks"
    );

    // Every path was taken: each reason bit on the small (scripted) policy; on the big
    // (random) one every failsafe cause but the non-finite output, and the land and
    // no-safe overrides (whether its own command meets the head-on target is up to its
    // weights), every mode on both.
    assert_eq!(seen[0], Reasons::ALL, "reasons seen: {:#x}", seen[0].0);
    let big_needs =
        Reasons(Reasons::ALL.0 & !Reasons::POLICY_NON_FINITE.0 & !Reasons::SHIELD_VESSEL.0);
    assert!(
        seen[1].contains(big_needs),
        "reasons seen: {:#x}",
        seen[1].0
    );
    assert!(modes.iter().all(|m| m.iter().all(|&x| x)), "{modes:?}");
    let s = small.status();
    assert!(s.ticks >= 100_000);
    for (name, v) in [
        ("frames_ok", s.frames_ok),
        ("frames_crc", s.frames_crc),
        ("frames_malformed", s.frames_malformed),
        ("frames_invalid", s.frames_invalid),
        ("frames_out_of_order", s.frames_out_of_order),
        ("stale_events", s.stale_events),
        ("stuck_events", s.stuck_events),
        ("policy_non_finite", s.policy_non_finite),
        ("shield_overrides", s.shield_overrides),
        ("failsafe_ticks", s.failsafe_ticks),
        ("missions_accepted", s.missions_accepted),
        ("missions_refused", s.missions_refused),
        ("frames_foreign_mission", s.frames_foreign_mission),
    ] {
        assert!(v > 0, "{name} never counted");
    }
    assert!(matches!(
        small.last_command().mode,
        Mode::Autonomous | Mode::ShieldOverride
    ));

    // The counter is live: a deliberate allocation in the counted region is seen.
    let (v, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(v.len(), 16);
    assert!(n >= 1, "the counting allocator did not see an allocation");
}
