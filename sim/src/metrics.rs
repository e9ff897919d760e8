//! Episode metrics: outcomes, minimum passing distance, duration, and COLREG compliance
//! per encounter, and their aggregation into the evaluation summary that
//! `portpilot-trainer eval` and `portpilot-hil sil` both print.
//!
//! # Definitions
//!
//! An **encounter** between a USV and another vessel starts on the first tick the
//! classifier (`portpilot_onboard::colreg::classify`, geometry gated by collision risk)
//! returns a type other than `None`; its type is fixed then and the record follows the
//! pair to the end of the USV's episode. Per record: the closest distance reached, the
//! other vessel's side at that moment, the USV's position along the other's heading
//! axis at that moment, the USV's largest course changes to starboard and port relative
//! to its heading at the start, and its lowest speed relative to the start.
//!
//! * **Rule 14 head-on starboard rate**: head-on encounters in which the USV altered
//!   course to starboard by at least [`APPARENT_CHANGE_DEG`] and passed port to port
//!   (the other vessel on the USV's port side at the closest point), without collision.
//! * **Rule 13 overtaking clearance rate**: encounters in which the USV overtook, with the
//!   closest distance at least [`OVERTAKING_CLEARANCE_M`].
//! * **Rule 15 crossing give-way yield rate**: give-way crossings in which the USV passed
//!   astern of the other vessel (behind its beam at the closest point) and made an apparent
//!   manoeuvre (a starboard alteration of at least [`APPARENT_CHANGE_DEG`] or a speed
//!   reduction to at most [`APPARENT_SLOWDOWN`] of its speed at the start), without collision.
//! * **Parallel safe distance rate**: parallel encounters with the closest distance at
//!   least [`PARALLEL_SAFE_M`].
//! * **Minimum passing distance**: per USV-episode, the smallest centre distance to any
//!   other vessel inside radar range; the summary reports the mean over USV-episodes that
//!   met one.
//!
//! A rate with no encounters of its type is reported as `null` in JSON.

use crate::vessel::VesselState;
use crate::world::{Outcome, Usv, WorldConfig};
use portpilot_onboard::colreg::Encounter;
use portpilot_protocol::messages::RADAR_MAX_RANGE_M;
use serde::{Deserialize, Serialize};

/// Apparent course alteration, degrees (published thresholds 10..30 deg; COLREG Rule 8
/// asks for an alteration "large enough to be readily apparent").
pub const APPARENT_CHANGE_DEG: f64 = 15.0;
/// Apparent speed reduction: at most this fraction of the speed at the encounter start.
pub const APPARENT_SLOWDOWN: f64 = 0.7;
/// Closest distance an overtaking USV must keep, m (the ship domain's aft radius plus a hull).
pub const OVERTAKING_CLEARANCE_M: f64 = 10.0;
/// Closest distance in a parallel encounter, m (the domain's port radius).
pub const PARALLEL_SAFE_M: f64 = 8.0;

/// The other vessel's state as an encounter record sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtherState {
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Velocity east, m/s.
    pub vx: f64,
    /// Velocity north, m/s.
    pub vy: f64,
}

/// One USV-vessel encounter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncounterRecord {
    /// Type, fixed at the start.
    pub kind: Encounter,
    /// Tick of the start.
    pub start_tick: u32,
    /// USV heading at the start, rad.
    pub psi0: f64,
    /// USV speed at the start, m/s.
    pub speed0: f64,
    /// Closest centre distance so far, m.
    pub min_dist: f64,
    /// Other vessel's lateral body-frame coordinate (positive = USV's port side) at the
    /// closest point, m.
    pub side_at_min: f64,
    /// USV's coordinate along the other vessel's heading axis at the closest point, m
    /// (negative = astern of the other vessel).
    pub along_other_at_min: f64,
    /// Largest course change to starboard so far, rad (>= 0).
    pub max_starboard: f64,
    /// Largest course change to port so far, rad (>= 0).
    pub max_port: f64,
    /// Lowest speed / start speed so far.
    pub min_speed_ratio: f64,
}

impl EncounterRecord {
    /// A record that starts now.
    pub fn start(kind: Encounter, tick: u32, own: &VesselState, other: &OtherState) -> Self {
        let mut r = Self {
            kind,
            start_tick: tick,
            psi0: own.psi,
            speed0: own.speed().max(0.1),
            min_dist: f64::INFINITY,
            side_at_min: 0.0,
            along_other_at_min: 0.0,
            max_starboard: 0.0,
            max_port: 0.0,
            min_speed_ratio: 1.0,
        };
        r.update(own, other);
        r
    }

