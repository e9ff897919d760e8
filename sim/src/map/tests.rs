//! Tests of the port maps: loading and validation of the built-in ports, exact queries
//! on hand-made geometry, the grid against brute-force references, error reporting, and
//! an ignored radar-sweep micro-benchmark.

use super::geom::{Seg, ray_circle, ray_segment};
use super::*;

/// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
/// result would read as an error of 0 and pass the check.
fn worse(worst: f64, err: f64) -> f64 {
    if err.is_nan() || err > worst {
        err
    } else {
        worst
    }
}
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// A 1 km square with a land block 100 m east of the origin, a buoy 100 m north and a
/// moored barge to the south-west.
const SQUARE: &str = r#"
name = "test square"
origin = { lat_deg = 10.0, lon_deg = 20.0 }

[bounds]
points = [[-500, -500], [500, -500], [500, 500], [-500, 500]]

[[land]]
name = "block"
points = [[100, -50], [200, -50], [200, 50], [100, 50]]

[[obstacles]]
name = "north buoy"
kind = "buoy"
circle = { x = 0, y = 100, radius = 1.0 }

[[obstacles]]
name = "barge"
kind = "moored_craft"
rect = { cx = -300, cy = -300, length = 20, width = 6, heading_deg = 90 }

[[zones]]
name = "west"
rect = { cx = -300, cy = 0, length = 60, width = 40 }

[[zones]]
name = "east"
circle = { x = 300, y = 0, radius = 30 }

[[routes]]
start = "west"
goal = "east"
"#;

fn square() -> Map {
    match from_toml_str(SQUARE) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

fn load(name: &str) -> Map {
    match builtin(name) {
        Ok(m) => m,
        Err(e) => panic!("built-in map {name}: {e}"),
    }
}

/// Every edge of a layer, and the discs, straight from the map's public geometry.
fn all_primitives(map: &Map, layers: Layers) -> (Vec<Seg>, Vec<Circle>) {
    let mut segs = Vec::new();
    let mut discs = Vec::new();
    if layers.contains(Layers::BOUNDARY) {
        segs.extend(map.bounds().edges().map(|(a, b)| Seg::new(a, b)));
        for l in map.land() {
            segs.extend(l.polygon.edges().map(|(a, b)| Seg::new(a, b)));
        }
    }
    if layers.contains(Layers::OBSTACLES) {
        for o in map.obstacles() {
            match &o.shape {
                Shape::Circle(c) => discs.push(*c),
                Shape::Polygon(p) => segs.extend(p.edges().map(|(a, b)| Seg::new(a, b))),
            }
        }
    }
    (segs, discs)
}

fn brute_raycast(
    prims: &(Vec<Seg>, Vec<Circle>),
    o: (f64, f64),
    d: (f64, f64),
    max_range: f64,
) -> f64 {
    let len = d.0.hypot(d.1);
    let (dx, dy) = (d.0 / len, d.1 / len);
    let mut best = max_range;
    for s in &prims.0 {
        best = best.min(ray_segment(o.0, o.1, dx, dy, s));
    }
    for c in &prims.1 {
        best = best.min(ray_circle(o.0, o.1, dx, dy, c));
    }
    best
}

fn brute_navigable(map: &Map, x: f64, y: f64) -> bool {
    map.bounds().contains(x, y)
        && !map.land().iter().any(|l| l.polygon.contains(x, y))
        && !map.obstacles().iter().any(|o| match &o.shape {
            Shape::Circle(c) => c.contains(x, y),
            Shape::Polygon(p) => p.contains(x, y),
        })
}

fn brute_nearest(prims: &(Vec<Seg>, Vec<Circle>), x: f64, y: f64) -> f64 {
    let s = prims
        .0
        .iter()
        .map(|s| s.distance(x, y))
        .fold(f64::INFINITY, f64::min);
    prims
        .1
        .iter()
        .map(|c| ((x - c.x).hypot(y - c.y) - c.radius).max(0.0))
        .fold(s, f64::min)
}

fn uniform(rng: &mut Pcg64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

// ---------------------------------------------------------------------------------
// Built-in maps
// ---------------------------------------------------------------------------------

#[test]
fn every_builtin_map_loads_by_name_and_file_stem() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        assert!(!m.zones().is_empty() && !m.routes().is_empty(), "{name}");
    }
    for stem in ["los_angeles", "singapore_pasir_panjang", "rotterdam"] {
        assert!(builtin(stem).is_ok(), "{stem}");
    }
    assert!(matches!(
        builtin("atlantis"),
        Err(MapError::UnknownBuiltin { .. })
    ));
}

#[test]
fn builtin_origins_are_in_their_ports() {
    let near = |m: &Map, lat: f64, lon: f64| {
        let o = m.origin();
        (o.lat_deg - lat).abs() < 0.05 && (o.lon_deg - lon).abs() < 0.05
    };
    assert!(near(&load("los_angeles"), 33.71, -118.25));
    assert!(near(&load("singapore"), 1.27, 103.76));
    assert!(near(&load("rotterdam"), 51.95, 4.05));
}

