//! Episode metrics: outcomes, minimum passing distance, duration, and COLREG compliance
//! per encounter, and their aggregation into the evaluation summary that
//! `portpilot-trainer eval` and `portpilot-hil sil` both print.
//!
//! Every metric is defined here; the world only feeds the records one tick at a time
//! ([`track_encounters`]).
//!
//! # Motion over ground
//!
//! Encounters are judged as another vessel would see them by radar or AIS: from the
//! USV's **course and speed over ground** (COG/SOG), the direction and length of its
//! displacement over the latest tick divided by the tick ([`OwnMotion::over_tick`]; below
//! [`COG_MIN_SPEED_MPS`] the course falls back to the heading). Under a cross-current or
//! wave drift the heading can lie well off the track; the track is what the other vessel
//! sees. Other vessels' COG/SOG is their velocity over ground.
//!
//! # Encounter records
//!
//! An **encounter** between a USV and another vessel starts (its **onset**) on the first
//! tick the classifier (`portpilot_onboard::colreg::classify`: the geometry of the two
//! COG/SOG pairs, gated by collision risk) returns a type other than `None`. The record
//! keeps, as references, the USV's COG and SOG and the other vessel's COG and SOG at
//! onset, and follows the pair to the end of the USV's episode. Per tick it folds in:
//!
//! * the closest centre distance, the other vessel's side (the USV's body frame) and the
//!   USV's position along the other vessel's heading axis at that moment;
//! * the USV's largest course changes to starboard and to port relative to its COG at
//!   onset, and its lowest SOG relative to its SOG at onset;
//! * the closest point of approach (CPA, `colreg::cpa`) predicted from the current
//!   relative position and velocity over ground.
//!
//! The encounter is **past** from the first tick its predicted TCPA is negative (the
//! range is opening), and stays past. Rule 8 and Rule 17 judge the USV's conduct only
//! while the encounter is not past: turning back to the route after the other vessel is
//! "finally past and clear" (Rule 8(d)) is not an avoidance manoeuvre.
//!
//! A manoeuvre of the USV is **apparent** (Rule 8(b): "large enough to be readily
//! apparent to another vessel observing visually or by radar") when its course over
//! ground has changed by at least [`APPARENT_CHANGE_DEG`] from the COG at onset, or its
//! SOG has fallen to at most [`APPARENT_SLOWDOWN`] of the SOG at onset. The other
//! vessel's manoeuvre is apparent by the same thresholds against its own COG/SOG at onset.
//!
//! **Re-typing.** While the USV has not made an apparent manoeuvre in the record, a
//! change of the other vessel's COG of more than [`RETYPE_COURSE_DEG`] since onset
//! re-runs the classifier; if it now returns a different type other than `None`, the
//! record restarts with that type (a new onset, new references). The USV's own
//! manoeuvres never re-type a record: its avoidance action changes the geometry by design.
//!
//! # Compliance metrics
//!
//! "Without collision" means the USV did not collide with that vessel (the world's swept
//! hull check) and the closest centre distance stayed above two hull radii.
//!
//! * **Rule 14 head-on starboard rate** — Rule 14(a): "When two power-driven vessels are
//!   meeting on reciprocal or nearly reciprocal courses so as to involve risk of collision
//!   each shall alter her course to starboard so that each shall pass on the port side of
//!   the other." Head-on encounters in which the USV altered course to starboard by at
//!   least [`APPARENT_CHANGE_DEG`] and passed port to port (the other vessel on the USV's
//!   port side at the closest point), without collision.
//! * **Rule 13 overtaking clearance rate** — Rule 13(a): "any vessel overtaking any other
//!   shall keep out of the way of the vessel being overtaken." Encounters in which the USV
//!   overtook, with the closest distance at least [`OVERTAKING_CLEARANCE_M`].
//! * **Rule 15 crossing give-way yield rate** — Rule 15: "the vessel which has the other
//!   on her own starboard side shall keep out of the way and shall, if the circumstances
//!   of the case admit, avoid crossing ahead of the other vessel", with Rule 16's "early
//!   and substantial action". Give-way crossings in which the USV passed astern of the
//!   other vessel (behind its beam at the closest point) and made an apparent manoeuvre
//!   (a starboard alteration of at least [`APPARENT_CHANGE_DEG`] or a slowdown to at most
//!   [`APPARENT_SLOWDOWN`]), without collision.
//! * **Parallel safe distance rate**: parallel encounters with the closest distance at
//!   least [`PARALLEL_SAFE_M`].
//! * **Rule 17 stand-on rate** — Rule 17(a)(i): "Where one of two vessels is to keep out
//!   of the way the other shall keep her course and speed." 17(a)(ii): "The latter vessel
//!   may however take action to avoid collision by her manoeuvre alone, as soon as it
//!   becomes apparent to her that the vessel required to keep out of the way is not
//!   taking appropriate action in compliance with these Rules." 17(b): "When, from any
//!   cause, the vessel required to keep her course and speed finds herself so close that
//!   collision cannot be avoided by the action of the give-way vessel alone, she shall
//!   take such action as will best aid to avoid collision." For `CrossingStandOn` and
//!   `OvertakenBy` records. The **release point** is the first tick, before the encounter
//!   is past, at which the give-way vessel has made no apparent manoeuvre since onset and
//!   the predicted CPA is closer than [`RELEASE_DCPA_M`] within at most
//!   [`RELEASE_TCPA_S`]: from then on the USV may act (17(a)(ii), 17(b)). A record is
//!   compliant when the USV made no apparent manoeuvre before the release point (or
//!   before the encounter was past, if it was never released), without collision.
//!   **Excused**: if on the tick the USV's manoeuvre first becomes apparent, before the
//!   release point, the USV holds an open give-way record (head-on, crossing give-way or
//!   overtaking, updated this tick and not past) with another vessel, the stand-on
//!   record is excused — the USV was obliged to act for that vessel — and is left out
//!   of the denominator; the summary counts the excused records.
//! * **Rule 8 early apparent action rate** — Rule 8(a): "Any action taken to avoid
//!   collision shall be taken in accordance with the Rules of this Part and shall, if the
//!   circumstances of the case admit, be positive, made in ample time and with due regard
//!   to the observance of good seamanship." 8(b): "Any alteration of course and/or speed
//!   to avoid collision shall, if the circumstances of the case admit, be large enough to
//!   be readily apparent to another vessel observing visually or by radar; a succession
//!   of small alterations of course and/or speed should be avoided." 8(d): "Action taken
//!   to avoid collision with another vessel shall be such as to result in passing at a
//!   safe distance. The effectiveness of the action shall be carefully checked until the
//!   other vessel is finally past and clear." For the records in which the USV must act
//!   (head-on, crossing give-way, overtaking). The **beginning** of the USV's manoeuvre
//!   is the first tick, before the encounter is past, at which its COG has changed by
//!   more than [`MANOEUVRE_ONSET_DEG`] from the COG at onset or its SOG has fallen below
//!   [`MANOEUVRE_ONSET_SLOWDOWN`] of the SOG at onset; the record keeps its tick, range
//!   and predicted TCPA. Compliant when the manoeuvre began with a TCPA of at least
//!   [`RULE8_EARLY_TCPA_S`] ("ample time"), became apparent before the encounter was
//!   past (8(b)), and the USV passed without collision (8(d)). No manoeuvre at all is
//!   non-compliant, and so is an encounter whose onset already came too late to begin
//!   one in ample time.
//!
//! # Fault in vessel collisions
//!
//! A vessel collision is the USV's fault unless its record with the vessel it hit is a
//! stand-on type (`CrossingStandOn`, `OvertakenBy`) in which it kept its course and
//! speed up to the release point and then made an apparent manoeuvre: it stood on as
//! 17(a)(i) requires and, once the give-way vessel's inaction left a collision in
//! prospect, took the action of 17(b) ("shall take such action as will best aid to avoid
//! collision"). Every other case — head-on, give-way, overtaking, parallel, a stand-on
//! record with a manoeuvre before the release point (excused or not), a stand-on record
//! that never acted after its release, no record with that vessel, or a collision with
//! another USV — counts as at fault. The vessel hit is the one with the deepest hull contact over the
//! tick.
//!
//! # Episode and summary figures
//!
//! * **Minimum passing distance**: per USV-episode, the smallest centre distance to any
//!   other vessel inside radar range; the summary reports the mean over USV-episodes that
//!   met one.
//! * **Success, collision, timeout rates**: fractions of USV-episodes.
//! * **Ship-domain violation rate**: the fraction of USV-episodes in which another
//!   vessel's centre came inside the USV's ship domain (the world's `domain`, turned to
//!   the own heading) on any tick: the "without violating the ship domain" of the
//!   multi-vessel suite.
//!
//! Every rate is also given with its count `k`, sample size `n` and the 95 % Wilson
//! score interval ([`Proportion`], [`wilson`], `z =` [`WILSON_Z`]) in
//! [`Summary::proportions`]. A rate with no sample is `null` in JSON.

