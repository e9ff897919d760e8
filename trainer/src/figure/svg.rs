//! SVG writer: each [`Item`] becomes one SVG element with the same geometry the
//! rasteriser draws (round joins and caps, non-zero fill, dash patterns in pixels).
//!
//! Text is a `<text>` element in a Helvetica-compatible font whose length is pinned with
//! `textLength` to the built-in font's advance width, so the layout computed for the
//! PNG holds in the SVG whatever font the viewer substitutes. Text is XML-escaped and
//! control characters are dropped, so the document is always well-formed.

use super::color::Color;
use super::scene::{Anchor, Item, Point, Scene, Stroke, Text, circle_drawable, finite_runs};
use super::scene::{finite_vertices, rect_drawable};
use std::fmt::Write;

/// Font stack of SVG text (the built-in font's widths are Helvetica's).
pub const FONT_FAMILY: &str = "Helvetica, Arial, 'Liberation Sans', 'DejaVu Sans', sans-serif";

/// The scene as a standalone SVG document.
pub fn to_svg(scene: &Scene) -> String {
    let (w, h) = (scene.width, scene.height);
    let mut s = String::with_capacity(64 * scene.items.len() + 512);
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
         viewBox=\"0 0 {w} {h}\" font-family=\"{FONT_FAMILY}\">"
    );
    let _ = writeln!(
        s,
        "<rect x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\"{}/>",
        fill_attrs(Some(scene.background))
    );
    for item in &scene.items {
        write_item(&mut s, item);
    }
    s.push_str("</svg>\n");
    s
}

fn write_item(s: &mut String, item: &Item) {
    match item {
        Item::Polyline { points, stroke } => {
            if !stroke.is_visible() {
                return;
            }
            for run in finite_runs(points) {
                if let [(x, y)] = run[..] {
                    // A lone point is a dot, as its round caps draw it.
                    let _ = writeln!(
                        s,
                        "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"{}/>",
                        num(x),
                        num(y),
                        num(stroke.width / 2.0),
                        fill_attrs(Some(stroke.color))
                    );
                    continue;
                }
                let _ = writeln!(
                    s,
                    "<polyline points=\"{}\" fill=\"none\"{}/>",
                    points_attr(&run),
                    stroke_attrs(Some(stroke))
                );
            }
        }
        Item::Polygon {
            points,
            fill,
            stroke,
        } => {
            let pts = finite_vertices(points);
            if pts.len() < 2 {
                return;
            }
            let _ = writeln!(
                s,
                "<polygon points=\"{}\"{}{}/>",
                points_attr(&pts),
                fill_attrs(Some(*fill)),
                stroke_attrs(stroke.as_ref())
            );
        }
        Item::Rect {
            x,
            y,
            w,
            h,
            fill,
            stroke,
        } => {
            if !rect_drawable(*x, *y, *w, *h) {
                return;
            }
            let _ = writeln!(
                s,
                "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"{}{}/>",
                num(*x),
                num(*y),
                num(*w),
                num(*h),
                fill_attrs(*fill),
                stroke_attrs(stroke.as_ref())
            );
        }
        Item::Circle {
            cx,
            cy,
            r,
            fill,
            stroke,
        } => {
            if !circle_drawable(*cx, *cy, *r) {
                return;
            }
            let _ = writeln!(
                s,
                "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"{}{}/>",
                num(*cx),
                num(*cy),
                num(*r),
                fill_attrs(*fill),
                stroke_attrs(stroke.as_ref())
            );
        }
        Item::Text(t) => write_text(s, t),
    }
}

fn write_text(s: &mut String, t: &Text) {
    if !t.is_drawable() {
        return;
    }
    let anchor = match t.anchor {
        Anchor::Start => "start",
        Anchor::Middle => "middle",
        Anchor::End => "end",
    };
    let (x, y) = (num(t.x), num(t.y));
    let _ = write!(
        s,
        "<text x=\"{x}\" y=\"{y}\" font-size=\"{}\" text-anchor=\"{anchor}\" textLength=\"{}\" \
         lengthAdjust=\"spacingAndGlyphs\"{}",
        num(t.size),
        num(t.width()),
        fill_attrs(Some(t.color))
    );
    if t.bold {
        s.push_str(" font-weight=\"bold\"");
    }
    if t.vertical {
        let _ = write!(s, " transform=\"rotate(-90 {x} {y})\"");
    }
    let _ = writeln!(s, ">{}</text>", escape(&t.text));
}

/// XML-escapes text content and attribute values; control characters other than tab
/// are dropped (XML 1.0 does not allow them).
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' => out.push(' '),
            c if c.is_control() => {}
            c => out.push(c),
        }
    }
    out
}

/// A coordinate with at most two decimals and no trailing zeros.
fn num(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r == r.trunc() && r.abs() < 1e15 {
        return format!("{}", r as i64);
    }
    let s = format!("{r:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn points_attr(points: &[Point]) -> String {
    let mut s = String::with_capacity(points.len() * 12);
    for (i, &(x, y)) in points.iter().enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{},{}", num(x), num(y));
    }
    s
}

fn fill_attrs(fill: Option<Color>) -> String {
    match fill {
        None => " fill=\"none\"".to_string(),
        Some(c) if c.a == 255 => format!(" fill=\"{}\"", c.to_hex()),
        Some(c) => format!(
            " fill=\"{}\" fill-opacity=\"{:.3}\"",
            c.to_hex(),
            c.opacity()
        ),
    }
}

fn stroke_attrs(stroke: Option<&Stroke>) -> String {
    let Some(st) = stroke.filter(|st| st.is_visible()) else {
        return String::new();
    };
    let mut s = format!(
        " stroke=\"{}\" stroke-width=\"{}\" stroke-linecap=\"round\" stroke-linejoin=\"round\"",
        st.color.to_hex(),
        num(st.width)
    );
    if st.color.a != 255 {
        let _ = write!(s, " stroke-opacity=\"{:.3}\"", st.color.opacity());
    }
    if let Some(p) = st.dash_pattern() {
        let list: Vec<String> = p.iter().map(|v| num(*v)).collect();
        let _ = write!(s, " stroke-dasharray=\"{}\"", list.join(" "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        assert_eq!(num(3.0), "3");
        assert_eq!(num(-0.5), "-0.5");
        assert_eq!(num(1.23456), "1.23");
        assert_eq!(num(2.999), "3");
    }

    #[test]
    fn escape_covers_markup_and_controls() {
        assert_eq!(
            escape("a<b & c>d \"q\" 'x'\u{7}"),
            "a&lt;b &amp; c&gt;d &quot;q&quot; &apos;x&apos;"
        );
    }
}