#[test]
fn builtin_zones_are_in_navigable_water_with_five_metres_clearance() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        for z in m.zones() {
            // A 2 m lattice over the zone's bounding box, kept where inside the zone.
            let bb = z.to_polygon().aabb();
            let mut n = 0;
            let mut y = bb.min_y;
            while y <= bb.max_y {
                let mut x = bb.min_x;
                while x <= bb.max_x {
                    if z.contains(x, y) {
                        n += 1;
                        let c = m.clearance(x, y, 5.0);
                        assert!(c >= 5.0, "{name}: zone {} at ({x:.1}, {y:.1}): {c}", z.name);
                    }
                    x += 2.0;
                }
                y += 2.0;
            }
            assert!(
                n > 50,
                "{name}: zone {} too small ({n} lattice points)",
                z.name
            );
        }
    }
}

#[test]
fn builtin_routes_are_open_water_transits_of_300_to_800_m() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        for r in m.routes() {
            let (Some(a), Some(b)) = (m.zone(&r.start), m.zone(&r.goal)) else {
                panic!(
                    "{name}: route {} -> {} names a missing zone",
                    r.start, r.goal
                );
            };
            let (ax, ay) = a.centre();
            let (bx, by) = b.centre();
            let len = (bx - ax).hypot(by - ay);
            assert!(
                (300.0..=800.0).contains(&len),
                "{name}: route {} -> {} is {len:.0} m",
                r.start,
                r.goal
            );
            let steps = 400;
            let open = (0..=steps)
                .filter(|&k| {
                    let f = k as f64 / steps as f64;
                    m.clearance(ax + f * (bx - ax), ay + f * (by - ay), 3.0) >= 3.0
                })
                .count();
            let frac = open as f64 / (steps + 1) as f64;
            assert!(
                frac >= 0.9,
                "{name}: route {} -> {} only {:.0} % in open water",
                r.start,
                r.goal,
                100.0 * frac
            );
        }
    }
}

#[test]
fn builtin_lanes_run_in_open_water() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        assert!(!m.lanes().is_empty(), "{name} has no lanes");
        for l in m.lanes() {
            let len = l.length();
            let mut s = 0.0;
            while s <= len {
                let (x, y, _) = l.point_at(s);
                assert!(
                    m.clearance(x, y, 8.0) >= 8.0,
                    "{name}: lane {} at s = {s:.0} m ({x:.0}, {y:.0}) has {:.1} m clearance",
                    l.name,
                    m.clearance(x, y, 8.0)
                );
                s += 2.0;
            }
        }
    }
}

/// The largest fleets of the curriculum (Rotterdam 12 USVs + 12 target ships) can be
/// placed without overlaps: every start drawn from the route start zones, 25 m apart
/// and 5 m clear of everything.
#[test]
fn builtin_maps_spawn_their_largest_fleets_without_overlap() {
    for (name, fleet) in [("los_angeles", 4), ("singapore", 8), ("rotterdam", 24)] {
        let m = load(name);
        let mut rng = Pcg64::seed_from_u64(7);
        let mut starts: Vec<(f64, f64)> = Vec::new();
        let mut zones: Vec<&Zone> = Vec::new();
        for r in m.routes() {
            for z in [&r.start, &r.goal] {
                let z = m.zone(z).unwrap();
                if !zones.iter().any(|o| o.name == z.name) {
                    zones.push(z);
                }
            }
        }
        for k in 0..fleet {
            let z = zones[k % zones.len()];
            let p = m.sample_spawn(z, &mut rng, 5.0, &starts, 25.0, 500);
            let Some(p) = p else {
                panic!("{name}: no room for vessel {k} in zone {}", z.name);
            };
            assert!(z.contains(p.0, p.1) && m.clearance(p.0, p.1, 5.0) >= 5.0);
            starts.push(p);
        }
    }
}

#[test]
fn builtin_obstacle_density_rises_along_the_curriculum() {
    let count = |name: &str| load(name).obstacles().len();
    let (la, sg, rt) = (count("los_angeles"), count("singapore"), count("rotterdam"));
    assert!((3..=12).contains(&la), "LA {la}");
    assert!(sg > la && rt > 2 * sg, "LA {la}, SG {sg}, RT {rt}");
}

#[test]
fn builtin_map_summary() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        let e = m.extent();
        let circles = m
            .obstacles()
            .iter()
            .filter(|o| matches!(o.shape, Shape::Circle(_)))
            .count();
        let (nx, ny, cs) = m.grid_dims();
        println!(
            "{name}: {:.0} x {:.0} m, origin ({}, {}), {} land polygons ({} vertices), \
             {} obstacles ({} discs, {} polygons), {} zones, {} routes, {} lanes, grid {nx}x{ny} of {cs} m",
            e.width(),
            e.height(),
            m.origin().lat_deg,
            m.origin().lon_deg,
            m.land().len(),
            m.land()
                .iter()
                .map(|l| l.polygon.points.len())
                .sum::<usize>(),
            m.obstacles().len(),
            circles,
            m.obstacles().len() - circles,
            m.zones().len(),
            m.routes().len(),
            m.lanes().len(),
        );
    }
}

// ---------------------------------------------------------------------------------
// Raycasts
// ---------------------------------------------------------------------------------

