//! The built-in stroke font: printable ASCII (32..=126) plus `± × ° µ – —`, each glyph a
//! few centre-line strokes drawn with round caps, on Helvetica's advance widths.
//!
//! Glyph units: baseline at y = 0, y up, cap height 10, x-height 7, descender -3; one
//! em is [`EM_UNITS`] units, so the cap height is 0.69 em as in Helvetica. A glyph's
//! source is a tiny path language: `M x y` starts a stroke, `L x y` draws a line,
//! `A cx cy rx ry a0 a1` continues the stroke along an elliptical arc from angle `a0`
//! to `a1` (degrees, counter-clockwise, clockwise when `a1 < a0`), `|` ends the stroke.
//!
//! **Invariant:** [`text_width`] is the only text measure: the rasteriser places glyphs
//! by it (each glyph's origin rounded to a whole pixel, so at most half a pixel from the
//! SVG's) and the SVG writer pins each string's `textLength` to it. Control characters
//! take no room and draw nothing in either.

use super::scene::{Anchor, Point, Text};
use std::sync::OnceLock;

/// Glyph units per em.
pub const EM_UNITS: f64 = 14.5;
/// Stroke width of regular text, in glyph units.
const WEIGHT_REGULAR: f64 = 1.3;
/// Stroke width of bold text, in glyph units.
const WEIGHT_BOLD: f64 = 1.95;

