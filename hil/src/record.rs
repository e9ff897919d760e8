//! MCAP recording of software-in-the-loop runs, and reading recordings back.
//!
//! A recording holds two kinds of channels:
//!
//! * **Raw protocol channels**, one per vessel and topic, named by the protocol's key
//!   expressions (`portpilot/<vessel>/sensors`, `.../cmd`, `.../status`,
//!   `.../mission`): every message
//!   is the exact wire bytes that went over zenoh, `message_encoding = "portpilot-wire"`.
//!   Each has a schema named `portpilot.<Type>` (encoding `"portpilot-wire-layout"`)
//!   whose data is a plain-text statement of the layout: wire version, kind byte, schema
//!   hash, lengths and field order. Replay reads these and nothing else.
//! * **Foxglove channels** (`message_encoding = "json"`, schema encoding `"jsonschema"`,
//!   schema names `foxglove.<Type>`), so a run opens in Foxglove's 3D and Map panels
//!   without configuration:
//!
//! ```text
//! /scene/map           foxglove.SceneUpdate    bounds, land (filled), obstacles, buoys,
//!                                              zones, lanes; at start and every 60 s
//! /scene/vessels       foxglove.SceneUpdate    each vessel's hull and ship-domain
//!                                              ellipse, locked to its frame; every 10 s
//! /scene/tracks        foxglove.SceneUpdate    trajectories and goals in `world`
//! /tf                  foxglove.FrameTransform world -> vessel_<id> / target_<id>
//! /vessel_<id>/fix     foxglove.LocationFix    from the map's geodetic origin
//! /target_<id>/fix     foxglove.LocationFix    target ships
//! /vessel_<id>/radar   foxglove.LaserScan      the frame's radar sectors
//! /log                 foxglove.Log            shield overrides, failsafe entries and
//!                                              recoveries, harness events
//! ```
//!
//! The static map, the frame-locked hulls and the trajectories are on separate topics
//! because Foxglove shows the latest message of each topic when seeking: one topic for
//! everything would make the map disappear between its rare re-publications.
//!
//! Log time is simulation time in ns, as passed by the caller; a raw message's publish
//! time is the source timestamp of its wire header.
//!
//! # Crash safety and chunking
//!
//! Messages go into uncompressed chunks of about [`RecordOptions::chunk_bytes`]
//! (256 KiB by default, ~3 s of a 12-vessel run). A chunk is assembled in memory and
//! written whole, then the file is flushed to the operating system, so a crashed or
//! killed recorder leaves a file that ends at (or just after) a complete chunk and
//! loses at most the chunk in progress. [`read_recording`] recovers every complete,
//! CRC-valid chunk of such a file. There is no `fsync`: a power loss may lose more.
//!
//! No compression: the `mcap` crate's only codecs (zstd, lz4) are C libraries behind
//! its default features, which the workspace keeps off, and it has no hook for a
//! pure-Rust compressor on the writing side. Raw wire messages are dense binary floats
//! that compress poorly anyway; the JSON channels would shrink by ~5x, at the price of
//! the C build.
//!
//! Architecture invariant: this module only records and reads; it never builds a wire
//! message (that is `portpilot_protocol::wire`) and never steps a world.

mod foxglove;
pub mod read;

pub use foxglove::{SCHEMA_NAMES as FOXGLOVE_SCHEMAS, schema_json as foxglove_schema_json};
pub use read::{
    ChannelInfo, ReadError, RecordedMessage, Recording, RecordingEnd, read_recording,
    read_recording_all, read_recording_from,
};

use foxglove::{Json, LineType, Rgba};
use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use portpilot_onboard::domain::ShipDomain;
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::wire::{self, WireMessage};
use portpilot_protocol::{
    Command, Mode, RADAR_SECTORS, Reasons, RouteFollower, SensorFrame, Status,
};
use portpilot_sim::map::{Circle, Map, Shape, Zone};
use portpilot_sim::world::World;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek as _, Write};
use std::path::Path;

/// Message encoding of the raw protocol channels.
pub const WIRE_ENCODING: &str = "portpilot-wire";
/// Schema encoding of the raw channels' schemas (plain-text layout statements).
pub const WIRE_SCHEMA_ENCODING: &str = "portpilot-wire-layout";
/// Name of the recording-level metadata record.
pub const RUN_METADATA: &str = "portpilot.run";
/// The world frame's name in the Foxglove channels.
pub const WORLD_FRAME: &str = "world";

/// Topic of the static map scene.
pub const TOPIC_MAP: &str = "/scene/map";
/// Topic of the vessels' hulls and ship domains.
pub const TOPIC_VESSELS: &str = "/scene/vessels";
/// Topic of the trajectories.
pub const TOPIC_TRACKS: &str = "/scene/tracks";
/// Topic of the frame transforms.
pub const TOPIC_TF: &str = "/tf";
/// Topic of the log messages.
pub const TOPIC_LOG: &str = "/log";

/// Frame name of a vessel with an autopilot.
pub fn vessel_frame(id: u32) -> String {
    format!("vessel_{id}")
}

/// Frame name of a target ship.
pub fn target_frame(id: u32) -> String {
    format!("target_{id}")
}

/// Why recording failed.
#[derive(Debug)]
pub enum RecordError {
    /// Creating or writing the file failed.
    Io(std::io::Error),
    /// The MCAP writer refused a record.
    Mcap(mcap::McapError),
    /// A message for a vessel that the recording was not created for.
    UnknownVessel(u32),
}

impl std::fmt::Display for RecordError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "recording I/O failed: {e}"),
            Self::Mcap(e) => write!(f, "MCAP writer failed: {e}"),
            Self::UnknownVessel(v) => write!(f, "vessel {v} is not part of this recording"),
        }
    }
}

impl std::error::Error for RecordError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::Mcap(e) => Some(e),
            Self::UnknownVessel(_) => None,
        }
    }
}

impl From<std::io::Error> for RecordError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

impl From<mcap::McapError> for RecordError {
    fn from(e: mcap::McapError) -> Self {
        Self::Mcap(e)
    }
}

/// What a recording is of: written once, at creation.
#[derive(Debug, Clone)]
pub struct RecordingInfo<'a> {
    /// The port map (geometry for the scene, geodetic origin for the fixes).
    pub map: &'a Map,
    /// Ids of the vessels with an autopilot (raw channels, radar, fix, scene).
    pub vessels: &'a [u32],
    /// Ids of the target ships (fix and scene only).
    pub targets: &'a [u32],
    /// Buoys added to the map for this run (drawn with the map).
    pub buoys: &'a [Circle],
    /// The vessels' ship domain, drawn around each vessel with an autopilot.
    pub domain: ShipDomain,
    /// Hull length, m (2.0: the Otter-class USV).
    pub hull_length_m: f64,
    /// Hull beam, m (1.0).
    pub hull_beam_m: f64,
    /// Log time of the first map scene, ns (the run's start in simulation time).
    pub start_ns: u64,
    /// Free-form run description (stage, seed, policy, revision), stored in the
    /// `portpilot.run` metadata record.
    pub run: &'a [(&'a str, &'a str)],
}