#[test]
fn raycast_hits_a_land_face_at_the_exact_range() {
    let m = square();
    // The block's west face is x = 100 for |y| <= 50: range 100 / cos(a) for
    // |tan a| <= 0.5.
    for deg in [0.0_f64, 5.0, -12.5, 20.0, 26.0, -26.0] {
        let a = deg.to_radians();
        let got = m.raycast(0.0, 0.0, a.cos(), a.sin(), 1000.0, Layers::BOUNDARY);
        let want = 100.0 / a.cos();
        assert!((got - want).abs() < 1e-6, "{deg} deg: {got} vs {want}");
    }
    // Direction length does not matter.
    let got = m.raycast(0.0, 0.0, 7.0, 0.0, 1000.0, Layers::BOUNDARY);
    assert!((got - 100.0).abs() < 1e-9);
    // Just past the corner the ray misses the block and reaches the bounds at x = 500.
    let a = 27.0_f64.to_radians();
    let got = m.raycast(0.0, 0.0, a.cos(), a.sin(), 1000.0, Layers::BOUNDARY);
    assert!((got - 500.0 / a.cos()).abs() < 1e-6, "{got}");
}

#[test]
fn raycast_hits_a_buoy_at_the_exact_range() {
    let m = square();
    let got = m.raycast(0.0, 0.0, 0.0, 1.0, 200.0, Layers::OBSTACLES);
    assert!((got - 99.0).abs() < 1e-9, "{got}");
    // Offset 0.6 m from the buoy's axis: chord entry at 100 - sqrt(1 - 0.36).
    let got = m.raycast(0.6, 0.0, 0.0, 1.0, 200.0, Layers::ALL);
    assert!((got - (100.0 - 0.8)).abs() < 1e-9, "{got}");
    // The boundary layer does not see buoys.
    let got = m.raycast(0.0, 0.0, 0.0, 1.0, 1000.0, Layers::BOUNDARY);
    assert!((got - 500.0).abs() < 1e-9, "{got}");
    // From inside the buoy: 0.
    assert_eq!(m.raycast(0.0, 100.2, 1.0, 0.0, 200.0, Layers::ALL), 0.0);
}

#[test]
fn raycast_misses_and_max_range() {
    let m = square();
    // Nothing within 200 m to the west.
    assert_eq!(m.raycast(0.0, 0.0, -1.0, 0.0, 200.0, Layers::ALL), 200.0);
    // Passing 1.5 m beside the buoy.
    assert_eq!(
        m.raycast(1.5, 0.0, 0.0, 1.0, 300.0, Layers::OBSTACLES),
        300.0
    );
    // No layers, zero direction, non-finite origin.
    assert_eq!(m.raycast(0.0, 0.0, 1.0, 0.0, 150.0, Layers::NONE), 150.0);
    assert_eq!(m.raycast(0.0, 0.0, 0.0, 0.0, 150.0, Layers::ALL), 150.0);
    assert_eq!(
        m.raycast(f64::NAN, 0.0, 1.0, 0.0, 150.0, Layers::ALL),
        150.0
    );
    // A hit beyond max range is max range.
    assert_eq!(m.raycast(0.0, 0.0, 1.0, 0.0, 99.0, Layers::BOUNDARY), 99.0);
}

#[test]
fn raycast_ignores_an_edge_behind_its_origin_in_the_same_cell() {
    let m = square();
    // 0.5 m east of the block's east face x = 200, in the same grid cell as that face
    // (the grid starts one cell west of the westmost geometry).
    let (_, _, cs) = m.grid_dims();
    let x0 = m.extent().min_x - cs;
    assert_eq!(((200.0 - x0) / cs).floor(), ((200.5 - x0) / cs).floor());
    let got = m.raycast(200.5, 0.0, 1.0, 0.0, 1000.0, Layers::BOUNDARY);
    assert!((got - 299.5).abs() < 1e-9, "{got}");
    let got = m.raycast(200.5, 0.0, -1.0, 0.0, 1000.0, Layers::BOUNDARY);
    assert!((got - 0.5).abs() < 1e-9, "{got}");
    let a = 30.0_f64.to_radians();
    let got = m.raycast(200.5, 0.0, -a.cos(), a.sin(), 1000.0, Layers::BOUNDARY);
    assert!((got - 0.5 / a.cos()).abs() < 1e-9, "{got}");
    // From inside the block the ray reports the face it leaves through.
    let got = m.raycast(150.0, 0.0, 1.0, 0.0, 1000.0, Layers::BOUNDARY);
    assert!((got - 50.0).abs() < 1e-9, "{got}");
}

#[test]
fn raycast_from_outside_the_map_enters_it() {
    let m = square();
    let got = m.raycast(-2000.0, 0.0, 1.0, 0.0, 5000.0, Layers::BOUNDARY);
    assert!((got - 1500.0).abs() < 1e-9, "{got}");
    assert_eq!(
        m.raycast(-2000.0, 0.0, -1.0, 0.0, 5000.0, Layers::BOUNDARY),
        5000.0
    );
}

