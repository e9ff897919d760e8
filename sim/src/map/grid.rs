//! The uniform-grid acceleration structure behind every spatial query of a
//! [`Map`](super::Map): built once at load time, read-only and allocation-free after.
//!
//! Layout (`N = nx * ny` cells of `cs` metres, row-major, `c = iy * nx + ix`):
//!
//! ```text
//! cells[N]   CellSpan: ranges into `segs` (bounds | land | obstacle edges) and `discs`
//! segs[..]   per-cell copies of every edge meeting the cell (closed, padded by EPS)
//! discs[..]  per-cell copies of every obstacle circle meeting the cell
//! skip[N]    per layer: Chebyshev distance (cells) to the nearest non-empty cell, <= 255
//! refs[N]    a reference point inside the cell and its coverage counts
//! homes      each obstacle circle / polygon listed once, in the cell of its centre
//! ```
//!
//! Edges are stored with the **blocked side on their left**: land and obstacle polygons
//! counter-clockwise, the bounds polygon clockwise. Coverage of a query point is the
//! coverage of its cell's reference point plus the signed crossings of the straight path
//! between them, which can only cross edges of that cell.
//!
//! Rays walk the grid with Amanatides–Woo DDA and leap over blocks of empty cells using
//! `skip`. An edge meeting several cells is tested once per cell it is met in; a hit is
//! returned only once the walk has reached the cell the hit lies in, so duplicates never
//! change the answer.

use super::geom::{
    Aabb, Circle, Polygon, Seg, cross3, point_box_distance, ray_circle, ray_segment,
    segment_meets_box,
};

/// Padding of the cell boxes used to register primitives, m. Registration is
/// conservative, so hits that round across a cell boundary are still found.
const EPS: f64 = 1e-6;

/// Layer index: bounds and land edges.
pub(crate) const L_BOUNDARY: usize = 0;
/// Layer index: obstacle polygons and circles.
pub(crate) const L_OBSTACLES: usize = 1;
/// Layer index: everything.
pub(crate) const L_ALL: usize = 2;

/// Where one cell's primitives are: `segs[bounds..land]` bounds edges,
/// `segs[land..obst]` land edges, `segs[obst..seg_end]` obstacle edges,
/// `discs[circ..circ_end]` obstacle circles.
#[derive(Debug, Clone, Copy, Default)]
struct CellSpan {
    bounds: u32,
    land: u32,
    obst: u32,
    seg_end: u32,
    circ: u32,
    circ_end: u32,
}

impl CellSpan {
    #[inline]
    fn segs(&self, layer: usize) -> (usize, usize) {
        match layer {
            L_BOUNDARY => (self.bounds as usize, self.obst as usize),
            L_OBSTACLES => (self.obst as usize, self.seg_end as usize),
            _ => (self.bounds as usize, self.seg_end as usize),
        }
    }
}

/// A point inside a cell, away from every edge, and how many blocked regions cover it.
#[derive(Debug, Clone, Copy, Default)]
struct RefPoint {
    x: f64,
    y: f64,
    /// 1 when outside the bounds polygon.
    outside: i32,
    /// Number of land polygons containing the point.
    land: i32,
    /// Number of obstacle polygons containing the point.
    obst: i32,
}

/// Items listed once each, in the cell that holds their reference point (CSR).
#[derive(Debug, Clone, Default)]
struct Home {
    /// `items[start[c]..start[c + 1]]` are cell `c`'s items; `len = N + 1`.
    start: Vec<u32>,
    items: Vec<u32>,
}

/// Coverage of a point: which blocked regions contain it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Coverage {
    /// Outside the bounds polygon.
    pub outside: bool,
    /// Inside at least one land polygon.
    pub land: bool,
    /// Inside an obstacle polygon or circle.
    pub obstacle: bool,
}

impl Coverage {
    #[inline]
    pub fn navigable(&self) -> bool {
        !(self.outside || self.land || self.obstacle)
    }
}