use crate::traffic::wrap_pi;
use crate::vessel::VesselState;
use crate::world::{Outcome, Usv, WorldConfig};
use portpilot_onboard::colreg::{self, Encounter, EncounterParams, VesselKinematics};
use portpilot_protocol::messages::RADAR_MAX_RANGE_M;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Apparent course alteration, degrees (published thresholds 10..30 deg; COLREG Rule 8
/// asks for an alteration "large enough to be readily apparent").
pub const APPARENT_CHANGE_DEG: f64 = 15.0;
/// Apparent speed reduction: at most this fraction of the speed at the encounter start.
pub const APPARENT_SLOWDOWN: f64 = 0.7;
/// Closest distance an overtaking USV must keep, m (the ship domain's aft radius plus a hull).
pub const OVERTAKING_CLEARANCE_M: f64 = 10.0;
/// Closest distance in a parallel encounter, m (the domain's port radius).
pub const PARALLEL_SAFE_M: f64 = 8.0;
/// Change of the other vessel's COG since onset, degrees, beyond which a record whose USV
/// has not yet manoeuvred is re-classified: twice the apparent alteration, so that the
/// classifier's own tolerances (head-on 15 deg course tolerance, 10 deg bow sector) are
/// clearly exceeded and ordinary course keeping does not re-type a record.
pub const RETYPE_COURSE_DEG: f64 = 30.0;
/// Rule 17 release: predicted DCPA below this, m (the classifier's collision-risk DCPA).
pub const RELEASE_DCPA_M: f64 = 30.0;
/// Rule 17 release: predicted TCPA at most this, s. At 2 m/s each, 45 s is 90..180 m of
/// closing. Risk of collision begins at a TCPA of up to 120 s (the classifier's
/// horizon), so a give-way vessel that has not acted by then has let most of its time
/// go by and is plainly not taking appropriate action (17(a)(ii)); and 45 s leave the
/// stand-on vessel more than twice the Rule 8 "ample time" ([`RULE8_EARLY_TCPA_S`]) to
/// act on its own.
pub const RELEASE_TCPA_S: f64 = 45.0;
/// Course change over ground that marks the beginning of a manoeuvre, degrees: a third of
/// the apparent alteration, so that at the USV's 20 deg/s turn rate the beginning of a
/// turn is dated within a tick. A COG that wanders by more than this while the USV keeps
/// its course dates the beginning early, which can only make Rule 8 more lenient.
pub const MANOEUVRE_ONSET_DEG: f64 = 5.0;
/// SOG fraction of the onset SOG below which a slowdown has begun.
pub const MANOEUVRE_ONSET_SLOWDOWN: f64 = 0.9;
/// Rule 8 "ample time": the predicted TCPA when the USV's manoeuvre begins must be at
/// least this, s. At the cruise speed of 2 m/s an apparent 15 deg alteration held for
/// 20 s moves the USV `2 * sin(15 deg) * 20 = 10.4` m off its former track — more than
/// the ship domain's 8 m port radius and the 10 m overtaking clearance — and, since a
/// 15 deg turn takes under a second at 20 deg/s, leaves the other vessel some 19 s
/// (dozens of radar scans and several AIS reports) to see it. It is a sixth of the
/// classifier's 120 s risk horizon, so encounters detected at onset leave ample room.
pub const RULE8_EARLY_TCPA_S: f64 = 20.0;
/// Below this SOG, m/s, the course over ground falls back to the heading.
pub const COG_MIN_SPEED_MPS: f64 = 0.05;
/// Normal quantile of the two-sided 95 % interval.
pub const WILSON_Z: f64 = 1.959964;

/// The USV's motion over the latest tick, as the encounter records see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnMotion {
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Heading, rad (the body frame, for the side on which the other vessel passes).
    pub heading: f64,
    /// Course over ground, rad.
    pub course: f64,
    /// Speed over ground, m/s.
    pub speed: f64,
}

impl OwnMotion {
    /// The motion of `s` from the position `prev` one tick `dt` (s) earlier: COG and SOG
    /// from the displacement, COG the heading below [`COG_MIN_SPEED_MPS`].
    pub fn over_tick(prev: (f64, f64), s: &VesselState, dt: f64) -> Self {
        let (dx, dy) = (s.x - prev.0, s.y - prev.1);
        let speed = dx.hypot(dy) / dt.max(1e-9);
        let course = if speed > COG_MIN_SPEED_MPS {
            dy.atan2(dx)
        } else {
            s.psi
        };
        Self {
            x: s.x,
            y: s.y,
            heading: s.psi,
            course,
            speed,
        }
    }

    fn kinematics(&self) -> VesselKinematics {
        kinematics_f64(self.x, self.y, self.course, self.speed)
    }
}

/// The classifier's (f32) kinematics of a vessel at `(x, y)` on `course` at `speed`.
fn kinematics_f64(x: f64, y: f64, course: f64, speed: f64) -> VesselKinematics {
    VesselKinematics::new(x as f32, y as f32, course as f32, speed as f32)
}

/// The other vessel's state as an encounter record sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtherState {
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Velocity over ground east, m/s.
    pub vx: f64,
    /// Velocity over ground north, m/s.
    pub vy: f64,
    /// Course over ground, rad.
    pub course: f64,
    /// Speed over ground, m/s.
    pub speed: f64,
}

impl OtherState {
    fn kinematics(&self) -> VesselKinematics {
        kinematics_f64(self.x, self.y, self.course, self.speed)
    }
}

/// The beginning of the USV's manoeuvre in a record (Rule 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManoeuvreStart {
    /// Tick.
    pub tick: u32,
    /// Centre distance to the other vessel, m.
    pub range_m: f64,
    /// Predicted time to the closest point of approach, s.
    pub tcpa_s: f64,
}

/// The USV's conduct as the stand-on vessel (Rule 17).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StandOn {
    /// Kept course and speed up to the release point (or the end), without collision.
    Compliant,
    /// Manoeuvred before the release point, or collided.
    NonCompliant,
    /// Manoeuvred before the release point while giving way to another vessel.
    Excused,
}

/// Whether the USV must keep out of the way (head-on, crossing give-way, overtaking).
fn gives_way(kind: Encounter) -> bool {
    kind.own_must_manoeuvre()
}

