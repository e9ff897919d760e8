//! Foxglove's JSON message types as the recorder writes them: the `jsonschema` text of
//! each schema used (field names as in Foxglove's published message definitions) and
//! allocation-free writers that append one message to a reused byte buffer.
//!
//! Invariant: every writer emits every field its schema lists (empty arrays included),
//! so Foxglove never meets a missing field, and never emits a non-JSON number (a
//! non-finite value is written as `null`; the simulator never produces one).

use std::io::Write as _;

/// Schema name of the 3D scene update.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of a transform between two frames.
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Schema name of a geodetic position fix.
pub const LOCATION_FIX: &str = "foxglove.LocationFix";
/// Schema name of a planar range scan.
pub const LASER_SCAN: &str = "foxglove.LaserScan";
/// Schema name of a log line.
pub const LOG: &str = "foxglove.Log";

/// Every Foxglove schema name the recorder writes.
pub const SCHEMA_NAMES: [&str; 5] = [SCENE_UPDATE, FRAME_TRANSFORM, LOCATION_FIX, LASER_SCAN, LOG];

// ---------------------------------------------------------------------------------------
// Schema text, assembled once when a recorder starts.
// ---------------------------------------------------------------------------------------

fn quote(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| String::from("\"\""))
}

fn object(title: &str, description: &str, props: &[(&str, String)]) -> String {
    let mut s = String::from("{");
    if !title.is_empty() {
        s += &format!("\"title\":{},", quote(title));
    }
    s += &format!(
        "\"description\":{},\"type\":\"object\",\"properties\":{{",
        quote(description)
    );
    for (i, (k, v)) in props.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s += &format!("{}:{v}", quote(k));
    }
    s += "}}";
    s
}

fn typed(ty: &str, description: &str) -> String {
    format!(
        "{{\"type\":\"{ty}\",\"description\":{}}}",
        quote(description)
    )
}

fn number(d: &str) -> String {
    typed("number", d)
}

fn string(d: &str) -> String {
    typed("string", d)
}

fn boolean(d: &str) -> String {
    typed("boolean", d)
}

fn uint(d: &str) -> String {
    format!(
        "{{\"type\":\"integer\",\"minimum\":0,\"description\":{}}}",
        quote(d)
    )
}

fn array(items: String, d: &str) -> String {
    format!(
        "{{\"type\":\"array\",\"items\":{items},\"description\":{}}}",
        quote(d)
    )
}

fn enumeration(title: &str, d: &str, values: &[(&str, u32)]) -> String {
    let one_of: Vec<String> = values
        .iter()
        .map(|(n, v)| format!("{{\"title\":{},\"const\":{v}}}", quote(n)))
        .collect();
    format!(
        "{{\"title\":{},\"description\":{},\"oneOf\":[{}]}}",
        quote(title),
        quote(d),
        one_of.join(",")
    )
}

fn time(d: &str) -> String {
    format!(
        "{{\"type\":\"object\",\"title\":\"time\",\"properties\":{{\"sec\":{{\"type\":\"integer\",\
         \"minimum\":0}},\"nsec\":{{\"type\":\"integer\",\"minimum\":0,\"maximum\":999999999}}}},\
         \"description\":{}}}",
        quote(d)
    )
}

fn duration(d: &str) -> String {
    format!(
        "{{\"type\":\"object\",\"title\":\"duration\",\"properties\":{{\"sec\":{{\"type\":\
         \"integer\"}},\"nsec\":{{\"type\":\"integer\",\"minimum\":0,\"maximum\":999999999}}}},\
         \"description\":{}}}",
        quote(d)
    )
}

fn vector3(d: &str) -> String {
    object(
        "foxglove.Vector3",
        d,
        &[
            ("x", number("x coordinate length")),
            ("y", number("y coordinate length")),
            ("z", number("z coordinate length")),
        ],
    )
}

fn point3(d: &str) -> String {
    object(
        "foxglove.Point3",
        d,
        &[
            ("x", number("x coordinate position")),
            ("y", number("y coordinate position")),
            ("z", number("z coordinate position")),
        ],
    )
}

fn quaternion(d: &str) -> String {
    object(
        "foxglove.Quaternion",
        d,
        &[
            ("x", number("x value")),
            ("y", number("y value")),
            ("z", number("z value")),
            ("w", number("w value")),
        ],
    )
}