/// The grid. See the module docs for the layout.
#[derive(Debug, Clone)]
pub(crate) struct Grid {
    x0: f64,
    y0: f64,
    cs: f64,
    inv_cs: f64,
    nx: usize,
    ny: usize,
    cells: Vec<CellSpan>,
    segs: Vec<Seg>,
    discs: Vec<Circle>,
    skip: Vec<[u8; 4]>,
    refs: Vec<RefPoint>,
    circles: Vec<Circle>,
    polys: Vec<Polygon>,
    poly_boxes: Vec<Aabb>,
    circle_home: Home,
    poly_home: Home,
    max_circle_radius: f64,
    max_poly_reach: f64,
}

/// Primitive class while building; the order is the storage order inside a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Class {
    Bounds = 0,
    Land = 1,
    Obstacle = 2,
}

impl Grid {
    /// Builds the grid over every primitive, with cells of `cell_size` metres.
    pub fn build(
        bounds: &Polygon,
        land: &[Polygon],
        polys: &[Polygon],
        circles: &[Circle],
        cell_size: f64,
    ) -> Grid {
        // Extent: everything, plus one cell of margin.
        let mut ext = bounds.aabb();
        for p in land.iter().chain(polys) {
            ext = ext.union(p.aabb());
        }
        for c in circles {
            ext = ext
                .include(c.x - c.radius, c.y - c.radius)
                .include(c.x + c.radius, c.y + c.radius);
        }
        let cs = cell_size;
        let x0 = ext.min_x - cs;
        let y0 = ext.min_y - cs;
        let nx = ((ext.width() / cs).ceil() as usize + 2).max(1);
        let ny = ((ext.height() / cs).ceil() as usize + 2).max(1);
        let n = nx * ny;
        let mut g = Grid {
            x0,
            y0,
            cs,
            inv_cs: 1.0 / cs,
            nx,
            ny,
            cells: vec![CellSpan::default(); n],
            segs: Vec::new(),
            discs: Vec::new(),
            skip: vec![[0; 4]; n],
            refs: vec![RefPoint::default(); n],
            circles: circles.to_vec(),
            polys: polys.to_vec(),
            poly_boxes: polys.iter().map(Polygon::aabb).collect(),
            circle_home: Home::default(),
            poly_home: Home::default(),
            max_circle_radius: circles.iter().map(|c| c.radius).fold(0.0, f64::max),
            max_poly_reach: 0.0,
        };

        // Every edge with its class, blocked side on the left.
        let mut edges: Vec<(Class, Seg)> = Vec::new();
        for (a, b) in bounds.edges() {
            edges.push((Class::Bounds, Seg::new(b, a)));
        }
        for p in land {
            edges.extend(p.edges().map(|(a, b)| (Class::Land, Seg::new(a, b))));
        }
        for p in polys {
            edges.extend(p.edges().map(|(a, b)| (Class::Obstacle, Seg::new(a, b))));
        }

        // (cell, class, edge) registrations, sorted into per-cell runs.
        let mut reg: Vec<(usize, Class, usize)> = Vec::new();
        for (k, (class, s)) in edges.iter().enumerate() {
            let (a, b) = (s.a(), s.b());
            let bb = Aabb::EMPTY.include(a[0], a[1]).include(b[0], b[1]);
            g.for_cells_in_box(&bb, EPS, |c, ix, iy| {
                if segment_meets_box(a, b, &g.cell_box(ix, iy, EPS)) {
                    reg.push((c, *class, k));
                }
            });
        }
        reg.sort_unstable();
        let mut it = reg.iter().peekable();
        for c in 0..n {
            let span = &mut g.cells[c];
            for (class, field) in [
                (Class::Bounds, 0usize),
                (Class::Land, 1),
                (Class::Obstacle, 2),
            ] {
                let at = g.segs.len() as u32;
                match field {
                    0 => span.bounds = at,
                    1 => span.land = at,
                    _ => span.obst = at,
                }
                while let Some(&&(rc, rclass, k)) = it.peek() {
                    if rc != c || rclass != class {
                        break;
                    }
                    g.segs.push(edges[k].1);
                    it.next();
                }
            }
            span.seg_end = g.segs.len() as u32;
        }

        let mut creg: Vec<(usize, usize)> = Vec::new();
        for (k, ci) in circles.iter().enumerate() {
            let bb = Aabb::EMPTY
                .include(ci.x - ci.radius, ci.y - ci.radius)
                .include(ci.x + ci.radius, ci.y + ci.radius);
            g.for_cells_in_box(&bb, EPS, |c, ix, iy| {
                if point_box_distance(ci.x, ci.y, &g.cell_box(ix, iy, EPS)) <= ci.radius {
                    creg.push((c, k));
                }
            });
        }
        creg.sort_unstable();
        let mut it = creg.iter().peekable();
        for c in 0..n {
            g.cells[c].circ = g.discs.len() as u32;
            while let Some(&&(rc, k)) = it.peek() {
                if rc != c {
                    break;
                }
                g.discs.push(circles[k]);
                it.next();
            }
            g.cells[c].circ_end = g.discs.len() as u32;
        }

        g.build_skip();
        g.build_refs(bounds, land, polys);

        let centres: Vec<(f64, f64)> = circles.iter().map(|c| (c.x, c.y)).collect();
        g.circle_home = g.build_home(&centres);
        let centres: Vec<(f64, f64)> = g
            .poly_boxes
            .iter()
            .map(|b| (0.5 * (b.min_x + b.max_x), 0.5 * (b.min_y + b.max_y)))
            .collect();
        g.poly_home = g.build_home(&centres);
        g.max_poly_reach = g
            .poly_boxes
            .iter()
            .map(|b| 0.5 * b.width().hypot(b.height()))
            .fold(0.0, f64::max);
        g
    }

