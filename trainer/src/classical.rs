//! Classical collision avoidance baselines that read the `SensorFrame` directly: a
//! velocity-obstacle controller with COLREG-side preference ([`VoPilot`]) and a
//! straight-to-goal controller without any avoidance ([`GoalSeeker`]). Both implement
//! [`Pilot`], so they are evaluated on exactly the learned policy's episodes and metrics.
//!
//! Invariant: a decision is a pure function of the frame and the pilot's own per-slot
//! memory (previous choice, latched encounter roles): no randomness, no allocation after
//! construction, and the candidate set is scanned in a fixed order with strict
//! improvement, so equal inputs give equal actions.
//!
//! # The velocity-obstacle controller
//!
//! Why velocity obstacles (Kuwata et al. 2014, "Safe maritime autonomous navigation with
//! COLREGS, using velocity obstacles") rather than a scenario-based MPC (Johansen et al.
//! 2016): the onboard tracker gives the tracks as relative position and velocity, and the USV
//! reaches a demanded course within a few seconds (20 deg/s turn rate, 7 m turning
//! radius), so a candidate *velocity* held over the horizon predicts its path as well as
//! a simulated trajectory would, and the closest approach of each candidate to each track
//! is then exact and closed-form ([`colreg::cpa`]) instead of sampled. The evaluation of
//! a candidate borrows SB-MPC's structure — a finite set of course and speed choices, one
//! scalar cost with collision, COLREG, grounding, deviation and switching terms — so it is
//! a velocity obstacle with soft, weighted cones rather than a hard feasible/infeasible
//! split (which has no answer when every velocity is blocked in dense traffic).
//!
//! Every tick, for each slot:
//!
//! 1. **Candidates**: courses over ground at the goal bearing plus
//!    `k * 15 deg` (`k = -11..=12`, the full circle), plus the current heading and the
//!    previous choice; each at `{1.0, 0.6, 0.3} x` the cruise speed; and one stop.
//! 2. **Tracks**: each valid track becomes a constant-velocity target (own velocity over
//!    ground plus the track's relative velocity). Its COLREG role is
//!    [`colreg::classify`] with the own ship's *current* motion — the same classifier and
//!    the same moment the episode metrics use — latched per target (targets are associated
//!    across ticks by predicted position) until the target is past (TCPA < 0) or out of
//!    range, so the role does not flicker while the own ship manoeuvres.
//! 3. **Cost of a candidate** (the cheapest is chosen):
//!    * *vessel*: for each track, the relative motion under the candidate, its CPA, and the
//!      smallest normalised [`ShipDomain`] distance `n` near the CPA (the domain turned to
//!      the candidate's course). `risk = max(0, 1 - n / domain_safety)^2`, weighted by the
//!      urgency `1 / (1 + t / urgency_tau_s)` of its time `t`; plus a hard term when the
//!      centre-to-centre DCPA within the horizon is below `hull_clearance_m`;
//!    * *COLREG*: head-on and crossing give-way (Rules 14, 15, 16): a penalty for passing on
//!      the wrong side (the target's line of sight turning clockwise, i.e. the target
//!      passing on the own ship's starboard side or the own ship crossing ahead of it) while
//!      the pass is closer than `colreg_pass_m`, a penalty per radian of port alteration,
//!      and a penalty until the alteration to starboard is readily apparent
//!      (`apparent_turn_rad`; in a crossing a slowdown to `slowdown_ratio` also counts);
//!      overtaking (Rule 13): a penalty when the pass is closer than
//!      `overtaking_clearance_m`; stand-on (Rule 17): a penalty for leaving the course and
//!      speed held when the encounter began, strong enough to outweigh any collision term,
//!      released once the held motion would bring the give-way vessel into the domain
//!      within `stand_on_act_s` (Rule 17(a)(ii), (b)), or when the held course runs short
//!      of water (grounding cost above `stand_on_ground_cost`), or while the own ship must give way
//!      to another target; then port alterations for a target on the port side are
//!      penalised (Rule 17(c));
//!    * *grounding*: the corridor of half-width `corridor_half_width_m` along the
//!      candidate course is intersected with the radar returns (tracked hulls filtered out;
//!      each return widened by half its sector's arc) and the boundary rays; the free length
//!      is compared with `speed * ground_time_s + ground_margin_m`;
//!    * *deviation*: `1 - cos` of the angle to the goal bearing, and the speed deficit;
//!    * *hysteresis*: the change of course and speed from the previous choice.
//! 4. **Demands**: the yaw rate is `heading_gain x` the heading error to the chosen course,
//!    clipped to the action range; the surge is the chosen speed, reduced in turns of more
//!    than 60 deg so the turn is tight.

