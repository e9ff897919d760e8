//! User scenario files: a port map (built-in or inline) and an explicit list of learning
//! vessels (USVs) and target ships, written in TOML and validated with errors that name
//! the line and the field.
//!
//! Where the curriculum stages (`crate::stage`) draw their episodes at random, a scenario
//! pins one situation down exactly: a regression case, a demonstration, a hand-made
//! COLREG encounter. Examples ship in `sim/scenarios/`.
//!
//! Architecture invariant: [`from_file`] is the only place here that touches the file
//! system, and it reads just the one file it is given (the step path never does I/O);
//! everything this module returns is validated, so a world never re-checks a scenario.
//!
//! # File format
//!
//! Positions are `[x, y]` in metres in the world frame of the map (`x` east, `y` north,
//! see `portpilot_protocol`); integers are accepted wherever a number is expected.
//! Headings and courses are written the way mariners give them, **compass degrees,
//! clockwise from north** (`0` north, `90` east), and stored as world radians
//! (counter-clockwise from east, `(-pi, pi]`). Every table rejects unknown keys.
//!
//! ```toml
//! name = "crossing-at-the-fairway"   # required, non-empty
//! map = "singapore"                  # a built-in map name (see below), OR an inline [map]
//! max_ticks = 900                    # optional, default 1200 decision ticks (0.5 s each)
//! disturbance = "calm"               # optional, default "calm": a preset name, OR an
//!                                    #   inline [disturbance] table
//! sensors = "full"                   # optional, default "full": a sensor preset name, OR
//!                                    #   an inline [sensors] table
//!
//! [[usv]]                            # one table per learning vessel, at least one
//! start = [120.0, -40.0]             # required, m
//! heading_deg = 90.0                 # optional compass heading; default: towards the goal
//! goal = [600.0, -40.0]              # required, m
//! waypoints = [[300.0, -20.0]]       # optional voyage plan, at most 16 (a mission's
//!                                    #   capacity); default: the planner's route
//!
//! [[target]]                         # one table per target ship, any number (also none)
//! start = [700.0, -35.0]             # required, m
//! speed = 1.5                        # required, m/s, in (0, 5]
//! course_deg = 270.0                 # compass course; required unless there are waypoints
//! waypoints = [[400.0, -30.0], [100.0, -60.0]]   # optional, at most 8 (traffic::MAX_WAYPOINTS)
//! behaviour = "keep_course"          # optional: keep_course (default) | colreg | erratic
//! length_m = 2.0                     # optional hull length, m, in (0, 100], default 2
//! ais = "a"                          # optional AIS transponder: a (default) | b | none
//! ```
//!
//! **`map`** is either one of the built-in names of [`crate::map::BUILTIN_NAMES`]
//! (`los_angeles`, `singapore`, `rotterdam`) or a whole map in the map-file format of
//! [`crate::map::spec`], written as a `[map]` table with its sub-tables:
//!
//! ```toml
//! [map]
//! name = "test basin"
//! origin = { lat_deg = 51.95, lon_deg = 4.05 }
//! [map.bounds]
//! points = [[-300, -300], [300, -300], [300, 300], [-300, 300]]
//! [[map.land]]
//! name = "mole"
//! points = [[-50, 0], [50, 0], [50, 20], [-50, 20]]
//! [[map.obstacles]]
//! kind = "buoy"
//! circle = { x = 0, y = -60, radius = 0.8 }
//! ```
//!
//! An inline map goes through the map's own validation ([`Map::from_spec`]); its errors
//! are reported with the line of the offending `[map]` element in the scenario file.
//!
//! **`disturbance`** is a preset name of [`DISTURBANCE_PRESETS`] (`calm`,
//! `moderate_waves`, `wind_and_waves`, see [`DisturbanceConfig::preset`]) or an inline
//! table with the fields of [`DisturbanceConfig`], every one optional (the rest stay
//! calm). Note that its directions are **world radians** towards which the wind blows,
//! the waves run or the current sets, as in [`DisturbanceConfig`]:
//!
//! ```toml
//! [disturbance]
//! wind_speed = 5.0
//! wind_direction = 1.5708            # blowing towards north
//! wave_hs = 0.3
//! ```
//!
//! **Targets.** With `waypoints` a target steers for each in turn and then keeps its last
//! course; its initial course is `course_deg` if given, else the bearing of its first
//! waypoint. Without waypoints it keeps `course_deg` (subject to its `behaviour`, see
//! [`Behaviour`]). Its collision radius is half its `length_m`.
//!
//! **`sensors`** is a preset name of [`SENSOR_PRESETS`] (`perfect`, `clean`, `full`, see
//! [`SensorModel::preset`]) or an inline table with the fields of [`SensorModel`], every
//! one optional and defaulting to the `full` preset (`[sensors.radar]` and
//! `[sensors.ais]` sub-tables; `target_classes` is not used by scenarios, whose targets
//! carry their own `ais`):
//!
//! ```toml
//! [sensors.radar]
//! sweep_period_s = 1.25              # a 48 rpm antenna
//! clutter_per_sweep = 5.0
//! [sensors.ais]
//! loss_probability = 0.2
//! ```
//!
//! # Validation
//!
//! Besides TOML syntax, unknown keys, missing keys and wrong types (all reported as
//! `line L, column C: ...`), a scenario is rejected when:
//!
//! * it has no `[[usv]]`, more vessels than a world holds ([`crate::MAX_VESSELS`]), or
//!   an empty `name`;
//! * `max_ticks` is outside `1..=100000` ([`MAX_TICKS_LIMIT`]);
//! * a number is NaN or infinite;
//! * a start, goal or waypoint is not in navigable water of the map, or closer than
//!   [`MIN_CLEARANCE_M`] (3 m) to land, an obstacle or the map edge (a target with a
//!   hull radius above 3 m needs its radius of clearance at its start);
//! * two vessels (USVs and targets alike) start less than [`MIN_START_SEPARATION_M`]
//!   (10 m) apart, or closer than the sum of their hull radii;
//! * a USV's goal is less than [`MIN_GOAL_DISTANCE_M`] from its start;
//! * a leg of a USV's `waypoints` leaves navigable water, or, without `waypoints`, no
//!   route joins its start and goal ([`crate::routing`]: the error says why);
//! * a target's speed is outside `(0, 5]` m/s ([`MAX_TARGET_SPEED`]), its length outside
//!   `(0, 100]` m, it has more than [`MAX_WAYPOINTS`] waypoints, or it has neither a
//!   `course_deg` nor waypoints;
//! * the inline map, disturbance or sensor model fails its own validation.
//!
//! Field errors read like
//! ``usv[1].start (line 9): (50.0, 3000.0) is not in navigable water of map `singapore` ``;
//! list indices count from 0 in file order.

