//! COLREG encounter geometry: closest point of approach and encounter classification.
//! Invariant: every result depends only on relative geometry (invariant under world
//! rotation and translation) and the classification is antisymmetric —
//! `classify(b, a) == classify(a, b).mirror()` — so two vessels never both claim to be
//! stand-on; all of it is pure `f32` arithmetic that never allocates or panics.
//!
//! # Conventions
//!
//! Positions are world metres, courses radians counter-clockwise from east, speeds m/s
//! (see `portpilot_protocol::frame`). A *relative bearing* is measured clockwise from a
//! vessel's course line in `[0, 2 pi)`, as a mariner reads it (starboard side `(0, pi)`).
//! The sector boundaries come from the International Regulations for Preventing
//! Collisions at Sea (COLREG), Part B, Section II:
//!
//! ```text
//!                           000 (ahead)
//!                     350    |    010      head-on: within +-10 deg of the bow
//!                        \   |   /
//!     port side           \  |  /           starboard side
//!     (247.5, 360) deg     \ | /            [0, 112.5) deg
//!     270 ----------------- (G) ----------------- 090    (beam)
//!                          / | \
//!             247.5 deg   /  |  \   112.5 deg  (22.5 deg abaft the beam)
//!                        /   |   \
//!          astern sector [112.5, 247.5] deg: overtaking (Rule 13)
//!                           180
//! ```
//!
//! # Order of checks in [`classify_geometry`]
//!
//! 1. `None` when either vessel is slower than [`EncounterParams::min_speed_mps`] (no
//!    defined course) or the two positions coincide.
//! 2. [`Encounter::Overtaking`] / [`Encounter::OvertakenBy`] (Rule 13 takes precedence:
//!    13(a) "notwithstanding anything contained in the Rules of Part B").
//! 3. [`Encounter::HeadOn`] (Rule 14).
//! 4. [`Encounter::Parallel`] (the paper's sailing-alongside category).
//! 5. [`Encounter::CrossingGiveWay`] / [`Encounter::CrossingStandOn`] (Rule 15).
//! 6. `None` otherwise (e.g. vessels passing each other on the same side, or one ahead
//!    of the other on a similar course without overtaking).
//!
//! Every condition is stated on both vessels symmetrically, which is what makes the
//! classification antisymmetric.

use core::f32::consts::PI;
use portpilot_protocol::RADAR_MAX_RANGE_M;
use portpilot_protocol::frame::{relative_bearing_cw, wrap_pi};

/// Relative speeds below this (m/s) are treated as zero by [`cpa`]: TCPA = 0 and DCPA is
/// the current range.
///
/// 0.01 m/s is far below the speed resolution of radar or AIS tracking (~0.05 m/s) and
/// keeps `|dv|^2 >= 1e-4`, so the division in TCPA stays well conditioned in `f32`; at
/// this speed a 30 m change of separation would take 50 minutes, longer than any
/// encounter horizon.
pub const CPA_REL_SPEED_EPS_MPS: f32 = 0.01;

/// Rule 13(b): a vessel is overtaking when coming up "from a direction more than 22.5
/// degrees abaft her beam", rad.
pub const ABAFT_BEAM_RAD: f32 = 22.5_f32.to_radians();

/// Start of the astern (overtaking) sector, relative bearing clockwise from the bow, rad:
/// `90 + 22.5 = 112.5 deg` (Rule 13(b)). The sector is `[112.5, 247.5] deg`.
pub const ASTERN_SECTOR_START_RAD: f32 = PI / 2.0 + ABAFT_BEAM_RAD;

/// End of the astern (overtaking) sector, relative bearing clockwise from the bow, rad:
/// `270 - 22.5 = 247.5 deg` (Rule 13(b)).
pub const ASTERN_SECTOR_END_RAD: f32 = 1.5 * PI - ABAFT_BEAM_RAD;

/// A course alteration of at least this magnitude (rad) is "apparent" to another vessel
/// observing visually or by radar (Rule 8(b): "large enough to be readily apparent").
///
/// 15 deg: the published range for an apparent alteration is 10..30 deg; 15 deg is clearly
/// visible on a small USV's radar track within a few ticks, yet small enough that a
/// compliant starboard alteration does not have to be exaggerated in a narrow harbour
/// channel.
pub const APPARENT_COURSE_CHANGE_RAD: f32 = 15.0_f32.to_radians();

/// Time and distance of the closest point of approach between two vessels moving on
/// straight lines at constant velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cpa {
    /// Time to the closest point of approach, s, from now. Negative: the closest
    /// approach is in the past (the vessels are opening); zero when the relative velocity
    /// is below [`CPA_REL_SPEED_EPS_MPS`].
    pub tcpa_s: f32,
    /// Distance at the closest point of approach, m (`>= 0`). With a negative TCPA it is
    /// the distance the vessels had at their past closest approach.
    pub dcpa_m: f32,
}