use crate::eval::{Pilot, PilotInput};
use core::f32::consts::{PI, TAU};
use portpilot_onboard::colreg::{self, Encounter, EncounterParams, VesselKinematics};
use portpilot_onboard::domain::ShipDomain;
use portpilot_protocol::frame::{body_to_world, world_to_body, wrap_pi};
use portpilot_protocol::messages::RADAR_SECTOR_WIDTH;
use portpilot_protocol::route::LOOK_AHEAD_M;
use portpilot_protocol::{
    ACTION_DIM, ActionSpec, BOUNDARY_DIRS, MAX_TRACKS, RADAR_MAX_RANGE_M, RADAR_SECTORS,
    RouteFollower, SensorFrame, TICK_PERIOD_S, Track,
};

/// Course offsets from the goal bearing in the candidate set: every 15 deg around the
/// circle (24). 15 deg is the apparent-alteration threshold, so the smallest offset is
/// already a readily apparent manoeuvre; the full circle lets the controller turn away
/// from land or a vessel on any bearing.
const COURSE_OFFSETS: usize = 24;
/// Spacing of [`COURSE_OFFSETS`], rad.
const COURSE_STEP_RAD: f32 = TAU / COURSE_OFFSETS as f32;
/// Courses per speed: the offsets, the current heading and the previous choice.
const COURSES: usize = COURSE_OFFSETS + 2;
/// Speed levels as fractions of the cruise speed (plus a stop, evaluated once): full,
/// a clear slowdown below the metric's 0.7, and slow ahead for tight water.
const SPEED_FACTORS: [f32; 3] = [1.0, 0.6, 0.3];
/// Offsets before and after the CPA time (s) at which the domain distance is sampled:
/// the domain's smallest normalised distance along a straight relative path lies within a
/// few seconds of the Euclidean CPA for any realistic closing speed (>= 1 m/s moves the
/// target 6 m in 6 s, a third of the domain's fore radius).
const CPA_SAMPLES_S: [f32; 7] = [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0];