/// Whether the USV is the stand-on vessel (crossing stand-on, overtaken).
fn stands_on(kind: Encounter) -> bool {
    matches!(kind, Encounter::CrossingStandOn | Encounter::OvertakenBy)
}

/// One USV-vessel encounter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncounterRecord {
    /// Type, fixed at the onset (see re-typing in the module docs).
    pub kind: Encounter,
    /// Tick of the onset.
    pub start_tick: u32,
    /// Latest tick folded in.
    pub last_tick: u32,
    /// USV course over ground at the onset, rad.
    pub cog0: f64,
    /// USV speed over ground at the onset, m/s (at least 0.1).
    pub speed0: f64,
    /// Other vessel's course over ground at the onset, rad.
    pub other_cog0: f64,
    /// Other vessel's speed over ground at the onset, m/s (at least 0.1).
    pub other_speed0: f64,
    /// Closest centre distance so far, m.
    pub min_dist: f64,
    /// Other vessel's lateral body-frame coordinate (positive = USV's port side) at the
    /// closest point, m.
    pub side_at_min: f64,
    /// USV's coordinate along the other vessel's heading axis at the closest point, m
    /// (negative = astern of the other vessel).
    pub along_other_at_min: f64,
    /// Largest COG change to starboard so far, rad (>= 0).
    pub max_starboard: f64,
    /// Largest COG change to port so far, rad (>= 0).
    pub max_port: f64,
    /// Lowest SOG / onset SOG so far.
    pub min_speed_ratio: f64,
    /// The predicted TCPA has turned negative: the vessels are opening.
    pub past: bool,
    /// The other vessel has made an apparent manoeuvre since the onset.
    pub other_manoeuvred: bool,
    /// Tick of the Rule 17 release point (stand-on types only).
    pub released_tick: Option<u32>,
    /// Beginning of the USV's manoeuvre before the encounter was past.
    pub manoeuvre: Option<ManoeuvreStart>,
    /// First tick, before the encounter was past, at which the USV's manoeuvre was apparent.
    pub apparent_tick: Option<u32>,
    /// Stand-on types: the USV's manoeuvre became apparent before the release point.
    pub acted_before_release: bool,
    /// Stand-on types: that manoeuvre came while the USV was giving way to another vessel.
    pub excused: bool,
    /// The USV collided with this vessel.
    pub collided: bool,
    /// Times the record restarted with a new type.
    pub retypes: u32,
}

impl EncounterRecord {
    /// A record whose onset is now.
    pub fn start(kind: Encounter, tick: u32, own: &OwnMotion, other: &OtherState) -> Self {
        let mut r = Self {
            kind,
            start_tick: tick,
            last_tick: tick,
            cog0: own.course,
            speed0: own.speed.max(0.1),
            other_cog0: other.course,
            other_speed0: other.speed.max(0.1),
            min_dist: f64::INFINITY,
            side_at_min: 0.0,
            along_other_at_min: 0.0,
            max_starboard: 0.0,
            max_port: 0.0,
            min_speed_ratio: 1.0,
            past: false,
            other_manoeuvred: false,
            released_tick: None,
            manoeuvre: None,
            apparent_tick: None,
            acted_before_release: false,
            excused: false,
            collided: false,
            retypes: 0,
        };
        r.observe(tick, own, other);
        r
    }

    /// Whether the USV's course or speed change so far is apparent.
    pub fn own_apparent(&self) -> bool {
        let apparent = APPARENT_CHANGE_DEG.to_radians();
        self.max_starboard >= apparent
            || self.max_port >= apparent
            || self.min_speed_ratio <= APPARENT_SLOWDOWN
    }

    /// Folds in one more tick: re-types the record if the other vessel's course changed
    /// materially before the USV manoeuvred (see the module docs), else observes.
    pub fn update(
        &mut self,
        tick: u32,
        own: &OwnMotion,
        other: &OtherState,
        params: &EncounterParams,
    ) {
        let turned = wrap_pi(other.course - self.other_cog0).abs();
        if !self.own_apparent() && turned > RETYPE_COURSE_DEG.to_radians() {
            let kind = colreg::classify(&own.kinematics(), &other.kinematics(), params);
            if kind != Encounter::None && kind != self.kind {
                let retypes = self.retypes + 1;
                let collided = self.collided;
                *self = Self::start(kind, tick, own, other);
                self.retypes = retypes;
                self.collided = collided;
                return;
            }
        }
        self.observe(tick, own, other);
    }

    fn observe(&mut self, tick: u32, own: &OwnMotion, other: &OtherState) {
        self.last_tick = tick;
        let (dx, dy) = (other.x - own.x, other.y - own.y);
        let d = dx.hypot(dy);
        if d < self.min_dist {
            self.min_dist = d;
            let (s, c) = own.heading.sin_cos();
            self.side_at_min = -s * dx + c * dy;
            let (so, co) = other.heading.sin_cos();
            self.along_other_at_min = co * (-dx) + so * (-dy);
        }
        let change = wrap_pi(own.course - self.cog0);
        let ratio = own.speed / self.speed0;
        self.max_port = self.max_port.max(change);
        self.max_starboard = self.max_starboard.max(-change);
        self.min_speed_ratio = self.min_speed_ratio.min(ratio);
        let apparent = APPARENT_CHANGE_DEG.to_radians();
        if wrap_pi(other.course - self.other_cog0).abs() >= apparent
            || other.speed / self.other_speed0 <= APPARENT_SLOWDOWN
        {
            self.other_manoeuvred = true;
        }
        let (ovx, ovy) = (own.speed * own.course.cos(), own.speed * own.course.sin());
        let c = colreg::cpa(
            dx as f32,
            dy as f32,
            (other.vx - ovx) as f32,
            (other.vy - ovy) as f32,
        );
        let (tcpa, dcpa) = (f64::from(c.tcpa_s), f64::from(c.dcpa_m));
        if tcpa < 0.0 {
            self.past = true;
        }
        if self.past {
            return;
        }
        if stands_on(self.kind)
            && self.released_tick.is_none()
            && !self.other_manoeuvred
            && dcpa < RELEASE_DCPA_M
            && tcpa <= RELEASE_TCPA_S
        {
            self.released_tick = Some(tick);
        }
        if self.manoeuvre.is_none()
            && (change.abs() > MANOEUVRE_ONSET_DEG.to_radians() || ratio < MANOEUVRE_ONSET_SLOWDOWN)
        {
            self.manoeuvre = Some(ManoeuvreStart {
                tick,
                range_m: d,
                tcpa_s: tcpa,
            });
        }
        if self.apparent_tick.is_none() && (change.abs() >= apparent || ratio <= APPARENT_SLOWDOWN)
        {
            self.apparent_tick = Some(tick);
            self.acted_before_release = stands_on(self.kind) && self.released_tick.is_none();
        }
    }

    /// No collision with this vessel: no hull contact and the closest centre distance
    /// above `collision_distance`.
    pub fn clear(&self, collision_distance: f64) -> bool {
        !self.collided && self.min_dist > collision_distance
    }

