//! What the chart builders share: "nice" axis ticks and their labels, the plot [`Frame`]
//! (data -> pixel mapping), axis and grid drawing, legends, label wrapping and clipping
//! of lines and polygons to the plot rectangle.
//!
//! Type sizes and colours are fixed here so every figure of the report looks alike.

use super::color::Color;
use super::font::{cap_height, descent, text_width};
use super::scene::{Anchor, Point, Scene, Stroke, Text};

/// Title size in pixels.
pub(crate) const TITLE_SIZE: f64 = 20.0;
/// Axis label size.
pub(crate) const LABEL_SIZE: f64 = 15.0;
/// Tick label size.
pub(crate) const TICK_SIZE: f64 = 13.0;
/// Legend text size.
pub(crate) const LEGEND_SIZE: f64 = 13.0;
/// Annotation size (marker labels, notes).
pub(crate) const NOTE_SIZE: f64 = 12.0;
/// Outer padding.
pub(crate) const PAD: f64 = 16.0;
/// Tick mark length.
pub(crate) const TICK_LEN: f64 = 5.0;
/// Gap between a tick mark and its label.
pub(crate) const TICK_GAP: f64 = 4.0;
/// Text colour.
pub(crate) const INK: Color = Color::hex(0x222222);
/// Axis line colour.
pub(crate) const AXIS: Color = Color::hex(0x555555);
/// Grid line colour.
pub(crate) const GRID: Color = Color::hex(0xe4e4e4);
/// Secondary text and marker colour.
pub(crate) const MUTED: Color = Color::hex(0x666666);

/// Tick positions of one axis and the axis range they belong to.
#[derive(Clone, Debug, PartialEq)]
pub struct Ticks {
    /// Low end of the axis.
    pub lo: f64,
    /// High end of the axis.
    pub hi: f64,
    /// Distance between ticks.
    pub step: f64,
    /// Tick values, ascending.
    pub values: Vec<f64>,
}

/// A range made usable: a non-finite end or span becomes `0..1`, reversed ends are
/// swapped, and a range too narrow to label (relative width under 1e-9) is widened
/// around its value.
pub fn sanitize_range(lo: f64, hi: f64) -> (f64, f64) {
    if !lo.is_finite() || !hi.is_finite() || !(hi - lo).is_finite() {
        return (0.0, 1.0);
    }
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if hi - lo > 1e-9 * lo.abs().max(hi.abs()).max(1e-290) {
        return (lo, hi);
    }
    if lo == 0.0 {
        (0.0, 1.0)
    } else {
        (lo - lo.abs() * 0.1, hi + hi.abs() * 0.1)
    }
}

/// Bound on the tick count, whatever the requested intervals.
const MAX_TICKS: i64 = 100;

/// The smallest of 1, 2, 2.5, 5 times a power of ten that is at least `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let m = [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .find(|&n| n >= f * (1.0 - 1e-9))
        .unwrap_or(10.0);
    m * mag
}

/// Number of decimals that print multiples of `step` exactly (at most 9).
pub fn decimals_for(step: f64) -> usize {
    let step = step.abs();
    (0..9)
        .find(|&d| {
            let s = step * 10f64.powi(d as i32);
            (s - s.round()).abs() < 1e-6 * s.max(1.0)
        })
        .unwrap_or(9)
}

fn round_to(v: f64, decimals: usize) -> f64 {
    let p = 10f64.powi(decimals as i32 + 2);
    (v * p).round() / p
}