/// Thresholds and weights of [`VoPilot`]; every field's unit and default is on its line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoParams {
    /// Preferred speed over ground, m/s. Default 2.0: the simulator's cruise speed, at
    /// which its scripted encounters are real conflicts.
    pub cruise_mps: f32,
    /// Prediction horizon, s. Default 60: 240 m of closing head-on at cruise, beyond the
    /// 200 m radar range, so every sensed conflict is inside it.
    pub horizon_s: f32,
    /// The own ship's domain (fore, aft, port, starboard radii). Default
    /// [`ShipDomain::default`], the domain of the reward and the metrics.
    pub domain: ShipDomain,
    /// COLREG classifier thresholds. Default [`EncounterParams::default`], the metrics'.
    pub encounter: EncounterParams,
    /// Multiple of the domain treated as the comfort zone (dimensionless); risk grows from
    /// zero at `domain_safety` x the domain to one at the centre. Default 1.5: the pass
    /// keeps the target clearly outside the domain, not on its edge.
    pub domain_safety: f32,
    /// Urgency time constant, s: a risk `t` seconds ahead weighs `1 / (1 + t / tau)`.
    /// Default 20 s (40 m at cruise): conflicts a minute away still steer, but the nearest
    /// one dominates.
    pub urgency_tau_s: f32,
    /// Centre-to-centre DCPA below which a candidate counts as a collision course, m.
    /// Default 6: two 1 m hull radii plus 4 m for track noise and turning lag.
    pub hull_clearance_m: f32,
    /// Passes closer than this are subject to the side rules of Rules 14/15, m. Default 50:
    /// 2.5 x the domain's fore radius; farther passes are clear whatever their side.
    pub colreg_pass_m: f32,
    /// Starboard alteration a give-way or head-on vessel aims for, rad, from its course
    /// when the encounter began. Default 20 deg: the metric's apparent 15 deg plus a
    /// margin for heading noise and overshoot.
    pub apparent_turn_rad: f32,
    /// Speed ratio (to the speed at the encounter start) that counts as an apparent
    /// slowdown for a give-way crossing. Default 0.6: below the metric's 0.7.
    pub slowdown_ratio: f32,
    /// Closest distance kept when overtaking (Rule 13), m. Default 12: the metric's 10 m
    /// plus a margin.
    pub overtaking_clearance_m: f32,
    /// A stand-on vessel may act when, holding course and speed, the give-way vessel would
    /// enter the domain within this time, s (Rule 17(a)(ii)). Default 25 s: at 4 m/s of
    /// closing that is 100 m, enough for a 90 deg turn (5 s) and a clear pass; it is
    /// later than the episode metric's release point (TCPA 45 s,
    /// `portpilot_sim::metrics::RELEASE_TCPA_S`), so acting then is compliant.
    pub stand_on_act_s: f32,
    /// Latched roles are dropped when the target is farther than this, m. Default 150.
    pub release_range_m: f32,
    /// Association gate of tracks between ticks, m (predicted position). Default 10:
    /// about 10 standard deviations of the noisiest stage's position noise.
    pub association_gate_m: f32,
    /// Half-width of the corridor checked for grounding along a candidate course, m.
    /// Default 5: hull radius 1 m plus the USV's turning radius at cruise (~6 m) less the
    /// part of the turn already inside the corridor.
    pub corridor_half_width_m: f32,
    /// Look-ahead time of the grounding check, s: the corridor must be free for
    /// `speed * ground_time_s + ground_margin_m`. Default 15 s (30 m at cruise).
    pub ground_time_s: f32,
    /// Free water kept around the vessel and ahead of it, m. Default 8: four hull radii,
    /// about 40 s of the strongest wind drift of a stopped USV (0.2 m/s).
    pub ground_margin_m: f32,
    /// Look-ahead of the near-land check, s: the point the candidate reaches in this time
    /// must be `ground_margin_m` from every return, and the corridor must be free for this
    /// time plus half the margin. Default 4 s (8 m at cruise, one turning circle).
    pub near_time_s: f32,
    /// Heading-error gain of the yaw-rate demand, 1/s. Default 0.6: a 30 deg error asks for
    /// 18 deg/s, close to the USV's 20 deg/s limit, and small errors decay in ~2 s without
    /// overshoot through the low-level controller's lag.
    pub heading_gain: f32,
    /// Weight of the vessel risk (per unit risk x urgency). Default 6.
    pub w_vessel: f32,
    /// Weight of a collision-course candidate (scaled by `1 + urgency`). Default 20.
    pub w_collision: f32,
    /// Weight of passing on the wrong side in head-on and give-way crossings. Default 3.
    pub w_side: f32,
    /// Weight per radian of port alteration when giving way (and, for a stand-on vessel
    /// that acts, for a target on its port side). Default 2.
    pub w_port: f32,
    /// Weight of a not-yet-apparent starboard alteration when giving way. Default 1.
    pub w_apparent: f32,
    /// Weight of leaving the held course or speed as the stand-on vessel (each saturates
    /// at its tolerance). Default 50: more than the worst collision term (`w_collision x 2
    /// + w_vessel`), so a stand-on vessel keeps its course and speed until it may act.
    pub w_stand_on: f32,
    /// Course change at which the stand-on penalty saturates, rad. Default 5 deg: well
    /// below an apparent alteration, so the held course reads as kept to the other vessel.
    pub stand_on_course_tol_rad: f32,
    /// Speed change at which the stand-on penalty saturates, m/s. Default 0.3.
    pub stand_on_speed_tol_mps: f32,
    /// A stand-on vessel may also act when the grounding cost of its held course and speed
    /// exceeds this. Default 0.25 (dimensionless): the corridor ahead is about a quarter
    /// shorter than the look-ahead asks (`w_ground x 0.25^2`), well before the hard term.
    pub stand_on_ground_cost: f32,
    /// Weight of a blocked corridor (per unit of squared shortfall). Default 4.
    pub w_ground: f32,
    /// Weight of a corridor shorter than the stopping distance. Default 20.
    pub w_ground_hard: f32,
    /// Weight of the course deviation from the goal bearing (`1 - cos`). Default 1.
    pub w_course: f32,
    /// Weight of the speed deficit (fraction of cruise). Default 0.6: stopping costs
    /// about as much as a 65 deg detour.
    pub w_speed: f32,
    /// Weight of changing the previous choice (course per pi rad, speed per cruise).
    /// Default 0.3: a new course must be clearly better to be taken (no chattering).
    pub w_hysteresis: f32,
    /// Look-ahead of the line-of-sight guidance along the active leg, m: the course
    /// preferred is the bearing of the route's point this far beyond the vessel's
    /// projection on the leg (`RouteFollower::look_ahead`), so the vessel comes back to
    /// its leg after keeping clear. 0 steers for the leg's end. Default
    /// `route::LOOK_AHEAD_M` (40 m).
    pub look_ahead_m: f32,
}

impl Default for VoParams {
    fn default() -> Self {
        Self {
            cruise_mps: 2.0,
            horizon_s: 60.0,
            domain: ShipDomain::default(),
            encounter: EncounterParams::default(),
            domain_safety: 1.5,
            urgency_tau_s: 20.0,
            hull_clearance_m: 6.0,
            colreg_pass_m: 50.0,
            apparent_turn_rad: 20.0_f32.to_radians(),
            slowdown_ratio: 0.6,
            overtaking_clearance_m: 12.0,
            stand_on_act_s: 25.0,
            release_range_m: 150.0,
            association_gate_m: 10.0,
            corridor_half_width_m: 5.0,
            ground_time_s: 15.0,
            ground_margin_m: 8.0,
            near_time_s: 4.0,
            heading_gain: 0.6,
            w_vessel: 6.0,
            w_collision: 20.0,
            w_side: 3.0,
            w_port: 2.0,
            w_apparent: 1.0,
            w_stand_on: 50.0,
            stand_on_course_tol_rad: 5.0_f32.to_radians(),
            stand_on_speed_tol_mps: 0.3,
            stand_on_ground_cost: 0.25,
            w_ground: 4.0,
            w_ground_hard: 20.0,
            w_course: 1.0,
            w_speed: 0.6,
            w_hysteresis: 0.3,
            look_ahead_m: LOOK_AHEAD_M,
        }
    }
}

