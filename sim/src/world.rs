//! One port episode: USVs driven by the caller's demands, scripted target ships, random
//! buoys and disturbances; termination, the composite reward and the episode metrics.
//!
//! Architecture invariant: after [`World::new`] nothing here allocates — every buffer
//! is sized for the stage at construction and reused across episodes. The caller turns
//! the world into policy inputs only through [`World::sense`] (a `SensorFrame`) and the
//! protocol's `observe`.

use crate::disturbance::{Disturbance, DisturbanceConfig};
use crate::harbour;
use crate::map::{CollisionKind, Map};
use crate::metrics::{self, EncounterRecord, OwnMotion, UsvEpisode};
use crate::reward::{self, RewardConfig, RewardTerms, Role};
use crate::routing::{self, PlanConfig};
use crate::scenario::Scenario;
use crate::sensing::{Candidate, SenseCounters};
use crate::sensors::{AisClass, AisTransponder, RadarState, SensorModel};
use crate::stage::{EncounterMode, Stage};
use crate::traffic::{self, Behaviour, EncounterDraw, Target};
use crate::vessel::{self, Controller, Demand, VesselParams, VesselState};
use portpilot_onboard::colreg::{self, Encounter, EncounterParams, VesselKinematics};
use portpilot_onboard::domain::ShipDomain;
use portpilot_protocol::{MAX_WAYPOINTS, PHYSICS_SUBSTEPS, RouteFollower, TICK_PERIOD_S, Waypoint};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::sync::Arc;

/// Physics sub-steps between evaluations of the disturbance loads.
const DISTURBANCE_EVERY: u32 = 5;

/// Decision tick, s.
pub const DT: f64 = TICK_PERIOD_S as f64;

/// Settings shared by every episode of a world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Reward weights and variant.
    pub reward: RewardConfig,
    /// The USVs' ship domain (reward, metrics, encounter construction).
    pub domain: ShipDomain,
    /// COLREG classifier thresholds.
    pub encounter: EncounterParams,
    /// USV dynamics.
    pub vessel: VesselParams,
    /// Cruise speed assumed when scripting encounters, m/s. Default 2.0.
    pub cruise_speed: f64,
    /// Goal acceptance radius, m. Default 10.
    pub goal_radius: f64,
    /// Hull radius of every vessel for collisions and radar, m. Default 1.0 (a 2 m hull).
    pub hull_radius: f64,
    /// Minimum distance between spawned vessels, m. Default 40.
    pub spawn_separation: f64,
    /// The sensor model of every USV, in place of the stage's (or scenario's) preset.
    /// Default `None`.
    pub sensors: Option<SensorModel>,
    /// How the USVs' routes are planned (stage episodes; a scenario plans its own).
    pub plan: PlanConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            reward: RewardConfig::default(),
            domain: ShipDomain::default(),
            encounter: EncounterParams::default(),
            vessel: VesselParams::default(),
            cruise_speed: 2.0,
            goal_radius: 10.0,
            hull_radius: 1.0,
            spawn_separation: 40.0,
            sensors: None,
            plan: PlanConfig::default(),
        }
    }
}

/// How a USV's episode ended (or that it has not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Outcome {
    /// Still under way.
    #[default]
    Running,
    /// Reached its goal.
    Success,
    /// Collided with another vessel.
    VesselCollision,
    /// Ran onto land, a quay or a static obstacle.
    Grounding,
    /// Left the map's navigable water.
    LeftWater,
    /// Ran out of time.
    Timeout,
}

impl Outcome {
    /// Whether the episode counts as a collision (vessel, land or obstacle, or leaving
    /// navigable water, as the paper's terminal -1 groups them).
    pub fn is_collision(self) -> bool {
        matches!(
            self,
            Self::VesselCollision | Self::Grounding | Self::LeftWater
        )
    }
}

/// One learning vessel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Usv {
    /// Dynamic state.
    pub state: VesselState,
    /// Low-level controller state.
    pub ctrl: Controller,
    /// The latest demand applied.
    pub demand: Demand,
    /// Goal position, m.
    pub goal: (f64, f64),
    /// Start position, m.
    pub start: (f64, f64),
    /// Its route (the mission's waypoints, then the goal) and the active leg, advanced
    /// every tick on the position its sensor frame reports.
    pub route: RouteFollower,
    /// Still under way (not terminated).
    pub active: bool,
    /// How it ended.
    pub outcome: Outcome,
    /// Initial distance to sail along the route, m.
    pub dist0: f64,
    /// Distance still to sail along the route / `dist0`, after the latest tick.
    pub dist_norm: f64,
    /// Sum of `|cross-track distance|` over the ticks under way, m (with `ticks`: the
    /// mean cross-track error).
    pub xte_sum: f64,
    /// Largest `|cross-track distance|` so far, m.
    pub xte_max: f64,
    /// Ticks under way.
    pub ticks: u32,
    /// Sensor frame sequence.
    pub seq: u64,
    /// Smallest centre distance to any other vessel so far, m.
    pub min_pass: f64,
    /// Smallest normalised ship-domain distance of any other vessel so far (the domain
    /// of `WorldConfig::domain` turned to the own heading; below 1: inside the domain).
    pub min_domain: f64,
    /// The vessel (index in the encounter table's second axis) it collided with, if any.
    pub collided_with: Option<usize>,
    /// Reward terms of the latest tick.
    pub terms: RewardTerms,
}

