//! Following a route: which leg of a mission's voyage plan is active, and where that
//! leg steers the vessel.
//!
//! A route is the start of the voyage (where the vessel was when the mission began),
//! the mission's waypoints in order, and the goal. The vessel steers for the *active
//! point*, the end of the active leg. The active leg advances when the vessel
//!
//! * comes within [`ARRIVAL_RADIUS_M`] of the active point, or
//! * passes the leg's end: its position projected on the leg lies beyond the active
//!   point (it is past the line through the waypoint square to the leg), which is how a
//!   vessel that swung wide to keep clear of another still moves on.
//!
//! The goal is never passed this way: the last leg stays active until the voyage ends.
//!
//! Architecture invariant: the one place that decides the active leg. The simulator's
//! world (reward, observation, metrics) and the onboard autopilot (observation) both run a
//! [`RouteFollower`] on the same `f32` positions, those of the sensor frames, so both
//! hold the same active leg at every tick. It is `Copy`, fixed-size, allocation-free and
//! panic-free: it runs inside the tick.

use crate::messages::{MAX_WAYPOINTS, Mission, Waypoint};

/// Points a route holds: the waypoints and the goal.
pub const MAX_ROUTE_POINTS: usize = MAX_WAYPOINTS + 1;

/// Distance from the active point at which it counts as reached, m.
///
/// Five hull lengths of a 2 m USV, a quarter of its radar picture's near field: close
/// enough that a leg's end is really reached, wide enough that a vessel turning onto
/// the next leg at cruise speed does not circle back for the exact point.
pub const ARRIVAL_RADIUS_M: f32 = 10.0;

/// Default look-ahead of line-of-sight guidance along a leg ([`RouteFollower::look_ahead`]),
/// m: 20 s at the 2 m/s cruise, about seven turning radii of a 2 m USV, so a vessel 20 m
/// off its leg converges at 27 deg, well inside its turn rate, and one on the leg holds
/// the leg's course.
pub const LOOK_AHEAD_M: f32 = 40.0;

/// The active leg of a route and the route itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RouteFollower {
    /// Where the active leg begins: the voyage's start, or the last point passed.
    leg_start: Waypoint,
    /// Waypoints, then the goal; `len` in use.
    points: [Waypoint; MAX_ROUTE_POINTS],
    len: u8,
    /// Index of the active point in `points`.
    active: u8,
}

impl Default for RouteFollower {
    fn default() -> Self {
        Self {
            leg_start: Waypoint::default(),
            points: [Waypoint::default(); MAX_ROUTE_POINTS],
            len: 1,
            active: 0,
        }
    }
}

impl RouteFollower {
    /// A voyage from `(x, y)` by `waypoints` (at most [`MAX_WAYPOINTS`] are used) to
    /// `goal`, with the active leg already advanced for the start position.
    pub fn start(x: f32, y: f32, waypoints: &[Waypoint], goal: Waypoint) -> Self {
        let mut points = [Waypoint::default(); MAX_ROUTE_POINTS];
        let n = waypoints.len().min(MAX_WAYPOINTS);
        for (slot, w) in points.iter_mut().zip(waypoints.iter().take(n)) {
            *slot = *w;
        }
        if let Some(slot) = points.get_mut(n) {
            *slot = goal;
        }
        let mut r = Self {
            leg_start: Waypoint { x, y },
            points,
            len: (n + 1) as u8,
            active: 0,
        };
        r.update(x, y);
        r
    }

    /// A route of one leg, from `(x, y)` straight to `(goal_x, goal_y)`.
    pub fn direct(x: f32, y: f32, goal_x: f32, goal_y: f32) -> Self {
        Self::start(
            x,
            y,
            &[],
            Waypoint {
                x: goal_x,
                y: goal_y,
            },
        )
    }

    /// The voyage of `mission` from `(x, y)`.
    pub fn of_mission(m: &Mission, x: f32, y: f32) -> Self {
        Self::start(
            x,
            y,
            m.waypoints(),
            Waypoint {
                x: m.goal_x,
                y: m.goal_y,
            },
        )
    }

    /// Advances the active leg for the vessel at `(x, y)` (see the module docs).
    pub fn update(&mut self, x: f32, y: f32) {
        while usize::from(self.active) + 1 < usize::from(self.len) {
            let b = self.active_point();
            let a = self.leg_start;
            let (lx, ly) = (b.x - a.x, b.y - a.y);
            let (px, py) = (x - a.x, y - a.y);
            let len2 = lx * lx + ly * ly;
            let arrived = (x - b.x).hypot(y - b.y) < ARRIVAL_RADIUS_M;
            let passed = len2 > 0.0 && px * lx + py * ly >= len2;
            if !(arrived || passed || len2 == 0.0) {
                break;
            }
            self.leg_start = b;
            self.active += 1;
        }
    }

