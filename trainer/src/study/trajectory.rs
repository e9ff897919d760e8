//! Trajectories for the report's pictures: one episode of a stage driven by a trained
//! pilot, every vessel's track recorded, and the picture drawn with
//! [`crate::figure::MapPlot`].

use crate::eval::{Pilot, PilotInput};
use crate::figure::{Color, MapArea, MapPlot, MarkerKind, PathKind, series_color};

const OBSTACLE: Color = Color::hex(0x7f7f7f);

/// Decision tick, s.
const TICK_S: f64 = portpilot_protocol::TICK_PERIOD_S as f64;
use anyhow::{Context, Result};
use portpilot_onboard::colreg::Encounter;
use portpilot_protocol::{ACTION_DIM, MAX_TRACKS, OBS_DIM, RouteFollower, SensorFrame, Track};
use portpilot_sim::map::{Map, Shape};
use portpilot_sim::perception::Perception;
use portpilot_sim::stage::Stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{Outcome, World, WorldConfig};
use std::sync::Arc;

/// A recorded episode.
#[derive(Debug, Clone)]
pub struct Trajectory {
    /// Stage name.
    pub stage: String,
    /// The map.
    pub map: Arc<Map>,
    /// Each USV's positions, its start, goal and outcome.
    pub usvs: Vec<UsvTrack>,
    /// Each target's planned path (start and waypoints), actual track and scripted
    /// encounter.
    pub targets: Vec<TargetTrack>,
    /// Buoys of the episode `(x, y, r)`.
    pub buoys: Vec<(f64, f64, f64)>,
    /// Ticks run.
    pub ticks: u32,
}

/// One USV of a [`Trajectory`].
#[derive(Debug, Clone)]
pub struct UsvTrack {
    /// Positions, one per tick while under way.
    pub track: Vec<(f64, f64)>,
    /// Start.
    pub start: (f64, f64),
    /// Goal.
    pub goal: (f64, f64),
    /// Its planned route: start, waypoints, goal.
    pub route: Vec<(f64, f64)>,
    /// How the episode ended.
    pub outcome: Outcome,
}

/// One target ship of a [`Trajectory`].
#[derive(Debug, Clone)]
pub struct TargetTrack {
    /// Its scripted plan: spawn point then waypoints.
    pub planned: Vec<(f64, f64)>,
    /// Where it went.
    pub track: Vec<(f64, f64)>,
    /// The encounter it was scripted for (`None`: background traffic).
    pub encounter: Option<Encounter>,
}

/// Runs the episode of `stage` seeded `seed` with `pilot` driving every USV, as the
/// world's episode number `index` (stages with fixed encounters cycle their type by it).
///
/// # Errors
///
/// If the stage's map does not load.
pub fn record(pilot: &mut dyn Pilot, stage: &Stage, seed: u64, index: u64) -> Result<Trajectory> {
    let map = Arc::new(
        portpilot_sim::map::builtin(&stage.map)
            .with_context(|| format!("map of stage {}", stage.name))?,
    );
    let mut w = World::new(stage, Arc::clone(&map), WorldConfig::default(), seed);
    w.episode_index = index;
    w.reset(seed);
    let n = w.usvs.len();
    let spec = pilot.action_spec();
    for a in 0..n {
        pilot.reset(a);
    }
    let mut usvs: Vec<UsvTrack> = w
        .usvs
        .iter()
        .map(|u| UsvTrack {
            track: vec![(u.state.x, u.state.y)],
            start: u.start,
            goal: u.goal,
            route: u.route_polyline(),
            outcome: u.outcome,
        })
        .collect();
    let mut targets: Vec<TargetTrack> = w
        .targets
        .iter()
        .map(|t| {
            let mut planned = vec![(t.x, t.y)];
            let wps = &t.waypoints[..t.n_waypoints.min(t.waypoints.len())];
            if wps.is_empty() {
                // No waypoints: the plan is the base course, as far as the stage's
                // timeout would take it.
                let reach = t.base_speed * f64::from(stage.max_ticks) * TICK_S;
                planned.push((
                    t.x + reach * t.base_course.cos(),
                    t.y + reach * t.base_course.sin(),
                ));
            } else {
                planned.extend_from_slice(wps);
            }
            TargetTrack {
                planned,
                track: vec![(t.x, t.y)],
                encounter: t.scripted.map(|(k, _)| k),
            }
        })
        .collect();
    let mut obs = vec![0.0f32; n * OBS_DIM];
    let mut frames = vec![SensorFrame::default(); n];
    let mut perception = vec![Perception::new(); n];
    let mut tracks = vec![[Track::default(); MAX_TRACKS]; n];
    let mut routes = vec![RouteFollower::default(); n];
    let mut actions = vec![0.0f32; n * ACTION_DIM];
    let mut demands = vec![
        Demand {
            yaw_rate: 0.0,
            surge: 0.0
        };
        n
    ];
    let mut one = [0.0f32; OBS_DIM];
    while !w.episode_over() {
        for i in 0..n {
            let dst = &mut obs[i * OBS_DIM..(i + 1) * OBS_DIM];
            if w.usvs[i].active {
                perception[i].perceive(&mut w, i, &mut frames[i], &mut one);
                tracks[i] = perception[i].tracks;
                routes[i] = perception[i].route;
                dst.copy_from_slice(&one);
            } else {
                dst.fill(0.0);
                perception[i].clear();
                tracks[i] = [Track::default(); MAX_TRACKS];
                routes[i] = RouteFollower::default();
                frames[i] = SensorFrame::default();
            }
        }
        pilot.act(
            &PilotInput {
                obs: &obs,
                frames: &frames,
                tracks: &tracks,
                routes: &routes,
            },
            &mut actions,
        );
        for (i, d) in demands.iter_mut().enumerate() {
            let a = [actions[i * ACTION_DIM], actions[i * ACTION_DIM + 1]];
            let (yaw_rate, surge) = if pilot.physical() {
                (a[0], a[1])
            } else {
                spec.to_demands(a)
            };
            *d = Demand {
                yaw_rate: f64::from(yaw_rate),
                surge: f64::from(surge),
            };
        }
        let was_active: Vec<bool> = w.usvs.iter().map(|u| u.active).collect();
        w.step(&demands);
        for ((t, u), was) in usvs.iter_mut().zip(&w.usvs).zip(was_active) {
            if was {
                t.track.push((u.state.x, u.state.y));
            }
            t.outcome = u.outcome;
        }
        for (t, s) in targets.iter_mut().zip(&w.targets) {
            if s.active {
                t.track.push((s.x, s.y));
            }
        }
    }
    // A plan without waypoints is the base course: draw it as far as the episode went.
    for (t, s) in targets.iter_mut().zip(&w.targets) {
        if s.n_waypoints == 0 && t.planned.len() == 2 {
            let (x0, y0) = t.planned[0];
            let reach = s.base_speed * f64::from(w.tick) * TICK_S;
            t.planned[1] = (
                x0 + reach * s.base_course.cos(),
                y0 + reach * s.base_course.sin(),
            );
        }
    }
    Ok(Trajectory {
        stage: stage.name.clone(),
        map,
        usvs,
        targets,
        buoys: w.buoys.iter().map(|b| (b.x, b.y, b.r)).collect(),
        ticks: w.tick,
    })
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "goal",
        Outcome::Timeout => "timeout",
        Outcome::Running => "running",
        _ => "collision",
    }
}