    /// Folds in one more tick.
    pub fn update(&mut self, own: &VesselState, other: &OtherState) {
        let (dx, dy) = (other.x - own.x, other.y - own.y);
        let d = dx.hypot(dy);
        if d < self.min_dist {
            self.min_dist = d;
            let (s, c) = own.psi.sin_cos();
            self.side_at_min = -s * dx + c * dy;
            let (so, co) = other.heading.sin_cos();
            self.along_other_at_min = co * (-dx) + so * (-dy);
        }
        let change = crate::traffic::wrap_pi(own.psi - self.psi0);
        self.max_port = self.max_port.max(change);
        self.max_starboard = self.max_starboard.max(-change);
        self.min_speed_ratio = self.min_speed_ratio.min(own.speed() / self.speed0);
    }

    /// Whether the USV's conduct in this encounter complied with its rule; `None` for the
    /// types without a compliance metric (stand-on, overtaken).
    pub fn compliant(&self, collision_distance: f64) -> Option<bool> {
        let apparent = APPARENT_CHANGE_DEG.to_radians();
        let clear = self.min_dist > collision_distance;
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
    /// Compliant encounters per type.
    pub compliant: [u32; 7],
    /// Index of the world in its batch (set by the batch; 0 for a lone world).
    pub env: usize,
    /// Index of the episode within its world's sequence (set by the batch).
    pub episode: u64,
}

impl UsvEpisode {
    /// Summarises a USV and its encounter records.
    pub fn from_records(
        u: &Usv,
        recs: impl Iterator<Item = EncounterRecord>,
        cfg: &WorldConfig,
    ) -> Self {
        let mut e = Self {
            outcome: u.outcome,
            ticks: u.ticks,
            min_pass_m: (u.min_pass <= f64::from(RADAR_MAX_RANGE_M)).then_some(u.min_pass),
            encounters: [0; 7],
            compliant: [0; 7],
            env: 0,
            episode: 0,
        };
        for r in recs {
            let k = encounter_index(r.kind);
            if let Some(c) = e.encounters.get_mut(k) {
                *c += 1;
            }
            if r.compliant(2.0 * cfg.hull_radius) == Some(true)
                && let Some(c) = e.compliant.get_mut(k)
            {
                *c += 1;
            }
        }
        e
    }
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
    /// Encounters per type.
    pub encounter_counts: std::collections::BTreeMap<String, u64>,
    /// Collisions by kind.
    pub vessel_collisions: u64,
    /// Groundings (land, quay, obstacle).
    pub groundings: u64,
    /// Departures from navigable water.
    pub left_water: u64,
}

/// Running totals behind a [`Summary`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    episodes: u64,
    success: u64,
    vessel: u64,
    grounding: u64,
    left: u64,
    timeout: u64,
    ticks: u64,
    success_ticks: u64,
    pass_sum: f64,
    pass_n: u64,
    encounters: [u64; 7],
    compliant: [u64; 7],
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
    }

    /// Merges another tally.
    pub fn merge(&mut self, o: &Tally) {
        self.episodes += o.episodes;
        self.success += o.success;
        self.vessel += o.vessel;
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
    }

    /// The summary of the totals.
    pub fn summary(&self) -> Summary {
        let n = self.episodes.max(1) as f64;
        let rate = |k: Encounter| {
            let i = encounter_index(k);
            let total = self.encounters.get(i).copied().unwrap_or(0);
            (total > 0).then(|| self.compliant.get(i).copied().unwrap_or(0) as f64 / total as f64)
        };
        Summary {
            episodes: self.episodes,
            success_rate: self.success as f64 / n,
            collision_rate: (self.vessel + self.grounding + self.left) as f64 / n,
            timeout_rate: self.timeout as f64 / n,
            min_passing_distance_m: (self.pass_n > 0).then(|| self.pass_sum / self.pass_n as f64),
            mean_duration_steps: self.ticks as f64 / n,
            mean_success_duration_steps: (self.success > 0)
                .then(|| self.success_ticks as f64 / self.success as f64),
            rule13_overtaking_clearance_rate: rate(Encounter::Overtaking),
            rule14_headon_starboard_rate: rate(Encounter::HeadOn),
            rule15_crossing_yield_rate: rate(Encounter::CrossingGiveWay),
            parallel_safe_distance_rate: rate(Encounter::Parallel),
            encounter_counts: Encounter::ALL
                .iter()
                .zip(self.encounters)
                .filter(|(k, _)| **k != Encounter::None)
                .map(|(k, v)| (k.name().to_string(), v))
                .collect(),
            vessel_collisions: self.vessel,
            groundings: self.grounding,
            left_water: self.left,
        }
    }
}