/// (character, advance in 1/1000 em, strokes).
const GLYPHS: &[(char, u16, &str)] = &[
    (' ', 278, ""),
    ('!', 278, "M 2 10 L 2 2.8 | A 2 0.5 0.35 0.35 0 360"),
    ('"', 355, "M 1.7 10 L 1.7 7 | M 3.5 10 L 3.5 7"),
    (
        '#',
        556,
        "M 3.2 10 L 2.2 0 | M 6 10 L 5 0 | M 1 6.6 L 7.2 6.6 | M 0.8 3.4 L 7 3.4",
    ),
    (
        '$',
        556,
        "A 4.03 7.1 2.4 2 35 250 A 4.03 3.1 2.6 2 70 -145 | M 4.03 10.3 L 4.03 -0.6",
    ),
    (
        '%',
        889,
        "A 3.3 7.6 2 2.4 0 360 | A 9.6 2.4 2 2.4 0 360 | M 9.9 10 L 3 0",
    ),
    (
        '&',
        667,
        "M 8.7 0 L 3.25 6.54 A 4.25 8.1 1.75 1.9 235 -55 L 1.95 3.6 \
         A 3.9 2.3 2.6 2.3 150 320 L 8 3.8",
    ),
    ('\'', 191, "M 1.38 10 L 1.38 7"),
    ('(', 333, "A 5.9 3.6 3.8 7.4 118 242"),
    (')', 333, "A -1.07 3.6 3.8 7.4 62 -62"),
    (
        '*',
        389,
        "M 2.82 10 L 2.82 6.2 | M 1 9.1 L 4.64 7.1 | M 4.64 9.1 L 1 7.1",
    ),
    ('+', 584, "M 4.23 1 L 4.23 6.8 | M 1.3 3.9 L 7.17 3.9"),
    (',', 278, "A 2 0.6 0.35 0.35 0 360 | M 2.35 0.5 L 1.5 -1.8"),
    ('-', 333, "M 1 3.9 L 3.83 3.9"),
    ('.', 278, "A 2 0.5 0.35 0.35 0 360"),
    ('/', 278, "M 3.9 10.2 L 0.1 -0.2"),
    ('0', 556, "A 4.03 5 2.65 5 0 360"),
    ('1', 556, "M 2.2 7.8 L 4.7 10 L 4.7 0"),
    ('2', 556, "A 4 7.4 2.6 2.6 165 -30 L 1.4 0 L 6.7 0"),
    (
        '3',
        556,
        "A 4 7.6 2.4 2.4 150 -90 A 4 2.75 2.75 2.75 90 -150",
    ),
    ('4', 556, "M 5.3 0 L 5.3 10 L 1.2 3 L 6.9 3"),
    (
        '5',
        556,
        "M 6.3 10 L 2.1 10 L 1.6 5.5 A 4.1 3.2 2.7 3.2 135 -150",
    ),
    (
        '6',
        556,
        "A 4.1 5 2.7 5 50 180 L 1.4 3.1 | A 4.1 3.1 2.7 3.1 0 360",
    ),
    ('7', 556, "M 1.3 10 L 6.8 10 L 3 0"),
    (
        '8',
        556,
        "A 4.03 7.65 2.3 2.35 0 360 | A 4.03 2.7 2.7 2.7 0 360",
    ),
    (
        '9',
        556,
        "A 3.95 6.9 2.7 3.1 0 360 | M 6.65 6.9 L 6.65 5 A 3.95 5 2.7 5 0 -130",
    ),
    (
        ':',
        278,
        "A 2 0.5 0.35 0.35 0 360 | A 2 6.5 0.35 0.35 0 360",
    ),
    (
        ';',
        278,
        "A 2 6.5 0.35 0.35 0 360 | A 2 0.6 0.35 0.35 0 360 | M 2.35 0.5 L 1.5 -1.8",
    ),
    ('<', 584, "M 7.1 7.4 L 1.4 3.9 L 7.1 0.4"),
    ('=', 584, "M 1.4 5.4 L 7.07 5.4 | M 1.4 2.4 L 7.07 2.4"),
    ('>', 584, "M 1.4 7.4 L 7.1 3.9 L 1.4 0.4"),
    (
        '?',
        556,
        "A 4.03 7.4 2.6 2.6 160 -40 L 4.03 4.3 L 4.03 2.8 | A 4.03 0.5 0.35 0.35 0 360",
    ),
    (
        '@',
        1015,
        "A 6.9 3.8 2 2.4 0 360 | M 8.9 6 L 8.9 2.3 A 10.3 2.3 1.4 1.6 180 360 \
         A 7.36 3.8 5.9 6 0 300",
    ),
    (
        'A',
        667,
        "M 0.8 0 L 4.83 10 L 8.87 0 | M 2.13 3.3 L 7.54 3.3",
    ),
    (
        'B',
        667,
        "M 1.6 0 L 1.6 10 L 5.7 10 A 5.7 7.6 2.4 2.4 90 -90 L 1.6 5.2 | M 5.7 5.2 \
         A 6 2.6 2.6 2.6 90 -90 L 1.6 0",
    ),
    ('C', 722, "A 5.5 5 4.3 5 42 318"),
    (
        'D',
        722,
        "M 1.6 0 L 1.6 10 L 4.6 10 A 4.6 5 4.3 5 90 -90 L 1.6 0",
    ),
    (
        'E',
        667,
        "M 8.2 10 L 1.6 10 L 1.6 0 L 8.3 0 | M 1.6 5.2 L 7.6 5.2",
    ),
    ('F', 611, "M 7.9 10 L 1.6 10 L 1.6 0 | M 1.6 5.2 L 7.2 5.2"),
    ('G', 778, "A 5.9 5 4.5 5 42 345 L 10.4 4.8 L 6.6 4.8"),
    (
        'H',
        722,
        "M 1.6 0 L 1.6 10 | M 8.9 0 L 8.9 10 | M 1.6 5.2 L 8.9 5.2",
    ),
    ('I', 278, "M 2 0 L 2 10"),
    (
        'J',
        500,
        "M 5.6 10 L 5.6 2.9 A 3.2 2.9 2.4 2.9 0 -180 L 0.8 3.5",
    ),
    (
        'K',
        667,
        "M 1.6 0 L 1.6 10 | M 8.6 10 L 1.6 3.2 | M 4 5.53 L 8.9 0",
    ),
    ('L', 556, "M 1.6 10 L 1.6 0 L 7.4 0"),
    ('M', 833, "M 1.6 0 L 1.6 10 L 6.04 0 L 10.48 10 L 10.48 0"),
    ('N', 722, "M 1.6 0 L 1.6 10 L 8.9 0 L 8.9 10"),
    ('O', 778, "A 5.64 5 4.5 5 0 360"),
    (
        'P',
        667,
        "M 1.6 0 L 1.6 10 L 6 10 A 6 7.4 2.7 2.6 90 -90 L 1.6 4.8",
    ),
    ('Q', 778, "A 5.64 5 4.5 5 0 360 | M 6.6 2.2 L 9.9 -0.5"),
    (
        'R',
        722,
        "M 1.6 0 L 1.6 10 L 6.1 10 A 6.1 7.5 2.7 2.5 90 -90 L 1.6 5 | M 5.8 5 L 8.9 0",
    ),
    (
        'S',
        667,
        "A 4.83 7.5 3 2.5 35 250 A 4.83 2.5 3.3 2.5 70 -145",
    ),
    ('T', 611, "M 0.6 10 L 8.26 10 | M 4.43 10 L 4.43 0"),
    (
        'U',
        722,
        "M 1.6 10 L 1.6 3.3 A 5.24 3.3 3.64 3.3 180 360 L 8.88 10",
    ),
    ('V', 667, "M 0.7 10 L 4.83 0 L 8.97 10"),
    ('W', 944, "M 0.6 10 L 3.5 0 L 6.85 10 L 10.2 0 L 13.1 10"),
    ('X', 667, "M 1 10 L 8.7 0 | M 8.7 10 L 1 0"),
    (
        'Y',
        667,
        "M 0.8 10 L 4.83 4.8 L 8.87 10 | M 4.83 4.8 L 4.83 0",
    ),
    ('Z', 611, "M 1.2 10 L 7.8 10 L 1 0 L 7.9 0"),
    ('[', 278, "M 3.5 10.3 L 1.6 10.3 L 1.6 -2.9 L 3.5 -2.9"),
    ('\\', 278, "M 0.1 10.2 L 3.9 -0.2"),
    (']', 278, "M 0.5 10.3 L 2.4 10.3 L 2.4 -2.9 L 0.5 -2.9"),
    ('^', 469, "M 1 5.5 L 3.4 10 L 5.8 5.5"),
    ('_', 556, "M 0 -2.2 L 8.06 -2.2"),
    ('`', 333, "M 1.6 10.2 L 3 8.6"),
    (
        'a',
        556,
        "A 4.05 5 2.45 2 160 0 L 6.5 0 | M 6.5 4 L 3.9 3.85 A 3.9 1.95 2.4 1.9 90 270 \
         A 4.3 2.1 2.2 2.05 -90 -10",
    ),
    ('b', 556, "M 1.5 10 L 1.5 0 | A 4.3 3.5 2.8 3.5 0 360"),
    ('c', 500, "A 3.9 3.5 2.6 3.5 40 320"),
    ('d', 556, "M 6.56 10 L 6.56 0 | A 3.76 3.5 2.8 3.5 0 360"),
    ('e', 556, "M 1.3 3.7 L 6.7 3.7 A 4 3.5 2.7 3.5 4 318"),
    (
        'f',
        278,
        "M 4.1 10 L 3.3 10 A 3.3 8.6 1.3 1.4 90 180 L 2 0 | M 0.5 7 L 3.8 7",
    ),
    (
        'g',
        556,
        "A 3.76 3.6 2.8 3.4 0 360 | M 6.56 7 L 6.56 -0.5 A 3.9 -0.5 2.66 2.4 0 -160",
    ),
    (
        'h',
        556,
        "M 1.5 10 L 1.5 0 | M 1.5 4.5 A 4 4.5 2.5 2.5 180 0 L 6.5 0",
    ),
    ('i', 222, "M 1.6 0 L 1.6 7 | A 1.6 9.4 0.3 0.3 0 360"),
    (
        'j',
        222,
        "M 1.6 7 L 1.6 -2 A 0.6 -2 1 1 0 -90 L 0 -3 | A 1.6 9.4 0.3 0.3 0 360",
    ),
    (
        'k',
        500,
        "M 1.5 10 L 1.5 0 | M 6.4 7 L 1.5 2.3 | M 3.3 4.03 L 6.7 0",
    ),
    ('l', 222, "M 1.6 0 L 1.6 10"),
    (
        'm',
        833,
        "M 1.5 0 L 1.5 7 | M 1.5 4.8 A 3.85 4.8 2.35 2.2 180 0 L 6.2 0 | M 6.2 4.8 \
         A 8.5 4.8 2.3 2.2 180 0 L 10.8 0",
    ),
    (
        'n',
        556,
        "M 1.5 0 L 1.5 7 | M 1.5 4.5 A 4 4.5 2.5 2.5 180 0 L 6.5 0",
    ),
    ('o', 556, "A 4.03 3.5 2.75 3.5 0 360"),
    ('p', 556, "M 1.5 7 L 1.5 -3 | A 4.3 3.5 2.8 3.5 0 360"),
    ('q', 556, "M 6.56 7 L 6.56 -3 | A 3.76 3.5 2.8 3.5 0 360"),
    (
        'r',
        333,
        "M 1.5 0 L 1.5 7 | M 1.5 4.2 A 4.1 4.2 2.6 2.8 180 95 L 4.5 7",
    ),
    (
        's',
        500,
        "A 3.62 5.25 2.2 1.75 30 250 A 3.62 1.75 2.4 1.75 70 -150",
    ),
    (
        't',
        278,
        "M 2 9.3 L 2 1.2 A 3.2 1.2 1.2 1.2 180 270 L 3.8 0 | M 0.4 7 L 3.7 7",
    ),
    (
        'u',
        556,
        "M 1.5 7 L 1.5 2.5 A 4 2.5 2.5 2.5 180 360 | M 6.5 7 L 6.5 0",
    ),
    ('v', 500, "M 0.7 7 L 3.62 0 L 6.55 7"),
    ('w', 722, "M 0.5 7 L 2.9 0 L 5.24 7 L 7.6 0 L 10 7"),
    ('x', 500, "M 1 7 L 6.25 0 | M 6.25 7 L 1 0"),
    (
        'y',
        500,
        "M 0.8 7 L 3.7 0 | M 6.5 7 L 3 -2.2 L 2.4 -2.9 L 1.2 -3",
    ),
    ('z', 500, "M 1.2 7 L 6 7 L 1.1 0 L 6.2 0"),
    (
        '{',
        334,
        "M 3.9 10.3 A 3.9 8.9 1.2 1.4 90 180 L 2.7 5 L 1.4 3.6 L 2.7 2.2 L 2.7 -1.5 \
         A 3.9 -1.5 1.2 1.4 180 270",
    ),
    ('|', 260, "M 1.88 10.3 L 1.88 -2.9"),
    (
        '}',
        334,
        "M 0.94 10.3 A 0.94 8.9 1.2 1.4 90 0 L 2.14 5 L 3.44 3.6 L 2.14 2.2 L 2.14 -1.5 \
         A 0.94 -1.5 1.2 1.4 0 -90",
    ),
    (
        '~',
        584,
        "A 2.75 3.6 1.45 1.1 180 0 A 5.65 3.6 1.45 1.1 180 360",
    ),
    (
        '±',
        584,
        "M 4.23 2.5 L 4.23 8.3 | M 1.3 5.4 L 7.17 5.4 | M 1.3 0.6 L 7.17 0.6",
    ),
    ('×', 584, "M 1.8 1.4 L 6.67 6.4 | M 6.67 1.4 L 1.8 6.4"),
    ('°', 400, "A 2.9 8.6 1.3 1.3 0 360"),
    (
        'µ',
        556,
        "M 1.5 7 L 1.5 -3 | M 1.5 2.5 A 4 2.5 2.5 2.5 180 360 | M 6.5 7 L 6.5 0",
    ),
    ('–', 556, "M 0.3 3.9 L 7.76 3.9"),
    ('—', 1000, "M 0.3 3.9 L 14.2 3.9"),
];

