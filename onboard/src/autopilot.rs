//! The autopilot tick: latest sensor bytes -> decode -> failsafe judgement -> observe ->
//! LSTM step -> action scaling -> shield -> command. Invariant: [`Autopilot::new`]
//! allocates everything; [`Autopilot::tick`], [`Autopilot::tick_frame`] and the mission
//! handlers ([`Autopilot::mission_bytes`], [`Autopilot::set_mission`]) never allocate,
//! block, panic or do I/O, and take the time as an argument (an injected clock), so a
//! recorded input sequence replays to the same commands.
//!
//! # Missions
//!
//! The autopilot steers only on a mission it was given: the *active mission*, set by
//! an accepted [`Mission`] message from the mission authority on the vessel's mission
//! key ([`Autopilot::mission_bytes`]; [`Autopilot::set_mission`] in process), never by a
//! sensor frame. A message is judged by its issue number against the active mission's:
//!
//! | message | outcome |
//! |---|---|
//! | another vessel's, or one that does not decode | refused (`missions_refused`) |
//! | no mission active yet, or a higher issue with another number | [`MissionOutcome::Started`]: the new voyage |
//! | a higher issue, the same number and other goal or route | [`MissionOutcome::Amended`]: the orders change, the voyage goes on |
//! | the active issue with the same orders, or a higher issue with the same orders | [`MissionOutcome::Unchanged`] (a re-send is idempotent) |
//! | a lower issue than the active one | refused: a delayed or replayed older order |
//! | the active issue with other orders | refused: two different orders cannot share an issue |
//!
//! Starting a voyage resets the LSTM's state and empties the track table at once; the
//! failsafe ([`crate::failsafe`], *Missions*) then takes the new mission's first frame
//! as fresh whatever its sequence and stamp, re-bases the sequence (and, on the frame
//! schedule, the clock) on it. Frames of any other mission number are dropped and
//! counted (`frames_foreign_mission`) without touching anything else.
//!
//! Before the first mission the vessel holds its minimum-risk state (stop, reasons
//! `NO_MISSION | STALE_SENSORS`) on every tick: an autopilot that has not been told
//! where to go does not go anywhere, and says why. The goal and route of the active
//! mission are held ([`Autopilot::mission`]); the policy still reads the goal in the
//! frames, which every mission source fills with the mission's goal.
//!
//! # One tick
//!
//! 1. **Decode** the bytes received since the last tick (if any) into a preallocated
//!    frame; a CRC failure, any other decoding failure (including another vessel's id)
//!    and a field out of range are told apart for the failsafe's counters.
//! 2. **Failsafe** ([`crate::failsafe`]): run the policy, hold the previous command, or
//!    command the minimum-risk state.
//! 3. **Tracker** ([`crate::tracker`]): every fresh frame's radar plots and AIS reports
//!    update the tracks, whatever the failsafe decides (a latched vessel keeps tracking,
//!    so it does not resume blind); a mission change empties the track table.
//! 4. On a run: `portpilot_protocol::observe` (the frame and the tracks) ->
//!    [`Network::step`] (after a reset when
//!    the failsafe has just released: the policy restarts from a zero state, as at an
//!    episode start) -> a non-finite output latches the failsafe (and resets the network,
//!    whose state it has poisoned) -> `ActionSpec::to_demands` (clipped mean) ->
//!    [`Shield::check`] (against the same tracks).
//! 5. **Command**: `vessel_id`, `seq` (+1 per tick, from 1), `stamp_ns = now`,
//!    `sensor_seq` (the last fresh frame's, 0 before the first), the demands, the mode
//!    and its reasons.
//!
//! A held tick repeats the previous command's demands, mode and reasons (with a new
//! `seq` and stamp): the shield already judged them against the newest frame there is.
//!
//! Tick timing is the caller's (the binary measures it on its own clock and reports it
//! with [`Autopilot::record_timing`]), so the core itself never reads a clock.

use crate::failsafe::{
    Failsafe, FailsafeConfig, FrameEvent, MIN_RISK_SURGE, MIN_RISK_YAW_RATE, Verdict,
};
use std::sync::Arc;

