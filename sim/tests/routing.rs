//! The route planner: a route never leaves navigable water and keeps its clearance, it
//! finds the way through a breakwater gap that the straight line cannot take, and a goal
//! no route reaches is refused with a message that says why.

use portpilot_sim::map::{self, Map};
use portpilot_sim::routing::{self, PlanConfig, PlanError};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// A 1.2 x 1 km harbour: open sea to the south, a breakwater across the harbour mouth
/// with an 80 m gap, and a closed basin (a walled square) in the north-east.
const HARBOUR: &str = r#"
name = "test harbour"
origin = { lat_deg = 50.0, lon_deg = 1.0 }

[bounds]
points = [[-600, -500], [600, -500], [600, 500], [-600, 500]]

[[land]]
name = "west breakwater"
points = [[-650, -20], [-40, -20], [-40, 0], [-650, 0]]

[[land]]
name = "east breakwater"
points = [[40, -20], [650, -20], [650, 0], [40, 0]]

[[land]]
name = "basin wall south"
points = [[300, 200], [500, 200], [500, 210], [300, 210]]

[[land]]
name = "basin wall north"
points = [[300, 390], [500, 390], [500, 400], [300, 400]]

[[land]]
name = "basin wall west"
points = [[300, 200], [310, 200], [310, 400], [300, 400]]

[[land]]
name = "basin wall east"
points = [[490, 200], [500, 200], [500, 400], [490, 400]]
"#;

fn harbour() -> Map {
    map::from_toml_str(HARBOUR).unwrap_or_else(|e| panic!("{e}"))
}

/// Samples every leg of `start -> waypoints -> goal` every 0.5 m and returns the least
/// clearance away from the ends and the least near them (within `end_radius`).
fn sampled_clearance(
    m: &Map,
    start: (f64, f64),
    wps: &[(f64, f64)],
    goal: (f64, f64),
    end_radius: f64,
) -> (f64, f64) {
    let mut pts = vec![start];
    pts.extend_from_slice(wps);
    pts.push(goal);
    let (mut mid, mut ends) = (f64::INFINITY, f64::INFINITY);
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = ((b.0 - a.0).hypot(b.1 - a.1) / 0.5).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            assert!(
                m.is_navigable(p.0, p.1),
                "{:?} on the route is not navigable",
                p
            );
            let c = m.clearance(p.0, p.1, 100.0);
            let near = (p.0 - start.0).hypot(p.1 - start.1) <= end_radius
                || (p.0 - goal.0).hypot(p.1 - goal.1) <= end_radius;
            if near {
                ends = ends.min(c);
            } else {
                mid = mid.min(c);
            }
        }
    }
    (mid, ends)
}

#[test]
fn a_goal_behind_the_breakwater_is_reached_through_the_gap() {
    let m = harbour();
    let cfg = PlanConfig::default();
    let (start, goal) = ((-300.0, -300.0), (-300.0, 300.0));
    let plan = routing::plan(&m, start, goal, &cfg).unwrap();
    assert!(
        !plan.waypoints().is_empty(),
        "the straight line crosses land"
    );
    // Every route through the mouth passes the gap (|x| < 40 m at y in [-20, 0]).
    let (mid, ends) = sampled_clearance(&m, start, plan.waypoints(), goal, cfg.end_radius_m);
    assert!(
        mid >= plan.clearance_m - 1e-6,
        "least clearance {mid:.2} m, planned {}",
        plan.clearance_m
    );
    assert!(
        ends >= cfg.end_clearance_m - 0.5,
        "{ends:.2} m near the ends"
    );
    // A gap 80 m wide leaves 40 m on the centreline: the preferred 25 m holds.
    assert_eq!(plan.clearance_m, cfg.clearance_m);
    assert!(plan.waypoints().len() <= 4, "{:?}", plan.waypoints());
    // Not much longer than the shortest way through the gap centre.
    let via_gap = (300.0f64.hypot(290.0)) * 2.0;
    assert!(plan.length_m < 1.1 * via_gap, "{} m", plan.length_m);
}

#[test]
fn open_water_gives_the_straight_line() {
    let m = harbour();
    let plan = routing::plan(
        &m,
        (-300.0, -300.0),
        (300.0, -300.0),
        &PlanConfig::default(),
    )
    .unwrap();
    assert!(plan.waypoints().is_empty());
    assert!((plan.length_m - 600.0).abs() < 1e-9);
}

