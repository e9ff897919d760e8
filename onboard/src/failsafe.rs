//! The failsafe state machine: judges each tick's sensor input and the policy's output,
//! latches the vessel into its minimum-risk state on any fault and releases it only after
//! enough consecutive good frames. Invariant: time enters only as the `now_ns` argument
//! (an injected clock: no `Instant` inside), so every behaviour is table-testable; the
//! state is a handful of integers, updated without allocation or panic.
//!
//! # Causes (each a [`Reasons`] flag and a counter)
//!
//! | cause | condition | reason | counter |
//! |---|---|---|---|
//! | no mission yet | no [`Mission`](portpilot_protocol::Mission) accepted since start | `NO_MISSION` (with `STALE_SENSORS`) | — |
//! | no frame yet | no fresh frame since start | `STALE_SENSORS` | — |
//! | stale | `now - arrival of the last fresh frame > stale_timeout_ns` | `STALE_SENSORS` | `stale_events` (entries) |
//! | late | `seq` at most `reorder_window` below the last fresh frame's, stamp not later: a frame overtaken in flight, ignored (held over), not a fault | — | `frames_out_of_order` |
//! | backwards | `seq` further below the last fresh frame's, or `seq` above it with an earlier source stamp | `SEQ_BACKWARDS` | `frames_out_of_order` |
//! | stuck | `stuck_frames` consecutive deliveries that do not advance: the same `seq`, or a new `seq` with the same source stamp | `SEQ_STUCK` | `stuck_events` (entries); repeats of a `seq` also count in `frames_out_of_order` |
//! | invalid | a frame that decoded but has a non-finite or out-of-range field | `INVALID_FRAME` | `frames_invalid` |
//! | implausible stamp | a source stamp above [`MAX_STAMP_NS`], or one that runs ahead of the reference frame's by more than the autopilot's clock advanced since that frame's arrival plus `max_stamp_lead_ns` | `INVALID_FRAME` | `frames_invalid` |
//! | decode burst | `decode_burst` decoding failures (CRC or other) with no decodable frame between them | `CRC_FAILURE` | `frames_crc`, `frames_malformed` (every failure) |
//! | policy | the network produced a non-finite mean or value | `POLICY_NON_FINITE` | `policy_non_finite` |
//!
//! A *fresh* frame is a decoded, valid frame of the active mission whose `seq` and
//! source stamp both advance past the last fresh frame's, by a plausible amount
//! (`frames_ok` counts them).
//! Freshness is timed by arrival on the autopilot's clock, never by the source stamp, so
//! the two clocks need no common origin (only about the same rate, see *Timestamp
//! plausibility*).
//! A single repeat or decoding failure below its threshold is not a fault: the tick holds
//! the previous command ([`Verdict::Hold`]), as it does when nothing new arrived, until the
//! stale timeout decides.
//!
//! A frame that goes backwards re-bases the sequence (the source restarted), so the
//! restarted stream can recover the vessel.
//!
//! # Timestamp plausibility
//!
//! A source stamp is checked against two references before its frame can count:
//!
//! - **the local clock**: a stamp above [`MAX_STAMP_NS`] is refused outright. No
//!   working clock reads that (it is `i64::MAX` ns, the year 2262 on a Unix clock), and
//!   a clock that starts there has no room left to run: on the frame schedule, where the
//!   frames are the autopilot's clock, one such frame would move the clock to where the
//!   watchdog's ticks saturate and the silence after it could never go stale.
//! - **the previous frame**: against the reference frame (the last fresh or re-basing
//!   one), a stamp may advance by at most the time the autopilot's clock advanced since
//!   that frame arrived, plus `max_stamp_lead_ns`. The two clocks need no common origin,
//!   only about the same rate.
//!
//! An implausible frame latches the failsafe as an invalid frame and is not run. One
//! that runs too far ahead re-bases the sequence, as a backwards one does (a source
//! whose clock stepped can recover the vessel; a forged frame costs a latch and a
//! recovery, and cannot silence the watchdog). [`Failsafe::arrival_time`] gives the
//! frame schedule its clock: the stamp, advanced from the reference frame, only as far
//! as these checks allow.
//!
//! # Missions
//!
//! The active mission is set by [`Failsafe::start_mission`] alone, which the autopilot
//! calls for an accepted `Mission` message from the mission authority; nothing in a
//! frame can change it. A frame tagged with another mission number (a replayed frame of
//! an earlier voyage, a frame in flight across a mission change, a forgery) is dropped
//! and counted in `frames_foreign_mission`: it is neither fresh nor a fault, it does not
//! touch the sequence, the stuck and backwards checks, the clock or the policy, so it
//! cannot hold off staleness either. (Were a frame's number enough to start a voyage,
//! a replayed frame of another voyage interleaved with the live stream would make every
//! live frame after it read as new, so stuck and backwards detection would never fire,
//! and the policy would be reset every tick.)
//!
//! A mission change is not a fault and does not release a latch. The next frame of the
//! new mission is fresh whatever its `seq` and stamp (the source may restart both with
//! the voyage), the sequence re-bases on it, on the frame schedule the clock takes its
//! stamp ([`Failsafe::arrival_time`]), and the first tick to run the policy after the
//! change runs it from a zero state ([`Verdict::Run`]`{ reset_policy: true }`). Until
//! that frame arrives the last command is held, as for any tick with nothing new, and
//! the stale timeout bounds how long.
//!
//! Before the first mission the vessel has no orders: every tick commands the
//! minimum-risk state with `NO_MISSION` (and `STALE_SENSORS`: no frame can be fresh
//! without a mission), and frames are dropped as foreign. The first fresh frame after
//! the first mission releases the start-up latch at once, as below.
//!
//! Gaps in `seq` between fresh frames of one mission count in `frames_missed` (a lost
//! frame is ridden out on the held command; staleness decides when too many are lost).
//!
//! # Latch and recovery
//!
//! The autopilot starts latched on "no frame yet". That is an absence, not a fault: the
//! first fresh frame releases it at once and runs the policy from a zero state. Every
//! later latch needs the full recovery count.
//!
//! Any cause latches the failsafe: every following tick commands the minimum-risk state
//! ([`MIN_RISK_YAW_RATE`], [`MIN_RISK_SURGE`]) with the latched causes as reasons. A
//! fault on a latched tick adds its reason and restarts the recovery count. The count
//! advances by one for each fresh frame on a fault-free tick (ticks with nothing new
//! neither count nor reset it; staleness bounds them); when it reaches `recovery_frames`
//! the latch releases on that very tick, which runs the policy with
//! [`Verdict::Run`]`{ reset_policy: true }`: the LSTM starts from a zero state, as at an
//! episode start, instead of from a memory of the world before the fault. Latched ticks
//! without a fault this tick add [`Reasons::RECOVERING`].
//!
//! # The minimum-risk command
//!
//! Surge demand 0 and yaw-rate demand 0: the low-level controller stops turning and brings
//! the vessel to rest on (about) its present heading — it neither holds a stale course
//! into danger nor manoeuvres on data that cannot be trusted. It is what the vessel does
//! before the first frame too.

