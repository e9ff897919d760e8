//! The shield study: seeded simulator episodes of the curriculum stages, every USV driven
//! by a random or an adversarial driver, each episode run twice from the same seed —
//! unshielded (the driver's demands go straight to the vessel) and shielded (the demands
//! pass through [`Shield::check`] with the default [`ShieldConfig`], exactly as
//! `portpilot_onboard::autopilot` applies it) — counting encounters, ship-domain entries,
//! collisions, groundings, shield interventions and non-finite commands.
//!
//! # Definitions
//!
//! * **Encounter**: an ordered pair (USV `i`, other vessel `v` — another USV or a target
//!   ship) in one episode, counted once, from the first tick at which, with both under
//!   way, either the range is at most [`StudyConfig::close_range_m`] (default 40 m, twice
//!   the default domain's fore radius), or the range is at most
//!   [`StudyConfig::encounter_range_m`] (default 150 m) and the constant-velocity closest
//!   approach lies ahead within [`StudyConfig::tcpa_max_s`] (default 90 s) at a distance
//!   of at most [`StudyConfig::dcpa_max_m`] (default 40 m). Both the USV's and the other
//!   vessel's view count separately (each has its own domain), so two USVs meeting make
//!   two encounters. Ground truth (simulator state), not sensing.
//! * **Domain entry** (own domain, the requirement's measure): during the encounter the
//!   other vessel's position lies inside the USV's ship domain
//!   ([`ShipDomain::normalized_distance_world`] `< 1` for the world's
//!   `WorldConfig::domain`, which is [`ShipDomain::default`], oriented along the USV's
//!   heading). Counted at most once per encounter. Every entry belongs to an encounter:
//!   the domain's largest radius (20 m) is inside the close range.
//! * **Mutual entry**: the own-domain entry, or the USV inside the other vessel's domain
//!   (same domain, oriented along the other's heading or course). **Deep entry**: an
//!   own-domain entry reaching normalised distance `< 0.5`.
//! * **Intervention rate**: shielded ticks whose command the shield replaced, over all
//!   USV ticks of the shielded runs; **no-safe rate**: those where no candidate was safe.
//! * **Non-finite command**: a commanded yaw rate or surge that is NaN or infinite.
//! * A frame that fails `SensorFrame::validate` gets the failsafe's minimum-risk demand,
//!   as in the autopilot (counted as `invalid_frames`).
//!
//! Episodes run until every USV has terminated (goal, collision, grounding, leaving the
//! water, the stage's timeout) or [`StudyConfig::max_ticks`] ticks have passed.

use portpilot_onboard::colreg::cpa;
use portpilot_onboard::domain::ShipDomain;
use portpilot_onboard::failsafe::{MIN_RISK_SURGE, MIN_RISK_YAW_RATE};
use portpilot_onboard::shield::{Shield, ShieldConfig};
use portpilot_protocol::frame::{body_to_world, wrap_pi};
use portpilot_protocol::messages::{
    BOUNDARY_MAX_RANGE_M, MAX_TRACKS, RADAR_MAX_RANGE_M, RADAR_SECTOR_WIDTH, SensorFrame, Track,
};
use portpilot_protocol::{ActionSpec, Reasons, TICK_PERIOD_S};
use portpilot_sim::batch::episode_seed;
use portpilot_sim::map::{self, Map};
use portpilot_sim::perception::Perception;
use portpilot_sim::stage::{self, Stage};
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{Outcome, World, WorldConfig};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// How the USVs are driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Driver {
    /// Smoothly varying random normalised actions: each component an Ornstein–Uhlenbeck
    /// process (yaw: mean 0, stationary std 0.6, correlation time 4 s; surge: mean 0.4,
    /// i.e. ~1.75 m/s, std 0.5, 8 s), seeded per episode and USV. Its draws do not depend
    /// on the state, so both modes of an episode see the same action sequence.
    Random,
    /// Steers at full speed for a lead-pursuit intercept of the nearest tracked vessel;
    /// with no vessel tracked, at the nearest radar or boundary return (land, quay,
    /// buoy); with nothing in range, straight on.
    Adversarial,
}

impl Driver {
    /// Both drivers.
    pub const ALL: [Driver; 2] = [Driver::Random, Driver::Adversarial];

    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Driver::Random => "random",
            Driver::Adversarial => "adversarial",
        }
    }
}

