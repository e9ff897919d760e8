//! The uniform-grid acceleration structure behind every spatial query of a
//! [`Map`](super::Map): built once at load time, read-only and allocation-free after.
//!
//! Layout (`N = nx * ny` cells of `cs` metres, row-major, `c = iy * nx + ix`):
//!
//! ```text
//! cells[N]   Cell: where its primitives start in `prims` and the offsets of its
//!            bounds | land | obstacle edges | obstacle discs runs
//! skip[3][N] per layer: Chebyshev distance (cells) to the nearest non-empty cell, <= 255
//! prims[..]  per-cell copies of every edge and disc meeting the cell (closed, padded
//!            by EPS); a disc is stored as (x, y, radius, radius²)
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
    Aabb, Circle, Polygon, Seg, cross3, point_box_distance, ray_circle, ray_segment_parts,
    segment_meets_box,
};
use super::{MAX_GRID_CELLS, MapError};

/// Padding of the cell boxes used to register primitives, m. Registration is
/// conservative, so hits that round across a cell boundary are still found.
const EPS: f64 = 1e-6;

/// Layer index: bounds and land edges.
pub(crate) const L_BOUNDARY: usize = 0;
/// Layer index: obstacle polygons and circles.
pub(crate) const L_OBSTACLES: usize = 1;
/// Layer index: everything.
pub(crate) const L_ALL: usize = 2;

/// One cell: its primitives are `prims[base..base + end]`, in runs
/// `[0, land)` bounds edges, `[land, obst)` land edges, `[obst, disc)` obstacle edges,
/// `[disc, end)` obstacle discs.
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    base: u32,
    land: u32,
    obst: u32,
    disc: u32,
    end: u32,
}

impl Cell {
    /// Edge range of a layer, absolute indices into `prims`.
    #[inline]
    fn edges(&self, layer: usize) -> (usize, usize) {
        let b = self.base as usize;
        match layer {
            L_BOUNDARY => (b, b + self.obst as usize),
            L_OBSTACLES => (b + self.obst as usize, b + self.disc as usize),
            _ => (b, b + self.disc as usize),
        }
    }

    /// Disc range, absolute indices into `prims`.
    #[inline]
    fn discs(&self) -> (usize, usize) {
        let b = self.base as usize;
        (b + self.disc as usize, b + self.end as usize)
    }

    /// Run `[from, to)` of offsets as absolute indices.
    #[inline]
    fn run(&self, from: u32, to: u32) -> (usize, usize) {
        let b = self.base as usize;
        (b + from as usize, b + to as usize)
    }
}