fn pose(d: &str) -> String {
    object(
        "foxglove.Pose",
        d,
        &[
            ("position", vector3("Point denoting position in 3D space")),
            (
                "orientation",
                quaternion("Quaternion denoting orientation in 3D space"),
            ),
        ],
    )
}

fn color(d: &str) -> String {
    object(
        "foxglove.Color",
        d,
        &[
            ("r", number("Red value between 0 and 1")),
            ("g", number("Green value between 0 and 1")),
            ("b", number("Blue value between 0 and 1")),
            ("a", number("Alpha value between 0 and 1")),
        ],
    )
}

fn scene_entity() -> String {
    let arrow = object(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        &[
            ("pose", pose("Position of the arrow's tail and orientation")),
            ("shaft_length", number("Length of the arrow shaft")),
            ("shaft_diameter", number("Diameter of the arrow shaft")),
            ("head_length", number("Length of the arrow head")),
            ("head_diameter", number("Diameter of the arrow head")),
            ("color", color("Color of the arrow")),
        ],
    );
    let cube = object(
        "foxglove.CubePrimitive",
        "A primitive representing a cube or rectangular prism",
        &[
            (
                "pose",
                pose("Position of the center of the cube and its orientation"),
            ),
            ("size", vector3("Size of the cube along each axis")),
            ("color", color("Color of the cube")),
        ],
    );
    let sphere = object(
        "foxglove.SpherePrimitive",
        "A primitive representing a sphere or ellipsoid",
        &[
            (
                "pose",
                pose("Position of the center of the sphere and its orientation"),
            ),
            (
                "size",
                vector3("Size (diameter) of the sphere along each axis"),
            ),
            ("color", color("Color of the sphere")),
        ],
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        &[
            (
                "pose",
                pose("Position of the center of the cylinder and its orientation"),
            ),
            ("size", vector3("Size of the cylinder's bounding box")),
            (
                "bottom_scale",
                number("0-1, ratio of the bottom diameter to size.x/size.y"),
            ),
            (
                "top_scale",
                number("0-1, ratio of the top diameter to size.x/size.y"),
            ),
            ("color", color("Color of the cylinder")),
        ],
    );
    let line = object(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        &[
            (
                "type",
                enumeration(
                    "foxglove.LineType",
                    "Drawing primitive to use for lines",
                    &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
                ),
            ),
            ("pose", pose("Origin of lines relative to reference frame")),
            ("thickness", number("Line thickness")),
            (
                "scale_invariant",
                boolean("Whether thickness is in screen pixels (true) or world units (false)"),
            ),
            ("points", array(point3("A point"), "Points along the line")),
            ("color", color("Solid color for the whole line")),
            ("colors", array(color("A color"), "Per-point colors")),
            (
                "indices",
                array(uint("Index"), "Indices into points and colors"),
            ),
        ],
    );
    let triangles = object(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        &[
            (
                "pose",
                pose("Origin of triangles relative to reference frame"),
            ),
            (
                "points",
                array(point3("A vertex"), "Vertices, three per triangle"),
            ),
            ("color", color("Solid color for the whole shape")),
            ("colors", array(color("A color"), "Per-vertex colors")),
            (
                "indices",
                array(uint("Index"), "Indices into points and colors"),
            ),
        ],
    );
    let text = object(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        &[
            (
                "pose",
                pose("Position of the center of the text box and its orientation"),
            ),
            (
                "billboard",
                boolean("Whether the text always faces the camera"),
            ),
            (
                "font_size",
                number("Font size (height of one line of text)"),
            ),
            (
                "scale_invariant",
                boolean("Whether font_size is in screen pixels"),
            ),
            ("color", color("Color of the text")),
            ("text", string("Text")),
        ],
    );
    let model = object(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        &[
            ("pose", pose("Origin of model relative to reference frame")),
            (
                "scale",
                vector3("Scale factor to apply to the model along each axis"),
            ),
            ("color", color("Solid color to use for the whole model")),
            (
                "override_color",
                boolean("Whether to use the color instead of the model's"),
            ),
            ("url", string("URL pointing to model file")),
            ("media_type", string("Model type as a MIME type")),
            (
                "data",
                format!(
                    "{{\"type\":\"string\",\"contentEncoding\":\"base64\",\"description\":{}}}",
                    quote("Embedded model data")
                ),
            ),
        ],
    );
    let kv = object(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        &[("key", string("Key")), ("value", string("Value"))],
    );
    object(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene",
        &[
            ("timestamp", time("Timestamp of the entity")),
            ("frame_id", string("Frame of reference")),
            ("id", string("Identifier for the entity")),
            (
                "lifetime",
                duration("Time after which the entity is removed; zero: never"),
            ),
            (
                "frame_locked",
                boolean("Whether the entity follows its frame as it moves"),
            ),
            ("metadata", array(kv, "Additional user-provided metadata")),
            ("arrows", array(arrow, "Arrow primitives")),
            ("cubes", array(cube, "Cube primitives")),
            ("spheres", array(sphere, "Sphere primitives")),
            ("cylinders", array(cylinder, "Cylinder primitives")),
            ("lines", array(line, "Line primitives")),
            ("triangles", array(triangles, "Triangle list primitives")),
            ("texts", array(text, "Text primitives")),
            ("models", array(model, "Model primitives")),
        ],
    )
}