    /// Whether the USV's conduct in this encounter complied with its Rule 13/14/15 or
    /// parallel metric; `None` for the stand-on types (see [`EncounterRecord::rule17`]).
    pub fn compliant(&self, collision_distance: f64) -> Option<bool> {
        let apparent = APPARENT_CHANGE_DEG.to_radians();
        let clear = self.clear(collision_distance);
        match self.kind {
            Encounter::HeadOn => {
                Some(clear && self.max_starboard >= apparent && self.side_at_min > 0.0)
            }
            Encounter::Overtaking => Some(self.min_dist >= OVERTAKING_CLEARANCE_M),
            Encounter::CrossingGiveWay => Some(
                clear
                    && self.along_other_at_min < 0.0
                    && (self.max_starboard >= apparent
                        || self.min_speed_ratio <= APPARENT_SLOWDOWN),
            ),
            Encounter::Parallel => Some(self.min_dist >= PARALLEL_SAFE_M),
            Encounter::CrossingStandOn | Encounter::OvertakenBy | Encounter::None => None,
        }
    }

    /// Rule 17 conduct for the stand-on types, `None` for the others.
    pub fn rule17(&self, collision_distance: f64) -> Option<StandOn> {
        if !stands_on(self.kind) {
            return None;
        }
        Some(if self.excused {
            StandOn::Excused
        } else if !self.acted_before_release && self.clear(collision_distance) {
            StandOn::Compliant
        } else {
            StandOn::NonCompliant
        })
    }

    /// Rule 8 compliance for the types in which the USV must act, `None` for the others.
    pub fn rule8(&self, collision_distance: f64) -> Option<bool> {
        if !gives_way(self.kind) {
            return None;
        }
        let early = self
            .manoeuvre
            .is_some_and(|m| m.tcpa_s >= RULE8_EARLY_TCPA_S);
        Some(early && self.apparent_tick.is_some() && self.clear(collision_distance))
    }
}

/// Whether a vessel collision was the USV's fault, from its record with the vessel it
/// hit (`None`: no record) and whether that vessel is another USV (see the module docs).
pub fn collision_at_fault(partner: Option<&EncounterRecord>, partner_is_usv: bool) -> bool {
    let stood_on_then_acted = partner
        .is_some_and(|r| stands_on(r.kind) && !r.acted_before_release && r.apparent_tick.is_some());
    partner_is_usv || !stood_on_then_acted
}

/// Folds one tick into one USV's records: `slots[v]` is its record with vessel `v`,
/// `others[v]` that vessel's state (`None` for the USV itself and vessels out of the
/// world), `collided_with` the vessel it hit this tick. Starts records at onset,
/// updates (and re-types) the others, then marks the stand-on records excused whose
/// apparent manoeuvre came this tick while a give-way record was open.
pub fn track_encounters(
    slots: &mut [Option<EncounterRecord>],
    tick: u32,
    own: &OwnMotion,
    others: &[Option<OtherState>],
    collided_with: Option<usize>,
    params: &EncounterParams,
) {
    let me = own.kinematics();
    for (v, (slot, other)) in slots.iter_mut().zip(others).enumerate() {
        let Some(o) = other else { continue };
        match slot {
            None => {
                let kind = colreg::classify(&me, &o.kinematics(), params);
                if kind != Encounter::None {
                    *slot = Some(EncounterRecord::start(kind, tick, own, o));
                }
            }
            Some(rec) => rec.update(tick, own, o, params),
        }
        if collided_with == Some(v)
            && let Some(rec) = slot
        {
            rec.collided = true;
        }
    }
    let giving_way = slots
        .iter()
        .flatten()
        .any(|r| gives_way(r.kind) && !r.past && r.last_tick == tick);
    if giving_way {
        for r in slots.iter_mut().flatten() {
            if r.acted_before_release && r.apparent_tick == Some(tick) {
                r.excused = true;
            }
        }
    }
}

/// Index of an encounter type in the per-type arrays (`Encounter::ALL` order).
pub fn encounter_index(kind: Encounter) -> usize {
    Encounter::ALL.iter().position(|&k| k == kind).unwrap_or(0)
}

/// One USV's episode, as metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsvEpisode {
    /// How it ended.
    pub outcome: Outcome,
    /// Ticks under way.
    pub ticks: u32,
    /// Smallest distance to another vessel, m, if one came inside radar range.
    pub min_pass_m: Option<f64>,
    /// Encounters per type (`Encounter::ALL` order).
    pub encounters: [u32; 7],
    /// Compliant encounters per type (Rules 13, 14, 15 and parallel).
    pub compliant: [u32; 7],
    /// Rule 17: stand-on records judged (excused ones left out).
    pub rule17_n: u32,
    /// Rule 17: compliant stand-on records.
    pub rule17_k: u32,
    /// Rule 17: excused stand-on records.
    pub rule17_excused: u32,
    /// Rule 8: records in which the USV had to act.
    pub rule8_n: u32,
    /// Rule 8: of those, early and apparent action without collision.
    pub rule8_k: u32,
    /// A vessel collision that was the USV's fault.
    pub at_fault: bool,
    /// Another vessel came inside the USV's ship domain.
    pub domain_violated: bool,
    /// Sum of `|cross-track distance|` from the active leg over the ticks under way, m.
    pub xte_sum_m: f64,
    /// Largest `|cross-track distance|`, m.
    pub xte_max_m: f64,
    /// Legs of the route (waypoints + 1).
    pub legs: u32,
    /// Legs completed: waypoints passed, and the last leg on reaching the goal.
    pub legs_done: u32,
    /// Index of the world in its batch (set by the batch; 0 for a lone world).
    pub env: usize,
    /// Index of the episode within its world's sequence (set by the batch).
    pub episode: u64,
}

impl UsvEpisode {
    /// Summarises a USV and its encounter records (`recs[v]`: with vessel `v`; vessels
    /// below `n_usvs` are USVs).
    pub fn from_records(
        u: &Usv,
        recs: &[Option<EncounterRecord>],
        n_usvs: usize,
        cfg: &WorldConfig,
    ) -> Self {
        let mut e = Self {
            outcome: u.outcome,
            ticks: u.ticks,
            min_pass_m: (u.min_pass <= f64::from(RADAR_MAX_RANGE_M)).then_some(u.min_pass),
            encounters: [0; 7],
            compliant: [0; 7],
            rule17_n: 0,
            rule17_k: 0,
            rule17_excused: 0,
            rule8_n: 0,
            rule8_k: 0,
            at_fault: false,
            domain_violated: u.min_domain < 1.0,
            xte_sum_m: u.xte_sum,
            xte_max_m: u.xte_max,
            legs: u.route.legs() as u32,
            legs_done: (u.route.legs_done() + usize::from(u.outcome == Outcome::Success)) as u32,
            env: 0,
            episode: 0,
        };
        let cd = 2.0 * cfg.hull_radius;
        for r in recs.iter().flatten() {
            let k = encounter_index(r.kind);
            if let Some(c) = e.encounters.get_mut(k) {
                *c += 1;
            }
            if r.compliant(cd) == Some(true)
                && let Some(c) = e.compliant.get_mut(k)
            {
                *c += 1;
            }
            match r.rule17(cd) {
                Some(StandOn::Compliant) => {
                    e.rule17_n += 1;
                    e.rule17_k += 1;
                }
                Some(StandOn::NonCompliant) => e.rule17_n += 1,
                Some(StandOn::Excused) => e.rule17_excused += 1,
                None => {}
            }
            if let Some(ok) = r.rule8(cd) {
                e.rule8_n += 1;
                e.rule8_k += u32::from(ok);
            }
        }
        if u.outcome == Outcome::VesselCollision {
            let partner = u.collided_with;
            let rec = partner.and_then(|v| recs.get(v).copied().flatten());
            e.at_fault = collision_at_fault(rec.as_ref(), partner.is_some_and(|v| v < n_usvs));
        }
        e
    }
}

