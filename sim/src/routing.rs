//! Voyage planning: a route of a few waypoints from a start to a goal through a map's
//! navigable water, clear of land and charted obstacles.
//!
//! # Method
//!
//! 1. **Chart.** Once per map ([`Map::chart`]), the free-water clearance
//!    ([`Map::clearance`]) is sampled at the centres of a raster of [`CHART_CELL_M`]
//!    cells, capped at [`CLEARANCE_CAP_M`].
//! 2. **Search.** A* over the raster's 8-connected cells. A cell may be entered when its
//!    centre's clearance is at least the required clearance plus one cell size: the
//!    clearance field is 1-Lipschitz, so every point of a step between two such cells
//!    keeps the required clearance. A step costs its length times
//!    `1 + MID_CHANNEL_WEIGHT * max(0, 1 - c / CLEARANCE_CAP_M)`, which draws the route
//!    towards mid-channel; the octile distance is an admissible heuristic.
//! 3. **String pulling.** From the start, the route goes straight to the farthest cell
//!    of the found path whose straight segment keeps the clearance (checked on the
//!    raster every half cell, with the same one-cell margin), and so on to the goal.
//!    What is left is the voyage plan: the turning points, typically a handful.
//!
//! The required clearance is [`PlanConfig::clearance_m`], relaxed to
//! [`PlanConfig::min_clearance_m`] when no route keeps the first, and to
//! [`PlanConfig::end_clearance_m`] within [`PlanConfig::end_radius_m`] of the start and
//! the goal (berths and quays lie close to land; there the exact clearance is checked).
//! A goal no route reaches is refused with a [`PlanError`] that says why.
//!
//! Planning runs at episode start, never inside a tick. A [`Planner`] keeps its search
//! arrays between plans: once sized to a map's chart, planning allocates nothing.

use crate::map::Map;
use portpilot_protocol::MAX_WAYPOINTS;

/// Chart raster cell size, m.
pub const CHART_CELL_M: f64 = 5.0;

/// Clearance beyond which water counts as open, m (the raster's cap).
pub const CLEARANCE_CAP_M: f64 = 60.0;

/// Extra cost of a step at zero clearance relative to one in open water (see the module
/// docs).
pub const MID_CHANNEL_WEIGHT: f64 = 1.5;

/// The free-water clearance of a map sampled on a raster.
#[derive(Debug, Clone)]
pub struct Chart {
    x0: f64,
    y0: f64,
    cs: f64,
    nx: usize,
    ny: usize,
    /// Clearance at each cell centre, row-major from `(x0, y0)`, m (0: not navigable).
    clear: Vec<f32>,
}

impl Chart {
    /// Samples `map`'s clearance (see the module docs).
    pub fn of(map: &Map) -> Self {
        let e = map.extent();
        let cs = CHART_CELL_M;
        let nx = ((e.max_x - e.min_x) / cs).ceil().max(1.0) as usize;
        let ny = ((e.max_y - e.min_y) / cs).ceil().max(1.0) as usize;
        let mut clear = Vec::with_capacity(nx * ny);
        for iy in 0..ny {
            for ix in 0..nx {
                let x = e.min_x + (ix as f64 + 0.5) * cs;
                let y = e.min_y + (iy as f64 + 0.5) * cs;
                clear.push(map.clearance(x, y, CLEARANCE_CAP_M) as f32);
            }
        }
        Self {
            x0: e.min_x,
            y0: e.min_y,
            cs,
            nx,
            ny,
            clear,
        }
    }

    /// Raster size `(nx, ny)` and cell size, m.
    pub fn dims(&self) -> (usize, usize, f64) {
        (self.nx, self.ny, self.cs)
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        let fx = (x - self.x0) / self.cs;
        let fy = (y - self.y0) / self.cs;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        (ix < self.nx && iy < self.ny).then_some(iy * self.nx + ix)
    }

    fn centre(&self, c: usize) -> (f64, f64) {
        let (ix, iy) = (c % self.nx, c / self.nx);
        (
            self.x0 + (ix as f64 + 0.5) * self.cs,
            self.y0 + (iy as f64 + 0.5) * self.cs,
        )
    }

