//! The safety shield: predicts where a candidate command takes the own ship over a short
//! horizon, checks the prediction against the tracked vessels' ship domains and the
//! radar/boundary obstacle map, and replaces an unsafe policy command with the
//! least-deviating safe one from a fixed, COLREG-ordered candidate set. Invariant: fixed
//! sizes only (no allocation), no panics, deterministic (the same frame and demands give
//! the same decision, bit for bit).
//!
//! # Prediction (all in the own ship's body frame *at the frame's time*, held fixed)
//!
//! **Own ship**: a first-order response to the clamped demands — yaw rate and surge
//! approach their demands with time constants `yaw_time_constant_s` and
//! `surge_time_constant_s`, sway decays with `sway_time_constant_s` — integrated exactly
//! for the rates and with the mid-step heading for the position, every `step_s` for
//! `horizon_s` (default 20 steps of 1 s). Demands are clamped to the actuator limits
//! `max_yaw_rate`, `±max_surge`.
//!
//! **Targets**: each valid track of the onboard tracker moves at constant velocity (its
//! relative velocity plus the own ship's, i.e. over ground). Its position uncertainty is
//! the tracker's estimate at the frame's time (already grown over the track's age) plus
//! a margin, and grows with the prediction time `t` at the larger of the tracker's
//! velocity uncertainty and a floor: `sigma = pos_sigma_m + track.pos_sigma_m +
//! max(vel_sigma_m_s, track.vel_sigma_m_s) * t`; every domain radius involved is
//! inflated by `sigma`.
//!
//! # Checks, as normalised distances (`>= 1` is safe)
//!
//! * **Vessel**: at each step, the smaller of (a) the own ship's normalised distance in
//!   the target's ship domain (`target_domain`, oriented along the target's course; a
//!   target slower than `slow_target_speed` has no meaningful course and gets a circle of
//!   `slow_target_radius_m`) and (b) the target's normalised distance in the own ship's
//!   domain (`own_domain`, along the predicted heading).
//! * **Land**: the frame's radar sectors and boundary rays form a polar obstacle map
//!   around the present position: sector `s` is free up to `min(radar[s], boundary[ray])`
//!   (the boundary ray nearest the sector's bearing; a reading at its sensor's maximum
//!   range is "nothing there"). A predicted position at range `rho` in sector `s` has
//!   clearance `(obstacle[s] - rho) / land_margin_m`. Radar returns explained by a track
//!   (in the track's angular extent and not nearer than its range minus
//!   `track_mask_m`) are removed first: moving vessels are judged by their domains, not
//!   as fixed rocks; the boundary rays still bound those sectors.
//!
//!   The radial clearance knows how far each bearing is free, not how close a path
//!   passes beside a wall (a path along a quay stays in the quay-free sector ahead), so
//!   the returns are also joined into an **outline**: a straight segment between the
//!   obstacle points of every two adjacent sectors that both have one (a lone return is
//!   a point), at each sector's centre bearing. A predicted position's clearance is also
//!   its distance to the nearest outline segment over `land_margin_m`. This is what
//!   keeps a vessel sliding along a quay, or turning beside a buoy it is about to
//!   touch, off them: their returns are beside the path, not on it.
//!
//! # Choice
//!
//! The policy's command passes unchanged when both checks hold over the whole horizon.
//! Otherwise the candidates — yaw rate in `{policy} ∪ yaw_alternatives` times surge in
//! `{policy} ∪ surge_factors * policy` — are tried in order of
//! `cost = |Δr| / max_yaw_rate + speed_weight * |Δu| / max_surge
//!  + port_turn_penalty * [turns further to port than the policy]`, ties broken by their
//! place in the set (starboard alternatives first). Defaults make a moderate starboard
//! alteration or halving the speed cheaper than any port alteration, as Rules 8, 14, 15
//! and 17 ask of a give-way vessel. The first safe candidate wins; if none is safe, the
//! candidate with the largest worst-case normalised distance (vessel and land together)
//! is the minimum-risk command, reported with [`Reasons::SHIELD_NO_SAFE`]; near-ties
//! ([`TIE_MARGIN`]) go to the slower, then the more starboard candidate, so a vessel
//! with nowhere to go stops and turns to starboard. The reasons
//! always say what was wrong with the policy's command: [`Reasons::SHIELD_VESSEL`],
//! [`Reasons::SHIELD_LAND`].

use crate::domain::ShipDomain;
use portpilot_protocol::Reasons;
use portpilot_protocol::frame::fast_atan2;
use portpilot_protocol::frame::{world_to_body, wrap_2pi};
use portpilot_protocol::messages::{
    BOUNDARY_DIRS, BOUNDARY_MAX_RANGE_M, MAX_TRACKS, RADAR_MAX_RANGE_M, RADAR_SECTOR_WIDTH,
    RADAR_SECTORS, SensorFrame, Track, radar_sector_of,
};