/// Closest point of approach from the relative position `(dx, dy)` (m, target minus own,
/// world frame) and relative velocity `(dvx, dvy)` (m/s, target minus own, world frame):
/// `TCPA = -(dp . dv) / |dv|^2`, `DCPA = |dp + dv * TCPA|`.
///
/// For `|dv| < CPA_REL_SPEED_EPS_MPS` the separation does not change: TCPA = 0 and
/// DCPA = `|dp|`. Non-finite inputs give non-finite outputs (never a panic).
#[inline]
pub fn cpa(dx: f32, dy: f32, dvx: f32, dvy: f32) -> Cpa {
    let dv2 = dvx * dvx + dvy * dvy;
    if dv2 < CPA_REL_SPEED_EPS_MPS * CPA_REL_SPEED_EPS_MPS {
        return Cpa {
            tcpa_s: 0.0,
            dcpa_m: dx.hypot(dy),
        };
    }
    let tcpa_s = -(dx * dvx + dy * dvy) / dv2;
    let dcpa_m = (dx + dvx * tcpa_s).hypot(dy + dvy * tcpa_s);
    Cpa { tcpa_s, dcpa_m }
}

/// [`cpa`] of `target` relative to `own`.
#[inline]
pub fn cpa_between(own: &VesselKinematics, target: &VesselKinematics) -> Cpa {
    let (ovx, ovy) = own.velocity();
    let (tvx, tvy) = target.velocity();
    cpa(target.x - own.x, target.y - own.y, tvx - ovx, tvy - ovy)
}

/// Position and velocity over ground of one vessel: the input to the encounter geometry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VesselKinematics {
    /// Position east of the world origin, m.
    pub x: f32,
    /// Position north of the world origin, m.
    pub y: f32,
    /// Course over ground: direction of the velocity, rad, counter-clockwise from east.
    /// Relative bearings are measured from this line. For a USV without drift it is the
    /// heading; with a cross-current the caller may pass the heading instead to get
    /// bow-referenced sectors (CPA then ignores the drift).
    pub course: f32,
    /// Speed over ground, m/s (`>= 0`).
    pub speed: f32,
}

impl VesselKinematics {
    /// A vessel at `(x, y)` (m, world) moving on `course` (rad, CCW from east) at `speed`
    /// (m/s).
    #[inline]
    pub const fn new(x: f32, y: f32, course: f32, speed: f32) -> Self {
        Self {
            x,
            y,
            course,
            speed,
        }
    }

    /// A vessel at `(x, y)` (m, world) with world velocity `(vx, vy)` (m/s); the course of
    /// a zero velocity is `0` (the speed then marks it as stationary).
    #[inline]
    pub fn from_velocity(x: f32, y: f32, vx: f32, vy: f32) -> Self {
        Self {
            x,
            y,
            course: vy.atan2(vx),
            speed: vx.hypot(vy),
        }
    }

    /// World velocity `(vx, vy)`, m/s.
    #[inline]
    pub fn velocity(&self) -> (f32, f32) {
        let (s, c) = self.course.sin_cos();
        (self.speed * c, self.speed * s)
    }
}

/// A COLREG encounter situation, from the OWN ship's point of view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Encounter {
    /// No encounter: no risk of collision, or no defined give-way relation.
    #[default]
    None,
    /// Rule 14: meeting on reciprocal or nearly reciprocal courses; both vessels alter
    /// course to starboard.
    HeadOn,
    /// Rule 15: crossing with the target on own's starboard side; own must keep out of
    /// the way (Rule 16).
    CrossingGiveWay,
    /// Rule 15: crossing with the target on own's port side; own stands on (Rule 17).
    CrossingStandOn,
    /// Rule 13: own is overtaking the target (coming up from more than 22.5 deg abaft
    /// the target's beam) and must keep out of its way.
    Overtaking,
    /// Rule 13 seen from the other side: the target is overtaking own; own stands on.
    OvertakenBy,
    /// Sailing alongside: similar courses, roughly abeam of each other, not closing —
    /// the paper's "parallel" category; lateral spacing is what matters.
    Parallel,
}

impl Encounter {
    /// Every variant, in declaration order (`ALL[e.index()] == e`).
    pub const ALL: [Encounter; 7] = [
        Encounter::None,
        Encounter::HeadOn,
        Encounter::CrossingGiveWay,
        Encounter::CrossingStandOn,
        Encounter::Overtaking,
        Encounter::OvertakenBy,
        Encounter::Parallel,
    ];

    /// Stable snake_case name for logs, metrics and reports.
    #[inline]
    pub const fn name(self) -> &'static str {
        match self {
            Encounter::None => "none",
            Encounter::HeadOn => "head_on",
            Encounter::CrossingGiveWay => "crossing_give_way",
            Encounter::CrossingStandOn => "crossing_stand_on",
            Encounter::Overtaking => "overtaking",
            Encounter::OvertakenBy => "overtaken",
            Encounter::Parallel => "parallel",
        }
    }

    /// Position of this variant in [`Encounter::ALL`] (for per-encounter counters).
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The same encounter as the target sees it: give-way <-> stand-on,
    /// overtaking <-> overtaken; head-on, parallel and none are symmetric.
    #[inline]
    pub const fn mirror(self) -> Self {
        match self {
            Encounter::CrossingGiveWay => Encounter::CrossingStandOn,
            Encounter::CrossingStandOn => Encounter::CrossingGiveWay,
            Encounter::Overtaking => Encounter::OvertakenBy,
            Encounter::OvertakenBy => Encounter::Overtaking,
            other => other,
        }
    }

    /// `true` when the rules require own to manoeuvre: head-on (both alter to
    /// starboard), crossing give-way and overtaking.
    #[inline]
    pub const fn own_must_manoeuvre(self) -> bool {
        matches!(
            self,
            Encounter::HeadOn | Encounter::CrossingGiveWay | Encounter::Overtaking
        )
    }
}

