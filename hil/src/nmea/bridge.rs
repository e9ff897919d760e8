//! The NMEA bridge state: the latest own-ship heading, rate of turn and GNSS fix, a
//! capacity-bounded table of AIS targets, and the contacts (AIS reports, radar target
//! sentences) received since the last frame, turned into a [`SensorFrame`] on demand.
//! Invariant: input time is injected (`now_ns` on every call, the host's receive clock),
//! so a recorded stream replays to identical frames; the target table and the contact
//! queues never grow past their capacities.
//!
//! # What a frame gets
//!
//! * `own`: position from the freshest RMC fix (or, when RMC is stale or absent, the own
//!   ship's AIS VDO report), projected to local metres by the map's origin and
//!   dead-reckoned to `now` along SOG/COG; `psi` from HDT/THS (fallback: the VDO true
//!   heading, then COG when moving faster than [`NmeaConfig::cog_heading_min_speed_m_s`]);
//!   `u, v` = the over-ground velocity (SOG/COG) rotated into the body frame (so `v` is
//!   the drift, current included); `r` from ROT.
//! * `ais`: the AIS position reports (VDM types 1-3 and 18) of other stations received
//!   since the previous frame and within [`NmeaConfig::contact_range_m`], each once: its
//!   position as reported (local metres), COG as a world angle, SOG, and `age_s` = the
//!   time since it was received; the onboard tracker carries it forward. A report
//!   without SOG is dropped (`ais_no_motion`); one without COG takes the reported true
//!   heading. A station that reports twice before a frame is sent once, with its latest
//!   report; more than `MAX_AIS_REPORTS` stations drop their oldest (`contacts_dropped`).
//! * `plots`: the radar's own targets (TTM range and bearing, true or relative; TLL
//!   latitude and longitude) received since the previous frame and within radar range,
//!   as plots for the onboard tracker (the ARPA's speed and course are not used: the
//!   tracker estimates its own). `scan` is left empty (width 0): an ARPA reports targets,
//!   not sweeps, so a plot that does not come is not taken as a miss.
//! * `radar` (the range picture) and `boundary`: **NMEA provides neither.** Every sector
//!   is left at
//!   [`RADAR_MAX_RANGE_M`] and every ray at [`BOUNDARY_MAX_RANGE_M`] ("no return"). A HIL
//!   setup must fill them from a radar/lidar bridge or the map's ray caster before the
//!   frame is published, or accept that the shield sees no land.
//! * `goal_x, goal_y`: the current mission's goal: set by [`NmeaBridge::set_goal`], or
//!   the last waypoint of a route received from the vessel (RTE over WPL, below).
//! * `mission`: the number of the bridge's [`Mission`] ([`NmeaBridge::mission`]): the
//!   bridge is its vessel's mission authority. Its orders are the configured goal
//!   (straight there) or the latest accepted route. Each [`NmeaBridge::set_goal`], and
//!   each accepted route that differs from the current orders, issues a new mission
//!   (number and issue +1), which the bridge process puts on the vessel's mission key.
//!
//! # Voyage plan from the vessel (WPL, RTE)
//!
//! A chart plotter sends its waypoints as WPL (identifier, latitude, longitude) and its
//! route as RTE sentences (route identifier, waypoint identifiers in order, split over
//! `total` sentences). WPLs go into a table of
//! [`MAX_STORED_WAYPOINTS`](super::route::MAX_STORED_WAYPOINTS) identifiers (a new one
//! evicts the one received longest ago, `waypoints_evicted`). RTE sentences are
//! assembled in order, `1..=total` of one route; when the last arrives and every
//! waypoint it names is held, the waypoints are projected by the map's origin and the
//! route becomes the mission: the last waypoint is the goal, the ones before it (at
//! most [`MAX_WAYPOINTS`]) the mission's `route`. A route identical to the current
//! orders issues nothing (`routes_unchanged`), so a plotter re-sending its route every
//! few seconds does not restart the voyage. A route is all or nothing: out of order or
//! mixed sentences (`route_sequence_error`), an unknown waypoint
//! (`route_unknown_waypoint`), more than `MAX_WAYPOINTS + 1` waypoints
//! (`route_too_long`) or a waypoint outside the frames' envelope
//! (`route_out_of_envelope`) refuse it and leave the current mission in place. See
//! [`route`](super::route) for the exact rules.
//!
//! SensorFrame carries no per-field validity, so [`FrameStatus`] reports which own-ship
//! inputs were fresh; the publisher should not publish (or the autopilot's failsafe
//! should see) a frame whose own state is incomplete.