impl Usv {
    /// Its voyage as a polyline, m: the start, the route's waypoints, then the goal (for
    /// pictures of the planned route).
    pub fn route_polyline(&self) -> Vec<(f64, f64)> {
        std::iter::once(self.start)
            .chain(
                self.route
                    .waypoints()
                    .iter()
                    .map(|p| (f64::from(p.x), f64::from(p.y))),
            )
            .chain(std::iter::once(self.goal))
            .collect()
    }

    /// A USV under way at `state`, bound from `start` by `waypoints` to `goal`.
    pub fn new(
        state: VesselState,
        start: (f64, f64),
        waypoints: &[(f64, f64)],
        goal: (f64, f64),
        cruise: f64,
    ) -> Self {
        let mut wps = [Waypoint::default(); MAX_WAYPOINTS];
        for (slot, &(x, y)) in wps.iter_mut().zip(waypoints) {
            *slot = Waypoint {
                x: x as f32,
                y: y as f32,
            };
        }
        let route = RouteFollower::start(
            state.x as f32,
            state.y as f32,
            wps.get(..waypoints.len().min(MAX_WAYPOINTS)).unwrap_or(&[]),
            Waypoint {
                x: goal.0 as f32,
                y: goal.1 as f32,
            },
        );
        Self {
            state,
            ctrl: Controller::default(),
            demand: Demand {
                yaw_rate: 0.0,
                surge: cruise,
            },
            goal,
            start,
            route,
            active: true,
            outcome: Outcome::Running,
            dist0: f64::from(route.remaining(state.x as f32, state.y as f32)).max(1.0),
            dist_norm: 1.0,
            xte_sum: 0.0,
            xte_max: 0.0,
            ticks: 0,
            seq: 0,
            min_pass: f64::INFINITY,
            min_domain: f64::INFINITY,
            collided_with: None,
            terms: RewardTerms::default(),
        }
    }
}

/// A static buoy added to the map for one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Buoy {
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Radius, m.
    pub r: f64,
}

/// One port world.
pub struct World {
    /// The map (shared by every world of a batch).
    pub map: Arc<Map>,
    /// The stage (for a scenario: its vessel counts, timeout and no random traffic).
    pub stage: Stage,
    /// The scenario whose vessels every episode places exactly, if any.
    pub scenario: Option<Arc<Scenario>>,
    /// Settings.
    pub cfg: WorldConfig,
    /// Learning vessels.
    pub usvs: Vec<Usv>,
    /// Target ships.
    pub targets: Vec<Target>,
    /// Buoys added this episode.
    pub buoys: Vec<Buoy>,
    /// Disturbances.
    pub disturbance: Disturbance,
    disturbance_cfg: DisturbanceConfig,
    /// Episode clock, s.
    pub time: f64,
    /// Ticks this episode.
    pub tick: u32,
    /// Episodes started (for the fixed encounter cycle).
    pub episode_index: u64,
    /// Reward of each USV in the latest tick.
    pub rewards: Vec<f64>,
    /// Whether each USV terminated in the latest tick.
    pub just_done: Vec<bool>,
    /// Encounter records, `usvs x vessels` (index `i * n_vessels + j`).
    pub encounters: Vec<Option<EncounterRecord>>,
    rng: Pcg64,
    pub(crate) sense_rng: Pcg64,
    /// The sensor model of this world's USVs.
    pub sensors: SensorModel,
    /// Each USV's radar.
    pub(crate) radars: Vec<RadarState>,
    /// Every vessel's AIS transponder (USVs then targets).
    pub(crate) transponders: Vec<AisTransponder>,
    /// The AIS reports sent in the latest tick: `(vessel, report)`.
    pub(crate) broadcast: Vec<(usize, portpilot_protocol::AisReport)>,
    /// Point targets of the radar scan being built (scratch).
    pub(crate) candidates: Vec<Candidate>,
    /// What the sensors could not fit into frames, since construction.
    pub sense_counters: SenseCounters,
    /// Every vessel as a hull (USVs then targets), refreshed after each change of state.
    hulls: Vec<Option<Hull>>,
    /// Unit vectors of the boundary rays in the body frame.
    pub(crate) boundary_dirs: [(f64, f64); portpilot_protocol::BOUNDARY_DIRS],
    /// Unit vectors (world axes) through the centres of the radar picture's cells.
    pub(crate) cell_dirs: [(f64, f64); crate::sensors::PICTURE_CELLS],
    /// The route planner's search arrays, sized to the map at construction.
    planner: routing::Planner,
}

/// A vessel seen by the others: position, velocity, heading, radius.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hull {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub heading: f64,
    pub r: f64,
    pub course: f64,
    pub speed: f64,
}

