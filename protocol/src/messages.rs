//! The four messages of a SIL or onboard run: [`Mission`] (mission authority ->
//! autopilot), [`SensorFrame`] (simulator or sensors -> autopilot), [`Command`]
//! (autopilot -> vessel) and [`Status`] (autopilot -> monitor). Fixed-size, `Copy`, no
//! heap: they are filled and read inside the onboard tick.
//!
//! The field ranges accepted by `validate` are the physical envelope of a small port USV
//! with generous margins; anything outside is a sensor or encoding fault, not data.

use crate::frame::wrap_2pi;

/// Radar sectors `S`: 36 sectors of 10 degrees.
///
/// At the radar's 200 m range a 10 degree sector is 35 m wide at the edge and 1.7 m wide
/// at 10 m, so a 2 m hull or a buoy is resolved in the distances that matter for
/// avoidance; finer sectors add input width (and LSTM cost) without adding decisions,
/// coarser ones merge a quay corner with the gap beside it.
pub const RADAR_SECTORS: usize = 36;

/// Angular width of one radar sector, radians.
pub const RADAR_SECTOR_WIDTH: f32 = core::f32::consts::TAU / RADAR_SECTORS as f32;

/// Radar range limit, metres. A sector reading equal to this means "no return".
///
/// 200 m is 50 s of closing at 4 m/s (two USVs at cruise, head-on): enough for an early,
/// substantial, COLREG-style manoeuvre and about what a small X-band radar or lidar on a
/// 2 m hull resolves for small targets.
pub const RADAR_MAX_RANGE_M: f32 = 200.0;

/// Vessel tracks `K` the policy and the shield read: the onboard tracker's 8 nearest
/// confirmed tracks inside radar range.
///
/// Stage 3 has 4 USVs and 4 target ships, so every other vessel (7) fits; in the 6v6 and
/// 12v12 generalisation suites the 8 nearest are the ones that can reach the ship domain
/// within the shield's horizon, and the radar sectors still show the rest.
pub const MAX_TRACKS: usize = 8;

/// Radar plots per frame: the detections of the sector the antenna swept during one
/// tick (72 deg at 24 rpm). A 12 v 12 world has 23 other hulls and a dozen buoys; more
/// than 32 in one sector means the nearest 32 are kept (the source counts the rest).
pub const MAX_PLOTS: usize = 32;

/// AIS reports per frame: the reports received during one tick. At class A's 10 s
/// interval 23 stations send about one report per tick between them; 8 leave room for
/// turning vessels (3 1/3 s) and bursts.
pub const MAX_AIS_REPORTS: usize = 8;

/// Directions of the boundary-distance rays: 8, every 45 degrees clockwise from the bow.
pub const BOUNDARY_DIRS: usize = 8;

/// Range limit of a boundary-distance ray, metres; a reading equal to this means the
/// navigable-water boundary is farther away.
pub const BOUNDARY_MAX_RANGE_M: f32 = 100.0;

/// Largest accepted |position| component, m (a port map spans a few km).
pub const MAX_ABS_POSITION_M: f32 = 100_000.0;
/// Largest accepted speed component (own or relative), m/s.
pub const MAX_ABS_SPEED_M_S: f32 = 30.0;
/// Largest accepted |yaw rate|, rad/s.
pub const MAX_ABS_YAW_RATE: f32 = 5.0;
/// Largest track age the tracker reports, s (older tracks are deleted).
pub const MAX_TRACK_AGE_S: f32 = 600.0;

/// The own vessel's navigation state in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OwnState {
    /// Position east of the map origin, m.
    pub x: f32,
    /// Position north of the map origin, m.
    pub y: f32,
    /// Heading, rad, counter-clockwise from east.
    pub psi: f32,
    /// Velocity over ground along the body x axis (surge), m/s.
    pub u: f32,
    /// Velocity over ground along the body y axis (sway and drift, positive to port), m/s.
    pub v: f32,
    /// Yaw rate, rad/s (positive counter-clockwise).
    pub r: f32,
}

/// One tracked vessel, relative to the own vessel, in **world-aligned** axes: the onboard
/// tracker's output (`portpilot_onboard::tracker`), what the observation and the shield
/// read. It is never sent on the wire: frames carry contacts, not tracks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Track {
    /// Target position minus own position, east component, m.
    pub dx: f32,
    /// Target position minus own position, north component, m.
    pub dy: f32,
    /// Target velocity minus own velocity (over ground), east component, m/s.
    pub dvx: f32,
    /// Target velocity minus own velocity (over ground), north component, m/s.
    pub dvy: f32,
    /// Time since the track was last updated by a measurement, s.
    pub age_s: f32,
    /// Standard deviation of the position estimate per axis, m.
    pub pos_sigma_m: f32,
    /// Standard deviation of the velocity estimate per axis, m/s.
    pub vel_sigma_m_s: f32,
    /// The tracker's identifier of the track (unique within a mission).
    pub id: u32,
    /// Whether this slot holds a track; invalid slots are all zero.
    pub valid: bool,
}