use portpilot_protocol::frame::{heading_from_compass_deg, world_to_body, wrap_2pi};
use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::messages::{
    AisReport, BOUNDARY_DIRS, BOUNDARY_MAX_RANGE_M, MAX_AIS_REPORTS, MAX_PLOTS, MAX_WAYPOINTS,
    Mission, OwnState, RADAR_MAX_RANGE_M, RADAR_SECTORS, RadarPlot, RadarScan, SensorFrame,
    Waypoint,
};

use super::ais::{AisMessage, AisPosition, Assembly, FragmentAssembler, FragmentError};
use super::framing::{DEFAULT_MAX_LINE_LEN, LineFramer};
use super::route::{ResolvedRoute, RouteAssembler, RouteError, RteOutcome, WaypointTable};
use super::sentence::{Rejection, Rmc, Rte, Sentence, UtcDate, UtcTime, parse_line};
use super::{KNOT_M_S, NmeaCounters};

/// Bridge parameters. Every field documents its meaning, unit and default.
#[derive(Debug, Clone, PartialEq)]
pub struct NmeaConfig {
    /// The vessel whose frames these are (written to `SensorFrame::vessel_id`).
    pub vessel_id: u32,
    /// The map's geodetic origin: latitude/longitude -> local metres.
    pub origin: GeoOrigin,
    /// Longest accepted sentence, bytes without CR/LF. Default 82 (NMEA 0183).
    pub max_line_len: usize,
    /// Reject sentences without a `*hh` checksum. Default `true`.
    pub require_checksum: bool,
    /// AIS target table capacity; the target with the oldest report is evicted for a new
    /// one. Default 128.
    pub max_targets: usize,
    /// A heading older than this is not fresh, s. Default 1.0 (gyros send at 10 Hz+).
    pub heading_timeout_s: f64,
    /// A rate of turn older than this is not fresh (and reads 0), s. Default 1.0.
    pub rate_timeout_s: f64,
    /// A GNSS (or VDO) fix older than this is not fresh, s. Default 2.5 (receivers send
    /// at 1 Hz or faster).
    pub position_timeout_s: f64,
    /// AIS reports farther than this from the own ship are left out of frames, m.
    /// Default 1000: far enough for the tracker to hold a track before the target comes
    /// into the policy's 200 m view.
    pub contact_range_m: f32,
    /// Targets without a report for this long are deleted from the table, s. Default 600.
    pub target_forget_s: f64,
    /// A multi-fragment AIS message not complete within this is abandoned, s. Default 2.0
    /// (fragments are sent back to back in one slot train).
    pub ais_fragment_timeout_s: f64,
    /// The own ship's MMSI, if known; otherwise learned from the first VDO position
    /// report. VDM reports from this MMSI are not targets. Default `None`.
    pub own_mmsi: Option<u32>,
    /// Dead-reckon the own position from its fix time to the frame time. Default `true`.
    pub extrapolate: bool,
    /// Longest dead-reckoning interval, s; older fixes are projected no further. Default 30.
    pub max_extrapolation_s: f64,
    /// Below this speed over ground COG is not used as a heading fallback, m/s. Default 0.5.
    pub cog_heading_min_speed_m_s: f64,
    /// A multi-sentence route (RTE) whose next sentence does not come within this is
    /// abandoned, s. Default 5.0 (plotters send a route's sentences back to back).
    pub route_timeout_s: f64,
}

impl NmeaConfig {
    /// The defaults documented on each field, for `vessel_id` on a map with `origin`.
    pub fn new(vessel_id: u32, origin: GeoOrigin) -> Self {
        Self {
            vessel_id,
            origin,
            max_line_len: DEFAULT_MAX_LINE_LEN,
            require_checksum: true,
            max_targets: 128,
            heading_timeout_s: 1.0,
            rate_timeout_s: 1.0,
            position_timeout_s: 2.5,
            contact_range_m: 1000.0,
            target_forget_s: 600.0,
            ais_fragment_timeout_s: 2.0,
            own_mmsi: None,
            extrapolate: true,
            max_extrapolation_s: 30.0,
            cog_heading_min_speed_m_s: 0.5,
            route_timeout_s: 5.0,
        }
    }
}

/// A value and the receive time it arrived at.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Timed<T> {
    value: T,
    at_ns: u64,
}

/// A position fix with its over-ground motion.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fix {
    lat_deg: f64,
    lon_deg: f64,
    sog_m_s: Option<f64>,
    /// Course over ground, degrees true.
    cog_deg: Option<f64>,
}