/// The `jsonschema` text of a Foxglove schema this module writes, by schema name.
pub fn schema_json(name: &str) -> Option<String> {
    let s = match name {
        SCENE_UPDATE => {
            let deletion = object(
                "foxglove.SceneEntityDeletion",
                "Command to remove previously published entities",
                &[
                    (
                        "timestamp",
                        time("Only matching entities earlier than this are deleted"),
                    ),
                    (
                        "type",
                        enumeration(
                            "foxglove.SceneEntityDeletionType",
                            "Type of deletion action to perform",
                            &[("MATCHING_ID", 0), ("ALL", 1)],
                        ),
                    ),
                    (
                        "id",
                        string("Identifier which must match if type is MATCHING_ID"),
                    ),
                ],
            );
            object(
                SCENE_UPDATE,
                "An update to the entities displayed in a 3D scene",
                &[
                    ("deletions", array(deletion, "Scene entities to delete")),
                    (
                        "entities",
                        array(scene_entity(), "Scene entities to add or replace"),
                    ),
                ],
            )
        }
        FRAME_TRANSFORM => object(
            FRAME_TRANSFORM,
            "A transform between two reference frames in 3D space",
            &[
                ("timestamp", time("Timestamp of transform")),
                ("parent_frame_id", string("Name of the parent frame")),
                ("child_frame_id", string("Name of the child frame")),
                (
                    "translation",
                    vector3("Translation component of the transform"),
                ),
                (
                    "rotation",
                    quaternion("Rotation component of the transform"),
                ),
            ],
        ),
        LOCATION_FIX => object(
            LOCATION_FIX,
            "A navigation satellite fix for any Global Navigation Satellite System",
            &[
                ("timestamp", time("Timestamp of the message")),
                ("frame_id", string("Frame for the sensor")),
                ("latitude", number("Latitude in degrees")),
                ("longitude", number("Longitude in degrees")),
                ("altitude", number("Altitude in meters")),
                (
                    "position_covariance",
                    format!(
                        "{{\"type\":\"array\",\"items\":{{\"type\":\"number\"}},\"minItems\":9,\
                         \"maxItems\":9,\"description\":{}}}",
                        quote("Position covariance (m^2), ENU, row-major")
                    ),
                ),
                (
                    "position_covariance_type",
                    enumeration(
                        "foxglove.PositionCovarianceType",
                        "Type of the position covariance",
                        &[
                            ("UNKNOWN", 0),
                            ("APPROXIMATED", 1),
                            ("DIAGONAL_KNOWN", 2),
                            ("KNOWN", 3),
                        ],
                    ),
                ),
            ],
        ),
        LASER_SCAN => object(
            LASER_SCAN,
            "A single scan from a planar laser range-finder",
            &[
                ("timestamp", time("Timestamp of scan")),
                ("frame_id", string("Frame of reference")),
                (
                    "pose",
                    pose("Origin of scan relative to frame of reference"),
                ),
                ("start_angle", number("Bearing of first point, in radians")),
                ("end_angle", number("Bearing of last point, in radians")),
                (
                    "ranges",
                    array(typed("number", "Range"), "Distance of detections in meters"),
                ),
                (
                    "intensities",
                    array(typed("number", "Intensity"), "Intensity of detections"),
                ),
            ],
        ),
        LOG => object(
            LOG,
            "A log message",
            &[
                ("timestamp", time("Timestamp of log message")),
                (
                    "level",
                    enumeration(
                        "foxglove.LogLevel",
                        "Log level",
                        &[
                            ("UNKNOWN", 0),
                            ("DEBUG", 1),
                            ("INFO", 2),
                            ("WARNING", 3),
                            ("ERROR", 4),
                            ("FATAL", 5),
                        ],
                    ),
                ),
                ("message", string("Log message")),
                ("name", string("Process or node name")),
                ("file", string("Filename")),
                ("line", uint("Line number in the file")),
            ],
        ),
        _ => return None,
    };
    Some(s)
}