use core::fmt;
use core::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Deserialize;
use serde::de::{self, MapAccess, Visitor};
use toml::Spanned;

use crate::disturbance::DisturbanceConfig;
use crate::map::{self, Map, MapError, MapSpec};
use crate::routing::{self, PlanConfig, PlanError};
use crate::sensors::{AisClass, SENSOR_PRESETS, SensorModel};
use crate::traffic::{Behaviour, MAX_WAYPOINTS, wrap_pi};

/// Waypoints a USV's voyage plan may hold: a mission's capacity.
pub const MAX_ROUTE_WAYPOINTS: usize = portpilot_protocol::MAX_WAYPOINTS;

/// Sampling step of the check that a voyage plan's legs stay in navigable water, m.
const LEG_CHECK_STEP_M: f64 = 1.0;

/// The first point of the straight leg `a -> b`, sampled every [`LEG_CHECK_STEP_M`],
/// that is not in navigable water.
fn leaves_water(map: &Map, a: (f64, f64), b: (f64, f64)) -> Option<(f64, f64)> {
    let n = ((b.0 - a.0).hypot(b.1 - a.1) / LEG_CHECK_STEP_M)
        .ceil()
        .max(1.0) as usize;
    (0..=n).map(|k| k as f64 / n as f64).find_map(|t| {
        let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
        (!map.is_navigable(p.0, p.1)).then_some(p)
    })
}

/// Timeout when a scenario gives no `max_ticks`: 1200 decision ticks, 600 s.
pub const DEFAULT_MAX_TICKS: u32 = 1200;
/// Largest accepted `max_ticks` (100 000 ticks, ~14 h of simulated time).
pub const MAX_TICKS_LIMIT: u32 = 100_000;
/// Least free-water clearance of every start, goal and waypoint, m. 3 m keeps a 2 m
/// hull (radius 1 m) 2 m off the nearest geometry, so no episode begins in contact.
pub const MIN_CLEARANCE_M: f64 = 3.0;
/// Least distance between the starts of any two vessels, m.
pub const MIN_START_SEPARATION_M: f64 = 10.0;
/// Least distance from a USV's start to its goal, m: twice the world's default goal
/// acceptance radius (10 m), so no episode is won at its first tick.
pub const MIN_GOAL_DISTANCE_M: f64 = 20.0;
/// Fastest accepted target-ship speed, m/s.
pub const MAX_TARGET_SPEED: f64 = 5.0;
/// Target hull length when a `[[target]]` gives no `length_m`, m.
pub const DEFAULT_TARGET_LENGTH_M: f64 = 2.0;
/// Longest accepted target hull length, m.
pub const MAX_TARGET_LENGTH_M: f64 = 100.0;
/// Names accepted for `disturbance = "..."` (see [`DisturbanceConfig::preset`]).
pub const DISTURBANCE_PRESETS: [&str; 3] = ["calm", "moderate_waves", "wind_and_waves"];

/// A validated scenario, ready to set up a world.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Scenario name from the file.
    pub name: String,
    /// The port map (built-in or inline), shared.
    pub map: Arc<Map>,
    /// Learning vessels, in file order (at least one).
    pub usvs: Vec<UsvSpec>,
    /// Target ships, in file order.
    pub targets: Vec<TargetSpec>,
    /// Weather of the episode (default calm).
    pub disturbance: DisturbanceConfig,
    /// The USVs' sensors (default the `full` preset).
    pub sensors: SensorModel,
    /// Timeout, decision ticks (default [`DEFAULT_MAX_TICKS`]).
    pub max_ticks: u32,
}