#[test]
fn raycast_along_grid_lines_and_diagonals_matches_brute_force() {
    // Rays exactly on cell boundaries and through cell corners are the DDA's
    // degenerate cases.
    let m = square();
    let prims = all_primitives(&m, Layers::ALL);
    let (nx, ny, cs) = m.grid_dims();
    let _ = (nx, ny);
    let x0 = m.extent().min_x - cs;
    for k in 0..40 {
        let o = (x0 + k as f64 * cs, -480.0 + 3.0 * k as f64);
        for d in [(1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (-1.0, 1.0), (1.0, -1.0)] {
            let g = m.raycast(o.0, o.1, d.0, d.1, 2000.0, Layers::ALL);
            let b = brute_raycast(&prims, o, d, 2000.0);
            assert!((g - b).abs() < 1e-6, "{o:?} {d:?}: {g} vs {b}");
        }
    }
}

#[test]
fn grid_raycast_equals_brute_force_on_every_builtin_map() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        let e = m.extent();
        let mut rng = Pcg64::seed_from_u64(0x5eed);
        for layers in [Layers::BOUNDARY, Layers::OBSTACLES, Layers::ALL] {
            let prims = all_primitives(&m, layers);
            let mut worst = 0.0_f64;
            for i in 0..10_000 {
                let o = (
                    uniform(&mut rng, e.min_x - 50.0, e.max_x + 50.0),
                    uniform(&mut rng, e.min_y - 50.0, e.max_y + 50.0),
                );
                let a = uniform(&mut rng, -3.2, 3.2);
                let d = if i % 10 == 0 {
                    // Axis-aligned rays.
                    [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][i / 10 % 4]
                } else {
                    (a.cos(), a.sin())
                };
                let max_range = [100.0, 200.0, 800.0, 3000.0][i % 4];
                let g = m.raycast(o.0, o.1, d.0, d.1, max_range, layers);
                let b = brute_raycast(&prims, o, d, max_range);
                worst = worse(worst, (g - b).abs());
                assert!(
                    (g - b).abs() < 1e-6,
                    "{name} {layers:?} ray {i} from {o:?} dir {d:?}: grid {g} brute {b}"
                );
            }
            assert!(worst < 1e-6);
        }
    }
}

/// The same map with its query grid rebuilt at another cell size.
fn with_cell_size(m: &Map, cs: f64) -> Map {
    let land: Vec<Polygon> = m.land().iter().map(|l| l.polygon.clone()).collect();
    let mut polys = Vec::new();
    let mut circles = Vec::new();
    for o in m.obstacles() {
        match &o.shape {
            Shape::Circle(c) => circles.push(*c),
            Shape::Polygon(p) => polys.push(p.clone()),
        }
    }
    let mut out = m.clone();
    out.grid = grid::Grid::build(m.bounds(), &land, &polys, &circles, cs).unwrap();
    out
}