/// Largest number of prediction steps (`horizon_s / step_s`).
pub const MAX_STEPS: usize = 64;

/// Yaw-rate alternatives to the policy's yaw rate.
pub const YAW_ALTERNATIVES: usize = 6;

/// Surge alternatives to the policy's surge (as factors of it).
pub const SURGE_ALTERNATIVES: usize = 2;

/// Margins this close (normalised) are a tie in the minimum-risk ranking, which then
/// prefers the slower, then the more starboard command (Rules 8(e), 14, 15).
pub const TIE_MARGIN: f32 = 1e-3;

/// Early-exit floor of a safe-or-not evaluation: just below the safety threshold 1.
const SAFE_FLOOR: f32 = 1.0 - f32::EPSILON;

/// Candidates, the policy's own command included.
pub const CANDIDATES: usize = (1 + YAW_ALTERNATIVES) * (1 + SURGE_ALTERNATIVES);

/// Shield parameters. Defaults suit a ~2 m USV at harbour speeds (~2 m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldConfig {
    /// Prediction horizon, s. Default 20 s: 80 m of closing at 4 m/s (two cruising
    /// USVs head-on), time for a starboard alteration to open a domain-sized gap.
    pub horizon_s: f32,
    /// Prediction step, s. Default 1 s (at most 0.35 rad of heading change per step).
    pub step_s: f32,
    /// Yaw-rate response time constant, s. Default 1 s (the simulated Otter reaches
    /// 90 % of a yaw-rate step in ~0.85 s; 1 s is slightly pessimistic).
    pub yaw_time_constant_s: f32,
    /// Surge response time constant, s. Default 1 s.
    pub surge_time_constant_s: f32,
    /// Sway decay time constant, s. Default 1 s.
    pub sway_time_constant_s: f32,
    /// Actuator limit on the yaw-rate demand, rad/s. Default 0.35 (the action limit).
    pub max_yaw_rate: f32,
    /// Actuator limit on |surge demand|, m/s. Default 2.5 (the action limit).
    pub max_surge: f32,
    /// The own ship's domain. Default [`ShipDomain::default`].
    pub own_domain: ShipDomain,
    /// The domain assumed for every target. Default [`ShipDomain::default`].
    pub target_domain: ShipDomain,
    /// Below this speed over ground a target's course is unknown, m/s. Default 0.3.
    pub slow_target_speed: f32,
    /// Radius of a slow target's circular domain, m. Default 12 m (about the mean of the
    /// default domain's four radii).
    pub slow_target_radius_m: f32,
    /// Position margin added to every track's own position uncertainty, m. Default 1 m.
    pub pos_sigma_m: f32,
    /// Least growth of the position uncertainty per second of prediction, m/s (the
    /// track's velocity uncertainty when larger). Default 0.2 m/s.
    pub vel_sigma_m_s: f32,
    /// Clearance kept from land and obstacles, m. Default 3 m (1.5 hull lengths).
    pub land_margin_m: f32,
    /// A radar return not nearer than a track's range minus this, inside its angular
    /// extent (this radius around it), is the track, m. Default 4 m.
    pub track_mask_m: f32,
    /// Yaw-rate alternatives, rad/s (negative = starboard), in tie-break order.
    /// Default `[-0.1, -0.2, -0.35, 0.1, 0.2, 0.35]`.
    pub yaw_alternatives: [f32; YAW_ALTERNATIVES],
    /// Surge alternatives as factors of the policy's surge, in tie-break order.
    /// Default `[0.5, 0.0]`.
    pub surge_factors: [f32; SURGE_ALTERNATIVES],
    /// Weight of a surge change against a yaw change of the same fraction of its limit.
    /// Default 0.7: slowing down is cheaper than turning by the same fraction.
    pub speed_weight: f32,
    /// Extra cost of turning further to port than the policy. Default 0.5.
    pub port_turn_penalty: f32,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self {
            horizon_s: 20.0,
            step_s: 1.0,
            yaw_time_constant_s: 1.0,
            surge_time_constant_s: 1.0,
            sway_time_constant_s: 1.0,
            max_yaw_rate: 0.35,
            max_surge: 2.5,
            own_domain: ShipDomain::default(),
            target_domain: ShipDomain::default(),
            slow_target_speed: 0.3,
            slow_target_radius_m: 12.0,
            pos_sigma_m: 1.0,
            vel_sigma_m_s: 0.2,
            land_margin_m: 3.0,
            track_mask_m: 4.0,
            yaw_alternatives: [-0.1, -0.2, -0.35, 0.1, 0.2, 0.35],
            surge_factors: [0.5, 0.0],
            speed_weight: 0.7,
            port_turn_penalty: 0.5,
        }
    }
}