    fn clearance_of(&self, c: usize) -> f64 {
        self.clear.get(c).copied().map_or(0.0, f64::from)
    }
}

/// Clearances of a plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanConfig {
    /// Clearance from land, the map edge and charted obstacles the route keeps where it
    /// can, m. Default 25.
    pub clearance_m: f64,
    /// The clearance it keeps where the preferred one leaves no route (narrow channels,
    /// basin entrances), m. Default 10.
    pub min_clearance_m: f64,
    /// Within this distance of the start and the goal, m, ... Default 40.
    pub end_radius_m: f64,
    /// ... the clearance is only this, m. Default 2.
    pub end_clearance_m: f64,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            clearance_m: 25.0,
            min_clearance_m: 10.0,
            end_radius_m: 40.0,
            end_clearance_m: 2.0,
        }
    }
}

/// Why no route was planned.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanError {
    /// The start is not navigable water of the map.
    StartNotNavigable {
        /// Map name.
        map: String,
        /// Start, m.
        x: f64,
        /// Start, m.
        y: f64,
    },
    /// The goal is not navigable water of the map.
    GoalNotNavigable {
        /// Map name.
        map: String,
        /// Goal, m.
        x: f64,
        /// Goal, m.
        y: f64,
    },
    /// Start and goal are in water the route cannot join.
    NoRoute {
        /// Map name.
        map: String,
        /// Start, m.
        sx: f64,
        /// Start, m.
        sy: f64,
        /// Goal, m.
        gx: f64,
        /// Goal, m.
        gy: f64,
        /// The smallest clearance tried, m.
        clearance_m: f64,
    },
    /// The route needs more turning points than a mission holds.
    TooManyWaypoints {
        /// Waypoints of the route.
        needed: usize,
        /// The mission's capacity.
        max: usize,
    },
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::StartNotNavigable { map, x, y } => write!(
                f,
                "the start ({x:.1}, {y:.1}) is not in navigable water of map `{map}`"
            ),
            Self::GoalNotNavigable { map, x, y } => write!(
                f,
                "the goal ({x:.1}, {y:.1}) is not in navigable water of map `{map}`"
            ),
            Self::NoRoute {
                map,
                sx,
                sy,
                gx,
                gy,
                clearance_m,
            } => write!(
                f,
                "no route from ({sx:.1}, {sy:.1}) to ({gx:.1}, {gy:.1}) in map `{map}` keeps \
                 {clearance_m} m from land and obstacles"
            ),
            Self::TooManyWaypoints { needed, max } => {
                write!(
                    f,
                    "the route needs {needed} waypoints; a mission holds {max}"
                )
            }
        }
    }
}

impl std::error::Error for PlanError {}

/// A planned route: the waypoints between start and goal (neither included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    waypoints: [(f64, f64); MAX_WAYPOINTS],
    n: usize,
    /// The clearance the route keeps away from its ends, m.
    pub clearance_m: f64,
    /// Length from start to goal along the route, m.
    pub length_m: f64,
}

impl Plan {
    /// The turning points, in order.
    pub fn waypoints(&self) -> &[(f64, f64)] {
        self.waypoints.get(..self.n).unwrap_or(&[])
    }
}

/// A binary min-heap of cells keyed by `f`, each cell in it at most once (a better key
/// moves it up): its size is bounded by the raster's, so it never grows after
/// [`Planner::reserve`].
#[derive(Debug, Clone, Default)]
struct CellHeap {
    /// Cells, heap-ordered by `key`.
    cells: Vec<u32>,
    /// Key of every cell of the raster.
    key: Vec<f64>,
    /// Position of every raster cell in `cells`, `u32::MAX` when absent.
    pos: Vec<u32>,
}

impl CellHeap {
    fn reset(&mut self, n: usize) {
        self.cells.clear();
        self.key.clear();
        self.key.resize(n, f64::INFINITY);
        self.pos.clear();
        self.pos.resize(n, u32::MAX);
    }