/// One AIS target (another station) as last reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AisTarget {
    /// The station's MMSI.
    pub mmsi: u32,
    /// The last report's message type (1, 2, 3: class A; 18: class B).
    pub msg_type: u8,
    /// Latitude of the last report, degrees north.
    pub lat_deg: f64,
    /// Longitude of the last report, degrees east.
    pub lon_deg: f64,
    /// Speed over ground, m/s, if reported.
    pub sog_m_s: Option<f64>,
    /// Course over ground, degrees true, if reported.
    pub cog_deg: Option<f64>,
    /// True heading, degrees, if reported.
    pub heading_deg: Option<u16>,
    /// Navigation status (class A), if defined.
    pub nav_status: Option<u8>,
    /// Receive time of the first report, ns.
    pub first_seen_ns: u64,
    /// Receive time of the last report, ns.
    pub last_seen_ns: u64,
    /// Position reports received.
    pub reports: u64,
}

impl AisTarget {
    /// Seconds since the last report at `now_ns` (0 if the clock is behind the report).
    pub fn age_s(&self, now_ns: u64) -> f64 {
        ns_to_s(now_ns.saturating_sub(self.last_seen_ns))
    }
}

/// A radar target sentence waiting for the next frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum PendingPlot {
    /// TTM: distance (m) and bearing (degrees, true or relative to the bow).
    Polar {
        target: u16,
        distance_m: f64,
        bearing_deg: f64,
        relative: bool,
    },
    /// TLL: latitude and longitude.
    Geo {
        target: u16,
        lat_deg: f64,
        lon_deg: f64,
    },
}

impl PendingPlot {
    fn target(&self) -> u16 {
        match *self {
            Self::Polar { target, .. } | Self::Geo { target, .. } => target,
        }
    }
}

/// Which own-ship inputs a frame was filled from, and how many contacts it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameStatus {
    /// `psi` came from a fresh HDT/THS (or VDO heading).
    pub heading_fresh: bool,
    /// `psi` was taken from the course over ground (no fresh heading sensor).
    pub heading_from_cog: bool,
    /// `r` came from a fresh ROT (otherwise it reads 0).
    pub yaw_rate_fresh: bool,
    /// `x, y` came from a fresh RMC or VDO fix.
    pub position_fresh: bool,
    /// `u, v` came from a fresh fix with SOG.
    pub velocity_fresh: bool,
    /// The fix was the own ship's AIS (VDO) because RMC was stale or absent.
    pub position_from_vdo: bool,
    /// AIS reports written.
    pub ais_reports: usize,
    /// Radar plots written.
    pub plots: usize,
    /// AIS targets held in the table.
    pub targets: usize,
}

impl FrameStatus {
    /// Whether heading (sensor or COG), position and velocity are all fresh: the own
    /// state is complete enough to publish.
    pub fn own_complete(&self) -> bool {
        (self.heading_fresh || self.heading_from_cog) && self.position_fresh && self.velocity_fresh
    }
}

fn ns_to_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn s_to_ns(s: f64) -> u64 {
    if s.is_finite() && s > 0.0 {
        (s * 1e9) as u64
    } else {
        0
    }
}

/// Over-ground velocity (east, north) from speed and a course in degrees true.
fn velocity_en(sog: Option<f64>, course_deg: Option<f64>) -> (f64, f64) {
    match (sog, course_deg) {
        (Some(s), Some(c)) => {
            let c = c.to_radians();
            (s * c.sin(), s * c.cos())
        }
        _ => (0.0, 0.0),
    }
}

/// The bridge's orders: the current mission's goal and route, its number and issue.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Orders {
    goal: (f32, f32),
    /// The waypoints before the goal; unused slots zero.
    route: [Waypoint; MAX_WAYPOINTS],
    route_len: usize,
    /// Number and issue of the current mission (0, 0 until one is issued).
    mission: (u32, u64),
}

impl Orders {
    /// Issues a new mission (number and issue +1) with this goal and route.
    fn issue(&mut self, goal: (f32, f32), route: [Waypoint; MAX_WAYPOINTS], route_len: usize) {
        self.goal = goal;
        self.route = route;
        self.route_len = route_len.min(MAX_WAYPOINTS);
        self.mission = (
            self.mission.0.wrapping_add(1),
            self.mission.1.saturating_add(1),
        );
    }