impl<'a> RecordingInfo<'a> {
    /// A recording of `vessels` on `map` with default hull and domain and no targets.
    pub fn new(map: &'a Map, vessels: &'a [u32]) -> Self {
        Self {
            map,
            vessels,
            targets: &[],
            buoys: &[],
            domain: ShipDomain::default(),
            hull_length_m: 2.0,
            hull_beam_m: 1.0,
            start_ns: 0,
            run: &[],
        }
    }
}

/// Tuning of a recorder.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// Target chunk size, bytes of records; a crash loses at most about this much.
    /// Default 256 KiB.
    pub chunk_bytes: usize,
    /// Trajectory length kept per vessel, points. Default 150 (5 min at the stride):
    /// the whole ring is re-sent with every `/scene/tracks` message, so in a 12v12 run
    /// the trajectories are most of the file.
    pub trajectory_points: usize,
    /// A trajectory point (and a `/scene/tracks` message) every this many
    /// [`Recorder::record_scene`] calls. Default 4 (2 s at the 0.5 s tick).
    pub trajectory_stride: u32,
    /// Re-publication period of the vessels' hulls and domains, ns. Default 10 s.
    pub vessels_every_ns: u64,
    /// Re-publication period of the map scene, ns. Default 60 s.
    pub map_every_ns: u64,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            chunk_bytes: 256 * 1024,
            trajectory_points: 150,
            trajectory_stride: 4,
            vessels_every_ns: 10_000_000_000,
            map_every_ns: 60_000_000_000,
        }
    }
}

/// Whether a vessel in a scene has an autopilot or is a scripted target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VesselKind {
    /// A USV with an autopilot (frame `vessel_<id>`).
    Usv,
    /// A target ship (frame `target_<id>`).
    Target,
}

/// One vessel's pose at a scene instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VesselSnapshot {
    /// Vessel id (for a USV, its protocol vessel id).
    pub id: u32,
    /// USV or target.
    pub kind: VesselKind,
    /// Position east, m.
    pub x: f64,
    /// Position north, m.
    pub y: f64,
    /// Heading, rad, counter-clockwise from east.
    pub heading: f64,
    /// Goal position, m, drawn with the trajectory.
    pub goal: Option<(f64, f64)>,
    /// The route still to sail (active leg's start, its end, every later waypoint,
    /// the goal), drawn with the trajectory.
    pub route: Option<RouteFollower>,
}

/// Fills `out` with the world's USVs (id = index, as `World::sense` numbers them) and
/// its active target ships (id = index).
pub fn world_snapshots(world: &World, out: &mut Vec<VesselSnapshot>) {
    out.clear();
    out.extend(world.usvs.iter().enumerate().map(|(i, u)| VesselSnapshot {
        id: i as u32,
        kind: VesselKind::Usv,
        x: u.state.x,
        y: u.state.y,
        heading: u.state.psi,
        goal: Some(u.goal),
        route: Some(u.route),
    }));
    out.extend(
        world
            .targets
            .iter()
            .enumerate()
            .filter(|(_, t)| t.active)
            .map(|(j, t)| VesselSnapshot {
                id: j as u32,
                kind: VesselKind::Target,
                x: t.x,
                y: t.y,
                heading: t.course,
                goal: None,
                route: None,
            }),
    );
}

/// Severity of a `/log` message (Foxglove's `LogLevel` values).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum LogLevel {
    /// Debug.
    Debug = 1,
    /// Information (e.g. a return to autonomous mode).
    Info = 2,
    /// Warning (e.g. a shield override).
    Warning = 3,
    /// Error (e.g. a failsafe).
    Error = 4,
    /// Fatal.
    Fatal = 5,
}

/// Messages written per channel, and the file's size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// `(topic, messages)` of every channel, in creation order.
    pub channels: Vec<(String, u64)>,
    /// Messages written.
    pub messages: u64,
    /// Chunks written.
    pub chunks: u64,
    /// File size, bytes.
    pub bytes: u64,
}

impl RecordSummary {
    /// Messages written to `topic` (0 for an unknown topic).
    pub fn count(&self, topic: &str) -> u64 {
        self.channels
            .iter()
            .find(|(t, _)| t == topic)
            .map_or(0, |(_, n)| *n)
    }
}

struct Channel {
    id: u16,
    topic: String,
    count: u64,
}

/// The channel indices (into `Recorder::channels`) of one vessel with an autopilot.
struct UsvChannels {
    id: u32,
    sensors: usize,
    cmd: usize,
    status: usize,
    mission: usize,
    radar: usize,
    fix: usize,
    /// Mode and reasons of the latest decoded command, for transition logging.
    last: (Mode, Reasons),
}

/// A fixed-capacity ring of trajectory points.
struct Trail {
    kind: VesselKind,
    id: u32,
    points: Vec<(f64, f64)>,
    head: usize,
    goal: Option<(f64, f64)>,
    route: Option<RouteFollower>,
}

impl Trail {
    fn push(&mut self, p: (f64, f64), cap: usize) {
        if self.points.len() < cap {
            self.points.push(p);
        } else if cap > 0 {
            self.points[self.head] = p;
            self.head = (self.head + 1) % cap;
        }
    }

    fn ordered(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let (a, b) = self.points.split_at(self.head.min(self.points.len()));
        b.iter().chain(a.iter()).copied()
    }
}