impl ShieldConfig {
    /// Prediction steps (`horizon_s / step_s`, rounded).
    pub fn steps(&self) -> usize {
        (self.horizon_s / self.step_s).round() as usize
    }

    /// The first unusable parameter, if any.
    pub fn check(&self) -> Result<(), &'static str> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if !(pos(self.horizon_s) && pos(self.step_s)) {
            return Err("shield.horizon_s and shield.step_s must be positive");
        }
        let n = self.horizon_s / self.step_s;
        if !(n >= 1.0 && n.round() as usize <= MAX_STEPS) {
            return Err("shield.horizon_s / shield.step_s must be in 1..=MAX_STEPS");
        }
        if !(pos(self.yaw_time_constant_s)
            && pos(self.surge_time_constant_s)
            && pos(self.sway_time_constant_s))
        {
            return Err("shield time constants must be positive");
        }
        if !(pos(self.max_yaw_rate) && pos(self.max_surge)) {
            return Err("shield.max_yaw_rate and shield.max_surge must be positive");
        }
        if !(self.own_domain.validate() && self.target_domain.validate()) {
            return Err("shield domains must have finite positive radii");
        }
        if !(nonneg(self.slow_target_speed) && pos(self.slow_target_radius_m)) {
            return Err("shield slow-target parameters are out of range");
        }
        if !(nonneg(self.pos_sigma_m) && nonneg(self.vel_sigma_m_s)) {
            return Err("shield uncertainty parameters must be non-negative");
        }
        if !(pos(self.land_margin_m) && nonneg(self.track_mask_m)) {
            return Err("shield.land_margin_m must be positive, track_mask_m non-negative");
        }
        if !self.yaw_alternatives.iter().all(|v| v.is_finite())
            || !self.surge_factors.iter().all(|v| nonneg(*v))
        {
            return Err("shield candidates must be finite (surge factors non-negative)");
        }
        if !(nonneg(self.speed_weight) && nonneg(self.port_turn_penalty)) {
            return Err("shield cost weights must be non-negative");
        }
        Ok(())
    }
}

/// Whether a normalised distance is outside the domain or margin (`>= 1`; NaN is not).
#[inline]
fn clear(v: f32) -> bool {
    v >= 1.0
}

/// How close a command's predicted track comes, as normalised distances (`>= 1` safe;
/// `f32::INFINITY` when nothing is near enough to matter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// Smallest normalised distance to any vessel's (inflated) domain.
    pub vessel: f32,
    /// Smallest land clearance in units of the land margin.
    pub land: f32,
}

impl Assessment {
    /// Both checks hold over the whole horizon.
    pub fn is_safe(&self) -> bool {
        clear(self.vessel) && clear(self.land)
    }

    /// The worst of the two: the minimum-risk ranking.
    pub fn margin(&self) -> f32 {
        self.vessel.min(self.land)
    }

    /// The reasons a command with this assessment is unsafe.
    pub fn reasons(&self) -> Reasons {
        let mut r = Reasons::NONE;
        if !clear(self.vessel) {
            r = r.with(Reasons::SHIELD_VESSEL);
        }
        if !clear(self.land) {
            r = r.with(Reasons::SHIELD_LAND);
        }
        r
    }
}

/// The shield's decision for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldDecision {
    /// Yaw-rate demand to command, rad/s.
    pub yaw_rate: f32,
    /// Surge demand to command, m/s.
    pub surge: f32,
    /// Whether the policy's command was replaced.
    pub overridden: bool,
    /// Why (empty when not overridden).
    pub reasons: Reasons,
    /// The policy command's assessment.
    pub policy: Assessment,
    /// The commanded candidate's assessment (the policy's when not overridden).
    pub chosen: Assessment,
}

/// A target prepared for prediction, in the own body frame at the frame's time.
#[derive(Debug, Clone, Copy, Default)]
struct Target {
    x: f32,
    y: f32,
    vx: f32,
    vy: f32,
    /// Cosine and sine of the course (unused when `slow`).
    c: f32,
    s: f32,
    slow: bool,
    /// The track's position standard deviation at the frame's time, m.
    pos_sigma: f32,
    /// The track's velocity standard deviation, m/s.
    vel_sigma: f32,
}