/// A disc stored in `prims`.
#[inline(always)]
fn disc_of(p: &Seg) -> Circle {
    Circle {
        x: p.ax,
        y: p.ay,
        radius: p.ex,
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
    cells: Vec<Cell>,
    /// Per layer index, per cell: Chebyshev distance in cells to the nearest cell with a
    /// primitive of that layer (0: this cell has one), capped at 255. One byte per
    /// cell keeps a layer's table in L1 for the ray walks.
    skip: [Vec<u8>; 3],
    prims: Vec<Seg>,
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
    ///
    /// # Errors
    ///
    /// [`MapError::GridTooLarge`] if it would need more than [`MAX_GRID_CELLS`] cells
    /// (checked before anything is allocated, the cell count without overflow).
    pub fn build(
        bounds: &Polygon,
        land: &[Polygon],
        polys: &[Polygon],
        circles: &[Circle],
        cell_size: f64,
    ) -> Result<Grid, MapError> {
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
        // Cells per side as u64 (a float too large saturates), their product checked.
        let side = |len: f64| ((len / cs).ceil() as u64).saturating_add(2).max(1);
        let (sx, sy) = (side(ext.width()), side(ext.height()));
        let cells = sx.saturating_mul(sy);
        if !(cs > 0.0 && cells <= MAX_GRID_CELLS) {
            return Err(MapError::GridTooLarge {
                width_m: ext.width(),
                height_m: ext.height(),
                cells,
                max_cells: MAX_GRID_CELLS,
            });
        }
        let (nx, ny) = (sx as usize, sy as usize);
        let n = nx * ny;
        let mut g = Grid {
            x0,
            y0,
            cs,
            inv_cs: 1.0 / cs,
            nx,
            ny,
            cells: vec![Cell::default(); n],
            skip: [vec![0; n], vec![0; n], vec![0; n]],
            prims: Vec::new(),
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
        let mut it = reg.iter().peekable();
        let mut cit = creg.iter().peekable();
        for c in 0..n {
            let base = g.prims.len();
            let mut offs = [0usize; 3];
            for (slot, class) in [Class::Bounds, Class::Land, Class::Obstacle]
                .into_iter()
                .enumerate()
            {
                if slot > 0 {
                    offs[slot - 1] = g.prims.len() - base;
                }
                while let Some(&&(rc, rclass, k)) = it.peek() {
                    if rc != c || rclass != class {
                        break;
                    }
                    g.prims.push(edges[k].1);
                    it.next();
                }
            }
            offs[2] = g.prims.len() - base;
            while let Some(&&(rc, k)) = cit.peek() {
                if rc != c {
                    break;
                }
                let d = circles[k];
                g.prims.push(Seg {
                    ax: d.x,
                    ay: d.y,
                    ex: d.radius,
                    ey: d.radius * d.radius,
                });
                cit.next();
            }
            let end = g.prims.len() - base;
            g.cells[c] = Cell {
                base: base as u32,
                land: offs[0] as u32,
                obst: offs[1] as u32,
                disc: offs[2] as u32,
                end: end as u32,
            };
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
        Ok(g)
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
                .map(|cell| {
                    let (a, b) = cell.edges(layer);
                    let discs = layer != L_BOUNDARY && cell.end > cell.disc;
                    if a < b || discs { 0 } else { FAR }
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
            for (k, v) in self.skip[layer].iter_mut().zip(d) {
                *k = v.min(255) as u8;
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
                let (a, b) = self.cells[c].edges(L_ALL);
                let segs = &self.prims[a..b];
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

    /// Distance along the ray to the first primitive of layer `LAYER`, or `max_range`.
    ///
    /// Hot path: no allocation, no libm call, two divisions per ray (three square
    /// roots and divisions more for a non-unit direction), then per cell one byte of
    /// `skip` and, in non-empty cells, the primitive tests. Monomorphised per layer so
    /// the layer tests fold away.
    pub fn raycast<const LAYER: usize>(
        &self,
        ox: f64,
        oy: f64,
        dir_x: f64,
        dir_y: f64,
        max_range: f64,
    ) -> f64 {
        let len2 = dir_x * dir_x + dir_y * dir_y;
        // Written so NaN inputs take the early return too.
        if !(len2 > 0.0 && len2.is_finite() && ox.is_finite() && oy.is_finite() && max_range > 0.0)
        {
            return max_range;
        }
        // Callers mostly pass unit vectors (cos, sin): skip the square root then.
        let (dx, dy) = if (len2 - 1.0).abs() <= 1e-12 {
            (dir_x, dir_y)
        } else {
            let len = len2.sqrt();
            (dir_x / len, dir_y / len)
        };
        let cs = self.cs;
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        // Origin in grid-local metres.
        let (lx, ly) = (ox - self.x0, oy - self.y0);
        let (gw, gh) = (self.nx as f64 * cs, self.ny as f64 * cs);

        // Start cell; a ray from outside is first clipped to the grid box (nothing
        // exists outside it).
        let (mut ix, mut iy) = if lx >= 0.0 && ly >= 0.0 && lx < gw && ly < gh {
            (
                ((lx * self.inv_cs) as isize).min(nx - 1),
                ((ly * self.inv_cs) as isize).min(ny - 1),
            )
        } else {
            let (mut t0, mut t1) = (0.0_f64, max_range);
            for (l, d, g) in [(lx, dx, gw), (ly, dy, gh)] {
                if d != 0.0 {
                    let (a, b) = (-l / d, (g - l) / d);
                    t0 = t0.max(a.min(b));
                    t1 = t1.min(a.max(b));
                } else if l < 0.0 || l > g {
                    return max_range;
                }
            }
            if t0 > t1 {
                return max_range;
            }
            (
                self.index(ox + dx * t0, self.x0, self.nx) as isize,
                self.index(oy + dy * t0, self.y0, self.ny) as isize,
            )
        };

        // The walk treats an axis-parallel ray as crossing the other axis at a tiny
        // positive slope: its crossings of that axis then lie beyond any range, which
        // removes every zero-direction special case from the loop.
        const TINY: f64 = 1e-300;
        let inv_dx = 1.0 / if dx == 0.0 { TINY } else { dx };
        let inv_dy = 1.0 / if dy == 0.0 { TINY } else { dy };
        let (step_x, up_x): (isize, isize) = if inv_dx > 0.0 { (1, 1) } else { (-1, 0) };
        let (step_y, up_y): (isize, isize) = if inv_dy > 0.0 { (1, 1) } else { (-1, 0) };
        // Ray parameter where the ray leaves column `ix` / row `iy`.
        let x_exit = |ix: isize| ((ix + up_x) as f64 * cs - lx) * inv_dx;
        let y_exit = |iy: isize| ((iy + up_y) as f64 * cs - ly) * inv_dy;
        let delta_x = cs * inv_dx.abs();
        let delta_y = cs * inv_dy.abs();
        let mut tmax_x = x_exit(ix);
        let mut tmax_y = y_exit(iy);
        let mut best = f64::INFINITY;
        let skip_table = &self.skip[LAYER][..];

        loop {
            let c = (iy * nx + ix) as usize;
            let skip = skip_table[c];
            if skip == 0 {
                let cell = &self.cells[c];
                let (a, b) = cell.edges(LAYER);
                for s in &self.prims[a..b] {
                    // Divide only for a closer hit (`nt / d < best`; d = 0 fails it).
                    let (nt, nu, d) = ray_segment_parts(ox, oy, dx, dy, s);
                    if nt >= 0.0 && nu >= 0.0 && nu <= d && nt < best * d {
                        best = nt / d;
                    }
                }
                if LAYER != L_BOUNDARY {
                    let (a, b) = cell.discs();
                    for p in &self.prims[a..b] {
                        let t = ray_circle(ox, oy, dx, dy, &disc_of(p));
                        best = if t < best { t } else { best };
                    }
                }
            } else if skip >= 3 {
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
                if (ix as usize) >= self.nx || (iy as usize) >= self.ny {
                    return if best < max_range { best } else { max_range };
                }
                tmax_x = x_exit(ix);
                tmax_y = y_exit(iy);
                continue;
            }
            let t_exit = if tmax_x < tmax_y { tmax_x } else { tmax_y };
            if best <= t_exit || t_exit >= max_range {
                return if best < max_range { best } else { max_range };
            }
            // Branch-free step to the next cell (the choice is data-dependent and would
            // be mispredicted on diagonal rays).
            let along_x = tmax_x < tmax_y;
            ix += if along_x { step_x } else { 0 };
            iy += if along_x { 0 } else { step_y };
            tmax_x += if along_x { delta_x } else { 0.0 };
            tmax_y += if along_x { 0.0 } else { delta_y };
            if (ix as usize) >= self.nx || (iy as usize) >= self.ny {
                return if best < max_range { best } else { max_range };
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
        let cell = &self.cells[c];
        let q = [x, y];
        let rp = [r.x, r.y];
        let crossings = |(a, b): (usize, usize)| -> i32 {
            let mut n = 0;
            for s in &self.prims[a..b] {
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
        let outside = r.outside + crossings(cell.run(0, cell.land));
        let land = r.land + crossings(cell.run(cell.land, cell.obst));
        let obst = r.obst + crossings(cell.run(cell.obst, cell.disc));
        let (a, b) = cell.discs();
        let in_disc = self.prims[a..b].iter().any(|p| disc_of(p).contains(x, y));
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
        let k0 = isize::from(self.skip[L_ALL][(iy * nx + ix) as usize]);
        let limit = nx.max(ny);
        let visit = |cx: isize, cy: isize, best: &mut f64| {
            if cx < 0 || cy < 0 || cx >= nx || cy >= ny {
                return;
            }
            let cell = &self.cells[(cy * nx + cx) as usize];
            let (a, b) = cell.edges(L_ALL);
            for s in &self.prims[a..b] {
                *best = best.min(s.distance(x, y));
            }
            let (a, b) = cell.discs();
            for p in &self.prims[a..b] {
                *best = best.min(((x - p.ax).hypot(y - p.ay) - p.ex).max(0.0));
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
            let cell = &self.cells[c];
            let near =
                |(a, b): (usize, usize)| self.prims[a..b].iter().any(|s| s.distance(x, y) < radius);
            b |= near(cell.run(0, cell.land));
            l |= near(cell.run(cell.land, cell.obst));
            let (d0, d1) = cell.discs();
            o |= near(cell.run(cell.obst, cell.disc))
                || self.prims[d0..d1]
                    .iter()
                    .any(|p| (x - p.ax).hypot(y - p.ay) < radius + p.ex);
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