/// Static map geometry prepared once: outlines with their triangulations.
struct MapGeometry {
    bounds: Vec<[f64; 2]>,
    land: Vec<(String, Vec<[f64; 2]>, Vec<u32>)>,
    obstacles: Vec<(String, &'static str, Shape, Vec<u32>)>,
    buoys: Vec<Circle>,
    zones: Vec<Zone>,
    lanes: Vec<(String, Vec<[f64; 2]>)>,
}

const LAND: Rgba = [0.76, 0.70, 0.50, 1.0];
const LAND_EDGE: Rgba = [0.45, 0.38, 0.22, 1.0];
const BOUNDS: Rgba = [0.85, 0.85, 0.85, 1.0];
const BUOY: Rgba = [1.0, 0.55, 0.0, 1.0];
const OBSTACLE: Rgba = [0.55, 0.55, 0.6, 1.0];
const ZONE: Rgba = [0.2, 0.8, 0.3, 0.8];
const LANE: Rgba = [0.4, 0.6, 1.0, 0.6];
const USV: Rgba = [0.1, 0.45, 1.0, 1.0];
const TARGET: Rgba = [0.85, 0.15, 0.15, 1.0];
const DOMAIN: Rgba = [1.0, 0.85, 0.1, 0.9];
const GOAL: Rgba = [0.1, 0.9, 0.3, 0.9];
/// The planned route ahead of a USV.
const ROUTE: Rgba = [0.1, 0.9, 0.3, 0.6];
const LABEL: Rgba = [1.0, 1.0, 1.0, 1.0];

/// Points of the ship-domain outline drawn per vessel.
const DOMAIN_POINTS: usize = 48;

/// Bytes of an MCAP message record besides its data (opcode, length, header).
const MESSAGE_OVERHEAD: usize = 1 + 8 + 2 + 4 + 8 + 8;

/// Records one run to MCAP. Create with [`Recorder::create`], feed messages in log-time
/// order, and call [`Recorder::finish`]; a recorder dropped without `finish` still
/// completes its file, one that is never finished (a crash) keeps its complete chunks.
pub struct Recorder<W: Write = BufWriter<File>> {
    mcap: mcap::Writer<NoSeek<W>>,
    opts: RecordOptions,
    channels: Vec<Channel>,
    usvs: Vec<UsvChannels>,
    /// `(target id, fix channel)`.
    targets: Vec<(u32, usize)>,
    ch_map: usize,
    ch_vessels: usize,
    ch_tracks: usize,
    ch_tf: usize,
    ch_log: usize,
    trails: Vec<Trail>,
    map: MapGeometry,
    origin: portpilot_protocol::geo::GeoOrigin,
    domain: ShipDomain,
    hull: (f64, f64),
    /// Reused message buffer.
    buf: Vec<u8>,
    /// Reused text buffer for log lines.
    text: String,
    /// Record bytes since the last chunk boundary.
    pending: usize,
    scene_calls: u64,
    last_map_ns: u64,
    last_vessels_ns: Option<u64>,
}

impl Recorder<BufWriter<File>> {
    /// Creates (truncates) the file at `path` and writes the recording's header,
    /// metadata, schemas, channels and first map scene, with default options.
    pub fn create(path: impl AsRef<Path>, info: &RecordingInfo<'_>) -> Result<Self, RecordError> {
        Self::create_with(path, info, RecordOptions::default())
    }

    /// [`Recorder::create`] with options.
    pub fn create_with(
        path: impl AsRef<Path>,
        info: &RecordingInfo<'_>,
        opts: RecordOptions,
    ) -> Result<Self, RecordError> {
        let file = File::create(path)?;
        Self::new(BufWriter::with_capacity(64 * 1024, file), info, opts)
    }
}

/// One field group of a wire body: its description and its size in bytes.
type BodyField = (String, usize);

/// A raw message type: topic, schema name, kind, schema hash, body length, body fields.
type WireBody = (Topic, &'static str, wire::Kind, u32, usize, Vec<BodyField>);

/// The body layouts as field groups, in wire order. A unit test holds their sizes equal
/// to the protocol's body lengths, so a change of the wire format cannot leave the
/// recorded layout statement stale unnoticed.
fn wire_bodies() -> [WireBody; 4] {
    use portpilot_protocol::{BOUNDARY_DIRS, MAX_AIS_REPORTS, MAX_PLOTS, MAX_WAYPOINTS, Mission};
    let f = |d: &str, n: usize| (d.to_string(), n);
    [
        (
            Topic::Sensors,
            "portpilot.SensorFrame",
            SensorFrame::KIND,
            SensorFrame::SCHEMA_HASH,
            SensorFrame::BODY_LEN,
            vec![
                f(
                    "mission: u32 (voyage number; frames of another than the active mission are dropped)",
                    4,
                ),
                f(
                    "own.x own.y (m) own.psi (rad CCW from east) own.u own.v (m/s) own.r (rad/s): f32",
                    24,
                ),
                f("goal_x goal_y: f32 (m)", 8),
                (
                    format!(
                        "radar[{RADAR_SECTORS}]: f32 (m; sector i centred i*{:.0} deg clockwise from the bow)",
                        360.0 / RADAR_SECTORS as f64
                    ),
                    4 * RADAR_SECTORS,
                ),
                f(
                    "scan.start scan.width: f32 (rad; the sector swept, clockwise from the bow)",
                    8,
                ),
                (
                    format!(
                        "plots[{MAX_PLOTS}]: range_m (m) bearing (rad clockwise from the bow): f32, flags: u32 (bit 0 = valid)"
                    ),
                    12 * MAX_PLOTS,
                ),
                (
                    format!(
                        "ais[{MAX_AIS_REPORTS}]: mmsi: u32, x y (m) cog (rad CCW from east) sog (m/s) age_s (s): f32, flags: u32 (bit 0 = valid, bit 1 = class B)"
                    ),
                    28 * MAX_AIS_REPORTS,
                ),
                (
                    format!(
                        "boundary[{BOUNDARY_DIRS}]: f32 (m; ray j at j*45 deg clockwise from the bow)"
                    ),
                    4 * BOUNDARY_DIRS,
                ),
            ],
        ),
        (
            Topic::Cmd,
            "portpilot.Command",
            Command::KIND,
            Command::SCHEMA_HASH,
            Command::BODY_LEN,
            vec![
                f("sensor_seq: u64", 8),
                f("yaw_rate (rad/s, CCW positive) surge_speed (m/s): f32", 8),
                f(
                    "mode: u8 (0 autonomous, 1 shield override, 2 failsafe), pad [u8;3] = 0",
                    4,
                ),
                f("reasons: u32 (bit set, see portpilot_protocol::Reasons)", 4),
            ],
        ),
        (
            Topic::Status,
            "portpilot.Status",
            Status::KIND,
            Status::SCHEMA_HASH,
            Status::BODY_LEN,
            vec![
                f("mode: u8, pad [u8;3] = 0", 4),
                f("last_tick_ns max_tick_ns: u32, pad u32 = 0", 12),
                f(
                    "ticks overruns frames_ok frames_crc frames_malformed frames_invalid \
                     frames_out_of_order frames_missed stale_events stuck_events \
                     policy_non_finite shield_overrides failsafe_ticks contacts_rejected \
                     tracker_overflow missions_accepted missions_refused \
                     frames_foreign_mission: u64",
                    144,
                ),
            ],
        ),
        (
            Topic::Mission,
            "portpilot.Mission",
            Mission::KIND,
            Mission::SCHEMA_HASH,
            Mission::BODY_LEN,
            vec![
                f(
                    "mission: u32 (voyage number), route_len: u32 (waypoints in use); the header's seq is the issue number",
                    8,
                ),
                f("goal_x goal_y: f32 (m)", 8),
                (
                    format!(
                        "route[{MAX_WAYPOINTS}]: x y: f32 (m; waypoints before the goal, unused slots zero)"
                    ),
                    8 * MAX_WAYPOINTS,
                ),
            ],
        ),
    ]
}

/// The plain-text layout statement stored as a raw channel's schema data.
fn wire_schema_text(
    name: &str,
    kind: wire::Kind,
    hash: u32,
    body_len: usize,
    body: &[BodyField],
) -> String {
    let total = wire::HEADER_LEN + body_len + wire::TRAILER_LEN;
    let fields: Vec<String> = body
        .iter()
        .map(|(d, n)| format!("  {n:>4} B  {d}"))
        .collect();
    format!(
        "portpilot wire message {name}\n\
         wire_version: {}\n\
         kind: {}\n\
         schema_hash: 0x{hash:08x}\n\
         length: {total} bytes (header {}, body {body_len}, trailer {})\n\
         byte_order: little-endian; f32 is IEEE-754 binary32\n\
         header: magic \"PPLT\" [u8;4] | version u8 | kind u8 | reserved u16 = 0 | \
         schema_hash u32 | vessel_id u32 | seq u64 | stamp_ns u64\n\
         body:\n{}\n\
         trailer: CRC-32C (Castagnoli) u32 of bytes [0, {})\n\
         decoder: portpilot_protocol::wire::WireMessage::decode\n",
        wire::VERSION,
        kind as u8,
        wire::HEADER_LEN,
        wire::TRAILER_LEN,
        fields.join("\n"),
        total - wire::TRAILER_LEN,
    )
}

/// The four raw schemas: (topic, schema name, layout text, schema hash).
fn wire_schemas() -> Vec<(Topic, &'static str, String, u32)> {
    wire_bodies()
        .into_iter()
        .map(|(topic, name, kind, hash, len, body)| {
            (
                topic,
                name,
                wire_schema_text(name, kind, hash, len, &body),
                hash,
            )
        })
        .collect()
}

fn obstacle_kind_name(k: portpilot_sim::map::ObstacleKind) -> &'static str {
    use portpilot_sim::map::ObstacleKind as K;
    match k {
        K::Buoy => "buoy",
        K::Dolphin => "dolphin",
        K::MooredCraft => "moored craft",
        K::Workboat => "workboat",
        K::Other => "other",
    }
}

/// The vertices of an outline as `(x, y)` pairs.
fn xy(p: &[[f64; 2]]) -> impl Iterator<Item = (f64, f64)> + '_ {
    p.iter().map(|q| (q[0], q[1]))
}

