//! Plane geometry for port maps: polygons, circles, rotated rectangles and the exact
//! primitive tests (ray/segment, ray/circle, point/segment distance, segment crossing)
//! that the grid queries and the brute-force references share.
//!
//! Invariant: every predicate used by the accelerated queries is defined once here, so
//! the grid and the brute-force reference in the tests compute bit-identical distances.

/// A simple polygon in world coordinates (m, `x` east, `y` north).
///
/// Vertices are stored **counter-clockwise**, without repeating the first vertex. A
/// polygon inside a [`Map`](super::Map) has been validated: at least 3 finite, distinct
/// vertices, non-zero area and no self-intersection.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    /// Vertices `[x, y]` in metres, counter-clockwise.
    pub points: Vec<[f64; 2]>,
}

/// A solid disc: a buoy, a mooring dolphin, or a circular zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre, east of the origin, m.
    pub x: f64,
    /// Centre, north of the origin, m.
    pub y: f64,
    /// Radius, m (> 0).
    pub radius: f64,
}

/// A rotated rectangle: a moored craft, a workboat, or a rectangular zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre, east of the origin, m.
    pub cx: f64,
    /// Centre, north of the origin, m.
    pub cy: f64,
    /// Extent along the heading axis, m (> 0).
    pub length: f64,
    /// Extent across the heading axis, m (> 0).
    pub width: f64,
    /// Direction of the length axis, degrees **counter-clockwise from east** (the world
    /// frame's heading convention); only its value modulo 180 matters.
    pub heading_deg: f64,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest `x`, m.
    pub min_x: f64,
    /// Smallest `y`, m.
    pub min_y: f64,
    /// Largest `x`, m.
    pub max_x: f64,
    /// Largest `y`, m.
    pub max_y: f64,
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb {
        min_x: f64::INFINITY,
        min_y: f64::INFINITY,
        max_x: f64::NEG_INFINITY,
        max_y: f64::NEG_INFINITY,
    };

    /// The smallest box containing `self` and the point.
    pub fn include(self, x: f64, y: f64) -> Aabb {
        Aabb {
            min_x: self.min_x.min(x),
            min_y: self.min_y.min(y),
            max_x: self.max_x.max(x),
            max_y: self.max_y.max(y),
        }
    }

    /// The smallest box containing both boxes.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min_x: self.min_x.min(o.min_x),
            min_y: self.min_y.min(o.min_y),
            max_x: self.max_x.max(o.max_x),
            max_y: self.max_y.max(o.max_y),
        }
    }

    /// Width (`x` extent), m.
    pub fn width(&self) -> f64 {
        self.max_x - self.min_x
    }

    /// Height (`y` extent), m.
    pub fn height(&self) -> f64 {
        self.max_y - self.min_y
    }
}

impl Polygon {
    /// Signed area, m² (positive for counter-clockwise vertex order).
    pub fn signed_area(&self) -> f64 {
        signed_area(&self.points)
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }

    /// Whether the point lies inside (crossing-number rule; points exactly on an edge
    /// may go either way).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        point_in_ring(&self.points, x, y)
    }

    /// The bounding box of the vertices.
    pub fn aabb(&self) -> Aabb {
        self.points
            .iter()
            .fold(Aabb::EMPTY, |b, p| b.include(p[0], p[1]))
    }

    /// Edges `(a, b)` in vertex order, the last one closing the ring.
    pub fn edges(&self) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        let n = self.points.len();
        (0..n).map(move |i| (self.points[i], self.points[(i + 1) % n]))
    }

    /// Distance from the point to the polygon's outline, m (0 on an edge; positive both
    /// inside and outside).
    pub fn distance_to_outline(&self, x: f64, y: f64) -> f64 {
        self.edges()
            .map(|(a, b)| point_segment_distance(x, y, a, b))
            .fold(f64::INFINITY, f64::min)
    }
}

impl Rect {
    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]
            .map(|(u, v)| [self.cx + c * u - s * v, self.cy + s * u + c * v])
    }

    /// Whether the point lies inside the rectangle (boundary included).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        let (dx, dy) = (x - self.cx, y - self.cy);
        let u = c * dx + s * dy;
        let v = -s * dx + c * dy;
        u.abs() <= 0.5 * self.length && v.abs() <= 0.5 * self.width
    }

    /// The rectangle as a polygon.
    pub fn to_polygon(&self) -> Polygon {
        Polygon {
            points: self.corners().to_vec(),
        }
    }
}

