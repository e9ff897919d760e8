//! Anti-aliased rasteriser: paints a [`Scene`] into an opaque RGB [`Pixmap`].
//!
//! Every primitive is first turned into polygons: fills as they are, strokes as one quad
//! per segment plus a disc (round join or cap) at each vertex, dashes split off along the
//! path first, text as strokes of the built-in font. The polygons of one primitive are
//! then rasterised together by exact-area coverage accumulation: each edge deposits, in
//! the cells it crosses, the signed area it encloses to its right, and a running sum
//! along each row gives every pixel's covered fraction. Summed coverage is clamped to 1
//! (the union of overlapping pieces; non-zero winding), rounded to [`LEVELS`] steps
//! (invisible, and it makes edges repeat exactly, which PNG compression rewards), then
//! blended once with the primitive's colour, so a translucent stroke does not darken
//! where its pieces overlap.
//!
//! The accumulation buffer spans only the primitive's bounding box (clipped to the
//! canvas), so cost follows the area actually drawn. Edges left or right of the canvas
//! are clamped onto its border, which leaves the visible coverage exact.

use super::color::Color;
use super::font;
use super::scene::rect_drawable;
use super::scene::{Item, Point, Scene, Stroke, circle_drawable, finite_runs, finite_vertices};
use std::f64::consts::PI;

/// An opaque 8-bit RGB image, rows top to bottom, `data.len() == 3 * width * height`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pixmap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels as `r, g, b` bytes, row-major.
    pub data: Vec<u8>,
}

impl Pixmap {
    /// A pixmap filled with `background` (a translucent colour is composed over white).
    pub fn new(width: u32, height: u32, background: Color) -> Pixmap {
        let bg = Color::lerp(
            Color::WHITE,
            background.with_alpha(255),
            background.opacity(),
        );
        let data = [bg.r, bg.g, bg.b].repeat(width as usize * height as usize);
        Pixmap {
            width,
            height,
            data,
        }
    }

    /// The pixel at `(x, y)`, if inside.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
}

/// Rasterises a scene.
pub fn render(scene: &Scene) -> Pixmap {
    let mut pm = Pixmap::new(scene.width, scene.height, scene.background);
    let mut r = Rasterizer::default();
    for item in &scene.items {
        match item {
            Item::Polyline { points, stroke } => {
                if stroke.is_visible() {
                    let mut polys = Vec::new();
                    for run in finite_runs(points) {
                        stroke_polys(&run, stroke, false, &mut polys);
                    }
                    r.fill(&mut pm, &polys, stroke.color);
                }
            }
            Item::Polygon {
                points,
                fill,
                stroke,
            } => {
                let pts = finite_vertices(points);
                if pts.len() >= 2 {
                    r.fill(&mut pm, std::slice::from_ref(&pts), *fill);
                    outline(&mut r, &mut pm, &pts, stroke.as_ref());
                }
            }
            Item::Rect {
                x,
                y,
                w,
                h,
                fill,
                stroke,
            } => {
                if rect_drawable(*x, *y, *w, *h) {
                    let pts = vec![(*x, *y), (x + w, *y), (x + w, y + h), (*x, y + h)];
                    if let Some(f) = fill {
                        r.fill(&mut pm, std::slice::from_ref(&pts), *f);
                    }
                    outline(&mut r, &mut pm, &pts, stroke.as_ref());
                }
            }
            Item::Circle {
                cx,
                cy,
                r: rad,
                fill,
                stroke,
            } => {
                if circle_drawable(*cx, *cy, *rad) {
                    let pts = circle_points((*cx, *cy), *rad);
                    if let Some(f) = fill {
                        r.fill(&mut pm, std::slice::from_ref(&pts), *f);
                    }
                    outline(&mut r, &mut pm, &pts, stroke.as_ref());
                }
            }
            Item::Text(t) => {
                if t.is_drawable() && t.color.a > 0 {
                    let st = Stroke::solid(t.color, font::stroke_width(t.size, t.bold));
                    let mut polys = Vec::new();
                    for s in font::text_strokes(t) {
                        stroke_polys(&s, &st, false, &mut polys);
                    }
                    r.fill(&mut pm, &polys, t.color);
                }
            }
        }
    }
    pm
}

fn outline(r: &mut Rasterizer, pm: &mut Pixmap, pts: &[Point], stroke: Option<&Stroke>) {
    if let Some(st) = stroke.filter(|s| s.is_visible()) {
        let mut polys = Vec::new();
        stroke_polys(pts, st, true, &mut polys);
        r.fill(pm, &polys, st.color);
    }
}