impl MapGeometry {
    fn new(map: &Map, buoys: &[Circle]) -> Self {
        let tri = |pts: &[[f64; 2]]| {
            let mut t = Vec::new();
            foxglove::triangulate(pts, &mut t);
            t
        };
        Self {
            bounds: map.bounds().points.clone(),
            land: map
                .land()
                .iter()
                .map(|l| {
                    (
                        l.name.clone(),
                        l.polygon.points.clone(),
                        tri(&l.polygon.points),
                    )
                })
                .collect(),
            obstacles: map
                .obstacles()
                .iter()
                .map(|o| {
                    let t = match &o.shape {
                        Shape::Polygon(p) => tri(&p.points),
                        Shape::Circle(_) => Vec::new(),
                    };
                    (
                        o.name.clone(),
                        obstacle_kind_name(o.kind),
                        o.shape.clone(),
                        t,
                    )
                })
                .collect(),
            buoys: buoys.to_vec(),
            zones: map.zones().to_vec(),
            lanes: map
                .lanes()
                .iter()
                .map(|l| (l.name.clone(), l.points.clone()))
                .collect(),
        }
    }

    /// Writes the map's `foxglove.SceneUpdate`.
    fn write(&self, j: &mut Json<'_>, t: u64) {
        let world = (WORLD_FRAME, None);
        j.raw("{\"deletions\":[],\"entities\":[");
        // Bounds.
        entity_head(j, t, world, ("map/bounds", None), false, &[]);
        j.empty_arrays(&["arrows", "cubes", "spheres", "cylinders"]);
        j.raw(",\"lines\":[");
        foxglove::line(j, LineType::Loop, 2.0, BOUNDS, 0.0, xy(&self.bounds));
        j.raw("]");
        j.empty_arrays(&["triangles", "texts", "models"]);
        j.raw("}");
        // Land.
        for (k, (name, pts, tri)) in self.land.iter().enumerate() {
            j.raw(",");
            entity_head(
                j,
                t,
                world,
                ("map/land/", Some(k as u32)),
                false,
                &[("name", name)],
            );
            j.empty_arrays(&["arrows", "cubes", "spheres", "cylinders"]);
            j.raw(",\"lines\":[");
            foxglove::line(j, LineType::Loop, 2.0, LAND_EDGE, 0.05, xy(pts));
            j.raw("],\"triangles\":[");
            foxglove::triangles(j, LAND, 0.0, pts, tri);
            j.raw("]");
            j.empty_arrays(&["texts", "models"]);
            j.raw("}");
        }
        // Static obstacles.
        for (k, (name, kind, shape, tri)) in self.obstacles.iter().enumerate() {
            j.raw(",");
            entity_head(
                j,
                t,
                world,
                ("map/obstacle/", Some(k as u32)),
                false,
                &[("name", name), ("kind", kind)],
            );
            j.empty_arrays(&["arrows", "cubes", "spheres"]);
            match shape {
                Shape::Circle(c) => {
                    let col = if *kind == "buoy" { BUOY } else { OBSTACLE };
                    j.raw(",\"cylinders\":[");
                    foxglove::cylinder(j, c.x, c.y, c.radius, 1.5, col);
                    j.raw("]");
                    j.empty_arrays(&["lines", "triangles"]);
                }
                Shape::Polygon(p) => {
                    j.empty_arrays(&["cylinders"]);
                    j.raw(",\"lines\":[");
                    foxglove::line(j, LineType::Loop, 2.0, OBSTACLE, 0.3, xy(&p.points));
                    j.raw("],\"triangles\":[");
                    foxglove::triangles(j, OBSTACLE, 0.25, &p.points, tri);
                    j.raw("]");
                }
            }
            j.empty_arrays(&["texts", "models"]);
            j.raw("}");
        }
        // Buoys of this run.
        if !self.buoys.is_empty() {
            j.raw(",");
            entity_head(j, t, world, ("map/run_buoys", None), false, &[]);
            j.empty_arrays(&["arrows", "cubes", "spheres"]);
            j.raw(",\"cylinders\":[");
            for (k, b) in self.buoys.iter().enumerate() {
                if k > 0 {
                    j.raw(",");
                }
                foxglove::cylinder(j, b.x, b.y, b.radius, 1.5, BUOY);
            }
            j.raw("]");
            j.empty_arrays(&["lines", "triangles", "texts", "models"]);
            j.raw("}");
        }
        // Zones and lanes.
        for (k, zone) in self.zones.iter().enumerate() {
            let (name, pts, c) = (&zone.name, zone.to_polygon().points, zone.centre());
            j.raw(",");
            entity_head(
                j,
                t,
                world,
                ("map/zone/", Some(k as u32)),
                false,
                &[("name", name)],
            );
            j.empty_arrays(&["arrows", "cubes", "spheres", "cylinders"]);
            j.raw(",\"lines\":[");
            foxglove::line(j, LineType::Loop, 1.5, ZONE, 0.1, xy(&pts));
            j.raw("]");
            j.empty_arrays(&["triangles"]);
            j.raw(",\"texts\":[");
            foxglove::text(j, (c.0, c.1, 2.0), 12.0, ZONE, name, None);
            j.raw("]");
            j.empty_arrays(&["models"]);
            j.raw("}");
        }
        for (k, (name, pts)) in self.lanes.iter().enumerate() {
            j.raw(",");
            entity_head(
                j,
                t,
                world,
                ("map/lane/", Some(k as u32)),
                false,
                &[("name", name)],
            );
            j.empty_arrays(&["arrows", "cubes", "spheres", "cylinders"]);
            j.raw(",\"lines\":[");
            foxglove::line(j, LineType::Strip, 1.0, LANE, 0.1, xy(pts));
            j.raw("]");
            j.empty_arrays(&["triangles", "texts", "models"]);
            j.raw("}");
        }
        j.raw("]}");
    }
}