    /// Whether a mission has been issued and `r` gives the same goal and route, bit for bit.
    fn same_as(&self, r: &ResolvedRoute) -> bool {
        let bits = |w: &Waypoint| (w.x.to_bits(), w.y.to_bits());
        self.mission.1 > 0
            && self.goal.0.to_bits() == r.goal.0.to_bits()
            && self.goal.1.to_bits() == r.goal.1.to_bits()
            && self.route_len == r.route_len
            && self.route.iter().map(bits).eq(r.route.iter().map(bits))
    }
}

/// The NMEA bridge: frames bytes, parses, assembles AIS, keeps the latest state.
#[derive(Debug, Clone)]
pub struct NmeaBridge {
    config: NmeaConfig,
    framer: LineFramer,
    core: Core,
    seq: u64,
}

/// Everything but the framer, so a framed line (borrowed from the framer) can be applied.
#[derive(Debug, Clone)]
struct Core {
    counters: NmeaCounters,
    assembler: FragmentAssembler,
    heading: Option<Timed<f64>>,
    rate: Option<Timed<f64>>,
    rmc: Option<Timed<Fix>>,
    vdo: Option<Timed<Fix>>,
    vdo_heading: Option<Timed<f64>>,
    utc: Option<(UtcDate, UtcTime)>,
    own_mmsi: Option<u32>,
    targets: Vec<AisTarget>,
    max_targets: usize,
    require_checksum: bool,
    /// AIS reports received since the last frame, oldest first, one per station.
    pending_ais: Vec<AisTarget>,
    /// Radar target sentences received since the last frame, one per target number.
    pending_plots: Vec<PendingPlot>,
    /// The map's origin (a copy of the configuration's), for routes.
    origin: GeoOrigin,
    /// WPL waypoints by identifier (boxed: a few KB, allocated once).
    waypoints: Box<WaypointTable>,
    /// The RTE route being received.
    routes: RouteAssembler,
    /// The current mission.
    orders: Orders,
}

