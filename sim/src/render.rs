//! Episode pictures: runs one episode with a scripted or random controller, recording
//! every vessel's track, and draws the map and the tracks as SVG.

use crate::map::{Map, Shape};
use crate::stage::Stage;
use crate::vessel::Demand;
use crate::world::{Outcome, Usv, World, WorldConfig};
use rand::{RngExt, SeedableRng};
use std::fmt::Write as _;
use std::sync::Arc;

/// The controller that drives the USVs in a rendered episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Steers along its route, for the active leg's end, at cruise speed, avoiding
    /// nothing: the no-traffic baseline path, and a demonstration that scripted targets
    /// conflict.
    Goal,
    /// Uniform random demands.
    Random,
}

/// The demand of the route-following, non-avoiding controller for a USV.
pub fn goal_seeking(u: &crate::world::Usv, cruise: f64) -> Demand {
    let s = &u.state;
    let aim = u.route.active_point();
    let psi_d = (f64::from(aim.y) - s.y).atan2(f64::from(aim.x) - s.x);
    let err = crate::traffic::wrap_pi(psi_d - s.psi);
    Demand {
        yaw_rate: (0.8 * err).clamp(-0.35, 0.35),
        surge: cruise,
    }
}

/// A recorded episode.
pub struct Episode {
    /// The map.
    pub map: Arc<Map>,
    /// Stage name.
    pub stage: String,
    /// Each USV's positions, one per tick, and its outcome.
    pub usv_tracks: Vec<(Vec<(f64, f64)>, Outcome)>,
    /// Each USV's goal.
    pub goals: Vec<(f64, f64)>,
    /// Each USV's planned route: start, waypoints, goal.
    pub routes: Vec<Vec<(f64, f64)>>,
    /// Each target's positions while active, and its scripted encounter name.
    pub target_tracks: Vec<(Vec<(f64, f64)>, &'static str)>,
    /// Buoys of the episode.
    pub buoys: Vec<(f64, f64, f64)>,
    /// Ticks run.
    pub ticks: u32,
}

/// Runs one episode of `stage` from `seed` under a controller.
pub fn run_episode(
    stage: &Stage,
    map: Arc<Map>,
    cfg: &WorldConfig,
    seed: u64,
    control: Control,
) -> Episode {
    let mut w = World::new(stage, Arc::clone(&map), cfg.clone(), seed);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0xC0FFEE);
    let mut usv_tracks: Vec<Vec<(f64, f64)>> = w
        .usvs
        .iter()
        .map(|u| vec![(u.state.x, u.state.y)])
        .collect();
    let mut target_tracks: Vec<Vec<(f64, f64)>> =
        w.targets.iter().map(|t| vec![(t.x, t.y)]).collect();
    let mut demands = vec![
        Demand {
            yaw_rate: 0.0,
            surge: 0.0
        };
        w.usvs.len()
    ];
    while !w.episode_over() {
        for (d, u) in demands.iter_mut().zip(&w.usvs) {
            *d = match control {
                Control::Goal => goal_seeking(u, cfg.cruise_speed),
                Control::Random => Demand {
                    yaw_rate: rng.random_range(-0.35..0.35),
                    surge: rng.random_range(0.0..2.5),
                },
            };
        }
        w.step(&demands);
        for (tr, u) in usv_tracks.iter_mut().zip(&w.usvs) {
            if u.active || w.just_done.iter().any(|&d| d) {
                tr.push((u.state.x, u.state.y));
            }
        }
        for (tr, t) in target_tracks.iter_mut().zip(&w.targets) {
            if t.active {
                tr.push((t.x, t.y));
            }
        }
    }
    drop(map);
    Episode {
        // The world's map: a generated-harbour stage drew its own at reset.
        map: Arc::clone(&w.map),
        stage: stage.name.clone(),
        routes: w.usvs.iter().map(Usv::route_polyline).collect(),
        usv_tracks: usv_tracks
            .into_iter()
            .zip(w.usvs.iter().map(|u| u.outcome))
            .collect(),
        goals: w.usvs.iter().map(|u| u.goal).collect(),
        target_tracks: target_tracks
            .into_iter()
            .zip(
                w.targets
                    .iter()
                    .map(|t| t.scripted.map_or("none", |(k, _)| k.name())),
            )
            .collect(),
        buoys: w.buoys.iter().map(|b| (b.x, b.y, b.r)).collect(),
        ticks: w.tick,
    }
}

fn pts(p: &[[f64; 2]]) -> impl Iterator<Item = (f64, f64)> + '_ {
    p.iter().map(|&[x, y]| (x, y))
}

const USV_COLOURS: [&str; 6] = [
    "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
];

fn path_d(points: impl IntoIterator<Item = (f64, f64)>) -> String {
    let mut d = String::new();
    for (k, (x, y)) in points.into_iter().enumerate() {
        let _ = write!(d, "{}{:.1},{:.1} ", if k == 0 { "M" } else { "L" }, x, -y);
    }
    d
}