    /// The end of the active leg: the point the vessel steers for.
    pub fn active_point(&self) -> Waypoint {
        self.points
            .get(usize::from(self.active))
            .copied()
            .unwrap_or_default()
    }

    /// The point after the active one (the goal itself on the last leg).
    pub fn next_point(&self) -> Waypoint {
        let i = (usize::from(self.active) + 1).min(usize::from(self.len) - 1);
        self.points.get(i).copied().unwrap_or_default()
    }

    /// Where the active leg began.
    pub fn leg_start(&self) -> Waypoint {
        self.leg_start
    }

    /// The goal.
    pub fn goal(&self) -> Waypoint {
        self.points
            .get(usize::from(self.len) - 1)
            .copied()
            .unwrap_or_default()
    }

    /// Whether the active leg is the last, the one to the goal.
    pub fn on_final_leg(&self) -> bool {
        usize::from(self.active) + 1 >= usize::from(self.len)
    }

    /// The waypoints before the goal.
    pub fn waypoints(&self) -> &[Waypoint] {
        self.points.get(..usize::from(self.len) - 1).unwrap_or(&[])
    }

    /// Legs of the route (waypoints + 1).
    pub fn legs(&self) -> usize {
        usize::from(self.len)
    }

    /// Legs completed so far.
    pub fn legs_done(&self) -> usize {
        usize::from(self.active)
    }

    /// Distance still to sail from `(x, y)`: to the active point, then along every leg
    /// after it to the goal, m.
    pub fn remaining(&self, x: f32, y: f32) -> f32 {
        let b = self.active_point();
        let mut d = (b.x - x).hypot(b.y - y);
        let mut prev = b;
        for p in self
            .points
            .iter()
            .take(usize::from(self.len))
            .skip(usize::from(self.active) + 1)
        {
            d += (p.x - prev.x).hypot(p.y - prev.y);
            prev = *p;
        }
        d
    }

    /// Signed cross-track distance of `(x, y)` from the active leg's line, m: positive
    /// to port of the leg's direction (left, as the body frame's `y`). 0 on a leg of no
    /// length.
    pub fn cross_track(&self, x: f32, y: f32) -> f32 {
        let (a, b) = (self.leg_start, self.active_point());
        let (lx, ly) = (b.x - a.x, b.y - a.y);
        let l = lx.hypot(ly);
        if l <= 0.0 {
            return 0.0;
        }
        (lx * (y - a.y) - ly * (x - a.x)) / l
    }

    /// The line-of-sight point of the active leg for the vessel at `(x, y)`: the point
    /// `look_ahead_m` beyond the vessel's projection on the leg, or the active point
    /// once that lies beyond it (the active point itself on a leg of no length).
    ///
    /// Steering for it is line-of-sight guidance: on the leg the course is the leg's,
    /// and a vessel set off the leg by `e` metres converges back at
    /// `atan(e / look_ahead_m)` to it, where steering for the active point would bring
    /// it back only as the point nears.
    pub fn look_ahead(&self, x: f32, y: f32, look_ahead_m: f32) -> Waypoint {
        let (a, b) = (self.leg_start, self.active_point());
        let (lx, ly) = (b.x - a.x, b.y - a.y);
        let l = lx.hypot(ly);
        if l.is_nan() || l <= 0.0 {
            return b;
        }
        let (ux, uy) = (lx / l, ly / l);
        let s = (x - a.x) * ux + (y - a.y) * uy + look_ahead_m.max(0.0);
        if s.is_nan() || s >= l {
            return b;
        }
        let s = s.max(0.0);
        Waypoint {
            x: a.x + ux * s,
            y: a.y + uy * s,
        }
    }