use crate::lstm::{Network, PackedMismatch, PackedWeights};
use crate::policy::{GoldenReport, LoadError, from_policy, load_with_report};
use crate::shield::{Shield, ShieldConfig, ShieldDecision};
use crate::tracker::{Tracker, TrackerConfig};
use portpilot_protocol::messages::FieldError;
use portpilot_protocol::messages::{MAX_ABS_SURGE_DEMAND, MAX_ABS_YAW_RATE};
use portpilot_protocol::policy::{Policy, PolicyError};
use portpilot_protocol::{
    ActionSpec, Command, MAX_TRACKS, Mission, Mode, OBS_DIM, ObservationLayout, Reasons,
    RouteFollower, SensorFrame, Status, TICK_PERIOD_NS, Track, WireError, WireMessage, observe,
};

/// Everything the autopilot is configured with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotConfig {
    /// The vessel this autopilot commands; frames for another id are refused.
    pub vessel_id: u32,
    /// The decision period, ns; the policy file must have been trained at it.
    /// Default [`TICK_PERIOD_NS`] (0.5 s).
    pub tick_period_ns: u64,
    /// Failsafe thresholds. Default [`FailsafeConfig::default`].
    pub failsafe: FailsafeConfig,
    /// Shield parameters. Default [`ShieldConfig::default`].
    pub shield: ShieldConfig,
    /// Tracker parameters. Default [`TrackerConfig::default`].
    pub tracker: TrackerConfig,
    /// Whether the shield may override the policy (`false` only for comparisons such as
    /// shielded-vs-unshielded studies). Default `true`.
    pub shield_enabled: bool,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            vessel_id: 0,
            tick_period_ns: TICK_PERIOD_NS,
            failsafe: FailsafeConfig::default(),
            shield: ShieldConfig::default(),
            tracker: TrackerConfig::default(),
            shield_enabled: true,
        }
    }
}

/// A tick's sensor input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameInput<'a> {
    /// Nothing arrived since the last tick.
    Nothing,
    /// The latest message received since the last tick, as raw wire bytes.
    Bytes(&'a [u8]),
}

/// What the autopilot made of a mission message (see *Missions* in the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionOutcome {
    /// A new voyage is the active mission: policy reset, tracks cleared, the sequence
    /// (and the frame schedule's clock) restart with its first frame.
    Started,
    /// The active mission's goal or route changed under a higher issue; the voyage goes
    /// on (no reset).
    Amended,
    /// The active mission again: nothing changes.
    Unchanged,
    /// Not accepted; the active mission stays.
    Refused(MissionRefusal),
}

/// Why a mission message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionRefusal {
    /// It did not decode, or a field is out of range.
    Wire(WireError),
    /// It orders another vessel.
    OtherVessel {
        /// The vessel it names.
        vessel_id: u32,
    },
    /// Its issue is older than the active mission's: delayed or replayed.
    OlderIssue {
        /// The message's issue.
        issue: u64,
        /// The active mission's issue.
        active: u64,
    },
    /// It has the active mission's issue but other orders.
    ConflictingIssue {
        /// The shared issue.
        issue: u64,
    },
}

/// The onboard autopilot (see the module docs).
#[derive(Debug, Clone)]
pub struct Autopilot {
    config: AutopilotConfig,
    net: Network,
    action: ActionSpec,
    golden: GoldenReport,
    failsafe: Failsafe,
    shield: Shield,
    tracker: Tracker,
    /// The tracker's tracks of the last fresh frame.
    tracks: [Track; MAX_TRACKS],
    /// Decode target of the incoming bytes (scratch; may be partly written on error).
    rx: SensorFrame,
    /// The last fresh frame, the one the policy and shield last ran on.
    frame: SensorFrame,
    /// The active mission (`None` before the first accepted one).
    mission: Option<Mission>,
    /// The active mission's route and its active leg; begun at the mission's first
    /// fresh frame (`route_begun`), advanced on every fresh frame.
    route: RouteFollower,
    route_begun: bool,
    /// Decode target of incoming mission bytes (scratch).
    mission_rx: Mission,
    missions_accepted: u64,
    missions_refused: u64,
    /// `[OBS_DIM]` policy input.
    obs: [f32; OBS_DIM],
    /// The last command issued.
    last: Command,
    /// The shield's last decision (on the last run tick).
    last_shield: Option<ShieldDecision>,
    /// Autopilot clock of the last tick, ns.
    last_now_ns: u64,
    ticks: u64,
    overruns: u64,
    last_tick_ns: u32,
    max_tick_ns: u32,
    shield_overrides: u64,
}