/// One radar plot: a detection of the sweep, relative to the own vessel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RadarPlot {
    /// Range of the detected target's centre, m, in `[0, RADAR_MAX_RANGE_M]`.
    pub range_m: f32,
    /// Bearing, rad clockwise from the bow, in `[0, 2 pi)`.
    pub bearing: f32,
    /// Whether this slot holds a plot; invalid slots are all zero.
    pub valid: bool,
}

/// The sector the radar antenna swept since the previous frame, as relative bearings
/// (clockwise from the bow): `[start, start + width)`, wrapping through the bow. A width
/// of `2 pi` is a full turn; `0` means no radar data in this frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RadarScan {
    /// First bearing swept, rad, in `[0, 2 pi)`.
    pub start: f32,
    /// Angle swept, rad, in `[0, 2 pi]`.
    pub width: f32,
}

impl RadarScan {
    /// Whether relative bearing `b` (rad clockwise from the bow) was swept.
    #[inline]
    pub fn covers(&self, b: f32) -> bool {
        if self.width >= core::f32::consts::TAU {
            return true;
        }
        wrap_2pi(b - self.start) < self.width
    }
}

/// One AIS position report (ITU-R M.1371 messages 1-3, 18): the reporting station's own
/// GNSS position, course and speed over ground, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AisReport {
    /// The station's MMSI (never 0 in a valid report).
    pub mmsi: u32,
    /// Reported position east of the map origin, m.
    pub x: f32,
    /// Reported position north of the map origin, m.
    pub y: f32,
    /// Course over ground, rad, counter-clockwise from east.
    pub cog: f32,
    /// Speed over ground, m/s.
    pub sog: f32,
    /// Time from the report's position fix to this frame's stamp, s.
    pub age_s: f32,
    /// A class B station (class A otherwise).
    pub class_b: bool,
    /// Whether this slot holds a report; invalid slots are all zero.
    pub valid: bool,
}

/// One vessel's sensing for one tick: what the autopilot sees, and all it sees.
///
/// Other vessels appear only as *contacts*: the radar's plots of the sector it swept
/// this tick and the AIS reports received this tick (unused slots are all zero, invalid).
/// The onboard tracker turns them into tracks. Radar sector `i` is centred on relative bearing `i * 10 deg` clockwise from the bow and
/// holds the range of the nearest return (land, obstacle or hull) in that sector, or
/// [`RADAR_MAX_RANGE_M`]. Boundary ray `j` points `j * 45 deg` clockwise from the bow and
/// holds the distance to the edge of navigable water, or [`BOUNDARY_MAX_RANGE_M`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// The vessel this frame belongs to.
    pub vessel_id: u32,
    /// Sequence number, +1 per frame from the same source.
    pub seq: u64,
    /// Source timestamp (simulation or sensor clock), ns.
    pub stamp_ns: u64,
    /// The mission (voyage) this frame was sensed for: the number of the [`Mission`]
    /// the vessel was given. It only tags the frame: the autopilot drops a frame whose
    /// number is not its active mission's (and counts it), and nothing a frame carries
    /// can change the active mission; only a [`Mission`] message on the mission key does.
    /// `seq` and `stamp_ns` may restart with a new mission.
    pub mission: u32,
    /// Own navigation state.
    pub own: OwnState,
    /// Goal position east of the origin, m.
    pub goal_x: f32,
    /// Goal position north of the origin, m.
    pub goal_y: f32,
    /// Radar ranges per sector, m, in `[0, RADAR_MAX_RANGE_M]`.
    pub radar: [f32; RADAR_SECTORS],
    /// The sector the antenna swept this tick.
    pub scan: RadarScan,
    /// The radar plots of that sector, nearest first, zero-padded.
    pub plots: [RadarPlot; MAX_PLOTS],
    /// The AIS reports received this tick, zero-padded.
    pub ais: [AisReport; MAX_AIS_REPORTS],
    /// Distances to the navigable-water boundary per ray, m, in `[0, BOUNDARY_MAX_RANGE_M]`.
    pub boundary: [f32; BOUNDARY_DIRS],
}