/// One learning vessel of a [`Scenario`].
#[derive(Debug, Clone, PartialEq)]
pub struct UsvSpec {
    /// Start position `(x, y)`, m, world frame.
    pub start: (f64, f64),
    /// Initial heading, rad, world frame (counter-clockwise from east), `(-pi, pi]`.
    pub heading: f64,
    /// Goal position `(x, y)`, m.
    pub goal: (f64, f64),
    /// The route's waypoints between start and goal: the file's voyage plan, or the
    /// planner's route ([`crate::routing::plan`]) when the file gives none.
    pub waypoints: Vec<(f64, f64)>,
}

/// One target ship of a [`Scenario`].
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec {
    /// Start position `(x, y)`, m, world frame.
    pub start: (f64, f64),
    /// Speed over ground, m/s, in `(0, MAX_TARGET_SPEED]`.
    pub speed: f64,
    /// Initial course over ground, rad, world frame, `(-pi, pi]`.
    pub course: f64,
    /// Waypoints `(x, y)`, m, at most [`MAX_WAYPOINTS`].
    pub waypoints: Vec<(f64, f64)>,
    /// How it behaves.
    pub behaviour: Behaviour,
    /// Hull radius for collisions and radar, m (half the hull length).
    pub radius: f64,
    /// Its AIS transponder class.
    pub ais: AisClass,
}