/// Ticks at multiples of a nice step, at most `max_intervals` of them, with the axis
/// widened outward to the first and last tick (e.g. `0..0.97` -> 0, 0.2, ..., 1.0).
pub fn nice_ticks(lo: f64, hi: f64, max_intervals: usize) -> Ticks {
    let (lo, hi) = sanitize_range(lo, hi);
    let step = nice_step((hi - lo) / max_intervals.max(1) as f64);
    let a = (lo / step + 1e-9).floor();
    let b = (hi / step - 1e-9).ceil();
    let d = decimals_for(step);
    let values: Vec<f64> = (0..=((b - a) as i64).clamp(0, MAX_TICKS))
        .map(|k| round_to((a + k as f64) * step, d))
        .collect();
    Ticks {
        lo: round_to(a * step, d),
        hi: round_to(b * step, d),
        step,
        values,
    }
}

/// Ticks at multiples of a nice step inside `lo..=hi`, keeping the axis range as given.
pub fn ticks_within(lo: f64, hi: f64, max_intervals: usize) -> Ticks {
    let (lo, hi) = sanitize_range(lo, hi);
    let step = nice_step((hi - lo) / max_intervals.max(1) as f64);
    let a = (lo / step - 1e-9).ceil();
    let b = (hi / step + 1e-9).floor();
    let d = decimals_for(step);
    let values = (0..=((b - a) as i64).clamp(-1, MAX_TICKS))
        .map(|k| round_to((a + k as f64) * step, d))
        .collect();
    Ticks {
        lo,
        hi,
        step,
        values,
    }
}

impl Ticks {
    /// Tick labels: decimals enough for the step; with a k, M or G suffix once the
    /// axis reaches 10 000 in magnitude (1M, 1.5M, ...).
    pub fn labels(&self) -> Vec<String> {
        let mag = self.lo.abs().max(self.hi.abs());
        let (unit, suffix) = if mag >= 1e9 {
            (1e9, "G")
        } else if mag >= 1e6 {
            (1e6, "M")
        } else if mag >= 1e4 {
            (1e3, "k")
        } else {
            (1.0, "")
        };
        let d = decimals_for(self.step / unit);
        self.values
            .iter()
            .map(|&v| format_number(v / unit, d, suffix))
            .collect()
    }
}

/// `v` with `decimals` decimals and a suffix; zero prints as `0` (never `-0`).
pub fn format_number(v: f64, decimals: usize, suffix: &str) -> String {
    if !v.is_finite() {
        return "n/a".to_string();
    }
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        return "0".to_string();
    }
    format!("{s}{suffix}")
}

/// The plot rectangle in pixels and the data ranges mapped onto it.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Left edge of the plot area (x = `x_lo`).
    pub left: f64,
    /// Top edge (y = `y_hi`).
    pub top: f64,
    /// Right edge (x = `x_hi`).
    pub right: f64,
    /// Bottom edge (y = `y_lo`).
    pub bottom: f64,
    /// Data x at the left edge.
    pub x_lo: f64,
    /// Data x at the right edge.
    pub x_hi: f64,
    /// Data y at the bottom edge.
    pub y_lo: f64,
    /// Data y at the top edge.
    pub y_hi: f64,
}

impl Frame {
    /// Pixel x of data x.
    pub fn x_px(&self, x: f64) -> f64 {
        self.left + (x - self.x_lo) / (self.x_hi - self.x_lo) * (self.right - self.left)
    }

    /// Pixel y of data y.
    pub fn y_px(&self, y: f64) -> f64 {
        self.bottom - (y - self.y_lo) / (self.y_hi - self.y_lo) * (self.bottom - self.top)
    }

    /// Plot width in pixels.
    pub fn width(&self) -> f64 {
        self.right - self.left
    }

    /// Plot height in pixels.
    pub fn height(&self) -> f64 {
        self.bottom - self.top
    }

    /// The plot rectangle as `(x0, y0, x1, y1)`.
    pub(crate) fn rect(&self) -> (f64, f64, f64, f64) {
        (self.left, self.top, self.right, self.bottom)
    }
}

/// Baseline of the title, if the chart has one, and the y below which the plot may start.
pub(crate) fn title_block(title: &str) -> (f64, f64) {
    if title.is_empty() {
        (0.0, PAD + 8.0)
    } else {
        let base = PAD + cap_height(TITLE_SIZE);
        (base, base + descent(TITLE_SIZE) + 14.0)
    }
}