use portpilot_protocol::Reasons;

/// Yaw-rate demand of the minimum-risk command, rad/s: stop turning.
pub const MIN_RISK_YAW_RATE: f32 = 0.0;

/// Surge demand of the minimum-risk command, m/s: stop.
pub const MIN_RISK_SURGE: f32 = 0.0;

/// Failsafe thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FailsafeConfig {
    /// Longest time since the arrival of the last fresh frame before the sensors count
    /// as stale, ns. Default 3 ticks (1.5 s at 0.5 s): one lost frame or two are ridden
    /// out on the held command, a third is a dead link — at 2 m/s, 3 m travelled blind.
    pub stale_timeout_ns: u64,
    /// Consecutive deliveries that do not advance before the source counts as frozen.
    /// Default 3: a repeated frame is a glitch; three in a row is a stuck driver.
    pub stuck_frames: u32,
    /// Decoding failures (CRC or other) with no decodable frame between them before the
    /// link counts as corrupt. Default 3.
    pub decode_burst: u32,
    /// Consecutive fresh frames that release the latch. Default 4 (2 s at 0.5 s): the
    /// stream has been steady for longer than the stale timeout.
    pub recovery_frames: u32,
    /// How far below the last fresh frame's `seq` a frame may be and still count as
    /// overtaken in flight (ignored) rather than a source restart (a fault). Default 8:
    /// the reordering a network can produce in a few ticks; a real restart begins a new
    /// mission or falls further back.
    pub reorder_window: u64,
    /// How far a frame's source stamp may run ahead of the reference frame's, beyond
    /// the time the autopilot's clock advanced since that frame arrived, ns (see
    /// *Timestamp plausibility*). Default 60 s: more than two working clocks drift
    /// apart over any gap the stale timeout lets pass, and more than a lockstep
    /// simulator leaves between a vessel's frames when it holds the vessel partitioned
    /// for up to 120 ticks (the frames are the clock there).
    pub max_stamp_lead_ns: u64,
}

/// The latest plausible source stamp, ns: `i64::MAX` (see *Timestamp plausibility*).
pub const MAX_STAMP_NS: u64 = i64::MAX as u64;

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self::for_tick(portpilot_protocol::TICK_PERIOD_NS)
    }
}

impl FailsafeConfig {
    /// The defaults for a tick period `tick_period_ns` (stale timeout = 3 ticks).
    pub const fn for_tick(tick_period_ns: u64) -> Self {
        Self {
            stale_timeout_ns: 3 * tick_period_ns,
            stuck_frames: 3,
            decode_burst: 3,
            recovery_frames: 4,
            reorder_window: 8,
            max_stamp_lead_ns: 60_000_000_000,
        }
    }

    /// The first unusable parameter, if any.
    pub fn check(&self) -> Result<(), &'static str> {
        if self.stale_timeout_ns == 0 {
            return Err("failsafe.stale_timeout_ns must be positive");
        }
        if self.stuck_frames == 0 {
            return Err("failsafe.stuck_frames must be at least 1");
        }
        if self.decode_burst == 0 {
            return Err("failsafe.decode_burst must be at least 1");
        }
        if self.recovery_frames == 0 {
            return Err("failsafe.recovery_frames must be at least 1");
        }
        if self.max_stamp_lead_ns == 0 || self.max_stamp_lead_ns > MAX_STAMP_NS {
            return Err("failsafe.max_stamp_lead_ns must be in [1, i64::MAX] ns");
        }
        Ok(())
    }
}

/// What this tick's input was, as the decoder saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameEvent {
    /// Nothing new arrived since the last tick.
    Nothing,
    /// A message failed its CRC.
    CrcError,
    /// A message failed decoding for another reason (length, magic, version, kind,
    /// schema, or another vessel's id).
    Malformed,
    /// A message decoded but a field is non-finite or out of range.
    Invalid,
    /// A decoded, valid frame with its header's sequence number and source stamp and
    /// its mission number.
    Frame {
        /// Sequence number.
        seq: u64,
        /// Source timestamp, ns.
        stamp_ns: u64,
        /// Mission (voyage) number.
        mission: u32,
    },
}

/// What the autopilot does this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Run the policy on this tick's (fresh) frame; reset the LSTM first if
    /// `reset_policy` (the latch has just released).
    Run {
        /// Reset the recurrent state before the step.
        reset_policy: bool,
    },
    /// Nothing new and usable, nothing wrong yet: repeat the previous command.
    Hold,
    /// Command the minimum-risk state, with these reasons.
    Failsafe(Reasons),
}

/// Fault counters since start (the matching fields of `portpilot_protocol::Status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FailsafeCounters {
    /// Fresh, valid frames accepted.
    pub frames_ok: u64,
    /// Messages that failed their CRC.
    pub frames_crc: u64,
    /// Messages that failed decoding otherwise.
    pub frames_malformed: u64,
    /// Frames with a non-finite or out-of-range field.
    pub frames_invalid: u64,
    /// Frames ignored because their sequence went backwards or repeated.
    pub frames_out_of_order: u64,
    /// Frames never received: `seq` gaps between fresh frames of one mission.
    pub frames_missed: u64,
    /// Decoded, valid frames dropped for carrying another mission than the active one
    /// (or arriving before the first mission).
    pub frames_foreign_mission: u64,
    /// Entries into the stale condition (after at least one fresh frame).
    pub stale_events: u64,
    /// Entries into the stuck condition.
    pub stuck_events: u64,
    /// Non-finite policy outputs.
    pub policy_non_finite: u64,
    /// Ticks that commanded the minimum-risk state.
    pub failsafe_ticks: u64,
}