    /// The box of cell `(ix, iy)`, padded by `pad` metres.
    fn cell_box(&self, ix: usize, iy: usize, pad: f64) -> Aabb {
        let x = self.x0 + ix as f64 * self.cs;
        let y = self.y0 + iy as f64 * self.cs;
        Aabb {
            min_x: x - pad,
            min_y: y - pad,
            max_x: x + self.cs + pad,
            max_y: y + self.cs + pad,
        }
    }

    /// Clamped cell index of a coordinate along one axis. (Truncation is `floor` for the
    /// non-negative values it is applied to, and avoids a libm call.)
    #[inline]
    fn index(&self, v: f64, origin: f64, n: usize) -> usize {
        let f = (v - origin) * self.inv_cs;
        if f > 0.0 { (f as usize).min(n - 1) } else { 0 }
    }

    /// Calls `f(cell, ix, iy)` for every cell meeting the box padded by `pad`; nothing
    /// when the box is entirely outside the grid.
    #[inline]
    fn for_cells_in_box(&self, bb: &Aabb, pad: f64, mut f: impl FnMut(usize, usize, usize)) {
        let gx1 = self.x0 + self.nx as f64 * self.cs;
        let gy1 = self.y0 + self.ny as f64 * self.cs;
        if bb.max_x + pad < self.x0
            || bb.min_x - pad > gx1
            || bb.max_y + pad < self.y0
            || bb.min_y - pad > gy1
        {
            return;
        }
        let ix0 = self.index(bb.min_x - pad, self.x0, self.nx);
        let ix1 = self.index(bb.max_x + pad, self.x0, self.nx);
        let iy0 = self.index(bb.min_y - pad, self.y0, self.ny);
        let iy1 = self.index(bb.max_y + pad, self.y0, self.ny);
        for iy in iy0..=iy1 {
            for ix in ix0..=ix1 {
                f(iy * self.nx + ix, ix, iy);
            }
        }
    }