#[test]
fn grid_queries_agree_with_brute_force_at_any_cell_size() {
    for base in [square(), load("rotterdam")] {
        let prims = all_primitives(&base, Layers::ALL);
        let boundary = all_primitives(&base, Layers::BOUNDARY);
        for cs in [3.0, 10.0, 16.0, 37.5, 150.0, 5000.0] {
            let m = with_cell_size(&base, cs);
            let e = m.extent();
            let mut rng = Pcg64::seed_from_u64(cs.to_bits());
            for i in 0..2000 {
                let o = (
                    uniform(&mut rng, e.min_x - 50.0, e.max_x + 50.0),
                    uniform(&mut rng, e.min_y - 50.0, e.max_y + 50.0),
                );
                let a = uniform(&mut rng, -3.2, 3.2);
                let d = (a.cos(), a.sin());
                let r = [100.0, 200.0, 2500.0][i % 3];
                let (g, b) = (
                    m.raycast(o.0, o.1, d.0, d.1, r, Layers::ALL),
                    brute_raycast(&prims, o, d, r),
                );
                assert!((g - b).abs() < 1e-6, "cs {cs} ray {o:?} {d:?}: {g} vs {b}");
                let (g, b) = (
                    m.raycast(o.0, o.1, d.0, d.1, r, Layers::BOUNDARY),
                    brute_raycast(&boundary, o, d, r),
                );
                assert!((g - b).abs() < 1e-6, "cs {cs} ray {o:?} {d:?}: {g} vs {b}");
                let near = brute_nearest(&prims, o.0, o.1);
                if near > 1e-6 {
                    let nav = brute_navigable(&m, o.0, o.1);
                    assert_eq!(m.is_navigable(o.0, o.1), nav, "cs {cs} point {o:?}");
                    if nav {
                        let c = m.clearance(o.0, o.1, 120.0);
                        assert!(
                            (c - near.min(120.0)).abs() < 1e-9,
                            "cs {cs} {o:?}: {c} vs {near}"
                        );
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------
// Point queries
// ---------------------------------------------------------------------------------

#[test]
fn navigability_clearance_and_collisions_at_hand_checked_points() {
    let m = square();
    // Open water: nearest is the buoy (99 m away from its edge) vs the block (100 m).
    assert!(m.is_navigable(0.0, 0.0));
    assert!((m.clearance(0.0, 0.0, 1000.0) - 99.0).abs() < 1e-9);
    assert_eq!(m.clearance(0.0, 0.0, 20.0), 20.0);
    assert_eq!(m.collides(0.0, 0.0, 1.0), None);
    // Land.
    assert!(!m.is_navigable(150.0, 0.0));
    assert_eq!(m.clearance(150.0, 0.0, 100.0), 0.0);
    assert_eq!(m.collides(150.0, 0.0, 1.0), Some(CollisionKind::Land));
    assert_eq!(m.collides(99.5, 0.0, 1.0), Some(CollisionKind::Land));
    assert_eq!(m.collides(98.5, 0.0, 1.0), None);
    assert!((m.clearance(98.5, 0.0, 100.0) - 1.5).abs() < 1e-9);
    // Corner of the block: distance to the corner point.
    assert!((m.clearance(203.0, 54.0, 100.0) - 5.0).abs() < 1e-9);
    // The buoy.
    assert!(!m.is_navigable(0.0, 100.5));
    assert_eq!(m.collides(0.0, 100.5, 0.5), Some(CollisionKind::Obstacle));
    assert_eq!(m.collides(0.0, 97.5, 1.0), None);
    assert_eq!(m.collides(0.0, 97.5, 2.0), Some(CollisionKind::Obstacle));
    // The barge: 20 m north-south, 6 m east-west, centred at (-300, -300).
    assert!(!m.is_navigable(-300.0, -291.0));
    assert!(m.is_navigable(-300.0, -289.0));
    assert!(!m.is_navigable(-302.9, -300.0));
    assert!(m.is_navigable(-303.1, -300.0));
    assert!((m.clearance(-310.0, -300.0, 100.0) - 7.0).abs() < 1e-9);
    assert_eq!(
        m.collides(-305.0, -300.0, 2.5),
        Some(CollisionKind::Obstacle)
    );
    // The map edge.
    assert!(!m.is_navigable(600.0, 0.0));
    assert!(!m.is_navigable(5000.0, 0.0));
    assert_eq!(
        m.collides(600.0, 0.0, 1.0),
        Some(CollisionKind::OutOfBounds)
    );
    assert_eq!(
        m.collides(499.5, 0.0, 1.0),
        Some(CollisionKind::OutOfBounds)
    );
    assert_eq!(m.collides(499.5, 0.0, 0.2), None);
    assert!((m.clearance(499.5, 0.0, 100.0) - 0.5).abs() < 1e-9);
}

#[test]
fn navigability_and_clearance_equal_brute_force_on_every_builtin_map() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        let e = m.extent();
        let prims = all_primitives(&m, Layers::ALL);
        let mut rng = Pcg64::seed_from_u64(11);
        let mut navigable = 0;
        for i in 0..20_000 {
            let (x, y) = (
                uniform(&mut rng, e.min_x - 30.0, e.max_x + 30.0),
                uniform(&mut rng, e.min_y - 30.0, e.max_y + 30.0),
            );
            let near = brute_nearest(&prims, x, y);
            if near < 1e-6 {
                continue; // on an edge: either answer is right
            }
            let want = brute_navigable(&m, x, y);
            assert_eq!(m.is_navigable(x, y), want, "{name} point {i} ({x}, {y})");
            if want {
                navigable += 1;
                for cap in [5.0, 40.0, 150.0] {
                    let got = m.clearance(x, y, cap);
                    assert!(
                        (got - near.min(cap)).abs() < 1e-9,
                        "{name} ({x}, {y}) cap {cap}: {got} vs {near}"
                    );
                }
                let kind = m.collides(x, y, 2.0);
                assert_eq!(
                    kind.is_some(),
                    near < 2.0,
                    "{name} ({x}, {y}): {kind:?} {near}"
                );
            } else {
                assert!(m.collides(x, y, 1.0).is_some());
            }
        }
        assert!(navigable > 2000, "{name}: {navigable}");
    }
}

#[test]
fn circle_and_polygon_visitors_report_each_nearby_obstacle_once() {
    for name in BUILTIN_NAMES {
        let m = load(name);
        let e = m.extent();
        let mut rng = Pcg64::seed_from_u64(3);
        for _ in 0..500 {
            let (x, y) = (
                uniform(&mut rng, e.min_x, e.max_x),
                uniform(&mut rng, e.min_y, e.max_y),
            );
            let r = uniform(&mut rng, 0.0, 250.0);
            let mut got = Vec::new();
            m.obstacle_circles_near(x, y, r, |c| got.push((c.x, c.y)));
            let mut want: Vec<(f64, f64)> = m
                .obstacles()
                .iter()
                .filter_map(|o| match &o.shape {
                    Shape::Circle(c) if (c.x - x).hypot(c.y - y) <= r + c.radius => {
                        Some((c.x, c.y))
                    }
                    _ => None,
                })
                .collect();
            got.sort_by(|a, b| a.partial_cmp(b).unwrap());
            want.sort_by(|a, b| a.partial_cmp(b).unwrap());
            assert_eq!(got, want, "{name} circles near ({x}, {y}) r {r}");

            let mut n_got = 0;
            m.obstacle_polygons_near(x, y, r, |_| n_got += 1);
            let n_want = m
                .obstacles()
                .iter()
                .filter(|o| match &o.shape {
                    Shape::Polygon(p) => p.contains(x, y) || p.distance_to_outline(x, y) <= r,
                    Shape::Circle(_) => false,
                })
                .count();
            assert_eq!(n_got, n_want, "{name} polygons near ({x}, {y}) r {r}");
        }
    }
}

#[test]
fn zone_sampling_is_seeded_and_stays_in_the_zone() {
    let m = square();
    for name in ["west", "east"] {
        let z = m.zone(name).unwrap();
        let mut a = Pcg64::seed_from_u64(42);
        let mut b = Pcg64::seed_from_u64(42);
        for _ in 0..200 {
            let p = m.sample_in_zone(z, &mut a, 5.0, 100).unwrap();
            assert_eq!(Some(p), m.sample_in_zone(z, &mut b, 5.0, 100));
            assert!(z.contains(p.0, p.1) && m.clearance(p.0, p.1, 5.0) >= 5.0);
        }
    }
    assert!(m.zone("north").is_none());
    // A clearance no point of the zone has: no sample.
    let z = m.zone("east").unwrap();
    let mut rng = Pcg64::seed_from_u64(1);
    assert_eq!(m.sample_in_zone(z, &mut rng, 400.0, 50), None);
}

#[test]
fn lanes_are_walked_by_arc_length() {
    let l = Lane {
        name: "l".into(),
        points: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 50.0]],
    };
    assert_eq!(l.length(), 150.0);
    let (x, y, h) = l.point_at(120.0);
    assert!((x - 100.0).abs() < 1e-12 && (y - 20.0).abs() < 1e-12);
    assert!((h - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(l.point_at(-5.0).0, 0.0);
    assert_eq!(l.point_at(500.0).1, 50.0);
}

// ---------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------

fn err(src: &str) -> MapError {
    match from_toml_str(src) {
        Ok(_) => panic!("map accepted:\n{src}"),
        Err(e) => e,
    }
}

#[test]
fn unknown_key_reports_line_column_and_key() {
    let src = SQUARE.replace("kind = \"buoy\"\n", "kind = \"buoy\"\ncolour = \"green\"\n");
    let e = err(&src);
    let line = src.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
    match &e {
        MapError::Parse {
            line: l,
            column,
            key,
            ..
        } => {
            assert_eq!((*l, *column), (line, 1), "{e}");
            assert_eq!(key.as_deref(), Some("colour"));
        }
        other => panic!("{other}"),
    }
    let text = e.to_string();
    assert!(
        text.contains(&format!("line {line}")) && text.contains("colour"),
        "{text}"
    );
}

#[test]
fn unknown_key_inside_an_inline_table_is_located() {
    let src = SQUARE.replace("radius = 1.0 }", "radius = 1.0, height = 2 }");
    let line = src.lines().position(|l| l.contains("height")).unwrap() + 1;
    let col = src.lines().nth(line - 1).unwrap().find("height").unwrap() + 1;
    match err(&src) {
        MapError::Parse {
            line: l,
            column,
            key,
            ..
        } => {
            assert_eq!((l, column), (line, col));
            assert_eq!(key.as_deref(), Some("height"));
        }
        other => panic!("{other}"),
    }
}

#[test]
fn syntax_and_type_errors_are_located() {
    let src = "name = \"x\"\norigin = { lat_deg = 1.0, lon_deg = 2.0 \n";
    match err(src) {
        MapError::Parse { line, .. } => assert_eq!(line, 2),
        other => panic!("{other}"),
    }
    let src = SQUARE.replace("radius = 1.0", "radius = \"big\"");
    let line = src.lines().position(|l| l.contains("\"big\"")).unwrap() + 1;
    match err(&src) {
        MapError::Parse { line: l, key, .. } => {
            assert_eq!(l, line);
            assert_eq!(key.as_deref(), Some("radius"));
        }
        other => panic!("{other}"),
    }
    let src = SQUARE.replace("name = \"test square\"\n", "");
    match err(&src) {
        MapError::Parse { key, .. } => assert_eq!(key.as_deref(), Some("name")),
        other => panic!("{other}"),
    }
}

#[test]
fn self_intersecting_polygon_is_rejected_by_name() {
    let src = SQUARE.replace(
        "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
        "points = [[100, -50], [200, 50], [200, -50], [100, 50]]",
    );
    let e = err(&src);
    assert!(
        matches!(&e, MapError::SelfIntersecting { element, .. } if element == "land[0] \"block\""),
        "{e}"
    );
    assert!(e.to_string().contains("block"));
}

#[test]
fn buoy_on_land_is_rejected() {
    let src = SQUARE.replace("x = 0, y = 100, radius", "x = 150, y = 0, radius");
    let e = err(&src);
    match &e {
        MapError::OverlapsLand { element, land } => {
            assert_eq!(element, "obstacles[0] \"north buoy\"");
            assert_eq!(land, "land[0] \"block\"");
        }
        other => panic!("{other}"),
    }
    // Touching the quay face counts as overlapping.
    let src = SQUARE.replace("x = 0, y = 100, radius", "x = 99.5, y = 0, radius");
    assert!(matches!(err(&src), MapError::OverlapsLand { .. }));
}

/// A text substitution in [`SQUARE`] and the error it must produce.
type Case = (&'static str, &'static str, fn(&MapError) -> bool);

#[test]
fn invalid_geometry_is_rejected_naming_the_element() {
    let cases: [Case; 9] = [
        (
            "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
            "points = [[100, -50], [200, -50]]",
            |e| matches!(e, MapError::TooFewVertices { count: 2, .. }),
        ),
        (
            "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
            "points = [[100, -50], [200, -50], [300, -50]]",
            |e| matches!(e, MapError::ZeroArea { .. }),
        ),
        (
            "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
            "points = [[100, -50], [200, -50], [200, -50], [100, 50]]",
            |e| matches!(e, MapError::RepeatedVertex { index: 2, .. }),
        ),
        (
            "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
            "points = [[100, -50], [200, -50], [200, nan], [100, 50]]",
            |e| matches!(e, MapError::NonFinite { .. }),
        ),
        (
            "radius = 1.0",
            "radius = 0.0",
            |e| matches!(e, MapError::BadRadius { element, .. } if element.contains("north buoy")),
        ),
        (
            "x = 0, y = 100, radius",
            "x = 0, y = 499.5, radius",
            |e| matches!(e, MapError::OutsideBounds { element } if element.contains("north buoy")),
        ),
        (
            "rect = { cx = -300, cy = 0,",
            "rect = { cx = 120, cy = 0,",
            |e| matches!(e, MapError::OverlapsLand { element, .. } if element == "zones[0] \"west\""),
        ),
        (
            "circle = { x = 300, y = 0, radius = 30 }",
            "circle = { x = 480, y = 0, radius = 30 }",
            |e| matches!(e, MapError::OutsideBounds { element } if element == "zones[1] \"east\""),
        ),
        (
            "goal = \"east\"",
            "goal = \"north\"",
            |e| matches!(e, MapError::UnknownZone { zone, .. } if zone == "north"),
        ),
    ];
    for (from, to, ok) in cases {
        assert!(SQUARE.contains(from), "{from}");
        let e = err(&SQUARE.replacen(from, to, 1));
        assert!(ok(&e), "{from} -> {to}: {e}");
    }
    // Two shapes for one obstacle.
    let e = err(&SQUARE.replace(
        "circle = { x = 0, y = 100, radius = 1.0 }",
        "circle = { x = 0, y = 100, radius = 1.0 }\npoints = [[0, 0], [1, 0], [0, 1]]",
    ));
    assert!(matches!(e, MapError::Shape { given: 2, .. }), "{e}");
    // Duplicate zone names.
    let e = err(&SQUARE.replace("name = \"east\"", "name = \"west\""));
    assert!(matches!(e, MapError::DuplicateName { .. }), "{e}");
}

#[test]
fn polygons_are_stored_counter_clockwise_and_closing_vertices_dropped() {
    let src = SQUARE.replace(
        "points = [[100, -50], [200, -50], [200, 50], [100, 50]]",
        "points = [[100, -50], [100, 50], [200, 50], [200, -50], [100, -50]]",
    );
    let m = from_toml_str(&src).unwrap();
    let p = &m.land()[0].polygon;
    assert_eq!(p.points.len(), 4);
    assert!(p.signed_area() > 0.0);
    assert!(!m.is_navigable(150.0, 0.0) && m.is_navigable(250.0, 0.0));
}

/// The example in the file-format documentation is a valid map.
#[test]
fn the_documented_example_map_loads() {
    let doc = include_str!("spec.rs");
    let body: String = doc
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .skip_while(|l| l.trim() != "```toml")
        .skip(1)
        .take_while(|l| l.trim() != "```")
        .map(|l| format!("{}\n", l.strip_prefix(' ').unwrap_or(l)))
        .collect();
    assert!(body.contains("[bounds]"), "{body}");
    let m = match from_toml_str(&body) {
        Ok(m) => m,
        Err(e) => panic!("{e}\n{body}"),
    };
    assert_eq!(m.obstacles().len(), 7);
    assert_eq!(m.routes().len(), 1);
}

#[test]
fn a_spec_round_trips_through_toml() {
    let spec = parse_spec(SQUARE).unwrap();
    let text = toml::to_string(&spec).unwrap();
    assert_eq!(parse_spec(&text).unwrap(), spec);
    let m = Map::from_spec(&spec).unwrap();
    assert_eq!(m.name(), "test square");
}

// ---------------------------------------------------------------------------------
// Benchmark
// ---------------------------------------------------------------------------------

/// Random navigable points of a map with a heading each.
fn random_poses(m: &Map, n: usize, seed: u64) -> Vec<(f64, f64, f64)> {
    let e = m.extent();
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut poses = Vec::with_capacity(n);
    while poses.len() < n {
        let (x, y) = (
            uniform(&mut rng, e.min_x, e.max_x),
            uniform(&mut rng, e.min_y, e.max_y),
        );
        if m.is_navigable(x, y) {
            let psi = uniform(&mut rng, -core::f64::consts::PI, core::f64::consts::PI);
            poses.push((x, y, psi));
        }
    }
    poses
}

/// One sensing sweep as the radar model casts it: 36 rays of 200 m over all layers
/// (sector centres, clockwise from the bow) and 8 boundary rays of 100 m.
fn radar_sweep(m: &Map, x: f64, y: f64, psi: f64, table: &[(f64, f64); 44]) -> f64 {
    let (sp, cp) = psi.sin_cos();
    let mut acc = 0.0;
    for (k, &(s, c)) in table.iter().enumerate() {
        // Clockwise bearing b from the bow: world direction psi - b.
        let (dx, dy) = (cp * c + sp * s, sp * c - cp * s);
        acc += if k < 36 {
            m.raycast(x, y, dx, dy, 200.0, Layers::ALL)
        } else {
            m.raycast(x, y, dx, dy, 100.0, Layers::BOUNDARY)
        };
    }
    acc
}

/// Best-of-`rounds` mean time of `f` over `poses`, ns per call.
fn time_per_pose(
    poses: &[(f64, f64, f64)],
    rounds: usize,
    mut f: impl FnMut(f64, f64, f64) -> f64,
) -> f64 {
    let mut sink = 0.0;
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = std::time::Instant::now();
        for &(x, y, p) in poses {
            sink += f(x, y, p);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / poses.len() as f64);
    }
    assert!(sink.is_finite());
    best
}

/// ns per radar sweep (36 rays x 200 m over all layers + 8 rays x 100 m boundary) on
/// Rotterdam, from random navigable points, with the other maps for comparison. Run
/// with `cargo test -p portpilot-sim --release -- --ignored --nocapture bench_`.
///
/// "cold" sweeps visit 4096 random points in turn (every sweep starts with cold
/// caches and an untrained branch predictor); "fleet" sweeps follow 24 vessels that
/// advance 1 m per tick on slowly turning headings, as a 12 v 12 episode does.
#[test]
#[ignore]
fn bench_radar_sweep_rotterdam() {
    let mut table = [(0.0, 0.0); 44];
    for (k, t) in table.iter_mut().enumerate() {
        let deg = if k < 36 {
            k as f64 * 10.0
        } else {
            (k - 36) as f64 * 45.0
        };
        *t = deg.to_radians().sin_cos();
    }
    for name in ["rotterdam", "singapore", "los_angeles"] {
        let m = load(name);
        let poses = random_poses(&m, 4096, 99);
        let cold = time_per_pose(&poses, 15, |x, y, p| radar_sweep(&m, x, y, p, &table));
        // 24 vessels advancing 1 m per tick along slowly turning headings (poses that
        // would be on land are dropped).
        let fleet: Vec<_> = (0..170)
            .flat_map(|k| {
                poses[..24].iter().map(move |&(x, y, p)| {
                    let psi = p + 0.01 * f64::from(k);
                    let s = f64::from(k);
                    (x + s * psi.cos(), y + s * psi.sin(), psi)
                })
            })
            .filter(|&(x, y, _)| m.is_navigable(x, y))
            .collect();
        let warm = time_per_pose(&fleet, 15, |x, y, p| radar_sweep(&m, x, y, p, &table));
        let clear = time_per_pose(&poses, 15, |x, y, _| m.clearance(x, y, 50.0));
        let coll = time_per_pose(&poses, 15, |x, y, _| {
            f64::from(u8::from(m.collides(x, y, 1.5).is_some()))
        });
        println!(
            "{name}: radar sweep (36 x 200 m + 8 x 100 m) {cold:.0} ns cold, {warm:.0} ns fleet; \
             clearance(50 m) {clear:.0} ns; collides {coll:.0} ns"
        );
    }
}

#[test]
fn a_mirrored_port_is_the_reflection_of_the_original() {
    let mut rng = Pcg64::seed_from_u64(9);
    for name in BUILTIN_NAMES {
        let a = load(name);
        let b = builtin(&format!("{name}_mirrored")).unwrap();
        assert_ne!(a.name(), b.name());
        assert_eq!(a.zones().len(), b.zones().len());
        assert_eq!(a.routes().len(), b.routes().len());
        let e = a.extent();
        let mut water = 0;
        for _ in 0..4000 {
            let x = uniform(&mut rng, e.min_x, e.max_x);
            let y = uniform(&mut rng, e.min_y, e.max_y);
            let nav = a.is_navigable(x, y);
            water += usize::from(nav);
            assert_eq!(nav, b.is_navigable(-x, y), "{name} at ({x:.1}, {y:.1})");
            let (ca, cb) = (a.clearance(x, y, 50.0), b.clearance(-x, y, 50.0));
            assert!((ca - cb).abs() < 1e-6, "{name}: clearance {ca} vs {cb}");
        }
        assert!(water > 400, "{name}: the samples reached the water");
        for (za, zb) in a.zones().iter().zip(b.zones()) {
            let (ax, ay) = za.centre();
            let (bx, by) = zb.centre();
            assert!((ax + bx).abs() < 1e-9 && (ay - by).abs() < 1e-9);
            assert!((za.area() - zb.area()).abs() < 1e-6);
        }
    }
    assert!(builtin("atlantis_mirrored").is_err());
}
