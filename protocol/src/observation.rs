//! The observation builder: a [`SensorFrame`], the route's active leg
//! ([`RouteFollower`]) and the onboard tracker's tracks -> `[f32; OBS_DIM]`, in the own
//! vessel's body frame and normalised, after the paper's observation vector (own motion,
//! goal, surrounding vessels, radar ranges/bearings) plus the boundary distances. The
//! paper's goal is the route here: the point the active leg steers for and the one after
//! it, so a vessel following a voyage plan through a port reads the same inputs as one
//! bound straight for its goal (whose route is one leg).
//!
//! Architecture invariant: the *only* place normalisation lives. Training, evaluation,
//! SIL and the onboard tick all call [`observe`]; nothing else turns sensing into policy
//! input. It is deterministic, allocation-free and panic-free.
//!
//! # Layout (normalisation version [`NORM_VERSION`])
//!
//! | index            | feature                                   | normalisation            |
//! |------------------|-------------------------------------------|--------------------------|
//! | 0..3             | own surge `u`, sway `v`, yaw rate `r`     | `u/U`, `v/U`, `r/R`, clipped to ±2 |
//! | 3..6             | active point: `cos b`, `sin b`, distance  | `b` = body bearing (CCW from bow); `tanh(d / 100 m)` |
//! | 6..9             | next point: `cos b`, `sin b`; final leg   | the point after the active one (the goal on the last leg); 1 on the last leg, else 0 |
//! | 9                | cross-track distance from the active leg  | `tanh(e / 25 m)`, positive to port of the leg |
//! | 10..10+7K        | per track: body `px`, `py`, `vx`, `vy`, proximity, confidence, staleness | `p / 200 m`, `v / 5 m/s` (both ±2), `1 - d/200 m` (≥0), `1 / (1 + sigma_p / 5 m)`, `min(age / 10 s, 1)`; all 0 when invalid |
//! | then S           | radar proximity per sector                | `1 - d / 200 m`          |
//! | then B           | boundary proximity per ray                | `1 - d / 100 m`          |
//!
//! `U` = 2.5 m/s, `R` = 0.35 rad/s: the default action limits, so a full-speed,
//! full-turn vessel reads 1. Proximities make "nothing there" exactly 0, so an empty
//! sector or an empty track slot carries no signal. Radar sectors and boundary rays are
//! already body-relative (their index is their bearing), so they need no rotation; the
//! paper's `(d_i, theta_i)` pairs are `(d_i, i * 10 deg)` here.
//!
//! Tracks are estimates, not truth: a track's *confidence* falls as its position
//! uncertainty grows (a fresh radar track of a few metres' error reads about 0.6-0.7, a
//! coasting one less), and its *staleness* says how long ago a measurement last
//! confirmed it (a radar-only track is refreshed once per antenna turn, 2.5 s).

use crate::frame::world_to_body;
use crate::messages::{
    BOUNDARY_DIRS, BOUNDARY_MAX_RANGE_M, MAX_TRACKS, RADAR_MAX_RANGE_M, RADAR_SECTORS, SensorFrame,
    Track, Waypoint,
};
use crate::route::RouteFollower;
use serde::{Deserialize, Serialize};

/// Version of the normalisation below; bump on any change so old policies are refused.
pub const NORM_VERSION: u32 = 4;

/// Route features: active point (3), next point (2), final-leg flag, cross-track.
pub const ROUTE_FEATURES: usize = 7;

/// Index of the first track feature.
pub const TRACKS_OFFSET: usize = 3 + ROUTE_FEATURES;

/// Features per track slot.
pub const TRACK_FEATURES: usize = 7;

/// Observation dimension.
pub const OBS_DIM: usize =
    TRACKS_OFFSET + TRACK_FEATURES * MAX_TRACKS + RADAR_SECTORS + BOUNDARY_DIRS;

/// Speed normalisation `U`, m/s.
pub const SPEED_NORM: f32 = 2.5;
/// Yaw-rate normalisation `R`, rad/s.
pub const YAW_RATE_NORM: f32 = 0.35;
/// Goal distance scale, m.
pub const GOAL_DIST_SCALE: f32 = 100.0;
/// Cross-track distance scale, m: a vessel 25 m off its leg (the planner's preferred
/// clearance from land) reads `tanh(1)`, 0.76.
pub const CROSS_TRACK_SCALE: f32 = 25.0;
/// Relative velocity normalisation, m/s.
pub const REL_SPEED_NORM: f32 = 5.0;
/// Clip of the motion features.
pub const MOTION_CLIP: f32 = 2.0;
/// Position standard deviation at which a track's confidence reads 0.5, m.
pub const TRACK_SIGMA_SCALE: f32 = 5.0;
/// Track age at which its staleness reads 1 (and stays), s.
pub const TRACK_AGE_SCALE: f32 = 10.0;