/// A COLREG role held towards one target, with the own motion when it began.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Latched {
    /// Target position, world, m.
    x: f32,
    /// Target position, world, m.
    y: f32,
    /// Target velocity, world, m/s.
    vx: f32,
    /// Target velocity, world, m/s.
    vy: f32,
    /// The role; `Encounter::None` for a tracked target without one.
    role: Encounter,
    /// Own course over ground when the role began, rad.
    course0: f32,
    /// Own speed over ground when the role began, m/s.
    speed0: f32,
    /// Whether this slot holds a target.
    used: bool,
}

/// What one slot remembers between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Memory {
    /// The previous choice `(course, speed)`, if any this episode.
    prev: Option<(f32, f32)>,
    /// The targets seen last tick, with their roles.
    targets: [Latched; MAX_TRACKS],
}

/// The controller's choice for one slot at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Chosen course over ground, rad, counter-clockwise from east.
    pub course: f32,
    /// Chosen speed, m/s.
    pub speed: f32,
    /// Yaw-rate demand, rad/s (negative: to starboard).
    pub yaw_rate: f32,
    /// Surge demand, m/s.
    pub surge: f32,
    /// Cost of the choice (dimensionless).
    pub cost: f32,
    /// The role held towards each track slot of the frame (`Encounter::None` if none).
    pub roles: [Encounter; MAX_TRACKS],
    /// Grounding cost of holding the goal bearing at cruise speed: positive when land,
    /// the map edge or an obstacle lies in that corridor within the look-ahead.
    pub goal_ground_cost: f32,
}

/// One track prepared for candidate evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Target {
    /// Position relative to own, world axes, m.
    dx: f32,
    /// Position relative to own, world axes, m.
    dy: f32,
    /// Velocity over ground, world, m/s.
    vx: f32,
    /// Velocity over ground, world, m/s.
    vy: f32,
    role: Encounter,
    course0: f32,
    speed0: f32,
    /// Stand-on vessel allowed to act (Rule 17(a)(ii)).
    may_act: bool,
    /// Target on own's port side (relative y > 0 in the body frame).
    on_port: bool,
    used: bool,
}

/// How one candidate velocity meets one target.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Meeting {
    /// Smallest normalised domain distance near the CPA (dimensionless).
    n_min: f32,
    /// Time of `n_min`, s.
    t_min: f32,
    /// Centre distance at the CPA clamped to `[0, horizon]`, m.
    dcpa: f32,
    /// Unclamped TCPA, s.
    tcpa: f32,
    /// Whether the line of sight turns counter-clockwise (the target passes on the own
    /// ship's port side: the COLREG-preferred side in head-on and give-way crossings).
    ccw: bool,
}

/// The velocity-obstacle controller with COLREG-side preference (see the module docs).
pub struct VoPilot {
    params: VoParams,
    spec: ActionSpec,
    memory: Vec<Memory>,
}

impl VoPilot {
    /// A controller for `agents` slots, writing actions scaled by `spec`.
    pub fn new(params: VoParams, spec: ActionSpec, agents: usize) -> Self {
        Self {
            params,
            spec,
            memory: vec![Memory::default(); agents],
        }
    }

    /// The controller's parameters.
    pub fn params(&self) -> &VoParams {
        &self.params
    }

    /// Decides for slot `agent` from its frame and updates the slot's memory (a slot out
    /// of range decides without memory).
    pub fn decide(
        &mut self,
        agent: usize,
        frame: &SensorFrame,
        route: &RouteFollower,
        tracks: &[Track; MAX_TRACKS],
    ) -> Decision {
        let mut scratch = Memory::default();
        let mem = self.memory.get_mut(agent).unwrap_or(&mut scratch);
        decide(&self.params, &self.spec, frame, route, tracks, mem)
    }

