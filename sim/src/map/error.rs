//! [`MapError`]: why a map was rejected, naming the TOML position or the map element.
//!
//! Elements are named as `<list>[<index>] "<name>"` (for example
//! `land[2] "Pier 400"`), so an author can find the offending table in the file.

use core::fmt;

/// Why a map could not be loaded. Every variant names where the problem is.
#[derive(Debug, Clone, PartialEq)]
pub enum MapError {
    /// The TOML text is malformed, has an unknown key, lacks a required key, or has a
    /// value of the wrong type.
    Parse {
        /// 1-based line of the offending text (0 when the parser gave no position).
        line: usize,
        /// 1-based column (in characters) of the offending text.
        column: usize,
        /// The key involved, when it can be told.
        key: Option<String>,
        /// The parser's description.
        message: String,
    },
    /// `name` is not one of [`BUILTIN_NAMES`](super::BUILTIN_NAMES) or a file stem.
    UnknownBuiltin {
        /// The name asked for.
        name: String,
    },
    /// The origin is not a valid latitude/longitude.
    BadOrigin {
        /// Latitude given, degrees.
        lat_deg: f64,
        /// Longitude given, degrees.
        lon_deg: f64,
    },
    /// A polygon (or lane) has too few vertices.
    TooFewVertices {
        /// The element.
        element: String,
        /// Vertices given.
        count: usize,
        /// Vertices needed.
        min: usize,
    },
    /// A coordinate or size is NaN or infinite.
    NonFinite {
        /// The element.
        element: String,
    },
    /// Two consecutive vertices coincide.
    RepeatedVertex {
        /// The element.
        element: String,
        /// Index of the second of the two equal vertices.
        index: usize,
    },
    /// A polygon's area is (numerically) zero: all vertices on one line.
    ZeroArea {
        /// The element.
        element: String,
    },
    /// Two edges of a polygon touch or cross (edge `i` runs from vertex `i` to `i + 1`).
    SelfIntersecting {
        /// The element.
        element: String,
        /// First edge index.
        edge_a: usize,
        /// Second edge index.
        edge_b: usize,
    },
    /// A circle radius is not positive.
    BadRadius {
        /// The element.
        element: String,
        /// The radius given, m.
        radius: f64,
    },
    /// A rectangle size or row count is not positive.
    BadSize {
        /// The element.
        element: String,
        /// Which quantity (`length`, `width`, `count`).
        what: &'static str,
    },
    /// An obstacle or zone gives none or more than one of its shape keys.
    Shape {
        /// The element.
        element: String,
        /// The keys it may use (exactly one of them).
        expected: &'static str,
        /// How many of them were given.
        given: usize,
    },
    /// An obstacle, zone or lane is not entirely inside `bounds`.
    OutsideBounds {
        /// The element.
        element: String,
    },
    /// An obstacle, zone or lane overlaps a land polygon.
    OverlapsLand {
        /// The element.
        element: String,
        /// The land polygon it overlaps.
        land: String,
    },
    /// Two zones (or two lanes) share a name.
    DuplicateName {
        /// The element that repeats the name.
        element: String,
    },
    /// A route refers to a zone that does not exist.
    UnknownZone {
        /// The route.
        element: String,
        /// The zone name it refers to.
        zone: String,
    },
    /// A coordinate or size lies beyond the extent a map may have
    /// ([`MAX_COORD_M`](super::MAX_COORD_M) from the origin).
    OutOfExtent {
        /// The element.
        element: String,
        /// The largest absolute coordinate or size given, m.
        value_m: f64,
        /// The limit, m.
        limit_m: f64,
    },
    /// An element asks for more parts than a map may hold.
    TooMany {
        /// The element.
        element: String,
        /// Which quantity (`count`).
        what: &'static str,
        /// How many were asked for.
        given: u64,
        /// The most accepted.
        max: u64,
    },
    /// The map's query grid would need more cells than [`MAX_GRID_CELLS`](super::MAX_GRID_CELLS).
    GridTooLarge {
        /// Width of the area the grid covers, m.
        width_m: f64,
        /// Height of the area the grid covers, m.
        height_m: f64,
        /// Cells it would need (saturated at `u64::MAX`).
        cells: u64,
        /// The most cells accepted.
        max_cells: u64,
    },
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapError::Parse {
                line,
                column,
                key,
                message,
            } => {
                write!(f, "map TOML error at line {line}, column {column}")?;
                if let Some(k) = key {
                    write!(f, " (key `{k}`)")?;
                }
                write!(f, ": {message}")
            }
            MapError::UnknownBuiltin { name } => write!(
                f,
                "no built-in map named {name:?} (known: {})",
                super::BUILTIN_NAMES.join(", ")
            ),
            MapError::BadOrigin { lat_deg, lon_deg } => write!(
                f,
                "origin ({lat_deg}, {lon_deg}) is not a latitude in [-90, 90] and longitude in [-180, 180]"
            ),
            MapError::TooFewVertices {
                element,
                count,
                min,
            } => write!(
                f,
                "{element}: {count} vertices given, at least {min} needed"
            ),
            MapError::NonFinite { element } => {
                write!(f, "{element}: a coordinate or size is not finite")
            }
            MapError::RepeatedVertex { element, index } => {
                write!(f, "{element}: vertex {index} repeats the vertex before it")
            }
            MapError::ZeroArea { element } => write!(f, "{element}: polygon has zero area"),
            MapError::SelfIntersecting {
                element,
                edge_a,
                edge_b,
            } => write!(
                f,
                "{element}: polygon is self-intersecting (edges {edge_a} and {edge_b} meet)"
            ),
            MapError::BadRadius { element, radius } => {
                write!(f, "{element}: radius {radius} m is not positive")
            }
            MapError::BadSize { element, what } => write!(f, "{element}: {what} is not positive"),
            MapError::Shape {
                element,
                expected,
                given,
            } => write!(
                f,
                "{element}: exactly one of {expected} is needed, {given} given"
            ),
            MapError::OutsideBounds { element } => {
                write!(f, "{element}: not entirely inside the map bounds")
            }
            MapError::OverlapsLand { element, land } => write!(f, "{element}: overlaps {land}"),
            MapError::DuplicateName { element } => {
                write!(f, "{element}: name already used")
            }
            MapError::UnknownZone { element, zone } => {
                write!(f, "{element}: no zone named {zone:?}")
            }
            MapError::OutOfExtent {
                element,
                value_m,
                limit_m,
            } => write!(
                f,
                "{element}: coordinate or size {value_m} m is outside the accepted range [-{limit_m}, {limit_m}] m"
            ),
            MapError::TooMany {
                element,
                what,
                given,
                max,
            } => write!(
                f,
                "{element}: {what} {given} is outside the accepted range [1, {max}]"
            ),
            MapError::GridTooLarge {
                width_m,
                height_m,
                cells,
                max_cells,
            } => write!(
                f,
                "map extent {width_m:.0} m x {height_m:.0} m needs {cells} grid cells, more than the {max_cells} accepted"
            ),
        }
    }
}

