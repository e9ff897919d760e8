//! Target ships (ASVs): kinematic vessels with a turn-rate and acceleration limit, three
//! behaviours, and the construction of scripted COLREG encounters with a USV's route.
//!
//! Every scripted encounter is a real conflict by construction: the target is placed so
//! that, had the USV kept its initial course and cruise speed, the two would meet at a
//! chosen conflict time with a lateral miss well inside the USV's ship domain.

use portpilot_onboard::colreg::Encounter;

/// Maximum waypoints of a target's route.
pub const MAX_WAYPOINTS: usize = 8;

/// Target-ship behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Behaviour {
    /// Keeps its course and speed (or follows its waypoints), whatever happens.
    KeepCourse,
    /// Follows the COLREGs itself: alters 30 deg to starboard while it is the give-way
    /// vessel to a vessel at risk of collision, then resumes its course.
    Colreg,
    /// Changes course (±40 deg) and speed (x0.6..1.3) at random every 15-40 s.
    Erratic,
}

/// Turn-rate limit of a target ship, rad/s.
pub const TARGET_MAX_TURN_RATE: f64 = 0.15;
/// Acceleration limit of a target ship, m/s^2.
pub const TARGET_MAX_ACCEL: f64 = 0.2;
/// Course alteration of a COLREG-following target when giving way, rad (30 deg:
/// "substantial" and readily apparent, COLREG Rule 8).
pub const COLREG_ALTERATION: f64 = 30.0 * core::f64::consts::PI / 180.0;
/// Waypoint acceptance radius, m.
pub const WAYPOINT_RADIUS: f64 = 10.0;

/// A target ship's state and plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Course over ground, rad CCW from east.
    pub course: f64,
    /// Speed over ground, m/s.
    pub speed: f64,
    /// Course it steers when nothing intervenes, rad.
    pub base_course: f64,
    /// Speed it keeps when nothing intervenes, m/s.
    pub base_speed: f64,
    /// Behaviour.
    pub behaviour: Behaviour,
    /// Waypoints `(x, y)`; the first `n_waypoints` are used, then it keeps its course.
    pub waypoints: [(f64, f64); MAX_WAYPOINTS],
    /// Number of waypoints.
    pub n_waypoints: usize,
    /// Next waypoint index.
    pub next_waypoint: usize,
    /// Whether it is giving way (Colreg behaviour).
    pub giving_way: bool,
    /// Time until the next erratic change, s.
    pub erratic_timer: f64,
    /// The encounter it was scripted to create, and with which USV (index).
    pub scripted: Option<(Encounter, usize)>,
    /// Hull radius for collisions and radar, m.
    pub radius: f64,
    /// Still in the world (targets leave at the map edge or near land).
    pub active: bool,
    /// Rate of turn over the latest step, rad/s (counter-clockwise positive).
    pub turn_rate: f64,
    /// Its AIS transponder class.
    pub ais: crate::sensors::AisClass,
}

impl Target {
    /// A target at a pose with a constant course and speed.
    pub fn new(x: f64, y: f64, course: f64, speed: f64, behaviour: Behaviour, radius: f64) -> Self {
        Self {
            x,
            y,
            course,
            speed,
            base_course: course,
            base_speed: speed,
            behaviour,
            waypoints: [(0.0, 0.0); MAX_WAYPOINTS],
            n_waypoints: 0,
            next_waypoint: 0,
            giving_way: false,
            erratic_timer: 20.0,
            scripted: None,
            radius,
            active: true,
            turn_rate: 0.0,
            ais: crate::sensors::AisClass::A,
        }
    }

    /// Velocity over ground, m/s (east, north).
    pub fn velocity(&self) -> (f64, f64) {
        (
            self.speed * self.course.cos(),
            self.speed * self.course.sin(),
        )
    }

    /// The course and speed it wants now (before turn/acceleration limits).
    pub fn desired(&self) -> (f64, f64) {
        let mut course = self.base_course;
        if self.next_waypoint < self.n_waypoints
            && let Some(&(wx, wy)) = self.waypoints.get(self.next_waypoint)
        {
            course = (wy - self.y).atan2(wx - self.x);
        }
        if self.giving_way {
            course -= COLREG_ALTERATION;
        }
        (course, self.base_speed)
    }

    /// Advances the kinematics by `dt` seconds toward the desired course and speed.
    pub fn advance(&mut self, dt: f64) {
        if self.next_waypoint < self.n_waypoints
            && let Some(&(wx, wy)) = self.waypoints.get(self.next_waypoint)
            && (wx - self.x).hypot(wy - self.y) < WAYPOINT_RADIUS
        {
            self.next_waypoint += 1;
            if self.next_waypoint >= self.n_waypoints {
                self.base_course = self.course;
            }
        }
        let (dc, ds) = self.desired();
        let err = wrap_pi(dc - self.course);
        let max_turn = TARGET_MAX_TURN_RATE * dt;
        let turn = err.clamp(-max_turn, max_turn);
        self.course = wrap_pi(self.course + turn);
        self.turn_rate = if dt > 0.0 { turn / dt } else { 0.0 };
        let max_dv = TARGET_MAX_ACCEL * dt;
        self.speed = (self.speed + (ds - self.speed).clamp(-max_dv, max_dv)).max(0.0);
        self.x += self.speed * self.course.cos() * dt;
        self.y += self.speed * self.course.sin() * dt;
    }
}