/// The failsafe state machine (see the module docs).
#[derive(Debug, Clone)]
pub struct Failsafe {
    config: FailsafeConfig,
    /// Autopilot time of the last fresh frame's arrival.
    last_fresh_ns: Option<u64>,
    /// `(seq, stamp)` of the last fresh (or re-basing) frame: the reference frame.
    last: Option<(u64, u64)>,
    /// Autopilot time of the reference frame's arrival.
    last_ref_ns: u64,
    /// The active mission (set only by [`Failsafe::start_mission`]).
    mission: Option<u32>,
    /// The active mission changed and the policy has not run since: the next run
    /// starts from a zero state.
    new_mission: bool,
    /// Whether the stale condition held on the previous tick (for counting entries).
    stale: bool,
    /// Consecutive non-advancing deliveries.
    stuck_run: u32,
    /// Whether the stuck condition holds (for counting entries).
    stuck: bool,
    /// Decoding failures since the last decodable frame.
    decode_run: u32,
    /// Latched causes; empty when not in failsafe.
    latched: Reasons,
    /// Fresh frames on fault-free ticks since the latch (or its last fault).
    good_run: u32,
    counters: FailsafeCounters,
}

impl Failsafe {
    /// A failsafe at start: latched on "no frame yet".
    pub fn new(config: FailsafeConfig) -> Self {
        Self {
            config,
            last_fresh_ns: None,
            last: None,
            last_ref_ns: 0,
            mission: None,
            new_mission: false,
            stale: false,
            stuck_run: 0,
            stuck: false,
            decode_run: 0,
            latched: Reasons::STALE_SENSORS,
            good_run: 0,
            counters: FailsafeCounters::default(),
        }
    }

    /// Makes `mission` the active mission: the autopilot has accepted a `Mission`
    /// message with this number from the mission authority (see *Missions*). From now
    /// on only frames of `mission` can be fresh; the next one re-bases the sequence,
    /// and the next run resets the policy. Starting the active mission again is a no-op.
    pub fn start_mission(&mut self, mission: u32) {
        if self.mission == Some(mission) {
            return;
        }
        self.mission = Some(mission);
        self.new_mission = true;
        self.last = None;
        self.stuck_run = 0;
        self.stuck = false;
    }

    /// The active mission's number; `None` before the first.
    pub fn active_mission(&self) -> Option<u32> {
        self.mission
    }

    /// Whether a frame of `mission` belongs to the active mission.
    pub fn is_active(&self, mission: u32) -> bool {
        self.mission == Some(mission)
    }

    /// Judges this tick's input at `now_ns` (autopilot clock) and says what to do.
    pub fn on_frame(&mut self, now_ns: u64, event: FrameEvent) -> Verdict {
        let mut fault = Reasons::NONE;
        let mut fresh = false;
        let first_frame = self.last_fresh_ns.is_none();
        match event {
            FrameEvent::Nothing => {}
            FrameEvent::CrcError => {
                self.counters.frames_crc += 1;
                self.decode_run = self.decode_run.saturating_add(1);
            }
            FrameEvent::Malformed => {
                self.counters.frames_malformed += 1;
                self.decode_run = self.decode_run.saturating_add(1);
            }
            FrameEvent::Invalid => {
                self.counters.frames_invalid += 1;
                self.decode_run = 0;
                fault = fault.with(Reasons::INVALID_FRAME);
            }
            FrameEvent::Frame { mission, .. } if !self.is_active(mission) => {
                // Not this voyage's: dropped, and nothing else (see *Missions*).
                self.counters.frames_foreign_mission =
                    self.counters.frames_foreign_mission.saturating_add(1);
            }
            FrameEvent::Frame { seq, stamp_ns, .. } => {
                self.decode_run = 0;
                if stamp_ns > MAX_STAMP_NS {
                    // No working clock reads this: refused, the sequence untouched.
                    self.counters.frames_invalid += 1;
                    fault = fault.with(Reasons::INVALID_FRAME);
                } else {
                    let lead_limit = now_ns
                        .saturating_sub(self.last_ref_ns)
                        .saturating_add(self.config.max_stamp_lead_ns);
                    match self.last {
                        None => fresh = true,
                        Some((ls, lt))
                            if seq < ls
                                && ls - seq <= self.config.reorder_window
                                && stamp_ns <= lt =>
                        {
                            // Overtaken in flight: older than what the policy already saw.
                            self.counters.frames_out_of_order += 1;
                        }
                        Some((ls, lt)) if seq < ls || (seq > ls && stamp_ns < lt) => {
                            self.counters.frames_out_of_order += 1;
                            fault = fault.with(Reasons::SEQ_BACKWARDS);
                            self.rebase(seq, stamp_ns, now_ns);
                        }
                        Some((ls, lt)) if seq == ls || stamp_ns == lt => {
                            if seq == ls {
                                self.counters.frames_out_of_order += 1;
                            }
                            self.stuck_run = self.stuck_run.saturating_add(1);
                            if self.stuck_run >= self.config.stuck_frames {
                                if !self.stuck {
                                    self.stuck = true;
                                    self.counters.stuck_events += 1;
                                }
                                fault = fault.with(Reasons::SEQ_STUCK);
                            }
                        }
                        // Both advance; the stamp must not outrun the autopilot's clock.
                        Some((_, lt)) if stamp_ns - lt > lead_limit => {
                            self.counters.frames_invalid += 1;
                            fault = fault.with(Reasons::INVALID_FRAME);
                            self.rebase(seq, stamp_ns, now_ns);
                        }
                        Some(_) => fresh = true,
                    }
                    if fresh {
                        if let Some((ls, _)) = self.last {
                            // Saturating: a forged seq near u64::MAX must not overflow the count.
                            let gap = seq.saturating_sub(ls).saturating_sub(1);
                            self.counters.frames_missed =
                                self.counters.frames_missed.saturating_add(gap);
                        }
                        self.counters.frames_ok += 1;
                        self.rebase(seq, stamp_ns, now_ns);
                        self.last_fresh_ns = Some(now_ns);
                    }
                }
            }
        }
        if self.decode_run >= self.config.decode_burst {
            fault = fault.with(Reasons::CRC_FAILURE);
        }
        let stale = match self.last_fresh_ns {
            None => true,
            Some(t) => now_ns.saturating_sub(t) > self.config.stale_timeout_ns,
        };
        if stale {
            fault = fault.with(Reasons::STALE_SENSORS);
            if !self.stale && self.last_fresh_ns.is_some() {
                self.counters.stale_events += 1;
            }
        }
        self.stale = stale;

        if fault.is_empty() && fresh && first_frame && self.latched == Reasons::STALE_SENSORS {
            // Start-up: "no frame yet" was an absence, not a fault.
            self.latched = Reasons::NONE;
            self.good_run = 0;
            self.new_mission = false;
            return Verdict::Run { reset_policy: true };
        }
        if !fault.is_empty() {
            self.latched = self.latched.with(fault);
            self.good_run = 0;
        } else if !self.latched.is_empty() && fresh {
            self.good_run = self.good_run.saturating_add(1);
            if self.good_run >= self.config.recovery_frames {
                self.latched = Reasons::NONE;
                self.good_run = 0;
                self.new_mission = false;
                return Verdict::Run { reset_policy: true };
            }
        }
        if !self.latched.is_empty() {
            self.counters.failsafe_ticks += 1;
            let mut reasons = if fault.is_empty() {
                self.latched.with(Reasons::RECOVERING)
            } else {
                self.latched
            };
            if self.mission.is_none() {
                reasons = reasons.with(Reasons::NO_MISSION);
            }
            return Verdict::Failsafe(reasons);
        }
        if fresh {
            Verdict::Run {
                reset_policy: core::mem::take(&mut self.new_mission),
            }
        } else {
            Verdict::Hold
        }
    }