/// Advance and strokes of the box drawn for characters outside the font.
const MISSING: (u16, &str) = (556, "M 1.2 0 L 1.2 10 L 6.8 10 L 6.8 0 L 1.2 0");

/// A parsed glyph: advance in glyph units and its strokes.
struct Glyph {
    advance: f64,
    strokes: Vec<Vec<Point>>,
}

struct Font {
    ascii: Vec<Glyph>,
    extra: Vec<(char, Glyph)>,
    missing: Glyph,
    /// Control characters take no room and draw nothing (the SVG writer drops them).
    control: Glyph,
}

fn font() -> &'static Font {
    static FONT: OnceLock<Font> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut ascii = Vec::with_capacity(95);
        let mut extra = Vec::new();
        for &(c, adv, src) in GLYPHS {
            let g = parse_glyph(adv, src);
            if c.is_ascii() {
                debug_assert_eq!(c as usize - 32, ascii.len(), "ASCII glyphs in order");
                ascii.push(g);
            } else {
                extra.push((c, g));
            }
        }
        Font {
            ascii,
            extra,
            missing: parse_glyph(MISSING.0, MISSING.1),
            control: parse_glyph(0, ""),
        }
    })
}

fn glyph(c: char) -> &'static Glyph {
    let f = font();
    if c.is_control() {
        return &f.control;
    }
    let code = c as usize;
    if let Some(g) = code.checked_sub(32).and_then(|i| f.ascii.get(i)) {
        return g;
    }
    f.extra
        .iter()
        .find(|(e, _)| *e == c)
        .map_or(&f.missing, |(_, g)| g)
}