/// Default [`EncounterParams::head_on_sector_rad`]: 10 deg.
///
/// Rule 14(b): the other vessel "ahead or nearly ahead"; published head-on sectors range
/// over about +-6..13 deg. 10 deg sits inside that range and is about the bearing
/// scatter of a small radar's track at 100 m.
pub const DEFAULT_HEAD_ON_SECTOR_RAD: f32 = 10.0_f32.to_radians();

/// Default [`EncounterParams::head_on_course_tol_rad`]: 15 deg.
///
/// Rule 14(a): "reciprocal or nearly reciprocal courses". Two +-10 deg bearing sectors
/// alone admit courses up to 20 deg off reciprocal (vessels converging at a shallow
/// angle, which Rule 15 handles); 15 deg keeps only the nearly reciprocal ones.
pub const DEFAULT_HEAD_ON_COURSE_TOL_RAD: f32 = 15.0_f32.to_radians();

/// Default [`EncounterParams::parallel_course_diff_rad`]: 15 deg.
///
/// Courses within the apparent-alteration threshold ([`APPARENT_COURSE_CHANGE_RAD`]) of
/// each other look the same to an observer: the vessels are sailing alongside.
pub const DEFAULT_PARALLEL_COURSE_DIFF_RAD: f32 = 15.0_f32.to_radians();

/// Default [`EncounterParams::parallel_abeam_rad`]: 45 deg.
///
/// "Roughly abeam": each vessel sees the other within 45 deg of its beam (bearing
/// 45..135 or 225..315 deg), i.e. between the bow and quarter lines.
pub const DEFAULT_PARALLEL_ABEAM_RAD: f32 = 45.0_f32.to_radians();

/// Default [`EncounterParams::parallel_min_dcpa_ratio`]: 0.7.
///
/// DCPA / range >= 0.7 means the relative motion points at least ~45 deg away from the
/// line of sight, so the separation can shrink by at most ~30 %: the vessels are not
/// converging. An opening pair (TCPA <= 0) is never converging.
pub const DEFAULT_PARALLEL_MIN_DCPA_RATIO: f32 = 0.7;

/// Default [`EncounterParams::overtaking_speed_margin_mps`]: 0.1 m/s.
///
/// Speed-over-ground noise of a GNSS/radar track is of this order; at 0.1 m/s an
/// overtaking would gain only 12 m in the 120 s risk horizon, so equal-speed pairs are
/// left to the parallel rule instead of flickering into Rule 13.
pub const DEFAULT_OVERTAKING_SPEED_MARGIN_MPS: f32 = 0.1;

/// Default [`EncounterParams::min_speed_mps`]: 0.25 m/s (about 0.5 kn).
///
/// Below ~0.5 kn a GNSS course over ground is dominated by noise, so a vessel has no
/// usable course for Rules 13..15. Such a vessel (a drifting or moored workboat, or the
/// own ship holding station) is classified [`Encounter::None`]: it is kept clear of by
/// the ship domain and the proximity penalty, not by sector rules.
pub const DEFAULT_MIN_SPEED_MPS: f32 = 0.25;

/// Default [`EncounterParams::risk_range_m`]: the radar range,
/// [`RADAR_MAX_RANGE_M`] (200 m).
///
/// Traffic beyond what the own ship can sense cannot be an encounter for it; 200 m is
/// 50 s of closing for two USVs at cruise.
pub const DEFAULT_RISK_RANGE_M: f32 = RADAR_MAX_RANGE_M;

/// Default [`EncounterParams::dcpa_risk_m`]: 30 m.
///
/// 1.5 times the default domain's forward radius (20 m) and about twice its starboard
/// radius (14 m): a pass closer than this brings the target into or close to the own
/// ship's domain.
pub const DEFAULT_DCPA_RISK_M: f32 = 30.0;

/// Default [`EncounterParams::tcpa_horizon_s`]: 120 s.
///
/// 240 ticks; a head-on pair at cruise (4 m/s closing) covers 480 m in that time, beyond
/// the risk range, so the range gate binds for fast encounters while slow overtakings
/// (0.5 m/s gained: 60 m) are still seen as risky.
pub const DEFAULT_TCPA_HORIZON_S: f32 = 120.0;