    /// Makes `(seq, stamp_ns)`, arrived at `now_ns`, the reference frame.
    fn rebase(&mut self, seq: u64, stamp_ns: u64, now_ns: u64) {
        self.last = Some((seq, stamp_ns));
        self.last_ref_ns = now_ns;
        self.stuck_run = 0;
        self.stuck = false;
    }

    /// The autopilot time at which the frame schedule judges a frame stamped `stamp_ns`
    /// of `mission`, the previous tick having been at `prev_tick_ns`: the frames are the
    /// clock there, within the plausibility limits (see *Timestamp plausibility*). A
    /// frame of another mission than the active one leaves the clock where it is (the
    /// autopilot takes it to have arrived a tick period later, as any frame it cannot
    /// use). The first frame of the active mission sets the clock to its stamp. A later
    /// one advances it from the reference frame's arrival by as much as its stamp
    /// advanced over that frame's, and never moves it back: a frame whose stamp does not
    /// advance (late, repeated, restarted), and one that [`on_frame`](Self::on_frame)
    /// will refuse for its stamp, leave the clock where the previous tick put it, so no
    /// frame can wind the clock back behind the last fresh frame's arrival and hold off
    /// the stale timeout.
    pub fn arrival_time(&self, prev_tick_ns: u64, stamp_ns: u64, mission: u32) -> u64 {
        if stamp_ns > MAX_STAMP_NS {
            return prev_tick_ns;
        }
        if !self.is_active(mission) {
            return prev_tick_ns;
        }
        let Some((_, lt)) = self.last else {
            return stamp_ns;
        };
        if stamp_ns <= lt {
            return prev_tick_ns;
        }
        let lead = stamp_ns - lt;
        let limit = prev_tick_ns
            .saturating_sub(self.last_ref_ns)
            .saturating_add(self.config.max_stamp_lead_ns);
        if lead <= limit {
            self.last_ref_ns.saturating_add(lead).max(prev_tick_ns)
        } else {
            prev_tick_ns
        }
    }

    /// Reports the policy's output on a [`Verdict::Run`] tick. A non-finite output
    /// latches the failsafe and turns this tick into a failsafe tick: the returned
    /// reasons are its command's. `None` when the output was finite.
    pub fn on_policy_output(&mut self, finite: bool) -> Option<Reasons> {
        if finite {
            return None;
        }
        self.counters.policy_non_finite += 1;
        self.counters.failsafe_ticks += 1;
        self.latched = self.latched.with(Reasons::POLICY_NON_FINITE);
        self.good_run = 0;
        Some(self.latched)
    }

    /// Whether the failsafe is latched.
    pub fn is_latched(&self) -> bool {
        !self.latched.is_empty()
    }

    /// The latched causes (empty when released).
    pub fn latched(&self) -> Reasons {
        self.latched
    }

    /// Fresh frames counted towards recovery so far.
    pub fn recovery_progress(&self) -> u32 {
        self.good_run
    }

    /// The counters since start.
    pub fn counters(&self) -> FailsafeCounters {
        self.counters
    }

    /// The configuration.
    pub fn config(&self) -> FailsafeConfig {
        self.config
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 500_000_000;

    /// The verdict's shape, for table rows: `R` run, `RR` run after reset, `H` hold,
    /// `F(reasons)` failsafe.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum V {
        R,
        RR,
        H,
        F(Reasons),
    }

    fn shape(v: Verdict) -> V {
        match v {
            Verdict::Run {
                reset_policy: false,
            } => V::R,
            Verdict::Run { reset_policy: true } => V::RR,
            Verdict::Hold => V::H,
            Verdict::Failsafe(r) => V::F(r),
        }
    }

    fn fr(seq: u64) -> FrameEvent {
        FrameEvent::Frame {
            seq,
            stamp_ns: seq * T,
            mission: 0,
        }
    }

    use FrameEvent::{CrcError, Invalid, Malformed, Nothing};
    const STALE: Reasons = Reasons::STALE_SENSORS;
    const REC: Reasons = Reasons::RECOVERING;

