//! The voyage plan a chart plotter sends: named waypoints (WPL) in a bounded table, and
//! routes (RTE, possibly several sentences) assembled in order into a list of waypoint
//! identifiers, then resolved against the table into local-frame waypoints.
//! Invariant: fixed-size storage only (arrays, no allocation after construction), and a
//! route is all or nothing: it resolves only when every sentence arrived in order and
//! every waypoint it names is known and inside the frames' envelope.
//!
//! Policies:
//! * The waypoint table holds [`MAX_STORED_WAYPOINTS`] identifiers. A WPL for a held
//!   identifier replaces its position (a moved waypoint); a new identifier when the table
//!   is full replaces the waypoint received longest ago (`waypoints_evicted`). A plotter
//!   sends a route's WPLs just before its RTEs, so the route being sent is always the
//!   freshest part of the table.
//! * Route sentences must come as `1..=total` of one route (same identifier, same `c`/`w`
//!   mode, same total), each within the timeout of the previous one. Anything else is
//!   one `route_sequence_error` per fault and leaves no partial route behind: a sentence
//!   with no route pending or out of order (the pending route is dropped with it), and
//!   an unfinished route superseded by a new sentence 1 or timed out.
//! * A route is resolved when its last sentence arrives, against the waypoints held then
//!   (a WPL arriving after the RTE does not complete it; the plotter's next cycle will).

use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::messages::{MAX_ABS_POSITION_M, MAX_WAYPOINTS, Waypoint};

use super::sentence::{MAX_IDENT_LEN, Rte};

/// Waypoints (WPL) the bridge holds, by identifier.
pub const MAX_STORED_WAYPOINTS: usize = 64;

/// Waypoints an accepted route may name: the mission's [`MAX_WAYPOINTS`] plus its goal
/// (the route's last waypoint).
pub const MAX_ROUTE_WAYPOINTS: usize = MAX_WAYPOINTS + 1;

/// A waypoint or route identifier, stored inline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Ident {
    len: u8,
    bytes: [u8; MAX_IDENT_LEN],
}

impl Ident {
    /// `None` when longer than [`MAX_IDENT_LEN`] (the parser refuses those already).
    fn new(s: &[u8]) -> Option<Self> {
        let mut bytes = [0u8; MAX_IDENT_LEN];
        bytes.get_mut(..s.len())?.copy_from_slice(s);
        Some(Self {
            len: s.len() as u8,
            bytes,
        })
    }

    fn as_bytes(&self) -> &[u8] {
        self.bytes.get(..usize::from(self.len)).unwrap_or_default()
    }
}

/// A held waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Stored {
    id: Ident,
    lat_deg: f64,
    lon_deg: f64,
    /// Receive order (larger = newer); deterministic whatever the clock.
    order: u64,
}

/// The WPL table: at most [`MAX_STORED_WAYPOINTS`] waypoints by identifier.
#[derive(Debug, Clone)]
pub(super) struct WaypointTable {
    slots: [Stored; MAX_STORED_WAYPOINTS],
    len: usize,
    next_order: u64,
}

impl WaypointTable {
    pub(super) fn new() -> Self {
        Self {
            slots: [Stored::default(); MAX_STORED_WAYPOINTS],
            len: 0,
            next_order: 0,
        }
    }

    fn held(&self) -> &[Stored] {
        self.slots.get(..self.len).unwrap_or_default()
    }

    /// The latitude and longitude of waypoint `id`, degrees.
    pub(super) fn get(&self, id: &[u8]) -> Option<(f64, f64)> {
        self.held()
            .iter()
            .find(|w| w.id.as_bytes() == id)
            .map(|w| (w.lat_deg, w.lon_deg))
    }

    /// Waypoints held.
    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// Stores (or moves) waypoint `id`; `true` when the oldest waypoint was evicted for it.
    /// An identifier longer than [`MAX_IDENT_LEN`] is not stored.
    pub(super) fn insert(&mut self, id: &[u8], lat_deg: f64, lon_deg: f64) -> bool {
        let Some(id) = Ident::new(id) else {
            return false;
        };
        let order = self.next_order;
        self.next_order += 1;
        let entry = Stored {
            id,
            lat_deg,
            lon_deg,
            order,
        };
        let len = self.len;
        if let Some(w) = self
            .slots
            .iter_mut()
            .take(len)
            .find(|w| w.id.as_bytes() == id.as_bytes())
        {
            *w = entry;
            return false;
        }
        if let Some(slot) = self.slots.get_mut(len) {
            *slot = entry;
            self.len += 1;
            return false;
        }
        if let Some(oldest) = self.slots.iter_mut().min_by_key(|w| w.order) {
            *oldest = entry;
        }
        true
    }
}

/// Why a route was refused (each maps to one [`NmeaCounters`](super::NmeaCounters) field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RouteError {
    /// An RTE sentence out of order, of another route than the one being assembled, or
    /// with no route pending; or an unfinished route superseded or timed out.
    Sequence,
    /// The route names a waypoint no WPL has given.
    UnknownWaypoint,
    /// The route names more than [`MAX_ROUTE_WAYPOINTS`] waypoints.
    TooLong,
    /// A waypoint's position is outside the frames' envelope
    /// ([`MAX_ABS_POSITION_M`] from the map origin).
    OutOfEnvelope,
}

/// A resolved route in the local frame: the mission's waypoints and its goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ResolvedRoute {
    /// The route's last waypoint, local metres.
    pub(super) goal: (f32, f32),
    /// The waypoints before the goal, in order; unused slots zero.
    pub(super) route: [Waypoint; MAX_WAYPOINTS],
    /// Waypoints in use at the front of `route`.
    pub(super) route_len: usize,
}

