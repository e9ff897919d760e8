//! Validation of a [`MapSpec`] into a [`Map`]: every element is checked and named in
//! the error, polygons are normalised to counter-clockwise order, obstacle rows and
//! rectangles are expanded, and the query grid is built.

use super::error::element;
use super::geom::{
    circle_inside, circle_polygon_overlap, first_self_intersection, polygon_inside,
    polygons_overlap, segment_meets_outline,
};
use super::spec::{CircleSpec, RectSpec};
use super::*;

/// Something placed in the water, checked against the bounds and land.
enum Placed<'a> {
    Circle(&'a Circle),
    Polygon(&'a Polygon),
}

impl Map {
    /// Validates a map description and builds its query grid.
    pub fn from_spec(spec: &MapSpec) -> Result<Map, MapError> {
        let o = spec.origin;
        if !(o.lat_deg.is_finite()
            && o.lon_deg.is_finite()
            && o.lat_deg.abs() <= 90.0
            && o.lon_deg.abs() <= 180.0)
        {
            return Err(MapError::BadOrigin {
                lat_deg: o.lat_deg,
                lon_deg: o.lon_deg,
            });
        }

        let bounds = polygon("bounds", &spec.bounds.points)?;

        let mut land = Vec::with_capacity(spec.land.len());
        for (i, l) in spec.land.iter().enumerate() {
            let el = element("land", i, l.name.as_deref());
            land.push(Land {
                polygon: polygon(&el, &l.points)?,
                name: l.name.clone().unwrap_or(el),
            });
        }

        let placed_ok = |el: &str, what: Placed| -> Result<(), MapError> {
            let inside = match what {
                Placed::Circle(c) => circle_inside(c, &bounds),
                Placed::Polygon(p) => polygon_inside(p, &bounds),
            };
            if !inside {
                return Err(MapError::OutsideBounds {
                    element: el.to_string(),
                });
            }
            for (j, l) in land.iter().enumerate() {
                let hit = match what {
                    Placed::Circle(c) => circle_polygon_overlap(c, &l.polygon),
                    Placed::Polygon(p) => polygons_overlap(p, &l.polygon),
                };
                if hit {
                    return Err(MapError::OverlapsLand {
                        element: el.to_string(),
                        land: element("land", j, Some(&l.name)),
                    });
                }
            }
            Ok(())
        };

        let mut obstacles = Vec::new();
        for (i, ob) in spec.obstacles.iter().enumerate() {
            let el = element("obstacles", i, ob.name.as_deref());
            let name = ob.name.clone().unwrap_or_else(|| el.clone());
            let given = usize::from(ob.circle.is_some())
                + usize::from(ob.rect.is_some())
                + usize::from(ob.points.is_some())
                + usize::from(ob.row.is_some());
            if given != 1 {
                return Err(MapError::Shape {
                    element: el,
                    expected: "`circle`, `rect`, `points`, `row`",
                    given,
                });
            }
            if let Some(c) = &ob.circle {
                let c = circle(&el, c)?;
                placed_ok(&el, Placed::Circle(&c))?;
                obstacles.push(Obstacle {
                    name,
                    kind: ob.kind,
                    shape: Shape::Circle(c),
                });
            } else if let Some(r) = &ob.rect {
                let p = rect(&el, r)?.to_polygon();
                placed_ok(&el, Placed::Polygon(&p))?;
                obstacles.push(Obstacle {
                    name,
                    kind: ob.kind,
                    shape: Shape::Polygon(p),
                });
            } else if let Some(pts) = &ob.points {
                let p = polygon(&el, pts)?;
                placed_ok(&el, Placed::Polygon(&p))?;
                obstacles.push(Obstacle {
                    name,
                    kind: ob.kind,
                    shape: Shape::Polygon(p),
                });
            } else if let Some(row) = &ob.row {
                let finite = row.from.iter().chain(&row.to).all(|v| v.is_finite());
                if !finite || !row.radius.is_finite() {
                    return Err(MapError::NonFinite { element: el });
                }
                within_extent(&el, row.from.iter().chain(&row.to).copied())?;
                within_extent(&el, [row.radius])?;
                if row.count == 0 {
                    return Err(MapError::BadSize {
                        element: el,
                        what: "count",
                    });
                }
                if row.count > MAX_ROW_COUNT {
                    return Err(MapError::TooMany {
                        element: el,
                        what: "count",
                        given: u64::from(row.count),
                        max: u64::from(MAX_ROW_COUNT),
                    });
                }
                if row.radius <= 0.0 {
                    return Err(MapError::BadRadius {
                        element: el,
                        radius: row.radius,
                    });
                }
                for k in 0..row.count {
                    let f = if row.count == 1 {
                        0.0
                    } else {
                        f64::from(k) / f64::from(row.count - 1)
                    };
                    let c = Circle {
                        x: row.from[0] + f * (row.to[0] - row.from[0]),
                        y: row.from[1] + f * (row.to[1] - row.from[1]),
                        radius: row.radius,
                    };
                    placed_ok(&format!("{el} #{}", k + 1), Placed::Circle(&c))?;
                    obstacles.push(Obstacle {
                        name: format!("{name} #{}", k + 1),
                        kind: ob.kind,
                        shape: Shape::Circle(c),
                    });
                }
            }
        }

        let mut zones: Vec<Zone> = Vec::with_capacity(spec.zones.len());
        for (i, z) in spec.zones.iter().enumerate() {
            let el = element("zones", i, Some(&z.name));
            if zones.iter().any(|o| o.name == z.name) {
                return Err(MapError::DuplicateName { element: el });
            }
            let shape = match (&z.rect, &z.circle) {
                (Some(r), None) => ZoneShape::Rect(rect(&el, r)?),
                (None, Some(c)) => ZoneShape::Circle(circle(&el, c)?),
                (r, c) => {
                    return Err(MapError::Shape {
                        element: el,
                        expected: "`rect`, `circle`",
                        given: usize::from(r.is_some()) + usize::from(c.is_some()),
                    });
                }
            };
            match &shape {
                ZoneShape::Rect(r) => placed_ok(&el, Placed::Polygon(&r.to_polygon()))?,
                ZoneShape::Circle(c) => placed_ok(&el, Placed::Circle(c))?,
            }
            zones.push(Zone {
                name: z.name.clone(),
                shape,
            });
        }

        let mut routes = Vec::with_capacity(spec.routes.len());
        for (i, r) in spec.routes.iter().enumerate() {
            let el = format!("routes[{i}] ({} -> {})", r.start, r.goal);
            for zone in [&r.start, &r.goal] {
                if !zones.iter().any(|z| &z.name == zone) {
                    return Err(MapError::UnknownZone {
                        element: el,
                        zone: zone.clone(),
                    });
                }
            }
            routes.push(Route {
                start: r.start.clone(),
                goal: r.goal.clone(),
            });
        }

        let mut lanes: Vec<Lane> = Vec::with_capacity(spec.lanes.len());
        for (i, l) in spec.lanes.iter().enumerate() {
            let el = element("lanes", i, Some(&l.name));
            if lanes.iter().any(|o| o.name == l.name) {
                return Err(MapError::DuplicateName { element: el });
            }
            if l.points.len() < 2 {
                return Err(MapError::TooFewVertices {
                    element: el,
                    count: l.points.len(),
                    min: 2,
                });
            }
            if !l.points.iter().flatten().all(|v| v.is_finite()) {
                return Err(MapError::NonFinite { element: el });
            }
            within_extent(&el, l.points.iter().flatten().copied())?;
            for (k, w) in l.points.windows(2).enumerate() {
                if w[0] == w[1] {
                    return Err(MapError::RepeatedVertex {
                        element: el,
                        index: k + 1,
                    });
                }
                if segment_meets_outline(w[0], w[1], &bounds) || !bounds.contains(w[0][0], w[0][1])
                {
                    return Err(MapError::OutsideBounds { element: el });
                }
                for (j, ld) in land.iter().enumerate() {
                    if segment_meets_outline(w[0], w[1], &ld.polygon)
                        || ld.polygon.contains(w[0][0], w[0][1])
                    {
                        return Err(MapError::OverlapsLand {
                            element: el,
                            land: element("land", j, Some(&ld.name)),
                        });
                    }
                }
            }
            lanes.push(Lane {
                name: l.name.clone(),
                points: l.points.clone(),
            });
        }

        let land_polys: Vec<Polygon> = land.iter().map(|l| l.polygon.clone()).collect();
        let mut circles = Vec::new();
        let mut polys = Vec::new();
        for ob in &obstacles {
            match &ob.shape {
                Shape::Circle(c) => circles.push(*c),
                Shape::Polygon(p) => polys.push(p.clone()),
            }
        }
        let grid = Grid::build(&bounds, &land_polys, &polys, &circles, GRID_CELL_M)?;

        Ok(Map {
            name: spec.name.clone(),
            description: spec.description.clone(),
            origin: GeoOrigin {
                lat_deg: o.lat_deg,
                lon_deg: o.lon_deg,
            },
            bounds,
            land,
            obstacles,
            zones,
            routes,
            lanes,
            grid,
            chart: std::sync::OnceLock::new(),
        })
    }
}

/// Validates a polygon and returns it counter-clockwise. A closing vertex equal to the
/// first is dropped.
fn polygon(el: &str, pts: &[[f64; 2]]) -> Result<Polygon, MapError> {
    let mut pts = pts.to_vec();
    if pts.len() > 3 && pts.first() == pts.last() {
        pts.pop();
    }
    let n = pts.len();
    if n < 3 {
        return Err(MapError::TooFewVertices {
            element: el.to_string(),
            count: n,
            min: 3,
        });
    }
    if !pts.iter().flatten().all(|v| v.is_finite()) {
        return Err(MapError::NonFinite {
            element: el.to_string(),
        });
    }
    within_extent(el, pts.iter().flatten().copied())?;
    if let Some(i) = (0..n).find(|&i| pts[i] == pts[(i + n - 1) % n]) {
        return Err(MapError::RepeatedVertex {
            element: el.to_string(),
            index: i,
        });
    }
    let mut p = Polygon { points: pts };
    if collinear(&p.points) {
        return Err(MapError::ZeroArea {
            element: el.to_string(),
        });
    }
    if let Some((edge_a, edge_b)) = first_self_intersection(&p.points) {
        return Err(MapError::SelfIntersecting {
            element: el.to_string(),
            edge_a,
            edge_b,
        });
    }
    let bb = p.aabb();
    let scale = bb.width() * bb.width() + bb.height() * bb.height();
    if p.area() <= 1e-12 * scale {
        return Err(MapError::ZeroArea {
            element: el.to_string(),
        });
    }
    if p.signed_area() < 0.0 {
        p.points.reverse();
    }
    Ok(p)
}

/// Whether all vertices lie (numerically) on one line.
fn collinear(pts: &[[f64; 2]]) -> bool {
    let p0 = pts[0];
    let d2 = |p: &[f64; 2]| (p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2);
    let far = pts
        .iter()
        .copied()
        .fold(p0, |a, p| if d2(&p) > d2(&a) { p } else { a });
    let scale = d2(&far);
    pts.iter()
        .all(|&p| geom::cross3(p0, far, p).abs() <= 1e-9 * scale)
}

/// Refuses any finite value beyond [`MAX_COORD_M`] in magnitude.
fn within_extent(el: &str, vals: impl IntoIterator<Item = f64>) -> Result<(), MapError> {
    match vals.into_iter().find(|v| v.abs() > MAX_COORD_M) {
        Some(v) => Err(MapError::OutOfExtent {
            element: el.to_string(),
            value_m: v,
            limit_m: MAX_COORD_M,
        }),
        None => Ok(()),
    }
}

fn circle(el: &str, c: &CircleSpec) -> Result<Circle, MapError> {
    if !(c.x.is_finite() && c.y.is_finite() && c.radius.is_finite()) {
        return Err(MapError::NonFinite {
            element: el.to_string(),
        });
    }
    within_extent(el, [c.x, c.y, c.radius])?;
    if c.radius <= 0.0 {
        return Err(MapError::BadRadius {
            element: el.to_string(),
            radius: c.radius,
        });
    }
    Ok(Circle {
        x: c.x,
        y: c.y,
        radius: c.radius,
    })
}

fn rect(el: &str, r: &RectSpec) -> Result<Rect, MapError> {
    let vals = [r.cx, r.cy, r.length, r.width, r.heading_deg];
    if !vals.iter().all(|v| v.is_finite()) {
        return Err(MapError::NonFinite {
            element: el.to_string(),
        });
    }
    within_extent(el, [r.cx, r.cy, r.length, r.width])?;
    for (v, what) in [(r.length, "length"), (r.width, "width")] {
        if v <= 0.0 {
            return Err(MapError::BadSize {
                element: el.to_string(),
                what,
            });
        }
    }
    Ok(Rect {
        cx: r.cx,
        cy: r.cy,
        length: r.length,
        width: r.width,
        heading_deg: r.heading_deg,
    })
}
