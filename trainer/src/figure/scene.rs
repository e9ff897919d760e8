//! The figure model: a [`Scene`] is a canvas size, a background and a list of drawing
//! primitives ([`Item`]) in pixel coordinates (origin top-left, y down), painted in order.
//!
//! **Invariant:** a `Scene` is the only input of both renderers ([`Scene::to_svg`],
//! [`Scene::render`]); every primitive means the same geometry in both. Geometry that is
//! not finite is never drawn: a polyline breaks at a non-finite point, a polygon drops
//! its non-finite vertices, and a rect, circle or text with a non-finite coordinate or
//! size (or a non-positive width, height, radius or size) is skipped, in both renderers.

use super::color::Color;
use super::raster::Pixmap;
use std::path::{Path, PathBuf};

/// A point in pixels, `(x, y)`, y down.
pub type Point = (f64, f64);

/// How a line is drawn. Joins and caps are always round.
#[derive(Clone, Debug, PartialEq)]
pub struct Stroke {
    /// Line colour (its alpha is the stroke's opacity).
    pub color: Color,
    /// Line width in pixels.
    pub width: f64,
    /// Dash pattern in pixels, alternating on and off lengths starting with "on"
    /// (an odd-length pattern is repeated once, as in SVG); `None` is solid. A zero
    /// "on" length draws a dot (round caps). A pattern that is empty, negative,
    /// non-finite or all zero draws solid (the rasteriser also draws solid a pattern so
    /// fine that one path would need more than 100 000 periods).
    pub dash: Option<Vec<f64>>,
}

impl Stroke {
    /// A solid line.
    pub fn solid(color: Color, width: f64) -> Stroke {
        Stroke {
            color,
            width,
            dash: None,
        }
    }

    /// A dashed line with the given on/off pattern.
    pub fn dashed(color: Color, width: f64, pattern: &[f64]) -> Stroke {
        Stroke {
            color,
            width,
            dash: Some(pattern.to_vec()),
        }
    }

    /// The dash pattern if it is usable, doubled when odd (the SVG rule), else `None`.
    pub fn dash_pattern(&self) -> Option<Vec<f64>> {
        let d = self.dash.as_ref()?;
        if d.is_empty() || d.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return None;
        }
        if d.iter().sum::<f64>() <= 0.0 {
            return None;
        }
        let mut p = d.clone();
        if p.len() % 2 == 1 {
            p.extend_from_slice(d);
        }
        Some(p)
    }

    /// Whether the stroke draws anything.
    pub fn is_visible(&self) -> bool {
        self.width.is_finite() && self.width > 0.0 && self.color.a > 0
    }
}

/// Where a text's anchor point sits along its baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Anchor {
    /// The anchor is the start (left end) of the text.
    #[default]
    Start,
    /// The anchor is the middle of the text.
    Middle,
    /// The anchor is the end (right end) of the text.
    End,
}

/// One line of text, drawn with the built-in font's metrics (see [`super::font`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Text {
    /// Anchor x in pixels.
    pub x: f64,
    /// Baseline y in pixels (for vertical text: the baseline passes through the anchor).
    pub y: f64,
    /// The text (one line; characters outside the font draw as a box).
    pub text: String,
    /// Font size (em) in pixels.
    pub size: f64,
    /// Colour.
    pub color: Color,
    /// Position of the anchor along the text.
    pub anchor: Anchor,
    /// Rotated by -90° about the anchor, reading bottom to top (y-axis labels).
    pub vertical: bool,
    /// Bold weight.
    pub bold: bool,
}

impl Text {
    /// Black, start-anchored, horizontal, regular text with its baseline at `y`.
    pub fn new(x: f64, y: f64, text: impl Into<String>, size: f64) -> Text {
        Text {
            x,
            y,
            text: text.into(),
            size,
            color: Color::BLACK,
            anchor: Anchor::Start,
            vertical: false,
            bold: false,
        }
    }

    /// With this anchor.
    pub fn anchor(mut self, anchor: Anchor) -> Text {
        self.anchor = anchor;
        self
    }

    /// With this colour.
    pub fn color(mut self, color: Color) -> Text {
        self.color = color;
        self
    }

    /// Rotated by -90° (reading bottom to top).
    pub fn vertical(mut self) -> Text {
        self.vertical = true;
        self
    }

    /// In bold.
    pub fn bold(mut self) -> Text {
        self.bold = true;
        self
    }

    /// Advance width in pixels.
    pub fn width(&self) -> f64 {
        super::font::text_width(&self.text, self.size)
    }

    /// Whether the text is drawn at all (finite anchor, positive finite size).
    pub fn is_drawable(&self) -> bool {
        self.x.is_finite()
            && self.y.is_finite()
            && self.size.is_finite()
            && self.size > 0.0
            && !self.text.is_empty()
    }
}

/// One drawing primitive.
#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    /// An open line through the points.
    Polyline {
        /// Vertices in order.
        points: Vec<Point>,
        /// How it is drawn.
        stroke: Stroke,
    },
    /// A closed, filled polygon (non-zero winding rule), optionally outlined.
    Polygon {
        /// Vertices in order; the last connects back to the first.
        points: Vec<Point>,
        /// Fill colour.
        fill: Color,
        /// Outline, if any.
        stroke: Option<Stroke>,
    },
    /// An axis-aligned rectangle.
    Rect {
        /// Left edge.
        x: f64,
        /// Top edge.
        y: f64,
        /// Width (must be positive to draw).
        w: f64,
        /// Height (must be positive to draw).
        h: f64,
        /// Fill colour, if filled.
        fill: Option<Color>,
        /// Outline, if any.
        stroke: Option<Stroke>,
    },
    /// A circle.
    Circle {
        /// Centre x.
        cx: f64,
        /// Centre y.
        cy: f64,
        /// Radius (must be positive to draw).
        r: f64,
        /// Fill colour, if filled.
        fill: Option<Color>,
        /// Outline, if any.
        stroke: Option<Stroke>,
    },
    /// A line of text.
    Text(Text),
}