/// The episode as an SVG document (north up, 1 unit = 1 m).
pub fn svg(ep: &Episode) -> String {
    let map = &ep.map;
    let e = map.extent();
    let (x0, y0, x1, y1) = (e.min_x, e.min_y, e.max_x, e.max_y);
    let pad = 0.06 * (x1 - x0).max(y1 - y0);
    let (w, h) = (x1 - x0 + 2.0 * pad, y1 - y0 + 2.0 * pad);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="{:.1} {:.1} {:.1} {:.1}" width="{:.0}" height="{:.0}">"#,
        x0 - pad,
        -y1 - pad,
        w,
        h,
        (w * 900.0 / w.max(h)).round(),
        (h * 900.0 / w.max(h)).round()
    );
    let sw = w.max(h) / 600.0;
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{w:.1}" height="{h:.1}" fill="#c9b88f"/>"##,
        x0 - pad,
        -y1 - pad
    );
    let _ = writeln!(
        s,
        r##"<path d="{}Z" fill="#d7ecf7" stroke="#557" stroke-width="{sw:.2}"/>"##,
        path_d(pts(&map.bounds().points))
    );
    for land in map.land() {
        let _ = writeln!(
            s,
            r##"<path d="{}Z" fill="#c9b88f" stroke="#8a7a55" stroke-width="{sw:.2}"><title>{}</title></path>"##,
            path_d(pts(&land.polygon.points)),
            land.name
        );
    }
    let mut circles = Vec::new();
    for o in map.obstacles() {
        match &o.shape {
            Shape::Polygon(p) => {
                let _ = writeln!(
                    s,
                    r##"<path d="{}Z" fill="#7f7f7f" stroke="#444" stroke-width="{:.2}"><title>{}</title></path>"##,
                    path_d(pts(&p.points)),
                    sw * 0.5,
                    o.name
                );
            }
            Shape::Circle(c) => circles.push((c.x, c.y, c.radius)),
        }
    }
    for (x, y, r) in circles.iter().chain(ep.buoys.iter()) {
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.1}" cy="{:.1}" r="{:.1}" fill="#f0a000" stroke="#704000" stroke-width="{:.2}"/>"##,
            -y,
            r.max(2.0 * sw),
            sw * 0.4
        );
    }
    for (tr, kind) in &ep.target_tracks {
        let _ = writeln!(
            s,
            r##"<path d="{}" fill="none" stroke="#333" stroke-width="{:.2}" stroke-dasharray="{:.1},{:.1}"><title>target: {kind}</title></path>"##,
            path_d(tr.iter().copied()),
            sw * 1.5,
            sw * 6.0,
            sw * 4.0
        );
        if let Some(&(x, y)) = tr.first() {
            let _ = writeln!(
                s,
                r##"<circle cx="{x:.1}" cy="{:.1}" r="{:.1}" fill="#333"/>"##,
                -y,
                sw * 3.0
            );
        }
    }
    for (i, ((tr, outcome), goal)) in ep.usv_tracks.iter().zip(&ep.goals).enumerate() {
        let c = USV_COLOURS
            .get(i % USV_COLOURS.len())
            .copied()
            .unwrap_or("#d62728");
        if let Some(route) = ep.routes.get(i) {
            let _ = writeln!(
                s,
                r##"<path d="{}" fill="none" stroke="{c}" stroke-opacity="0.6" stroke-dasharray="{:.1},{:.1}" stroke-width="{:.2}"><title>USV {i}: planned route</title></path>"##,
                path_d(route.iter().copied()),
                sw * 6.0,
                sw * 4.0,
                sw
            );
        }
        let _ = writeln!(
            s,
            r##"<path d="{}" fill="none" stroke="{c}" stroke-width="{:.2}"><title>USV {i}: {outcome:?}</title></path>"##,
            path_d(tr.iter().copied()),
            sw * 2.0
        );
        if let Some(&(x, y)) = tr.first() {
            let _ = writeln!(
                s,
                r##"<circle cx="{x:.1}" cy="{:.1}" r="{:.1}" fill="{c}"/>"##,
                -y,
                sw * 4.0
            );
        }
        let _ = writeln!(
            s,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="none" stroke="{c}" stroke-width="{:.2}"/>"##,
            goal.0,
            -goal.1,
            10.0,
            sw * 1.5
        );
    }
    let _ = writeln!(
        s,
        r##"<text x="{:.1}" y="{:.1}" font-family="sans-serif" font-size="{:.1}" fill="#222">{} — stage {} — {} ticks</text>"##,
        x0,
        -y1 - pad * 0.35,
        sw * 14.0,
        map.name(),
        ep.stage,
        ep.ticks
    );
    s.push_str("</svg>\n");
    s
}