impl Default for SensorFrame {
    fn default() -> Self {
        Self {
            vessel_id: 0,
            seq: 0,
            stamp_ns: 0,
            mission: 0,
            own: OwnState::default(),
            goal_x: 0.0,
            goal_y: 0.0,
            radar: [RADAR_MAX_RANGE_M; RADAR_SECTORS],
            scan: RadarScan::default(),
            plots: [RadarPlot::default(); MAX_PLOTS],
            ais: [AisReport::default(); MAX_AIS_REPORTS],
            boundary: [BOUNDARY_MAX_RANGE_M; BOUNDARY_DIRS],
        }
    }
}

/// The radar sector that contains a relative bearing (radians clockwise from the bow).
#[inline]
pub fn radar_sector_of(bearing_cw: f32) -> usize {
    let b = wrap_2pi(bearing_cw + 0.5 * RADAR_SECTOR_WIDTH);
    ((b / RADAR_SECTOR_WIDTH) as usize).min(RADAR_SECTORS - 1)
}

/// Why a message's content was rejected: the first offending field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldError {
    /// The named field is NaN or infinite.
    NonFinite(&'static str),
    /// The named field is finite but outside its documented range.
    OutOfRange(&'static str),
}

#[inline]
fn check(v: f32, lo: f32, hi: f32, name: &'static str) -> Result<(), FieldError> {
    if !v.is_finite() {
        Err(FieldError::NonFinite(name))
    } else if v < lo || v > hi {
        Err(FieldError::OutOfRange(name))
    } else {
        Ok(())
    }
}

impl SensorFrame {
    /// Checks every field but the contacts against its documented range; the first
    /// failure is returned. Contacts (plots, AIS reports) are the tracker's to judge one
    /// by one: a bad contact is counted and dropped there, not a reason to lose the frame.
    pub fn validate(&self) -> Result<(), FieldError> {
        let p = MAX_ABS_POSITION_M;
        let s = MAX_ABS_SPEED_M_S;
        let o = &self.own;
        check(o.x, -p, p, "own.x")?;
        check(o.y, -p, p, "own.y")?;
        check(o.psi, -7.0, 7.0, "own.psi")?;
        check(o.u, -s, s, "own.u")?;
        check(o.v, -s, s, "own.v")?;
        check(o.r, -MAX_ABS_YAW_RATE, MAX_ABS_YAW_RATE, "own.r")?;
        check(self.goal_x, -p, p, "goal_x")?;
        check(self.goal_y, -p, p, "goal_y")?;
        for &d in &self.radar {
            check(d, 0.0, RADAR_MAX_RANGE_M, "radar")?;
        }
        check(self.scan.start, 0.0, core::f32::consts::TAU, "scan.start")?;
        check(self.scan.width, 0.0, core::f32::consts::TAU, "scan.width")?;
        for &d in &self.boundary {
            check(d, 0.0, BOUNDARY_MAX_RANGE_M, "boundary")?;
        }
        Ok(())
    }
}

/// Who decided a [`Command`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Mode {
    /// The policy's action, unchanged.
    #[default]
    Autonomous = 0,
    /// The safety shield replaced the policy's action; `reasons` says why.
    ShieldOverride = 1,
    /// A failsafe holds the vessel in its minimum-risk state; `reasons` says why.
    Failsafe = 2,
}

impl Mode {
    /// The mode of a wire byte, if it names one.
    pub fn from_u8(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Autonomous),
            1 => Some(Self::ShieldOverride),
            2 => Some(Self::Failsafe),
            _ => None,
        }
    }
}

/// Reason flags of a [`Command`] (a bit set; several may be raised at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct Reasons(pub u32);