/// Thresholds of the encounter classification; every angle in radians, every default
/// documented on its `DEFAULT_*` constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncounterParams {
    /// Half-width of the head-on sector around each vessel's course line, rad: head-on
    /// needs each vessel to see the other within `+-head_on_sector_rad` of its bow.
    pub head_on_sector_rad: f32,
    /// Largest deviation of the course difference from 180 deg for head-on, rad.
    pub head_on_course_tol_rad: f32,
    /// Largest course difference for a parallel (sailing-alongside) encounter, rad.
    pub parallel_course_diff_rad: f32,
    /// Half-width of the beam sectors (centred on 90 and 270 deg) in which each vessel
    /// must see the other for a parallel encounter, rad.
    pub parallel_abeam_rad: f32,
    /// Smallest DCPA / range (dimensionless) for a closing pair to count as parallel
    /// rather than converging.
    pub parallel_min_dcpa_ratio: f32,
    /// How much faster along the other's course (m/s) the overtaking vessel must be.
    pub overtaking_speed_margin_mps: f32,
    /// Vessels slower than this (m/s) have no defined course: no encounter.
    pub min_speed_mps: f32,
    /// Targets farther than this (m) are no risk ([`classify`] only).
    pub risk_range_m: f32,
    /// A closing target is a risk when its DCPA is below this (m), and any target closer
    /// than this now is a risk ([`classify`] only).
    pub dcpa_risk_m: f32,
    /// A closing target is a risk only when its TCPA (s) is in `[0, tcpa_horizon_s)`
    /// ([`classify`] only).
    pub tcpa_horizon_s: f32,
}

impl Default for EncounterParams {
    /// The `DEFAULT_*` constants of this module.
    #[inline]
    fn default() -> Self {
        Self {
            head_on_sector_rad: DEFAULT_HEAD_ON_SECTOR_RAD,
            head_on_course_tol_rad: DEFAULT_HEAD_ON_COURSE_TOL_RAD,
            parallel_course_diff_rad: DEFAULT_PARALLEL_COURSE_DIFF_RAD,
            parallel_abeam_rad: DEFAULT_PARALLEL_ABEAM_RAD,
            parallel_min_dcpa_ratio: DEFAULT_PARALLEL_MIN_DCPA_RATIO,
            overtaking_speed_margin_mps: DEFAULT_OVERTAKING_SPEED_MARGIN_MPS,
            min_speed_mps: DEFAULT_MIN_SPEED_MPS,
            risk_range_m: DEFAULT_RISK_RANGE_M,
            dcpa_risk_m: DEFAULT_DCPA_RISK_M,
            tcpa_horizon_s: DEFAULT_TCPA_HORIZON_S,
        }
    }
}

impl EncounterParams {
    /// `true` when every field is finite and non-negative and the sectors are narrower
    /// than a half-turn (`head_on_sector_rad`, `parallel_abeam_rad` `< pi/2`).
    pub fn validate(&self) -> bool {
        let all = [
            self.head_on_sector_rad,
            self.head_on_course_tol_rad,
            self.parallel_course_diff_rad,
            self.parallel_abeam_rad,
            self.parallel_min_dcpa_ratio,
            self.overtaking_speed_margin_mps,
            self.min_speed_mps,
            self.risk_range_m,
            self.dcpa_risk_m,
            self.tcpa_horizon_s,
        ];
        all.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.head_on_sector_rad < PI / 2.0
            && self.parallel_abeam_rad < PI / 2.0
    }
}

/// Separations below this (m) have no defined bearing: [`classify_geometry`] returns
/// [`Encounter::None`] (the hulls are touching; the collision check, not COLREG, applies).
pub const MIN_SEPARATION_M: f32 = 1e-3;

/// `true` when the relative bearing `b` (rad, `[0, 2 pi)`) lies in the astern sector
/// `[112.5, 247.5] deg` (Rule 13).
#[inline]
fn in_astern_sector(b: f32) -> bool {
    (ASTERN_SECTOR_START_RAD..=ASTERN_SECTOR_END_RAD).contains(&b)
}

/// `true` when `b` is on the starboard side forward of the astern sector, `[0, 112.5)`
/// deg; dead ahead counts as starboard (Rule 14(c): in doubt, act as for starboard).
#[inline]
fn in_starboard_sector(b: f32) -> bool {
    (0.0..ASTERN_SECTOR_START_RAD).contains(&b)
}

/// `true` when `b` is on the port side forward of the astern sector, `(247.5, 360)` deg.
#[inline]
fn in_port_sector(b: f32) -> bool {
    b > ASTERN_SECTOR_END_RAD
}

/// `true` when `b` is within `half_width` of the beam (90 or 270 deg).
#[inline]
fn abeam(b: f32, half_width: f32) -> bool {
    (b - PI / 2.0).abs() <= half_width || (b - 1.5 * PI).abs() <= half_width
}