use foxglove::entity_head;

impl<W: Write> Recorder<W> {
    /// A recorder writing to `writer` (buffer it: the recorder issues many small writes).
    pub fn new(
        writer: W,
        info: &RecordingInfo<'_>,
        opts: RecordOptions,
    ) -> Result<Self, RecordError> {
        let options = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(format!("portpilot-hil/{}", env!("CARGO_PKG_VERSION")))
            // Chunks are closed by the recorder (with an OS flush), not by size here.
            .chunk_size(None)
            // Each chunk is built in memory and written whole: a crash never leaves a
            // chunk header pointing past the end of the file.
            .disable_seeking(true);
        let mut mcap = mcap::Writer::with_options(NoSeek::new(writer), options)?;

        let mut meta = BTreeMap::new();
        let o = info.map.origin();
        meta.insert("map".to_string(), info.map.name().to_string());
        meta.insert("origin_lat_deg".to_string(), format!("{}", o.lat_deg));
        meta.insert("origin_lon_deg".to_string(), format!("{}", o.lon_deg));
        meta.insert("wire_version".to_string(), wire::VERSION.to_string());
        meta.insert("log_time".to_string(), "simulation time, ns".to_string());
        let ids = |v: &[u32]| v.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
        meta.insert("vessels".to_string(), ids(info.vessels));
        meta.insert("targets".to_string(), ids(info.targets));
        for (k, v) in info.run {
            meta.insert((*k).to_string(), (*v).to_string());
        }
        mcap.write_metadata(&Metadata {
            name: RUN_METADATA.to_string(),
            metadata: meta,
        })?;

        let mut channels = Vec::new();
        let mut add = |mcap: &mut mcap::Writer<NoSeek<W>>,
                       schema: u16,
                       topic: String,
                       encoding: &str,
                       meta: &BTreeMap<String, String>|
         -> Result<usize, RecordError> {
            let id = mcap.add_channel(schema, &topic, encoding, meta)?;
            channels.push(Channel {
                id,
                topic,
                count: 0,
            });
            Ok(channels.len() - 1)
        };

        let mut fox = BTreeMap::new();
        for name in foxglove::SCHEMA_NAMES {
            let text = foxglove::schema_json(name).unwrap_or_default();
            fox.insert(name, mcap.add_schema(name, "jsonschema", text.as_bytes())?);
        }
        let fid = |n: &str| fox.get(n).copied().unwrap_or(0);
        let none = BTreeMap::new();

        let mut wire_ids = Vec::new();
        for (topic, name, text, hash) in wire_schemas() {
            let id = mcap.add_schema(name, WIRE_SCHEMA_ENCODING, text.as_bytes())?;
            wire_ids.push((topic, id, hash));
        }

        let mut usvs = Vec::with_capacity(info.vessels.len());
        for &v in info.vessels {
            let mut slot = [0usize; 4];
            for (k, &(topic, schema, hash)) in wire_ids.iter().enumerate() {
                let mut m = BTreeMap::new();
                m.insert("vessel".to_string(), v.to_string());
                m.insert("wire_version".to_string(), wire::VERSION.to_string());
                m.insert("schema_hash".to_string(), format!("0x{hash:08x}"));
                slot[k] = add(&mut mcap, schema, keys::key(v, topic), WIRE_ENCODING, &m)?;
            }
            let radar = add(
                &mut mcap,
                fid(foxglove::LASER_SCAN),
                format!("/{}/radar", vessel_frame(v)),
                "json",
                &none,
            )?;
            let fix = add(
                &mut mcap,
                fid(foxglove::LOCATION_FIX),
                format!("/{}/fix", vessel_frame(v)),
                "json",
                &none,
            )?;
            usvs.push(UsvChannels {
                id: v,
                sensors: slot[0],
                cmd: slot[1],
                status: slot[2],
                mission: slot[3],
                radar,
                fix,
                last: (Mode::Autonomous, Reasons::NONE),
            });
        }
        let mut targets = Vec::with_capacity(info.targets.len());
        for &t in info.targets {
            let fix = add(
                &mut mcap,
                fid(foxglove::LOCATION_FIX),
                format!("/{}/fix", target_frame(t)),
                "json",
                &none,
            )?;
            targets.push((t, fix));
        }
        let scene = fid(foxglove::SCENE_UPDATE);
        let ch_map = add(&mut mcap, scene, TOPIC_MAP.to_string(), "json", &none)?;
        let ch_vessels = add(&mut mcap, scene, TOPIC_VESSELS.to_string(), "json", &none)?;
        let ch_tracks = add(&mut mcap, scene, TOPIC_TRACKS.to_string(), "json", &none)?;
        let ch_tf = add(
            &mut mcap,
            fid(foxglove::FRAME_TRANSFORM),
            TOPIC_TF.to_string(),
            "json",
            &none,
        )?;
        let ch_log = add(
            &mut mcap,
            fid(foxglove::LOG),
            TOPIC_LOG.to_string(),
            "json",
            &none,
        )?;

        let cap = opts.trajectory_points;
        let trails = info
            .vessels
            .iter()
            .map(|&id| (VesselKind::Usv, id))
            .chain(info.targets.iter().map(|&id| (VesselKind::Target, id)))
            .map(|(kind, id)| Trail {
                kind,
                id,
                points: Vec::with_capacity(cap),
                head: 0,
                goal: None,
                route: None,
            })
            .collect();

        let mut r = Self {
            mcap,
            opts,
            channels,
            usvs,
            targets,
            ch_map,
            ch_vessels,
            ch_tracks,
            ch_tf,
            ch_log,
            trails,
            map: MapGeometry::new(info.map, info.buoys),
            origin: o,
            domain: info.domain,
            hull: (info.hull_length_m, info.hull_beam_m),
            buf: Vec::with_capacity(64 * 1024),
            text: String::with_capacity(256),
            pending: 0,
            scene_calls: 0,
            last_map_ns: info.start_ns,
            last_vessels_ns: None,
        };
        // Channel definitions reach the file before any message depends on them.
        r.flush()?;
        r.write_map(info.start_ns)?;
        Ok(r)
    }