#[test]
fn a_narrow_gap_falls_back_to_the_minimum_clearance_and_a_closed_one_is_refused() {
    let m = harbour();
    // The preferred clearance cannot be kept through the gap: 60 m wanted.
    let wide = PlanConfig {
        clearance_m: 60.0,
        ..PlanConfig::default()
    };
    let plan = routing::plan(&m, (-300.0, -300.0), (-300.0, 300.0), &wide).unwrap();
    assert_eq!(plan.clearance_m, wide.min_clearance_m);
    // Neither can the minimum: no route.
    let closed = PlanConfig {
        clearance_m: 60.0,
        min_clearance_m: 45.0,
        ..PlanConfig::default()
    };
    let err = routing::plan(&m, (-300.0, -300.0), (-300.0, 300.0), &closed).unwrap_err();
    assert!(matches!(err, PlanError::NoRoute { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("no route from (-300.0, -300.0) to (-300.0, 300.0)")
            && msg.contains("test harbour")
            && msg.contains("45 m"),
        "{msg}"
    );
}

#[test]
fn a_goal_in_an_enclosed_basin_or_on_land_is_refused_with_its_reason() {
    let m = harbour();
    let cfg = PlanConfig::default();
    let err = routing::plan(&m, (-300.0, 300.0), (400.0, 300.0), &cfg).unwrap_err();
    assert!(matches!(err, PlanError::NoRoute { .. }), "{err}");
    let err = routing::plan(&m, (-300.0, 300.0), (-200.0, -10.0), &cfg).unwrap_err();
    assert!(matches!(err, PlanError::GoalNotNavigable { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("not in navigable water of map `test harbour`")
    );
    let err = routing::plan(&m, (-300.0, -10.0), (0.0, 300.0), &cfg).unwrap_err();
    assert!(matches!(err, PlanError::StartNotNavigable { .. }), "{err}");
}

#[test]
fn routes_on_every_built_in_port_stay_in_water_and_keep_their_clearance() {
    let cfg = PlanConfig::default();
    for name in map::BUILTIN_NAMES {
        let m = map::builtin(name).unwrap();
        let mut rng = Pcg64::seed_from_u64(7);
        let mut planned = 0;
        let mut turning = 0;
        for r in m.routes().iter().cycle().take(60) {
            let (za, zb) = (m.zone(&r.start).unwrap(), m.zone(&r.goal).unwrap());
            let (Some(s), Some(g)) = (
                m.sample_in_zone(za, &mut rng, 8.0, 20),
                m.sample_in_zone(zb, &mut rng, 8.0, 20),
            ) else {
                continue;
            };
            let plan = routing::plan(&m, s, g, &cfg)
                .unwrap_or_else(|e| panic!("{name}: {:?} -> {:?}: {e}", s, g));
            let (mid, ends) = sampled_clearance(&m, s, plan.waypoints(), g, cfg.end_radius_m);
            assert!(
                mid >= plan.clearance_m - 1e-6,
                "{name}: {:?} -> {:?} via {:?}: {mid:.2} m < {}",
                s,
                g,
                plan.waypoints(),
                plan.clearance_m
            );
            assert!(
                ends >= cfg.end_clearance_m - 0.5,
                "{name}: {ends:.2} m at the ends"
            );
            planned += 1;
            turning += usize::from(!plan.waypoints().is_empty());
        }
        assert!(planned >= 50, "{name}: only {planned} zone pairs sampled");
        eprintln!("{name}: {planned} routes, {turning} with waypoints");
    }
}

#[test]
fn planning_is_deterministic() {
    let m = map::builtin("rotterdam").unwrap();
    let mut rng = Pcg64::seed_from_u64(3);
    let r = &m.routes()[0];
    let s = m
        .sample_in_zone(m.zone(&r.start).unwrap(), &mut rng, 8.0, 20)
        .unwrap();
    let g = m
        .sample_in_zone(m.zone(&r.goal).unwrap(), &mut rng, 8.0, 20)
        .unwrap();
    let a = routing::plan(&m, s, g, &PlanConfig::default()).unwrap();
    let b = routing::plan(&m.clone(), s, g, &PlanConfig::default()).unwrap();
    assert_eq!(a, b);
}