impl World {
    /// A world for a stage on its map, with the first episode spawned from `seed`.
    pub fn new(stage: &Stage, map: Arc<Map>, cfg: WorldConfig, seed: u64) -> Self {
        let disturbance_cfg = DisturbanceConfig::preset(&stage.disturbance).unwrap_or_default();
        let n_vessels = stage.usvs + stage.targets;
        let sensors = cfg
            .sensors
            .or_else(|| SensorModel::preset(&stage.sensors))
            .unwrap_or_default();
        let pool = harbour::pool_of(&stage.map).unwrap_or(&[]);
        let most_obstacles = pool
            .iter()
            .map(|m| m.obstacles().len())
            .chain([map.obstacles().len()])
            .max()
            .unwrap_or(0);
        let n_points = n_vessels + stage.extra_buoys + most_obstacles + 8;
        let mut w = Self {
            map,
            stage: stage.clone(),
            scenario: None,
            disturbance: Disturbance::new(&disturbance_cfg, seed),
            disturbance_cfg,
            usvs: Vec::with_capacity(stage.usvs),
            targets: Vec::with_capacity(stage.targets),
            buoys: Vec::with_capacity(stage.extra_buoys),
            time: 0.0,
            tick: 0,
            episode_index: 0,
            rewards: vec![0.0; stage.usvs],
            just_done: vec![false; stage.usvs],
            encounters: vec![None; stage.usvs * n_vessels],
            rng: Pcg64::seed_from_u64(seed),
            sense_rng: Pcg64::seed_from_u64(seed ^ 0x5EED_5E45),
            sensors,
            radars: Vec::with_capacity(stage.usvs),
            transponders: Vec::with_capacity(n_vessels),
            broadcast: Vec::with_capacity(n_vessels),
            candidates: Vec::with_capacity(n_points),
            sense_counters: SenseCounters::default(),
            hulls: Vec::with_capacity(n_vessels),
            boundary_dirs: core::array::from_fn(|k| {
                let a =
                    -(k as f64) * core::f64::consts::TAU / portpilot_protocol::BOUNDARY_DIRS as f64;
                (a.cos(), a.sin())
            }),
            cell_dirs: core::array::from_fn(|c| {
                let theta = (c as f64 + 0.5) * crate::sensors::CELL_WIDTH;
                (theta.cos(), theta.sin())
            }),
            planner: routing::Planner::new(),
            cfg,
        };
        w.planner.reserve(&w.map);
        for m in pool {
            w.planner.reserve(m);
        }
        w.reset(seed);
        w
    }

    /// A world whose every episode places the scenario's vessels exactly; the seed
    /// drives only the disturbances, sensor noise and erratic targets.
    pub fn from_scenario(sc: Arc<Scenario>, cfg: WorldConfig, seed: u64) -> Self {
        let stage = Stage {
            name: format!("scenario:{}", sc.name),
            map: sc.map.name().to_string(),
            usvs: sc.usvs.len(),
            targets: sc.targets.len(),
            encounters: EncounterMode::None,
            behaviours: [1.0, 0.0, 0.0],
            disturbance: "calm".to_string(),
            extra_buoys: 0,
            max_ticks: sc.max_ticks,
            route_m: [0.0, f64::INFINITY],
            sensors: "full".to_string(),
            eval_only: true,
        };
        let mut w = Self::new(&stage, Arc::clone(&sc.map), cfg, seed);
        w.disturbance_cfg = sc.disturbance;
        if w.cfg.sensors.is_none() {
            w.sensors = sc.sensors;
        }
        w.scenario = Some(sc);
        w.reset(seed);
        w
    }

    /// Vessels in the world (USVs then targets): the encounter table's second index.
    pub fn n_vessels(&self) -> usize {
        self.stage.usvs + self.stage.targets
    }

    /// Whether every USV has terminated.
    pub fn episode_over(&self) -> bool {
        self.usvs.iter().all(|u| !u.active)
    }

    /// Starts a new episode from `seed`.
    pub fn reset(&mut self, seed: u64) {
        self.rng = Pcg64::seed_from_u64(seed);
        self.sense_rng = Pcg64::seed_from_u64(seed ^ 0x5EED_5E45);
        self.disturbance = Disturbance::new(&self.disturbance_cfg, seed ^ 0xD157);
        self.time = 0.0;
        self.tick = 0;
        self.usvs.clear();
        self.targets.clear();
        self.buoys.clear();
        self.encounters.iter_mut().for_each(|e| *e = None);
        self.rewards.iter_mut().for_each(|r| *r = 0.0);
        self.just_done.iter_mut().for_each(|d| *d = false);
        if let Some(sc) = self.scenario.clone() {
            self.place_scenario(&sc);
        } else {
            // A generated-harbour stage sails a harbour of its pool each episode.
            if let Some(m) = harbour::pool_of(&self.stage.map)
                .and_then(|pool| harbour::draw(pool, &mut self.rng))
            {
                self.map = m;
            }
            for _ in 0..self.stage.usvs {
                self.spawn_usv();
            }
            for j in 0..self.stage.targets {
                self.spawn_target(j);
            }
            for _ in 0..self.stage.extra_buoys {
                self.spawn_buoy();
            }
            let model = self.sensors;
            for t in self.targets.iter_mut() {
                t.ais = model.draw_target_class(&mut self.sense_rng);
            }
        }
        self.episode_index += 1;
        self.reset_sensors();
        self.refresh_hulls();
        self.ais_tick();
    }