    /// Writes one message on channel `ch`; closes the chunk when it is full.
    fn put(
        &mut self,
        ch: usize,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let Some(c) = self.channels.get_mut(ch) else {
            return Ok(());
        };
        let header = MessageHeader {
            channel_id: c.id,
            sequence: c.count as u32,
            log_time,
            publish_time,
        };
        c.count += 1;
        self.mcap.write_to_known_channel(&header, data)?;
        self.pending += data.len() + MESSAGE_OVERHEAD;
        if self.pending >= self.opts.chunk_bytes {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the JSON message in `self.buf` on channel `ch`.
    fn put_buf(&mut self, ch: usize, t: u64) -> Result<(), RecordError> {
        let buf = std::mem::take(&mut self.buf);
        let r = self.put(ch, t, t, &buf);
        self.buf = buf;
        r
    }

    fn usv(&self, vessel: u32) -> Result<usize, RecordError> {
        self.usvs
            .iter()
            .position(|u| u.id == vessel)
            .ok_or(RecordError::UnknownVessel(vessel))
    }

    /// Closes the current chunk and flushes the file to the operating system: every
    /// message recorded so far survives a crash of this process.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.mcap.flush()?;
        self.pending = 0;
        Ok(())
    }

    /// Records the wire bytes of a sensor frame sent to `vessel` at simulation time
    /// `t_ns`, and, when they decode, the frame's radar sectors as a
    /// `foxglove.LaserScan` on `/vessel_<id>/radar`. Bytes that do not decode (fault
    /// injection) are recorded raw all the same.
    pub fn record_sensor(
        &mut self,
        vessel: u32,
        t_ns: u64,
        wire_bytes: &[u8],
    ) -> Result<(), RecordError> {
        let k = self.usv(vessel)?;
        let (sensors, radar) = (self.usvs[k].sensors, self.usvs[k].radar);
        let stamp = wire::peek_header(wire_bytes).map_or(t_ns, |h| h.stamp_ns);
        self.put(sensors, t_ns, stamp, wire_bytes)?;
        if let Ok(frame) = SensorFrame::decode(wire_bytes) {
            self.buf.clear();
            write_laser_scan(&mut Json(&mut self.buf), t_ns, vessel, &frame);
            self.put_buf(radar, t_ns)?;
        }
        Ok(())
    }

    /// Records the wire bytes of a command from `vessel`'s autopilot. A change of mode
    /// or reasons (a shield override or failsafe starting, changing cause, or ending)
    /// is also written to `/log`.
    pub fn record_command(
        &mut self,
        vessel: u32,
        t_ns: u64,
        wire_bytes: &[u8],
    ) -> Result<(), RecordError> {
        let k = self.usv(vessel)?;
        let cmd_ch = self.usvs[k].cmd;
        let stamp = wire::peek_header(wire_bytes).map_or(t_ns, |h| h.stamp_ns);
        self.put(cmd_ch, t_ns, stamp, wire_bytes)?;
        let Ok(cmd) = Command::decode(wire_bytes) else {
            return Ok(());
        };
        let now = (cmd.mode, cmd.reasons);
        let before = self.usvs[k].last;
        if now == before {
            return Ok(());
        }
        self.usvs[k].last = now;
        let mut text = std::mem::take(&mut self.text);
        text.clear();
        let level = describe_transition(&mut text, vessel, before, now);
        let r = self.write_log(t_ns, level, "autopilot", Some(vessel), &text);
        self.text = text;
        r
    }

    /// Records the wire bytes of a status report from `vessel`'s autopilot.
    pub fn record_status(
        &mut self,
        vessel: u32,
        t_ns: u64,
        wire_bytes: &[u8],
    ) -> Result<(), RecordError> {
        let k = self.usv(vessel)?;
        let ch = self.usvs[k].status;
        let stamp = wire::peek_header(wire_bytes).map_or(t_ns, |h| h.stamp_ns);
        self.put(ch, t_ns, stamp, wire_bytes)
    }

    /// Records the wire bytes of a mission sent to `vessel` by the mission authority.
    pub fn record_mission(
        &mut self,
        vessel: u32,
        t_ns: u64,
        wire_bytes: &[u8],
    ) -> Result<(), RecordError> {
        let k = self.usv(vessel)?;
        let ch = self.usvs[k].mission;
        let stamp = wire::peek_header(wire_bytes).map_or(t_ns, |h| h.stamp_ns);
        self.put(ch, t_ns, stamp, wire_bytes)
    }

    /// Records a harness event (fault injected, episode end, ...) on `/log`.
    pub fn record_event(
        &mut self,
        t_ns: u64,
        level: LogLevel,
        source: &str,
        text: &str,
    ) -> Result<(), RecordError> {
        self.write_log(t_ns, level, source, None, text)
    }

    fn write_log(
        &mut self,
        t_ns: u64,
        level: LogLevel,
        source: &str,
        vessel: Option<u32>,
        text: &str,
    ) -> Result<(), RecordError> {
        self.buf.clear();
        let mut j = Json(&mut self.buf);
        j.raw("{\"timestamp\":");
        j.time(t_ns);
        j.raw(",\"level\":");
        j.int(level as u64);
        j.raw(",\"message\":");
        j.str(text);
        j.raw(",\"name\":");
        match vessel {
            Some(v) => {
                let _ = write!(j.0, "\"{source}/vessel_{v}\"");
            }
            None => j.str(source),
        }
        j.raw(",\"file\":\"\",\"line\":0}");
        self.put_buf(self.ch_log, t_ns)
    }

    /// Records the vessels' poses at `t_ns`: a transform and a location fix per vessel,
    /// trajectories every [`RecordOptions::trajectory_stride`] calls, hulls and domains
    /// and the map when their re-publication period has passed. Vessels the recording
    /// was not created for are skipped.
    pub fn record_scene(
        &mut self,
        t_ns: u64,
        vessels: &[VesselSnapshot],
    ) -> Result<(), RecordError> {
        let stride = u64::from(self.opts.trajectory_stride.max(1));
        let sample = self.scene_calls.is_multiple_of(stride);
        self.scene_calls += 1;
        for s in vessels {
            let (prefix, fix_ch) = match s.kind {
                VesselKind::Usv => (
                    "vessel_",
                    self.usvs.iter().find(|u| u.id == s.id).map(|u| u.fix),
                ),
                VesselKind::Target => (
                    "target_",
                    self.targets.iter().find(|t| t.0 == s.id).map(|t| t.1),
                ),
            };
            let Some(fix_ch) = fix_ch else {
                continue;
            };
            // Transform world -> vessel frame.
            self.buf.clear();
            let mut j = Json(&mut self.buf);
            j.raw("{\"timestamp\":");
            j.time(t_ns);
            j.raw(",\"parent_frame_id\":\"world\",\"child_frame_id\":");
            j.str_id(prefix, s.id);
            j.raw(",\"translation\":");
            j.xyz(s.x, s.y, 0.0);
            j.raw(",\"rotation\":");
            j.yaw_quaternion(s.heading);
            j.raw("}");
            self.put_buf(self.ch_tf, t_ns)?;
            // Location fix.
            let (lat, lon) = self.origin.to_lat_lon(s.x, s.y);
            self.buf.clear();
            let mut j = Json(&mut self.buf);
            j.raw("{\"timestamp\":");
            j.time(t_ns);
            j.raw(",\"frame_id\":");
            j.str_id(prefix, s.id);
            j.raw(",\"latitude\":");
            j.num(lat, 8);
            j.raw(",\"longitude\":");
            j.num(lon, 8);
            j.raw(
                ",\"altitude\":0,\"position_covariance\":[0,0,0,0,0,0,0,0,0],\
                 \"position_covariance_type\":0}",
            );
            self.put_buf(fix_ch, t_ns)?;
            if sample {
                let cap = self.opts.trajectory_points;
                if let Some(tr) = self
                    .trails
                    .iter_mut()
                    .find(|tr| tr.kind == s.kind && tr.id == s.id)
                {
                    tr.push((s.x, s.y), cap);
                    tr.goal = s.goal;
                    tr.route = s.route;
                }
            }
        }
        if sample {
            self.write_tracks(t_ns)?;
        }
        let vessels_due = self
            .last_vessels_ns
            .is_none_or(|last| t_ns.saturating_sub(last) >= self.opts.vessels_every_ns);
        if vessels_due {
            self.last_vessels_ns = Some(t_ns);
            self.write_vessels(t_ns)?;
        }
        if t_ns.saturating_sub(self.last_map_ns) >= self.opts.map_every_ns {
            self.write_map(t_ns)?;
        }
        Ok(())
    }

    fn write_map(&mut self, t_ns: u64) -> Result<(), RecordError> {
        self.last_map_ns = t_ns;
        self.buf.clear();
        self.map.write(&mut Json(&mut self.buf), t_ns);
        self.put_buf(self.ch_map, t_ns)
    }

    /// Hulls, labels and ship domains, frame-locked to each vessel's frame.
    fn write_vessels(&mut self, t_ns: u64) -> Result<(), RecordError> {
        self.buf.clear();
        let mut j = Json(&mut self.buf);
        let (len, beam) = self.hull;
        let d = self.domain;
        j.raw("{\"deletions\":[],\"entities\":[");
        for (k, tr) in self.trails.iter().enumerate() {
            if k > 0 {
                j.raw(",");
            }
            let (prefix, color, label) = match tr.kind {
                VesselKind::Usv => ("vessel_", USV, "USV "),
                VesselKind::Target => ("target_", TARGET, "target "),
            };
            entity_head(
                &mut j,
                t_ns,
                (prefix, Some(tr.id)),
                (prefix, Some(tr.id)),
                true,
                &[],
            );
            j.empty_arrays(&["arrows"]);
            j.raw(",\"cubes\":[");
            foxglove::cube(&mut j, (0.0, 0.0, 0.25), 0.0, [len, beam, 0.5], color);
            j.raw("]");
            j.empty_arrays(&["spheres", "cylinders"]);
            j.raw(",\"lines\":[");
            if tr.kind == VesselKind::Usv {
                foxglove::line(&mut j, LineType::Loop, 2.0, DOMAIN, 0.1, domain_outline(&d));
            }
            j.raw("]");
            j.empty_arrays(&["triangles"]);
            j.raw(",\"texts\":[");
            foxglove::text(&mut j, (0.0, 0.0, 3.0), 12.0, LABEL, label, Some(tr.id));
            j.raw("]");
            j.empty_arrays(&["models"]);
            j.raw("}");
        }
        j.raw("]}");
        self.put_buf(self.ch_vessels, t_ns)
    }

    /// Trajectories (and goals) in the world frame.
    fn write_tracks(&mut self, t_ns: u64) -> Result<(), RecordError> {
        self.buf.clear();
        let mut j = Json(&mut self.buf);
        j.raw("{\"deletions\":[],\"entities\":[");
        for (k, tr) in self.trails.iter().enumerate() {
            if k > 0 {
                j.raw(",");
            }
            let (prefix, color) = match tr.kind {
                VesselKind::Usv => ("track/vessel_", USV),
                VesselKind::Target => ("track/target_", TARGET),
            };
            entity_head(
                &mut j,
                t_ns,
                (WORLD_FRAME, None),
                (prefix, Some(tr.id)),
                false,
                &[],
            );
            j.empty_arrays(&["arrows", "cubes"]);
            j.raw(",\"spheres\":[");
            if let Some((gx, gy)) = tr.goal {
                foxglove::sphere(&mut j, (gx, gy, 0.5), 3.0, GOAL);
            }
            j.raw("]");
            j.empty_arrays(&["cylinders"]);
            j.raw(",\"lines\":[");
            if tr.points.len() >= 2 {
                foxglove::line_to(&mut j, LineType::Strip, 1.5, color, 0.2, tr.ordered(), 1);
            }
            if let Some(r) = &tr.route {
                // The route ahead: from the active leg's start through every point left.
                let ahead = std::iter::once(r.leg_start())
                    .chain(
                        r.waypoints()
                            .iter()
                            .copied()
                            .skip(r.legs_done())
                            .chain(std::iter::once(r.goal())),
                    )
                    .map(|w| (f64::from(w.x), f64::from(w.y)));
                if tr.points.len() >= 2 {
                    j.raw(",");
                }
                foxglove::line_to(&mut j, LineType::Strip, 1.0, ROUTE, 0.1, ahead, 1);
            }
            j.raw("]");
            j.empty_arrays(&["triangles", "texts", "models"]);
            j.raw("}");
        }
        j.raw("]}");
        self.put_buf(self.ch_tracks, t_ns)
    }

    /// Messages written so far per channel: `(topic, count)` in creation order.
    pub fn counts(&self) -> impl Iterator<Item = (&str, u64)> + '_ {
        self.channels.iter().map(|c| (c.topic.as_str(), c.count))
    }