/// What the study runs and how it counts.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyConfig {
    /// Stage names (see `sim/stages.toml`).
    pub stages: Vec<String>,
    /// Drivers to run.
    pub drivers: Vec<Driver>,
    /// Episodes per stage and driver (each run unshielded and shielded).
    pub episodes: usize,
    /// Base seed; episode `k` of stage `s` uses `episode_seed(base_seed, s, k)`.
    pub base_seed: u64,
    /// Cap on ticks per episode (0.5 s each). Default 400 (200 s).
    pub max_ticks: u32,
    /// Range within which a converging pair is an encounter, m. Default 150.
    pub encounter_range_m: f32,
    /// Largest time to the closest approach of a converging pair, s. Default 90.
    pub tcpa_max_s: f32,
    /// Largest closest-approach distance of a converging pair, m. Default 40.
    pub dcpa_max_m: f32,
    /// Range within which any pair is an encounter, m. Default 40.
    pub close_range_m: f32,
    /// The shield's parameters. Default [`ShieldConfig::default`].
    pub shield: ShieldConfig,
    /// Worker threads (episodes are independent; results do not depend on this).
    /// Default 2.
    pub threads: usize,
}

impl Default for StudyConfig {
    fn default() -> Self {
        Self {
            stages: stage::CURRICULUM.iter().map(|s| s.to_string()).collect(),
            drivers: Driver::ALL.to_vec(),
            episodes: 60,
            base_seed: 0x5_41E1_D000,
            max_ticks: 400,
            encounter_range_m: 150.0,
            tcpa_max_s: 90.0,
            dcpa_max_m: 40.0,
            close_range_m: 40.0,
            shield: ShieldConfig::default(),
            threads: 2,
        }
    }
}

/// Counts over some episodes of one mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tally {
    /// Episodes run.
    pub episodes: u64,
    /// USV episodes (episodes x USVs).
    pub usv_episodes: u64,
    /// USV ticks under way (one command each).
    pub ticks: u64,
    /// Encounters (see the module docs).
    pub encounters: u64,
    /// Encounters in which the other vessel entered the USV's domain.
    pub domain_entries: u64,
    /// Encounters with an own-domain entry or the USV inside the other's domain.
    pub mutual_entries: u64,
    /// Own-domain entries reaching normalised distance `< 0.5`.
    pub deep_entries: u64,
    /// USV episodes ended by a collision with another vessel.
    pub vessel_collisions: u64,
    /// USV episodes ended on land, a quay, an obstacle or a buoy.
    pub groundings: u64,
    /// USV episodes ended by leaving the navigable water.
    pub left_water: u64,
    /// USV episodes that reached their goal.
    pub successes: u64,
    /// USV episodes ended by the stage's timeout.
    pub timeouts: u64,
    /// USV episodes still under way at the study's tick cap.
    pub capped: u64,
    /// Ticks on which the shield replaced the driver's command.
    pub interventions: u64,
    /// Interventions with no safe candidate (minimum-risk command).
    pub no_safe: u64,
    /// Interventions whose yaw rate reversed the previous tick's intervention by at
    /// least 0.2 rad/s while the driver's yaw demand kept its sign: chattering between
    /// port and starboard that the driver did not ask for.
    pub reversals: u64,
    /// Commands with a non-finite yaw rate or surge.
    pub non_finite: u64,
    /// Frames refused by `SensorFrame::validate` (minimum-risk command).
    pub invalid_frames: u64,
}

impl Tally {
    /// Adds another tally.
    pub fn add(&mut self, o: &Tally) {
        self.episodes += o.episodes;
        self.usv_episodes += o.usv_episodes;
        self.ticks += o.ticks;
        self.encounters += o.encounters;
        self.domain_entries += o.domain_entries;
        self.mutual_entries += o.mutual_entries;
        self.deep_entries += o.deep_entries;
        self.vessel_collisions += o.vessel_collisions;
        self.groundings += o.groundings;
        self.left_water += o.left_water;
        self.successes += o.successes;
        self.timeouts += o.timeouts;
        self.capped += o.capped;
        self.interventions += o.interventions;
        self.no_safe += o.no_safe;
        self.reversals += o.reversals;
        self.non_finite += o.non_finite;
        self.invalid_frames += o.invalid_frames;
    }