    fn less(&self, a: usize, b: usize) -> bool {
        let (ca, cb) = (
            self.cells.get(a).copied().unwrap_or(0),
            self.cells.get(b).copied().unwrap_or(0),
        );
        let (ka, kb) = (
            self.key.get(ca as usize).copied().unwrap_or(f64::INFINITY),
            self.key.get(cb as usize).copied().unwrap_or(f64::INFINITY),
        );
        // Ties by cell index, for determinism.
        ka < kb || (ka == kb && ca < cb)
    }

    fn swap(&mut self, a: usize, b: usize) {
        self.cells.swap(a, b);
        for i in [a, b] {
            if let Some(&c) = self.cells.get(i)
                && let Some(p) = self.pos.get_mut(c as usize)
            {
                *p = i as u32;
            }
        }
    }

    fn up(&mut self, mut i: usize) {
        while i > 0 {
            let parent = (i - 1) / 2;
            if !self.less(i, parent) {
                break;
            }
            self.swap(i, parent);
            i = parent;
        }
    }

    fn down(&mut self, mut i: usize) {
        loop {
            let (l, r) = (2 * i + 1, 2 * i + 2);
            let mut m = i;
            if l < self.cells.len() && self.less(l, m) {
                m = l;
            }
            if r < self.cells.len() && self.less(r, m) {
                m = r;
            }
            if m == i {
                break;
            }
            self.swap(i, m);
            i = m;
        }
    }

    /// Inserts `cell` with key `f`, or lowers its key to `f`.
    fn push_or_lower(&mut self, cell: usize, f: f64) {
        let Some(k) = self.key.get_mut(cell) else {
            return;
        };
        *k = f;
        match self.pos.get(cell).copied() {
            Some(u32::MAX) => {
                let i = self.cells.len();
                self.cells.push(cell as u32);
                if let Some(p) = self.pos.get_mut(cell) {
                    *p = i as u32;
                }
                self.up(i);
            }
            Some(i) => self.up(i as usize),
            None => {}
        }
    }

    fn pop(&mut self) -> Option<usize> {
        let last = self.cells.len().checked_sub(1)?;
        self.swap(0, last);
        let c = self.cells.pop()?;
        if let Some(p) = self.pos.get_mut(c as usize) {
            *p = u32::MAX;
        }
        self.down(0);
        Some(c as usize)
    }
}

/// The planner's search arrays, kept between plans: sized once to the chart
/// ([`Planner::reserve`]), a plan then allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Planner {
    g: Vec<f64>,
    parent: Vec<u32>,
    closed: Vec<bool>,
    open: CellHeap,
    path: Vec<usize>,
    pts: Vec<(f64, f64)>,
}

impl Planner {
    /// Empty arrays; the first plan (or [`Planner::reserve`]) sizes them.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sizes the arrays for `map`'s chart, so that no later plan on it allocates.
    pub fn reserve(&mut self, map: &Map) {
        let (nx, ny, _) = map.chart().dims();
        let n = nx * ny;
        fn grow<T>(v: &mut Vec<T>, n: usize) {
            v.reserve(n.saturating_sub(v.len()));
        }
        grow(&mut self.g, n);
        grow(&mut self.parent, n);
        grow(&mut self.closed, n);
        grow(&mut self.open.cells, n);
        grow(&mut self.open.key, n);
        grow(&mut self.open.pos, n);
        grow(&mut self.path, n);
        grow(&mut self.pts, n);
    }

    /// Plans a route on `map` from `start` to `goal` (see the module docs).
    pub fn plan(
        &mut self,
        map: &Map,
        start: (f64, f64),
        goal: (f64, f64),
        cfg: &PlanConfig,
    ) -> Result<Plan, PlanError> {
        plan_with(self, map, start, goal, cfg)
    }
}

struct Query<'a> {
    map: &'a Map,
    chart: &'a Chart,
    start: (f64, f64),
    goal: (f64, f64),
    clearance: f64,
    cfg: &'a PlanConfig,
    start_cell: usize,
    goal_cell: usize,
}