impl Circle {
    /// Whether the point lies inside the disc (boundary included).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.x, y - self.y);
        dx * dx + dy * dy <= self.radius * self.radius
    }
}

/// Twice the signed area of the triangle `(o, a, b)`: positive if `b` is left of `o -> a`.
#[inline]
pub(crate) fn cross3(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Shoelace signed area of a ring, m².
pub(crate) fn signed_area(pts: &[[f64; 2]]) -> f64 {
    let n = pts.len();
    let mut s = 0.0;
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// Crossing-number point-in-polygon test with the half-open rule on `y`, so a ray
/// through a vertex is counted once.
pub(crate) fn point_in_ring(pts: &[[f64; 2]], x: f64, y: f64) -> bool {
    let n = pts.len();
    let mut inside = false;
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (pts[i], pts[j]);
        if (a[1] > y) != (b[1] > y) {
            let xi = a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if x < xi {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Distance from a point to the closed segment `a-b`, m.
#[inline]
pub(crate) fn point_segment_distance(x: f64, y: f64, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (x - a[0], y - a[1]);
    let ee = ex * ex + ey * ey;
    let t = if ee > 0.0 {
        ((wx * ex + wy * ey) / ee).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (wx - t * ex, wy - t * ey);
    (dx * dx + dy * dy).sqrt()
}

/// Whether the closed segments `p1-p2` and `q1-q2` share a point (touching counts).
pub(crate) fn segments_intersect(p1: [f64; 2], p2: [f64; 2], q1: [f64; 2], q2: [f64; 2]) -> bool {
    let d1 = cross3(q1, q2, p1);
    let d2 = cross3(q1, q2, p2);
    let d3 = cross3(p1, p2, q1);
    let d4 = cross3(p1, p2, q2);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
        p[0] >= a[0].min(b[0])
            && p[0] <= a[0].max(b[0])
            && p[1] >= a[1].min(b[1])
            && p[1] <= a[1].max(b[1])
    };
    (d1 == 0.0 && on(q1, q2, p1))
        || (d2 == 0.0 && on(q1, q2, p2))
        || (d3 == 0.0 && on(p1, p2, q1))
        || (d4 == 0.0 && on(p1, p2, q2))
}

/// A segment prepared for ray tests: start `a` and edge vector `e = b - a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Seg {
    pub ax: f64,
    pub ay: f64,
    pub ex: f64,
    pub ey: f64,
}

impl Seg {
    #[inline]
    pub fn new(a: [f64; 2], b: [f64; 2]) -> Seg {
        Seg {
            ax: a[0],
            ay: a[1],
            ex: b[0] - a[0],
            ey: b[1] - a[1],
        }
    }

    #[inline]
    pub fn a(&self) -> [f64; 2] {
        [self.ax, self.ay]
    }

    #[inline]
    pub fn b(&self) -> [f64; 2] {
        [self.ax + self.ex, self.ay + self.ey]
    }

    /// Distance from a point to this segment, m.
    #[inline]
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        let (wx, wy) = (x - self.ax, y - self.ay);
        let ee = self.ex * self.ex + self.ey * self.ey;
        let t = ((wx * self.ex + wy * self.ey) / ee).clamp(0.0, 1.0);
        let (dx, dy) = (wx - t * self.ex, wy - t * self.ey);
        (dx * dx + dy * dy).sqrt()
    }
}

/// The ray/segment intersection as `(nt, nu, d)` with `d = |denominator| >= 0`: the ray
/// meets the segment at `t = nt / d` metres along the unit direction `(dx, dy)` from
/// `(ox, oy)`, at fraction `nu / d` of the segment, iff `nt >= 0` and `0 <= nu <= d`
/// with `d > 0`. Lets the hot loop reject or order candidates without dividing.
#[inline(always)]
pub(crate) fn ray_segment_parts(ox: f64, oy: f64, dx: f64, dy: f64, s: &Seg) -> (f64, f64, f64) {
    let denom = dx * s.ey - dy * s.ex;
    let sign = if denom < 0.0 { -1.0 } else { 1.0 };
    let (wx, wy) = (s.ax - ox, s.ay - oy);
    let nt = (wx * s.ey - wy * s.ex) * sign;
    let nu = (wx * dy - wy * dx) * sign;
    (nt, nu, denom * sign)
}

/// Ray parameter `t >= 0` (metres along the unit direction `(dx, dy)` from `(ox, oy)`)
/// of the first point of segment `s`, or `+inf` on a miss. A ray parallel to the
/// segment misses it (a collinear graze has no well-defined first point that matters
/// for ranging: the adjacent edges of the polygon report it). The grid's ray walk
/// inlines the same arithmetic; this is the reference the tests hold it to.
#[cfg(test)]
pub(crate) fn ray_segment(ox: f64, oy: f64, dx: f64, dy: f64, s: &Seg) -> f64 {
    let (nt, nu, d) = ray_segment_parts(ox, oy, dx, dy, s);
    if d > 0.0 && nt >= 0.0 && nu >= 0.0 && nu <= d {
        nt / d
    } else {
        f64::INFINITY
    }
}

/// Ray parameter of the first point of the solid disc `c` along the unit direction
/// `(dx, dy)`: 0 if the origin is inside, `+inf` on a miss.
#[inline(always)]
pub(crate) fn ray_circle(ox: f64, oy: f64, dx: f64, dy: f64, c: &Circle) -> f64 {
    let (wx, wy) = (ox - c.x, oy - c.y);
    let cc = wx * wx + wy * wy - c.radius * c.radius;
    let b = wx * dx + wy * dy;
    let disc = b * b - cc;
    let t = -b - disc.max(0.0).sqrt();
    if cc <= 0.0 {
        0.0
    } else if b < 0.0 && disc >= 0.0 {
        t
    } else {
        f64::INFINITY
    }
}

/// Whether the closed segment `a-b` meets the axis-aligned box (exact separating-axis
/// test).
pub(crate) fn segment_meets_box(a: [f64; 2], b: [f64; 2], bx: &Aabb) -> bool {
    if a[0].max(b[0]) < bx.min_x
        || a[0].min(b[0]) > bx.max_x
        || a[1].max(b[1]) < bx.min_y
        || a[1].min(b[1]) > bx.max_y
    {
        return false;
    }
    let corners = [
        [bx.min_x, bx.min_y],
        [bx.max_x, bx.min_y],
        [bx.max_x, bx.max_y],
        [bx.min_x, bx.max_y],
    ];
    let mut pos = false;
    let mut neg = false;
    for c in corners {
        let s = cross3(a, b, c);
        pos |= s >= 0.0;
        neg |= s <= 0.0;
    }
    pos && neg
}

/// Distance from a point to an axis-aligned box (0 inside).
#[inline]
pub(crate) fn point_box_distance(x: f64, y: f64, bx: &Aabb) -> f64 {
    let dx = (bx.min_x - x).max(0.0).max(x - bx.max_x);
    let dy = (bx.min_y - y).max(0.0).max(y - bx.max_y);
    (dx * dx + dy * dy).sqrt()
}

/// Whether two polygons share any point (edges touching or crossing, or one inside the
/// other).
pub(crate) fn polygons_overlap(p: &Polygon, q: &Polygon) -> bool {
    let (bp, bq) = (p.aabb(), q.aabb());
    if bp.max_x < bq.min_x || bq.max_x < bp.min_x || bp.max_y < bq.min_y || bq.max_y < bp.min_y {
        return false;
    }
    for (a, b) in p.edges() {
        for (c, d) in q.edges() {
            if segments_intersect(a, b, c, d) {
                return true;
            }
        }
    }
    q.contains(p.points[0][0], p.points[0][1]) || p.contains(q.points[0][0], q.points[0][1])
}

/// Whether a disc and a polygon share any point.
pub(crate) fn circle_polygon_overlap(c: &Circle, p: &Polygon) -> bool {
    p.contains(c.x, c.y) || p.distance_to_outline(c.x, c.y) <= c.radius
}

/// Whether polygon `p` lies strictly inside polygon `outer` (no shared boundary point).
pub(crate) fn polygon_inside(p: &Polygon, outer: &Polygon) -> bool {
    if !p.points.iter().all(|v| outer.contains(v[0], v[1])) {
        return false;
    }
    !p.edges()
        .any(|(a, b)| outer.edges().any(|(c, d)| segments_intersect(a, b, c, d)))
}

/// Whether disc `c` lies strictly inside polygon `outer`.
pub(crate) fn circle_inside(c: &Circle, outer: &Polygon) -> bool {
    outer.contains(c.x, c.y) && outer.distance_to_outline(c.x, c.y) > c.radius
}

/// Whether the segment `a-b` meets any edge of the polygon.
pub(crate) fn segment_meets_outline(a: [f64; 2], b: [f64; 2], p: &Polygon) -> bool {
    p.edges().any(|(c, d)| segments_intersect(a, b, c, d))
}

/// The first pair of non-adjacent edges `(i, j)` (edge `i` runs from vertex `i` to
/// `i + 1`) that touch or cross, or adjacent edges that fold back onto each other.
pub(crate) fn first_self_intersection(pts: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = pts.len();
    let edge = |i: usize| (pts[i], pts[(i + 1) % n]);
    for i in 0..n {
        let (a, b) = edge(i);
        // Adjacent edge i+1 shares vertex b: it overlaps edge i only when it folds back.
        let (_, c) = edge((i + 1) % n);
        if cross3(a, b, c) == 0.0 {
            let dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1]);
            if dot < 0.0 {
                return Some((i, (i + 1) % n));
            }
        }
        for j in (i + 2)..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing vertex
            }
            let (c, d) = edge(j);
            if segments_intersect(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_segment_hits_and_misses() {
        let s = Seg::new([10.0, -5.0], [10.0, 5.0]);
        assert_eq!(ray_segment(0.0, 0.0, 1.0, 0.0, &s), 10.0);
        assert!(ray_segment(0.0, 0.0, -1.0, 0.0, &s).is_infinite());
        assert!(ray_segment(0.0, 6.0, 1.0, 0.0, &s).is_infinite());
        assert!(ray_segment(0.0, 0.0, 0.0, 1.0, &s).is_infinite());
    }

    #[test]
    fn ray_circle_cases() {
        let c = Circle {
            x: 10.0,
            y: 0.0,
            radius: 2.0,
        };
        assert!((ray_circle(0.0, 0.0, 1.0, 0.0, &c) - 8.0).abs() < 1e-12);
        assert_eq!(ray_circle(10.5, 0.0, 1.0, 0.0, &c), 0.0);
        assert!(ray_circle(0.0, 3.0, 1.0, 0.0, &c).is_infinite());
        assert!(ray_circle(20.0, 0.0, 1.0, 0.0, &c).is_infinite());
    }

    #[test]
    fn self_intersection_detection() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(first_self_intersection(&square), None);
        let bowtie = [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]];
        assert!(first_self_intersection(&bowtie).is_some());
        let spike = [[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        assert!(first_self_intersection(&spike).is_some());
        let tri = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        assert_eq!(first_self_intersection(&tri), None);
    }

    #[test]
    fn rect_corners_are_ccw_and_rotated() {
        let r = Rect {
            cx: 0.0,
            cy: 0.0,
            length: 4.0,
            width: 2.0,
            heading_deg: 90.0,
        };
        let p = r.to_polygon();
        assert!((p.signed_area() - 8.0).abs() < 1e-9);
        assert!(r.contains(0.0, 1.9) && !r.contains(1.5, 0.0));
        assert!(p.contains(0.0, 1.9) && !p.contains(1.5, 0.0));
    }

    #[test]
    fn segment_box() {
        let b = Aabb {
            min_x: 0.0,
            min_y: 0.0,
            max_x: 1.0,
            max_y: 1.0,
        };
        assert!(segment_meets_box([-1.0, 0.5], [2.0, 0.5], &b));
        assert!(!segment_meets_box([-1.0, 1.5], [0.4, 3.0], &b));
        assert!(!segment_meets_box([1.5, -1.0], [3.0, 0.4], &b));
        assert!(segment_meets_box([0.2, 0.2], [0.3, 0.3], &b));
    }
}
