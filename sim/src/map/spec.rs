//! The TOML-facing description of a port map ([`MapSpec`]): what a map file (or a map
//! inlined in a scenario file) may contain. Every table denies unknown keys.
//!
//! # File format
//!
//! Coordinates are metres in the world frame (`x` east, `y` north) around `origin`;
//! points are `[x, y]` pairs; integers are accepted where a number is expected.
//! Polygons list their vertices once, in either orientation (a closing vertex equal to
//! the first is dropped).
//!
//! ```toml
//! name = "Example harbour"
//! description = "optional free text"
//! origin = { lat_deg = 33.7086, lon_deg = -118.2514 }
//!
//! [bounds]                       # the map edge: leaving it = leaving navigable water
//! points = [[-500, -500], [500, -500], [500, 500], [-500, 500]]
//!
//! [[land]]                       # coastline, breakwaters, quays, piers, islands
//! name = "Breakwater"
//! points = [[-500, 0], [-20, 0], [-20, 15], [-500, 15]]
//!
//! [[obstacles]]                  # exactly one of circle / rect / points / row
//! name = "Gate buoy"
//! kind = "buoy"                  # buoy | dolphin | moored_craft | workboat | other
//! circle = { x = 0, y = -40, radius = 0.8 }
//!
//! [[obstacles]]
//! name = "Moored barge"
//! kind = "moored_craft"
//! rect = { cx = 100, cy = 30, length = 20, width = 6, heading_deg = 0 }
//!
//! [[obstacles]]                  # `count` equal discs evenly spaced from `from` to `to`
//! name = "Fairway buoys"
//! kind = "buoy"
//! row = { from = [-300, -100], to = [300, -100], count = 5, radius = 0.8 }
//!
//! [[zones]]                      # spawn / goal areas: exactly one of rect / circle
//! name = "west"
//! rect = { cx = -300, cy = -250, length = 80, width = 60, heading_deg = 0 }
//!
//! [[zones]]
//! name = "east"
//! circle = { x = 300, y = -250, radius = 40 }
//!
//! [[routes]]                     # start/goal zone pairs with a mostly open straight path
//! start = "west"
//! goal = "east"
//!
//! [[lanes]]                      # fairway centrelines for scripted traffic
//! name = "outer fairway"
//! points = [[-400, -200], [400, -200]]
//! ```

use serde::{Deserialize, Serialize};

/// A whole map as written in TOML. Turn it into a queryable [`Map`](super::Map) with
/// [`Map::from_spec`](super::Map::from_spec), which validates it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// Human-readable map name.
    pub name: String,
    /// Free-text description: what the map renders and what was simplified.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Geodetic position of the world frame's `(0, 0)`.
    pub origin: OriginSpec,
    /// The navigable-water outer boundary (the map edge).
    pub bounds: BoundsSpec,
    /// Non-navigable areas: coastline, breakwaters, quays, piers, islands.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub land: Vec<LandSpec>,
    /// Static obstacles in the water.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSpec>,
    /// Named spawn / goal zones.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub zones: Vec<ZoneSpec>,
    /// Start/goal zone pairs whose straight route is mostly in open water.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub routes: Vec<RouteSpec>,
    /// Fairway centrelines for scripted traffic.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lanes: Vec<LaneSpec>,
}

fn flip(p: &mut [f64; 2]) {
    p[0] = -p[0];
}

fn flip_rect(r: &mut RectSpec) {
    r.cx = -r.cx;
    r.heading_deg = 180.0 - r.heading_deg;
}