impl Query<'_> {
    fn near_end(&self, x: f64, y: f64) -> bool {
        let r = self.cfg.end_radius_m;
        (x - self.start.0).hypot(y - self.start.1) <= r
            || (x - self.goal.0).hypot(y - self.goal.1) <= r
    }

    fn required(&self, x: f64, y: f64) -> f64 {
        if self.near_end(x, y) {
            self.cfg.end_clearance_m.min(self.clearance)
        } else {
            self.clearance
        }
    }

    fn passable(&self, c: usize) -> bool {
        if c == self.start_cell || c == self.goal_cell {
            return true;
        }
        let (x, y) = self.chart.centre(c);
        self.chart.clearance_of(c) >= self.required(x, y) + self.chart.cs
    }

    /// Whether every point of the segment keeps the required clearance.
    fn segment_clear(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let h = 0.5 * self.chart.cs;
        let n = (len / h).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            let Some(c) = self.chart.cell_of(x, y) else {
                return false;
            };
            let ok = if c == self.start_cell || c == self.goal_cell {
                // The ends' own cells: the exact clearance, with half a step's margin.
                self.map.clearance(x, y, CLEARANCE_CAP_M) >= self.required(x, y) + 0.5 * h
            } else {
                self.chart.clearance_of(c) >= self.required(x, y) + self.chart.cs
            };
            if !ok {
                return false;
            }
        }
        true
    }

    /// A* from the start cell to the goal cell: the cells of the path, start first,
    /// into `w.path`. `false` when the goal cannot be reached.
    fn search(&self, w: &mut Planner) -> bool {
        let ch = self.chart;
        let n = ch.nx * ch.ny;
        w.g.clear();
        w.g.resize(n, f64::INFINITY);
        w.parent.clear();
        w.parent.resize(n, u32::MAX);
        w.closed.clear();
        w.closed.resize(n, false);
        w.open.reset(n);
        w.path.clear();
        let (gx, gy) = ch.centre(self.goal_cell);
        let h = |c: usize| {
            let (x, y) = ch.centre(c);
            let (dx, dy) = ((x - gx).abs(), (y - gy).abs());
            dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
        };
        let Some(g0) = w.g.get_mut(self.start_cell) else {
            return false;
        };
        *g0 = 0.0;
        w.open.push_or_lower(self.start_cell, h(self.start_cell));
        const STEPS: [(isize, isize); 8] = [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ];
        while let Some(cell) = w.open.pop() {
            if cell == self.goal_cell {
                let mut c = cell;
                w.path.push(c);
                while c != self.start_cell {
                    let Some(&p) = w.parent.get(c) else {
                        return false;
                    };
                    c = p as usize;
                    w.path.push(c);
                }
                w.path.reverse();
                return true;
            }
            if let Some(cl) = w.closed.get_mut(cell) {
                *cl = true;
            }
            let (ix, iy) = ((cell % ch.nx) as isize, (cell / ch.nx) as isize);
            let gc = w.g.get(cell).copied().unwrap_or(f64::INFINITY);
            for (dx, dy) in STEPS {
                let (jx, jy) = (ix + dx, iy + dy);
                if jx < 0 || jy < 0 || jx >= ch.nx as isize || jy >= ch.ny as isize {
                    continue;
                }
                let nb = jy as usize * ch.nx + jx as usize;
                if w.closed.get(nb).copied().unwrap_or(true) || !self.passable(nb) {
                    continue;
                }
                // A diagonal step must not cut a blocked corner.
                if dx != 0
                    && dy != 0
                    && !(self.passable(iy as usize * ch.nx + jx as usize)
                        && self.passable(jy as usize * ch.nx + ix as usize))
                {
                    continue;
                }
                let step = if dx != 0 && dy != 0 {
                    std::f64::consts::SQRT_2 * ch.cs
                } else {
                    ch.cs
                };
                let open_water = (ch.clearance_of(nb) / CLEARANCE_CAP_M).min(1.0);
                let cand = gc + step * (1.0 + MID_CHANNEL_WEIGHT * (1.0 - open_water));
                let Some(slot) = w.g.get_mut(nb) else {
                    continue;
                };
                if cand < *slot {
                    *slot = cand;
                    if let Some(p) = w.parent.get_mut(nb) {
                        *p = cell as u32;
                    }
                    w.open.push_or_lower(nb, cand + h(nb));
                }
            }
        }
        false
    }

    /// String pulling over the cell path in `w.path`: the turning points between start
    /// and goal into `plan`. `false` when they are more than a mission holds.
    fn pull(&self, w: &mut Planner, plan: &mut Plan) -> bool {
        w.pts.clear();
        let last = w.path.len().saturating_sub(1);
        for (k, &c) in w.path.iter().enumerate() {
            w.pts.push(if k == 0 {
                self.start
            } else if k == last {
                self.goal
            } else {
                self.chart.centre(c)
            });
        }
        plan.n = 0;
        let pts = &w.pts;
        let mut i = 0;
        while i + 1 < pts.len() {
            let Some(&a) = pts.get(i) else { break };
            // The farthest point still in clear sight; at least the next one, which
            // the search made reachable.
            let mut j = i + 1;
            for k in ((i + 2)..pts.len()).rev() {
                if pts.get(k).is_some_and(|&p| self.segment_clear(a, p)) {
                    j = k;
                    break;
                }
            }
            if j + 1 < pts.len() {
                let Some(slot) = plan.waypoints.get_mut(plan.n) else {
                    plan.n += 1;
                    return false;
                };
                *slot = pts.get(j).copied().unwrap_or(self.goal);
                plan.n += 1;
            }
            i = j;
        }
        true
    }
}