pub(crate) fn draw_title(scene: &mut Scene, title: &str, centre_x: f64) {
    if title.is_empty() {
        return;
    }
    let (base, _) = title_block(title);
    let w = text_width(title, TITLE_SIZE);
    // Keep the title on the canvas even when the plot is off-centre.
    let cx = centre_x.clamp(
        PAD + w / 2.0,
        (f64::from(scene.width) - PAD - w / 2.0).max(PAD + w / 2.0),
    );
    scene.text(
        Text::new(cx, base, title, TITLE_SIZE)
            .anchor(Anchor::Middle)
            .color(INK)
            .bold(),
    );
}

/// Width a vertical axis label takes (0 without one), including its gap to tick labels.
pub(crate) fn y_label_room(label: &str) -> f64 {
    if label.is_empty() {
        0.0
    } else {
        cap_height(LABEL_SIZE) + descent(LABEL_SIZE) + 10.0
    }
}

/// Height the x tick labels and the x label take below the plot.
pub(crate) fn x_axis_room(label: &str, label_lines: usize) -> f64 {
    let ticks = TICK_LEN + TICK_GAP + label_lines as f64 * line_height(TICK_SIZE);
    let title = if label.is_empty() {
        0.0
    } else {
        cap_height(LABEL_SIZE) + descent(LABEL_SIZE) + 8.0
    };
    ticks + title + PAD
}

/// Line distance of multi-line labels.
pub(crate) fn line_height(size: f64) -> f64 {
    cap_height(size) + descent(size) + 3.0
}

pub(crate) fn draw_y_label(scene: &mut Scene, label: &str, frame: &Frame) {
    if label.is_empty() {
        return;
    }
    let x = PAD + cap_height(LABEL_SIZE);
    let y = (frame.top + frame.bottom) / 2.0;
    scene.text(
        Text::new(x, y, label, LABEL_SIZE)
            .anchor(Anchor::Middle)
            .color(INK)
            .vertical(),
    );
}

pub(crate) fn draw_x_label(scene: &mut Scene, label: &str, frame: &Frame) {
    if label.is_empty() {
        return;
    }
    let y = f64::from(scene.height) - PAD - descent(LABEL_SIZE);
    scene.text(
        Text::new((frame.left + frame.right) / 2.0, y, label, LABEL_SIZE)
            .anchor(Anchor::Middle)
            .color(INK),
    );
}

/// Widest label of `labels` at tick size.
pub(crate) fn widest(labels: &[String], size: f64) -> f64 {
    labels
        .iter()
        .map(|l| text_width(l, size))
        .fold(0.0, f64::max)
}

/// Horizontal grid lines, y tick marks and labels.
pub(crate) fn draw_y_ticks(scene: &mut Scene, frame: &Frame, ticks: &Ticks, grid: bool) {
    let labels = ticks.labels();
    for (&v, label) in ticks.values.iter().zip(&labels) {
        let y = frame.y_px(v);
        if grid {
            scene.line((frame.left, y), (frame.right, y), Stroke::solid(GRID, 1.0));
        }
        scene.line(
            (frame.left - TICK_LEN, y),
            (frame.left, y),
            Stroke::solid(AXIS, 1.0),
        );
        let x = frame.left - TICK_LEN - TICK_GAP;
        scene.text(
            Text::new(x, y + cap_height(TICK_SIZE) / 2.0, label.clone(), TICK_SIZE)
                .anchor(Anchor::End)
                .color(INK),
        );
    }
}