    /// Fresh radars for the USVs and transponders for every vessel (from `sense_rng`).
    fn reset_sensors(&mut self) {
        let model = self.sensors;
        self.radars.clear();
        for _ in 0..self.usvs.len() {
            self.radars.push(RadarState::new(&mut self.sense_rng));
        }
        self.transponders.clear();
        let n_usv = self.usvs.len();
        for v in 0..n_usv + self.targets.len() {
            let class = if v < n_usv {
                model.usv_class
            } else {
                self.targets
                    .get(v - n_usv)
                    .map_or(AisClass::None, |t| t.ais)
            };
            let mmsi = 244_000_001 + v as u32;
            self.transponders.push(AisTransponder::new(
                class,
                mmsi,
                &model.ais,
                &mut self.sense_rng,
            ));
        }
        self.broadcast.clear();
    }

    /// Rebuilds the hull cache from the USVs and targets.
    fn refresh_hulls(&mut self) {
        self.hulls.clear();
        let (cx, cy) = self.disturbance.current();
        for u in &self.usvs {
            self.hulls.push(u.active.then(|| {
                let (vx, vy) = u.state.velocity_world();
                Hull::new(
                    u.state.x,
                    u.state.y,
                    vx + cx,
                    vy + cy,
                    u.state.psi,
                    self.cfg.hull_radius,
                )
            }));
        }
        for t in &self.targets {
            self.hulls.push(t.active.then(|| {
                let (vx, vy) = t.velocity();
                Hull::new(t.x, t.y, vx, vy, t.course, t.radius)
            }));
        }
    }

    fn far_from_vessels(&self, x: f64, y: f64, sep: f64) -> bool {
        self.usvs
            .iter()
            .all(|u| (u.start.0 - x).hypot(u.start.1 - y) >= sep)
            && self.targets.iter().all(|t| (t.x - x).hypot(t.y - y) >= sep)
    }

    fn spawn_usv(&mut self) {
        let map = Arc::clone(&self.map);
        let routes = map.routes();
        let [lo, hi] = self.stage.route_m;
        // (start, goal, route) of the draw kept so far.
        type Draw = ((f64, f64), (f64, f64), routing::Plan);
        let mut best: Option<Draw> = None;
        for attempt in 0..200 {
            let Some(route) = routes.get(self.rng.random_range(0..routes.len().max(1))) else {
                break;
            };
            // Routes are usable in both directions.
            let (a, b) = if self.rng.random::<bool>() {
                (&route.start, &route.goal)
            } else {
                (&route.goal, &route.start)
            };
            let (Some(za), Some(zb)) = (map.zone(a), map.zone(b)) else {
                continue;
            };
            let (Some(s), Some(g)) = (
                map.sample_in_zone(za, &mut self.rng, 8.0, 20),
                map.sample_in_zone(zb, &mut self.rng, 8.0, 20),
            ) else {
                continue;
            };
            let len = (g.0 - s.0).hypot(g.1 - s.1);
            let separated = self.far_from_vessels(s.0, s.1, self.cfg.spawn_separation)
                && self
                    .usvs
                    .iter()
                    .all(|u| (u.goal.0 - g.0).hypot(u.goal.1 - g.1) >= 2.0 * self.cfg.goal_radius);
            if !separated {
                continue;
            }
            let in_range = (lo..=hi).contains(&len);
            if !(in_range || attempt > 150 || best.is_none()) {
                continue;
            }
            // A start and goal no route joins are drawn again.
            let Ok(plan) = self.planner.plan(&map, s, g, &self.cfg.plan) else {
                continue;
            };
            best = Some((s, g, plan));
            if in_range || attempt > 150 {
                break;
            }
        }
        let Some((s, g, plan)) = best else { return };
        let waypoints = plan.waypoints();
        let first = waypoints.first().copied().unwrap_or(g);
        let bearing = (first.1 - s.1).atan2(first.0 - s.0);
        let psi = traffic::wrap_pi(bearing + self.rng.random_range(-0.25..0.25));
        let state = VesselState {
            x: s.0,
            y: s.1,
            psi,
            u: self.cfg.cruise_speed,
            ..VesselState::default()
        };
        self.usvs
            .push(Usv::new(state, s, waypoints, g, self.cfg.cruise_speed));
    }

    fn place_scenario(&mut self, sc: &Scenario) {
        for u in &sc.usvs {
            let state = VesselState {
                x: u.start.0,
                y: u.start.1,
                psi: u.heading,
                u: self.cfg.cruise_speed,
                ..VesselState::default()
            };
            self.usvs.push(Usv::new(
                state,
                u.start,
                &u.waypoints,
                u.goal,
                self.cfg.cruise_speed,
            ));
        }
        for t in &sc.targets {
            let mut tg = Target::new(
                t.start.0,
                t.start.1,
                t.course,
                t.speed,
                t.behaviour,
                t.radius,
            );
            for (slot, &wp) in tg.waypoints.iter_mut().zip(&t.waypoints) {
                *slot = wp;
            }
            tg.n_waypoints = t.waypoints.len().min(traffic::MAX_WAYPOINTS);
            tg.erratic_timer = self.rng.random_range(15.0..40.0);
            tg.ais = t.ais;
            self.targets.push(tg);
        }
    }