    /// Writes the last chunk, the summary (indexes, statistics) and the footer, and
    /// flushes the file.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        let summary = self.mcap.finish()?;
        let channels = self
            .channels
            .iter()
            .map(|c| (c.topic.clone(), c.count))
            .collect();
        let chunks = summary.chunk_indexes.len() as u64;
        let messages = summary.stats.as_ref().map_or(0, |s| s.message_count);
        // `into_inner` consumes the writer; `self` has no `Drop`, so move it out.
        let Self { mcap, .. } = self;
        let mut inner = mcap.into_inner();
        let bytes = inner.stream_position()?;
        inner.get_mut().flush()?;
        Ok(RecordSummary {
            channels,
            messages,
            chunks,
            bytes,
        })
    }
}

/// Appends a description of a mode/reasons change to `out`; returns its log level.
fn describe_transition(
    out: &mut String,
    vessel: u32,
    before: (Mode, Reasons),
    now: (Mode, Reasons),
) -> LogLevel {
    use std::fmt::Write as _;
    let (mode, reasons) = now;
    let level = match mode {
        Mode::Autonomous => LogLevel::Info,
        Mode::ShieldOverride => LogLevel::Warning,
        Mode::Failsafe => LogLevel::Error,
    };
    let what = match (before.0, mode) {
        (Mode::Autonomous, Mode::Autonomous) => "autonomous",
        (_, Mode::Autonomous) => "back to autonomous",
        (Mode::ShieldOverride, Mode::ShieldOverride) | (Mode::Failsafe, Mode::Failsafe) => {
            "reasons changed"
        }
        (_, Mode::ShieldOverride) => "shield override",
        (_, Mode::Failsafe) => "failsafe",
    };
    let _ = write!(out, "vessel {vessel}: {what}");
    if !reasons.is_empty() {
        out.push(':');
        for (bit, name) in REASON_NAMES {
            if reasons.contains(bit) {
                out.push(' ');
                out.push_str(name);
            }
        }
    }
    let _ = write!(out, " (reasons 0x{:04x})", reasons.0);
    level
}