    fn or(a: Reasons, b: Reasons) -> Reasons {
        a.with(b)
    }

    /// Runs a table of `(tick, event, expected)`; the tick index is the time in ticks.
    fn run(fs: &mut Failsafe, rows: &[(u64, FrameEvent, V)]) {
        for (i, &(tick, ev, want)) in rows.iter().enumerate() {
            let got = shape(fs.on_frame(tick * T, ev));
            assert_eq!(got, want, "row {i}: tick {tick}, {ev:?}");
        }
    }

    /// Four fresh frames from `seq` at ticks from `tick`: the startup / recovery run.
    fn warm_up(fs: &mut Failsafe, tick: u64, seq: u64, latched: Reasons) {
        let f = V::F(or(latched, REC));
        run(
            fs,
            &[
                (tick, fr(seq), f),
                (tick + 1, fr(seq + 1), f),
                (tick + 2, fr(seq + 2), f),
                (tick + 3, fr(seq + 3), V::RR),
            ],
        );
    }

    /// A failsafe whose active mission is 0 (the frames of [`fr`]).
    fn on_mission_0() -> Failsafe {
        let mut fs = Failsafe::new(FailsafeConfig::default());
        fs.start_mission(0);
        fs
    }

    fn started() -> Failsafe {
        let mut fs = on_mission_0();
        run(
            &mut fs,
            &[
                (0, Nothing, V::F(STALE)),
                (1, fr(1), V::RR),
                (2, fr(2), V::R),
                (3, fr(3), V::R),
                (4, fr(4), V::R),
            ],
        );
        fs
    }

    #[test]
    fn no_frame_yet_is_failsafe_and_the_first_frame_releases_with_a_reset() {
        let mut fs = on_mission_0();
        run(
            &mut fs,
            &[
                (0, Nothing, V::F(STALE)),
                (1, Nothing, V::F(STALE)),
                (2, CrcError, V::F(STALE)),
                (3, fr(10), V::RR),
                (4, fr(11), V::R),
                (5, fr(13), V::R),
            ],
        );
        let c = fs.counters();
        assert_eq!(c.frames_ok, 3);
        assert_eq!(c.failsafe_ticks, 3);
        assert_eq!(c.frames_missed, 1, "seq 12 never arrived");
        assert_eq!(c.stale_events, 0, "start-up is not a stale event");
        assert!(!fs.is_latched());
    }

    #[test]
    fn a_start_up_fault_needs_the_full_recovery() {
        let mut fs = on_mission_0();
        run(
            &mut fs,
            &[(0, Invalid, V::F(or(STALE, Reasons::INVALID_FRAME)))],
        );
        warm_up(&mut fs, 1, 1, or(STALE, Reasons::INVALID_FRAME));
        assert!(!fs.is_latched());
    }

    fn m(seq: u64, stamp_ns: u64, mission: u32) -> FrameEvent {
        FrameEvent::Frame {
            seq,
            stamp_ns,
            mission,
        }
    }

    #[test]
    fn a_mission_change_rebases_and_resets_the_policy_without_a_fault() {
        let mut fs = started();
        // A frame of mission 1 before the change is foreign: dropped, nothing else.
        run(&mut fs, &[(5, m(1, 0, 1), V::H)]);
        assert_eq!(fs.counters().frames_foreign_mission, 1);
        fs.start_mission(1);
        assert_eq!(fs.active_mission(), Some(1));
        run(
            &mut fs,
            &[
                // A frame of the old mission still in flight is foreign now.
                (6, fr(5), V::H),
                // Seq and stamp restart with mission 1: fresh, policy reset.
                (6, m(1, 0, 1), V::RR),
                (7, m(2, T, 1), V::R),
                // Mission 1 again with a backwards seq is a fault as before.
                (8, m(1, 2 * T, 1), V::F(Reasons::SEQ_BACKWARDS)),
            ],
        );
        let c = fs.counters();
        assert_eq!(c.frames_out_of_order, 1);
        assert_eq!(c.frames_foreign_mission, 2);
        assert_eq!(c.frames_missed, 0, "a restart is not a gap");
        // Starting the active mission again changes nothing.
        fs.start_mission(1);
        run(
            &mut fs,
            &[(9, m(2, 3 * T, 1), V::F(or(Reasons::SEQ_BACKWARDS, REC)))],
        );
        // A new mission does not release a latch; its first run after the release
        // resets the policy (the release does anyway).
        fs.start_mission(2);
        run(
            &mut fs,
            &[
                (10, m(1, 0, 2), V::F(or(Reasons::SEQ_BACKWARDS, REC))),
                (11, m(2, T, 2), V::F(or(Reasons::SEQ_BACKWARDS, REC))),
                (12, m(3, 2 * T, 2), V::RR),
                (13, m(4, 3 * T, 2), V::R),
            ],
        );
    }

    /// Issue 19, item 2: a replayed frame tagged with another mission, interleaved with
    /// the live stream, is dropped and counted; it neither makes the live frames fresh
    /// again nor resets the policy, so a frozen live source is still found stuck and a
    /// restarted one backwards, and silence still goes stale.
    #[test]
    fn frames_of_another_mission_interleaved_with_the_live_stream_change_nothing() {
        let replayed = m(900, 900 * T, 7);
        let stuck = Reasons::SEQ_STUCK;
        let mut fs = started();
        run(
            &mut fs,
            &[
                (5, fr(5), V::R),
                (5, replayed, V::H),
                (6, fr(6), V::R),
                (6, replayed, V::H),
                // The live source freezes at seq 6: three repeats, stuck as ever.
                (7, fr(6), V::H),
                (7, replayed, V::H),
                (8, fr(6), V::H),
                (8, replayed, V::H),
                (9, fr(6), V::F(stuck)),
                (9, replayed, V::F(or(stuck, REC))),
                // 10 - 6 = 4 ticks since the last fresh frame: stale as well.
                (10, replayed, V::F(or(stuck, STALE))),
            ],
        );
        let c = fs.counters();
        assert_eq!((c.stuck_events, c.frames_foreign_mission), (1, 6));
        assert_eq!(fs.active_mission(), Some(0), "no frame changes the mission");

        // Backwards: the live stream jumps back past the reorder window.
        let mut fs = started();
        run(
            &mut fs,
            &[
                (5, fr(30), V::R),
                (5, replayed, V::H),
                (6, fr(2), V::F(Reasons::SEQ_BACKWARDS)),
            ],
        );
        // Silence of the live stream goes stale however many foreign frames arrive.
        let mut fs = started();
        run(
            &mut fs,
            &[
                (5, replayed, V::H),
                (6, replayed, V::H),
                (7, replayed, V::H),
                (8, replayed, V::F(STALE)),
            ],
        );
        assert_eq!(fs.counters().stale_events, 1);
    }