/// Vertices of a polygon approximating a circle finely enough that its edge is within
/// a small fraction of a pixel of the true circle.
fn circle_points(c: Point, r: f64) -> Vec<Point> {
    let n = (PI * r.sqrt() * 4.0).ceil().clamp(8.0, 256.0) as usize;
    // Place vertices slightly outside so the polygon's area matches the circle's.
    let rr = r * (2.0 * PI / (n as f64 * (2.0 * PI / n as f64).sin())).sqrt();
    (0..n)
        .map(|i| {
            let a = 2.0 * PI * i as f64 / n as f64;
            (c.0 + rr * a.cos(), c.1 + rr * a.sin())
        })
        .collect()
}

fn signed_area(p: &[Point]) -> f64 {
    let mut a = 0.0;
    for i in 0..p.len() {
        let (x0, y0) = p[i];
        let (x1, y1) = p[(i + 1) % p.len()];
        a += x0 * y1 - x1 * y0;
    }
    a / 2.0
}

/// Pushes a polygon with positive signed area, so that pieces of one stroke add up.
fn push_oriented(out: &mut Vec<Vec<Point>>, mut p: Vec<Point>) {
    if signed_area(&p) < 0.0 {
        p.reverse();
    }
    out.push(p);
}

/// Splits a path into its dashes (each an open path) by an on/off pattern.
fn dash_pieces(path: &[Point], pattern: &[f64]) -> Vec<Vec<Point>> {
    let mut pieces = Vec::new();
    let Some(&first) = path.first() else {
        return pieces;
    };
    let mut k = 0;
    let mut left = pattern[0];
    let mut on = true;
    let mut cur = vec![first];
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut pos = 0.0;
        while len - pos > left {
            pos += left;
            let t = if len > 0.0 { pos / len } else { 0.0 };
            let p = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            if on {
                cur.push(p);
                pieces.push(std::mem::take(&mut cur));
            } else {
                cur = vec![p];
            }
            on = !on;
            k = (k + 1) % pattern.len();
            left = pattern[k];
        }
        left -= len - pos;
        if on {
            cur.push(b);
        }
    }
    if on && !cur.is_empty() {
        pieces.push(cur);
    }
    pieces
}

/// Most dash periods drawn along one path.
const MAX_DASHES: f64 = 100_000.0;

/// Appends the polygons that cover `points` stroked with `stroke` (round joins and caps).
fn stroke_polys(points: &[Point], stroke: &Stroke, closed: bool, out: &mut Vec<Vec<Point>>) {
    let hw = stroke.width / 2.0;
    let mut path = points.to_vec();
    if closed && path.len() > 1 {
        path.push(path[0]);
    }
    let length: f64 = path
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum();
    let pieces = match stroke.dash_pattern() {
        // A pattern so fine it would make more than MAX_DASHES dashes draws solid.
        Some(p) if length / p.iter().sum::<f64>() <= MAX_DASHES => dash_pieces(&path, &p),
        _ => vec![path],
    };
    for piece in pieces {
        let mut pts: Vec<Point> = Vec::with_capacity(piece.len());
        for p in piece {
            if pts
                .last()
                .is_none_or(|q: &Point| (p.0 - q.0).abs() + (p.1 - q.1).abs() > 1e-9)
            {
                pts.push(p);
            }
        }
        let Some(&first) = pts.first() else { continue };
        if pts.len() == 1 {
            push_oriented(out, circle_points(first, hw));
            continue;
        }
        let mut normals = Vec::with_capacity(pts.len() - 1);
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = (dx * dx + dy * dy).sqrt();
            let n = (-dy / len * hw, dx / len * hw);
            normals.push(n);
            push_oriented(
                out,
                vec![
                    (a.0 + n.0, a.1 + n.1),
                    (b.0 + n.0, b.1 + n.1),
                    (b.0 - n.0, b.1 - n.1),
                    (a.0 - n.0, a.1 - n.1),
                ],
            );
        }
        let last = pts.len() - 1;
        let is_loop =
            closed && (pts[0].0 - pts[last].0).abs() + (pts[0].1 - pts[last].1).abs() < 1e-9;
        for (i, &p) in pts.iter().enumerate() {
            let turn = if i > 0 && i < last {
                Some((normals[i - 1], normals[i]))
            } else if is_loop && i == 0 {
                Some((normals[last - 1], normals[0]))
            } else if is_loop {
                continue;
            } else {
                None
            };
            match turn {
                // A gentle turn: the two wedges between the quads stand in for the disc.
                Some((n0, n1)) if n0.0 * n1.0 + n0.1 * n1.1 > hw * hw * 0.94 => {
                    push_oriented(
                        out,
                        vec![p, (p.0 + n0.0, p.1 + n0.1), (p.0 + n1.0, p.1 + n1.1)],
                    );
                    push_oriented(
                        out,
                        vec![p, (p.0 - n0.0, p.1 - n0.1), (p.0 - n1.0, p.1 - n1.1)],
                    );
                }
                _ => push_oriented(out, circle_points(p, hw)),
            }
        }
    }
}