/// The picture of a trajectory: land, obstacles and buoys, each target's planned path
/// (dashed), every USV's trajectory (solid) with its start and goal, and each USV's
/// planned route (the voyage plan it steers along in empty water; dotted).
pub fn plot(t: &Trajectory, title: &str) -> MapPlot {
    let map = &t.map;
    let pts = |p: &[[f64; 2]]| p.iter().map(|&[x, y]| (x, y)).collect::<Vec<_>>();
    let mut plot = MapPlot::new(title).area(MapArea::water("water", pts(&map.bounds().points)));
    // One legend entry per kind of area.
    for (k, land) in map.land().iter().enumerate() {
        let name = if k == 0 { "land" } else { "" };
        plot = plot.area(MapArea::land(name, pts(&land.polygon.points)));
    }
    let mut moored = false;
    for o in map.obstacles() {
        match &o.shape {
            Shape::Polygon(p) => {
                let name = if moored { "" } else { "moored craft" };
                moored = true;
                plot = plot.area(MapArea::new(name, pts(&p.points), OBSTACLE));
            }
            Shape::Circle(c) => plot = plot.buoy((c.x, c.y), c.radius),
        }
    }
    // The view: everything that moved, with a margin, kept inside the map.
    let e = map.extent();
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    let mut grow = |p: (f64, f64)| {
        if p.0.is_finite() && p.1.is_finite() {
            lo = (lo.0.min(p.0), lo.1.min(p.1));
            hi = (hi.0.max(p.0), hi.1.max(p.1));
        }
    };
    for u in &t.usvs {
        u.track.iter().copied().for_each(&mut grow);
        grow(u.start);
        grow(u.goal);
    }
    for tg in &t.targets {
        tg.track.iter().copied().for_each(&mut grow);
    }
    if lo.0.is_finite() {
        let pad = 0.15 * (hi.0 - lo.0).max(hi.1 - lo.1).max(200.0);
        plot = plot.view(
            ((lo.0 - pad).max(e.min_x), (lo.1 - pad).max(e.min_y)),
            ((hi.0 + pad).min(e.max_x), (hi.1 + pad).min(e.max_y)),
        );
    }
    for &(x, y, r) in &t.buoys {
        plot = plot.buoy((x, y), r);
    }
    for (k, tg) in t.targets.iter().enumerate() {
        let name = tg.encounter.map_or_else(
            || format!("target {k} (traffic)"),
            |e| format!("target {k}: {}", e.name()),
        );
        plot = plot.path(name, PathKind::Planned, tg.planned.clone());
    }
    for (i, u) in t.usvs.iter().enumerate() {
        plot = plot.path(
            if i == 0 { "planned route" } else { "" },
            PathKind::Baseline,
            u.route.clone(),
        );
    }
    for (i, u) in t.usvs.iter().enumerate() {
        let c = series_color(i);
        plot = plot
            .path(
                format!("USV {i} ({})", outcome_name(u.outcome)),
                PathKind::Own,
                u.track.clone(),
            )
            .marker(MarkerKind::Start, u.start, Some(c), "")
            .marker(MarkerKind::Goal, u.goal, Some(c), "");
    }
    plot
}