/// Vertical grid lines, x tick marks and labels.
pub(crate) fn draw_x_ticks(scene: &mut Scene, frame: &Frame, ticks: &Ticks, grid: bool) {
    let labels = ticks.labels();
    for (&v, label) in ticks.values.iter().zip(&labels) {
        let x = frame.x_px(v);
        if grid {
            scene.line((x, frame.top), (x, frame.bottom), Stroke::solid(GRID, 1.0));
        }
        scene.line(
            (x, frame.bottom),
            (x, frame.bottom + TICK_LEN),
            Stroke::solid(AXIS, 1.0),
        );
        let y = frame.bottom + TICK_LEN + TICK_GAP + cap_height(TICK_SIZE);
        scene.text(
            Text::new(x, y, label.clone(), TICK_SIZE)
                .anchor(Anchor::Middle)
                .color(INK),
        );
    }
}

/// The left and bottom axis lines.
pub(crate) fn draw_axis_lines(scene: &mut Scene, frame: &Frame) {
    let st = Stroke::solid(AXIS, 1.2);
    scene.polyline(
        vec![
            (frame.left, frame.top),
            (frame.left, frame.bottom),
            (frame.right, frame.bottom),
        ],
        st,
    );
}

/// "no data", centred in the plot.
pub(crate) fn draw_no_data(scene: &mut Scene, frame: &Frame) {
    let (cx, cy) = (
        (frame.left + frame.right) / 2.0,
        (frame.top + frame.bottom) / 2.0,
    );
    scene.text(
        Text::new(cx, cy + cap_height(LABEL_SIZE) / 2.0, "no data", LABEL_SIZE)
            .anchor(Anchor::Middle)
            .color(MUTED),
    );
}

/// The symbol beside a legend entry.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Swatch {
    /// A line sample.
    Line(Stroke),
    /// A line over a shaded band.
    Band(Stroke, Color),
    /// A filled square.
    Patch(Color, Option<Color>),
    /// A circle, fill and outline.
    Dot(Color, Color),
    /// A five-pointed star.
    Star(Color),
}

/// One legend row.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LegendEntry {
    pub(crate) label: String,
    pub(crate) swatch: Swatch,
}

const SWATCH_W: f64 = 28.0;
const SWATCH_GAP: f64 = 8.0;

fn legend_row() -> f64 {
    (LEGEND_SIZE * 1.65).round()
}

/// Width of a legend of these entries (0 when empty).
pub(crate) fn legend_width(entries: &[LegendEntry]) -> f64 {
    if entries.is_empty() {
        return 0.0;
    }
    let text = entries
        .iter()
        .map(|e| text_width(&e.label, LEGEND_SIZE))
        .fold(0.0, f64::max);
    SWATCH_W + SWATCH_GAP + text
}

/// Draws a legend with its top-left corner at `(x, y)`.
pub(crate) fn draw_legend(scene: &mut Scene, x: f64, y: f64, entries: &[LegendEntry]) {
    let row = legend_row();
    for (i, e) in entries.iter().enumerate() {
        let cy = y + row * (i as f64 + 0.5);
        match &e.swatch {
            Swatch::Line(st) => scene.line((x + 2.0, cy), (x + SWATCH_W - 2.0, cy), st.clone()),
            Swatch::Band(st, fill) => {
                scene.rect(x, cy - 6.0, SWATCH_W, 12.0, Some(*fill), None);
                scene.line((x + 2.0, cy), (x + SWATCH_W - 2.0, cy), st.clone());
            }
            Swatch::Patch(fill, stroke) => {
                let st = stroke.map(|c| Stroke::solid(c, 1.0));
                scene.rect(x + 4.0, cy - 7.0, SWATCH_W - 8.0, 14.0, Some(*fill), st);
            }
            Swatch::Dot(fill, stroke) => {
                scene.circle(
                    x + SWATCH_W / 2.0,
                    cy,
                    5.0,
                    Some(*fill),
                    Some(Stroke::solid(*stroke, 2.0)),
                );
            }
            Swatch::Star(fill) => {
                scene.polygon(
                    star((x + SWATCH_W / 2.0, cy), 8.0),
                    *fill,
                    Some(Stroke::solid(INK, 1.0)),
                );
            }
        }
        let base = cy + cap_height(LEGEND_SIZE) / 2.0;
        scene.text(
            Text::new(
                x + SWATCH_W + SWATCH_GAP,
                base,
                e.label.clone(),
                LEGEND_SIZE,
            )
            .color(INK),
        );
    }
}