impl Autopilot {
    /// Loads the policy file (refusing every corruption, a layout or tick mismatch, and a
    /// failed self-test), checks the configuration and allocates everything the tick
    /// uses.
    pub fn new(policy_bytes: &[u8], config: AutopilotConfig) -> Result<Self, LoadError> {
        check_config(&config)?;
        let (net, golden) = load_with_report(policy_bytes, config.tick_period_ns)?;
        Self::build(net, golden, config)
    }

    /// As [`Autopilot::new`], from an in-memory policy (simulator-driven runs); the
    /// policy must have this build's observation layout and the configured tick period.
    pub fn from_policy(policy: &Policy, config: AutopilotConfig) -> Result<Self, LoadError> {
        check_config(&config)?;
        if policy.layout != ObservationLayout::CURRENT {
            return Err(LoadError::Policy(PolicyError::LayoutMismatch {
                file: policy.layout,
                build: ObservationLayout::CURRENT,
            }));
        }
        if policy.tick_period_ns != config.tick_period_ns {
            return Err(LoadError::Policy(PolicyError::TickMismatch {
                file_ns: policy.tick_period_ns,
                expected_ns: config.tick_period_ns,
            }));
        }
        let (net, golden) = from_policy(policy)?;
        Self::build(net, golden, config)
    }

    fn build(
        net: Network,
        golden: GoldenReport,
        config: AutopilotConfig,
    ) -> Result<Self, LoadError> {
        let action = net.action_spec();
        if !(action.yaw_rate_max <= MAX_ABS_YAW_RATE
            && action.surge_min >= -MAX_ABS_SURGE_DEMAND
            && action.surge_max <= MAX_ABS_SURGE_DEMAND)
        {
            return Err(LoadError::Config(
                "the policy's action scaling exceeds the command limits",
            ));
        }
        let shield = Shield::new(config.shield).map_err(LoadError::Config)?;
        let tracker = Tracker::new(config.tracker).map_err(LoadError::Config)?;
        Ok(Self {
            config,
            net,
            action,
            golden,
            failsafe: Failsafe::new(config.failsafe),
            shield,
            tracker,
            tracks: [Track::default(); MAX_TRACKS],
            rx: SensorFrame::default(),
            frame: SensorFrame::default(),
            mission: None,
            route: RouteFollower::default(),
            route_begun: false,
            mission_rx: Mission::default(),
            missions_accepted: 0,
            missions_refused: 0,
            obs: [0.0; OBS_DIM],
            last: Command {
                vessel_id: config.vessel_id,
                mode: Mode::Failsafe,
                reasons: Reasons::STALE_SENSORS.with(Reasons::NO_MISSION),
                ..Command::default()
            },
            last_shield: None,
            last_now_ns: 0,
            ticks: 0,
            overruns: 0,
            last_tick_ns: 0,
            max_tick_ns: 0,
            shield_overrides: 0,
        })
    }

    /// Judges a mission message's wire bytes from the vessel's mission key and, if
    /// accepted, makes it the active mission (see *Missions*). Not a tick: no command.
    pub fn mission_bytes(&mut self, bytes: &[u8]) -> MissionOutcome {
        match self.mission_rx.decode_from(bytes) {
            Ok(()) => {
                let m = self.mission_rx;
                self.offer_mission(&m)
            }
            Err(e) => self.refuse(MissionRefusal::Wire(e)),
        }
    }