/// The observation layout a policy was trained with; recorded in every policy file and
/// checked on load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationLayout {
    /// Observation dimension.
    pub obs_dim: u32,
    /// Radar sectors `S`.
    pub radar_sectors: u32,
    /// Track slots `K`.
    pub max_tracks: u32,
    /// Boundary rays `B`.
    pub boundary_dirs: u32,
    /// Normalisation version.
    pub norm_version: u32,
}

impl ObservationLayout {
    /// The layout of this build.
    pub const CURRENT: Self = Self {
        obs_dim: OBS_DIM as u32,
        radar_sectors: RADAR_SECTORS as u32,
        max_tracks: MAX_TRACKS as u32,
        boundary_dirs: BOUNDARY_DIRS as u32,
        norm_version: NORM_VERSION,
    };
}

/// Writes values into consecutive slots; surplus writes are ignored (the layout is
/// sized so there are none) — no index, no panic.
struct Cursor<'a, I: Iterator<Item = &'a mut f32>>(I);

impl<'a, I: Iterator<Item = &'a mut f32>> Cursor<'a, I> {
    #[inline(always)]
    fn put(&mut self, v: f32) {
        if let Some(slot) = self.0.next() {
            *slot = v;
        }
    }
}

/// Body bearing `(cos, sin)` and distance of a world point from the own vessel.
#[inline]
fn bearing_to(frame: &SensorFrame, p: Waypoint) -> (f32, f32, f32) {
    let own = &frame.own;
    let (gx, gy) = world_to_body(p.x - own.x, p.y - own.y, own.psi);
    let d = gx.hypot(gy);
    if d > 1e-3 {
        (gx / d, gy / d, d)
    } else {
        (1.0, 0.0, d)
    }
}