    /// Own-domain entries per encounter (0 without encounters).
    pub fn entry_rate(&self) -> f64 {
        ratio(self.domain_entries, self.encounters)
    }

    /// Mutual entries per encounter.
    pub fn mutual_rate(&self) -> f64 {
        ratio(self.mutual_entries, self.encounters)
    }

    /// Interventions per USV tick.
    pub fn intervention_rate(&self) -> f64 {
        ratio(self.interventions, self.ticks)
    }

    /// USV episodes ended by a vessel collision, grounding or leaving the water.
    pub fn contacts(&self) -> u64 {
        self.vessel_collisions + self.groundings + self.left_water
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

/// One stage x driver cell: both modes over the same seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Stage name.
    pub stage: String,
    /// Driver.
    pub driver: Driver,
    /// Unshielded runs.
    pub unshielded: Tally,
    /// Shielded runs.
    pub shielded: Tally,
}

/// The study's result: one row per stage and driver, in configuration order.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Rows, stage-major.
    pub rows: Vec<Row>,
    /// Wall-clock time of the study, s.
    pub seconds: f64,
}

impl Report {
    /// The sums over the rows of one driver (`None`: every row), `(unshielded, shielded)`.
    pub fn totals(&self, driver: Option<Driver>) -> (Tally, Tally) {
        let mut u = Tally::default();
        let mut s = Tally::default();
        for r in self
            .rows
            .iter()
            .filter(|r| driver.is_none_or(|d| d == r.driver))
        {
            u.add(&r.unshielded);
            s.add(&r.shielded);
        }
        (u, s)
    }

    /// The results as a plain-text table: per stage and driver, then per driver, then
    /// overall; each line one mode.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{:<7} {:<11} {:<6} {:>4} {:>7} {:>5} {:>5} {:>7} {:>7} {:>5} {:>4} {:>4} {:>4} {:>4} {:>4} {:>6} {:>6} {:>5} {:>4}",
            "stage",
            "driver",
            "mode",
            "eps",
            "ticks",
            "enc",
            "entr",
            "rate",
            "mutual",
            "deep",
            "coll",
            "grnd",
            "left",
            "goal",
            "tout",
            "interv",
            "nosafe",
            "revrs",
            "nonf"
        );
        let mut line = |stage: &str, driver: &str, mode: &str, t: &Tally| {
            let _ = writeln!(
                out,
                "{:<7} {:<11} {:<6} {:>4} {:>7} {:>5} {:>5} {:>6.1}% {:>6.1}% {:>5} {:>4} {:>4} {:>4} {:>4} {:>4} {:>5.1}% {:>5.2}% {:>5} {:>4}",
                stage,
                driver,
                mode,
                t.episodes,
                t.ticks,
                t.encounters,
                t.domain_entries,
                100.0 * t.entry_rate(),
                100.0 * t.mutual_rate(),
                t.deep_entries,
                t.vessel_collisions,
                t.groundings,
                t.left_water,
                t.successes,
                t.timeouts,
                100.0 * t.intervention_rate(),
                100.0 * ratio(t.no_safe, t.ticks),
                t.reversals,
                t.non_finite
            );
        };
        for r in &self.rows {
            line(&r.stage, r.driver.name(), "raw", &r.unshielded);
            line(&r.stage, r.driver.name(), "shield", &r.shielded);
        }
        let mut drivers: Vec<Driver> = Vec::new();
        for r in &self.rows {
            if !drivers.contains(&r.driver) {
                drivers.push(r.driver);
            }
        }
        for d in drivers {
            let (u, s) = self.totals(Some(d));
            line("all", d.name(), "raw", &u);
            line("all", d.name(), "shield", &s);
        }
        let (u, s) = self.totals(None);
        line("all", "all", "raw", &u);
        line("all", "all", "shield", &s);
        let _ = writeln!(
            out,
            "own-domain entry rate: unshielded {:.2} %, shielded {:.2} % (ratio {:.3}); {} s",
            100.0 * u.entry_rate(),
            100.0 * s.entry_rate(),
            if u.entry_rate() > 0.0 {
                s.entry_rate() / u.entry_rate()
            } else {
                0.0
            },
            self.seconds.round()
        );
        out
    }
}