/// A figure: canvas size, background and primitives painted in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Background colour (the PNG is opaque: a translucent background is drawn over white).
    pub background: Color,
    /// Primitives, bottom first.
    pub items: Vec<Item>,
}

impl Scene {
    /// An empty scene with a white background.
    pub fn new(width: u32, height: u32) -> Scene {
        Scene {
            width,
            height,
            background: Color::WHITE,
            items: Vec::new(),
        }
    }

    /// Appends a primitive.
    pub fn push(&mut self, item: Item) {
        self.items.push(item);
    }

    /// Appends an open polyline.
    pub fn polyline(&mut self, points: Vec<Point>, stroke: Stroke) {
        self.push(Item::Polyline { points, stroke });
    }

    /// Appends a straight line segment.
    pub fn line(&mut self, a: Point, b: Point, stroke: Stroke) {
        self.polyline(vec![a, b], stroke);
    }

    /// Appends a filled polygon.
    pub fn polygon(&mut self, points: Vec<Point>, fill: Color, stroke: Option<Stroke>) {
        self.push(Item::Polygon {
            points,
            fill,
            stroke,
        });
    }

    /// Appends a rectangle.
    pub fn rect(
        &mut self,
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: Option<Color>,
        stroke: Option<Stroke>,
    ) {
        self.push(Item::Rect {
            x,
            y,
            w,
            h,
            fill,
            stroke,
        });
    }

    /// Appends a circle.
    pub fn circle(
        &mut self,
        cx: f64,
        cy: f64,
        r: f64,
        fill: Option<Color>,
        stroke: Option<Stroke>,
    ) {
        self.push(Item::Circle {
            cx,
            cy,
            r,
            fill,
            stroke,
        });
    }

    /// Appends a line of text.
    pub fn text(&mut self, text: Text) {
        self.push(Item::Text(text));
    }

    /// The same figure `k` times larger: coordinates, line widths, dash lengths and
    /// text sizes scaled alike (e.g. `k = 2` for a print-resolution PNG).
    pub fn scaled(&self, k: f64) -> Scene {
        let p = |pts: &[Point]| pts.iter().map(|&(x, y)| (x * k, y * k)).collect::<Vec<_>>();
        let st = |s: &Stroke| Stroke {
            color: s.color,
            width: s.width * k,
            dash: s.dash.as_ref().map(|d| d.iter().map(|v| v * k).collect()),
        };
        let items = self
            .items
            .iter()
            .map(|it| match it {
                Item::Polyline { points, stroke } => Item::Polyline {
                    points: p(points),
                    stroke: st(stroke),
                },
                Item::Polygon {
                    points,
                    fill,
                    stroke,
                } => Item::Polygon {
                    points: p(points),
                    fill: *fill,
                    stroke: stroke.as_ref().map(st),
                },
                Item::Rect {
                    x,
                    y,
                    w,
                    h,
                    fill,
                    stroke,
                } => Item::Rect {
                    x: x * k,
                    y: y * k,
                    w: w * k,
                    h: h * k,
                    fill: *fill,
                    stroke: stroke.as_ref().map(st),
                },
                Item::Circle {
                    cx,
                    cy,
                    r,
                    fill,
                    stroke,
                } => Item::Circle {
                    cx: cx * k,
                    cy: cy * k,
                    r: r * k,
                    fill: *fill,
                    stroke: stroke.as_ref().map(st),
                },
                Item::Text(t) => Item::Text(Text {
                    x: t.x * k,
                    y: t.y * k,
                    size: t.size * k,
                    ..t.clone()
                }),
            })
            .collect();
        let dim = |v: u32| (f64::from(v) * k).round().clamp(0.0, f64::from(u32::MAX)) as u32;
        Scene {
            width: dim(self.width),
            height: dim(self.height),
            background: self.background,
            items,
        }
    }

    /// The scene as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        super::svg::to_svg(self)
    }

    /// The scene rasterised to an opaque RGB pixmap.
    pub fn render(&self) -> Pixmap {
        super::raster::render(self)
    }

    /// The scene as a PNG file (8-bit RGB).
    pub fn to_png(&self) -> Vec<u8> {
        let pix = self.render();
        super::png::encode_rgb(pix.width, pix.height, &pix.data)
    }

    /// Writes `<stem>.svg` and `<stem>.png` and returns both paths.
    pub fn write_files(&self, stem: &Path) -> std::io::Result<(PathBuf, PathBuf)> {
        let svg = stem.with_extension("svg");
        let png = stem.with_extension("png");
        std::fs::write(&svg, self.to_svg())?;
        std::fs::write(&png, self.to_png())?;
        Ok((svg, png))
    }
}

/// Splits a polyline into its runs of consecutive finite points.
pub(crate) fn finite_runs(points: &[Point]) -> Vec<Vec<Point>> {
    let mut runs = Vec::new();
    let mut cur: Vec<Point> = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// The finite vertices of a polygon.
pub(crate) fn finite_vertices(points: &[Point]) -> Vec<Point> {
    points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect()
}

/// Whether a rectangle is drawn.
pub(crate) fn rect_drawable(x: f64, y: f64, w: f64, h: f64) -> bool {
    x.is_finite() && y.is_finite() && w.is_finite() && h.is_finite() && w > 0.0 && h > 0.0
}

/// Whether a circle is drawn.
pub(crate) fn circle_drawable(cx: f64, cy: f64, r: f64) -> bool {
    cx.is_finite() && cy.is_finite() && r.is_finite() && r > 0.0
}