    #[test]
    fn before_the_first_mission_every_tick_is_a_stop_and_frames_are_foreign() {
        let mut fs = Failsafe::new(FailsafeConfig::default());
        let none = or(STALE, Reasons::NO_MISSION);
        run(
            &mut fs,
            &[
                (0, Nothing, V::F(none)),
                (1, fr(1), V::F(none)),
                (2, fr(2), V::F(none)),
                (3, CrcError, V::F(none)),
            ],
        );
        let c = fs.counters();
        assert_eq!((c.frames_ok, c.frames_foreign_mission), (0, 2));
        assert_eq!((c.stale_events, c.failsafe_ticks), (0, 4));
        assert_eq!(
            fs.arrival_time(3 * T, 9 * T, 0),
            3 * T,
            "no clock from them"
        );
        // The first mission, then its first frame: released at once, from a zero state.
        fs.start_mission(0);
        run(&mut fs, &[(4, Nothing, V::F(STALE)), (5, fr(3), V::RR)]);
        assert_eq!(fs.counters().frames_missed, 0);
    }

    #[test]
    fn stale_beyond_timeout_then_recovery_then_retrigger() {
        let mut fs = started();
        // Last fresh frame at tick 4; 3 ticks of silence are held, the 4th is stale.
        run(
            &mut fs,
            &[
                (5, Nothing, V::H),
                (6, Nothing, V::H),
                (7, Nothing, V::H),
                (8, Nothing, V::F(STALE)),
                (9, Nothing, V::F(STALE)),
            ],
        );
        assert_eq!(fs.counters().stale_events, 1);
        // Frames resume: recovering; a silent tick in between neither counts nor resets.
        run(
            &mut fs,
            &[
                (10, fr(5), V::F(or(STALE, REC))),
                (11, fr(6), V::F(or(STALE, REC))),
                (12, Nothing, V::F(or(STALE, REC))),
                (13, fr(7), V::F(or(STALE, REC))),
                (14, fr(8), V::RR),
                (15, fr(9), V::R),
            ],
        );
        // Re-trigger: a second stale period is a second event.
        run(
            &mut fs,
            &[
                (16, Nothing, V::H),
                (17, Nothing, V::H),
                (18, Nothing, V::H),
                (19, Nothing, V::F(STALE)),
            ],
        );
        assert_eq!(fs.counters().stale_events, 2);
    }

    #[test]
    fn stale_during_recovery_restarts_the_count() {
        let mut fs = started();
        run(&mut fs, &[(5, Invalid, V::F(Reasons::INVALID_FRAME))]);
        let inv = Reasons::INVALID_FRAME;
        run(
            &mut fs,
            &[
                (6, fr(6), V::F(or(inv, REC))),
                (7, fr(7), V::F(or(inv, REC))),
                (8, Nothing, V::F(or(inv, REC))),
                (9, Nothing, V::F(or(inv, REC))),
                (10, Nothing, V::F(or(inv, REC))),
                // 11 - 7 = 4 ticks > 3: stale while latched.
                (11, Nothing, V::F(or(inv, STALE))),
                (12, fr(8), V::F(or(or(inv, STALE), REC))),
                (13, fr(9), V::F(or(or(inv, STALE), REC))),
                (14, fr(10), V::F(or(or(inv, STALE), REC))),
                (15, fr(11), V::RR),
            ],
        );
        assert_eq!(fs.counters().stale_events, 1);
        assert_eq!(fs.counters().frames_invalid, 1);
    }

    #[test]
    fn sequence_backwards_latches_rebases_and_recovers() {
        let mut fs = started();
        let back = Reasons::SEQ_BACKWARDS;
        run(
            &mut fs,
            &[
                (5, fr(5), V::R),
                // Overtaken in flight (within the reorder window): ignored, held over.
                (6, fr(3), V::H),
                (7, fr(30), V::R),
                (8, fr(2), V::F(back)),
                // The restarted stream continues from 2 and recovers.
                (9, fr(3), V::F(or(back, REC))),
                (10, fr(4), V::F(or(back, REC))),
                (11, fr(5), V::F(or(back, REC))),
                (12, fr(6), V::RR),
            ],
        );
        assert_eq!(fs.counters().frames_out_of_order, 2);
        assert_eq!(fs.counters().frames_missed, 24, "6..=29 never arrived");
        // A later seq with an earlier source stamp is backwards too.
        run(
            &mut fs,
            &[(
                13,
                FrameEvent::Frame {
                    seq: 7,
                    stamp_ns: 0,
                    mission: 0,
                },
                V::F(back),
            )],
        );
        assert_eq!(fs.counters().frames_out_of_order, 3);
    }

    #[test]
    fn sequence_stuck_after_three_repeats_and_recovers_when_it_advances() {
        let mut fs = started();
        let stuck = Reasons::SEQ_STUCK;
        run(
            &mut fs,
            &[
                (5, fr(5), V::R),
                (6, fr(5), V::H),
                (7, fr(5), V::H),
                (8, fr(5), V::F(stuck)),
                (9, fr(5), V::F(or(stuck, STALE))),
                (10, fr(6), V::F(or(or(stuck, STALE), REC))),
                (11, fr(7), V::F(or(or(stuck, STALE), REC))),
                (12, fr(8), V::F(or(or(stuck, STALE), REC))),
                (13, fr(9), V::RR),
            ],
        );
        let c = fs.counters();
        assert_eq!(c.stuck_events, 1);
        assert_eq!(c.frames_out_of_order, 4);
        // A source whose counter runs but whose clock is frozen is stuck as well.
        let frozen = |seq| FrameEvent::Frame {
            seq,
            stamp_ns: 9 * T,
            mission: 0,
        };
        run(
            &mut fs,
            &[
                (14, frozen(10), V::H),
                (15, frozen(11), V::H),
                (16, frozen(12), V::F(stuck)),
            ],
        );
        assert_eq!(fs.counters().stuck_events, 2);
        assert_eq!(fs.counters().frames_out_of_order, 4, "seq advanced");
    }