/// Why a scenario was rejected. Every variant names where the problem is; `line` is
/// 1-based in the scenario file.
#[derive(Debug)]
pub enum ScenarioError {
    /// The scenario file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Malformed TOML, an unknown or missing key, or a value of the wrong type (an
    /// unknown `behaviour` among them).
    Parse {
        /// 1-based line (0 when the parser gave no position).
        line: usize,
        /// 1-based column, in characters.
        column: usize,
        /// The parser's description.
        message: String,
    },
    /// `map = "..."` names no built-in map.
    UnknownMap {
        /// The name given.
        name: String,
        /// Line of the `map` value.
        line: usize,
    },
    /// A built-in or inline map failed the map's validation.
    Map {
        /// Line of the offending map element in the scenario file, when known.
        line: Option<usize>,
        /// The map's error.
        error: MapError,
    },
    /// `disturbance = "..."` names no preset.
    UnknownDisturbance {
        /// The name given.
        name: String,
        /// Line of the `disturbance` value.
        line: usize,
    },
    /// An inline `[disturbance]` setting is non-finite or out of range.
    Disturbance {
        /// The setting, e.g. `wave_tp`.
        field: &'static str,
        /// Line of the setting (or of the table).
        line: usize,
    },
    /// `sensors = "..."` names no preset.
    UnknownSensors {
        /// The name given.
        name: String,
        /// Line of the `sensors` value.
        line: usize,
    },
    /// An inline `[sensors]` setting is out of its range.
    Sensors {
        /// What is wrong, naming the field and its range.
        why: &'static str,
        /// Line of the `sensors` table.
        line: usize,
    },
    /// The scenario has no `[[usv]]`.
    NoUsv,
    /// More vessels than one world holds ([`crate::MAX_VESSELS`]).
    TooManyVessels {
        /// USVs plus targets given.
        count: usize,
        /// Vessels allowed.
        max: usize,
    },
    /// A number is NaN or infinite.
    NonFinite {
        /// The field, e.g. `target[0].course_deg`.
        field: String,
        /// Line of the value.
        line: usize,
    },
    /// A number is outside its accepted range.
    OutOfRange {
        /// The field, e.g. `target[2].speed`.
        field: String,
        /// Line of the value.
        line: usize,
        /// The value given.
        value: f64,
        /// The accepted range, e.g. `(0, 5] m/s`.
        expected: &'static str,
    },
    /// A text value is empty.
    Empty {
        /// The field.
        field: &'static str,
        /// Line of the value.
        line: usize,
    },
    /// A position is on land, inside an obstacle or outside the map.
    NotNavigable {
        /// The field, e.g. `usv[1].start` or `target[0].waypoints[2]`.
        field: String,
        /// Line of the value.
        line: usize,
        /// The position, m.
        point: (f64, f64),
        /// The map (built-in name, or the inline map's name).
        map: String,
    },
    /// A position is in water but too close to land, an obstacle or the map edge.
    TooLittleClearance {
        /// The field.
        field: String,
        /// Line of the value.
        line: usize,
        /// The position, m.
        point: (f64, f64),
        /// Its clearance, m.
        clearance: f64,
        /// The clearance needed, m.
        min: f64,
        /// The map.
        map: String,
    },
    /// A target has more than [`MAX_WAYPOINTS`] waypoints.
    TooManyWaypoints {
        /// The field, e.g. `target[0].waypoints`.
        field: String,
        /// Line of the list.
        line: usize,
        /// Waypoints given.
        count: usize,
        /// Waypoints allowed.
        max: usize,
    },
    /// A target has neither `course_deg` nor waypoints.
    MissingCourse {
        /// The target, e.g. `target[1]`.
        vessel: String,
        /// Line of its `start`.
        line: usize,
    },
    /// Two vessels start too close together.
    TooClose {
        /// The vessel listed first, e.g. `usv[0]`.
        first: String,
        /// The vessel listed second.
        second: String,
        /// Line of the second one's `start`.
        line: usize,
        /// Distance between their starts, m.
        distance: f64,
        /// Least distance allowed between them, m.
        min: f64,
    },
    /// A leg of a USV's voyage plan leaves navigable water.
    LegOnLand {
        /// The field, e.g. `usv[0].waypoints`.
        field: String,
        /// Line of the list.
        line: usize,
        /// The leg, from 0 (start to the first waypoint); the last ends at the goal.
        leg: usize,
        /// The first point of the leg out of navigable water, m.
        at: (f64, f64),
        /// The map.
        map: String,
    },
    /// No route joins a USV's start and goal, and the file gives none.
    NoRoute {
        /// The field, `usv[i].goal`.
        field: String,
        /// Line of the goal.
        line: usize,
        /// What the planner found.
        why: PlanError,
    },
    /// A USV's goal is too close to its start.
    GoalTooClose {
        /// The field, e.g. `usv[0].goal`.
        field: String,
        /// Line of the goal.
        line: usize,
        /// Start-goal distance, m.
        distance: f64,
        /// Least distance allowed, m.
        min: f64,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::Io { path, source } => {
                write!(
                    f,
                    "cannot read scenario file `{}`: {source}",
                    path.display()
                )
            }
            ScenarioError::Parse {
                line,
                column,
                message,
            } => {
                if *line > 0 {
                    write!(f, "line {line}, column {column}: ")?;
                }
                f.write_str(message)
            }
            ScenarioError::UnknownMap { name, line } => write!(
                f,
                "line {line}: map `{name}` is not a built-in map (known: {})",
                map::BUILTIN_NAMES.join(", ")
            ),
            ScenarioError::Map { line, error } => match line {
                Some(l) => write!(f, "[map] (line {l}): {error}"),
                None => write!(f, "[map]: {error}"),
            },
            ScenarioError::UnknownDisturbance { name, line } => write!(
                f,
                "line {line}: disturbance `{name}` is not a preset (known: {})",
                DISTURBANCE_PRESETS.join(", ")
            ),
            ScenarioError::Disturbance { field, line } => write!(
                f,
                "disturbance.{field} (line {line}): non-finite or out of range"
            ),
            ScenarioError::UnknownSensors { name, line } => write!(
                f,
                "line {line}: sensors `{name}` is not a preset (known: {})",
                SENSOR_PRESETS.join(", ")
            ),
            ScenarioError::Sensors { why, line } => write!(f, "sensors (line {line}): {why}"),
            ScenarioError::NoUsv => f.write_str("no [[usv]]: a scenario needs at least one USV"),
            ScenarioError::TooManyVessels { count, max } => {
                write!(f, "{count} vessels ([[usv]] and [[target]]), at most {max}")
            }
            ScenarioError::NonFinite { field, line } => {
                write!(f, "{field} (line {line}): not a finite number")
            }
            ScenarioError::OutOfRange {
                field,
                line,
                value,
                expected,
            } => write!(f, "{field} (line {line}): {value} is not in {expected}"),
            ScenarioError::Empty { field, line } => {
                write!(f, "{field} (line {line}): must not be empty")
            }
            ScenarioError::NotNavigable {
                field,
                line,
                point,
                map,
            } => write!(
                f,
                "{field} (line {line}): {point:?} is not in navigable water of map `{map}`"
            ),
            ScenarioError::TooLittleClearance {
                field,
                line,
                point,
                clearance,
                min,
                map,
            } => write!(
                f,
                "{field} (line {line}): {point:?} is only {clearance:.1} m from land, an \
                 obstacle or the edge of map `{map}`, at least {min} m needed"
            ),
            ScenarioError::LegOnLand {
                field,
                line,
                leg,
                at,
                map,
            } => write!(
                f,
                "{field} (line {line}): leg {leg} leaves the navigable water of map `{map}` \
                 at ({:.1}, {:.1})",
                at.0, at.1
            ),
            ScenarioError::NoRoute { field, line, why } => {
                write!(f, "{field} (line {line}): {why}")
            }
            ScenarioError::TooManyWaypoints {
                field,
                line,
                count,
                max,
            } => write!(f, "{field} (line {line}): {count} waypoints, at most {max}"),
            ScenarioError::MissingCourse { vessel, line } => write!(
                f,
                "{vessel} (line {line}): needs `course_deg` or at least one of `waypoints`"
            ),
            ScenarioError::TooClose {
                first,
                second,
                line,
                distance,
                min,
            } => write!(
                f,
                "{second}.start (line {line}): {distance:.1} m from {first}'s start, at least \
                 {min} m needed"
            ),
            ScenarioError::GoalTooClose {
                field,
                line,
                distance,
                min,
            } => write!(
                f,
                "{field} (line {line}): {distance:.1} m from the start, at least {min} m needed"
            ),
        }
    }
}

impl std::error::Error for ScenarioError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ScenarioError::Io { source, .. } => Some(source),
            ScenarioError::Map { error, .. } => Some(error),
            _ => None,
        }
    }
}