/// Coverage is rounded to multiples of `1 / LEVELS`.
pub const LEVELS: f32 = 64.0;

/// Coverage accumulation scratch, reused across primitives.
///
/// Between fills `acc` is all zeros: each fill clears exactly the cells it touched,
/// which `lo..=hi` record per row, and sweeps only those spans.
#[derive(Default)]
struct Rasterizer {
    acc: Vec<f32>,
    lo: Vec<usize>,
    hi: Vec<usize>,
    w: usize,
    h: usize,
    stride: usize,
}

impl Rasterizer {
    /// Fills the union of `polys` with `color`.
    fn fill(&mut self, pm: &mut Pixmap, polys: &[Vec<Point>], color: Color) {
        if color.a == 0 {
            return;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in polys.iter().flatten() {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        let bx0 = x0.floor().max(0.0) as usize;
        let by0 = y0.floor().max(0.0) as usize;
        let bx1 = (x1.ceil().max(0.0) as usize).min(pm.width as usize);
        let by1 = (y1.ceil().max(0.0) as usize).min(pm.height as usize);
        if bx1 <= bx0 || by1 <= by0 {
            return;
        }
        self.w = bx1 - bx0;
        self.h = by1 - by0;
        self.stride = self.w + 2;
        if self.acc.len() < self.stride * self.h {
            self.acc.resize(self.stride * self.h, 0.0);
        }
        self.lo.clear();
        self.lo.resize(self.h, usize::MAX);
        self.hi.clear();
        self.hi.resize(self.h, 0);
        let (ox, oy) = (bx0 as f64, by0 as f64);
        for poly in polys {
            let n = poly.len();
            for i in 0..n {
                let a = poly[i];
                let b = poly[(i + 1) % n];
                self.edge(
                    ((a.0 - ox) as f32, (a.1 - oy) as f32),
                    ((b.0 - ox) as f32, (b.1 - oy) as f32),
                );
            }
        }
        let alpha = color.opacity() as f32;
        let src = [f32::from(color.r), f32::from(color.g), f32::from(color.b)];
        let pw = pm.width as usize;
        for row in 0..self.h {
            let (lo, hi) = (self.lo[row], self.hi[row]);
            if lo > hi {
                continue;
            }
            // Past `hi` the running sum is the row's total, zero unless the shape runs
            // into the box's right side, where `hi` reaches the clamp column `w`.
            let cells = &mut self.acc[row * self.stride..(row + 1) * self.stride];
            let end = hi.min(self.w - 1);
            let mut off = 3 * ((by0 + row) * pw + bx0 + lo);
            let mut sum = 0.0f32;
            let span: &[f32] = if lo < self.w { &cells[lo..=end] } else { &[] };
            for &v in span {
                sum += v;
                let a = (sum.abs().min(1.0) * alpha * LEVELS).round() / LEVELS;
                if a >= 1.0 / 512.0 {
                    let px = &mut pm.data[off..off + 3];
                    if a >= 1.0 - 1.0 / 512.0 {
                        px.copy_from_slice(&[color.r, color.g, color.b]);
                    } else {
                        for (d, s) in px.iter_mut().zip(src) {
                            let v = f32::from(*d);
                            *d = (v + (s - v) * a).round() as u8;
                        }
                    }
                }
                off += 3;
            }
            cells[lo..=(hi + 1).min(self.stride - 1)].fill(0.0);
        }
    }

    /// Adds one polygon edge in box-local coordinates, clamping the parts left and right
    /// of the box onto its sides.
    fn edge(&mut self, a: (f32, f32), b: (f32, f32)) {
        if a.1 == b.1 || !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite())
        {
            return;
        }
        let wmax = self.w as f32;
        let at = |t: f32| {
            let p = if t <= 0.0 {
                a
            } else if t >= 1.0 {
                b
            } else {
                (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
            };
            (p.0.clamp(0.0, wmax), p.1)
        };
        let mut ts = [0.0f32, 1.0, 1.0, 1.0];
        let mut n = 1;
        for bound in [0.0, wmax] {
            if (a.0 < bound) != (b.0 < bound) {
                let t = (bound - a.0) / (b.0 - a.0);
                if t > 0.0 && t < 1.0 {
                    ts[n] = t;
                    n += 1;
                }
            }
        }
        ts[n] = 1.0;
        n += 1;
        ts[1..n - 1].sort_by(f32::total_cmp);
        for i in 0..n - 1 {
            self.segment(at(ts[i]), at(ts[i + 1]));
        }
    }

    /// Adds a segment lying within `0 <= x <= w`.
    fn segment(&mut self, p: (f32, f32), q: (f32, f32)) {
        if p.1 == q.1 {
            return;
        }
        let (dir, p, q) = if p.1 < q.1 {
            (1.0f32, p, q)
        } else {
            (-1.0, q, p)
        };
        let dxdy = (q.0 - p.0) / (q.1 - p.1);
        let ystart = p.1.max(0.0);
        let yend = q.1.min(self.h as f32);
        if ystart >= yend {
            return;
        }
        let wmax = self.w as f32;
        let mut x = (p.0 + (ystart - p.1) * dxdy).clamp(0.0, wmax);
        let row0 = ystart as usize;
        let row1 = (yend.ceil() as usize).min(self.h);
        for row in row0..row1 {
            let ytop = (row as f32).max(ystart);
            let ybot = ((row + 1) as f32).min(yend);
            let dy = ybot - ytop;
            if dy <= 0.0 {
                continue;
            }
            let xnext = (x + dxdy * dy).clamp(0.0, wmax);
            let d = dy * dir;
            let (xa, xb) = if x < xnext { (x, xnext) } else { (xnext, x) };
            let base = row * self.stride;
            let xa_floor = xa.floor();
            let ia = xa_floor as usize;
            let xb_ceil = xb.ceil();
            let ib = xb_ceil as usize;
            let acc = &mut self.acc[base..base + self.stride];
            self.lo[row] = self.lo[row].min(ia);
            self.hi[row] = self.hi[row].max(ib.max(ia + 1));
            if ib <= ia + 1 {
                let xm = 0.5 * (x + xnext) - xa_floor;
                acc[ia] += d - d * xm;
                acc[ia + 1] += d * xm;
            } else {
                let s = 1.0 / (xb - xa);
                let fa = xa - xa_floor;
                let a0 = 0.5 * s * (1.0 - fa) * (1.0 - fa);
                let fb = xb - xb_ceil + 1.0;
                let am = 0.5 * s * fb * fb;
                acc[ia] += d * a0;
                if ib == ia + 2 {
                    acc[ia + 1] += d * (1.0 - a0 - am);
                } else {
                    let a1 = s * (1.5 - fa);
                    acc[ia + 1] += d * (a1 - a0);
                    for v in &mut acc[ia + 2..ib - 1] {
                        *v += d * s;
                    }
                    let a2 = a1 + (ib - ia - 3) as f32 * s;
                    acc[ib - 1] += d * (1.0 - a2 - am);
                }
                acc[ib] += d * am;
            }
            x = xnext;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::scene::Text;

    const RED: Color = Color::hex(0xff0000);

    #[test]
    fn pixel_aligned_rect_covers_exactly_its_pixels() {
        let mut s = Scene::new(40, 30);
        s.rect(10.0, 5.0, 12.0, 7.0, Some(RED), None);
        let pm = s.render();
        for y in 0..30 {
            for x in 0..40 {
                let inside = (10..22).contains(&x) && (5..12).contains(&y);
                let want = if inside { [255, 0, 0] } else { [255, 255, 255] };
                assert_eq!(pm.pixel(x, y), Some(want), "({x}, {y})");
            }
        }
    }

    #[test]
    fn half_pixel_rect_edge_blends_half() {
        let mut s = Scene::new(10, 10);
        s.rect(2.5, 2.0, 3.0, 4.0, Some(Color::BLACK), None);
        let pm = s.render();
        assert_eq!(pm.pixel(2, 3), Some([128, 128, 128]));
        assert_eq!(pm.pixel(3, 3), Some([0, 0, 0]));
        assert_eq!(pm.pixel(5, 3), Some([128, 128, 128]));
        assert_eq!(pm.pixel(6, 3), Some([255, 255, 255]));
    }

    #[test]
    fn horizontal_line_pixels_have_its_colour() {
        let mut s = Scene::new(60, 40);
        s.line((10.0, 20.5), (50.0, 20.5), Stroke::solid(RED, 1.0));
        let pm = s.render();
        for x in 11..50 {
            assert_eq!(pm.pixel(x, 20), Some([255, 0, 0]), "x {x}");
            assert_eq!(pm.pixel(x, 19), Some([255, 255, 255]));
            assert_eq!(pm.pixel(x, 21), Some([255, 255, 255]));
        }
    }

    #[test]
    fn shapes_beyond_the_canvas_are_clipped_exactly() {
        let mut s = Scene::new(20, 20);
        s.rect(-30.0, -30.0, 40.0, 80.0, Some(RED), None);
        s.polygon(
            vec![(15.0, -5.0), (40.0, -5.0), (40.0, 25.0), (15.0, 25.0)],
            Color::BLACK,
            None,
        );
        let pm = s.render();
        for y in 0..20 {
            assert_eq!(pm.pixel(9, y), Some([255, 0, 0]));
            assert_eq!(pm.pixel(10, y), Some([255, 255, 255]));
            assert_eq!(pm.pixel(14, y), Some([255, 255, 255]));
            assert_eq!(pm.pixel(15, y), Some([0, 0, 0]));
            assert_eq!(pm.pixel(19, y), Some([0, 0, 0]));
        }
    }

    #[test]
    fn translucent_overlapping_stroke_is_uniform() {
        let mut s = Scene::new(40, 40);
        let st = Stroke::solid(Color::BLACK.with_opacity(0.5), 6.0);
        s.polyline(
            vec![(5.0, 20.0), (20.0, 20.0), (20.0, 5.0), (5.0, 20.5)],
            st,
        );
        let pm = s.render();
        assert_eq!(pm.pixel(12, 20), pm.pixel(20, 20));
    }

    #[test]
    fn dashes_leave_gaps() {
        let mut s = Scene::new(100, 10);
        s.line(
            (0.0, 5.0),
            (100.0, 5.0),
            Stroke::dashed(RED, 2.0, &[10.0, 10.0]),
        );
        let pm = s.render();
        assert_eq!(pm.pixel(5, 5), Some([255, 0, 0]));
        assert_eq!(pm.pixel(15, 5), Some([255, 255, 255]));
        assert_eq!(pm.pixel(25, 5), Some([255, 0, 0]));
    }

    #[test]
    fn text_draws_inside_its_box() {
        let mut s = Scene::new(200, 60);
        let t = Text::new(20.0, 40.0, "Hello, 42%", 20.0);
        let w = t.width();
        s.text(t);
        let pm = s.render();
        let (mut inside, mut outside) = (0, 0);
        for y in 0..60 {
            for x in 0..200 {
                if pm.pixel(x, y) != Some([255, 255, 255]) {
                    let xf = f64::from(x);
                    let yf = f64::from(y);
                    if (18.0..=22.0 + w).contains(&xf) && (24.0..=46.0).contains(&yf) {
                        inside += 1;
                    } else {
                        outside += 1;
                    }
                }
            }
        }
        assert!(inside > 100, "{inside}");
        assert_eq!(outside, 0);
    }

    #[test]
    fn non_finite_geometry_is_skipped() {
        let mut s = Scene::new(20, 20);
        s.polyline(
            vec![
                (1.0, 1.0),
                (4.0, 1.0),
                (f64::NAN, 3.0),
                (5.0, 5.0),
                (f64::INFINITY, 0.0),
            ],
            Stroke::solid(RED, 2.0),
        );
        s.circle(f64::NAN, 3.0, 4.0, Some(RED), None);
        s.rect(1.0, 1.0, f64::INFINITY, 3.0, Some(RED), None);
        s.polygon(vec![(f64::NAN, 0.0)], RED, None);
        s.text(Text::new(f64::NAN, 3.0, "x", 10.0));
        let pm = s.render();
        assert_eq!(pm.pixel(2, 1), Some([255, 0, 0]));
        assert_eq!(pm.pixel(10, 10), Some([255, 255, 255]));
        assert_eq!(s.to_svg().matches("<polyline").count(), 1);
    }
}