    /// The normalised action of every slot for its frame, route and tracks in `input`,
    /// written to `actions [slots, ACTION_DIM]`, and in `clear [slots]` whether the goal
    /// bearing was clear of land and obstacles (zero [`Decision::goal_ground_cost`]); a
    /// slot whose `first` is set forgets its memory first. The slots are split into
    /// `threads` contiguous parts decided on scoped threads; a decision reads only its own
    /// frame and slot memory, so every split gives the same result.
    pub fn act_split(
        &mut self,
        input: &PilotInput<'_>,
        first: &[bool],
        actions: &mut [f32],
        clear: &mut [bool],
        threads: usize,
    ) {
        let (frames, routes, tracks) = (input.frames, input.routes, input.tracks);
        let n = self
            .memory
            .len()
            .min(frames.len())
            .min(tracks.len())
            .min(routes.len());
        let part = n.div_ceil(threads.max(1)).max(1);
        let (params, spec) = (&self.params, &self.spec);
        let work = |mem: &mut [Memory],
                    frames: &[SensorFrame],
                    routes: &[RouteFollower],
                    tracks: &[[Track; MAX_TRACKS]],
                    first: &[bool],
                    out: &mut [f32],
                    clear: &mut [bool]| {
            let slots = mem
                .iter_mut()
                .zip(out.chunks_exact_mut(ACTION_DIM))
                .zip(clear);
            for (k, ((m, out), clear)) in slots.enumerate() {
                if first.get(k).copied().unwrap_or(false) {
                    *m = Memory::default();
                }
                let (Some(f), Some(r), Some(t)) = (frames.get(k), routes.get(k), tracks.get(k))
                else {
                    continue;
                };
                let d = decide(params, spec, f, r, t, m);
                out.copy_from_slice(&spec.from_demands(d.yaw_rate, d.surge));
                *clear = d.goal_ground_cost <= 0.0;
            }
        };
        std::thread::scope(|sc| {
            let mut parts = self
                .memory
                .get_mut(..n)
                .unwrap_or_default()
                .chunks_mut(part)
                .zip(frames.chunks(part))
                .zip(routes.chunks(part))
                .zip(tracks.chunks(part))
                .zip(first.chunks(part))
                .zip(actions.chunks_mut(part * ACTION_DIM))
                .zip(clear.chunks_mut(part));
            let own = parts.next();
            for ((((((m, f), r), t), fi), out), cl) in parts {
                sc.spawn(move || work(m, f, r, t, fi, out, cl));
            }
            if let Some(((((((m, f), r), t), fi), out), cl)) = own {
                work(m, f, r, t, fi, out, cl);
            }
        });
    }
}

impl Pilot for VoPilot {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, agent: usize) {
        if let Some(m) = self.memory.get_mut(agent) {
            *m = Memory::default();
        }
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        for (a, (((frame, route), tracks), out)) in input
            .frames
            .iter()
            .zip(input.routes)
            .zip(input.tracks)
            .zip(actions.chunks_exact_mut(ACTION_DIM))
            .enumerate()
        {
            let d = self.decide(a, frame, route, tracks);
            out.copy_from_slice(&self.spec.from_demands(d.yaw_rate, d.surge));
        }
    }
}

/// Own velocity over ground (world), speed and course of a frame.
fn own_motion(frame: &SensorFrame) -> (f32, f32, f32, f32) {
    let o = &frame.own;
    let (vx, vy) = body_to_world(o.u, o.v, o.psi);
    let speed = vx.hypot(vy);
    let course = if speed > 0.2 { vy.atan2(vx) } else { o.psi };
    (vx, vy, speed, course)
}

/// Yaw-rate and surge demands that steer towards `course` at `speed`.
fn steer(p: &VoParams, spec: &ActionSpec, psi: f32, course: f32, speed: f32) -> (f32, f32) {
    let err = wrap_pi(course - psi);
    let yaw = (p.heading_gain * err).clamp(-spec.yaw_rate_max, spec.yaw_rate_max);
    // Turning through more than 60 deg: slow to tighten the turn (full speed up to 60 deg,
    // half at 90 deg, a third from 120 deg).
    let k = (err.cos() + 0.5).clamp(1.0 / 3.0, 1.0);
    (
        yaw,
        (speed * k).clamp(spec.surge_min.max(0.0), spec.surge_max),
    )
}

/// How a candidate own velocity `(cvx, cvy)` with heading `course` meets target `t`.
fn meet(p: &VoParams, t: &Target, course: f32, cvx: f32, cvy: f32) -> Meeting {
    let (rvx, rvy) = (t.vx - cvx, t.vy - cvy);
    let c = colreg::cpa(t.dx, t.dy, rvx, rvy);
    let t_star = c.tcpa_s.clamp(0.0, p.horizon_s);
    let (ex, ey) = (t.dx + rvx * t_star, t.dy + rvy * t_star);
    let dcpa = ex.hypot(ey);
    let mut n_min = f32::INFINITY;
    let mut t_min = t_star;
    // Skip the sampling when the pass is far outside the comfort zone.
    if dcpa < p.domain.max_radius() * p.domain_safety + 10.0 {
        for dt in CPA_SAMPLES_S {
            let s = (t_star + dt).clamp(0.5, p.horizon_s);
            let (bx, by) = world_to_body(t.dx + rvx * s, t.dy + rvy * s, course);
            let n = p.domain.normalized_distance(bx, by);
            if n < n_min {
                n_min = n;
                t_min = s;
            }
        }
    }
    Meeting {
        n_min,
        t_min,
        dcpa,
        tcpa: c.tcpa_s,
        ccw: t.dx * rvy - t.dy * rvx > 0.0,
    }
}