/// The encounter own sees with target from bearings, courses and speeds alone, ignoring
/// range and collision risk (see [`classify`] for the risk-gated version). The checks and
/// their order are listed in the module docs:
///
/// * **Overtaking**: own is in the target's astern sector `[112.5, 247.5] deg` and own's
///   speed along the target's course exceeds the target's speed by
///   `overtaking_speed_margin_mps` ("coming up with", Rule 13). **OvertakenBy** is the
///   same with the roles swapped.
/// * **HeadOn**: each sees the other within `+-head_on_sector_rad` of its bow and the
///   course difference is within `head_on_course_tol_rad` of 180 deg (Rule 14).
/// * **Parallel**: course difference `<= parallel_course_diff_rad`, each sees the other
///   within `+-parallel_abeam_rad` of its beam, and the pair is not converging: the CPA
///   is in the past or now, or DCPA `>=` `parallel_min_dcpa_ratio` times the range.
/// * **CrossingGiveWay**: the target is on own's starboard side `[0, 112.5) deg` and own
///   is on the target's port side `(247.5, 360) deg` (Rule 15); **CrossingStandOn** is the
///   mirror. Two vessels on each other's same side are passing clear of each other's
///   track (they diverge) and give `None`.
/// * Vessels slower than `min_speed_mps` have no course: `None`.
#[inline]
pub fn classify_geometry(
    own: &VesselKinematics,
    target: &VesselKinematics,
    params: &EncounterParams,
) -> Encounter {
    // Written so that a NaN speed also counts as "no course".
    let both_moving = own.speed >= params.min_speed_mps && target.speed >= params.min_speed_mps;
    if !both_moving {
        return Encounter::None;
    }
    let (dx, dy) = (target.x - own.x, target.y - own.y);
    let range = dx.hypot(dy);
    // NaN positions fall through to `None` as well.
    if range.is_nan() || range < MIN_SEPARATION_M {
        return Encounter::None;
    }
    // Bearing of the target from own, and of own from the target (cw from each course).
    let b_own = relative_bearing_cw(dx, dy, own.course);
    let b_tgt = relative_bearing_cw(-dx, -dy, target.course);
    // |course difference| in [0, pi]; identical for both orderings of the pair.
    let dcourse = wrap_pi(target.course - own.course).abs();
    let cos_dc = dcourse.cos();
    let margin = params.overtaking_speed_margin_mps;

    // Rule 13.
    if in_astern_sector(b_tgt) && own.speed * cos_dc > target.speed + margin {
        return Encounter::Overtaking;
    }
    if in_astern_sector(b_own) && target.speed * cos_dc > own.speed + margin {
        return Encounter::OvertakenBy;
    }

    // Rule 14.
    let sector = params.head_on_sector_rad;
    if wrap_pi(b_own).abs() <= sector
        && wrap_pi(b_tgt).abs() <= sector
        && PI - dcourse <= params.head_on_course_tol_rad
    {
        return Encounter::HeadOn;
    }

    // Sailing alongside.
    if dcourse <= params.parallel_course_diff_rad
        && abeam(b_own, params.parallel_abeam_rad)
        && abeam(b_tgt, params.parallel_abeam_rad)
    {
        let c = cpa_between(own, target);
        if c.tcpa_s <= 0.0 || c.dcpa_m >= params.parallel_min_dcpa_ratio * range {
            return Encounter::Parallel;
        }
    }

    // Rule 15.
    if in_starboard_sector(b_own) && in_port_sector(b_tgt) {
        return Encounter::CrossingGiveWay;
    }
    if in_port_sector(b_own) && in_starboard_sector(b_tgt) {
        return Encounter::CrossingStandOn;
    }
    Encounter::None
}

/// `true` when `target` poses a risk of collision to `own`: it is within `risk_range_m`,
/// and either already closer than `dcpa_risk_m` or closing to a DCPA below `dcpa_risk_m`
/// within `[0, tcpa_horizon_s)` seconds. Symmetric in `own` and `target`.
///
/// A target already inside `dcpa_risk_m` stays a risk while opening, so an encounter
/// lasts until the vessels are "finally past and clear" (Rule 13(d)).
#[inline]
pub fn collision_risk(
    own: &VesselKinematics,
    target: &VesselKinematics,
    params: &EncounterParams,
) -> bool {
    let range = (target.x - own.x).hypot(target.y - own.y);
    if range.is_nan() || range > params.risk_range_m {
        return false;
    }
    if range < params.dcpa_risk_m {
        return true;
    }
    let c = cpa_between(own, target);
    c.dcpa_m < params.dcpa_risk_m && c.tcpa_s >= 0.0 && c.tcpa_s < params.tcpa_horizon_s
}

/// The encounter own sees with target: [`classify_geometry`] gated by
/// [`collision_risk`] (`None` when there is no risk). Antisymmetric like the geometry:
/// `classify(b, a, p) == classify(a, b, p).mirror()`.
#[inline]
pub fn classify(
    own: &VesselKinematics,
    target: &VesselKinematics,
    params: &EncounterParams,
) -> Encounter {
    if collision_risk(own, target, params) {
        classify_geometry(own, target, params)
    } else {
        Encounter::None
    }
}

/// Signed course alteration from `course_before` to `course_after` (rad, CCW from east),
/// wrapped to `(-pi, pi]`: positive is a turn to port, negative a turn to starboard.
#[inline]
pub fn apparent_course_change(course_before: f32, course_after: f32) -> f32 {
    wrap_pi(course_after - course_before)
}