    /// As [`Autopilot::mission_bytes`], for a mission handed over in process
    /// (simulator-driven runs); it is judged exactly like a decoded one.
    pub fn set_mission(&mut self, mission: &Mission) -> MissionOutcome {
        match mission.validate() {
            Ok(()) => self.offer_mission(mission),
            Err(FieldError::NonFinite(f)) => {
                self.refuse(MissionRefusal::Wire(WireError::NonFinite(f)))
            }
            Err(FieldError::OutOfRange(f)) => {
                self.refuse(MissionRefusal::Wire(WireError::OutOfRange(f)))
            }
        }
    }

    fn refuse(&mut self, why: MissionRefusal) -> MissionOutcome {
        self.missions_refused = self.missions_refused.saturating_add(1);
        MissionOutcome::Refused(why)
    }

    fn offer_mission(&mut self, m: &Mission) -> MissionOutcome {
        if m.vessel_id != self.config.vessel_id {
            return self.refuse(MissionRefusal::OtherVessel {
                vessel_id: m.vessel_id,
            });
        }
        let outcome = match &self.mission {
            None => MissionOutcome::Started,
            Some(a) if m.issue < a.issue => {
                let active = a.issue;
                return self.refuse(MissionRefusal::OlderIssue {
                    issue: m.issue,
                    active,
                });
            }
            Some(a) if m.issue == a.issue => {
                if !a.same_orders(m) {
                    return self.refuse(MissionRefusal::ConflictingIssue { issue: m.issue });
                }
                MissionOutcome::Unchanged
            }
            Some(a) if m.mission != a.mission => MissionOutcome::Started,
            Some(a) if a.same_orders(m) => MissionOutcome::Unchanged,
            Some(_) => MissionOutcome::Amended,
        };
        self.missions_accepted = self.missions_accepted.saturating_add(1);
        self.mission = Some(*m);
        if outcome != MissionOutcome::Unchanged {
            // New orders: the route begins again where the next fresh frame finds the
            // vessel.
            self.route_begun = false;
        }
        if outcome == MissionOutcome::Started {
            self.failsafe.start_mission(m.mission);
            self.net.reset();
            self.tracker.reset();
            self.tracks = [Track::default(); MAX_TRACKS];
        }
        outcome
    }

    /// The active mission (`None` before the first accepted one).
    pub fn mission(&self) -> Option<&Mission> {
        self.mission.as_ref()
    }

    /// The active mission's route and active leg, as of the last fresh frame (`None`
    /// before the mission's first fresh frame).
    pub fn route(&self) -> Option<&RouteFollower> {
        (self.mission.is_some() && self.route_begun).then_some(&self.route)
    }

    /// One tick at `now_ns` (autopilot clock) with the latest input since the last tick.
    pub fn tick(&mut self, now_ns: u64, input: FrameInput<'_>) -> Command {
        let event = match input {
            FrameInput::Nothing => FrameEvent::Nothing,
            FrameInput::Bytes(bytes) => self.decode_event(bytes),
        };
        self.process(now_ns, event)
    }

    /// One tick of the frame-driven schedule, run on the arrival of `bytes`: the
    /// sensor's clock is the autopilot's. A decodable frame's source stamp gives the
    /// tick's time, within the failsafe's plausibility limits
    /// ([`Failsafe::arrival_time`]); anything else is taken to have arrived one tick
    /// period after the previous tick (a frame of another mission than the active one
    /// included: it can neither move the clock nor stop it). A recorded sequence of
    /// arrivals therefore replays to the same commands whatever the wall-clock timing
    /// of the run was.
    pub fn tick_on_arrival(&mut self, bytes: &[u8]) -> Command {
        let event = self.decode_event(bytes);
        let now_ns = match event {
            FrameEvent::Frame {
                stamp_ns, mission, ..
            } if self.failsafe.is_active(mission) => {
                self.failsafe
                    .arrival_time(self.last_now_ns, stamp_ns, mission)
            }
            _ => self.last_now_ns.saturating_add(self.config.tick_period_ns),
        };
        self.process(now_ns, event)
    }

    /// The watchdog tick of the frame-driven schedule: nothing has arrived for
    /// `elapsed_ns` (wall clock) since the previous tick, whose time it advances by that.
    pub fn tick_watchdog(&mut self, elapsed_ns: u64) -> Command {
        let now_ns = self.last_now_ns.saturating_add(elapsed_ns);
        self.process(now_ns, FrameEvent::Nothing)
    }