/// Urgency weight of a time `t` ahead.
#[inline]
fn urgency(p: &VoParams, t: f32) -> f32 {
    1.0 / (1.0 + t.max(0.0) / p.urgency_tau_s)
}

/// Vessel and COLREG cost of one candidate.
/// `give_way`: the own ship must manoeuvre for some target, which overrides its stand-on
/// duty to the others (it cannot both keep course and keep out of the way).
fn vessel_cost(
    p: &VoParams,
    targets: &[Target; MAX_TRACKS],
    give_way: bool,
    course: f32,
    speed: f32,
) -> f32 {
    let (s, c) = course.sin_cos();
    let (cvx, cvy) = (speed * c, speed * s);
    let mut cost = 0.0;
    for t in targets.iter().filter(|t| t.used) {
        let m = meet(p, t, course, cvx, cvy);
        let u = urgency(p, m.t_min);
        let risk = (1.0 - m.n_min / p.domain_safety).max(0.0);
        cost += p.w_vessel * risk * risk * u;
        if m.dcpa < p.hull_clearance_m && m.tcpa >= 0.0 && m.tcpa <= p.horizon_s {
            cost += p.w_collision * (1.0 + urgency(p, m.tcpa));
        }
        let closing = m.tcpa > 0.0;
        // Alteration from the course held when the encounter began: + port, - starboard.
        let alter = wrap_pi(course - t.course0);
        match t.role {
            Encounter::HeadOn | Encounter::CrossingGiveWay => {
                if closing && !m.ccw && m.dcpa < p.colreg_pass_m {
                    cost += p.w_side * (1.0 - m.dcpa / p.colreg_pass_m);
                }
                cost += p.w_port * alter.max(0.0);
                let turned = (-alter / p.apparent_turn_rad).clamp(0.0, 1.0);
                let slowed =
                    t.role == Encounter::CrossingGiveWay && speed <= p.slowdown_ratio * t.speed0;
                if !slowed {
                    cost += p.w_apparent * (1.0 - turned);
                }
            }
            Encounter::Overtaking => {
                if closing && m.dcpa < p.overtaking_clearance_m {
                    cost += p.w_side * (1.0 - m.dcpa / p.overtaking_clearance_m);
                }
            }
            Encounter::CrossingStandOn | Encounter::OvertakenBy => {
                if t.may_act {
                    if t.on_port {
                        cost += p.w_port * alter.max(0.0);
                    }
                } else if !give_way {
                    let dc = (alter.abs() / p.stand_on_course_tol_rad).min(1.0);
                    let dv = ((speed - t.speed0).abs() / p.stand_on_speed_tol_mps).min(1.0);
                    cost += p.w_stand_on * (dc + dv);
                }
            }
            Encounter::Parallel | Encounter::None => {}
        }
    }
    cost
}

/// Obstacle returns in the body frame: `(bx, by, extra_half_width)`.
type Returns = [(f32, f32, f32); RADAR_SECTORS + BOUNDARY_DIRS];

/// The radar and boundary returns of a frame, with returns from tracked hulls removed
/// (vessels are handled by their tracks, with their motion).
fn obstacle_returns(frame: &SensorFrame, frame_tracks: &[Track; MAX_TRACKS]) -> (Returns, usize) {
    let psi = frame.own.psi;
    let mut out = [(0.0f32, 0.0f32, 0.0f32); RADAR_SECTORS + BOUNDARY_DIRS];
    let mut n = 0;
    let mut tracks = [(0.0f32, 0.0f32); MAX_TRACKS];
    let mut nt = 0;
    for t in frame_tracks.iter().filter(|t| t.valid) {
        if let Some(slot) = tracks.get_mut(nt) {
            *slot = world_to_body(t.dx, t.dy, psi);
            nt += 1;
        }
    }
    for (j, &r) in frame.radar.iter().enumerate() {
        if r >= RADAR_MAX_RANGE_M {
            continue;
        }
        // Sector j is centred j sectors clockwise from the bow.
        let a = -(j as f32) * RADAR_SECTOR_WIDTH;
        let (s, c) = a.sin_cos();
        let (bx, by) = (r * c, r * s);
        // A hull return lies on the hull's near edge, within half a sector of its centre.
        let gate = 3.0 + 0.1 * r;
        let hull = tracks
            .iter()
            .take(nt)
            .any(|&(tx, ty)| (tx - bx).hypot(ty - by) < gate);
        if hull {
            continue;
        }
        if let Some(slot) = out.get_mut(n) {
            *slot = (bx, by, r * (0.5 * RADAR_SECTOR_WIDTH).sin());
            n += 1;
        }
    }
    for (j, &r) in frame.boundary.iter().enumerate() {
        if r >= portpilot_protocol::messages::BOUNDARY_MAX_RANGE_M {
            continue;
        }
        let a = -(j as f32) * TAU / BOUNDARY_DIRS as f32;
        let (s, c) = a.sin_cos();
        if let Some(slot) = out.get_mut(n) {
            *slot = (r * c, r * s, 0.0);
            n += 1;
        }
    }
    (out, n)
}