/// The shield (see the module docs). Holds only fixed-size scratch space.
#[derive(Debug, Clone)]
pub struct Shield {
    config: ShieldConfig,
    steps: usize,
    /// Per-step decay factors `e^{-dt/T}` of yaw rate, surge, sway.
    a_r: f32,
    a_u: f32,
    a_v: f32,
    /// `T (1 - e^{-dt/T})`: the integral of a unit excess over one step.
    g_r: f32,
    g_u: f32,
    g_v: f32,
    /// Largest radius any vessel check can flag at zero inflation, m.
    reach0: f32,
    targets: [Target; MAX_TRACKS],
    n_targets: usize,
    /// Free range per radar sector (after masking and boundary rays), m; infinite when
    /// nothing is known there.
    obstacle: [f32; RADAR_SECTORS],
    /// The obstacle outline (see the module docs): `[n_segments]` valid entries.
    segments: [Segment; RADAR_SECTORS],
    n_segments: usize,
    /// Unit vectors of the sector centre bearings in the body frame.
    sector_dirs: [(f32, f32); RADAR_SECTORS],
    /// Points nearer than this cannot violate the land margin, m.
    land_cull: f32,
    /// Own state of the prepared frame: surge, sway, yaw rate.
    own: (f32, f32, f32),
}

/// One straight piece of the obstacle outline, body frame at the frame's time.
#[derive(Debug, Clone, Copy, Default)]
struct Segment {
    /// Start point, m.
    ax: f32,
    ay: f32,
    /// End minus start, m.
    dx: f32,
    dy: f32,
    /// `1 / |d|^2`, 0 for a point.
    inv_len2: f32,
    /// Distance of the segment from the own ship's present position, m.
    near: f32,
}

impl Segment {
    fn new(a: (f32, f32), b: (f32, f32)) -> Self {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let mut s = Self {
            ax: a.0,
            ay: a.1,
            dx,
            dy,
            inv_len2: if len2 > 1e-12 { 1.0 / len2 } else { 0.0 },
            near: 0.0,
        };
        s.near = s.distance(0.0, 0.0);
        s
    }

    /// Distance of the body point `(x, y)` from the segment, m.
    #[inline]
    fn distance(&self, x: f32, y: f32) -> f32 {
        let (px, py) = (x - self.ax, y - self.ay);
        let t = ((px * self.dx + py * self.dy) * self.inv_len2).clamp(0.0, 1.0);
        (px - t * self.dx).hypot(py - t * self.dy)
    }
}

/// `(sin a, cos a)`: Taylor polynomials for `|a| <= 0.5` (errors < 3e-9), the standard
/// library beyond.
#[inline]
fn sin_cos(a: f32) -> (f32, f32) {
    if a.abs() <= 0.5 {
        let a2 = a * a;
        let s = a * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (1.0 - a2 / 72.0))));
        let c = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0)));
        (s, c)
    } else {
        a.sin_cos()
    }
}

/// The radar sector (centred on `i * 10 deg` clockwise from the bow) containing the
/// body-frame point `(x, y)`, without the `fmod` of a general angle wrap.
#[inline]
fn sector_of_body_point(x: f32, y: f32) -> usize {
    // Clockwise bearing in (-pi, pi], shifted by half a sector, into [0, 2 pi].
    const PER_RAD: f32 = RADAR_SECTORS as f32 / core::f32::consts::TAU;
    let b = fast_atan2(-y, x) + 0.5 * RADAR_SECTOR_WIDTH;
    let b = if b < 0.0 {
        b + core::f32::consts::TAU
    } else {
        b
    };
    let i = (b * PER_RAD) as usize;
    if i >= RADAR_SECTORS {
        i - RADAR_SECTORS
    } else {
        i
    }
}

/// `(c, s)` rotated by an angle with sine `sa` and cosine `ca`.
#[inline]
fn rotate(c: f32, s: f32, sa: f32, ca: f32) -> (f32, f32) {
    (c * ca - s * sa, s * ca + c * sa)
}