/// A route being received.
#[derive(Debug, Clone, Copy)]
struct Assembly {
    route_id: Ident,
    working: bool,
    total: u8,
    /// The sentence number expected next.
    next: u8,
    last_ns: u64,
    ids: [Ident; MAX_ROUTE_WAYPOINTS],
    len: usize,
    /// More than [`MAX_ROUTE_WAYPOINTS`] identifiers arrived (the extra ones not kept).
    overflow: bool,
}

impl Assembly {
    fn push_ids(&mut self, rte: &Rte<'_>) {
        for w in rte.waypoints() {
            match (self.ids.get_mut(self.len), Ident::new(w)) {
                (Some(slot), Some(id)) => {
                    *slot = id;
                    self.len += 1;
                }
                _ => self.overflow = true,
            }
        }
    }

    fn resolve(
        &self,
        table: &WaypointTable,
        origin: &GeoOrigin,
    ) -> Result<ResolvedRoute, RouteError> {
        if self.overflow || self.len > MAX_ROUTE_WAYPOINTS {
            return Err(RouteError::TooLong);
        }
        let ids = self.ids.get(..self.len).unwrap_or_default();
        let mut points = [Waypoint::default(); MAX_ROUTE_WAYPOINTS];
        for (p, id) in points.iter_mut().zip(ids) {
            let (lat, lon) = table
                .get(id.as_bytes())
                .ok_or(RouteError::UnknownWaypoint)?;
            let (x, y) = origin.to_local(lat, lon);
            let (x, y) = (x as f32, y as f32);
            let inside = |v: f32| v.is_finite() && v.abs() <= MAX_ABS_POSITION_M;
            if !inside(x) || !inside(y) {
                return Err(RouteError::OutOfEnvelope);
            }
            *p = Waypoint { x, y };
        }
        let Some((goal, before)) = points.get(..self.len).and_then(<[Waypoint]>::split_last) else {
            // The parser refuses RTE sentences without waypoints; never reached.
            return Err(RouteError::UnknownWaypoint);
        };
        let mut route = [Waypoint::default(); MAX_WAYPOINTS];
        for (r, p) in route.iter_mut().zip(before) {
            *r = *p;
        }
        Ok(ResolvedRoute {
            goal: (goal.x, goal.y),
            route,
            route_len: before.len(),
        })
    }
}

/// What one RTE sentence did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum RteOutcome {
    /// Accepted; the route waits for its next sentence.
    Pending,
    /// The route's last sentence: the route, resolved.
    Complete(ResolvedRoute),
    /// The sentence was refused, or completed a route that was refused.
    Refused(RouteError),
}

/// Assembles multi-sentence routes, one at a time.
#[derive(Debug, Clone)]
pub(super) struct RouteAssembler {
    pending: Option<Assembly>,
    timeout_ns: u64,
}

impl RouteAssembler {
    /// An assembler that abandons a route whose next sentence is `timeout_ns` late.
    pub(super) fn new(timeout_ns: u64) -> Self {
        Self {
            pending: None,
            timeout_ns,
        }
    }

    /// Abandons a pending route not continued within the timeout; `true` if one was
    /// (one `route_sequence_error`).
    pub(super) fn expire(&mut self, now_ns: u64) -> bool {
        let late = self
            .pending
            .is_some_and(|a| now_ns.saturating_sub(a.last_ns) > self.timeout_ns);
        if late {
            self.pending = None;
        }
        late
    }

    /// Applies one RTE sentence received at `now_ns`. `abandoned` is set when an
    /// unfinished route was dropped because this sentence started a new one (one more
    /// `route_sequence_error`, besides the outcome).
    pub(super) fn push(
        &mut self,
        now_ns: u64,
        rte: &Rte<'_>,
        table: &WaypointTable,
        origin: &GeoOrigin,
        abandoned: &mut bool,
    ) -> RteOutcome {
        *abandoned = self.expire(now_ns);
        let Some(route_id) = Ident::new(rte.route_id) else {
            self.pending = None;
            return RteOutcome::Refused(RouteError::Sequence);
        };
        if rte.number == 1 {
            *abandoned |= self.pending.take().is_some();
            let mut a = Assembly {
                route_id,
                working: rte.working,
                total: rte.total,
                next: 1,
                last_ns: now_ns,
                ids: [Ident::default(); MAX_ROUTE_WAYPOINTS],
                len: 0,
                overflow: false,
            };
            return self.advance(&mut a, now_ns, rte, table, origin);
        }
        match self.pending.take() {
            Some(mut a)
                if a.route_id == route_id
                    && a.working == rte.working
                    && a.total == rte.total
                    && a.next == rte.number =>
            {
                self.advance(&mut a, now_ns, rte, table, origin)
            }
            // Orphan, out of order, or another route's: the pending one is dropped too,
            // with this one fault counted.
            _ => RteOutcome::Refused(RouteError::Sequence),
        }
    }

    fn advance(
        &mut self,
        a: &mut Assembly,
        now_ns: u64,
        rte: &Rte<'_>,
        table: &WaypointTable,
        origin: &GeoOrigin,
    ) -> RteOutcome {
        a.push_ids(rte);
        a.last_ns = now_ns;
        if rte.number == a.total {
            self.pending = None;
            return match a.resolve(table, origin) {
                Ok(r) => RteOutcome::Complete(r),
                Err(e) => RteOutcome::Refused(e),
            };
        }
        a.next = rte.number + 1;
        self.pending = Some(*a);
        RteOutcome::Pending
    }
}