/// Vertices of a five-pointed star of outer radius `r`, point up.
pub(crate) fn star(c: Point, r: f64) -> Vec<Point> {
    (0..10)
        .map(|i| {
            let a = std::f64::consts::PI * (i as f64 / 5.0 - 0.5);
            let rr = if i % 2 == 0 { r } else { r * 0.45 };
            (c.0 + rr * a.cos(), c.1 + rr * a.sin())
        })
        .collect()
}

/// Greedy word wrap to lines of at most `max_w` pixels (single words may exceed it);
/// lines beyond `max_lines` are joined onto the last.
pub(crate) fn wrap(text: &str, size: f64, max_w: f64, max_lines: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        let full = lines.len() >= max_lines.max(1);
        match lines.last_mut() {
            Some(last) if full || text_width(&format!("{last} {word}"), size) <= max_w => {
                last.push(' ');
                last.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    if lines.is_empty() {
        lines.push(String::new());
    }
    lines
}

/// Parameter interval of segment `a -> b` inside the rectangle (Liang–Barsky).
fn clip_segment(a: Point, b: Point, r: (f64, f64, f64, f64)) -> Option<(f64, f64)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - r.0),
        (dx, r.2 - a.0),
        (-dy, a.1 - r.1),
        (dy, r.3 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                if t > t1 {
                    return None;
                }
                t0 = t0.max(t);
            } else {
                if t < t0 {
                    return None;
                }
                t1 = t1.min(t);
            }
        }
    }
    Some((t0, t1))
}

/// The parts of a polyline inside the rectangle `(x0, y0, x1, y1)`.
pub(crate) fn clip_polyline(points: &[Point], r: (f64, f64, f64, f64)) -> Vec<Vec<Point>> {
    let inside = |p: Point| p.0 >= r.0 && p.0 <= r.2 && p.1 >= r.1 && p.1 <= r.3;
    if points.len() == 1 {
        return if inside(points[0]) {
            vec![points.to_vec()]
        } else {
            Vec::new()
        };
    }
    let mut out: Vec<Vec<Point>> = Vec::new();
    let mut open = false;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let Some((t0, t1)) = clip_segment(a, b, r) else {
            open = false;
            continue;
        };
        let at = |t: f64| (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        let (pa, pb) = (
            if t0 <= 0.0 { a } else { at(t0) },
            if t1 >= 1.0 { b } else { at(t1) },
        );
        match out.last_mut() {
            Some(piece) if open && t0 <= 0.0 => piece.push(pb),
            _ => out.push(vec![pa, pb]),
        }
        open = t1 >= 1.0;
    }
    out
}