/// Names of the reason flags, in bit order.
const REASON_NAMES: [(Reasons, &str); 10] = [
    (Reasons::SHIELD_VESSEL, "shield_vessel"),
    (Reasons::SHIELD_LAND, "shield_land"),
    (Reasons::SHIELD_NO_SAFE, "shield_no_safe"),
    (Reasons::STALE_SENSORS, "stale_sensors"),
    (Reasons::SEQ_BACKWARDS, "seq_backwards"),
    (Reasons::SEQ_STUCK, "seq_stuck"),
    (Reasons::INVALID_FRAME, "invalid_frame"),
    (Reasons::CRC_FAILURE, "crc_failure"),
    (Reasons::POLICY_NON_FINITE, "policy_non_finite"),
    (Reasons::RECOVERING, "recovering"),
];

/// The ship-domain outline in the body frame (`x` forward, `y` to port): four
/// quarter-ellipses, [`DOMAIN_POINTS`] points.
fn domain_outline(d: &ShipDomain) -> impl Iterator<Item = (f64, f64)> + '_ {
    (0..DOMAIN_POINTS).map(move |k| {
        let a = k as f64 * core::f64::consts::TAU / DOMAIN_POINTS as f64;
        let (s, c) = a.sin_cos();
        let rx = f64::from(if c >= 0.0 { d.fore } else { d.aft });
        let ry = f64::from(if s >= 0.0 { d.port } else { d.starboard });
        (rx * c, ry * s)
    })
}

/// Writes a frame's radar as a `foxglove.LaserScan` in the vessel's frame.
///
/// LaserScan angles run counter-clockwise from the frame's `+x` (the bow); radar sector
/// `i` is centred `i` sector widths *clockwise* from the bow, so scan point `k` (angle
/// `k * width`) is sector `(S - k) % S`. Intensity is 1 for a return and 0 for "no
/// return" (a reading at the radar's maximum range).
fn write_laser_scan(j: &mut Json<'_>, t_ns: u64, vessel: u32, f: &SensorFrame) {
    let width = f64::from(portpilot_protocol::messages::RADAR_SECTOR_WIDTH);
    let max = portpilot_protocol::RADAR_MAX_RANGE_M;
    j.raw("{\"timestamp\":");
    j.time(t_ns);
    j.raw(",\"frame_id\":");
    j.str_id("vessel_", vessel);
    j.raw(",\"pose\":");
    j.identity_pose();
    j.raw(",\"start_angle\":0,\"end_angle\":");
    j.num((RADAR_SECTORS - 1) as f64 * width, 6);
    j.raw(",\"ranges\":[");
    let sector = |k: usize| f.radar[(RADAR_SECTORS - k) % RADAR_SECTORS];
    for k in 0..RADAR_SECTORS {
        if k > 0 {
            j.raw(",");
        }
        j.num(f64::from(sector(k)), 2);
    }
    j.raw("],\"intensities\":[");
    for k in 0..RADAR_SECTORS {
        if k > 0 {
            j.raw(",");
        }
        j.raw(if sector(k) < max { "1" } else { "0" });
    }
    j.raw("]}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_statements_add_up_to_the_protocol_body_lengths() {
        for (_, name, _, _, len, body) in wire_bodies() {
            let sum: usize = body.iter().map(|(_, n)| n).sum();
            assert_eq!(sum, len, "{name}: the layout statement is stale");
        }
    }

    #[test]
    fn the_domain_outline_touches_the_four_radii() {
        let d = ShipDomain::default();
        let pts: Vec<(f64, f64)> = domain_outline(&d).collect();
        let max = |f: &dyn Fn(&(f64, f64)) -> f64| pts.iter().map(f).fold(f64::MIN, f64::max);
        assert!((max(&|p| p.0) - f64::from(d.fore)).abs() < 1e-6);
        assert!((max(&|p| -p.0) - f64::from(d.aft)).abs() < 1e-6);
        assert!((max(&|p| p.1) - f64::from(d.port)).abs() < 1e-6);
        assert!((max(&|p| -p.1) - f64::from(d.starboard)).abs() < 1e-2);
    }
}