    fn decode_event(&mut self, bytes: &[u8]) -> FrameEvent {
        match self.rx.decode_from(bytes) {
            Ok(()) if self.rx.vessel_id != self.config.vessel_id => FrameEvent::Malformed,
            Ok(()) => FrameEvent::Frame {
                seq: self.rx.seq,
                stamp_ns: self.rx.stamp_ns,
                mission: self.rx.mission,
            },
            Err(WireError::CrcMismatch { .. }) => FrameEvent::CrcError,
            Err(WireError::NonFinite(_) | WireError::OutOfRange(_)) => FrameEvent::Invalid,
            Err(_) => FrameEvent::Malformed,
        }
    }

    /// One tick at `now_ns` with a frame handed over in process (simulator, replay); it
    /// is judged exactly like a decoded one (vessel id, field ranges, sequence).
    pub fn tick_frame(&mut self, now_ns: u64, frame: &SensorFrame) -> Command {
        let event = if frame.vessel_id != self.config.vessel_id {
            FrameEvent::Malformed
        } else if frame.validate().is_err() {
            FrameEvent::Invalid
        } else {
            self.rx = *frame;
            FrameEvent::Frame {
                seq: frame.seq,
                stamp_ns: frame.stamp_ns,
                mission: frame.mission,
            }
        };
        self.process(now_ns, event)
    }

    fn process(&mut self, now_ns: u64, event: FrameEvent) -> Command {
        let fresh_before = self.failsafe.counters().frames_ok;
        let verdict = self.failsafe.on_frame(now_ns, event);
        if self.failsafe.counters().frames_ok != fresh_before {
            // A fresh frame: its contacts go to the tracker and its position to the
            // route, whatever the verdict.
            self.tracker.update(&self.rx);
            self.tracker.tracks(&mut self.tracks);
            let (x, y) = (self.rx.own.x, self.rx.own.y);
            if self.route_begun {
                self.route.update(x, y);
            } else if let Some(m) = &self.mission {
                self.route = RouteFollower::of_mission(m, x, y);
                self.route_begun = true;
            }
        }
        let (yaw_rate, surge_speed, mode, reasons) = match verdict {
            Verdict::Failsafe(r) => failsafe_demands(r),
            Verdict::Hold => (
                self.last.yaw_rate,
                self.last.surge_speed,
                self.last.mode,
                self.last.reasons,
            ),
            Verdict::Run { reset_policy } => self.run_policy(reset_policy),
        };
        self.ticks += 1;
        if mode == Mode::ShieldOverride {
            self.shield_overrides += 1;
        }
        self.last_now_ns = now_ns;
        self.last = Command {
            vessel_id: self.config.vessel_id,
            seq: self.last.seq.wrapping_add(1),
            stamp_ns: now_ns,
            sensor_seq: self.last.sensor_seq,
            yaw_rate,
            surge_speed,
            mode,
            reasons,
        };
        self.last
    }

    /// The run branch: the frame in `rx` is fresh.
    fn run_policy(&mut self, reset_policy: bool) -> (f32, f32, Mode, Reasons) {
        self.frame = self.rx;
        self.last.sensor_seq = self.frame.seq;
        if reset_policy {
            self.net.reset();
        }
        observe(&self.frame, &self.route, &self.tracks, &mut self.obs);
        let (mean, value) = self.net.step(&self.obs);
        let finite = mean.iter().all(|m| m.is_finite()) && value.is_finite();
        if let Some(r) = self.failsafe.on_policy_output(finite) {
            self.net.reset();
            self.last_shield = None;
            return failsafe_demands(r);
        }
        let (yaw, surge) = self.action.to_demands(mean);
        if !self.config.shield_enabled {
            self.last_shield = None;
            return (yaw, surge, Mode::Autonomous, Reasons::NONE);
        }
        let d = self.shield.check(&self.frame, &self.tracks, yaw, surge);
        self.last_shield = Some(d);
        if d.overridden {
            (d.yaw_rate, d.surge, Mode::ShieldOverride, d.reasons)
        } else {
            (d.yaw_rate, d.surge, Mode::Autonomous, Reasons::NONE)
        }
    }