impl MapSpec {
    /// The mirror image of the port about its north-south axis (`x -> -x`): every
    /// coast, obstacle, zone, route and lane reflected, the geodetic origin kept. A
    /// port of the same difficulty that no policy has seen, with every turn of its
    /// channels the other way round: the generalisation suite's "mirrored" case.
    pub fn mirrored(&self) -> MapSpec {
        let mut m = self.clone();
        m.name = format!("{} (mirrored)", self.name);
        m.bounds.points.iter_mut().for_each(flip);
        for l in &mut m.land {
            l.points.iter_mut().for_each(flip);
        }
        for o in &mut m.obstacles {
            if let Some(c) = &mut o.circle {
                c.x = -c.x;
            }
            if let Some(r) = &mut o.rect {
                flip_rect(r);
            }
            if let Some(p) = &mut o.points {
                p.iter_mut().for_each(flip);
            }
            if let Some(r) = &mut o.row {
                flip(&mut r.from);
                flip(&mut r.to);
            }
        }
        for z in &mut m.zones {
            if let Some(r) = &mut z.rect {
                flip_rect(r);
            }
            if let Some(c) = &mut z.circle {
                c.x = -c.x;
            }
        }
        for l in &mut m.lanes {
            l.points.iter_mut().for_each(flip);
        }
        m
    }
}

/// The map's geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginSpec {
    /// Latitude, degrees north, in `[-90, 90]`.
    pub lat_deg: f64,
    /// Longitude, degrees east, in `[-180, 180]`.
    pub lon_deg: f64,
}

/// The map edge polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsSpec {
    /// Vertices `[x, y]`, m.
    pub points: Vec<[f64; 2]>,
}

/// One land polygon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandSpec {
    /// Name used in error messages and displays (default `land[i]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Vertices `[x, y]`, m.
    pub points: Vec<[f64; 2]>,
}

/// What a static obstacle is (for displays and sensor models; all kinds collide alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    /// A navigation buoy.
    Buoy,
    /// A mooring or berthing dolphin (a pile cluster).
    Dolphin,
    /// A craft moored alongside a quay or to dolphins.
    MooredCraft,
    /// A stationary workboat (anchored or holding position).
    Workboat,
    /// Anything else.
    #[default]
    Other,
}

/// A disc given by centre and radius.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleSpec {
    /// Centre east, m.
    pub x: f64,
    /// Centre north, m.
    pub y: f64,
    /// Radius, m (> 0).
    pub radius: f64,
}

/// A rotated rectangle given by centre, size and heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectSpec {
    /// Centre east, m.
    pub cx: f64,
    /// Centre north, m.
    pub cy: f64,
    /// Extent along the heading axis, m (> 0).
    pub length: f64,
    /// Extent across the heading axis, m (> 0).
    pub width: f64,
    /// Direction of the length axis, degrees counter-clockwise from east (default 0).
    #[serde(default)]
    pub heading_deg: f64,
}

/// A row of equal discs evenly spaced on a line (buoy lines, dolphin rows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    /// Centre of the first disc `[x, y]`, m.
    pub from: [f64; 2],
    /// Centre of the last disc `[x, y]`, m (ignored when `count` is 1).
    pub to: [f64; 2],
    /// Number of discs (>= 1).
    pub count: u32,
    /// Radius of every disc, m (> 0).
    pub radius: f64,
}

/// One static obstacle (or, with `row`, a row of them). Exactly one of `circle`,
/// `rect`, `points`, `row` must be given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Name used in error messages and displays (default `obstacles[i]`); the discs of a
    /// row are named `<name> #<k>`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// What it is (default `other`).
    #[serde(default)]
    pub kind: ObstacleKind,
    /// A disc.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleSpec>,
    /// A rotated rectangle (becomes a 4-vertex polygon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rect: Option<RectSpec>,
    /// A general polygon, vertices `[x, y]`, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<Vec<[f64; 2]>>,
    /// A row of discs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row: Option<RowSpec>,
}

/// A named spawn / goal zone in open water. Exactly one of `rect`, `circle`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZoneSpec {
    /// Unique name, referenced by routes and scenarios.
    pub name: String,
    /// A rotated rectangle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rect: Option<RectSpec>,
    /// A disc.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circle: Option<CircleSpec>,
}

/// A start/goal zone pair. Routes are usable in both directions (the mirrored
/// direction is the held-out generalisation case).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouteSpec {
    /// Name of the start zone.
    pub start: String,
    /// Name of the goal zone.
    pub goal: String,
}

/// A fairway centreline polyline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneSpec {
    /// Name, unique among lanes.
    pub name: String,
    /// At least two vertices `[x, y]`, m, in navigable water.
    pub points: Vec<[f64; 2]>,
}