fn num(toks: &mut std::str::SplitWhitespace) -> f64 {
    toks.next().and_then(|t| t.parse().ok()).unwrap_or(0.0)
}

fn parse_glyph(advance_milli: u16, src: &str) -> Glyph {
    let mut strokes: Vec<Vec<Point>> = Vec::new();
    let mut cur: Vec<Point> = Vec::new();
    let mut toks = src.split_whitespace();
    while let Some(op) = toks.next() {
        match op {
            "M" => {
                if cur.len() > 1 {
                    strokes.push(std::mem::take(&mut cur));
                }
                cur.clear();
                let (x, y) = (num(&mut toks), num(&mut toks));
                cur.push((x, y));
            }
            "L" => {
                let (x, y) = (num(&mut toks), num(&mut toks));
                cur.push((x, y));
            }
            "A" => {
                let (cx, cy, rx, ry) = (
                    num(&mut toks),
                    num(&mut toks),
                    num(&mut toks),
                    num(&mut toks),
                );
                let (a0, a1) = (num(&mut toks), num(&mut toks));
                let n = ((a1 - a0).abs() / 12.0).ceil().max(2.0) as usize;
                for i in 0..=n {
                    let a = (a0 + (a1 - a0) * i as f64 / n as f64).to_radians();
                    cur.push((cx + rx * a.cos(), cy + ry * a.sin()));
                }
            }
            _ => {
                if cur.len() > 1 {
                    strokes.push(std::mem::take(&mut cur));
                }
                cur.clear();
            }
        }
    }
    if cur.len() > 1 {
        strokes.push(cur);
    }
    Glyph {
        advance: f64::from(advance_milli) * EM_UNITS / 1000.0,
        strokes,
    }
}