    #[test]
    fn one_repeat_is_a_glitch_not_a_fault() {
        let mut fs = started();
        run(
            &mut fs,
            &[
                (5, fr(5), V::R),
                (6, fr(5), V::H),
                (7, fr(6), V::R),
                (8, fr(6), V::H),
                (9, fr(6), V::H),
                (10, fr(7), V::R),
            ],
        );
        assert_eq!(fs.counters().stuck_events, 0);
        assert_eq!(fs.counters().frames_out_of_order, 3);
    }

    #[test]
    fn invalid_frame_latches_immediately() {
        let mut fs = started();
        let inv = Reasons::INVALID_FRAME;
        run(&mut fs, &[(5, Invalid, V::F(inv)), (6, Invalid, V::F(inv))]);
        warm_up(&mut fs, 7, 5, inv);
        assert_eq!(fs.counters().frames_invalid, 2);
    }

    #[test]
    fn decode_failures_are_counted_and_a_burst_latches() {
        let mut fs = started();
        let crc = Reasons::CRC_FAILURE;
        // Two failures between good frames are ridden out.
        run(
            &mut fs,
            &[
                (5, CrcError, V::H),
                (6, Malformed, V::H),
                (7, fr(5), V::R),
                (8, CrcError, V::H),
                (9, CrcError, V::H),
                (10, Malformed, V::F(crc)),
                (11, CrcError, V::F(or(crc, STALE))),
            ],
        );
        warm_up(&mut fs, 12, 6, or(crc, STALE));
        let c = fs.counters();
        assert_eq!((c.frames_crc, c.frames_malformed), (4, 2));
    }

    #[test]
    fn non_finite_policy_output_latches_on_its_own_tick() {
        let mut fs = started();
        assert_eq!(shape(fs.on_frame(5 * T, fr(5))), V::R);
        assert_eq!(fs.on_policy_output(true), None);
        assert_eq!(shape(fs.on_frame(6 * T, fr(6))), V::R);
        assert_eq!(fs.on_policy_output(false), Some(Reasons::POLICY_NON_FINITE));
        let p = Reasons::POLICY_NON_FINITE;
        warm_up(&mut fs, 7, 7, p);
        // Re-trigger on the release tick itself.
        assert_eq!(shape(fs.on_frame(11 * T, fr(11))), V::R);
        assert_eq!(fs.on_policy_output(false), Some(p));
        let c = fs.counters();
        assert_eq!(c.policy_non_finite, 2);
        // Start-up (1 tick) + the first fault tick + 3 recovering + the second fault tick.
        assert_eq!(c.failsafe_ticks, 1 + 1 + 3 + 1);
    }

    #[test]
    fn a_fault_during_recovery_adds_its_reason_and_restarts_the_count() {
        let mut fs = started();
        let inv = Reasons::INVALID_FRAME;
        let crc = Reasons::CRC_FAILURE;
        run(
            &mut fs,
            &[
                (5, Invalid, V::F(inv)),
                (6, fr(5), V::F(or(inv, REC))),
                (7, fr(6), V::F(or(inv, REC))),
                (8, fr(7), V::F(or(inv, REC))),
                (9, CrcError, V::F(or(inv, REC))),
                (10, CrcError, V::F(or(inv, REC))),
                (11, CrcError, V::F(or(inv, crc))),
            ],
        );
        assert_eq!(fs.recovery_progress(), 0);
        warm_up(&mut fs, 12, 8, or(inv, crc));
    }

    #[test]
    fn clock_going_backwards_is_not_stale_and_does_not_panic() {
        let mut fs = started();
        assert_eq!(shape(fs.on_frame(2 * T, Nothing)), V::H);
        assert_eq!(shape(fs.on_frame(0, fr(5))), V::R);
    }

    fn at(seq: u64, stamp_ns: u64) -> FrameEvent {
        FrameEvent::Frame {
            seq,
            stamp_ns,
            mission: 0,
        }
    }

    /// Issue 19, item 1: a stamp no working clock reads is refused, and the sequence it
    /// claims is not taken up: the stream goes on from the last good frame.
    #[test]
    fn a_stamp_beyond_max_stamp_is_refused_and_the_silence_after_it_goes_stale() {
        let mut fs = started();
        let inv = Reasons::INVALID_FRAME;
        run(
            &mut fs,
            &[
                (5, at(5, u64::MAX - 1), V::F(inv)),
                (6, Nothing, V::F(or(inv, REC))),
                (7, Nothing, V::F(or(inv, REC))),
                // 8 - 4 = 4 ticks since the last fresh frame: stale, and counted.
                (8, Nothing, V::F(or(inv, STALE))),
            ],
        );
        let c = fs.counters();
        assert_eq!((c.frames_invalid, c.stale_events, c.frames_ok), (1, 1, 4));
        // Frames 5.. resume from the last good frame (seq 4), not from the refused one.
        warm_up(&mut fs, 9, 5, or(inv, STALE));
        assert_eq!(fs.counters().frames_out_of_order, 0);
    }