    /// Chebyshev distance transform of the non-empty cells, per layer.
    fn build_skip(&mut self) {
        let (nx, ny) = (self.nx, self.ny);
        for layer in [L_BOUNDARY, L_OBSTACLES, L_ALL] {
            const FAR: u32 = u32::MAX / 2;
            let mut d: Vec<u32> = self
                .cells
                .iter()
                .map(|s| {
                    let (a, b) = s.segs(layer);
                    let circ = layer != L_BOUNDARY && s.circ_end > s.circ;
                    if a < b || circ { 0 } else { FAR }
                })
                .collect();
            for iy in 0..ny {
                for ix in 0..nx {
                    let mut m = d[iy * nx + ix];
                    if ix > 0 {
                        m = m.min(d[iy * nx + ix - 1] + 1);
                    }
                    if iy > 0 {
                        let r = (iy - 1) * nx;
                        m = m.min(d[r + ix] + 1);
                        if ix > 0 {
                            m = m.min(d[r + ix - 1] + 1);
                        }
                        if ix + 1 < nx {
                            m = m.min(d[r + ix + 1] + 1);
                        }
                    }
                    d[iy * nx + ix] = m;
                }
            }
            for iy in (0..ny).rev() {
                for ix in (0..nx).rev() {
                    let mut m = d[iy * nx + ix];
                    if ix + 1 < nx {
                        m = m.min(d[iy * nx + ix + 1] + 1);
                    }
                    if iy + 1 < ny {
                        let r = (iy + 1) * nx;
                        m = m.min(d[r + ix] + 1);
                        if ix > 0 {
                            m = m.min(d[r + ix - 1] + 1);
                        }
                        if ix + 1 < nx {
                            m = m.min(d[r + ix + 1] + 1);
                        }
                    }
                    d[iy * nx + ix] = m;
                }
            }
            for (s, v) in self.skip.iter_mut().zip(d) {
                s[layer] = v.min(255) as u8;
            }
        }
    }

    /// Picks each cell's reference point and counts the regions covering it.
    fn build_refs(&mut self, bounds: &Polygon, land: &[Polygon], polys: &[Polygon]) {
        // Offsets (fractions of a cell) chosen off every simple rational grid line, so a
        // reference point rarely shares a coordinate with a hand-written vertex.
        const CANDIDATES: [(f64, f64); 6] = [
            (0.5173, 0.4791),
            (0.3119, 0.6737),
            (0.7261, 0.2213),
            (0.1337, 0.8669),
            (0.9043, 0.4421),
            (0.4409, 0.0957),
        ];
        let land_boxes: Vec<Aabb> = land.iter().map(Polygon::aabb).collect();
        for iy in 0..self.ny {
            for ix in 0..self.nx {
                let c = iy * self.nx + ix;
                let span = self.cells[c];
                let segs = &self.segs[span.bounds as usize..span.seg_end as usize];
                let bx = self.cell_box(ix, iy, 0.0);
                let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
                for (fx, fy) in CANDIDATES {
                    let x = bx.min_x + fx * self.cs;
                    let y = bx.min_y + fy * self.cs;
                    let clear = segs
                        .iter()
                        .map(|s| s.distance(x, y))
                        .fold(f64::INFINITY, f64::min);
                    if clear > best.0 {
                        best = (clear, x, y);
                    }
                    if clear > 1e-3 {
                        break;
                    }
                }
                let (_, x, y) = best;
                let count = |ps: &[Polygon], boxes: &[Aabb]| {
                    ps.iter()
                        .zip(boxes)
                        .filter(|(p, b)| {
                            x >= b.min_x
                                && x <= b.max_x
                                && y >= b.min_y
                                && y <= b.max_y
                                && p.contains(x, y)
                        })
                        .count() as i32
                };
                self.refs[c] = RefPoint {
                    x,
                    y,
                    outside: i32::from(!bounds.contains(x, y)),
                    land: count(land, &land_boxes),
                    obst: count(polys, &self.poly_boxes),
                };
            }
        }
    }