/// The multi-vessel suite, built in: open-water encounters in the outer harbour of Los
/// Angeles with two and three simultaneously conflicting targets, each from a different
/// sector (ahead, the starboard bow or beam, the port beam, astern), as `(name, TOML)`.
/// The files are `sim/scenarios/multi/*.toml`.
pub const MULTI_VESSEL_SUITE: [(&str, &str); 6] = [
    (
        "mv2-head-on-and-starboard-crosser",
        include_str!("../scenarios/multi/mv2_head_on_and_starboard_crosser.toml"),
    ),
    (
        "mv2-starboard-and-port-crossers",
        include_str!("../scenarios/multi/mv2_starboard_and_port_crossers.toml"),
    ),
    (
        "mv2-head-on-and-overtaken",
        include_str!("../scenarios/multi/mv2_head_on_and_overtaken.toml"),
    ),
    (
        "mv3-head-on-and-both-crossers",
        include_str!("../scenarios/multi/mv3_head_on_and_both_crossers.toml"),
    ),
    (
        "mv3-starboard-bow-beam-and-port",
        include_str!("../scenarios/multi/mv3_starboard_bow_beam_and_port.toml"),
    ),
    (
        "mv3-overtaking-starboard-and-astern",
        include_str!("../scenarios/multi/mv3_overtaking_starboard_and_astern.toml"),
    ),
];

/// The built-in scenario `name` of [`MULTI_VESSEL_SUITE`], parsed and validated; `None`
/// for any other name.
pub fn builtin(name: &str) -> Option<Result<Scenario, ScenarioError>> {
    MULTI_VESSEL_SUITE
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, src)| from_toml_str(src))
}

/// Reads and validates a scenario file. A read failure names the path.
pub fn from_file(path: &Path) -> Result<Scenario, ScenarioError> {
    let src = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_toml_str(&src)
}