/// Advance width of `text` at font size `size`, in pixels.
pub fn text_width(text: &str, size: f64) -> f64 {
    let units: f64 = text.chars().map(|c| glyph(c).advance).sum();
    units * size / EM_UNITS
}

/// Height of capitals above the baseline at font size `size`, in pixels.
pub fn cap_height(size: f64) -> f64 {
    10.0 * size / EM_UNITS
}

/// Depth of descenders below the baseline at font size `size`, in pixels.
pub fn descent(size: f64) -> f64 {
    3.0 * size / EM_UNITS
}

/// Stroke width of text at font size `size`, in pixels.
pub fn stroke_width(size: f64, bold: bool) -> f64 {
    let w = if bold { WEIGHT_BOLD } else { WEIGHT_REGULAR };
    (w * size / EM_UNITS).max(if bold { 1.25 } else { 0.9 })
}

/// The centre lines of a text's glyphs in pixel coordinates, laid out from its anchor.
pub fn text_strokes(t: &Text) -> Vec<Vec<Point>> {
    let s = t.size / EM_UNITS;
    let width = text_width(&t.text, t.size);
    let mut pen = match t.anchor {
        Anchor::Start => 0.0,
        Anchor::Middle => -width / 2.0,
        Anchor::End => -width,
    };
    let mut out = Vec::new();
    for c in t.text.chars() {
        let g = glyph(c);
        // Each glyph starts on a whole pixel, so repeated glyphs rasterise identically.
        let (ox, oy) = if t.vertical {
            (t.x.round(), (t.y - pen).round())
        } else {
            ((t.x + pen).round(), t.y.round())
        };
        for stroke in &g.strokes {
            out.push(
                stroke
                    .iter()
                    .map(|&(gx, gy)| {
                        if t.vertical {
                            (ox - gy * s, oy - gx * s)
                        } else {
                            (ox + gx * s, oy - gy * s)
                        }
                    })
                    .collect(),
            );
        }
        pen += g.advance * s;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_printable_ascii_have_glyphs() {
        for code in 32u8..127 {
            let c = code as char;
            let g = glyph(c);
            assert!(!std::ptr::eq(g, &font().missing), "{c:?} missing");
            if c != ' ' {
                assert!(!g.strokes.is_empty(), "{c:?} has no strokes");
            }
        }
        assert!(std::ptr::eq(glyph('\u{263a}'), &font().missing));
    }

    #[test]
    fn widths_follow_helvetica() {
        assert!((text_width("0", 1000.0 / EM_UNITS * EM_UNITS) - 556.0).abs() < 1e-9);
        let w = text_width("Hi!", 14.5);
        assert!((w - (0.722 + 0.222 + 0.278) * 14.5).abs() < 1e-9);
    }

    #[test]
    fn glyphs_stay_in_their_cell() {
        for &(c, adv, src) in GLYPHS {
            let g = parse_glyph(adv, src);
            for p in g.strokes.iter().flatten() {
                assert!(p.0 > -1.5 && p.0 < g.advance + 1.5, "{c:?} x {p:?}");
                assert!(p.1 > -3.5 && p.1 < 10.9, "{c:?} y {p:?}");
            }
        }
    }
}