// ---------------------------------------------------------------------------------------
// Message writers.
// ---------------------------------------------------------------------------------------

/// An RGBA colour, components in `[0, 1]`.
pub type Rgba = [f32; 4];

/// Appends JSON to a reused buffer. Writes into a `Vec` cannot fail, so results of the
/// underlying `write!` are discarded.
pub struct Json<'a>(pub &'a mut Vec<u8>);

impl Json<'_> {
    /// Appends raw JSON text.
    #[inline]
    pub fn raw(&mut self, s: &str) {
        self.0.extend_from_slice(s.as_bytes());
    }

    /// Appends `"key":` (keys are ASCII identifiers that need no escaping).
    #[inline]
    pub fn key(&mut self, k: &str) {
        self.0.push(b'"');
        self.0.extend_from_slice(k.as_bytes());
        self.0.extend_from_slice(b"\":");
    }

    /// Appends a number with `decimals` digits after the point (`null` if not finite).
    #[inline]
    pub fn num(&mut self, v: f64, decimals: usize) {
        if v.is_finite() {
            let _ = write!(self.0, "{v:.decimals$}");
        } else {
            self.raw("null");
        }
    }

    /// Appends an unsigned integer.
    #[inline]
    pub fn int(&mut self, v: u64) {
        let _ = write!(self.0, "{v}");
    }

    /// Appends a JSON string, escaped.
    #[inline]
    pub fn str(&mut self, s: &str) {
        if serde_json::to_writer(&mut *self.0, s).is_err() {
            self.raw("\"\"");
        }
    }

    /// Appends a string made of a prefix and a decimal number, e.g. `"vessel_3"`.
    #[inline]
    pub fn str_id(&mut self, prefix: &str, id: u32) {
        let _ = write!(self.0, "\"{prefix}{id}\"");
    }

    /// Appends `{"sec":..,"nsec":..}` for a time in ns.
    #[inline]
    pub fn time(&mut self, t_ns: u64) {
        let _ = write!(
            self.0,
            "{{\"sec\":{},\"nsec\":{}}}",
            t_ns / 1_000_000_000,
            t_ns % 1_000_000_000
        );
    }

    /// Appends a position `{"x":..,"y":..,"z":..}` (centimetres resolution).
    #[inline]
    pub fn xyz(&mut self, x: f64, y: f64, z: f64) {
        self.xyz_to(x, y, z, 2);
    }

    /// Appends a position with `decimals` digits after the point.
    #[inline]
    pub fn xyz_to(&mut self, x: f64, y: f64, z: f64, decimals: usize) {
        self.raw("{\"x\":");
        self.num(x, decimals);
        self.raw(",\"y\":");
        self.num(y, decimals);
        self.raw(",\"z\":");
        self.num(z, decimals);
        self.raw("}");
    }

    /// Appends the quaternion of a rotation by `yaw` rad about `+z`.
    #[inline]
    pub fn yaw_quaternion(&mut self, yaw: f64) {
        let (s, c) = (0.5 * yaw).sin_cos();
        self.raw("{\"x\":0,\"y\":0,\"z\":");
        self.num(s, 6);
        self.raw(",\"w\":");
        self.num(c, 6);
        self.raw("}");
    }

    /// Appends a pose: position and a yaw rotation.
    #[inline]
    pub fn pose(&mut self, x: f64, y: f64, z: f64, yaw: f64) {
        self.raw("{\"position\":");
        self.xyz(x, y, z);
        self.raw(",\"orientation\":");
        self.yaw_quaternion(yaw);
        self.raw("}");
    }

    /// Appends the identity pose.
    #[inline]
    pub fn identity_pose(&mut self) {
        self.raw(
            "{\"position\":{\"x\":0,\"y\":0,\"z\":0},\"orientation\":{\"x\":0,\"y\":0,\"z\":0,\"w\":1}}",
        );
    }

    /// Appends a colour.
    #[inline]
    pub fn color(&mut self, c: Rgba) {
        let _ = write!(
            self.0,
            "{{\"r\":{:.3},\"g\":{:.3},\"b\":{:.3},\"a\":{:.3}}}",
            c[0], c[1], c[2], c[3]
        );
    }

    /// Appends `"name":[]` for each name, comma-separated, with a leading comma.
    #[inline]
    pub fn empty_arrays(&mut self, names: &[&str]) {
        for n in names {
            self.raw(",");
            self.key(n);
            self.raw("[]");
        }
    }
}

