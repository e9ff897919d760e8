//! Port maps: land and obstacle geometry, loading from TOML, and spatial queries.
//!
//! A [`Map`] is the static world of one port: the navigable-water edge (`bounds`),
//! land polygons (coastline, breakwaters, quays, piers, islands), static obstacles (buoys
//! and dolphins as discs, moored craft and workboats as polygons), named spawn/goal
//! [`Zone`]s with the [`Route`]s between them, and fairway [`Lane`]s for traffic. Maps are
//! written in TOML ([`MapSpec`], format documented in [`spec`]); three built-in ports
//! ([`BUILTIN_NAMES`]) are embedded in the binary and follow the paper's curriculum:
//!
//! | name | port | character |
//! |---|---|---|
//! | `los_angeles` | Port of Los Angeles outer harbour | open water, breakwaters, sparse buoys |
//! | `singapore` | Singapore, Pasir Panjang terminal | constrained fairway, terminal basins, buoy line, workboats |
//! | `rotterdam` | Rotterdam, Maasvlakte / Europoort | narrow channels joining basins, dense obstacles |
//!
//! The built-in maps are USV-scale renderings of the real layouts (a 2 m vessel at
//! 2 m/s): the shapes follow the charts, distances are compressed so that a transit is
//! a few hundred metres. Coordinates are the workspace's world frame (`x` east, `y`
//! north, metres) around each map's real geodetic [`origin`](Map::origin).
//!
//! # Queries
//!
//! Sensing and termination call the queries many times per vessel per tick, so they run
//! on a uniform grid built at load time ([`GRID_CELL_M`] cells) and **never allocate**:
//! [`Map::raycast`] (exact ray/edge and ray/disc intersection, DDA grid walk),
//! [`Map::is_navigable`], [`Map::clearance`], [`Map::collides`] and the visitors
//! [`Map::obstacle_circles_near`] / [`Map::obstacle_polygons_near`].
//!
//! Architecture invariant: the map is immutable after loading and knows nothing of the
//! file system; built-in maps come from `include_str!`, other maps from a string or a
//! [`MapSpec`] the caller deserialised (for example inline in a scenario file).

mod build;
mod error;
mod geom;
mod grid;
pub mod spec;
#[cfg(test)]
mod tests;

use portpilot_protocol::geo::GeoOrigin;
use rand::{Rng, RngExt};

pub use error::MapError;
pub use geom::{Aabb, Circle, Polygon, Rect};
pub use spec::{MapSpec, ObstacleKind};

use grid::{Grid, L_ALL, L_BOUNDARY, L_OBSTACLES};

/// Grid cell size of the query acceleration structure, m.
///
/// 64 m, chosen by measurement (the ignored `bench_radar_sweep_rotterdam` test): a
/// ray's cost is dominated by its fixed setup and by the cells it walks, not by the
/// exact primitive tests, so cells that hold a whole channel bank with its buoys (a
/// few to a few tens of edges and discs) beat 10-20 m cells by ~30 % on a radar sweep
/// while the point queries stay below ~100 ns. Each layer's `skip` table is then one
/// byte per cell (about 1 kB for a 2 x 1.5 km port), and long empty stretches are
/// still crossed in blocks.
pub const GRID_CELL_M: f64 = 64.0;

/// Largest absolute coordinate (and size) of any map element, m: the sensor frames'
/// position envelope (`portpilot_protocol::messages::MAX_ABS_POSITION_M`), since a
/// vessel beyond it sends frames every autopilot refuses.
pub const MAX_COORD_M: f64 = portpilot_protocol::messages::MAX_ABS_POSITION_M as f64;

/// Most cells of a map's query grid: 2^21 (about 100 MB of grid; 90 km square at
/// [`GRID_CELL_M`]). The built-in ports need about a thousand.
pub const MAX_GRID_CELLS: u64 = 1 << 21;

/// Most discs one obstacle `row` may expand to.
pub const MAX_ROW_COUNT: u32 = 10_000;

/// Names accepted by [`builtin`] (each file stem is accepted too).
pub const BUILTIN_NAMES: [&str; 3] = ["los_angeles", "singapore", "rotterdam"];

const LOS_ANGELES_TOML: &str = include_str!("../ports/los_angeles.toml");
const SINGAPORE_TOML: &str = include_str!("../ports/singapore_pasir_panjang.toml");
const ROTTERDAM_TOML: &str = include_str!("../ports/rotterdam.toml");

/// The TOML text of a built-in map (see [`builtin`] for the names accepted).
pub fn builtin_source(name: &str) -> Option<&'static str> {
    match name {
        "los_angeles" => Some(LOS_ANGELES_TOML),
        "singapore" | "singapore_pasir_panjang" => Some(SINGAPORE_TOML),
        "rotterdam" => Some(ROTTERDAM_TOML),
        _ => None,
    }
}