/// A proportion `k / n` with its 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Proportion {
    /// Successes.
    pub k: u64,
    /// Sample size.
    pub n: u64,
    /// `k / n`, `None` when `n == 0`.
    pub rate: Option<f64>,
    /// Lower bound of the 95 % Wilson interval.
    pub lo: Option<f64>,
    /// Upper bound of the 95 % Wilson interval.
    pub hi: Option<f64>,
}

impl Proportion {
    /// `k` of `n`, with its interval.
    pub fn new(k: u64, n: u64) -> Self {
        let (lo, hi) = wilson(k, n, WILSON_Z).unzip();
        Self {
            k,
            n,
            rate: (n > 0).then(|| k as f64 / n as f64),
            lo,
            hi,
        }
    }
}

/// Wilson score interval of `k` successes in `n` trials at normal quantile `z`:
/// `(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`; `None` for `n == 0`.
pub fn wilson(k: u64, n: u64, z: f64) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let n = n as f64;
    let p = (k as f64 / n).min(1.0);
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

/// Aggregate of many USV-episodes: the evaluation JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Summary {
    /// USV-episodes.
    pub episodes: u64,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Fraction that collided (vessel, land, obstacle) or left navigable water.
    pub collision_rate: f64,
    /// Fraction that timed out.
    pub timeout_rate: f64,
    /// Mean minimum passing distance to other vessels, m.
    pub min_passing_distance_m: Option<f64>,
    /// Mean episode duration, ticks.
    pub mean_duration_steps: f64,
    /// Mean episode duration of successful episodes, ticks.
    pub mean_success_duration_steps: Option<f64>,
    /// Rule 13 overtaking clearance rate.
    pub rule13_overtaking_clearance_rate: Option<f64>,
    /// Rule 14 head-on starboard-turn rate.
    pub rule14_headon_starboard_rate: Option<f64>,
    /// Rule 15 crossing give-way yield rate.
    pub rule15_crossing_yield_rate: Option<f64>,
    /// Parallel safe-distance rate.
    pub parallel_safe_distance_rate: Option<f64>,
    /// Rule 17 stand-on rate (excused records left out).
    #[serde(default)]
    pub rule17_stand_on_rate: Option<f64>,
    /// Rule 8 early apparent action rate.
    #[serde(default)]
    pub rule8_early_apparent_rate: Option<f64>,
    /// Stand-on records excused from Rule 17 (the USV was giving way to another vessel).
    #[serde(default)]
    pub rule17_excused: u64,
    /// Every rate above with its count, sample size and 95 % Wilson interval, by the
    /// rate's field name.
    #[serde(default)]
    pub proportions: BTreeMap<String, Proportion>,
    /// Encounters per type.
    pub encounter_counts: BTreeMap<String, u64>,
    /// Collisions by kind.
    pub vessel_collisions: u64,
    /// Vessel collisions that were the USV's fault.
    #[serde(default)]
    pub vessel_collisions_at_fault: u64,
    /// Groundings (land, quay, obstacle).
    pub groundings: u64,
    /// Departures from navigable water.
    pub left_water: u64,
    /// Fraction of USV-episodes in which another vessel came inside the USV's ship
    /// domain (any normalised domain distance below 1, the domain turned to the own
    /// heading).
    #[serde(default)]
    pub domain_violation_rate: f64,
    /// Mean `|cross-track distance|` from the active leg of the route over every tick
    /// under way, m.
    #[serde(default)]
    pub mean_cross_track_m: Option<f64>,
    /// Mean over USV-episodes of the largest `|cross-track distance|`, m.
    #[serde(default)]
    pub mean_max_cross_track_m: Option<f64>,
    /// Legs completed / legs of the routes (a leg is completed when the vessel passes
    /// its end, the last one when it reaches the goal).
    #[serde(default)]
    pub leg_progress: Option<f64>,
    /// USV-episodes whose route had at least one waypoint.
    #[serde(default)]
    pub routed_episodes: u64,
}

/// Running totals behind a [`Summary`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    episodes: u64,
    success: u64,
    vessel: u64,
    vessel_at_fault: u64,
    domain_violations: u64,
    grounding: u64,
    left: u64,
    timeout: u64,
    ticks: u64,
    success_ticks: u64,
    pass_sum: f64,
    pass_n: u64,
    encounters: [u64; 7],
    compliant: [u64; 7],
    rule17_n: u64,
    rule17_k: u64,
    rule17_excused: u64,
    rule8_n: u64,
    rule8_k: u64,
    xte_sum: f64,
    xte_max_sum: f64,
    legs: u64,
    legs_done: u64,
    routed: u64,
}

impl Tally {
    /// Adds one USV-episode.
    pub fn add(&mut self, e: &UsvEpisode) {
        self.episodes += 1;
        self.ticks += u64::from(e.ticks);
        match e.outcome {
            Outcome::Success => {
                self.success += 1;
                self.success_ticks += u64::from(e.ticks);
            }
            Outcome::VesselCollision => self.vessel += 1,
            Outcome::Grounding => self.grounding += 1,
            Outcome::LeftWater => self.left += 1,
            Outcome::Timeout | Outcome::Running => self.timeout += 1,
        }
        self.vessel_at_fault += u64::from(e.at_fault);
        self.domain_violations += u64::from(e.domain_violated);
        if let Some(p) = e.min_pass_m {
            self.pass_sum += p;
            self.pass_n += 1;
        }
        for (t, v) in self.encounters.iter_mut().zip(e.encounters) {
            *t += u64::from(v);
        }
        for (t, v) in self.compliant.iter_mut().zip(e.compliant) {
            *t += u64::from(v);
        }
        self.rule17_n += u64::from(e.rule17_n);
        self.rule17_k += u64::from(e.rule17_k);
        self.rule17_excused += u64::from(e.rule17_excused);
        self.rule8_n += u64::from(e.rule8_n);
        self.rule8_k += u64::from(e.rule8_k);
        self.xte_sum += e.xte_sum_m;
        self.xte_max_sum += e.xte_max_m;
        self.legs += u64::from(e.legs);
        self.legs_done += u64::from(e.legs_done);
        self.routed += u64::from(e.legs > 1);
    }

    /// Merges another tally.
    pub fn merge(&mut self, o: &Tally) {
        self.episodes += o.episodes;
        self.success += o.success;
        self.vessel += o.vessel;
        self.vessel_at_fault += o.vessel_at_fault;
        self.domain_violations += o.domain_violations;
        self.grounding += o.grounding;
        self.left += o.left;
        self.timeout += o.timeout;
        self.ticks += o.ticks;
        self.success_ticks += o.success_ticks;
        self.pass_sum += o.pass_sum;
        self.pass_n += o.pass_n;
        for (t, v) in self.encounters.iter_mut().zip(o.encounters) {
            *t += v;
        }
        for (t, v) in self.compliant.iter_mut().zip(o.compliant) {
            *t += v;
        }
        self.rule17_n += o.rule17_n;
        self.rule17_k += o.rule17_k;
        self.rule17_excused += o.rule17_excused;
        self.rule8_n += o.rule8_n;
        self.rule8_k += o.rule8_k;
        self.xte_sum += o.xte_sum;
        self.xte_max_sum += o.xte_max_sum;
        self.legs += o.legs;
        self.legs_done += o.legs_done;
        self.routed += o.routed;
    }