/// `true` when the alteration from `course_before` to `course_after` (rad) is a turn to
/// starboard of at least [`APPARENT_COURSE_CHANGE_RAD`] (the action Rules 14 and 15 expect
/// of a give-way vessel).
#[inline]
pub fn is_apparent_starboard_alteration(course_before: f32, course_after: f32) -> bool {
    apparent_course_change(course_before, course_after) <= -APPARENT_COURSE_CHANGE_RAD
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::FRAC_PI_2;

    const NORTH: f32 = FRAC_PI_2;
    const SOUTH: f32 = -FRAC_PI_2;
    const EAST: f32 = 0.0;
    const WEST: f32 = PI;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    /// Own ship at the origin heading north at 2 m/s.
    fn own() -> VesselKinematics {
        VesselKinematics::new(0.0, 0.0, NORTH, 2.0)
    }

    /// Textbook geometries: (name, target, expected geometry, expected risk-gated class).
    fn textbook() -> [(&'static str, VesselKinematics, Encounter, Encounter); 12] {
        let d = 100.0 * core::f32::consts::FRAC_1_SQRT_2;
        [
            (
                "dead ahead on reciprocal course",
                VesselKinematics::new(0.0, 100.0, SOUTH, 2.0),
                Encounter::HeadOn,
                Encounter::HeadOn,
            ),
            (
                "nearly ahead, nearly reciprocal",
                VesselKinematics::new(5.0, 100.0, SOUTH + 0.05, 2.0),
                Encounter::HeadOn,
                Encounter::HeadOn,
            ),
            (
                "starboard bow 045 heading west, collision course",
                VesselKinematics::new(d, d, WEST, 2.0),
                Encounter::CrossingGiveWay,
                Encounter::CrossingGiveWay,
            ),
            (
                "port bow 315 heading east, collision course",
                VesselKinematics::new(-d, d, EAST, 2.0),
                Encounter::CrossingStandOn,
                Encounter::CrossingStandOn,
            ),
            (
                "slower target ahead on the same course",
                VesselKinematics::new(0.0, 50.0, NORTH, 1.0),
                Encounter::Overtaking,
                Encounter::Overtaking,
            ),
            (
                "faster target astern on the same course",
                VesselKinematics::new(0.0, -50.0, NORTH, 3.0),
                Encounter::OvertakenBy,
                Encounter::OvertakenBy,
            ),
            (
                "abeam to starboard, same course and speed",
                VesselKinematics::new(20.0, 0.0, NORTH, 2.0),
                Encounter::Parallel,
                Encounter::Parallel,
            ),
            (
                "abeam to port, converging at 10 deg",
                VesselKinematics::new(-25.0, 0.0, NORTH - 0.17, 2.0),
                Encounter::CrossingStandOn,
                Encounter::CrossingStandOn,
            ),
            (
                "faster target ahead moving away",
                VesselKinematics::new(0.0, 100.0, NORTH, 3.0),
                Encounter::None,
                Encounter::None,
            ),
            (
                "abeam, diverging at 10 deg, 50 m",
                VesselKinematics::new(50.0, 0.0, NORTH - 0.17, 2.0),
                Encounter::Parallel,
                Encounter::None,
            ),
            (
                "starboard crossing passing well ahead",
                VesselKinematics::new(100.0, 100.0, WEST, 4.0),
                Encounter::CrossingGiveWay,
                Encounter::None,
            ),
            (
                "stationary target dead ahead",
                VesselKinematics::new(0.0, 50.0, SOUTH, 0.0),
                Encounter::None,
                Encounter::None,
            ),
        ]
    }

    /// Rotates a vessel about the world origin by `a` and then translates it by `(tx, ty)`.
    fn transform(v: &VesselKinematics, a: f32, tx: f32, ty: f32) -> VesselKinematics {
        let (s, c) = a.sin_cos();
        VesselKinematics::new(
            c * v.x - s * v.y + tx,
            s * v.x + c * v.y + ty,
            wrap_pi(v.course + a),
            v.speed,
        )
    }

    #[test]
    fn textbook_geometries_classify_as_expected() {
        let p = EncounterParams::default();
        let o = own();
        for (name, t, geometry, gated) in textbook() {
            assert_eq!(classify_geometry(&o, &t, &p), geometry, "geometry: {name}");
            assert_eq!(classify(&o, &t, &p), gated, "classify: {name}");
        }
    }

    #[test]
    fn classification_is_invariant_under_world_rotation_and_translation() {
        let p = EncounterParams::default();
        let angles = [0.0, 0.3, 1.0, FRAC_PI_2, 2.5, PI, -0.7, -2.0, -PI + 0.01];
        let shifts = [(0.0, 0.0), (1234.5, -987.5), (-300.0, 40.0)];
        for (name, t, geometry, gated) in textbook() {
            for a in angles {
                for (tx, ty) in shifts {
                    let o2 = transform(&own(), a, tx, ty);
                    let t2 = transform(&t, a, tx, ty);
                    assert_eq!(
                        classify_geometry(&o2, &t2, &p),
                        geometry,
                        "geometry: {name} rotated {a} shifted ({tx}, {ty})"
                    );
                    assert_eq!(
                        classify(&o2, &t2, &p),
                        gated,
                        "classify: {name} rotated {a} shifted ({tx}, {ty})"
                    );
                }
            }
        }
    }

    #[test]
    fn textbook_geometries_are_antisymmetric() {
        let p = EncounterParams::default();
        let o = own();
        for (name, t, geometry, gated) in textbook() {
            assert_eq!(classify_geometry(&t, &o, &p), geometry.mirror(), "{name}");
            assert_eq!(classify(&t, &o, &p), gated.mirror(), "{name}");
        }
    }

    /// xorshift32: a tiny deterministic generator so the test needs no dependency.
    struct Rng(u32);
    impl Rng {
        fn next_f32(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 17;
            self.0 ^= self.0 << 5;
            (self.0 >> 8) as f32 / (1u32 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.next_f32()
        }
    }

    #[test]
    fn random_pairs_are_antisymmetric_and_every_class_occurs() {
        let p = EncounterParams::default();
        let mut rng = Rng(0x9e37_79b9);
        let mut seen = [0u32; 7];
        for _ in 0..50_000 {
            let a = VesselKinematics::new(
                rng.range(-150.0, 150.0),
                rng.range(-150.0, 150.0),
                rng.range(-PI, PI),
                rng.range(0.0, 3.0),
            );
            let b = VesselKinematics::new(
                rng.range(-150.0, 150.0),
                rng.range(-150.0, 150.0),
                rng.range(-PI, PI),
                rng.range(0.0, 3.0),
            );
            let ab = classify_geometry(&a, &b, &p);
            let ba = classify_geometry(&b, &a, &p);
            assert_eq!(ba, ab.mirror(), "{a:?} {b:?}");
            assert_eq!(classify(&b, &a, &p), classify(&a, &b, &p).mirror());
            if let Some(n) = seen.get_mut(ab.index()) {
                *n += 1;
            }
        }
        for (e, n) in Encounter::ALL.iter().zip(seen) {
            assert!(n > 0, "{} never produced", e.name());
        }
    }

    #[test]
    fn symmetry_of_the_named_pairs() {
        let p = EncounterParams::default();
        let o = own();
        let d = 100.0 * core::f32::consts::FRAC_1_SQRT_2;
        let give = VesselKinematics::new(d, d, WEST, 2.0);
        assert_eq!(classify(&o, &give, &p), Encounter::CrossingGiveWay);
        assert_eq!(classify(&give, &o, &p), Encounter::CrossingStandOn);
        let head = VesselKinematics::new(0.0, 100.0, SOUTH, 2.0);
        assert_eq!(classify(&head, &o, &p), Encounter::HeadOn);
        let slow = VesselKinematics::new(0.0, 50.0, NORTH, 1.0);
        assert_eq!(classify(&o, &slow, &p), Encounter::Overtaking);
        assert_eq!(classify(&slow, &o, &p), Encounter::OvertakenBy);
    }

    #[test]
    fn overtaking_needs_to_come_up_from_abaft_the_beam() {
        let p = EncounterParams::default();
        let o = own();
        // Target ahead-to-starboard at 20 deg, slower, same course: own is 200 deg from the
        // target's bow (inside 112.5..247.5) -> overtaking.
        let (s, c) = (20.0_f32.to_radians()).sin_cos();
        let t = VesselKinematics::new(60.0 * s, 60.0 * c, NORTH, 1.0);
        assert_eq!(classify_geometry(&o, &t, &p), Encounter::Overtaking);
        // Same place, equal speed: nothing to overtake.
        let t = VesselKinematics { speed: 2.0, ..t };
        assert_eq!(classify_geometry(&o, &t, &p), Encounter::None);
        // Diverging courses: own is not "coming up with" the target even when faster.
        let t = VesselKinematics::new(0.0, 50.0, NORTH - 2.0, 0.5);
        assert_ne!(classify_geometry(&o, &t, &p), Encounter::Overtaking);
    }

    #[test]
    fn head_on_sector_edges() {
        let p = EncounterParams::default();
        let o = own();
        // Reciprocal courses, offset so each sees the other `deg` to starboard.
        for (deg, want) in [(5.0_f32, Encounter::HeadOn), (9.5, Encounter::HeadOn)] {
            let off = 100.0 * deg.to_radians().tan();
            let t = VesselKinematics::new(off, 100.0, SOUTH, 2.0);
            assert_eq!(classify_geometry(&o, &t, &p), want, "{deg} deg");
        }
        // Beyond the sector on the same side: a starboard-to-starboard pass, no relation.
        let off = 100.0 * 12.0_f32.to_radians().tan();
        let t = VesselKinematics::new(off, 100.0, SOUTH, 2.0);
        assert_eq!(classify_geometry(&o, &t, &p), Encounter::None);
        // Dead ahead but 25 deg off reciprocal: the target sees own outside its sector.
        let t = VesselKinematics::new(0.0, 100.0, SOUTH + 25.0_f32.to_radians(), 2.0);
        assert_ne!(classify_geometry(&o, &t, &p), Encounter::HeadOn);
    }

    #[test]
    fn stationary_and_coincident_vessels_are_no_encounter() {
        let p = EncounterParams::default();
        let o = own();
        let still = VesselKinematics::new(0.0, 30.0, SOUTH, 0.1);
        assert_eq!(classify_geometry(&o, &still, &p), Encounter::None);
        assert_eq!(classify_geometry(&still, &o, &p), Encounter::None);
        let on_top = VesselKinematics::new(0.0, 0.0, SOUTH, 2.0);
        assert_eq!(classify_geometry(&o, &on_top, &p), Encounter::None);
        let nan = VesselKinematics::new(f32::NAN, 0.0, SOUTH, 2.0);
        assert_eq!(classify(&o, &nan, &p), Encounter::None);
        assert_eq!(classify_geometry(&o, &nan, &p), Encounter::None);
    }

    #[test]
    fn cpa_matches_hand_computed_values() {
        let cases = [
            // (dx, dy, dvx, dvy, tcpa, dcpa)
            (100.0, 0.0, -2.0, 0.0, 50.0, 0.0),
            (100.0, 30.0, -2.0, 0.0, 50.0, 30.0),
            (30.0, 40.0, 0.0, 0.0, 0.0, 50.0),
            (30.0, 40.0, 0.001, 0.0, 0.0, 50.0),
            // Opening: the closest approach was 50 s ago.
            (100.0, 0.0, 2.0, 0.0, -50.0, 0.0),
            // dp = (0, 100), dv = (-4, -4): TCPA = 400 / 32 = 12.5, CPA at (-50, 50).
            (
                0.0,
                100.0,
                -4.0,
                -4.0,
                12.5,
                50.0 * core::f32::consts::SQRT_2,
            ),
        ];
        for (dx, dy, dvx, dvy, t, d) in cases {
            let c = cpa(dx, dy, dvx, dvy);
            assert!(
                close(c.tcpa_s, t, 1e-5),
                "({dx},{dy},{dvx},{dvy}) tcpa {}",
                c.tcpa_s
            );
            assert!(
                close(c.dcpa_m, d, 1e-4),
                "({dx},{dy},{dvx},{dvy}) dcpa {}",
                c.dcpa_m
            );
        }
        // Antisymmetric inputs give the same CPA.
        assert_eq!(cpa(3.0, -7.0, 0.4, 1.1), cpa(-3.0, 7.0, -0.4, -1.1));
        let n = cpa(f32::NAN, 0.0, 1.0, 0.0);
        assert!(n.tcpa_s.is_nan() && n.dcpa_m.is_nan());
    }

    #[test]
    fn cpa_between_uses_relative_motion() {
        let o = own();
        let t = VesselKinematics::new(0.0, 100.0, SOUTH, 2.0);
        let c = cpa_between(&o, &t);
        assert!(close(c.tcpa_s, 25.0, 1e-5) && c.dcpa_m < 1e-3, "{c:?}");
        let v = VesselKinematics::from_velocity(1.0, 2.0, 0.0, -3.0);
        assert!(close(v.course, SOUTH, 1e-6) && close(v.speed, 3.0, 1e-6));
        let (vx, vy) = v.velocity();
        assert!(vx.abs() < 1e-6 && close(vy, -3.0, 1e-6));
    }

    #[test]
    fn names_indices_and_mirror() {
        let names = [
            "none",
            "head_on",
            "crossing_give_way",
            "crossing_stand_on",
            "overtaking",
            "overtaken",
            "parallel",
        ];
        for (i, (e, n)) in Encounter::ALL.iter().zip(names).enumerate() {
            assert_eq!(e.name(), n);
            assert_eq!(e.index(), i);
            assert_eq!(e.mirror().mirror(), *e);
        }
        assert_eq!(Encounter::default(), Encounter::None);
        assert!(Encounter::HeadOn.own_must_manoeuvre());
        assert!(!Encounter::CrossingStandOn.own_must_manoeuvre());
    }

    #[test]
    fn params_default_is_valid() {
        let p = EncounterParams::default();
        assert!(p.validate());
        assert!(close(p.head_on_sector_rad.to_degrees(), 10.0, 1e-5));
        assert!(close(ASTERN_SECTOR_START_RAD.to_degrees(), 112.5, 1e-5));
        assert!(close(ASTERN_SECTOR_END_RAD.to_degrees(), 247.5, 1e-5));
        assert!(
            !EncounterParams {
                dcpa_risk_m: f32::NAN,
                ..p
            }
            .validate()
        );
        assert!(
            !EncounterParams {
                head_on_sector_rad: 2.0,
                ..p
            }
            .validate()
        );
    }

    #[test]
    fn apparent_course_change_is_signed_and_wrapped() {
        let deg = |d: f32| d.to_radians();
        assert!(close(
            apparent_course_change(NORTH, NORTH + deg(20.0)),
            deg(20.0),
            1e-5
        ));
        assert!(close(
            apparent_course_change(NORTH, NORTH - deg(20.0)),
            -deg(20.0),
            1e-5
        ));
        // Across the +-pi seam: from 170 deg to -170 deg is 20 deg to port.
        assert!(close(
            apparent_course_change(deg(170.0), deg(-170.0)),
            deg(20.0),
            1e-4
        ));
        assert!(close(
            apparent_course_change(deg(-170.0), deg(170.0)),
            -deg(20.0),
            1e-4
        ));
        assert!(is_apparent_starboard_alteration(NORTH, NORTH - deg(16.0)));
        assert!(!is_apparent_starboard_alteration(NORTH, NORTH - deg(14.0)));
        assert!(!is_apparent_starboard_alteration(NORTH, NORTH + deg(30.0)));
        assert!(close(APPARENT_COURSE_CHANGE_RAD.to_degrees(), 15.0, 1e-5));
    }
}