impl Shield {
    /// A shield with a checked configuration.
    pub fn new(config: ShieldConfig) -> Result<Self, &'static str> {
        config.check()?;
        let dt = config.step_s;
        let decay = |t: f32| (-dt / t).exp();
        let (a_r, a_u, a_v) = (
            decay(config.yaw_time_constant_s),
            decay(config.surge_time_constant_s),
            decay(config.sway_time_constant_s),
        );
        let reach0 = config
            .target_domain
            .max_radius()
            .max(config.own_domain.max_radius())
            .max(config.slow_target_radius_m);
        Ok(Self {
            config,
            steps: config.steps(),
            a_r,
            a_u,
            a_v,
            g_r: config.yaw_time_constant_s * (1.0 - a_r),
            g_u: config.surge_time_constant_s * (1.0 - a_u),
            g_v: config.sway_time_constant_s * (1.0 - a_v),
            reach0,
            targets: [Target::default(); MAX_TRACKS],
            n_targets: 0,
            obstacle: [f32::INFINITY; RADAR_SECTORS],
            segments: [Segment::default(); RADAR_SECTORS],
            n_segments: 0,
            sector_dirs: core::array::from_fn(|s| {
                // Sector s is centred s sector widths clockwise from the bow.
                let (sn, c) = (s as f32 * RADAR_SECTOR_WIDTH).sin_cos();
                (c, -sn)
            }),
            land_cull: 0.0,
            own: (0.0, 0.0, 0.0),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ShieldConfig {
        &self.config
    }

    /// Position uncertainty (domain inflation) of a target at prediction time `t`, m.
    #[inline]
    fn sigma(&self, tg: &Target, t: f32) -> f32 {
        self.config.pos_sigma_m + tg.pos_sigma + self.config.vel_sigma_m_s.max(tg.vel_sigma) * t
    }

    /// Reads a frame and its tracks into the prediction's own state, targets and
    /// obstacle map.
    fn prepare(&mut self, frame: &SensorFrame, tracks: &[Track; MAX_TRACKS]) {
        let cfg = self.config;
        let o = &frame.own;
        self.own = (o.u, o.v, o.r);
        let horizon = self.steps as f32 * cfg.step_s;
        let own_speed_bound = o.u.hypot(o.v).max(cfg.max_surge);

        // Radar, with returns explained by tracks removed.
        let mut radar = [f32::INFINITY; RADAR_SECTORS];
        for (r, &d) in radar.iter_mut().zip(&frame.radar) {
            if d < RADAR_MAX_RANGE_M {
                *r = d;
            }
        }
        self.n_targets = 0;
        for t in tracks.iter().filter(|t| t.valid) {
            let (px, py) = world_to_body(t.dx, t.dy, o.psi);
            let (rvx, rvy) = world_to_body(t.dvx, t.dvy, o.psi);
            let range = px.hypot(py);
            self.mask_track(&mut radar, px, py, range);

            let (vx, vy) = (rvx + o.u, rvy + o.v);
            let speed = vx.hypot(vy);
            let pos_sigma = if t.pos_sigma_m.is_finite() {
                t.pos_sigma_m.max(0.0)
            } else {
                f32::INFINITY
            };
            let vel_sigma = if t.vel_sigma_m_s.is_finite() {
                t.vel_sigma_m_s.max(0.0)
            } else {
                f32::INFINITY
            };
            let reach = self.reach0
                + cfg.pos_sigma_m
                + pos_sigma
                + cfg.vel_sigma_m_s.max(vel_sigma) * horizon;
            if range - (own_speed_bound + speed) * horizon > reach {
                continue; // cannot come near within the horizon
            }
            let slow = speed.is_nan() || speed < cfg.slow_target_speed || speed <= 0.0;
            let (c, s) = if slow {
                (1.0, 0.0)
            } else {
                (vx / speed, vy / speed)
            };
            if let Some(slot) = self.targets.get_mut(self.n_targets) {
                *slot = Target {
                    x: px,
                    y: py,
                    vx,
                    vy,
                    c,
                    s,
                    slow,
                    pos_sigma,
                    vel_sigma,
                };
                self.n_targets += 1;
            }
        }

        // Boundary ray j points j * 45 deg clockwise; it bounds the sectors nearest it.
        let rays_per_turn = BOUNDARY_DIRS as f32;
        for (s, (obs, &r)) in self.obstacle.iter_mut().zip(&radar).enumerate() {
            let bearing = s as f32 * RADAR_SECTOR_WIDTH;
            let ray = ((bearing / core::f32::consts::TAU * rays_per_turn).round() as usize)
                % BOUNDARY_DIRS;
            let b = frame
                .boundary
                .get(ray)
                .copied()
                .filter(|&b| b < BOUNDARY_MAX_RANGE_M)
                .unwrap_or(f32::INFINITY);
            *obs = r.min(b);
        }

        // The outline: a segment from each return to the next sector's (clockwise), a
        // point for a return with neither neighbour.
        self.n_segments = 0;
        let mut nearest = f32::INFINITY;
        let point = |s: usize, r: f32| {
            let (c, sn) = self.sector_dirs.get(s).copied().unwrap_or((1.0, 0.0));
            (r * c, r * sn)
        };
        let mut segments = [Segment::default(); RADAR_SECTORS];
        for s in 0..RADAR_SECTORS {
            let at = |k: usize| {
                self.obstacle
                    .get(k % RADAR_SECTORS)
                    .copied()
                    .unwrap_or(f32::INFINITY)
            };
            let (r, next, prev) = (at(s), at(s + 1), at(s + RADAR_SECTORS - 1));
            if !r.is_finite() {
                continue;
            }
            let a = point(s, r);
            let seg = if next.is_finite() {
                Segment::new(a, point((s + 1) % RADAR_SECTORS, next))
            } else if prev.is_finite() {
                continue; // the end of the previous sector's segment
            } else {
                Segment::new(a, a)
            };
            nearest = nearest.min(seg.near);
            if let Some(slot) = segments.get_mut(self.n_segments) {
                *slot = seg;
                self.n_segments += 1;
            }
        }
        self.segments = segments;
        self.land_cull = (nearest - cfg.land_margin_m).max(0.0);
    }

    /// Removes the radar returns a track at body `(px, py)`, range `range`, explains.
    fn mask_track(&self, radar: &mut [f32; RADAR_SECTORS], px: f32, py: f32, range: f32) {
        let m = self.config.track_mask_m;
        if !(range.is_finite() && range < RADAR_MAX_RANGE_M + m) {
            return;
        }
        let bearing = wrap_2pi((-py).atan2(px));
        let half = if range > m {
            (m / range).asin()
        } else {
            core::f32::consts::PI
        };
        let lo = ((bearing - half) / RADAR_SECTOR_WIDTH + 0.5).floor() as i64;
        let hi = ((bearing + half) / RADAR_SECTOR_WIDTH + 0.5).floor() as i64;
        let n = RADAR_SECTORS as i64;
        for k in lo..=hi.min(lo + n - 1) {
            if let Some(r) = radar.get_mut(k.rem_euclid(n) as usize)
                && *r >= range - m
            {
                *r = f32::INFINITY;
            }
        }
        // The sector of the bearing itself, whatever the angular extent rounds to.
        if let Some(r) = radar.get_mut(radar_sector_of(bearing))
            && *r >= range - m
        {
            *r = f32::INFINITY;
        }
    }

    /// Predicts the command `(yaw_rate, surge)` over the horizon against the prepared
    /// frame. Stops early (returning what it has) once the running margin is at or
    /// below `floor`: such a command can neither be safe nor beat the best so far.
    fn evaluate(&self, yaw_rate: f32, surge: f32, floor: f32) -> Assessment {
        let cfg = &self.config;
        let dt = cfg.step_s;
        let rc = yaw_rate.clamp(-cfg.max_yaw_rate, cfg.max_yaw_rate);
        let uc = surge.clamp(-cfg.max_surge, cfg.max_surge);
        let (mut u, mut v, mut r) = self.own;
        let (mut x, mut y) = (0.0f32, 0.0f32);
        let (mut hc, mut hs) = (1.0f32, 0.0f32);
        // Smallest squared normalised vessel distance, and smallest land clearance.
        let mut v2 = f32::INFINITY;
        let mut land = f32::INFINITY;
        let inv_margin = 1.0 / cfg.land_margin_m;
        let land_cull2 = self.land_cull * self.land_cull;
        let targets = self.targets.get(..self.n_targets).unwrap_or(&[]);
        let segments = self.segments.get(..self.n_segments).unwrap_or(&[]);
        for k in 1..=self.steps {
            let t = k as f32 * dt;
            // Exact integrals of the first-order responses over the step.
            let dpsi = rc * dt + (r - rc) * self.g_r;
            let du = uc * dt + (u - uc) * self.g_u;
            let dv = v * self.g_v;
            r = rc + (r - rc) * self.a_r;
            u = uc + (u - uc) * self.a_u;
            v *= self.a_v;
            let (sh, ch) = sin_cos(0.5 * dpsi);
            let (mc, ms) = rotate(hc, hs, sh, ch);
            x += du * mc - dv * ms;
            y += du * ms + dv * mc;
            (hc, hs) = rotate(mc, ms, sh, ch);

            for tg in targets {
                let sigma = self.sigma(tg, t);
                let (rx, ry) = (x - (tg.x + tg.vx * t), y - (tg.y + tg.vy * t));
                let d2 = rx * rx + ry * ry;
                let reach = self.reach0 + sigma;
                if d2 > reach * reach {
                    continue;
                }
                // Each distance as a fraction num / den, divided only when it is a new
                // minimum (`num < v2 * den`, `den > 0`).
                let (n, d) = if tg.slow {
                    let r = cfg.slow_target_radius_m + sigma;
                    (d2, r * r)
                } else {
                    let bx = tg.c * rx + tg.s * ry;
                    let by = -tg.s * rx + tg.c * ry;
                    normalised2(&cfg.target_domain, sigma, bx, by)
                };
                if n < v2 * d {
                    v2 = n / d;
                }
                // The target as seen from the own ship's predicted heading.
                let bx = -(hc * rx + hs * ry);
                let by = -(-hs * rx + hc * ry);
                let (n, d) = normalised2(&cfg.own_domain, sigma, bx, by);
                if n < v2 * d {
                    v2 = n / d;
                }
            }

            let rho2 = x * x + y * y;
            if rho2 > land_cull2 {
                let rho = rho2.sqrt();
                let free = self
                    .obstacle
                    .get(sector_of_body_point(x, y))
                    .copied()
                    .unwrap_or(f32::INFINITY);
                if free.is_finite() {
                    land = land.min((free - rho) * inv_margin);
                }
                // A segment whose nearest point is a margin beyond this range is clear.
                let reach = rho + cfg.land_margin_m;
                for sg in segments.iter().filter(|sg| sg.near < reach) {
                    land = land.min(sg.distance(x, y) * inv_margin);
                }
            }
            if land <= floor || v2 <= floor * floor.abs() {
                break;
            }
        }
        Assessment {
            vessel: v2.sqrt(),
            land,
        }
    }

    /// The assessment of one command against a frame and its tracks (diagnostics, tests
    /// and the simulator's predicted-risk reward term).
    pub fn assess(
        &mut self,
        frame: &SensorFrame,
        tracks: &[Track; MAX_TRACKS],
        yaw_rate: f32,
        surge: f32,
    ) -> Assessment {
        self.prepare(frame, tracks);
        self.evaluate(yaw_rate, surge, f32::NEG_INFINITY)
    }

    /// Checks the policy's demands against a (validated) frame and the tracker's tracks
    /// of it, and returns what to command. Non-finite demands are treated as a stop
    /// (0, 0).
    pub fn check(
        &mut self,
        frame: &SensorFrame,
        tracks: &[Track; MAX_TRACKS],
        yaw_rate: f32,
        surge: f32,
    ) -> ShieldDecision {
        let (yaw_rate, surge) = if yaw_rate.is_finite() && surge.is_finite() {
            (yaw_rate, surge)
        } else {
            (0.0, 0.0)
        };
        self.prepare(frame, tracks);
        // Only "safe or not" matters for the policy's command: stop at the first violation.
        let policy = self.evaluate(yaw_rate, surge, SAFE_FLOOR);
        if policy.is_safe() {
            return ShieldDecision {
                yaw_rate,
                surge,
                overridden: false,
                reasons: Reasons::NONE,
                policy,
                chosen: policy,
            };
        }
        let policy = self.evaluate(yaw_rate, surge, f32::NEG_INFINITY);

        // Candidates in cost order (stable: ties keep their place in the set).
        let cfg = self.config;
        let mut cands = [(0.0f32, 0.0f32, 0.0f32); CANDIDATES];
        let yaws = core::iter::once(yaw_rate).chain(cfg.yaw_alternatives);
        let mut n = 0;
        for (yi, yr) in yaws.enumerate() {
            let yr = yr.clamp(-cfg.max_yaw_rate, cfg.max_yaw_rate);
            let surges = core::iter::once(surge).chain(cfg.surge_factors.map(|f| f * surge));
            for (si, su) in surges.enumerate() {
                if yi == 0 && si == 0 {
                    continue; // the policy's own command, already known unsafe
                }
                let port = if yr > yaw_rate + 1e-6 {
                    cfg.port_turn_penalty
                } else {
                    0.0
                };
                let cost = (yr - yaw_rate).abs() / cfg.max_yaw_rate
                    + cfg.speed_weight * (su - surge).abs() / cfg.max_surge
                    + port;
                if let Some(slot) = cands.get_mut(n) {
                    *slot = (yr, su, cost);
                    n += 1;
                }
            }
        }
        let cands = cands.get_mut(..n).unwrap_or(&mut []);
        insertion_sort_by_cost(cands);

        // First pass: the cheapest safe candidate; each stops at its first violation.
        for &(yr, su, _) in cands.iter() {
            let a = self.evaluate(yr, su, SAFE_FLOOR);
            if a.is_safe() {
                return ShieldDecision {
                    yaw_rate: yr,
                    surge: su,
                    overridden: true,
                    reasons: policy.reasons(),
                    policy,
                    chosen: a,
                };
            }
        }
        // None is safe: rank by worst-case margin, pruning a candidate as soon as it
        // cannot beat (or tie) the best so far.
        let mut best = (yaw_rate, surge, policy);
        let mut best_margin = policy.margin();
        for &(yr, su, _) in cands.iter() {
            let a = self.evaluate(yr, su, best_margin - TIE_MARGIN);
            let m = a.margin();
            let better = m > best_margin + TIE_MARGIN
                || (m > best_margin - TIE_MARGIN && (su < best.1 || (su == best.1 && yr < best.0)));
            if better {
                best_margin = best_margin.max(m);
                best = (yr, su, a);
            }
        }
        ShieldDecision {
            yaw_rate: best.0,
            surge: best.1,
            overridden: true,
            reasons: policy.reasons().with(Reasons::SHIELD_NO_SAFE),
            policy,
            chosen: best.2,
        }
    }
}

/// Sorts `(yaw, surge, cost)` by cost, stably, in place (a handful of elements: no
/// scratch memory, no comparison closure that could panic).
fn insertion_sort_by_cost(c: &mut [(f32, f32, f32)]) {
    for i in 1..c.len() {
        let mut j = i;
        while j > 0 {
            let (Some(a), Some(b)) = (c.get(j - 1), c.get(j)) else {
                break;
            };
            if a.2.total_cmp(&b.2).is_gt() {
                c.swap(j - 1, j);
                j -= 1;
            } else {
                break;
            }
        }
    }
}

/// Squared normalised distance of body offset `(bx, by)` in `domain` with every radius
/// inflated by `sigma` (m), as the fraction `((bx ry)^2 + (by rx)^2) / (rx ry)^2`.
#[inline]
fn normalised2(domain: &ShipDomain, sigma: f32, bx: f32, by: f32) -> (f32, f32) {
    let rx = if bx >= 0.0 { domain.fore } else { domain.aft } + sigma;
    let ry = if by >= 0.0 {
        domain.port
    } else {
        domain.starboard
    } + sigma;
    let (a, b) = (bx * ry, by * rx);
    let d = rx * ry;
    (a * a + b * b, d * d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_sin_cos_matches_std() {
        for k in -100..=100 {
            let a = k as f32 * 0.005;
            let (s, c) = sin_cos(a);
            let (s0, c0) = (f64::from(a).sin(), f64::from(a).cos());
            assert!((f64::from(s) - s0).abs() < 2e-7, "{a}");
            assert!((f64::from(c) - c0).abs() < 2e-7, "{a}");
        }
    }

    #[test]
    fn fast_atan2_matches_std() {
        let mut worst = 0.0f64;
        for i in -200..=200 {
            for j in -200..=200 {
                let (y, x) = (i as f32 * 0.37, j as f32 * 0.41);
                let want = f64::from(y).atan2(f64::from(x));
                let got = f64::from(fast_atan2(y, x));
                let mut d = (got - want).abs();
                if d > core::f64::consts::PI {
                    d = (d - core::f64::consts::TAU).abs(); // +-pi on the negative x axis
                }
                worst = worst.max(d);
            }
        }
        assert!(worst < 1e-5, "max error {worst:e}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
        assert!(fast_atan2(f32::NAN, 1.0).abs() <= core::f32::consts::PI);
    }

    #[test]
    fn sector_of_body_point_matches_the_protocol() {
        for k in 0..3600 {
            let a = k as f32 * 0.1f32.to_radians() + 0.013; // off the sector edges
            let (x, y) = (30.0 * a.cos(), -30.0 * a.sin()); // bearing a clockwise
            assert_eq!(
                sector_of_body_point(x, y),
                radar_sector_of(a),
                "bearing {a}"
            );
        }
        assert_eq!(sector_of_body_point(0.0, 0.0), 0);
    }

    #[test]
    fn straight_prediction_matches_the_first_order_model() {
        let mut sh = Shield::new(ShieldConfig::default()).unwrap();
        sh.own = (0.0, 0.0, 0.0);
        // From rest, surge demand 2 m/s: x(t) = 2 (t - T (1 - e^{-t/T})), T = 1 s.
        // Probe with a target far ahead: only the geometry matters here.
        let a = sh.evaluate(0.0, 2.0, f32::NEG_INFINITY);
        assert!(a.is_safe());
        let mut x = 0.0f32;
        let (mut u, dt) = (0.0f32, 1.0f32);
        for _ in 0..20 {
            x += 2.0 * dt + (u - 2.0) * sh.g_u;
            u = 2.0 + (u - 2.0) * sh.a_u;
        }
        let t = 20.0f32;
        let want = 2.0 * (t - (1.0 - (-t).exp()));
        assert!((x - want).abs() < 1e-3, "{x} vs {want}");
    }

    #[test]
    fn config_checks() {
        let c = ShieldConfig::default();
        assert!(c.check().is_ok());
        assert_eq!(c.steps(), 20);
        assert!(
            ShieldConfig { step_s: 0.1, ..c }.check().is_err(),
            "200 steps exceed MAX_STEPS"
        );
        assert!(
            ShieldConfig {
                land_margin_m: 0.0,
                ..c
            }
            .check()
            .is_err()
        );
        assert!(
            ShieldConfig {
                own_domain: ShipDomain::new(0.0, 1.0, 1.0, 1.0),
                ..c
            }
            .check()
            .is_err()
        );
    }
}