/// Loads a built-in map: `"los_angeles"`, `"singapore"` (or its file stem
/// `"singapore_pasir_panjang"`) or `"rotterdam"`; any of them with the suffix
/// `"_mirrored"` is its mirror image ([`MapSpec::mirrored`]). A generated harbour is
/// `"harbour_<seed>"` ([`crate::harbour`]); the stage maps `"harbour"` and
/// `"harbour_heldout"` name its pools, and load the pool's first harbour (a world of such
/// a stage draws another each episode).
pub fn builtin(name: &str) -> Result<Map, MapError> {
    if let Some(seed) = crate::harbour::seed_of(name) {
        return crate::harbour::generate(seed);
    }
    if let Some(first) = crate::harbour::pool_of(name).and_then(|p| p.first()) {
        return Ok(Map::clone(first));
    }
    let (base, mirrored) = match name.strip_suffix("_mirrored") {
        Some(b) => (b, true),
        None => (name, false),
    };
    let src = builtin_source(base).ok_or_else(|| MapError::UnknownBuiltin {
        name: name.to_string(),
    })?;
    let spec = parse_spec(src)?;
    Map::from_spec(&if mirrored { spec.mirrored() } else { spec })
}

/// Parses map TOML into a [`MapSpec`] without validating its geometry.
pub fn parse_spec(s: &str) -> Result<MapSpec, MapError> {
    toml::from_str(s).map_err(|e| MapError::from_toml(s, &e))
}

/// Parses and validates a map written in TOML.
pub fn from_toml_str(s: &str) -> Result<Map, MapError> {
    Map::from_spec(&parse_spec(s)?)
}

/// Which geometry a ray sees.
///
/// [`Layers::BOUNDARY`] is the edge of navigable water (bounds and land): what the
/// boundary-distance rays measure. A radar sees [`Layers::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Layers(u8);

impl Layers {
    /// Nothing: every ray returns its `max_range`.
    pub const NONE: Layers = Layers(0);
    /// The bounds polygon and land polygons.
    pub const BOUNDARY: Layers = Layers(1);
    /// Static obstacles (discs and polygons).
    pub const OBSTACLES: Layers = Layers(2);
    /// Boundary, land and static obstacles.
    pub const ALL: Layers = Layers(3);

    /// Whether every layer of `other` is selected in `self`.
    pub const fn contains(self, other: Layers) -> bool {
        self.0 & other.0 == other.0
    }

    /// The layers of both.
    pub const fn union(self, other: Layers) -> Layers {
        Layers(self.0 | other.0)
    }
}

impl core::ops::BitOr for Layers {
    type Output = Layers;
    fn bitor(self, rhs: Layers) -> Layers {
        self.union(rhs)
    }
}

/// What a hull touches, from [`Map::collides`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CollisionKind {
    /// Overlaps a land polygon (grounding, quay or breakwater strike).
    Land,
    /// Overlaps a static obstacle.
    Obstacle,
    /// Reaches or crosses the map edge: leaving navigable water.
    OutOfBounds,
}

/// A named land polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct Land {
    /// Name from the map file (or `land[i]`).
    pub name: String,
    /// Outline, counter-clockwise.
    pub polygon: Polygon,
}

/// The shape of a static obstacle.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A disc (buoy, dolphin).
    Circle(Circle),
    /// A polygon (moored craft, workboat), counter-clockwise.
    Polygon(Polygon),
}

/// A static obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Name from the map file (`<name> #<k>` for the discs of a row).
    pub name: String,
    /// What it is.
    pub kind: ObstacleKind,
    /// Its outline.
    pub shape: Shape,
}

/// The shape of a zone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ZoneShape {
    /// A rotated rectangle.
    Rect(Rect),
    /// A disc.
    Circle(Circle),
}

/// A named spawn / goal zone, entirely in water and clear of land.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Unique name.
    pub name: String,
    /// Outline.
    pub shape: ZoneShape,
}

impl Zone {
    /// The zone's centre, m.
    pub fn centre(&self) -> (f64, f64) {
        match self.shape {
            ZoneShape::Rect(r) => (r.cx, r.cy),
            ZoneShape::Circle(c) => (c.x, c.y),
        }
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        match self.shape {
            ZoneShape::Rect(r) => r.length * r.width,
            ZoneShape::Circle(c) => core::f64::consts::PI * c.radius * c.radius,
        }
    }