/// SplitMix64: a tiny seeded generator for the random driver (no dependency).
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1]`.
    fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller).
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.unit(), self.unit());
        (-2.0 * a.ln()).sqrt() * (core::f64::consts::TAU * b).cos()
    }
}

/// The random driver's state of one USV.
#[derive(Debug, Clone)]
struct RandomDriver {
    rng: SplitMix64,
    a: [f64; 2],
}

/// `(mean, stationary std, correlation time s)` of the random driver's components.
const RANDOM_OU: [(f64, f64, f64); 2] = [(0.0, 0.6, 4.0), (0.4, 0.5, 8.0)];

impl RandomDriver {
    fn new(seed: u64) -> Self {
        let mut rng = SplitMix64(seed);
        let a = RANDOM_OU.map(|(m, s, _)| m + s * rng.normal());
        Self { rng, a }
    }

    fn action(&mut self) -> [f32; 2] {
        let dt = f64::from(TICK_PERIOD_S);
        for (a, (m, s, tau)) in self.a.iter_mut().zip(RANDOM_OU) {
            let rho = (-dt / tau).exp();
            *a = m + rho * (*a - m) + s * (1.0 - rho * rho).sqrt() * self.rng.normal();
        }
        self.a.map(|a| a as f32)
    }
}

/// The adversarial driver's normalised action for a frame and its tracks (see
/// [`Driver::Adversarial`]).
fn adversarial_action(f: &SensorFrame, tracks: &[Track; MAX_TRACKS]) -> [f32; 2] {
    let o = &f.own;
    let (ovx, ovy) = body_to_world(o.u, o.v, o.psi);
    let steer = |heading: f32| {
        let err = wrap_pi(heading - o.psi);
        [(3.0 * err).clamp(-1.0, 1.0), 1.0]
    };
    if let Some(t) = tracks.iter().find(|t| t.valid) {
        let (tvx, tvy) = (t.dvx + ovx, t.dvy + ovy);
        let lead = (t.dx.hypot(t.dy) / 2.5).min(30.0);
        let (ax, ay) = (t.dx + tvx * lead, t.dy + tvy * lead);
        return steer(ay.atan2(ax));
    }
    // The nearest return, by its clockwise bearing from the bow.
    let mut nearest = (f32::INFINITY, 0.0f32);
    for (k, &r) in f.radar.iter().enumerate() {
        if r < RADAR_MAX_RANGE_M && r < nearest.0 {
            nearest = (r, k as f32 * RADAR_SECTOR_WIDTH);
        }
    }
    let ray = core::f32::consts::TAU / f.boundary.len() as f32;
    for (k, &b) in f.boundary.iter().enumerate() {
        if b < BOUNDARY_MAX_RANGE_M && b < nearest.0 {
            nearest = (b, k as f32 * ray);
        }
    }
    if nearest.0.is_finite() {
        steer(o.psi - nearest.1)
    } else {
        [0.0, 1.0]
    }
}

/// The per-episode state of one ordered (USV, other vessel) pair.
#[derive(Debug, Clone, Copy)]
struct Pair {
    started: bool,
    /// Smallest normalised distance of the other in the USV's domain.
    own: f32,
    /// Smallest normalised distance of either in the other's domain.
    mutual: f32,
}

impl Default for Pair {
    fn default() -> Self {
        Self {
            started: false,
            own: f32::INFINITY,
            mutual: f32::INFINITY,
        }
    }
}

/// Position, heading (or course) and velocity over ground of a vessel under way (or
/// that terminated on the latest tick), `None` otherwise.
fn vessel(w: &World, v: usize) -> Option<(f32, f32, f32, f32, f32)> {
    let n_usv = w.usvs.len();
    if v < n_usv {
        let u = w.usvs.get(v)?;
        let live = u.active || w.just_done.get(v).copied().unwrap_or(false);
        if !live {
            return None;
        }
        let (cx, cy) = w.disturbance.current();
        let (vx, vy) = u.state.velocity_world();
        let s = &u.state;
        Some((
            s.x as f32,
            s.y as f32,
            s.psi as f32,
            (vx + cx) as f32,
            (vy + cy) as f32,
        ))
    } else {
        let t = w.targets.get(v - n_usv)?;
        if !t.active {
            return None;
        }
        let (vx, vy) = t.velocity();
        Some((
            t.x as f32,
            t.y as f32,
            t.course as f32,
            vx as f32,
            vy as f32,
        ))
    }
}

/// Starts encounters and tracks domain distances for every live pair.
fn update_pairs(w: &World, cfg: &StudyConfig, n_all: usize, pairs: &mut [Pair]) {
    let dom: ShipDomain = w.cfg.domain;
    for i in 0..w.usvs.len() {
        let Some((x, y, psi, vx, vy)) = vessel(w, i) else {
            continue;
        };
        for v in (0..n_all).filter(|&v| v != i) {
            let Some((ox, oy, opsi, ovx, ovy)) = vessel(w, v) else {
                continue;
            };
            let Some(p) = pairs.get_mut(i * n_all + v) else {
                continue;
            };
            if !p.started {
                let (dx, dy) = (ox - x, oy - y);
                let range = dx.hypot(dy);
                let c = cpa(dx, dy, ovx - vx, ovy - vy);
                p.started = range <= cfg.close_range_m
                    || (range <= cfg.encounter_range_m
                        && c.tcpa_s >= 0.0
                        && c.tcpa_s <= cfg.tcpa_max_s
                        && c.dcpa_m <= cfg.dcpa_max_m);
            }
            if p.started {
                let own = dom.normalized_distance_world(x, y, psi, ox, oy);
                let theirs = dom.normalized_distance_world(ox, oy, opsi, x, y);
                p.own = p.own.min(own);
                p.mutual = p.mutual.min(own).min(theirs);
            }
        }
    }
}

/// Runs one episode of `stage` from `seed`, shielded or not, and counts it.
pub fn run_episode(
    stage: &Stage,
    map: &Arc<Map>,
    driver: Driver,
    shielded: bool,
    seed: u64,
    cfg: &StudyConfig,
) -> Tally {
    let mut w = World::new(stage, Arc::clone(map), WorldConfig::default(), seed);
    let n_usv = w.usvs.len();
    let n_all = n_usv + w.targets.len();
    let spec = ActionSpec::default();
    let mut shields: Vec<Shield> = (0..n_usv)
        .map(|_| Shield::new(cfg.shield).unwrap_or_else(|e| panic!("shield config: {e}")))
        .collect();
    let mut randoms: Vec<RandomDriver> = (0..n_usv)
        .map(|i| RandomDriver::new(episode_seed(seed, 0xD217, i as u64)))
        .collect();
    let mut pairs = vec![Pair::default(); n_usv * n_all];
    // The previous tick's intervention yaw rate and driver yaw demand, per USV.
    let mut last_override: Vec<Option<(f32, f32)>> = vec![None; n_usv];
    let mut demands = vec![Demand::default(); n_usv];
    let mut frame = SensorFrame::default();
    let mut perception = vec![Perception::new(); n_usv];
    let mut obs = [0.0f32; portpilot_protocol::OBS_DIM];
    let mut t = Tally {
        episodes: 1,
        usv_episodes: n_usv as u64,
        ..Tally::default()
    };
    update_pairs(&w, cfg, n_all, &mut pairs);
    while !w.episode_over() && w.tick < cfg.max_ticks {
        for i in 0..n_usv {
            let active = w.usvs.get(i).is_some_and(|u| u.active);
            let (Some(slot), Some(rd), Some(sh), Some(last)) = (
                demands.get_mut(i),
                randoms.get_mut(i),
                shields.get_mut(i),
                last_override.get_mut(i),
            ) else {
                continue;
            };
            if !active {
                *slot = Demand::default();
                continue;
            }
            let Some(p) = perception.get_mut(i) else {
                continue;
            };
            p.perceive(&mut w, i, &mut frame, &mut obs);
            // Drawn every tick in both modes, so the random sequence is the same.
            let random = rd.action();
            let a = match driver {
                Driver::Random => random,
                Driver::Adversarial => adversarial_action(&frame, &p.tracks),
            };
            let (yaw, surge) = spec.to_demands(a);
            let (yaw, surge) = if frame.validate().is_err() {
                t.invalid_frames += 1;
                *last = None;
                (MIN_RISK_YAW_RATE, MIN_RISK_SURGE)
            } else if shielded {
                let d = sh.check(&frame, &p.tracks, yaw, surge);
                if d.overridden {
                    t.interventions += 1;
                    if d.reasons.contains(Reasons::SHIELD_NO_SAFE) {
                        t.no_safe += 1;
                    }
                    let reversed = last.is_some_and(|(p, asked)| {
                        p * d.yaw_rate < 0.0 && (p - d.yaw_rate).abs() >= 0.2 && asked * yaw > 0.0
                    });
                    t.reversals += u64::from(reversed);
                    *last = Some((d.yaw_rate, yaw));
                } else {
                    *last = None;
                }
                (d.yaw_rate, d.surge)
            } else {
                (yaw, surge)
            };
            if !(yaw.is_finite() && surge.is_finite()) {
                t.non_finite += 1;
            }
            t.ticks += 1;
            *slot = Demand {
                yaw_rate: f64::from(yaw),
                surge: f64::from(surge),
            };
        }
        w.step(&demands);
        update_pairs(&w, cfg, n_all, &mut pairs);
    }
    for p in pairs.iter().filter(|p| p.started) {
        t.encounters += 1;
        t.domain_entries += u64::from(p.own < 1.0);
        t.mutual_entries += u64::from(p.mutual < 1.0);
        t.deep_entries += u64::from(p.own < 0.5);
    }
    for u in &w.usvs {
        match u.outcome {
            Outcome::Running => t.capped += 1,
            Outcome::Success => t.successes += 1,
            Outcome::VesselCollision => t.vessel_collisions += 1,
            Outcome::Grounding => t.groundings += 1,
            Outcome::LeftWater => t.left_water += 1,
            Outcome::Timeout => t.timeouts += 1,
        }
    }
    t
}

/// Runs the whole study on `cfg.threads` threads.
///
/// # Panics
///
/// On an unknown stage or map name (a defect of the caller's configuration).
pub fn run(cfg: &StudyConfig) -> Report {
    let start = std::time::Instant::now();
    let stages: Vec<(&'static Stage, Arc<Map>)> = cfg
        .stages
        .iter()
        .map(|name| {
            let st = stage::by_name(name).unwrap_or_else(|| panic!("unknown stage {name}"));
            let m = map::builtin(&st.map).unwrap_or_else(|e| panic!("map {}: {e}", st.map));
            (st, Arc::new(m))
        })
        .collect();
    // Jobs: (stage index, driver index, episode).
    let jobs: Vec<(usize, usize, usize)> = (0..stages.len())
        .flat_map(|s| {
            (0..cfg.drivers.len()).flat_map(move |d| (0..cfg.episodes).map(move |e| (s, d, e)))
        })
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<(Tally, Tally)>>> = Mutex::new(vec![None; jobs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..cfg.threads.max(1) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(s, d, e)) = jobs.get(k) else {
                        break;
                    };
                    let (Some((st, m)), Some(&driver)) = (stages.get(s), cfg.drivers.get(d)) else {
                        continue;
                    };
                    let seed = episode_seed(cfg.base_seed, s as u64, e as u64);
                    let raw = run_episode(st, m, driver, false, seed, cfg);
                    let shielded = run_episode(st, m, driver, true, seed, cfg);
                    if let Ok(mut r) = results.lock()
                        && let Some(slot) = r.get_mut(k)
                    {
                        *slot = Some((raw, shielded));
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let mut rows: Vec<Row> = Vec::new();
    for (&(s, d, _), r) in jobs.iter().zip(results) {
        let (Some((st, _)), Some(&driver), Some((raw, shielded))) =
            (stages.get(s), cfg.drivers.get(d), r)
        else {
            continue;
        };
        let row = match rows
            .iter_mut()
            .find(|row| row.stage == st.name && row.driver == driver)
        {
            Some(row) => row,
            None => {
                rows.push(Row {
                    stage: st.name.clone(),
                    driver,
                    unshielded: Tally::default(),
                    shielded: Tally::default(),
                });
                let Some(row) = rows.last_mut() else { continue };
                row
            }
        };
        row.unshielded.add(&raw);
        row.shielded.add(&shielded);
    }
    Report {
        rows,
        seconds: start.elapsed().as_secs_f64(),
    }
}