    /// Every rate as a proportion, by the summary's field name.
    fn proportions(&self) -> BTreeMap<String, Proportion> {
        let of_type = |k: Encounter| {
            let i = encounter_index(k);
            let n = self.encounters.get(i).copied().unwrap_or(0);
            Proportion::new(self.compliant.get(i).copied().unwrap_or(0), n)
        };
        let e = self.episodes;
        [
            ("success_rate", Proportion::new(self.success, e)),
            (
                "collision_rate",
                Proportion::new(self.vessel + self.grounding + self.left, e),
            ),
            ("timeout_rate", Proportion::new(self.timeout, e)),
            ("leg_progress", Proportion::new(self.legs_done, self.legs)),
            (
                "domain_violation_rate",
                Proportion::new(self.domain_violations, e),
            ),
            (
                "rule13_overtaking_clearance_rate",
                of_type(Encounter::Overtaking),
            ),
            ("rule14_headon_starboard_rate", of_type(Encounter::HeadOn)),
            (
                "rule15_crossing_yield_rate",
                of_type(Encounter::CrossingGiveWay),
            ),
            ("parallel_safe_distance_rate", of_type(Encounter::Parallel)),
            (
                "rule17_stand_on_rate",
                Proportion::new(self.rule17_k, self.rule17_n),
            ),
            (
                "rule8_early_apparent_rate",
                Proportion::new(self.rule8_k, self.rule8_n),
            ),
        ]
        .into_iter()
        .map(|(k, p)| (k.to_string(), p))
        .collect()
    }