impl Reasons {
    /// No reason: an autonomous command.
    pub const NONE: Self = Self(0);
    /// Shield: the predicted track entered another vessel's ship domain.
    pub const SHIELD_VESSEL: Self = Self(1 << 0);
    /// Shield: the predicted track came within the land/obstacle margin.
    pub const SHIELD_LAND: Self = Self(1 << 1);
    /// Shield: no candidate was safe; the minimum-risk command was chosen.
    pub const SHIELD_NO_SAFE: Self = Self(1 << 2);
    /// Failsafe: no sensor frame yet, or the last is older than the timeout.
    pub const STALE_SENSORS: Self = Self(1 << 8);
    /// Failsafe: the sensor sequence number went backwards.
    pub const SEQ_BACKWARDS: Self = Self(1 << 9);
    /// Failsafe: the sensor sequence number stopped advancing (frozen source).
    pub const SEQ_STUCK: Self = Self(1 << 10);
    /// Failsafe: a frame had a non-finite or out-of-range field.
    pub const INVALID_FRAME: Self = Self(1 << 11);
    /// Failsafe: frames failed their CRC.
    pub const CRC_FAILURE: Self = Self(1 << 12);
    /// Failsafe: the policy produced a non-finite output.
    pub const POLICY_NON_FINITE: Self = Self(1 << 13);
    /// Failsafe: latched, waiting for enough consecutive good frames to recover.
    pub const RECOVERING: Self = Self(1 << 14);
    /// Failsafe: no [`Mission`] accepted yet; the vessel waits stopped for its orders.
    pub const NO_MISSION: Self = Self(1 << 15);
    /// Every defined bit.
    pub const ALL: Self = Self(0b111 | (0xff << 8));

    /// Whether every bit of `other` is set in `self`.
    #[inline]
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }
    /// `self` with the bits of `other` set.
    #[inline]
    pub const fn with(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
    /// Whether no bit is set.
    #[inline]
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// Largest accepted |commanded surge speed|, m/s.
pub const MAX_ABS_SURGE_DEMAND: f32 = 10.0;

/// The autopilot's demand to the vessel's low-level controller, once per tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// The vessel commanded.
    pub vessel_id: u32,
    /// Command sequence number, +1 per tick of the autopilot.
    pub seq: u64,
    /// Autopilot clock at the tick that produced it, ns.
    pub stamp_ns: u64,
    /// Sequence number of the sensor frame this command answers (0: none yet).
    pub sensor_seq: u64,
    /// Demanded yaw rate, rad/s, counter-clockwise positive (starboard turn negative).
    pub yaw_rate: f32,
    /// Demanded surge speed, m/s.
    pub surge_speed: f32,
    /// Who decided it.
    pub mode: Mode,
    /// Why, when not autonomous.
    pub reasons: Reasons,
}

impl Command {
    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<(), FieldError> {
        check(
            self.yaw_rate,
            -MAX_ABS_YAW_RATE,
            MAX_ABS_YAW_RATE,
            "yaw_rate",
        )?;
        check(
            self.surge_speed,
            -MAX_ABS_SURGE_DEMAND,
            MAX_ABS_SURGE_DEMAND,
            "surge_speed",
        )?;
        if self.reasons.0 & !Reasons::ALL.0 != 0 {
            return Err(FieldError::OutOfRange("reasons"));
        }
        Ok(())
    }
}

/// The autopilot's health report: tick timing and fault counters since start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Status {
    /// The vessel reporting.
    pub vessel_id: u32,
    /// Status sequence number.
    pub seq: u64,
    /// Autopilot clock, ns.
    pub stamp_ns: u64,
    /// Mode of the latest command.
    pub mode: Mode,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that started after their deadline.
    pub overruns: u64,
    /// Duration of the latest tick's computation, ns.
    pub last_tick_ns: u32,
    /// Longest tick computation so far, ns.
    pub max_tick_ns: u32,
    /// Valid sensor frames accepted.
    pub frames_ok: u64,
    /// Frames rejected by their CRC.
    pub frames_crc: u64,
    /// Frames rejected for any other decoding reason (magic, version, schema, length).
    pub frames_malformed: u64,
    /// Frames rejected for a non-finite or out-of-range field.
    pub frames_invalid: u64,
    /// Frames ignored because their sequence went backwards or repeated.
    pub frames_out_of_order: u64,
    /// Frames never received: the gaps in `seq` between consecutive fresh frames.
    pub frames_missed: u64,
    /// Times the sensors went stale (entries into that failsafe).
    pub stale_events: u64,
    /// Times the source froze (sequence stuck).
    pub stuck_events: u64,
    /// Policy outputs that were non-finite.
    pub policy_non_finite: u64,
    /// Ticks in which the shield overrode the policy.
    pub shield_overrides: u64,
    /// Ticks spent in failsafe.
    pub failsafe_ticks: u64,
    /// Radar plots and AIS reports the tracker dropped for a non-finite, out-of-range
    /// or stale field.
    pub contacts_rejected: u64,
    /// New tracks the tracker refused because its table was full of confirmed tracks.
    pub tracker_overflow: u64,
    /// [`Mission`] messages accepted (a re-sent mission counts once more).
    pub missions_accepted: u64,
    /// [`Mission`] messages refused: undecodable, another vessel's, an older issue than
    /// the active mission's, or the active issue with other content.
    pub missions_refused: u64,
    /// Decoded, valid sensor frames dropped because they carry another mission number
    /// than the active mission's (or arrived before any mission was accepted).
    pub frames_foreign_mission: u64,
}