impl std::error::Error for MapError {}

/// 1-based `(line, column)` of a byte offset; the column counts characters.
pub(crate) fn line_col(src: &str, byte: usize) -> (usize, usize) {
    let byte = byte.min(src.len());
    let mut b = byte;
    while !src.is_char_boundary(b) {
        b -= 1;
    }
    let before = &src[..b];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The key a TOML error is about: named in the message (unknown or missing field), or
/// else the key written before the `=` that precedes the error position on its line.
fn key_of(src: &str, span_start: Option<usize>, message: &str) -> Option<String> {
    for pat in [
        "unknown field `",
        "missing field `",
        "duplicate key `",
        "duplicate field `",
    ] {
        if let Some(i) = message.find(pat) {
            let rest = &message[i + pat.len()..];
            if let Some(j) = rest.find('`') {
                return Some(rest[..j].to_string());
            }
        }
    }
    let start = span_start?.min(src.len());
    let line_start = src[..start].rfind('\n').map_or(0, |i| i + 1);
    let head = &src[line_start..start];
    let eq = head.rfind('=')?;
    let key = head[..eq]
        .trim_end()
        .rsplit(|c: char| c == '{' || c == ',' || c.is_whitespace())
        .next()?
        .trim_matches('"');
    (!key.is_empty()).then(|| key.to_string())
}

impl MapError {
    /// Converts a TOML deserialisation error, locating it in `src`.
    pub(crate) fn from_toml(src: &str, e: &toml::de::Error) -> MapError {
        let span = e.span();
        let (line, column) = span.as_ref().map_or((0, 0), |s| line_col(src, s.start));
        let message = e.message().trim().to_string();
        MapError::Parse {
            line,
            column,
            key: key_of(src, span.map(|s| s.start), &message),
            message,
        }
    }
}

/// Names a map element for error messages: `list[index] "name"`.
pub(crate) fn element(list: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(n) => format!("{list}[{index}] {n:?}"),
        None => format!("{list}[{index}]"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_lines_and_characters() {
        let s = "a = 1\nbé = 2\n";
        assert_eq!(line_col(s, 0), (1, 1));
        assert_eq!(line_col(s, 6), (2, 1));
        // 'é' is two bytes: the '=' at byte 10 is the 4th character of line 2.
        assert_eq!(line_col(s, 10), (2, 4));
    }

    #[test]
    fn key_before_equals_sign() {
        let s = "x = { a = 1, radius = \"big\" }";
        let at = s.find("\"big\"").unwrap();
        assert_eq!(
            key_of(s, Some(at), "invalid type").as_deref(),
            Some("radius")
        );
        assert_eq!(
            key_of(s, None, "unknown field `colour`, expected one of").as_deref(),
            Some("colour")
        );
    }
}