    /// The mission that orders this route, under the given header fields.
    pub fn mission(&self, vessel_id: u32, issue: u64, number: u32) -> Mission {
        let g = self.goal();
        let mut m = Mission::direct(vessel_id, issue, number, g.x, g.y);
        let wps = self.waypoints();
        m.route_len = wps.len() as u32;
        for (slot, w) in m.route.iter_mut().zip(wps) {
            *slot = *w;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wp(x: f32, y: f32) -> Waypoint {
        Waypoint { x, y }
    }

    #[test]
    fn direct_route_is_one_leg_to_the_goal() {
        let r = RouteFollower::start(0.0, 0.0, &[], wp(300.0, 0.0));
        assert!(r.on_final_leg());
        assert_eq!(r.legs(), 1);
        assert_eq!(r.active_point(), wp(300.0, 0.0));
        assert_eq!(r.next_point(), wp(300.0, 0.0));
        assert!((r.remaining(100.0, 0.0) - 200.0).abs() < 1e-3);
    }

    #[test]
    fn leg_advances_on_arrival_and_on_passing_but_never_past_the_goal() {
        let wps = [wp(100.0, 0.0), wp(100.0, 100.0)];
        let mut r = RouteFollower::start(0.0, 0.0, &wps, wp(0.0, 100.0));
        assert_eq!(r.legs_done(), 0);
        assert!((r.remaining(0.0, 0.0) - 300.0).abs() < 1e-3);
        // Short of the first waypoint and outside its radius: stays.
        r.update(80.0, 15.0);
        assert_eq!(r.legs_done(), 0);
        // Within the arrival radius.
        r.update(95.0, 5.0);
        assert_eq!(r.legs_done(), 1);
        assert_eq!(r.leg_start(), wp(100.0, 0.0));
        assert_eq!(r.active_point(), wp(100.0, 100.0));
        assert_eq!(r.next_point(), wp(0.0, 100.0));
        // Swung wide of the second: 40 m off, but past its abeam line.
        r.update(140.0, 101.0);
        assert_eq!(r.legs_done(), 2);
        assert!(r.on_final_leg());
        // Far beyond the goal: the goal stays active.
        r.update(-500.0, 100.0);
        assert!(r.on_final_leg());
        assert_eq!(r.active_point(), wp(0.0, 100.0));
    }

    #[test]
    fn cross_track_is_positive_to_port() {
        let r = RouteFollower::start(0.0, 0.0, &[wp(100.0, 0.0)], wp(100.0, 100.0));
        // Heading east along the first leg: north is to port.
        assert!((r.cross_track(50.0, 7.0) - 7.0).abs() < 1e-4);
        assert!((r.cross_track(50.0, -3.0) + 3.0).abs() < 1e-4);
    }

    #[test]
    fn look_ahead_point_lies_on_the_leg_and_stops_at_its_end() {
        let r = RouteFollower::start(0.0, 0.0, &[wp(100.0, 0.0)], wp(100.0, 100.0));
        // 30 m to starboard of the leg at x = 20: the point is 40 m further on, on it.
        assert_eq!(r.look_ahead(20.0, -30.0, 40.0), wp(60.0, 0.0));
        // Behind the leg's start: measured from the projection, which may be negative.
        assert_eq!(r.look_ahead(-30.0, 5.0, 40.0), wp(10.0, 0.0));
        assert_eq!(r.look_ahead(-90.0, 5.0, 40.0), wp(0.0, 0.0));
        // Within the look-ahead of the leg's end: the end itself.
        assert_eq!(r.look_ahead(70.0, 10.0, 40.0), wp(100.0, 0.0));
        // A leg of no length: its end.
        let z = RouteFollower::direct(5.0, 5.0, 5.0, 5.0);
        assert_eq!(z.look_ahead(0.0, 0.0, 40.0), wp(5.0, 5.0));
    }

    #[test]
    fn mission_round_trip_keeps_the_route() {
        let wps = [wp(10.0, 200.0), wp(250.0, 220.0), wp(300.0, 50.0)];
        let r = RouteFollower::start(0.0, 0.0, &wps, wp(400.0, 0.0));
        let m = r.mission(2, 7, 9);
        assert!(m.validate().is_ok());
        assert_eq!(m.waypoints(), &wps);
        let back = RouteFollower::of_mission(&m, 0.0, 0.0);
        assert_eq!(back, r);
    }

    #[test]
    fn surplus_waypoints_are_dropped_and_the_goal_kept() {
        let wps = [wp(5000.0, 0.0); MAX_WAYPOINTS + 4];
        let r = RouteFollower::start(0.0, 0.0, &wps, wp(1.0, 2.0));
        assert_eq!(r.legs(), MAX_ROUTE_POINTS);
        assert_eq!(r.goal(), wp(1.0, 2.0));
    }

    #[test]
    fn start_on_a_waypoint_skips_it() {
        let r = RouteFollower::start(0.0, 0.0, &[wp(3.0, 0.0)], wp(200.0, 0.0));
        assert_eq!(r.legs_done(), 1);
        assert!(r.on_final_leg());
    }
}