    /// Whether the point lies in the zone.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        match self.shape {
            ZoneShape::Rect(r) => r.contains(x, y),
            ZoneShape::Circle(c) => c.contains(x, y),
        }
    }

    /// The zone as a polygon (a circle as a 32-gon inscribed in it).
    pub fn to_polygon(&self) -> Polygon {
        match self.shape {
            ZoneShape::Rect(r) => r.to_polygon(),
            ZoneShape::Circle(c) => Polygon {
                points: (0..32)
                    .map(|k| {
                        let a = k as f64 * core::f64::consts::TAU / 32.0;
                        [c.x + c.radius * a.cos(), c.y + c.radius * a.sin()]
                    })
                    .collect(),
            },
        }
    }

    /// A point drawn uniformly from the zone (ignores obstacles; see
    /// [`Map::sample_in_zone`]).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> (f64, f64) {
        let (u, v): (f64, f64) = (rng.random(), rng.random());
        match self.shape {
            ZoneShape::Rect(r) => {
                let (s, c) = r.heading_deg.to_radians().sin_cos();
                let a = (u - 0.5) * r.length;
                let b = (v - 0.5) * r.width;
                (r.cx + c * a - s * b, r.cy + s * a + c * b)
            }
            ZoneShape::Circle(c) => {
                let rr = c.radius * u.sqrt();
                let (s, co) = (v * core::f64::consts::TAU).sin_cos();
                (c.x + rr * co, c.y + rr * s)
            }
        }
    }
}

/// A start/goal zone pair whose straight route is mostly in open water. Usable in both
/// directions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Route {
    /// Start zone name.
    pub start: String,
    /// Goal zone name.
    pub goal: String,
}

/// A fairway centreline for scripted traffic.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    /// Unique name.
    pub name: String,
    /// Vertices `[x, y]`, m, at least two.
    pub points: Vec<[f64; 2]>,
}

impl Lane {
    /// Length along the polyline, m.
    pub fn length(&self) -> f64 {
        self.points
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum()
    }

    /// Position and heading (rad, counter-clockwise from east) at arc length `s` from
    /// the first vertex, clamped to the lane's ends.
    pub fn point_at(&self, s: f64) -> (f64, f64, f64) {
        let mut rest = s.max(0.0);
        let n = self.points.len();
        for (i, w) in self.points.windows(2).enumerate() {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let len = dx.hypot(dy);
            if rest <= len || i + 2 == n {
                let f = if len > 0.0 {
                    (rest / len).min(1.0)
                } else {
                    0.0
                };
                return (w[0][0] + f * dx, w[0][1] + f * dy, dy.atan2(dx));
            }
            rest -= len;
        }
        let p = self.points.first().copied().unwrap_or([0.0, 0.0]);
        (p[0], p[1], 0.0)
    }
}

/// A validated port map with its query grid. Immutable; cheap to share behind an `Arc`.
#[derive(Debug, Clone)]
pub struct Map {
    name: String,
    description: String,
    origin: GeoOrigin,
    bounds: Polygon,
    land: Vec<Land>,
    obstacles: Vec<Obstacle>,
    zones: Vec<Zone>,
    routes: Vec<Route>,
    lanes: Vec<Lane>,
    grid: Grid,
    /// The planner's clearance raster, sampled on first use.
    chart: std::sync::OnceLock<std::sync::Arc<crate::routing::Chart>>,
}

impl Map {
    /// Map name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Free-text description from the map file.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// Geodetic origin of the world frame.
    pub fn origin(&self) -> GeoOrigin {
        self.origin
    }

    /// The navigable-water edge, counter-clockwise.
    pub fn bounds(&self) -> &Polygon {
        &self.bounds
    }

    /// Bounding box of the bounds polygon.
    pub fn extent(&self) -> Aabb {
        self.bounds.aabb()
    }

    /// Land polygons.
    pub fn land(&self) -> &[Land] {
        &self.land
    }