impl NmeaBridge {
    /// A bridge with empty state. Allocates its buffers and target table here only.
    pub fn new(config: NmeaConfig) -> Self {
        let max_targets = config.max_targets.max(1);
        Self {
            framer: LineFramer::new(config.max_line_len),
            core: Core {
                counters: NmeaCounters::default(),
                assembler: FragmentAssembler::new(s_to_ns(config.ais_fragment_timeout_s)),
                heading: None,
                rate: None,
                rmc: None,
                vdo: None,
                vdo_heading: None,
                utc: None,
                own_mmsi: config.own_mmsi,
                targets: Vec::with_capacity(max_targets),
                max_targets,
                require_checksum: config.require_checksum,
                pending_ais: Vec::with_capacity(MAX_AIS_REPORTS),
                pending_plots: Vec::with_capacity(MAX_PLOTS),
                origin: config.origin,
                waypoints: Box::new(WaypointTable::new()),
                routes: RouteAssembler::new(s_to_ns(config.route_timeout_s)),
                orders: Orders {
                    goal: (0.0, 0.0),
                    route: [Waypoint::default(); MAX_WAYPOINTS],
                    route_len: 0,
                    mission: (0, 0),
                },
            },
            config,
            seq: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &NmeaConfig {
        &self.config
    }

    /// Feeds bytes read at `now_ns` (host receive clock). Reads may split sentences
    /// anywhere; complete sentences are applied in order.
    pub fn push_bytes(&mut self, now_ns: u64, bytes: &[u8]) {
        for &b in bytes {
            if let Some(line) = self.framer.push_byte(b, &mut self.core.counters) {
                // Rejections are counted inside; the stream goes on.
                let _ = self.core.apply_line(now_ns, line);
            }
        }
    }

    /// Applies one complete line (no framing: the line is a whole sentence, with or
    /// without its CR/LF). Returns the rejection, if any, after counting it.
    pub fn push_line(&mut self, now_ns: u64, line: &[u8]) -> Result<(), Rejection> {
        let line = line.strip_suffix(b"\n").unwrap_or(line);
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        self.core.counters.bytes_in += line.len() as u64;
        self.core.apply_line(now_ns, line)
    }

    /// Abandons incomplete AIS messages and routes past their timeouts and deletes
    /// targets not heard for `target_forget_s`. [`NmeaBridge::fill_frame`] calls it.
    pub fn expire(&mut self, now_ns: u64) {
        let c = &mut self.core;
        c.counters.ais_fragment_error += c.assembler.expire(now_ns);
        c.counters.route_sequence_error += u64::from(c.routes.expire(now_ns));
        let forget = s_to_ns(self.config.target_forget_s);
        c.targets
            .retain(|t| now_ns.saturating_sub(t.last_seen_ns) <= forget);
    }

    /// Sets the goal written to every frame (world metres) and issues a new mission
    /// straight to it (any route is cleared): the frames from now on carry the new
    /// number. A route received later (RTE) replaces it.
    pub fn set_goal(&mut self, x: f32, y: f32) {
        self.core
            .orders
            .issue((x, y), [Waypoint::default(); MAX_WAYPOINTS], 0);
    }

    /// The current mission, stamped `now_ns`: straight to the goal set by
    /// [`NmeaBridge::set_goal`], or along the latest accepted route (its waypoints but
    /// the last in `route`, the last as the goal); what the bridge process gives its
    /// vessel's autopilot.
    pub fn mission(&self, now_ns: u64) -> Mission {
        let o = &self.core.orders;
        Mission {
            stamp_ns: now_ns,
            route_len: o.route_len as u32,
            route: o.route,
            ..Mission::direct(
                self.config.vessel_id,
                o.mission.1,
                o.mission.0,
                o.goal.0,
                o.goal.1,
            )
        }
    }

    /// The latitude and longitude (degrees) of the waypoint a WPL named `id`, if held.
    pub fn waypoint(&self, id: &str) -> Option<(f64, f64)> {
        self.core.waypoints.get(id.as_bytes())
    }

    /// Waypoints (WPL) held, at most
    /// [`MAX_STORED_WAYPOINTS`](super::route::MAX_STORED_WAYPOINTS).
    pub fn waypoint_count(&self) -> usize {
        self.core.waypoints.len()
    }

    /// The counters since construction.
    pub fn counters(&self) -> NmeaCounters {
        self.core.counters
    }

    /// The AIS target table, in no particular order.
    pub fn targets(&self) -> &[AisTarget] {
        &self.core.targets
    }

    /// The target with this MMSI, if held.
    pub fn target(&self, mmsi: u32) -> Option<&AisTarget> {
        self.core.targets.iter().find(|t| t.mmsi == mmsi)
    }

    /// The own ship's MMSI: configured, or learned from VDO.
    pub fn own_mmsi(&self) -> Option<u32> {
        self.core.own_mmsi
    }

    /// Latest UTC date and time from RMC (the GNSS clock; frames use the host clock).
    pub fn gnss_utc(&self) -> Option<(UtcDate, UtcTime)> {
        self.core.utc
    }

    /// Latest heading in the world convention (rad CCW from east) if fresh at `now_ns`:
    /// the input for [`encode_htc`](super::autopilot::encode_htc).
    pub fn heading_psi(&self, now_ns: u64) -> Option<f32> {
        self.core
            .heading(now_ns, &self.config)
            .map(|deg| heading_from_compass_deg(deg as f32))
    }

    /// Fills `frame` for time `now_ns`: vessel id, a sequence number (+1 per call),
    /// `stamp_ns = now_ns`, own state, goal, and the contacts received since the last
    /// call; radar picture and boundary set to "no return" (see the module docs).
    /// Returns what the own state was built from.
    pub fn fill_frame(&mut self, now_ns: u64, frame: &mut SensorFrame) -> FrameStatus {
        self.expire(now_ns);
        self.seq += 1;
        let cfg = &self.config;
        let c = &mut self.core;
        let mut st = FrameStatus {
            targets: c.targets.len(),
            ..FrameStatus::default()
        };
        frame.vessel_id = cfg.vessel_id;
        frame.seq = self.seq;
        frame.stamp_ns = now_ns;
        frame.goal_x = c.orders.goal.0;
        frame.goal_y = c.orders.goal.1;
        frame.mission = c.orders.mission.0;
        frame.radar = [RADAR_MAX_RANGE_M; RADAR_SECTORS];
        frame.boundary = [BOUNDARY_MAX_RANGE_M; BOUNDARY_DIRS];
        frame.scan = RadarScan::default();
        frame.plots = [RadarPlot::default(); MAX_PLOTS];
        frame.ais = [AisReport::default(); MAX_AIS_REPORTS];

        // Fix: RMC when fresh, else VDO when fresh, else the newer of the two (stale).
        let pos_to = s_to_ns(cfg.position_timeout_s);
        let fresh = |f: &Option<Timed<Fix>>| f.filter(|f| now_ns.saturating_sub(f.at_ns) <= pos_to);
        let (fix, from_vdo) = match (fresh(&c.rmc), fresh(&c.vdo)) {
            (Some(f), _) => (Some(f), false),
            (None, Some(f)) => (Some(f), true),
            (None, None) => match (c.rmc, c.vdo) {
                (Some(r), Some(v)) if v.at_ns > r.at_ns => (Some(v), true),
                (Some(r), _) => (Some(r), false),
                (None, v) => (v, v.is_some()),
            },
        };
        let fix_fresh = fix.is_some_and(|f| now_ns.saturating_sub(f.at_ns) <= pos_to);

        // Heading: sensor, else COG when moving.
        let mut psi = frame.own.psi;
        if let Some(deg) = c.heading(now_ns, cfg) {
            psi = heading_from_compass_deg(deg as f32);
            st.heading_fresh = true;
        } else if let Some(f) = fix.filter(|_| fix_fresh)
            && let (Some(s), Some(cog)) = (f.value.sog_m_s, f.value.cog_deg)
            && s >= cfg.cog_heading_min_speed_m_s
        {
            psi = heading_from_compass_deg(cog as f32);
            st.heading_from_cog = true;
        } else if let Some(h) = c.heading.or(c.vdo_heading) {
            psi = heading_from_compass_deg(h.value as f32);
        }

        let rate_to = s_to_ns(cfg.rate_timeout_s);
        let r = match c.rate {
            Some(t) if now_ns.saturating_sub(t.at_ns) <= rate_to => {
                st.yaw_rate_fresh = true;
                t.value
            }
            _ => 0.0,
        };

        let mut own = OwnState {
            psi,
            r: r as f32,
            ..OwnState::default()
        };
        let mut own_xy = None;
        if let Some(f) = fix {
            let (mut x, mut y) = cfg.origin.to_local(f.value.lat_deg, f.value.lon_deg);
            let course = f.value.cog_deg.or(Some(90.0 - f64::from(psi).to_degrees()));
            let (vx, vy) = velocity_en(f.value.sog_m_s, course);
            if cfg.extrapolate {
                let dt = ns_to_s(now_ns.saturating_sub(f.at_ns)).min(cfg.max_extrapolation_s);
                x += vx * dt;
                y += vy * dt;
            }
            let (u, v) = world_to_body(vx as f32, vy as f32, psi);
            own.x = x as f32;
            own.y = y as f32;
            own.u = u;
            own.v = v;
            own_xy = Some((x, y));
            st.position_fresh = fix_fresh;
            st.velocity_fresh = fix_fresh && f.value.sog_m_s.is_some();
            st.position_from_vdo = from_vdo;
        }
        frame.own = own;

        // Contacts: what arrived since the last frame, each once.
        if let Some((ox, oy)) = own_xy {
            c.write_contacts(now_ns, cfg, (ox, oy, psi), frame, &mut st);
        }
        c.pending_ais.clear();
        c.pending_plots.clear();
        st
    }
}

impl Core {
    /// Writes the pending AIS reports and radar targets into `frame` for an own ship at
    /// `(x, y)` with heading `psi`.
    fn write_contacts(
        &mut self,
        now_ns: u64,
        cfg: &NmeaConfig,
        (ox, oy, psi): (f64, f64, f32),
        frame: &mut SensorFrame,
        st: &mut FrameStatus,
    ) {
        let mut n = 0;
        for t in &self.pending_ais {
            let (tx, ty) = cfg.origin.to_local(t.lat_deg, t.lon_deg);
            let d = (tx - ox).hypot(ty - oy);
            if d.is_nan() || d > f64::from(cfg.contact_range_m) {
                continue;
            }
            let Some(sog) = t.sog_m_s else {
                self.counters.ais_no_motion += 1;
                continue;
            };
            let cog_deg = t.cog_deg.or(t.heading_deg.map(f64::from)).unwrap_or(0.0);
            let Some(slot) = frame.ais.get_mut(n) else {
                self.counters.contacts_dropped += 1;
                continue;
            };
            *slot = AisReport {
                mmsi: t.mmsi,
                x: tx as f32,
                y: ty as f32,
                cog: heading_from_compass_deg(cog_deg as f32),
                sog: sog as f32,
                age_s: ns_to_s(now_ns.saturating_sub(t.last_seen_ns)) as f32,
                class_b: t.msg_type == 18,
                valid: true,
            };
            n += 1;
        }
        st.ais_reports = n;
        let compass = f64::from(portpilot_protocol::frame::compass_deg_from_heading(psi));
        let mut n = 0;
        for p in &self.pending_plots {
            let (range, bearing_deg) = match *p {
                PendingPlot::Polar {
                    distance_m,
                    bearing_deg,
                    relative,
                    ..
                } => (
                    distance_m,
                    if relative {
                        bearing_deg
                    } else {
                        bearing_deg - compass
                    },
                ),
                PendingPlot::Geo {
                    lat_deg, lon_deg, ..
                } => {
                    let (tx, ty) = cfg.origin.to_local(lat_deg, lon_deg);
                    let (dx, dy) = (tx - ox, ty - oy);
                    // Compass bearing of the offset, then relative to the heading.
                    (dx.hypot(dy), dx.atan2(dy).to_degrees() - compass)
                }
            };
            if range.is_nan() || range > f64::from(RADAR_MAX_RANGE_M) {
                continue;
            }
            let Some(slot) = frame.plots.get_mut(n) else {
                self.counters.contacts_dropped += 1;
                continue;
            };
            *slot = RadarPlot {
                range_m: range as f32,
                bearing: wrap_2pi((bearing_deg as f32).to_radians()),
                valid: true,
            };
            n += 1;
        }
        st.plots = n;
    }

    /// Queues a radar target sentence for the next frame (one per target number).
    fn push_plot(&mut self, p: PendingPlot) {
        if let Some(q) = self
            .pending_plots
            .iter_mut()
            .find(|q| q.target() == p.target())
        {
            *q = p;
        } else if self.pending_plots.len() < MAX_PLOTS {
            self.pending_plots.push(p);
        } else {
            self.counters.contacts_dropped += 1;
        }
    }

    fn heading(&self, now_ns: u64, cfg: &NmeaConfig) -> Option<f64> {
        let to = s_to_ns(cfg.heading_timeout_s);
        let fresh = |h: Option<Timed<f64>>| h.filter(|h| now_ns.saturating_sub(h.at_ns) <= to);
        fresh(self.heading)
            .or(fresh(self.vdo_heading))
            .map(|h| h.value)
    }

    fn apply_line(&mut self, now_ns: u64, line: &[u8]) -> Result<(), Rejection> {
        match parse_line(line, self.require_checksum) {
            Err(why) => {
                self.counters.count(why);
                Err(why)
            }
            Ok(s) => {
                if self.apply(now_ns, s) {
                    self.counters.sentences_ok += 1;
                }
                Ok(())
            }
        }
    }

    /// Applies a parsed sentence; `false` when an AIS fragment or an RTE sentence was
    /// rejected (counted).
    fn apply(&mut self, now_ns: u64, s: Sentence<'_>) -> bool {
        match s {
            Sentence::Hdt { heading_deg } | Sentence::Ths { heading_deg, .. } => {
                self.heading = Some(Timed {
                    value: heading_deg,
                    at_ns: now_ns,
                });
                true
            }
            Sentence::Rot { rate_deg_min } => {
                // NMEA: degrees/minute, positive to starboard (clockwise). Ours: rad/s CCW.
                self.rate = Some(Timed {
                    value: -rate_deg_min.to_radians() / 60.0,
                    at_ns: now_ns,
                });
                true
            }
            Sentence::Rmc(rmc) => {
                self.apply_rmc(now_ns, &rmc);
                true
            }
            Sentence::Ttm {
                target,
                distance_m,
                bearing_deg,
                relative,
            } => {
                self.push_plot(PendingPlot::Polar {
                    target,
                    distance_m,
                    bearing_deg,
                    relative,
                });
                true
            }
            Sentence::Tll {
                target,
                lat_deg,
                lon_deg,
            } => {
                self.push_plot(PendingPlot::Geo {
                    target,
                    lat_deg,
                    lon_deg,
                });
                true
            }
            Sentence::Wpl {
                id,
                lat_deg,
                lon_deg,
            } => {
                if self.waypoints.insert(id, lat_deg, lon_deg) {
                    self.counters.waypoints_evicted += 1;
                }
                true
            }
            Sentence::Rte(rte) => self.apply_rte(now_ns, &rte),
            Sentence::Vdm(f) => {
                let mut abandoned = 0;
                let r = self.assembler.push(now_ns, &f, &mut abandoned);
                self.counters.ais_fragment_error += abandoned;
                match r {
                    Ok(Assembly::Pending) => true,
                    Ok(Assembly::Complete { own, message }) => {
                        self.apply_ais(now_ns, own, message);
                        true
                    }
                    Err(FragmentError::Sequence) => {
                        self.counters.ais_fragment_error += 1;
                        false
                    }
                    Err(FragmentError::Payload(_)) => {
                        self.counters.ais_payload_error += 1;
                        false
                    }
                }
            }
        }
    }

    /// One RTE sentence: assembled; a complete route that differs from the orders
    /// becomes the new mission. `false` when the sentence (or its route) was refused.
    fn apply_rte(&mut self, now_ns: u64, rte: &Rte<'_>) -> bool {
        let mut abandoned = false;
        let outcome = self
            .routes
            .push(now_ns, rte, &self.waypoints, &self.origin, &mut abandoned);
        self.counters.route_sequence_error += u64::from(abandoned);
        match outcome {
            RteOutcome::Pending => true,
            RteOutcome::Complete(r) => {
                if self.orders.same_as(&r) {
                    self.counters.routes_unchanged += 1;
                } else {
                    self.orders.issue(r.goal, r.route, r.route_len);
                    self.counters.routes_accepted += 1;
                }
                true
            }
            RteOutcome::Refused(why) => {
                let field = match why {
                    RouteError::Sequence => &mut self.counters.route_sequence_error,
                    RouteError::UnknownWaypoint => &mut self.counters.route_unknown_waypoint,
                    RouteError::TooLong => &mut self.counters.route_too_long,
                    RouteError::OutOfEnvelope => &mut self.counters.route_out_of_envelope,
                };
                *field += 1;
                false
            }
        }
    }

    fn apply_rmc(&mut self, now_ns: u64, rmc: &Rmc) {
        self.rmc = Some(Timed {
            value: Fix {
                lat_deg: rmc.lat_deg,
                lon_deg: rmc.lon_deg,
                sog_m_s: rmc.sog_kn.map(|k| k * KNOT_M_S),
                cog_deg: rmc.cog_deg,
            },
            at_ns: now_ns,
        });
        if let (Some(d), Some(t)) = (rmc.date, rmc.time) {
            self.utc = Some((d, t));
        }
    }

    fn apply_ais(&mut self, now_ns: u64, own: bool, m: AisMessage) {
        let p: AisPosition = match m {
            AisMessage::Position(p) => p,
            AisMessage::Other { .. } => {
                self.counters.ais_unsupported_type += 1;
                return;
            }
        };
        let (Some(lat_deg), Some(lon_deg)) = (p.lat_deg, p.lon_deg) else {
            self.counters.ais_no_position += 1;
            return;
        };
        let sog_m_s = p.sog_kn.map(|k| k * KNOT_M_S);
        if own {
            if self.own_mmsi.is_none() {
                self.own_mmsi = Some(p.mmsi);
            }
            self.vdo = Some(Timed {
                value: Fix {
                    lat_deg,
                    lon_deg,
                    sog_m_s,
                    cog_deg: p.cog_deg,
                },
                at_ns: now_ns,
            });
            if let Some(h) = p.heading_deg {
                self.vdo_heading = Some(Timed {
                    value: f64::from(h),
                    at_ns: now_ns,
                });
            }
            return;
        }
        if self.own_mmsi == Some(p.mmsi) {
            return;
        }
        let report = AisTarget {
            mmsi: p.mmsi,
            msg_type: p.msg_type,
            lat_deg,
            lon_deg,
            sog_m_s,
            cog_deg: p.cog_deg,
            heading_deg: p.heading_deg,
            nav_status: p.nav_status,
            first_seen_ns: now_ns,
            last_seen_ns: now_ns,
            reports: 1,
        };
        // The report goes to the next frame, once (the latest of a station).
        if let Some(q) = self.pending_ais.iter_mut().find(|q| q.mmsi == p.mmsi) {
            *q = report;
        } else {
            if self.pending_ais.len() >= MAX_AIS_REPORTS {
                self.pending_ais.remove(0);
                self.counters.contacts_dropped += 1;
            }
            self.pending_ais.push(report);
        }
        if let Some(t) = self.targets.iter_mut().find(|t| t.mmsi == p.mmsi) {
            *t = AisTarget {
                first_seen_ns: t.first_seen_ns,
                reports: t.reports + 1,
                ..report
            };
            return;
        }
        if self.targets.len() >= self.max_targets
            && let Some(oldest) = self
                .targets
                .iter()
                .enumerate()
                .min_by_key(|(_, t)| t.last_seen_ns)
                .map(|(i, _)| i)
        {
            self.targets.swap_remove(oldest);
            self.counters.ais_targets_evicted += 1;
        }
        self.targets.push(report);
    }
}