    /// Issue 19, item 1: a stamp may not run ahead of the previous frame's by more than
    /// the local clock advanced plus `max_stamp_lead_ns`; such a frame is refused and
    /// re-bases the sequence, so a source whose clock really stepped recovers.
    #[test]
    fn a_stamp_running_ahead_of_the_local_clock_is_refused_and_rebases() {
        let mut fs = started();
        let lead = fs.config().max_stamp_lead_ns;
        let inv = Reasons::INVALID_FRAME;
        // One tick of local time, one tick plus the whole allowance of stamp: accepted.
        run(&mut fs, &[(5, at(5, 5 * T + lead), V::R)]);
        // One nanosecond more than the allowance: refused.
        run(&mut fs, &[(6, at(6, 6 * T + 2 * lead + 1), V::F(inv))]);
        assert_eq!(fs.counters().frames_invalid, 1);
        // The stepped source carries on from its new stamps and recovers the vessel.
        let stepped = |k: u64| at(6 + k, (6 + k) * T + 2 * lead + 1);
        run(
            &mut fs,
            &[
                (7, stepped(1), V::F(or(inv, REC))),
                (8, stepped(2), V::F(or(inv, REC))),
                (9, stepped(3), V::F(or(inv, REC))),
                (10, stepped(4), V::RR),
            ],
        );
        // A long gap on the local clock allows a long lead: the source's clock ran on
        // too. (No tick ran in between, so nothing went stale.)
        run(&mut fs, &[(200, at(11, 200 * T + 2 * lead + 1), V::R)]);
        assert_eq!(fs.counters().frames_invalid, 1);
    }

    #[test]
    fn arrival_time_follows_plausible_stamps_and_never_winds_the_clock_back() {
        let mut fs = on_mission_0();
        let lead = fs.config().max_stamp_lead_ns;
        // The first frame sets the clock, whatever its origin (below the limit).
        assert_eq!(fs.arrival_time(0, 7_000 * T, 0), 7_000 * T);
        assert_eq!(fs.arrival_time(0, MAX_STAMP_NS + 1, 0), 0);
        fs.on_frame(7_000 * T, at(1, 7_000 * T));
        // Advancing stamps advance it.
        assert_eq!(fs.arrival_time(7_000 * T, 7_001 * T, 0), 7_001 * T);
        // Too far ahead: the clock stays.
        assert_eq!(
            fs.arrival_time(7_000 * T, 7_000 * T + lead + 1, 0),
            7_000 * T
        );
        // After a watchdog advance of 10 ticks, a lead of that much more is plausible.
        assert_eq!(
            fs.arrival_time(7_010 * T, 7_010 * T + lead, 0),
            7_010 * T + lead
        );
        // A stamp behind the reference (late, repeated, restarted) leaves the clock.
        assert_eq!(fs.arrival_time(7_003 * T, 0, 0), 7_003 * T);
        assert_eq!(fs.arrival_time(7_003 * T, 7_000 * T, 0), 7_003 * T);
        // A source slower than the watchdog does not move it back either.
        assert_eq!(fs.arrival_time(7_005 * T, 7_001 * T, 0), 7_005 * T);
        // A frame of another mission does not move it.
        assert_eq!(fs.arrival_time(7_003 * T, 2 * T, 1), 7_003 * T);
        // An accepted new mission starts its own clock at its first frame.
        fs.start_mission(1);
        assert_eq!(fs.arrival_time(7_003 * T, 2 * T, 1), 2 * T);
        assert_eq!(fs.arrival_time(7_003 * T, 2 * T, 0), 7_003 * T);
    }

    /// A small seeded generator (SplitMix64) for the property below.
    struct Mix(u64);

    impl Mix {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
    }

    /// Issue 19, item 1, as a property of the frame schedule: whatever frames came
    /// before (stamps and sequence numbers anywhere in their range, repeats, restarts,
    /// missions), once they stop, the watchdog's ticks reach a stale failsafe within the
    /// stale timeout plus one tick.
    #[test]
    fn no_history_of_frames_holds_off_the_stale_timeout_on_the_frame_schedule() {
        let cfg = FailsafeConfig::default();
        let ticks_to_stale = cfg.stale_timeout_ns / T + 1;
        let mut rng = Mix(19);
        for case in 0..20_000 {
            let mut fs = Failsafe::new(cfg);
            fs.start_mission(0);
            let mut clock = 0u64;
            let (mut seq, mut stamp, mut mission) = (1u64, 0u64, 0u32);
            for _ in 0..(rng.next() % 24) {
                match rng.next() % 9 {
                    0 => seq = rng.next(),
                    1 => stamp = rng.next(),
                    2 => stamp = u64::MAX - rng.next() % 4,
                    3 => stamp = MAX_STAMP_NS - rng.next() % (4 * T),
                    // A frame of some mission, maybe not the active one.
                    4 => mission = (rng.next() % 3) as u32,
                    // An accepted mission change.
                    5 => fs.start_mission((rng.next() % 3) as u32),
                    6 => seq = seq.saturating_sub(rng.next() % 12),
                    _ => {
                        seq = seq.saturating_add(1);
                        stamp = stamp.saturating_add(T);
                    }
                }
                let event = FrameEvent::Frame {
                    seq,
                    stamp_ns: stamp,
                    mission,
                };
                clock = if fs.is_active(mission) {
                    fs.arrival_time(clock, stamp, mission)
                } else {
                    // As the autopilot times a frame it cannot use.
                    clock.saturating_add(T)
                };
                fs.on_frame(clock, event);
                if rng.next().is_multiple_of(4) {
                    clock = clock.saturating_add(T);
                    fs.on_frame(clock, Nothing);
                }
            }
            let mut stale_after = None;
            for k in 1..=ticks_to_stale {
                clock = clock.saturating_add(T);
                if let Verdict::Failsafe(r) = fs.on_frame(clock, Nothing)
                    && r.contains(STALE)
                {
                    stale_after = Some(k);
                    break;
                }
            }
            assert!(
                stale_after.is_some(),
                "case {case}: not stale after {ticks_to_stale} silent ticks: {fs:?}"
            );
        }
    }

    #[test]
    fn config_defaults_and_checks() {
        let c = FailsafeConfig::default();
        assert_eq!(c.stale_timeout_ns, 3 * T);
        assert_eq!(
            (c.stuck_frames, c.decode_burst, c.recovery_frames),
            (3, 3, 4)
        );
        assert!(c.check().is_ok());
        assert!(
            FailsafeConfig {
                recovery_frames: 0,
                ..c
            }
            .check()
            .is_err()
        );
        assert!(
            FailsafeConfig {
                stale_timeout_ns: 0,
                ..c
            }
            .check()
            .is_err()
        );
    }
}