/// Waypoints a [`Mission`]'s route can hold.
///
/// A port transit is a handful of legs (out of a berth, along a fairway, round a
/// breakwater, into the destination basin); 16 leave room for a channel with bends
/// while keeping the message fixed-size (180 bytes on the wire).
pub const MAX_WAYPOINTS: usize = 16;

/// One waypoint of a route, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Waypoint {
    /// East of the map origin, m.
    pub x: f32,
    /// North of the map origin, m.
    pub y: f32,
}

/// A vessel's orders from the mission authority: which voyage it is on, where it goes
/// and by which route.
///
/// The active mission is an explicit event, not a property of the sensor stream: an
/// autopilot changes it only on an accepted `Mission` on its mission key (from the
/// mission authority: the simulator node in SIL, the bridge on a vessel), never because
/// a frame says so. A frame tagged with another number is dropped, so a replayed or
/// forged frame cannot restart the failsafe's freshness checks or the policy.
///
/// `issue` orders the orders: the authority raises it for every mission it issues to
/// the vessel and keeps it when it re-sends the same one, so a re-send is idempotent and
/// a delayed older message is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mission {
    /// The vessel ordered.
    pub vessel_id: u32,
    /// Issue number (the header's sequence number): increases with every mission issued
    /// to the vessel; the same mission re-sent keeps it.
    pub issue: u64,
    /// The authority's clock when it issued the mission, ns.
    pub stamp_ns: u64,
    /// The mission (voyage) number frames of this voyage carry.
    pub mission: u32,
    /// Goal position east of the origin, m.
    pub goal_x: f32,
    /// Goal position north of the origin, m.
    pub goal_y: f32,
    /// Waypoints in use at the front of `route`, at most [`MAX_WAYPOINTS`]; 0: straight
    /// to the goal.
    pub route_len: u32,
    /// The waypoints to pass, in order, before the goal (which is not repeated here);
    /// unused slots are all zero.
    pub route: [Waypoint; MAX_WAYPOINTS],
}

impl Default for Mission {
    fn default() -> Self {
        Self {
            vessel_id: 0,
            issue: 0,
            stamp_ns: 0,
            mission: 0,
            goal_x: 0.0,
            goal_y: 0.0,
            route_len: 0,
            route: [Waypoint::default(); MAX_WAYPOINTS],
        }
    }
}

impl Mission {
    /// A mission straight to `(goal_x, goal_y)`, with no waypoints.
    pub fn direct(vessel_id: u32, issue: u64, mission: u32, goal_x: f32, goal_y: f32) -> Self {
        Self {
            vessel_id,
            issue,
            mission,
            goal_x,
            goal_y,
            ..Self::default()
        }
    }

    /// The waypoints in use.
    pub fn waypoints(&self) -> &[Waypoint] {
        let n = (self.route_len as usize).min(MAX_WAYPOINTS);
        self.route.get(..n).unwrap_or(&[])
    }

    /// Whether `other` gives the same orders (number, goal and route; the header aside).
    pub fn same_orders(&self, other: &Self) -> bool {
        self.mission == other.mission
            && self.goal_x.to_bits() == other.goal_x.to_bits()
            && self.goal_y.to_bits() == other.goal_y.to_bits()
            && self.route_len == other.route_len
            && self
                .route
                .iter()
                .zip(other.route.iter())
                .all(|(a, b)| a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits())
    }

    /// Checks every field: the route's length, the goal and the waypoints in use within
    /// the frames' position envelope ([`MAX_ABS_POSITION_M`]), unused slots zero.
    pub fn validate(&self) -> Result<(), FieldError> {
        let p = MAX_ABS_POSITION_M;
        check(self.goal_x, -p, p, "goal_x")?;
        check(self.goal_y, -p, p, "goal_y")?;
        if self.route_len as usize > MAX_WAYPOINTS {
            return Err(FieldError::OutOfRange("route_len"));
        }
        for (i, w) in self.route.iter().enumerate() {
            if i < self.route_len as usize {
                check(w.x, -p, p, "route.x")?;
                check(w.y, -p, p, "route.y")?;
            } else if w.x.to_bits() != 0 || w.y.to_bits() != 0 {
                return Err(FieldError::OutOfRange("route.unused"));
            }
        }
        Ok(())
    }
}