    /// The summary of the totals.
    pub fn summary(&self) -> Summary {
        let n = self.episodes.max(1) as f64;
        let proportions = self.proportions();
        let rate = |key: &str| proportions.get(key).and_then(|p| p.rate);
        let leg_progress = rate("leg_progress");
        Summary {
            episodes: self.episodes,
            success_rate: self.success as f64 / n,
            collision_rate: (self.vessel + self.grounding + self.left) as f64 / n,
            timeout_rate: self.timeout as f64 / n,
            min_passing_distance_m: (self.pass_n > 0).then(|| self.pass_sum / self.pass_n as f64),
            mean_duration_steps: self.ticks as f64 / n,
            mean_success_duration_steps: (self.success > 0)
                .then(|| self.success_ticks as f64 / self.success as f64),
            rule13_overtaking_clearance_rate: rate("rule13_overtaking_clearance_rate"),
            rule14_headon_starboard_rate: rate("rule14_headon_starboard_rate"),
            rule15_crossing_yield_rate: rate("rule15_crossing_yield_rate"),
            parallel_safe_distance_rate: rate("parallel_safe_distance_rate"),
            rule17_stand_on_rate: rate("rule17_stand_on_rate"),
            rule8_early_apparent_rate: rate("rule8_early_apparent_rate"),
            rule17_excused: self.rule17_excused,
            encounter_counts: Encounter::ALL
                .iter()
                .zip(self.encounters)
                .filter(|(k, _)| **k != Encounter::None)
                .map(|(k, v)| (k.name().to_string(), v))
                .collect(),
            proportions,
            vessel_collisions: self.vessel,
            vessel_collisions_at_fault: self.vessel_at_fault,
            groundings: self.grounding,
            left_water: self.left,
            domain_violation_rate: self.domain_violations as f64 / n,
            mean_cross_track_m: (self.ticks > 0).then(|| self.xte_sum / self.ticks as f64),
            mean_max_cross_track_m: (self.episodes > 0).then(|| self.xte_max_sum / n),
            leg_progress,
            routed_episodes: self.routed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    const NORTH: f64 = FRAC_PI_2;
    const SOUTH: f64 = -FRAC_PI_2;
    const EAST: f64 = 0.0;
    const DT: f64 = 0.5;

    fn other(x: f64, y: f64, course: f64, speed: f64) -> OtherState {
        OtherState {
            x,
            y,
            heading: course,
            vx: speed * course.cos(),
            vy: speed * course.sin(),
            course,
            speed,
        }
    }

    /// A kinematic vessel: each tick it moves `speed * DT` along its course.
    #[derive(Clone, Copy)]
    struct Mover {
        x: f64,
        y: f64,
        course: f64,
        speed: f64,
    }

    impl Mover {
        fn new(x: f64, y: f64, course: f64, speed: f64) -> Self {
            Self {
                x,
                y,
                course,
                speed,
            }
        }

        fn advance(&mut self) {
            self.x += self.speed * DT * self.course.cos();
            self.y += self.speed * DT * self.course.sin();
        }

        fn state(&self) -> OtherState {
            other(self.x, self.y, self.course, self.speed)
        }
    }

    /// Runs `ticks` ticks of a USV (vessel 0, north at 2 m/s from the origin; its course
    /// and speed at tick `t` from `steer(t)`) among `targets` (vessels 1..), whose course
    /// at tick `t` comes from `turn(t, j)` (`None`: unchanged). Returns the records.
    fn run(
        ticks: u32,
        targets: &[Mover],
        steer: impl Fn(u32) -> (f64, f64),
        turn: impl Fn(u32, usize) -> Option<f64>,
    ) -> Vec<Option<EncounterRecord>> {
        let params = EncounterParams::default();
        let mut usv = Mover::new(0.0, 0.0, NORTH, 2.0);
        let mut ts = targets.to_vec();
        let mut slots = vec![None; ts.len() + 1];
        for t in 1..=ticks {
            let prev = (usv.x, usv.y);
            (usv.course, usv.speed) = steer(t);
            usv.advance();
            for (j, m) in ts.iter_mut().enumerate() {
                if let Some(c) = turn(t, j) {
                    m.course = c;
                }
                m.advance();
            }
            let s = VesselState {
                x: usv.x,
                y: usv.y,
                psi: usv.course,
                ..VesselState::default()
            };
            let own = OwnMotion::over_tick(prev, &s, DT);
            let mut others = vec![None];
            others.extend(ts.iter().map(|m| Some(m.state())));
            track_encounters(&mut slots, t, &own, &others, None, &params);
        }
        slots
    }

    fn straight(_: u32) -> (f64, f64) {
        (NORTH, 2.0)
    }

    fn keep(_: u32, _: usize) -> Option<f64> {
        None
    }

    /// Starboard turn of `deg` at 6 deg per tick, beginning at tick `from`.
    fn starboard_from(from: u32, deg: f64) -> impl Fn(u32) -> (f64, f64) {
        move |t| {
            let turned = if t < from {
                0.0
            } else {
                (6.0 * f64::from(t - from + 1)).min(deg)
            };
            (NORTH - turned.to_radians(), 2.0)
        }
    }

    fn rec(slots: &[Option<EncounterRecord>], v: usize) -> EncounterRecord {
        slots[v].unwrap_or_else(|| panic!("no record with vessel {v}: {slots:?}"))
    }

    #[test]
    fn a_drifting_usv_is_typed_from_its_track_not_its_heading() {
        // Tracking north at 2 m/s with the bow 14 deg to port of the track (drift), a
        // reciprocal target 150 m dead ahead on the track.
        let heading = NORTH + 14f64.to_radians();
        let s = VesselState {
            x: 0.0,
            y: 1.0,
            psi: heading,
            ..VesselState::default()
        };
        let own = OwnMotion::over_tick((0.0, 0.0), &s, DT);
        assert!((own.course - NORTH).abs() < 1e-12, "COG {}", own.course);
        assert!((own.speed - 2.0).abs() < 1e-12, "SOG {}", own.speed);
        let t = other(0.0, 151.0, SOUTH, 2.0);
        let params = EncounterParams::default();
        // By heading the classifier would not see a head-on.
        let by_heading = VesselKinematics::new(0.0, 1.0, heading as f32, 2.0);
        assert_ne!(
            colreg::classify(&by_heading, &t.kinematics(), &params),
            Encounter::HeadOn
        );
        let mut slots = [None, None];
        track_encounters(&mut slots, 1, &own, &[None, Some(t)], None, &params);
        let r = rec(&slots, 1);
        assert_eq!(r.kind, Encounter::HeadOn);
        assert!((r.cog0 - NORTH).abs() < 1e-12, "references the COG");
        // Holding the track under the same drift is no course change.
        let s2 = VesselState { y: 2.0, ..s };
        let own2 = OwnMotion::over_tick((0.0, 1.0), &s2, DT);
        let t2 = other(0.0, 150.0, SOUTH, 2.0);
        track_encounters(&mut slots, 2, &own2, &[None, Some(t2)], None, &params);
        let r = rec(&slots, 1);
        assert!(r.max_port < 1e-9 && r.max_starboard < 1e-9, "{r:?}");
        // Nearly stopped: the heading stands in for the course.
        let slow = OwnMotion::over_tick((0.0, 0.99), &s, DT);
        assert!((slow.course - heading).abs() < 1e-12);
    }

    /// A head-on target 10 m off the USV's track, 100 m ahead, turning to `course` at
    /// tick 3; the USV steered by `steer`.
    fn head_on_then_turn(course_deg: f64, steer: impl Fn(u32) -> (f64, f64)) -> EncounterRecord {
        let t = [Mover::new(10.0, 101.0, SOUTH, 2.0)];
        let slots = run(5, &t, steer, |tick, _| {
            (tick == 3).then(|| course_deg.to_radians())
        });
        rec(&slots, 1)
    }

    #[test]
    fn a_material_course_change_of_the_other_vessel_re_types_the_record() {
        // 35 deg to its starboard: now crossing from the USV's starboard bow.
        let r = head_on_then_turn(235.0, straight);
        assert_eq!(r.kind, Encounter::CrossingGiveWay, "{r:?}");
        assert_eq!((r.start_tick, r.retypes), (3, 1));
        assert!(
            (r.other_cog0 - 235f64.to_radians()).abs() < 1e-9,
            "new reference"
        );
        // 25 deg: below the threshold, the record keeps its type.
        let r = head_on_then_turn(245.0, straight);
        assert_eq!((r.kind, r.start_tick, r.retypes), (Encounter::HeadOn, 1, 0));
        // The USV had already made an apparent manoeuvre (slowed to 60 %) at tick 2: no
        // re-typing, though the classifier now sees a crossing.
        let slowed = |t: u32| (NORTH, if t == 1 { 2.0 } else { 1.2 });
        let r = head_on_then_turn(235.0, slowed);
        assert_eq!((r.kind, r.retypes), (Encounter::HeadOn, 0), "{r:?}");
        let own = VesselKinematics::new(0.0, 2.2, NORTH as f32, 1.2);
        let (x, y) = (
            10.0 + 235f64.to_radians().cos(),
            97.0 + 235f64.to_radians().sin(),
        );
        let t = other(x, y, 235f64.to_radians(), 2.0);
        assert_eq!(
            colreg::classify(&own, &t.kinematics(), &EncounterParams::default()),
            Encounter::CrossingGiveWay
        );
    }

    /// A give-way target on the USV's port bow crossing eastwards, passing some 10 m off.
    fn crossing_from_port() -> Mover {
        Mover::new(-100.0, 115.0, EAST, 2.0)
    }

    #[test]
    fn rule_17_stand_on_kept_course_complies() {
        let slots = run(160, &[crossing_from_port()], straight, keep);
        let r = rec(&slots, 1);
        assert_eq!(r.kind, Encounter::CrossingStandOn);
        // Released at TCPA <= 45 s: onset TCPA ~53.75 s, so some 9 s (18 ticks) in.
        let rel = r.released_tick.unwrap();
        assert!((15..=20).contains(&rel), "release tick {rel}");
        assert!(r.past && r.min_dist > 5.0, "{r:?}");
        assert_eq!(r.rule17(2.0), Some(StandOn::Compliant));
        // Had it come to a collision, standing on to the end breaches 17(b).
        assert!(collision_at_fault(Some(&r), false));
    }

    #[test]
    fn rule_17_an_early_turn_breaches_and_a_turn_after_release_does_not() {
        let early = rec(
            &run(160, &[crossing_from_port()], starboard_from(10, 30.0), keep),
            1,
        );
        assert!(early.acted_before_release, "{early:?}");
        assert_eq!(early.rule17(2.0), Some(StandOn::NonCompliant));
        assert!(collision_at_fault(Some(&early), false));
        // Tick 60 (30 s): TCPA ~24 s, the give-way vessel has not acted: released (since
        // tick ~18).
        let late = rec(
            &run(160, &[crossing_from_port()], starboard_from(60, 30.0), keep),
            1,
        );
        assert!(late.released_tick.unwrap() < 60 && late.apparent_tick.unwrap() > 60);
        assert_eq!(late.rule17(2.0), Some(StandOn::Compliant), "{late:?}");
        assert!(!collision_at_fault(Some(&late), false));
        // The give-way vessel altered 20 deg (not enough to re-type) at tick 8, before
        // the release point: no release, so the same late turn breaches.
        let acted = rec(
            &run(
                160,
                &[crossing_from_port()],
                starboard_from(60, 30.0),
                |t, _| (t == 8).then(|| -20f64.to_radians()),
            ),
            1,
        );
        assert_eq!(acted.kind, Encounter::CrossingStandOn);
        assert!(
            acted.other_manoeuvred && acted.released_tick.is_none(),
            "{acted:?}"
        );
        assert_eq!(acted.rule17(2.0), Some(StandOn::NonCompliant));
    }

    #[test]
    fn rule_17_a_turn_while_giving_way_to_another_vessel_is_excused() {
        // The early turn, with a head-on vessel 160 m ahead for which the USV gives way.
        let ahead = Mover::new(0.0, 160.0, SOUTH, 2.0);
        let slots = run(
            30,
            &[crossing_from_port(), ahead],
            starboard_from(10, 30.0),
            keep,
        );
        assert_eq!(rec(&slots, 2).kind, Encounter::HeadOn);
        let r = rec(&slots, 1);
        assert!(r.excused && r.acted_before_release, "{r:?}");
        assert_eq!(r.rule17(2.0), Some(StandOn::Excused));
        // Without it the same turn is a breach (the previous test), and an excused
        // record is still no defence in a collision.
        assert!(collision_at_fault(Some(&r), false));
    }

    /// A head-on target 200 m ahead, 10 m to port of the track (TCPA 50 s at onset).
    fn head_on_far() -> Mover {
        Mover::new(-10.0, 200.0, SOUTH, 2.0)
    }

    #[test]
    fn rule_8_judges_when_the_manoeuvre_begins() {
        // Begins at tick 20 (10 s in, TCPA ~40 s): early, apparent, clear.
        let early = rec(
            &run(200, &[head_on_far()], starboard_from(20, 30.0), keep),
            1,
        );
        let m = early.manoeuvre.unwrap();
        assert_eq!(m.tick, 20, "6 deg > 5 deg on the first tick of the turn");
        assert!((m.tcpa_s - 40.0).abs() < 1.0, "{m:?}");
        assert!((m.range_m - 160.0).abs() < 2.0, "{m:?}");
        assert_eq!(
            early.apparent_tick,
            Some(22),
            "18 deg >= 15 deg on the third"
        );
        assert_eq!(early.rule8(2.0), Some(true), "{early:?}");
        // Begins at tick 80 (TCPA ~10 s): late.
        let late = rec(
            &run(200, &[head_on_far()], starboard_from(80, 30.0), keep),
            1,
        );
        assert!(
            late.manoeuvre.unwrap().tcpa_s < RULE8_EARLY_TCPA_S,
            "{late:?}"
        );
        assert!(
            late.apparent_tick.is_some() && late.clear(2.0),
            "only late: {late:?}"
        );
        assert_eq!(late.rule8(2.0), Some(false));
        // Early but never apparent (a 10 deg alteration): non-compliant.
        let small = rec(
            &run(200, &[head_on_far()], starboard_from(20, 10.0), keep),
            1,
        );
        assert!(small.manoeuvre.is_some() && small.apparent_tick.is_none());
        assert_eq!(small.rule8(2.0), Some(false));
        // No manoeuvre at all: non-compliant.
        let none = rec(&run(200, &[head_on_far()], straight, keep), 1);
        assert!(none.manoeuvre.is_none());
        assert_eq!(none.rule8(2.0), Some(false));
        // Early and apparent, but it ended in a collision.
        let mut hit = early;
        hit.collided = true;
        assert_eq!(hit.rule8(2.0), Some(false));
        // Stand-on records have no Rule 8 figure.
        let so = rec(&run(10, &[crossing_from_port()], straight, keep), 1);
        assert_eq!(so.rule8(2.0), None);
    }

    #[test]
    fn collision_fault_follows_the_record_with_the_vessel_hit() {
        // Stood on to the release point, then turned (17(a)(ii), (b)): not at fault.
        let stand_on = rec(
            &run(160, &[crossing_from_port()], starboard_from(60, 30.0), keep),
            1,
        );
        // Stood on and never acted: 17(b) breached, at fault.
        let kept = rec(&run(10, &[crossing_from_port()], straight, keep), 1);
        let head_on = rec(&run(10, &[head_on_far()], straight, keep), 1);
        assert!(
            !collision_at_fault(Some(&stand_on), false),
            "stood on, then acted"
        );
        assert!(collision_at_fault(Some(&kept), false), "never acted");
        assert!(collision_at_fault(Some(&stand_on), true), "another USV");
        assert!(collision_at_fault(Some(&head_on), false), "head-on");
        assert!(collision_at_fault(None, false), "no record");
        let mut give_way = stand_on;
        give_way.kind = Encounter::CrossingGiveWay;
        assert!(collision_at_fault(Some(&give_way), false), "give-way");
        // Through the episode summary.
        let mut u = Usv::new(VesselState::default(), (0.0, 0.0), &[], (0.0, 100.0), 2.0);
        u.outcome = Outcome::VesselCollision;
        u.collided_with = Some(1);
        let cfg = WorldConfig::default();
        let e = UsvEpisode::from_records(&u, &[None, Some(stand_on)], 1, &cfg);
        assert!(!e.at_fault);
        let e = UsvEpisode::from_records(&u, &[None, Some(head_on)], 1, &cfg);
        assert!(e.at_fault);
        let e = UsvEpisode::from_records(&u, &[None, Some(stand_on)], 2, &cfg);
        assert!(e.at_fault, "vessel 1 is a USV");
    }

    #[test]
    fn wilson_intervals_match_hand_computed_values() {
        let close = |a: (f64, f64), b: (f64, f64)| {
            assert!(
                (a.0 - b.0).abs() < 5e-4 && (a.1 - b.1).abs() < 5e-4,
                "{a:?} vs {b:?}"
            );
        };
        close(wilson(8, 10, WILSON_Z).unwrap(), (0.4902, 0.9433));
        close(wilson(0, 10, WILSON_Z).unwrap(), (0.0, 0.2775));
        close(wilson(10, 10, WILSON_Z).unwrap(), (0.7225, 1.0));
        close(wilson(50, 100, WILSON_Z).unwrap(), (0.4038, 0.5962));
        assert_eq!(wilson(0, 0, WILSON_Z), None);
        let p = Proportion::new(8, 10);
        assert_eq!((p.k, p.n, p.rate), (8, 10, Some(0.8)));
        assert!((p.lo.unwrap() - 0.4902).abs() < 5e-4);
        assert_eq!(Proportion::new(0, 0).rate, None);
    }

    fn episode(outcome: Outcome, at_fault: bool, r17: [u32; 3], r8: [u32; 2]) -> UsvEpisode {
        UsvEpisode {
            outcome,
            ticks: 100,
            min_pass_m: Some(20.0),
            encounters: [0, 1, 0, 1, 0, 0, 0],
            compliant: [0, 1, 0, 0, 0, 0, 0],
            rule17_n: r17[0],
            rule17_k: r17[1],
            rule17_excused: r17[2],
            rule8_n: r8[0],
            rule8_k: r8[1],
            at_fault,
            // The vessel collisions came inside the domain first.
            domain_violated: outcome == Outcome::VesselCollision,
            // 100 ticks at 2 m off the route, 5 m at worst; a three-leg route, the
            // successful one complete, the others one leg short.
            xte_sum_m: 200.0,
            xte_max_m: 5.0,
            legs: 3,
            legs_done: if outcome == Outcome::Success { 3 } else { 1 },
            env: 0,
            episode: 0,
        }
    }

    #[test]
    fn tally_merge_carries_the_new_counters() {
        let a = episode(Outcome::Success, false, [2, 1, 1], [1, 1]);
        let b = episode(Outcome::VesselCollision, true, [1, 0, 0], [3, 1]);
        let c = episode(Outcome::VesselCollision, false, [1, 1, 2], [0, 0]);
        let mut left = Tally::default();
        left.add(&a);
        let mut right = Tally::default();
        right.add(&b);
        right.add(&c);
        left.merge(&right);
        let s = left.summary();
        assert_eq!(s.episodes, 3);
        assert_eq!((s.vessel_collisions, s.vessel_collisions_at_fault), (2, 1));
        assert!((s.domain_violation_rate - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.rule17_excused, 3);
        assert_eq!(s.rule17_stand_on_rate, Some(0.5));
        assert_eq!(s.rule8_early_apparent_rate, Some(0.5));
        let p = |k: &str| s.proportions.get(k).copied().unwrap();
        assert_eq!(
            (p("rule17_stand_on_rate").k, p("rule17_stand_on_rate").n),
            (2, 4)
        );
        assert_eq!(
            (
                p("rule8_early_apparent_rate").k,
                p("rule8_early_apparent_rate").n
            ),
            (2, 4)
        );
        assert_eq!((p("success_rate").k, p("success_rate").n), (1, 3));
        assert_eq!((p("leg_progress").k, p("leg_progress").n), (5, 9));
        assert_eq!(s.mean_cross_track_m, Some(2.0));
        assert_eq!(s.mean_max_cross_track_m, Some(5.0));
        assert_eq!(s.routed_episodes, 3);
        assert_eq!((p("collision_rate").k, p("collision_rate").n), (2, 3));
        assert_eq!(
            (
                p("rule14_headon_starboard_rate").k,
                p("rule14_headon_starboard_rate").n
            ),
            (3, 3)
        );
        assert_eq!(p("rule13_overtaking_clearance_rate").rate, None);
        assert_eq!(s.proportions.len(), 11);
        // The same as adding all three to one tally.
        let mut one = Tally::default();
        for e in [a, b, c] {
            one.add(&e);
        }
        assert_eq!(one, left);
        // Older summaries without the new fields still parse.
        let mut v = serde_json::to_value(&s).unwrap();
        let m = v.as_object_mut().unwrap();
        for k in [
            "rule17_stand_on_rate",
            "rule8_early_apparent_rate",
            "rule17_excused",
            "proportions",
            "vessel_collisions_at_fault",
        ] {
            m.remove(k);
        }
        let old: Summary = serde_json::from_value(v).unwrap();
        assert_eq!(old.vessel_collisions_at_fault, 0);
    }
}