/// Plans a route on `map` from `start` to `goal` with fresh search arrays (see
/// [`Planner::plan`] to reuse them).
pub fn plan(
    map: &Map,
    start: (f64, f64),
    goal: (f64, f64),
    cfg: &PlanConfig,
) -> Result<Plan, PlanError> {
    Planner::new().plan(map, start, goal, cfg)
}

fn plan_with(
    w: &mut Planner,
    map: &Map,
    start: (f64, f64),
    goal: (f64, f64),
    cfg: &PlanConfig,
) -> Result<Plan, PlanError> {
    let chart = map.chart();
    if !map.is_navigable(start.0, start.1) {
        return Err(PlanError::StartNotNavigable {
            map: map.name().to_string(),
            x: start.0,
            y: start.1,
        });
    }
    if !map.is_navigable(goal.0, goal.1) {
        return Err(PlanError::GoalNotNavigable {
            map: map.name().to_string(),
            x: goal.0,
            y: goal.1,
        });
    }
    let (Some(start_cell), Some(goal_cell)) = (
        chart.cell_of(start.0, start.1),
        chart.cell_of(goal.0, goal.1),
    ) else {
        return Err(PlanError::StartNotNavigable {
            map: map.name().to_string(),
            x: start.0,
            y: start.1,
        });
    };
    let mut tried = cfg.clearance_m;
    for clearance in [cfg.clearance_m, cfg.min_clearance_m] {
        tried = clearance;
        let q = Query {
            map,
            chart,
            start,
            goal,
            clearance,
            cfg,
            start_cell,
            goal_cell,
        };
        let mut plan = Plan {
            waypoints: [(0.0, 0.0); MAX_WAYPOINTS],
            n: 0,
            clearance_m: clearance,
            length_m: 0.0,
        };
        if !q.segment_clear(start, goal) {
            if !q.search(w) {
                continue;
            }
            if !q.pull(w, &mut plan) {
                return Err(PlanError::TooManyWaypoints {
                    needed: plan.n,
                    max: MAX_WAYPOINTS,
                });
            }
        }
        let mut prev = start;
        let mut length_m = 0.0;
        for &p in plan.waypoints().iter().chain(std::iter::once(&goal)) {
            length_m += (p.0 - prev.0).hypot(p.1 - prev.1);
            prev = p;
        }
        plan.length_m = length_m;
        return Ok(plan);
    }
    Err(PlanError::NoRoute {
        map: map.name().to_string(),
        sx: start.0,
        sy: start.1,
        gx: goal.0,
        gy: goal.1,
        clearance_m: tried,
    })
}