    /// Lists item `k` (with reference point `pts[k]`) once, in the cell of its point.
    fn build_home(&self, pts: &[(f64, f64)]) -> Home {
        let n = self.nx * self.ny;
        let mut cell_of: Vec<(usize, u32)> = pts
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| {
                let ix = self.index(x, self.x0, self.nx);
                let iy = self.index(y, self.y0, self.ny);
                (iy * self.nx + ix, k as u32)
            })
            .collect();
        cell_of.sort_unstable();
        let mut start = vec![0u32; n + 1];
        for &(c, _) in &cell_of {
            start[c + 1] += 1;
        }
        for c in 0..n {
            start[c + 1] += start[c];
        }
        Home {
            start,
            items: cell_of.into_iter().map(|(_, k)| k).collect(),
        }
    }

    /// Number of cells `(nx, ny)` and the cell size, m.
    pub fn dims(&self) -> (usize, usize, f64) {
        (self.nx, self.ny, self.cs)
    }

    /// Distance along the ray to the first primitive of `layer`, or `max_range`.
    ///
    /// Hot path: no allocation, no libm call, one square root and three divisions per
    /// ray, then per cell one table load and, in non-empty cells, the primitive tests.
    pub fn raycast(
        &self,
        ox: f64,
        oy: f64,
        dir_x: f64,
        dir_y: f64,
        max_range: f64,
        layer: usize,
    ) -> f64 {
        let len2 = dir_x * dir_x + dir_y * dir_y;
        // Written so NaN inputs take the early return too.
        if !(len2 > 0.0 && len2.is_finite() && ox.is_finite() && oy.is_finite() && max_range > 0.0)
        {
            return max_range;
        }
        let len = len2.sqrt();
        let (dx, dy) = (dir_x / len, dir_y / len);
        let cs = self.cs;
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        // Origin in grid-local metres.
        let (lx, ly) = (ox - self.x0, oy - self.y0);
        let (gw, gh) = (self.nx as f64 * cs, self.ny as f64 * cs);
        let inv_dx = if dx != 0.0 { 1.0 / dx } else { 0.0 };
        let inv_dy = if dy != 0.0 { 1.0 / dy } else { 0.0 };

        // Start cell; a ray from outside is first clipped to the grid box (nothing
        // exists outside it).
        let (mut ix, mut iy) = if lx >= 0.0 && ly >= 0.0 && lx < gw && ly < gh {
            (
                ((lx * self.inv_cs) as isize).min(nx - 1),
                ((ly * self.inv_cs) as isize).min(ny - 1),
            )
        } else {
            let (mut t0, mut t1) = (0.0_f64, max_range);
            if dx != 0.0 {
                let (a, b) = (-lx * inv_dx, (gw - lx) * inv_dx);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            } else if lx < 0.0 || lx > gw {
                return max_range;
            }
            if dy != 0.0 {
                let (a, b) = (-ly * inv_dy, (gh - ly) * inv_dy);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            } else if ly < 0.0 || ly > gh {
                return max_range;
            }
            if t0 > t1 {
                return max_range;
            }
            (
                self.index(ox + dx * t0, self.x0, self.nx) as isize,
                self.index(oy + dy * t0, self.y0, self.ny) as isize,
            )
        };

        let step_x: isize = if dx > 0.0 {
            1
        } else if dx < 0.0 {
            -1
        } else {
            0
        };
        let step_y: isize = if dy > 0.0 {
            1
        } else if dy < 0.0 {
            -1
        } else {
            0
        };
        // Ray parameter where the ray leaves column `ix` / row `iy`.
        let x_exit = |ix: isize| -> f64 {
            if step_x == 0 {
                f64::INFINITY
            } else {
                ((ix + isize::from(step_x > 0)) as f64 * cs - lx) * inv_dx
            }
        };
        let y_exit = |iy: isize| -> f64 {
            if step_y == 0 {
                f64::INFINITY
            } else {
                ((iy + isize::from(step_y > 0)) as f64 * cs - ly) * inv_dy
            }
        };
        let delta_x = if step_x == 0 {
            f64::INFINITY
        } else {
            cs * inv_dx.abs()
        };
        let delta_y = if step_y == 0 {
            f64::INFINITY
        } else {
            cs * inv_dy.abs()
        };
        let mut tmax_x = x_exit(ix);
        let mut tmax_y = y_exit(iy);
        let mut best = f64::INFINITY;

        loop {
            let c = (iy * nx + ix) as usize;
            let skip = self.skip[c][layer];
            if skip == 0 {
                let span = &self.cells[c];
                let (a, b) = span.segs(layer);
                for s in &self.segs[a..b] {
                    let t = ray_segment(ox, oy, dx, dy, s);
                    if t < best {
                        best = t;
                    }
                }
                if layer != L_BOUNDARY {
                    for d in &self.discs[span.circ as usize..span.circ_end as usize] {
                        let t = ray_circle(ox, oy, dx, dy, d);
                        if t < best {
                            best = t;
                        }
                    }
                }
            } else if skip >= 2 {
                // Every cell within `r` of this one is empty: leave the block at once.
                let r = isize::from(skip - 1);
                let tx = x_exit(ix + r * step_x);
                let ty = y_exit(iy + r * step_y);
                let tj = tx.min(ty);
                if tj >= max_range {
                    return max_range;
                }
                if tx <= ty {
                    ix += (r + 1) * step_x;
                    let row = (ly + dy * tj) * self.inv_cs;
                    iy = (row.max(-1.0) as isize).clamp(iy - r, iy + r);
                } else {
                    iy += (r + 1) * step_y;
                    let col = (lx + dx * tj) * self.inv_cs;
                    ix = (col.max(-1.0) as isize).clamp(ix - r, ix + r);
                }
                if ix < 0 || ix >= nx || iy < 0 || iy >= ny {
                    return best.min(max_range);
                }
                tmax_x = x_exit(ix);
                tmax_y = y_exit(iy);
                continue;
            }
            let t_exit = tmax_x.min(tmax_y);
            if best <= t_exit {
                return best.min(max_range);
            }
            if t_exit >= max_range {
                return max_range;
            }
            if tmax_x < tmax_y {
                ix += step_x;
                if ix < 0 || ix >= nx {
                    return best.min(max_range);
                }
                tmax_x += delta_x;
            } else {
                iy += step_y;
                if iy < 0 || iy >= ny {
                    return best.min(max_range);
                }
                tmax_y += delta_y;
            }
        }
    }

    /// Cell of a point, or `None` outside the grid.
    #[inline]
    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = (x - self.x0) * self.inv_cs;
        let fy = (y - self.y0) * self.inv_cs;
        // Written so NaN lands in the `None` branch; truncation is `floor` here.
        if fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64 {
            Some((fx as usize, fy as usize))
        } else {
            None
        }
    }

    /// Which blocked regions contain the point.
    pub fn coverage(&self, x: f64, y: f64) -> Coverage {
        let Some((ix, iy)) = self.cell_of(x, y) else {
            return Coverage {
                outside: true,
                land: false,
                obstacle: false,
            };
        };
        let c = iy * self.nx + ix;
        let r = self.refs[c];
        let span = &self.cells[c];
        let q = [x, y];
        let rp = [r.x, r.y];
        let crossings = |segs: &[Seg]| -> i32 {
            let mut n = 0;
            for s in segs {
                let (a, b) = (s.a(), s.b());
                let sa = cross3(rp, q, a) > 0.0;
                let sb = cross3(rp, q, b) > 0.0;
                if sa == sb {
                    continue;
                }
                let dr = cross3(a, b, rp) > 0.0;
                let dq = cross3(a, b, q) > 0.0;
                if dr != dq {
                    n += if sa { 1 } else { -1 };
                }
            }
            n
        };
        let segs = &self.segs;
        let outside = r.outside + crossings(&segs[span.bounds as usize..span.land as usize]);
        let land = r.land + crossings(&segs[span.land as usize..span.obst as usize]);
        let obst = r.obst + crossings(&segs[span.obst as usize..span.seg_end as usize]);
        let in_disc = self.discs[span.circ as usize..span.circ_end as usize]
            .iter()
            .any(|d| d.contains(x, y));
        Coverage {
            outside: outside > 0,
            land: land > 0,
            obstacle: obst > 0 || in_disc,
        }
    }

    /// Distance from the point to the nearest primitive of any layer, capped at `max`.
    pub fn nearest_distance(&self, x: f64, y: f64, max: f64) -> f64 {
        let Some((ix, iy)) = self.cell_of(x, y) else {
            return 0.0;
        };
        let (ix, iy) = (ix as isize, iy as isize);
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let mut best = max;
        let k0 = isize::from(self.skip[(iy * nx + ix) as usize][L_ALL]);
        let limit = nx.max(ny);
        let visit = |cx: isize, cy: isize, best: &mut f64| {
            if cx < 0 || cy < 0 || cx >= nx || cy >= ny {
                return;
            }
            let span = &self.cells[(cy * nx + cx) as usize];
            for s in &self.segs[span.bounds as usize..span.seg_end as usize] {
                *best = best.min(s.distance(x, y));
            }
            for d in &self.discs[span.circ as usize..span.circ_end as usize] {
                *best = best.min(((x - d.x).hypot(y - d.y) - d.radius).max(0.0));
            }
        };
        let mut k = k0;
        while k <= limit {
            if k > 0 {
                // Everything in ring k lies outside the block of radius k - 1.
                let bx0 = self.x0 + (ix - k + 1) as f64 * self.cs;
                let bx1 = self.x0 + (ix + k) as f64 * self.cs;
                let by0 = self.y0 + (iy - k + 1) as f64 * self.cs;
                let by1 = self.y0 + (iy + k) as f64 * self.cs;
                let lb = (x - bx0).min(bx1 - x).min(y - by0).min(by1 - y);
                if lb >= best {
                    break;
                }
            }
            if k == 0 {
                visit(ix, iy, &mut best);
            } else {
                for cx in (ix - k)..=(ix + k) {
                    visit(cx, iy - k, &mut best);
                    visit(cx, iy + k, &mut best);
                }
                for cy in (iy - k + 1)..=(iy + k - 1) {
                    visit(ix - k, cy, &mut best);
                    visit(ix + k, cy, &mut best);
                }
            }
            k += 1;
        }
        best
    }

    /// Which layers have a primitive within `radius` of the point (boundary edges, land
    /// edges, obstacles), in that order.
    pub fn touches(&self, x: f64, y: f64, radius: f64) -> (bool, bool, bool) {
        let bb = Aabb {
            min_x: x - radius,
            min_y: y - radius,
            max_x: x + radius,
            max_y: y + radius,
        };
        let (mut b, mut l, mut o) = (false, false, false);
        self.for_cells_in_box(&bb, 0.0, |c, _, _| {
            let span = &self.cells[c];
            let segs = &self.segs;
            b |= segs[span.bounds as usize..span.land as usize]
                .iter()
                .any(|s| s.distance(x, y) < radius);
            l |= segs[span.land as usize..span.obst as usize]
                .iter()
                .any(|s| s.distance(x, y) < radius);
            o |= segs[span.obst as usize..span.seg_end as usize]
                .iter()
                .any(|s| s.distance(x, y) < radius)
                || self.discs[span.circ as usize..span.circ_end as usize]
                    .iter()
                    .any(|d| (x - d.x).hypot(y - d.y) < radius + d.radius);
        });
        (b, l, o)
    }

    /// Calls `f` once for every obstacle circle whose disc comes within `radius` of the
    /// point.
    pub fn circles_near(&self, x: f64, y: f64, radius: f64, mut f: impl FnMut(&Circle)) {
        let reach = radius + self.max_circle_radius;
        let bb = Aabb {
            min_x: x - reach,
            min_y: y - reach,
            max_x: x + reach,
            max_y: y + reach,
        };
        let home = &self.circle_home;
        self.for_cells_in_box(&bb, 0.0, |c, _, _| {
            for &k in &home.items[home.start[c] as usize..home.start[c + 1] as usize] {
                let ci = &self.circles[k as usize];
                if (ci.x - x).hypot(ci.y - y) <= radius + ci.radius {
                    f(ci);
                }
            }
        });
    }

    /// Calls `f` once for every obstacle polygon that comes within `radius` of the point.
    pub fn polygons_near(&self, x: f64, y: f64, radius: f64, mut f: impl FnMut(&Polygon)) {
        let reach = radius + self.max_poly_reach;
        let bb = Aabb {
            min_x: x - reach,
            min_y: y - reach,
            max_x: x + reach,
            max_y: y + reach,
        };
        let home = &self.poly_home;
        self.for_cells_in_box(&bb, 0.0, |c, _, _| {
            for &k in &home.items[home.start[c] as usize..home.start[c + 1] as usize] {
                let k = k as usize;
                if point_box_distance(x, y, &self.poly_boxes[k]) > radius {
                    continue;
                }
                let p = &self.polys[k];
                if p.contains(x, y) || p.distance_to_outline(x, y) <= radius {
                    f(p);
                }
            }
        });
    }
}