/// Line drawing modes of a `foxglove.LinePrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum LineType {
    /// Connected segments 0-1, 1-2, ...
    Strip = 0,
    /// Closed polygon.
    Loop = 1,
}

/// Starts a `foxglove.SceneEntity` (timestamp through metadata); the caller then writes
/// the eight primitive arrays in schema order and closes the object.
pub fn entity_head(
    j: &mut Json<'_>,
    t_ns: u64,
    frame: (&str, Option<u32>),
    id: (&str, Option<u32>),
    frame_locked: bool,
    metadata: &[(&str, &str)],
) {
    j.raw("{\"timestamp\":");
    j.time(t_ns);
    j.raw(",\"frame_id\":");
    match frame.1 {
        Some(n) => j.str_id(frame.0, n),
        None => j.str(frame.0),
    }
    j.raw(",\"id\":");
    match id.1 {
        Some(n) => j.str_id(id.0, n),
        None => j.str(id.0),
    }
    j.raw(",\"lifetime\":{\"sec\":0,\"nsec\":0},\"frame_locked\":");
    j.raw(if frame_locked { "true" } else { "false" });
    j.raw(",\"metadata\":[");
    for (i, (k, v)) in metadata.iter().enumerate() {
        if i > 0 {
            j.raw(",");
        }
        j.raw("{\"key\":");
        j.str(k);
        j.raw(",\"value\":");
        j.str(v);
        j.raw("}");
    }
    j.raw("]");
}

/// Appends a `foxglove.LinePrimitive` in its frame (identity pose) at height `z`, with
/// centimetre coordinates.
pub fn line(
    j: &mut Json<'_>,
    kind: LineType,
    thickness_px: f64,
    color: Rgba,
    z: f64,
    points: impl Iterator<Item = (f64, f64)>,
) {
    line_to(j, kind, thickness_px, color, z, points, 2);
}

/// [`line`] with `decimals` digits of coordinates (1: decimetres, for long trajectories).
pub fn line_to(
    j: &mut Json<'_>,
    kind: LineType,
    thickness_px: f64,
    color: Rgba,
    z: f64,
    points: impl Iterator<Item = (f64, f64)>,
    decimals: usize,
) {
    let _ = write!(j.0, "{{\"type\":{},\"pose\":", kind as u8);
    j.identity_pose();
    j.raw(",\"thickness\":");
    j.num(thickness_px, 1);
    j.raw(",\"scale_invariant\":true,\"points\":[");
    for (i, (x, y)) in points.enumerate() {
        if i > 0 {
            j.raw(",");
        }
        j.xyz_to(x, y, z, decimals);
    }
    j.raw("],\"color\":");
    j.color(color);
    j.raw(",\"colors\":[],\"indices\":[]}");
}

/// Appends a `foxglove.TriangleListPrimitive`: `points` at height `z`, indexed by
/// `indices` (three per triangle).
pub fn triangles(j: &mut Json<'_>, color: Rgba, z: f64, points: &[[f64; 2]], indices: &[u32]) {
    j.raw("{\"pose\":");
    j.identity_pose();
    j.raw(",\"points\":[");
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            j.raw(",");
        }
        j.xyz(p[0], p[1], z);
    }
    j.raw("],\"color\":");
    j.color(color);
    j.raw(",\"colors\":[],\"indices\":[");
    for (i, k) in indices.iter().enumerate() {
        if i > 0 {
            j.raw(",");
        }
        j.int(u64::from(*k));
    }
    j.raw("]}");
}

/// Appends a `foxglove.CubePrimitive` centred at `(x, y, z)`, turned by `yaw`.
pub fn cube(j: &mut Json<'_>, (x, y, z): (f64, f64, f64), yaw: f64, size: [f64; 3], c: Rgba) {
    j.raw("{\"pose\":");
    j.pose(x, y, z, yaw);
    j.raw(",\"size\":");
    j.xyz(size[0], size[1], size[2]);
    j.raw(",\"color\":");
    j.color(c);
    j.raw("}");
}