/// A polygon clipped to the rectangle `(x0, y0, x1, y1)` (Sutherland–Hodgman).
pub(crate) fn clip_polygon(points: &[Point], r: (f64, f64, f64, f64)) -> Vec<Point> {
    let mut poly = points.to_vec();
    // Each edge: is a point inside, and where does a segment cross it.
    // Each side: its coordinate, whether it bounds x (else y), and whether "inside"
    // is above (else below) the coordinate.
    let sides = [
        (r.0, true, true),
        (r.2, true, false),
        (r.1, false, true),
        (r.3, false, false),
    ];
    for (v, vertical, above) in sides {
        let inside = |p: Point, v: f64| {
            let c = if vertical { p.0 } else { p.1 };
            if above { c >= v } else { c <= v }
        };
        if poly.is_empty() {
            break;
        }
        let cross = |a: Point, b: Point| {
            if vertical {
                let t = (v - a.0) / (b.0 - a.0);
                (v, a.1 + (b.1 - a.1) * t)
            } else {
                let t = (v - a.1) / (b.1 - a.1);
                (a.0 + (b.0 - a.0) * t, v)
            }
        };
        let mut next = Vec::with_capacity(poly.len() + 4);
        for i in 0..poly.len() {
            let cur = poly[i];
            let prev = poly[(i + poly.len() - 1) % poly.len()];
            match (inside(cur, v), inside(prev, v)) {
                (true, true) => next.push(cur),
                (true, false) => {
                    next.push(cross(prev, cur));
                    next.push(cur);
                }
                (false, true) => next.push(cross(prev, cur)),
                (false, false) => {}
            }
        }
        poly = next;
    }
    poly
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ticks_of_zero_to_097() {
        let t = nice_ticks(0.0, 0.97, 5);
        assert_eq!(t.values, vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!((t.lo, t.hi), (0.0, 1.0));
        assert_eq!(t.labels(), vec!["0", "0.2", "0.4", "0.6", "0.8", "1.0"]);
    }

    #[test]
    fn nice_ticks_other_ranges() {
        let t = nice_ticks(-3.2, 7.9, 3);
        assert_eq!(t.values, vec![-5.0, 0.0, 5.0, 10.0]);
        let t = nice_ticks(0.0, 5_120_000.0, 6);
        assert_eq!(t.step, 1_000_000.0);
        assert_eq!(t.labels(), vec!["0", "1M", "2M", "3M", "4M", "5M", "6M"]);
        let t = ticks_within(0.0, 5_120_000.0, 6);
        assert_eq!(t.values.last(), Some(&5_000_000.0));
        assert_eq!(t.hi, 5_120_000.0);
        let t = nice_ticks(0.0, 1.0, 4);
        assert_eq!(t.labels(), vec!["0", "0.25", "0.50", "0.75", "1.00"]);
        let t = nice_ticks(f64::NAN, 3.0, 5);
        assert_eq!((t.lo, t.hi), (0.0, 1.0));
        let t = nice_ticks(2.0, 2.0, 5);
        assert!(t.lo < 2.0 && t.hi > 2.0);
        let t = nice_ticks(0.0, 45_000.0, 5);
        assert_eq!(t.labels(), vec!["0", "10k", "20k", "30k", "40k", "50k"]);
    }

    #[test]
    fn format_number_never_prints_negative_zero() {
        assert_eq!(format_number(-0.0001, 2, ""), "0");
        assert_eq!(format_number(-1.5, 1, "k"), "-1.5k");
        assert_eq!(format_number(f64::NAN, 1, ""), "n/a");
    }

    #[test]
    fn clipping() {
        let r = (0.0, 0.0, 10.0, 10.0);
        let pieces = clip_polyline(
            &[
                (-5.0, 5.0),
                (5.0, 5.0),
                (5.0, 20.0),
                (8.0, 20.0),
                (8.0, 5.0),
            ],
            r,
        );
        assert_eq!(
            pieces,
            vec![
                vec![(0.0, 5.0), (5.0, 5.0), (5.0, 10.0)],
                vec![(8.0, 10.0), (8.0, 5.0)]
            ]
        );
        let poly = clip_polygon(&[(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)], r);
        let area: f64 = (0..poly.len())
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum::<f64>()
            / 2.0;
        assert!((area.abs() - 25.0).abs() < 1e-9);
        assert!(clip_polygon(&[(20.0, 20.0), (30.0, 20.0), (30.0, 30.0)], r).is_empty());
    }

    #[test]
    fn wrap_breaks_at_spaces() {
        let lines = wrap("collision rate per episode", LEGEND_SIZE, 90.0, 3);
        assert!(lines.len() >= 2, "{lines:?}");
        assert_eq!(lines.join(" "), "collision rate per episode");
    }
}