    fn pick_behaviour(&mut self) -> Behaviour {
        let [a, b, c] = self.stage.behaviours;
        let u = self.rng.random_range(0.0..(a + b + c).max(1e-9));
        if u < a {
            Behaviour::KeepCourse
        } else if u < a + b {
            Behaviour::Colreg
        } else {
            Behaviour::Erratic
        }
    }

    fn pick_encounter(&mut self, j: usize) -> Encounter {
        match self.stage.encounters {
            EncounterMode::None => Encounter::None,
            EncounterMode::Fixed => {
                let k = (self.episode_index as usize + j) % traffic::SCRIPTED.len();
                traffic::SCRIPTED
                    .get(k)
                    .copied()
                    .unwrap_or(Encounter::HeadOn)
            }
            EncounterMode::Random => {
                let k = self.rng.random_range(0..traffic::SCRIPTED.len());
                traffic::SCRIPTED
                    .get(k)
                    .copied()
                    .unwrap_or(Encounter::HeadOn)
            }
            EncounterMode::Mixed => {
                let k = self.rng.random_range(0..traffic::SCRIPTED_MIXED.len());
                traffic::SCRIPTED_MIXED
                    .get(k)
                    .copied()
                    .unwrap_or(Encounter::HeadOn)
            }
        }
    }