/// Parses and validates a scenario written in TOML.
///
/// ```
/// use portpilot_sim::scenario;
///
/// let s = scenario::from_toml_str(
///     r#"
/// name = "into the harbour"
/// map = "los_angeles"
///
/// [[usv]]
/// start = [90.0, -300.0]
/// goal = [90.0, 150.0]
/// "#,
/// )
/// .unwrap();
/// assert_eq!(s.max_ticks, scenario::DEFAULT_MAX_TICKS);
/// // No heading given: the USV starts pointing at its goal, due north (world +y).
/// assert!((s.usvs[0].heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
///
/// let e = scenario::from_toml_str("name = \"x\"\nmap = \"atlantis\"\n").unwrap_err();
/// assert!(e.to_string().contains("map `atlantis` is not a built-in map"));
/// ```
pub fn from_toml_str(src: &str) -> Result<Scenario, ScenarioError> {
    let raw: RawScenario = toml::from_str(src).map_err(|e| parse_error(src, &e))?;
    let lines = Lines::new(src);

    let name_line = lines.of(&raw.name);
    let name = raw.name.into_inner();
    if name.trim().is_empty() {
        return Err(ScenarioError::Empty {
            field: "name",
            line: name_line,
        });
    }

    let max_ticks = match raw.max_ticks {
        None => DEFAULT_MAX_TICKS,
        Some(t) => {
            let line = lines.of(&t);
            let v = *t.get_ref();
            match u32::try_from(v) {
                Ok(v) if (1..=MAX_TICKS_LIMIT).contains(&v) => v,
                _ => {
                    return Err(ScenarioError::OutOfRange {
                        field: "max_ticks".to_string(),
                        line,
                        value: v as f64,
                        expected: "1..=100000",
                    });
                }
            }
        }
    };

    let disturbance = match raw.disturbance {
        None => DisturbanceConfig::calm(),
        Some(d) => {
            let line = lines.of(&d);
            match d.into_inner() {
                NameOr::Name(n) => DisturbanceConfig::preset(&n)
                    .ok_or(ScenarioError::UnknownDisturbance { name: n, line })?,
                NameOr::Inline(cfg) => {
                    cfg.validate().map_err(|e| ScenarioError::Disturbance {
                        field: e.0,
                        line: path_line(src, &[Seg::Key("disturbance"), Seg::Key(e.0)])
                            .unwrap_or(line),
                    })?;
                    cfg
                }
            }
        }
    };

    let sensors = match raw.sensors {
        None => SensorModel::full(),
        Some(d) => {
            let line = lines.of(&d);
            match d.into_inner() {
                NameOr::Name(n) => SensorModel::preset(&n)
                    .ok_or(ScenarioError::UnknownSensors { name: n, line })?,
                NameOr::Inline(m) => {
                    m.validate()
                        .map_err(|e| ScenarioError::Sensors { why: e.0, line })?;
                    m
                }
            }
        }
    };

    let map_line = lines.of(&raw.map);
    let (map, map_label) = match raw.map.into_inner() {
        NameOr::Name(n) => match map::builtin(&n) {
            Ok(m) => (m, n),
            Err(MapError::UnknownBuiltin { .. }) => {
                return Err(ScenarioError::UnknownMap {
                    name: n,
                    line: map_line,
                });
            }
            Err(error) => {
                return Err(ScenarioError::Map {
                    line: Some(map_line),
                    error,
                });
            }
        },
        NameOr::Inline(spec) => {
            let m = Map::from_spec(&spec).map_err(|error| ScenarioError::Map {
                line: Some(map_error_line(src, &error).unwrap_or(map_line)),
                error,
            })?;
            (m, spec.name)
        }
    };

    let check = Checker {
        map: &map,
        map_label: &map_label,
        lines: &lines,
    };

    if raw.usv.is_empty() {
        return Err(ScenarioError::NoUsv);
    }
    let count = raw.usv.len() + raw.target.len();
    if count > crate::MAX_VESSELS {
        return Err(ScenarioError::TooManyVessels {
            count,
            max: crate::MAX_VESSELS,
        });
    }

    // (label, start, start line, hull radius) of every vessel, for the separation check.
    let mut starts: Vec<(String, (f64, f64), usize, f64)> = Vec::new();

    let mut usvs = Vec::with_capacity(raw.usv.len());
    for (i, u) in raw.usv.iter().enumerate() {
        let vessel = format!("usv[{i}]");
        let start = check.position(&format!("{vessel}.start"), &u.start, MIN_CLEARANCE_M)?;
        let goal = check.position(&format!("{vessel}.goal"), &u.goal, MIN_CLEARANCE_M)?;
        let distance = (goal.0 - start.0).hypot(goal.1 - start.1);
        if distance < MIN_GOAL_DISTANCE_M {
            return Err(ScenarioError::GoalTooClose {
                field: format!("{vessel}.goal"),
                line: lines.of(&u.goal),
                distance,
                min: MIN_GOAL_DISTANCE_M,
            });
        }
        let heading = match &u.heading_deg {
            Some(h) => heading_from_compass_deg(check.finite(&format!("{vessel}.heading_deg"), h)?),
            None => (goal.1 - start.1).atan2(goal.0 - start.0),
        };
        let waypoints = match &u.waypoints {
            Some(list) => {
                let field = format!("{vessel}.waypoints");
                if list.get_ref().len() > MAX_ROUTE_WAYPOINTS {
                    return Err(ScenarioError::TooManyWaypoints {
                        field,
                        line: lines.of(list),
                        count: list.get_ref().len(),
                        max: MAX_ROUTE_WAYPOINTS,
                    });
                }
                let mut wps = Vec::with_capacity(list.get_ref().len());
                for (k, w) in list.get_ref().iter().enumerate() {
                    wps.push(check.position(&format!("{field}[{k}]"), w, MIN_CLEARANCE_M)?);
                }
                // Every leg of a voyage plan stays in navigable water.
                let mut prev = start;
                for (k, &p) in wps.iter().chain(std::iter::once(&goal)).enumerate() {
                    if let Some(at) = leaves_water(&map, prev, p) {
                        return Err(ScenarioError::LegOnLand {
                            field: field.clone(),
                            line: lines.of(list),
                            leg: k,
                            at,
                            map: map_label.clone(),
                        });
                    }
                    prev = p;
                }
                wps
            }
            None => match routing::plan(&map, start, goal, &PlanConfig::default()) {
                Ok(plan) => plan.waypoints().to_vec(),
                Err(why) => {
                    return Err(ScenarioError::NoRoute {
                        field: format!("{vessel}.goal"),
                        line: lines.of(&u.goal),
                        why,
                    });
                }
            },
        };
        starts.push((vessel, start, lines.of(&u.start), USV_HULL_RADIUS_M));
        usvs.push(UsvSpec {
            start,
            heading,
            goal,
            waypoints,
        });
    }

    let mut targets = Vec::with_capacity(raw.target.len());
    for (i, t) in raw.target.iter().enumerate() {
        let vessel = format!("target[{i}]");
        let length = match &t.length_m {
            None => DEFAULT_TARGET_LENGTH_M,
            Some(l) => {
                let v = check.finite(&format!("{vessel}.length_m"), l)?;
                if !(v > 0.0 && v <= MAX_TARGET_LENGTH_M) {
                    return Err(ScenarioError::OutOfRange {
                        field: format!("{vessel}.length_m"),
                        line: lines.of(l),
                        value: v,
                        expected: "(0, 100] m",
                    });
                }
                v
            }
        };
        let radius = 0.5 * length;
        let start = check.position(
            &format!("{vessel}.start"),
            &t.start,
            MIN_CLEARANCE_M.max(radius),
        )?;
        let speed = check.finite(&format!("{vessel}.speed"), &t.speed)?;
        if !(speed > 0.0 && speed <= MAX_TARGET_SPEED) {
            return Err(ScenarioError::OutOfRange {
                field: format!("{vessel}.speed"),
                line: lines.of(&t.speed),
                value: speed,
                expected: "(0, 5] m/s",
            });
        }
        let mut waypoints = Vec::new();
        if let Some(list) = &t.waypoints {
            let count = list.get_ref().len();
            if count > MAX_WAYPOINTS {
                return Err(ScenarioError::TooManyWaypoints {
                    field: format!("{vessel}.waypoints"),
                    line: lines.of(list),
                    count,
                    max: MAX_WAYPOINTS,
                });
            }
            for (k, w) in list.get_ref().iter().enumerate() {
                waypoints.push(check.position(
                    &format!("{vessel}.waypoints[{k}]"),
                    w,
                    MIN_CLEARANCE_M,
                )?);
            }
        }
        let course = match (&t.course_deg, waypoints.first()) {
            (Some(c), _) => {
                heading_from_compass_deg(check.finite(&format!("{vessel}.course_deg"), c)?)
            }
            (None, Some(&(wx, wy))) => (wy - start.1).atan2(wx - start.0),
            (None, None) => {
                return Err(ScenarioError::MissingCourse {
                    vessel,
                    line: lines.of(&t.start),
                });
            }
        };
        starts.push((vessel, start, lines.of(&t.start), radius));
        targets.push(TargetSpec {
            start,
            speed,
            course,
            waypoints,
            behaviour: t.behaviour,
            radius,
            ais: t.ais,
        });
    }

    for (j, (second, b, line, rb)) in starts.iter().enumerate() {
        for (first, a, _, ra) in starts.iter().take(j) {
            let distance = (b.0 - a.0).hypot(b.1 - a.1);
            let min = MIN_START_SEPARATION_M.max(ra + rb);
            if distance < min {
                return Err(ScenarioError::TooClose {
                    first: first.clone(),
                    second: second.clone(),
                    line: *line,
                    distance,
                    min,
                });
            }
        }
    }

    Ok(Scenario {
        name,
        map: Arc::new(map),
        usvs,
        targets,
        disturbance,
        sensors,
        max_ticks,
    })
}