/// Free length of the corridor along body angle `a` (rad, counter-clockwise from the bow).
fn corridor_clearance(p: &VoParams, returns: &Returns, n: usize, a: f32) -> f32 {
    let (s, c) = a.sin_cos();
    let mut free = RADAR_MAX_RANGE_M;
    for &(bx, by, extra) in returns.iter().take(n) {
        let along = bx * c + by * s;
        let lateral = (by * c - bx * s).abs();
        if along > 0.0 && lateral < p.corridor_half_width_m + extra {
            free = free.min(along.max(0.0));
        }
    }
    free
}

/// Grounding cost of moving along body angle `a` at `speed`: the corridor ahead, and the
/// distance to the nearest return from where the candidate puts the vessel
/// `near_time_s` from now (a stopped vessel drifts; one moving away gains room).
fn ground_cost(p: &VoParams, returns: &Returns, n: usize, a: f32, speed: f32) -> f32 {
    let (s, c) = a.sin_cos();
    let (px, py) = (speed * p.near_time_s * c, speed * p.near_time_s * s);
    let near = returns
        .iter()
        .take(n)
        .map(|&(bx, by, _)| (bx - px).hypot(by - py))
        .fold(RADAR_MAX_RANGE_M, f32::min);
    let close = (1.0 - near / p.ground_margin_m).max(0.0);
    let mut cost = p.w_ground_hard * close * close;
    if speed > 0.0 {
        let free = corridor_clearance(p, returns, n, a);
        let need = speed * p.ground_time_s + p.ground_margin_m;
        let short = (1.0 - free / need).max(0.0);
        cost += p.w_ground * short * short;
        if free < speed * p.near_time_s + 0.5 * p.ground_margin_m {
            cost += p.w_ground_hard;
        }
    }
    cost
}

/// The tracks of a frame as targets with latched roles; refreshes `mem.targets`.
fn prepare_targets(
    p: &VoParams,
    frame: &SensorFrame,
    tracks: &[Track; MAX_TRACKS],
    mem: &mut Memory,
    own: (f32, f32, f32, f32),
) -> [Target; MAX_TRACKS] {
    let (ovx, ovy, speed, course) = own;
    let (ox, oy, psi) = (frame.own.x, frame.own.y, frame.own.psi);
    let me = VesselKinematics::new(ox, oy, course, speed);
    let mut targets = [Target::default(); MAX_TRACKS];
    let mut next = [Latched::default(); MAX_TRACKS];
    for ((slot, latched), tr) in targets.iter_mut().zip(next.iter_mut()).zip(*tracks) {
        if !tr.valid {
            continue;
        }
        let Track {
            dx, dy, dvx, dvy, ..
        } = tr;
        let (vx, vy) = (ovx + dvx, ovy + dvy);
        let (x, y) = (ox + dx, oy + dy);
        let other = VesselKinematics::from_velocity(x, y, vx, vy);
        let now = colreg::classify(&me, &other, &p.encounter);
        // The same target last tick: the nearest predicted position inside the gate.
        let dt = TICK_PERIOD_S;
        let prev = mem
            .targets
            .iter()
            .filter(|l| l.used)
            .map(|l| ((l.x + l.vx * dt - x).hypot(l.y + l.vy * dt - y), l))
            .filter(|(d, _)| *d < p.association_gate_m)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, l)| *l);
        let range = dx.hypot(dy);
        let past = colreg::cpa(dx, dy, dvx, dvy).tcpa_s < 0.0 && range > p.encounter.dcpa_risk_m;
        let (role, course0, speed0) = match prev {
            Some(l) if l.role != Encounter::None && !past && range < p.release_range_m => {
                (l.role, l.course0, l.speed0)
            }
            _ if now != Encounter::None => (now, course, speed),
            _ => (Encounter::None, course, speed),
        };
        *latched = Latched {
            x,
            y,
            vx,
            vy,
            role,
            course0,
            speed0,
            used: true,
        };
        let (_, by) = world_to_body(dx, dy, psi);
        *slot = Target {
            dx,
            dy,
            vx,
            vy,
            role,
            course0,
            speed0,
            may_act: false,
            on_port: by > 0.0,
            used: true,
        };
        if matches!(role, Encounter::CrossingStandOn | Encounter::OvertakenBy) {
            // Rule 17(a)(ii): act once holding on would bring the give-way vessel into the
            // domain soon, i.e. it is not (or not enough) keeping out of the way.
            let (s, c) = course0.sin_cos();
            let m = meet(p, slot, course0, speed0 * c, speed0 * s);
            slot.may_act = m.n_min < 1.0 && m.t_min < p.stand_on_act_s;
        }
    }
    mem.targets = next;
    targets
}