    /// Whether the straight path from `a` to `b` stays in navigable water with `clear` m.
    fn path_clear(&self, a: (f64, f64), b: (f64, f64), clear: f64) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = (len / 8.0).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let f = k as f64 / n as f64;
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            self.map.is_navigable(x, y) && self.map.clearance(x, y, clear) >= clear
        })
    }

    fn spawn_target(&mut self, j: usize) {
        if self.usvs.is_empty() {
            return;
        }
        let k = j % self.usvs.len();
        let Some(usv) = self.usvs.get(k).copied() else {
            return;
        };
        let mut kind = self.pick_encounter(j);
        if kind == Encounter::None {
            return;
        }
        let behaviour = self.pick_behaviour();
        let cruise = self.cfg.cruise_speed;
        // Encounters are staged on the first leg of the route.
        let first = usv.route.active_point();
        let (fx, fy) = (f64::from(first.x), f64::from(first.y));
        let theta = (fy - usv.start.1).atan2(fx - usv.start.0);
        let route_time = dist(fx - usv.start.0, fy - usv.start.1).max(1.0) / cruise;
        let leg = traffic::Leg {
            x: usv.start.0,
            y: usv.start.1,
            course: theta,
            speed: cruise,
        };
        let half_width = f64::from(self.cfg.domain.port.min(self.cfg.domain.starboard));
        for attempt in 0..90 {
            // In narrow waters a type may not fit this route: random and mixed traffic
            // draws another type after 30 failed placements.
            if attempt > 0 && attempt % 30 == 0 && self.stage.encounters != EncounterMode::Fixed {
                kind = self.pick_encounter(j);
            }
            let (t_lo, t_hi) = traffic::conflict_time_range(kind);
            let d = EncounterDraw {
                time: self.rng.random(),
                angle: self.rng.random(),
                speed: self.rng.random(),
                miss: self.rng.random(),
            };
            let t_max = t_hi.min(0.8 * route_time);
            let t_c = if t_max <= t_lo {
                t_max
            } else {
                t_lo + (t_max - t_lo) * d.time
            };
            let miss = (d.miss - 0.5) * 0.6 * half_width;
            let (tx, ty, course, speed) = traffic::encounter_geometry(kind, &leg, t_c, &d, miss);
            let meet = (
                tx + speed * t_c * course.cos(),
                ty + speed * t_c * course.sin(),
            );
            let beyond = (
                meet.0 + speed * 30.0 * course.cos(),
                meet.1 + speed * 30.0 * course.sin(),
            );
            if !self.far_from_vessels(tx, ty, self.cfg.spawn_separation)
                || !self.path_clear((tx, ty), meet, 4.0)
                || !self.path_clear(meet, beyond, 2.0)
            {
                continue;
            }
            let mut t = Target::new(tx, ty, course, speed, behaviour, self.cfg.hull_radius);
            t.scripted = Some((kind, k));
            t.erratic_timer = self.rng.random_range(15.0..40.0);
            self.targets.push(t);
            return;
        }
    }

    fn spawn_buoy(&mut self) {
        let b = self.map.extent();
        for _ in 0..50 {
            let x = self.rng.random_range(b.min_x..b.max_x);
            let y = self.rng.random_range(b.min_y..b.max_y);
            if !self.map.is_navigable(x, y) || self.map.clearance(x, y, 6.0) < 6.0 {
                continue;
            }
            let far = self.usvs.iter().all(|u| {
                (u.start.0 - x).hypot(u.start.1 - y) > 30.0
                    && (u.goal.0 - x).hypot(u.goal.1 - y) > 30.0
            }) && self.targets.iter().all(|t| (t.x - x).hypot(t.y - y) > 30.0);
            if far {
                self.buoys.push(Buoy { x, y, r: 1.0 });
                return;
            }
        }
    }

    /// Every vessel as a hull: USVs (active or not, by index) then targets.
    pub(crate) fn hull(&self, v: usize) -> Option<Hull> {
        self.hulls.get(v).copied().flatten()
    }

    /// Number of hull slots (`usvs.len() + targets.len()`).
    pub(crate) fn n_hulls(&self) -> usize {
        self.usvs.len() + self.targets.len()
    }

    /// Advances one decision tick with one demand per USV (inactive USVs' are ignored).
    pub fn step(&mut self, demands: &[Demand]) {
        let dt_sub = DT / f64::from(PHYSICS_SUBSTEPS);
        // Positions before the tick, for swept collision checks.
        let mut before = [(0.0f64, 0.0f64); crate::MAX_VESSELS];
        for (v, slot) in before.iter_mut().enumerate().take(self.n_hulls()) {
            if let Some(h) = self.hull(v) {
                *slot = (h.x, h.y);
            }
        }
        // The disturbance advances first; forces are then evaluated inside the tick
        // (gusts interpolated across it).
        let t0 = self.disturbance.time();
        self.disturbance.advance(DT);
        for (i, u) in self.usvs.iter_mut().enumerate() {
            if !u.active {
                continue;
            }
            u.demand = demands.get(i).copied().unwrap_or(Demand {
                yaw_rate: 0.0,
                surge: 0.0,
            });
            let mut env = crate::vessel::EnvForces::ZERO;
            for s in 0..PHYSICS_SUBSTEPS {
                // Disturbance loads are sampled at 4 Hz (every fifth 0.05 s sub-step):
                // gusts (8 s time constant) and the wave-drift envelope (periods of
                // several wave periods) are smooth on that scale.
                if s % DISTURBANCE_EVERY == 0 {
                    let t = t0 + f64::from(s) * dt_sub;
                    env = self.disturbance.forces(t, &u.state, &self.cfg.vessel);
                }
                vessel::step(
                    &self.cfg.vessel,
                    &mut u.ctrl,
                    &mut u.state,
                    u.demand,
                    &env,
                    dt_sub,
                );
            }
        }
        self.step_targets();
        self.time += DT;
        self.tick += 1;
        self.refresh_hulls();
        self.terminate_and_reward(&before);
        self.update_encounters(&before);
        self.refresh_hulls();
        self.ais_tick();
    }

    fn step_targets(&mut self) {
        let n_usv = self.usvs.len();
        for j in 0..self.targets.len() {
            let Some(t) = self.targets.get(j).copied() else {
                continue;
            };
            if !t.active {
                continue;
            }
            let mut t = t;
            match t.behaviour {
                Behaviour::KeepCourse => {}
                Behaviour::Colreg => t.giving_way = self.target_gives_way(&t, n_usv + j),
                Behaviour::Erratic => {
                    t.erratic_timer -= DT;
                    if t.erratic_timer <= 0.0 {
                        t.base_course =
                            traffic::wrap_pi(t.base_course + self.rng.random_range(-0.7..0.7));
                        t.base_speed =
                            (t.base_speed * self.rng.random_range(0.6..1.3)).clamp(0.3, 3.0);
                        t.erratic_timer = self.rng.random_range(15.0..40.0);
                    }
                }
            }
            t.advance(DT);
            // Targets leave the world at the map edge or before running aground: they are
            // scripted traffic, not learners.
            if !self.map.is_navigable(t.x, t.y) || self.map.clearance(t.x, t.y, 3.0) < 3.0 {
                t.active = false;
            }
            if let Some(slot) = self.targets.get_mut(j) {
                *slot = t;
            }
        }
    }

    /// Whether a COLREG-following target is the give-way vessel to any vessel at risk.
    fn target_gives_way(&self, t: &Target, self_index: usize) -> bool {
        let me = VesselKinematics {
            x: t.x as f32,
            y: t.y as f32,
            course: t.course as f32,
            speed: t.speed as f32,
        };
        (0..self.n_hulls())
            .filter(|&v| v != self_index)
            .filter_map(|v| self.hull(v))
            .any(|h| {
                let other = kinematics(&h);
                matches!(
                    colreg::classify(&me, &other, &self.cfg.encounter),
                    Encounter::HeadOn | Encounter::CrossingGiveWay | Encounter::Overtaking
                )
            })
    }

    fn terminate_and_reward(&mut self, before: &[(f64, f64); crate::MAX_VESSELS]) {
        let cfg = self.cfg.reward;
        for i in 0..self.usvs.len() {
            if let Some(d) = self.just_done.get_mut(i) {
                *d = false;
            }
            if let Some(r) = self.rewards.get_mut(i) {
                *r = 0.0;
            }
            let Some(u) = self.usvs.get(i).copied() else {
                continue;
            };
            if !u.active {
                continue;
            }
            let (x, y) = (u.state.x, u.state.y);
            let p0 = before.get(i).copied().unwrap_or((x, y));
            // Nearest vessel and swept collision over the tick.
            let mut nearest = f64::INFINITY;
            let mut nearest_domain = f64::INFINITY;
            // The vessel hit (the deepest contact over the tick), if any.
            let mut hit: Option<(usize, f64)> = None;
            for v in 0..self.n_hulls() {
                if v == i {
                    continue;
                }
                let Some(h) = self.hull(v) else { continue };
                let q0 = before.get(v).copied().unwrap_or((h.x, h.y));
                let d_end = dist(h.x - x, h.y - y);
                let d_min = swept_min_distance(p0, (x, y), q0, (h.x, h.y));
                nearest = nearest.min(d_end);
                let (bx, by) = portpilot_protocol::frame::world_to_body(
                    (h.x - x) as f32,
                    (h.y - y) as f32,
                    u.state.psi as f32,
                );
                nearest_domain =
                    nearest_domain.min(f64::from(self.cfg.domain.normalized_distance(bx, by)));
                let depth = self.cfg.hull_radius + h.r - d_min;
                if depth > 0.0 && hit.is_none_or(|(_, d)| depth > d) {
                    hit = Some((v, depth));
                }
            }
            let collided = hit.is_some();
            let buoy_hit = self
                .buoys
                .iter()
                .any(|b| dist(b.x - x, b.y - y) < b.r + self.cfg.hull_radius);
            let outcome = if collided {
                Outcome::VesselCollision
            } else if buoy_hit {
                Outcome::Grounding
            } else if let Some(kind) = self.map.collides(x, y, self.cfg.hull_radius) {
                match kind {
                    CollisionKind::OutOfBounds => Outcome::LeftWater,
                    CollisionKind::Land | CollisionKind::Obstacle => Outcome::Grounding,
                }
            } else if dist(u.goal.0 - x, u.goal.1 - y) < self.cfg.goal_radius {
                Outcome::Success
            } else if u.ticks + 1 >= self.stage.max_ticks {
                Outcome::Timeout
            } else {
                Outcome::Running
            };
            // The route on the position the vessel's frame reports.
            let mut route = u.route;
            let (fx, fy) = (x as f32, y as f32);
            route.update(fx, fy);
            let dist_norm = f64::from(route.remaining(fx, fy)) / u.dist0;
            let xte_signed = f64::from(route.cross_track(fx, fy));
            let xte = xte_signed.abs();
            let aim = route.look_ahead(fx, fy, cfg.look_ahead_m as f32);
            let psi_d = (f64::from(aim.y) - y).atan2(f64::from(aim.x) - x);
            let terms = RewardTerms {
                yaw: reward::heading(&cfg, u.state.psi, psi_d),
                dist: reward::progress(&cfg, u.dist_norm, dist_norm),
                xte: reward::cross_track(&cfg, xte_signed),
                reg: self.regulation_term(i) + self.early_regulation_term(i),
                prox: reward::proximity(&cfg, nearest),
                terminal: match outcome {
                    Outcome::Running => 0.0,
                    Outcome::Success => cfg.success,
                    Outcome::Timeout => cfg.timeout,
                    _ => cfg.collision,
                },
            };
            let r = terms.total(cfg.variant);
            if let Some(slot) = self.rewards.get_mut(i) {
                *slot = r;
            }
            if let Some(u) = self.usvs.get_mut(i) {
                u.terms = terms;
                u.route = route;
                u.dist_norm = dist_norm;
                u.xte_sum += xte;
                u.xte_max = u.xte_max.max(xte);
                u.ticks += 1;
                u.min_pass = u.min_pass.min(nearest);
                u.min_domain = u.min_domain.min(nearest_domain);
                if outcome == Outcome::VesselCollision {
                    u.collided_with = hit.map(|(v, _)| v);
                }
                if outcome != Outcome::Running {
                    u.active = false;
                    u.outcome = outcome;
                    if let Some(d) = self.just_done.get_mut(i) {
                        *d = true;
                    }
                }
            }
        }
    }

    /// The early signed part of `r_reg` of USV `i` (see the reward module): for every
    /// vessel at risk of collision and still approaching, from the own course over
    /// ground.
    fn early_regulation_term(&self, i: usize) -> f64 {
        let c = &self.cfg.reward;
        if c.w_action == 0.0
            && c.w_cross_ahead == 0.0
            && c.w_stand_on == 0.0
            && c.w_clearance == 0.0
        {
            return 0.0;
        }
        let (Some(u), Some(me)) = (self.usvs.get(i), self.hull(i)) else {
            return 0.0;
        };
        let own = kinematics(&me);
        let mut total = 0.0;
        for v in (0..self.n_hulls()).filter(|&v| v != i) {
            let Some(h) = self.hull(v) else { continue };
            let other = kinematics(&h);
            let role = match colreg::classify(&own, &other, &self.cfg.encounter) {
                Encounter::HeadOn => Role::HeadOn,
                Encounter::CrossingGiveWay => Role::GiveWayCrossing,
                Encounter::CrossingStandOn | Encounter::OvertakenBy => Role::StandOn,
                Encounter::Overtaking | Encounter::Parallel => Role::KeepClear,
                Encounter::None => continue,
            };
            let cpa = colreg::cpa_between(&own, &other);
            if cpa.tcpa_s <= 0.0 {
                continue;
            }
            // Own position relative to the other at the predicted closest approach, along
            // the other's course: positive is ahead of its bow.
            let t = f64::from(cpa.tcpa_s);
            let (ex, ey) = (
                me.x + me.vx * t - (h.x + h.vx * t),
                me.y + me.vy * t - (h.y + h.vy * t),
            );
            let ahead = ex * h.course.cos() + ey * h.course.sin() > 0.0;
            total += reward::early_regulation(c, role, u.state.r, ahead, f64::from(cpa.dcpa_m), t);
        }
        total
    }

    /// `r_reg` of USV `i` (see the reward module).
    fn regulation_term(&self, i: usize) -> f64 {
        let Some(u) = self.usvs.get(i) else {
            return 0.0;
        };
        let s = &u.state;
        let dom = &self.cfg.domain;
        let w = self.cfg.reward.w_reg;
        let own = VesselKinematics {
            x: s.x as f32,
            y: s.y as f32,
            course: s.psi as f32,
            speed: s.speed() as f32,
        };
        let mut total = 0.0;
        for v in 0..self.n_hulls() {
            if v == i {
                continue;
            }
            let Some(h) = self.hull(v) else { continue };
            let (bx, by) = portpilot_protocol::frame::world_to_body(
                (h.x - s.x) as f32,
                (h.y - s.y) as f32,
                s.psi as f32,
            );
            let n = dom.normalized_distance(bx, by);
            if n >= 1.0 {
                continue;
            }
            let iota = f64::from(1.0 - n);
            let kind = colreg::classify_geometry(&own, &kinematics(&h), &self.cfg.encounter);
            let factor = match kind {
                Encounter::HeadOn => 1.0 + if by < 0.0 { 1.0 } else { 0.0 },
                Encounter::CrossingGiveWay => 1.0 + if s.r > 0.02 { 1.0 } else { 0.0 },
                Encounter::CrossingStandOn => 1.0 + (s.r.abs() / 0.35).min(1.0),
                Encounter::Overtaking | Encounter::OvertakenBy => {
                    1.0 + if bx > 0.0 { 1.0 } else { 0.0 }
                }
                Encounter::Parallel | Encounter::None => 1.0,
            };
            total -= w * iota * factor;
        }
        total
    }

    /// Folds the tick into every USV's encounter records, from each USV's motion over
    /// ground since `before` (positions before the tick).
    fn update_encounters(&mut self, before: &[(f64, f64); crate::MAX_VESSELS]) {
        let n_vessels = self.n_vessels();
        let mut others = [None; crate::MAX_VESSELS];
        for (v, slot) in others.iter_mut().enumerate().take(self.n_hulls()) {
            *slot = self.hull(v).map(|h| h_state(&h));
        }
        for i in 0..self.usvs.len() {
            let Some(u) = self.usvs.get(i).copied() else {
                continue;
            };
            // Records keep updating on the tick the USV terminates, then freeze.
            if !u.active && !self.just_done.get(i).copied().unwrap_or(false) {
                continue;
            }
            let prev = before.get(i).copied().unwrap_or((u.state.x, u.state.y));
            let own = OwnMotion::over_tick(prev, &u.state, DT);
            // The USV itself is no other vessel.
            let own_slot = others.get_mut(i).and_then(Option::take);
            if let Some(slots) = self.encounters.get_mut(i * n_vessels..(i + 1) * n_vessels) {
                metrics::track_encounters(
                    slots,
                    self.tick,
                    &own,
                    &others,
                    u.collided_with,
                    &self.cfg.encounter,
                );
            }
            if let Some(slot) = others.get_mut(i) {
                *slot = own_slot;
            }
        }
    }

    /// The episode records of every USV (call when the episode is over).
    pub fn episode_results(&self, out: &mut Vec<UsvEpisode>) {
        let n_vessels = self.n_vessels();
        for (i, u) in self.usvs.iter().enumerate() {
            let recs = self
                .encounters
                .get(i * n_vessels..(i + 1) * n_vessels)
                .unwrap_or(&[]);
            out.push(UsvEpisode::from_records(
                u,
                recs,
                self.usvs.len(),
                &self.cfg,
            ));
        }
    }
}