    /// Static obstacles (rows expanded to one obstacle per disc).
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Spawn / goal zones.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    /// The zone called `name`.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        self.zones.iter().find(|z| z.name == name)
    }

    /// Start/goal zone pairs.
    pub fn routes(&self) -> &[Route] {
        &self.routes
    }

    /// Fairway lanes.
    pub fn lanes(&self) -> &[Lane] {
        &self.lanes
    }

    /// The lane called `name`.
    pub fn lane(&self, name: &str) -> Option<&Lane> {
        self.lanes.iter().find(|l| l.name == name)
    }

    /// The route planner's clearance raster of this map ([`crate::routing`]), sampled
    /// on the first call and shared by every clone after it.
    pub fn chart(&self) -> &crate::routing::Chart {
        self.chart
            .get_or_init(|| std::sync::Arc::new(crate::routing::Chart::of(self)))
    }

    /// Grid size `(nx, ny)` in cells and the cell size, m.
    pub fn grid_dims(&self) -> (usize, usize, f64) {
        self.grid.dims()
    }

    /// Distance (m) from `(ox, oy)` along the direction `(dir_x, dir_y)` (any non-zero
    /// length) to the first edge or disc of the selected `layers`, or `max_range` if
    /// there is none that close.
    ///
    /// Polygons are seen by their edges (a ray from inside land reports the distance to
    /// the edge it leaves through); discs are solid (a ray from inside a disc reports 0).
    /// A ray exactly parallel to an edge does not see that edge. Non-finite input or a
    /// zero direction returns `max_range`. Does not allocate.
    #[inline]
    pub fn raycast(
        &self,
        ox: f64,
        oy: f64,
        dir_x: f64,
        dir_y: f64,
        max_range: f64,
        layers: Layers,
    ) -> f64 {
        let g = &self.grid;
        match layers.0 {
            1 => g.raycast::<L_BOUNDARY>(ox, oy, dir_x, dir_y, max_range),
            2 => g.raycast::<L_OBSTACLES>(ox, oy, dir_x, dir_y, max_range),
            3 => g.raycast::<L_ALL>(ox, oy, dir_x, dir_y, max_range),
            _ => max_range,
        }
    }

    /// Whether the point is navigable water: inside the bounds, outside every land
    /// polygon and every obstacle. Points exactly on an edge may go either way.
    #[inline]
    pub fn is_navigable(&self, x: f64, y: f64) -> bool {
        self.grid.coverage(x, y).navigable()
    }

    /// Free-water clearance of the point: the distance (m) to the nearest bounds, land
    /// or obstacle geometry, capped at `max`; 0 when the point is not navigable.
    #[inline]
    pub fn clearance(&self, x: f64, y: f64, max: f64) -> f64 {
        if !self.is_navigable(x, y) {
            return 0.0;
        }
        self.grid.nearest_distance(x, y, max)
    }

    /// What a circular hull of `radius` m centred at the point touches, if anything:
    /// land first, then obstacles, then the map edge (a hull centre outside the bounds,
    /// or a hull closer than `radius` to the edge, is out of bounds).
    #[inline]
    pub fn collides(&self, x: f64, y: f64, radius: f64) -> Option<CollisionKind> {
        let cov = self.grid.coverage(x, y);
        let (b, l, o) = if radius > 0.0 {
            self.grid.touches(x, y, radius)
        } else {
            (false, false, false)
        };
        if cov.land || l {
            Some(CollisionKind::Land)
        } else if cov.obstacle || o {
            Some(CollisionKind::Obstacle)
        } else if cov.outside || b {
            Some(CollisionKind::OutOfBounds)
        } else {
            None
        }
    }

    /// Calls `f` once for every obstacle disc that comes within `radius` m of the point
    /// (centre distance <= `radius` + disc radius). Does not allocate.
    #[inline]
    pub fn obstacle_circles_near(&self, x: f64, y: f64, radius: f64, f: impl FnMut(&Circle)) {
        self.grid.circles_near(x, y, radius, f);
    }

    /// Calls `f` once for every obstacle polygon that comes within `radius` m of the
    /// point. Does not allocate.
    #[inline]
    pub fn obstacle_polygons_near(&self, x: f64, y: f64, radius: f64, f: impl FnMut(&Polygon)) {
        self.grid.polygons_near(x, y, radius, f);
    }

    /// A point drawn uniformly from `zone` whose [`clearance`](Map::clearance) is at
    /// least `clearance` m, or `None` after `max_tries` rejected draws.
    pub fn sample_in_zone<R: Rng + ?Sized>(
        &self,
        zone: &Zone,
        rng: &mut R,
        clearance: f64,
        max_tries: usize,
    ) -> Option<(f64, f64)> {
        self.sample_spawn(zone, rng, clearance, &[], 0.0, max_tries)
    }

    /// Like [`sample_in_zone`](Map::sample_in_zone), and also at least `min_separation`
    /// m from every point of `taken` (vessels already placed).
    pub fn sample_spawn<R: Rng + ?Sized>(
        &self,
        zone: &Zone,
        rng: &mut R,
        clearance: f64,
        taken: &[(f64, f64)],
        min_separation: f64,
        max_tries: usize,
    ) -> Option<(f64, f64)> {
        let sep2 = min_separation * min_separation;
        (0..max_tries).find_map(|_| {
            let (x, y) = zone.sample(rng);
            let apart = taken.iter().all(|&(tx, ty)| {
                let (dx, dy) = (x - tx, y - ty);
                dx * dx + dy * dy >= sep2
            });
            let clear =
                self.is_navigable(x, y) && self.grid.nearest_distance(x, y, clearance) >= clearance;
            (apart && clear).then_some((x, y))
        })
    }
}