/// Builds the policy input of one frame, the route's active leg at it and the
/// tracker's tracks of it into `out`.
///
/// Non-finite inputs propagate to the output (the onboard validator rejects such frames
/// before they get here, and the tracker never reports a non-finite track).
pub fn observe(
    frame: &SensorFrame,
    route: &RouteFollower,
    tracks: &[Track; MAX_TRACKS],
    out: &mut [f32; OBS_DIM],
) {
    let mut c = Cursor(out.iter_mut());
    let own = &frame.own;
    let psi = own.psi;
    c.put((own.u / SPEED_NORM).clamp(-MOTION_CLIP, MOTION_CLIP));
    c.put((own.v / SPEED_NORM).clamp(-MOTION_CLIP, MOTION_CLIP));
    c.put((own.r / YAW_RATE_NORM).clamp(-MOTION_CLIP, MOTION_CLIP));

    let (cb, sb, d) = bearing_to(frame, route.active_point());
    c.put(cb);
    c.put(sb);
    c.put((d / GOAL_DIST_SCALE).tanh());
    let (cn, sn, _) = bearing_to(frame, route.next_point());
    c.put(cn);
    c.put(sn);
    c.put(if route.on_final_leg() { 1.0 } else { 0.0 });
    c.put((route.cross_track(own.x, own.y) / CROSS_TRACK_SCALE).tanh());

    for t in tracks {
        if t.valid {
            let (px, py) = world_to_body(t.dx, t.dy, psi);
            let (vx, vy) = world_to_body(t.dvx, t.dvy, psi);
            let dist = px.hypot(py);
            c.put((px / RADAR_MAX_RANGE_M).clamp(-MOTION_CLIP, MOTION_CLIP));
            c.put((py / RADAR_MAX_RANGE_M).clamp(-MOTION_CLIP, MOTION_CLIP));
            c.put((vx / REL_SPEED_NORM).clamp(-MOTION_CLIP, MOTION_CLIP));
            c.put((vy / REL_SPEED_NORM).clamp(-MOTION_CLIP, MOTION_CLIP));
            c.put((1.0 - dist / RADAR_MAX_RANGE_M).max(0.0));
            c.put(1.0 / (1.0 + t.pos_sigma_m.max(0.0) / TRACK_SIGMA_SCALE));
            c.put((t.age_s.max(0.0) / TRACK_AGE_SCALE).min(1.0));
        } else {
            for _ in 0..TRACK_FEATURES {
                c.put(0.0);
            }
        }
    }
    for &r in &frame.radar {
        c.put(1.0 - r / RADAR_MAX_RANGE_M);
    }
    for &b in &frame.boundary {
        c.put(1.0 - b / BOUNDARY_MAX_RANGE_M);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::body_to_world;
    use crate::messages::OwnState;

    /// The direct route of a frame's goal from where the frame's vessel is.
    fn direct(f: &SensorFrame) -> RouteFollower {
        RouteFollower::direct(f.own.x, f.own.y, f.goal_x, f.goal_y)
    }

    fn sample() -> (SensorFrame, [Track; MAX_TRACKS]) {
        let mut f = SensorFrame {
            own: OwnState {
                x: 120.0,
                y: -40.0,
                psi: 0.3,
                u: 2.0,
                v: -0.1,
                r: 0.05,
            },
            goal_x: 420.0,
            goal_y: 260.0,
            ..SensorFrame::default()
        };
        let mut t = [Track::default(); MAX_TRACKS];
        t[0] = Track {
            dx: 60.0,
            dy: 20.0,
            dvx: -3.0,
            dvy: 0.5,
            age_s: 0.5,
            pos_sigma_m: 2.0,
            vel_sigma_m_s: 0.3,
            id: 4,
            valid: true,
        };
        t[1] = Track {
            dx: -80.0,
            dy: 110.0,
            dvx: 1.0,
            dvy: -1.0,
            age_s: 1.0,
            pos_sigma_m: 6.0,
            vel_sigma_m_s: 0.8,
            id: 9,
            valid: true,
        };
        f.radar[0] = 50.0;
        f.radar[9] = 150.0;
        f.boundary[2] = 30.0;
        (f, t)
    }

    #[test]
    fn golden_vector_pins_the_normalisation() {
        let f = SensorFrame {
            own: OwnState {
                x: 10.0,
                y: 20.0,
                psi: core::f32::consts::FRAC_PI_2,
                u: 1.25,
                v: 0.5,
                r: -0.175,
            },
            goal_x: 10.0,
            goal_y: 120.0, // 100 m dead ahead
            radar: {
                let mut r = [RADAR_MAX_RANGE_M; RADAR_SECTORS];
                r[9] = 100.0;
                r
            },
            boundary: {
                let mut b = [BOUNDARY_MAX_RANGE_M; BOUNDARY_DIRS];
                b[6] = 25.0;
                b
            },
            ..SensorFrame::default()
        };
        let mut tracks = [Track::default(); MAX_TRACKS];
        // 100 m east = starboard beam; closing westward at 2 m/s; 5 m sigma, 15 s old.
        tracks[0] = Track {
            dx: 100.0,
            dy: 0.0,
            dvx: -2.0,
            dvy: 0.0,
            age_s: 15.0,
            pos_sigma_m: 5.0,
            vel_sigma_m_s: 0.5,
            id: 1,
            valid: true,
        };
        let mut o = [f32::NAN; OBS_DIM];
        observe(&f, &direct(&f), &tracks, &mut o);
        let mut want = [0.0f32; OBS_DIM];
        want[..10].copy_from_slice(&[0.5, 0.2, -0.5, 1.0, 0.0, 1.0f32.tanh(), 1.0, 0.0, 1.0, 0.0]);
        // Track 0 in body frame: starboard beam is body -y; velocity west = body +y.
        want[10..17].copy_from_slice(&[0.0, -0.5, 0.0, 0.4, 0.5, 0.5, 1.0]);
        let radar0 = 10 + TRACK_FEATURES * MAX_TRACKS;
        want[radar0 + 9] = 0.5;
        let bnd0 = radar0 + RADAR_SECTORS;
        want[bnd0 + 6] = 0.75;
        for (i, (g, w)) in o.iter().zip(want.iter()).enumerate() {
            assert!((g - w).abs() < 1e-5, "index {i}: got {g}, want {w}");
        }
        assert_eq!(OBS_DIM, 110);
    }

    #[test]
    fn rotating_and_translating_the_world_leaves_the_observation_unchanged() {
        let (base, tracks0) = sample();
        let mut o0 = [0.0; OBS_DIM];
        observe(&base, &direct(&base), &tracks0, &mut o0);
        for k in 0..64 {
            let th = -3.1 + k as f32 * 0.1;
            let (tx, ty) = (k as f32 * 37.0 - 900.0, 500.0 - k as f32 * 21.0);
            let rot = |x: f32, y: f32| body_to_world(x, y, th);
            let mut f = base;
            let (x, y) = rot(base.own.x, base.own.y);
            f.own.x = x + tx;
            f.own.y = y + ty;
            f.own.psi = crate::frame::wrap_pi(base.own.psi + th);
            let (gx, gy) = rot(base.goal_x, base.goal_y);
            f.goal_x = gx + tx;
            f.goal_y = gy + ty;
            let mut tracks = tracks0;
            for (t, t0) in tracks.iter_mut().zip(tracks0.iter()) {
                (t.dx, t.dy) = rot(t0.dx, t0.dy);
                (t.dvx, t.dvy) = rot(t0.dvx, t0.dvy);
            }
            let mut o = [0.0; OBS_DIM];
            observe(&f, &direct(&f), &tracks, &mut o);
            for (i, (a, b)) in o.iter().zip(o0.iter()).enumerate() {
                assert!((a - b).abs() < 2e-4, "theta {th}: index {i}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn empty_world_reads_zero_outside_own_and_goal() {
        let f = SensorFrame::default();
        let mut o = [1.0; OBS_DIM];
        observe(&f, &direct(&f), &[Track::default(); MAX_TRACKS], &mut o);
        assert!(o[10..].iter().all(|&v| v == 0.0));
        assert_eq!(
            &o[3..10],
            &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0],
            "goal on top of own ship reads straight ahead, on the final leg"
        );
    }

    #[test]
    fn contacts_in_the_frame_do_not_reach_the_observation() {
        // Only tracks do: the frame's raw plots and AIS reports are the tracker's input.
        let (mut f, tracks) = sample();
        let mut a = [0.0; OBS_DIM];
        observe(&f, &direct(&f), &tracks, &mut a);
        f.plots[0] = crate::messages::RadarPlot {
            range_m: 20.0,
            bearing: 1.0,
            valid: true,
        };
        f.ais[0] = crate::messages::AisReport {
            mmsi: 7,
            x: 130.0,
            y: -30.0,
            sog: 2.0,
            valid: true,
            ..Default::default()
        };
        let mut b = [0.0; OBS_DIM];
        observe(&f, &direct(&f), &tracks, &mut b);
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
    }

    #[test]
    fn observe_is_deterministic_and_bounded_for_valid_frames() {
        let (f, t) = sample();
        let (mut a, mut b) = ([0.0; OBS_DIM], [0.0; OBS_DIM]);
        observe(&f, &direct(&f), &t, &mut a);
        observe(&f, &direct(&f), &t, &mut b);
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
        assert!(a.iter().all(|v| v.is_finite() && v.abs() <= MOTION_CLIP));
        // A less certain, older track reads lower confidence and higher staleness.
        let (t0, t1) = (TRACKS_OFFSET, TRACKS_OFFSET + TRACK_FEATURES);
        assert!(a[t1 + 5] < a[t0 + 5] && a[t1 + 6] > a[t0 + 6]);
    }

    #[test]
    fn the_route_not_the_goal_is_what_the_policy_steers_for() {
        let (f, t) = sample();
        // Own ship at (120, -40) heading 0.3 rad; a waypoint dead ahead, 50 m off.
        let (dx, dy) = body_to_world(50.0, 0.0, f.own.psi);
        let wp = Waypoint {
            x: f.own.x + dx,
            y: f.own.y + dy,
        };
        let goal = Waypoint {
            x: f.goal_x,
            y: f.goal_y,
        };
        let route = RouteFollower::start(f.own.x, f.own.y, &[wp], goal);
        let mut o = [0.0; OBS_DIM];
        observe(&f, &route, &t, &mut o);
        assert!(
            (o[3] - 1.0).abs() < 1e-5 && o[4].abs() < 1e-5,
            "waypoint dead ahead"
        );
        assert!((o[5] - 0.5f32.tanh()).abs() < 1e-5);
        assert_eq!(o[8], 0.0, "not on the final leg");
        let mut d = [0.0; OBS_DIM];
        observe(&f, &direct(&f), &t, &mut d);
        // The next point is the goal: its bearing is the direct route's.
        assert!((o[6] - d[3]).abs() < 1e-5 && (o[7] - d[4]).abs() < 1e-5);
        assert_eq!(&o[TRACKS_OFFSET..], &d[TRACKS_OFFSET..]);
    }

    #[test]
    fn cross_track_reads_the_side_and_size_of_the_offset() {
        let (mut f, t) = sample();
        // A leg due east along y = 0; the vessel heads east, `y` m to port of it.
        let route = RouteFollower::start(0.0, 0.0, &[], Waypoint { x: 500.0, y: 0.0 });
        f.own.psi = 0.0;
        f.own.x = 100.0;
        let mut o = [0.0; OBS_DIM];
        for (y, want) in [(0.0, 0.0), (25.0, 1.0f32.tanh()), (-50.0, -(2.0f32.tanh()))] {
            f.own.y = y;
            observe(&f, &route, &t, &mut o);
            assert!((o[9] - want).abs() < 1e-5, "{y} m: {}", o[9]);
        }
    }
}