/// A hull's state in the form the encounter records use.
pub(crate) fn h_state(h: &Hull) -> crate::metrics::OtherState {
    crate::metrics::OtherState {
        x: h.x,
        y: h.y,
        heading: h.heading,
        vx: h.vx,
        vy: h.vy,
        course: h.course,
        speed: h.speed,
    }
}

fn kinematics(h: &Hull) -> VesselKinematics {
    VesselKinematics {
        x: h.x as f32,
        y: h.y as f32,
        course: h.course as f32,
        speed: h.speed as f32,
    }
}

impl Hull {
    fn new(x: f64, y: f64, vx: f64, vy: f64, heading: f64, r: f64) -> Self {
        let speed = dist(vx, vy);
        let course = if speed > 0.05 { vy.atan2(vx) } else { heading };
        Self {
            x,
            y,
            vx,
            vy,
            heading,
            r,
            course,
            speed,
        }
    }
}

/// Euclidean norm (faster than `hypot`, and exact enough for metres).
#[inline(always)]
pub(crate) fn dist(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

/// Smallest distance between two points moving linearly over the same interval.
pub fn swept_min_distance(p0: (f64, f64), p1: (f64, f64), q0: (f64, f64), q1: (f64, f64)) -> f64 {
    let (dx0, dy0) = (q0.0 - p0.0, q0.1 - p0.1);
    let (dx1, dy1) = (q1.0 - p1.0, q1.1 - p1.1);
    let (ex, ey) = (dx1 - dx0, dy1 - dy0);
    let ee = ex * ex + ey * ey;
    let s = if ee > 1e-12 {
        (-(dx0 * ex + dy0 * ey) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(dx0 + s * ex, dy0 + s * ey)
}