/// Appends a vertical `foxglove.CylinderPrimitive` of radius `r` and height `h` standing
/// on `z = 0`.
pub fn cylinder(j: &mut Json<'_>, x: f64, y: f64, r: f64, h: f64, c: Rgba) {
    j.raw("{\"pose\":");
    j.pose(x, y, 0.5 * h, 0.0);
    j.raw(",\"size\":");
    j.xyz(2.0 * r, 2.0 * r, h);
    j.raw(",\"bottom_scale\":1,\"top_scale\":1,\"color\":");
    j.color(c);
    j.raw("}");
}

/// Appends a `foxglove.SpherePrimitive` of diameter `d`.
pub fn sphere(j: &mut Json<'_>, (x, y, z): (f64, f64, f64), d: f64, c: Rgba) {
    j.raw("{\"pose\":");
    j.pose(x, y, z, 0.0);
    j.raw(",\"size\":");
    j.xyz(d, d, d);
    j.raw(",\"color\":");
    j.color(c);
    j.raw("}");
}

/// Appends a camera-facing `foxglove.TextPrimitive` of `px` pixels: `s`, or, with an
/// id, `s` (plain ASCII) followed by the id.
pub fn text(
    j: &mut Json<'_>,
    (x, y, z): (f64, f64, f64),
    px: f64,
    c: Rgba,
    s: &str,
    id: Option<u32>,
) {
    j.raw("{\"pose\":");
    j.pose(x, y, z, 0.0);
    j.raw(",\"billboard\":true,\"font_size\":");
    j.num(px, 1);
    j.raw(",\"scale_invariant\":true,\"color\":");
    j.color(c);
    j.raw(",\"text\":");
    match id {
        Some(n) => j.str_id(s, n),
        None => j.str(s),
    }
    j.raw("}");
}

/// Triangulates a simple polygon by ear clipping: index triples into `points`, in
/// counter-clockwise order. Returns fewer triangles than `n - 2` only for degenerate
/// (self-touching or collinear) outlines, whose remainder is left unfilled.
pub fn triangulate(points: &[[f64; 2]], out: &mut Vec<u32>) {
    out.clear();
    let n = points.len();
    if n < 3 {
        return;
    }
    let area: f64 = (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    let mut ring: Vec<usize> = if area >= 0.0 {
        (0..n).collect()
    } else {
        (0..n).rev().collect()
    };
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut guard = 0usize;
    let mut i = 0usize;
    while ring.len() > 3 && guard < ring.len() {
        let m = ring.len();
        let (ia, ib, ic) = (ring[(i + m - 1) % m], ring[i % m], ring[(i + 1) % m]);
        let (a, b, c) = (points[ia], points[ib], points[ic]);
        let convex = cross(a, b, c) > 0.0;
        let empty = convex
            && ring.iter().all(|&k| {
                if k == ia || k == ib || k == ic {
                    return true;
                }
                let p = points[k];
                !(cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0)
            });
        if empty {
            out.extend([ia as u32, ib as u32, ic as u32]);
            ring.remove(i % m);
            guard = 0;
            i %= ring.len();
        } else {
            guard += 1;
            i = (i + 1) % m;
        }
    }
    if ring.len() == 3 {
        out.extend(ring.iter().map(|&k| k as u32));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_with_their_title() {
        for name in SCHEMA_NAMES {
            let text = schema_json(name).expect("known schema");
            let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
            assert_eq!(v["title"], name);
            assert_eq!(v["type"], "object");
        }
        assert!(schema_json("foxglove.Nope").is_none());
    }

    #[test]
    fn an_l_shaped_polygon_gets_n_minus_2_triangles() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        let mut tri = Vec::new();
        triangulate(&pts, &mut tri);
        assert_eq!(tri.len(), 3 * 4);
        // Triangle areas add up to the polygon's (3 m²).
        let area: f64 = tri
            .chunks(3)
            .map(|t| {
                let (a, b, c) = (pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]);
                0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-12, "{area}");
    }

    #[test]
    fn non_finite_numbers_are_null_and_strings_are_escaped() {
        let mut buf = Vec::new();
        let mut j = Json(&mut buf);
        j.raw("[");
        j.num(f64::NAN, 2);
        j.raw(",");
        j.str("a \"quoted\"\nline");
        j.raw("]");
        let v: serde_json::Value = serde_json::from_slice(&buf).expect("valid JSON");
        assert!(v[0].is_null());
        assert_eq!(v[1], "a \"quoted\"\nline");
    }
}