/// One decision of the velocity-obstacle controller (see the module docs).
fn decide(
    p: &VoParams,
    spec: &ActionSpec,
    frame: &SensorFrame,
    route: &RouteFollower,
    tracks: &[Track; MAX_TRACKS],
    mem: &mut Memory,
) -> Decision {
    let own = own_motion(frame);
    let psi = frame.own.psi;
    // The "goal" is the route's line-of-sight point: back to the leg, then along it.
    let aim = route.look_ahead(frame.own.x, frame.own.y, p.look_ahead_m);
    let (gx, gy) = (aim.x - frame.own.x, aim.y - frame.own.y);
    let goal_course = gy.atan2(gx);
    let mut targets = prepare_targets(p, frame, tracks, mem, own);
    let (returns, n_ret) = obstacle_returns(frame, tracks);
    // Holding on into shoal water is no duty (Rule 2): a stand-on vessel whose held
    // course runs short of water may act.
    for t in targets.iter_mut().filter(|t| t.used && !t.may_act) {
        if matches!(t.role, Encounter::CrossingStandOn | Encounter::OvertakenBy) {
            let body = wrap_pi(t.course0 - psi);
            t.may_act = ground_cost(p, &returns, n_ret, body, t.speed0) > p.stand_on_ground_cost;
        }
    }
    let give_way = targets
        .iter()
        .any(|t| t.used && t.role.own_must_manoeuvre());
    let cruise = p.cruise_mps.min(spec.surge_max);
    let mut best = (f32::INFINITY, psi, 0.0f32);
    let prev = mem.prev;
    let mut consider = |course: f32, speed: f32| {
        let body = wrap_pi(course - psi);
        let mut cost = p.w_course * (1.0 - wrap_pi(course - goal_course).cos())
            + p.w_speed * (1.0 - speed / cruise.max(0.1))
            + ground_cost(p, &returns, n_ret, body, speed)
            + vessel_cost(p, &targets, give_way, course, speed);
        if let Some((pc, ps)) = prev {
            cost += p.w_hysteresis
                * (wrap_pi(course - pc).abs() / PI + (speed - ps).abs() / cruise.max(0.1));
        }
        if cost < best.0 {
            best = (cost, course, speed);
        }
    };
    for &f in &SPEED_FACTORS {
        let speed = f * cruise;
        for k in 0..COURSES {
            let course = match k {
                k if k < COURSE_OFFSETS => {
                    wrap_pi(goal_course + (k as f32 - 11.0) * COURSE_STEP_RAD)
                }
                k if k == COURSE_OFFSETS => psi,
                _ => prev.map_or(goal_course, |(c, _)| c),
            };
            consider(course, speed);
        }
    }
    consider(psi, 0.0);
    let (cost, course, speed) = best;
    let goal_ground_cost = ground_cost(p, &returns, n_ret, wrap_pi(goal_course - psi), cruise);
    mem.prev = Some((course, speed));
    let (yaw_rate, surge) = steer(p, spec, psi, course, speed);
    let mut roles = [Encounter::None; MAX_TRACKS];
    for (r, t) in roles.iter_mut().zip(&targets) {
        *r = t.role;
    }
    Decision {
        course,
        speed,
        yaw_rate,
        surge,
        cost,
        roles,
        goal_ground_cost,
    }
}

/// Heads straight for the goal at cruise speed and avoids nothing: the reference that
/// shows how much of a stage's difficulty is avoidance at all.
pub struct GoalSeeker {
    params: VoParams,
    spec: ActionSpec,
}

impl GoalSeeker {
    /// A goal seeker steering with `params.heading_gain` at `params.cruise_mps`.
    pub fn new(params: VoParams, spec: ActionSpec) -> Self {
        Self { params, spec }
    }
}

impl Pilot for GoalSeeker {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, _agent: usize) {}

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        for ((frame, route), out) in input
            .frames
            .iter()
            .zip(input.routes)
            .zip(actions.chunks_exact_mut(ACTION_DIM))
        {
            let aim = route.look_ahead(frame.own.x, frame.own.y, LOOK_AHEAD_M);
            let (gx, gy) = (aim.x - frame.own.x, aim.y - frame.own.y);
            let cruise = self.params.cruise_mps.min(self.spec.surge_max);
            let (yaw, surge) = steer(
                &self.params,
                &self.spec,
                frame.own.psi,
                gy.atan2(gx),
                cruise,
            );
            out.copy_from_slice(&self.spec.from_demands(yaw, surge));
        }
    }
}

/// The classical controllers by command-line name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// [`VoPilot`] with default parameters (`vo`).
    Vo,
    /// [`GoalSeeker`] (`straight`).
    Straight,
}

impl Controller {
    /// The controller named `name` (`vo`, `straight`).
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "vo" => Some(Self::Vo),
            "straight" => Some(Self::Straight),
            _ => None,
        }
    }

    /// Every accepted name.
    pub const NAMES: [&'static str; 2] = ["vo", "straight"];
}