/// World heading (rad, counter-clockwise from east, `(-pi, pi]`) of a compass heading
/// (degrees clockwise from north): the `f64` form of
/// `portpilot_protocol::frame::heading_from_compass_deg` (a test holds the two equal).
fn heading_from_compass_deg(deg: f64) -> f64 {
    wrap_pi(core::f64::consts::FRAC_PI_2 - deg.to_radians())
}

/// Hull radius assumed for a USV in the start-separation check, m (a 2 m hull).
const USV_HULL_RADIUS_M: f64 = 1.0;

// ---------------------------------------------------------------------------------------
// The file as written: spanned values so that every later check can name its line.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Spanned<String>,
    map: Spanned<NameOr<MapSpec>>,
    #[serde(default)]
    max_ticks: Option<Spanned<i64>>,
    #[serde(default)]
    disturbance: Option<Spanned<NameOr<DisturbanceConfig>>>,
    #[serde(default)]
    sensors: Option<Spanned<NameOr<SensorModel>>>,
    #[serde(default)]
    usv: Vec<RawUsv>,
    #[serde(default)]
    target: Vec<RawTarget>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUsv {
    start: Spanned<Point>,
    #[serde(default)]
    heading_deg: Option<Spanned<f64>>,
    goal: Spanned<Point>,
    #[serde(default)]
    waypoints: Option<Spanned<Vec<Spanned<Point>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTarget {
    start: Spanned<Point>,
    speed: Spanned<f64>,
    #[serde(default)]
    course_deg: Option<Spanned<f64>>,
    #[serde(default)]
    waypoints: Option<Spanned<Vec<Spanned<Point>>>>,
    #[serde(default = "default_behaviour")]
    behaviour: Behaviour,
    #[serde(default)]
    length_m: Option<Spanned<f64>>,
    #[serde(default)]
    ais: AisClass,
}

fn default_behaviour() -> Behaviour {
    Behaviour::KeepCourse
}

/// A position `[x, y]`, m: exactly two numbers.
#[derive(Clone, Copy)]
struct Point([f64; 2]);

impl<'de> Deserialize<'de> for Point {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        match v.as_slice() {
            &[x, y] => Ok(Point([x, y])),
            _ => Err(de::Error::custom(format_args!(
                "expected a point [x, y], found {} numbers",
                v.len()
            ))),
        }
    }
}

/// A value given either by name (a string) or inline (a table).
enum NameOr<T> {
    Name(String),
    Inline(T),
}

/// What an inline table of a [`NameOr`] stands for, for type-error messages.
trait Described {
    const EXPECTING: &'static str;
}

impl Described for MapSpec {
    const EXPECTING: &'static str = "a built-in map name or an inline [map] table";
}

impl Described for DisturbanceConfig {
    const EXPECTING: &'static str = "a disturbance preset name or an inline [disturbance] table";
}

impl Described for SensorModel {
    const EXPECTING: &'static str = "a sensor preset name or an inline [sensors] table";
}

impl<'de, T: Deserialize<'de> + Described> Deserialize<'de> for NameOr<T> {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Described> Visitor<'de> for V<T> {
            type Value = NameOr<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(T::EXPECTING)
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<NameOr<T>, E> {
                Ok(NameOr::Name(v.to_string()))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<NameOr<T>, A::Error> {
                T::deserialize(de::value::MapAccessDeserializer::new(m)).map(NameOr::Inline)
            }
        }
        d.deserialize_any(V(PhantomData))
    }
}

// ---------------------------------------------------------------------------------------
// Positions in the source.