    /// Records the caller's measurement of the last tick: its computation time (ns) and
    /// whether it started after its deadline.
    pub fn record_timing(&mut self, compute_ns: u64, overrun: bool) {
        let ns = u32::try_from(compute_ns).unwrap_or(u32::MAX);
        self.last_tick_ns = ns;
        self.max_tick_ns = self.max_tick_ns.max(ns);
        if overrun {
            self.overruns += 1;
        }
    }

    /// The health report: counters since start, the latest mode and timing.
    /// `seq` is the number of ticks run and `stamp_ns` the latest tick's time.
    pub fn status(&self) -> Status {
        let c = self.failsafe.counters();
        Status {
            vessel_id: self.config.vessel_id,
            seq: self.ticks,
            stamp_ns: self.last_now_ns,
            mode: self.last.mode,
            ticks: self.ticks,
            overruns: self.overruns,
            last_tick_ns: self.last_tick_ns,
            max_tick_ns: self.max_tick_ns,
            frames_ok: c.frames_ok,
            frames_crc: c.frames_crc,
            frames_malformed: c.frames_malformed,
            frames_invalid: c.frames_invalid,
            frames_out_of_order: c.frames_out_of_order,
            frames_missed: c.frames_missed,
            stale_events: c.stale_events,
            stuck_events: c.stuck_events,
            policy_non_finite: c.policy_non_finite,
            shield_overrides: self.shield_overrides,
            failsafe_ticks: c.failsafe_ticks,
            contacts_rejected: self.tracker.counters().contacts_rejected,
            tracker_overflow: self.tracker.counters().overflow,
            missions_accepted: self.missions_accepted,
            missions_refused: self.missions_refused,
            frames_foreign_mission: c.frames_foreign_mission,
        }
    }

    /// The last command issued (before the first tick: a failsafe stop with seq 0).
    pub fn last_command(&self) -> Command {
        self.last
    }

    /// The shield's decision on the last tick that ran the policy with the shield
    /// enabled and a finite output; `None` otherwise.
    pub fn last_shield_decision(&self) -> Option<ShieldDecision> {
        self.last_shield
    }

    /// The last frame the policy ran on (the default frame before the first).
    pub fn last_frame(&self) -> &SensorFrame {
        &self.frame
    }

    /// The tracker's tracks of the last fresh frame.
    pub fn tracks(&self) -> &[Track; MAX_TRACKS] {
        &self.tracks
    }

    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The network (its state after the latest step).
    pub fn network(&self) -> &Network {
        &self.net
    }

    /// Reads the network's packed weights from `store` from now on
    /// ([`Network::share_packed`]: only if they are bit for bit the same).
    ///
    /// # Errors
    ///
    /// [`PackedMismatch`] if they differ; the autopilot then keeps its own copy.
    pub fn share_packed_weights(
        &mut self,
        store: Arc<dyn PackedWeights>,
    ) -> Result<(), PackedMismatch> {
        self.net.share_packed(store)
    }

    /// The failsafe state machine.
    pub fn failsafe(&self) -> &Failsafe {
        &self.failsafe
    }

    /// The policy's golden-vector self-test report from loading.
    pub fn golden_report(&self) -> GoldenReport {
        self.golden
    }

    /// The configuration.
    pub fn config(&self) -> &AutopilotConfig {
        &self.config
    }
}

fn failsafe_demands(r: Reasons) -> (f32, f32, Mode, Reasons) {
    (MIN_RISK_YAW_RATE, MIN_RISK_SURGE, Mode::Failsafe, r)
}

fn check_config(c: &AutopilotConfig) -> Result<(), LoadError> {
    if c.tick_period_ns == 0 {
        return Err(LoadError::Config("tick_period_ns must be positive"));
    }
    c.failsafe.check().map_err(LoadError::Config)?;
    c.shield.check().map_err(LoadError::Config)?;
    c.tracker.check().map_err(LoadError::Config)?;
    Ok(())
}