pub use crate::vessel::wrap_pi;

/// The scripted encounter types, in the order stage 1b cycles through them.
pub const SCRIPTED: [Encounter; 5] = [
    Encounter::HeadOn,
    Encounter::CrossingGiveWay,
    Encounter::CrossingStandOn,
    Encounter::Overtaking,
    Encounter::Parallel,
];

/// The scripted types of mixed traffic (stage 3): also targets overtaking the USV.
pub const SCRIPTED_MIXED: [Encounter; 6] = [
    Encounter::HeadOn,
    Encounter::CrossingGiveWay,
    Encounter::CrossingStandOn,
    Encounter::Overtaking,
    Encounter::OvertakenBy,
    Encounter::Parallel,
];

/// Draws of the random quantities of one scripted encounter, each in `[0, 1)`.
#[derive(Debug, Clone, Copy)]
pub struct EncounterDraw {
    /// Selects the conflict time within its range.
    pub time: f64,
    /// Selects the crossing or meeting angle within its range.
    pub angle: f64,
    /// Selects the target speed within its range.
    pub speed: f64,
    /// Selects the lateral miss distance at the conflict.
    pub miss: f64,
}

/// A straight leg at constant speed: where a USV would go had it kept its course.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Start east, m.
    pub x: f64,
    /// Start north, m.
    pub y: f64,
    /// Course, rad CCW from east.
    pub course: f64,
    /// Speed, m/s.
    pub speed: f64,
}

/// The target's initial position, course and speed `(x, y, course, speed)` for an
/// encounter of `kind` with a USV on `leg`, meeting after `t_c` s.
///
/// `miss_m` is the signed lateral offset of the target from the USV at the conflict
/// time, measured along the USV's port-pointing normal.
pub fn encounter_geometry(
    kind: Encounter,
    leg: &Leg,
    t_c: f64,
    d: &EncounterDraw,
    miss_m: f64,
) -> (f64, f64, f64, f64) {
    let Leg {
        x: sx,
        y: sy,
        course: theta,
        speed: cruise,
    } = *leg;
    use core::f64::consts::PI;
    let deg = PI / 180.0;
    let lerp = |lo: f64, hi: f64, u: f64| lo + (hi - lo) * u;
    let (course, speed) = match kind {
        Encounter::HeadOn => (
            theta + PI + lerp(-5.0, 5.0, d.angle) * deg,
            lerp(1.0, 2.2, d.speed),
        ),
        // A give-way target comes from the own starboard side and crosses to port.
        Encounter::CrossingGiveWay => (
            theta + lerp(50.0, 110.0, d.angle) * deg,
            lerp(1.0, 2.2, d.speed),
        ),
        Encounter::CrossingStandOn => (
            theta - lerp(50.0, 110.0, d.angle) * deg,
            lerp(1.0, 2.2, d.speed),
        ),
        Encounter::Overtaking => (
            theta + lerp(-5.0, 5.0, d.angle) * deg,
            cruise * lerp(0.3, 0.5, d.speed),
        ),
        Encounter::OvertakenBy => (
            theta + lerp(-5.0, 5.0, d.angle) * deg,
            cruise * lerp(1.35, 1.5, d.speed),
        ),
        // Nearly the same course and speed, converging from one side at 5..12 deg.
        Encounter::Parallel => {
            let side = if d.angle < 0.5 { 1.0 } else { -1.0 };
            let mag = lerp(5.0, 12.0, (2.0 * d.angle).fract());
            (theta + side * mag * deg, cruise * lerp(0.95, 1.05, d.speed))
        }
        Encounter::None => (theta, 0.0),
    };
    let (cx, cy) = (
        sx + cruise * t_c * theta.cos(),
        sy + cruise * t_c * theta.sin(),
    );
    let (nx, ny) = (-theta.sin(), theta.cos());
    let (mx, my) = (cx + miss_m * nx, cy + miss_m * ny);
    let tx = mx - speed * t_c * course.cos();
    let ty = my - speed * t_c * course.sin();
    (tx, ty, wrap_pi(course), speed)
}

/// Conflict-time range `[min, max]` of an encounter type, s.
pub fn conflict_time_range(kind: Encounter) -> (f64, f64) {
    match kind {
        // Slow relative motion: the target must start far enough away to be detected
        // before it is in the domain.
        Encounter::Overtaking | Encounter::OvertakenBy | Encounter::Parallel => (70.0, 140.0),
        _ => (45.0, 100.0),
    }
}