/// Byte offsets of line starts, to turn spans into 1-based lines and columns.
struct Lines<'a> {
    src: &'a str,
    starts: Vec<usize>,
}

impl<'a> Lines<'a> {
    fn new(src: &'a str) -> Self {
        let starts = core::iter::once(0)
            .chain(src.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        Self { src, starts }
    }

    /// 1-based `(line, column)` of a byte offset; the column counts characters.
    fn line_col(&self, byte: usize) -> (usize, usize) {
        let mut byte = byte.min(self.src.len());
        while !self.src.is_char_boundary(byte) {
            byte -= 1;
        }
        let line = self.starts.partition_point(|&s| s <= byte);
        let start = self.starts.get(line - 1).copied().unwrap_or(0);
        let column = self.src.get(start..byte).map_or(0, |s| s.chars().count()) + 1;
        (line, column)
    }

    /// 1-based line where a spanned value starts.
    fn of<T>(&self, v: &Spanned<T>) -> usize {
        self.line_col(v.span().start).0
    }
}

fn parse_error(src: &str, e: &toml::de::Error) -> ScenarioError {
    let (line, column) = e
        .span()
        .map_or((0, 0), |s| Lines::new(src).line_col(s.start));
    ScenarioError::Parse {
        line,
        column,
        message: e.message().trim().to_string(),
    }
}

/// One step of a path into the TOML document.
#[derive(Clone, Copy)]
enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

/// 1-based line of the value at `path` in the document (None when it is absent).
fn path_line(src: &str, path: &[Seg<'_>]) -> Option<usize> {
    let doc = toml::de::DeTable::parse(src).ok()?;
    let (first, rest) = path.split_first()?;
    let Seg::Key(k) = *first else { return None };
    let mut value = doc.get_ref().get(k)?;
    for seg in rest {
        value = match *seg {
            Seg::Key(k) => value.get_ref().get(k)?,
            Seg::Index(i) => value.get_ref().get(i)?,
        };
    }
    Some(Lines::new(src).line_col(value.span().start).0)
}

/// The line in the scenario file of the `[map]` element a map error is about.
///
/// Map errors name elements as `bounds` or `<list>[<index>] ...` (`land[2] "Pier 400"`,
/// `obstacles[0] "row" #3`); a bad origin is located at `origin`.
fn map_error_line(src: &str, e: &MapError) -> Option<usize> {
    let element = match e {
        MapError::BadOrigin { .. } => "origin",
        MapError::TooFewVertices { element, .. }
        | MapError::NonFinite { element }
        | MapError::RepeatedVertex { element, .. }
        | MapError::ZeroArea { element }
        | MapError::SelfIntersecting { element, .. }
        | MapError::BadRadius { element, .. }
        | MapError::BadSize { element, .. }
        | MapError::Shape { element, .. }
        | MapError::OutsideBounds { element }
        | MapError::OverlapsLand { element, .. }
        | MapError::DuplicateName { element }
        | MapError::UnknownZone { element, .. }
        | MapError::OutOfExtent { element, .. }
        | MapError::TooMany { element, .. } => element.as_str(),
        MapError::GridTooLarge { .. } => "bounds",
        MapError::Parse { .. } | MapError::UnknownBuiltin { .. } => return None,
    };
    let end = element
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(element.len());
    let (list, rest) = element.split_at(end);
    let index = rest
        .strip_prefix('[')
        .and_then(|r| r.split_once(']'))
        .and_then(|(i, _)| i.parse::<usize>().ok());
    match index {
        Some(i) => path_line(src, &[Seg::Key("map"), Seg::Key(list), Seg::Index(i)]),
        None => path_line(src, &[Seg::Key("map"), Seg::Key(list)]),
    }
}

// ---------------------------------------------------------------------------------------
// Value checks.

struct Checker<'a> {
    map: &'a Map,
    map_label: &'a str,
    lines: &'a Lines<'a>,
}

impl Checker<'_> {
    fn finite(&self, field: &str, v: &Spanned<f64>) -> Result<f64, ScenarioError> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(ScenarioError::NonFinite {
                field: field.to_string(),
                line: self.lines.of(v),
            })
        }
    }

    /// A finite point in navigable water with at least `clearance` m of free water.
    fn position(
        &self,
        field: &str,
        p: &Spanned<Point>,
        clearance: f64,
    ) -> Result<(f64, f64), ScenarioError> {
        let Point([x, y]) = *p.get_ref();
        let line = self.lines.of(p);
        if !(x.is_finite() && y.is_finite()) {
            return Err(ScenarioError::NonFinite {
                field: field.to_string(),
                line,
            });
        }
        if !self.map.is_navigable(x, y) {
            return Err(ScenarioError::NotNavigable {
                field: field.to_string(),
                line,
                point: (x, y),
                map: self.map_label.to_string(),
            });
        }
        let free = self.map.clearance(x, y, clearance);
        if free < clearance {
            return Err(ScenarioError::TooLittleClearance {
                field: field.to_string(),
                line,
                point: (x, y),
                clearance: free,
                min: clearance,
                map: self.map_label.to_string(),
            });
        }
        Ok((x, y))
    }
}

#[cfg(test)]
mod tests;
