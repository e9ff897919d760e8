//! Trajectory maps: world coordinates in metres, north up, equal aspect (one metre is
//! the same number of pixels along both axes). Filled areas (land, navigable water),
//! buoys, trajectories (solid for own USVs, dashed for targets' planned paths, grey
//! dots for a no-traffic baseline), start and goal markers, a legend, a scale bar and a
//! north arrow.
//!
//! The plot takes plain data (points in metres, east = x, north = y), not simulator
//! types, so it depends on nothing; the caller converts. Everything is clipped to the
//! map frame. Non-finite points are skipped (a trajectory breaks there; an area drops
//! the vertex); buoys and markers with a non-finite position are left out.

use super::chart::*;
use super::color::{Color, OKABE_ITO, series_color};
use super::font::cap_height;
use super::scene::{Anchor, Point, Scene, Stroke, Text, finite_runs, finite_vertices};

/// Default fill of land.
pub const LAND: Color = Color::hex(0xe6e0d0);
/// Default fill of navigable water.
pub const WATER: Color = Color::hex(0xdcebf6);
/// Colour of no-traffic baseline paths.
pub const BASELINE: Color = Color::hex(0x707070);

/// A filled area, e.g. land or the navigable water.
#[derive(Clone, Debug, PartialEq)]
pub struct MapArea {
    /// Legend name (empty: not in the legend; the first area of each name is listed).
    pub name: String,
    /// Outline in metres.
    pub polygon: Vec<(f64, f64)>,
    /// Fill colour.
    pub fill: Color,
    /// Outline colour, if outlined.
    pub stroke: Option<Color>,
}

impl MapArea {
    /// An area in `fill`, without outline.
    pub fn new(name: impl Into<String>, polygon: Vec<(f64, f64)>, fill: Color) -> MapArea {
        MapArea {
            name: name.into(),
            polygon,
            fill,
            stroke: None,
        }
    }

    /// Land: [`LAND`] with a darker outline.
    pub fn land(name: impl Into<String>, polygon: Vec<(f64, f64)>) -> MapArea {
        MapArea {
            name: name.into(),
            polygon,
            fill: LAND,
            stroke: Some(Color::hex(0xa89f88)),
        }
    }

    /// Navigable water: [`WATER`] with a blue outline.
    pub fn water(name: impl Into<String>, polygon: Vec<(f64, f64)>) -> MapArea {
        MapArea {
            name: name.into(),
            polygon,
            fill: WATER,
            stroke: Some(Color::hex(0x8db5d3)),
        }
    }
}

/// How a path is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathKind {
    /// A trajectory of one of our USVs: solid.
    Own,
    /// A target vessel's planned path: dashed.
    Planned,
    /// The no-traffic baseline path: grey dots.
    Baseline,
}

/// A path in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct MapPath {
    /// Legend name (empty: not in the legend).
    pub name: String,
    /// Points in metres.
    pub points: Vec<(f64, f64)>,
    /// Style.
    pub kind: PathKind,
    /// Colour; `None` takes the next palette colour ([`BASELINE`] for baselines).
    pub color: Option<Color>,
}

/// What a marker marks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerKind {
    /// A start position: open circle.
    Start,
    /// A goal: star.
    Goal,
}

/// A start or goal marker.
#[derive(Clone, Debug, PartialEq)]
pub struct MapMarker {
    /// Position in metres.
    pub pos: (f64, f64),
    /// Kind.
    pub kind: MarkerKind,
    /// Colour (e.g. of the vessel's path); `None` is dark grey.
    pub color: Option<Color>,
    /// Label written beside it (empty: none).
    pub label: String,
}

/// A buoy: a circle of `radius` metres (drawn at least a few pixels wide).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Buoy {
    /// Position in metres.
    pub pos: (f64, f64),
    /// Radius in metres.
    pub radius: f64,
}

/// A trajectory map; build with the methods, draw with [`MapPlot::scene`].
#[derive(Clone, Debug, PartialEq)]
pub struct MapPlot {
    /// Title above the map (empty: none).
    pub title: String,
    /// x axis label (default "east (m)").
    pub x_label: String,
    /// y axis label (default "north (m)").
    pub y_label: String,
    /// Areas, painted in order.
    pub areas: Vec<MapArea>,
    /// Buoys.
    pub buoys: Vec<Buoy>,
    /// Paths; baselines are painted first, then planned paths, then own trajectories.
    pub paths: Vec<MapPath>,
    /// Start and goal markers, painted over the paths.
    pub markers: Vec<MapMarker>,
    /// Shown world rectangle `(min, max)` in metres; `None` fits all content.
    pub view: Option<((f64, f64), (f64, f64))>,
    /// Fill of the map frame under the areas.
    pub background: Color,
    /// Canvas width in pixels (default 960).
    pub width: u32,
    /// Canvas height in pixels (default 720).
    pub height: u32,
}

impl MapPlot {
    /// An empty 960 x 720 map.
    pub fn new(title: impl Into<String>) -> MapPlot {
        MapPlot {
            title: title.into(),
            x_label: "east (m)".to_string(),
            y_label: "north (m)".to_string(),
            areas: Vec::new(),
            buoys: Vec::new(),
            paths: Vec::new(),
            markers: Vec::new(),
            view: None,
            background: Color::hex(0xfbfbfb),
            width: 960,
            height: 720,
        }
    }

    /// With this canvas size.
    pub fn size(mut self, width: u32, height: u32) -> MapPlot {
        self.width = width;
        self.height = height;
        self
    }

    /// Showing exactly this world rectangle (widened on one axis to keep equal aspect).
    pub fn view(mut self, min: (f64, f64), max: (f64, f64)) -> MapPlot {
        self.view = Some((min, max));
        self
    }

    /// With this fill of the map frame under the areas (e.g. [`LAND`] when the areas
    /// given are the water).
    pub fn background(mut self, color: Color) -> MapPlot {
        self.background = color;
        self
    }

    /// With one more area.
    pub fn area(mut self, area: MapArea) -> MapPlot {
        self.areas.push(area);
        self
    }

    /// With one more buoy.
    pub fn buoy(mut self, pos: (f64, f64), radius: f64) -> MapPlot {
        self.buoys.push(Buoy { pos, radius });
        self
    }

    /// With one more path.
    pub fn path(
        mut self,
        name: impl Into<String>,
        kind: PathKind,
        points: Vec<(f64, f64)>,
    ) -> MapPlot {
        self.paths.push(MapPath {
            name: name.into(),
            points,
            kind,
            color: None,
        });
        self
    }

    /// With one more marker.
    pub fn marker(
        mut self,
        kind: MarkerKind,
        pos: (f64, f64),
        color: Option<Color>,
        label: impl Into<String>,
    ) -> MapPlot {
        self.markers.push(MapMarker {
            pos,
            kind,
            color,
            label: label.into(),
        });
        self
    }

    /// Colour of each path.
    fn path_colors(&self) -> Vec<Color> {
        let mut next = 0;
        self.paths
            .iter()
            .map(|p| match (p.color, p.kind) {
                (Some(c), _) => c,
                (None, PathKind::Baseline) => BASELINE,
                (None, _) => {
                    next += 1;
                    series_color(next - 1)
                }
            })
            .collect()
    }

    fn stroke_of(kind: PathKind, color: Color) -> Stroke {
        match kind {
            PathKind::Own => Stroke::solid(color, 2.4),
            PathKind::Planned => Stroke::dashed(color, 1.8, &[7.0, 5.0]),
            PathKind::Baseline => Stroke::dashed(color, 2.6, &[0.0, 5.0]),
        }
    }

    /// World bounds of the content (or the view), before fitting.
    fn world_bounds(&self) -> Option<((f64, f64), (f64, f64))> {
        if let Some(((x0, y0), (x1, y1))) = self.view {
            let (x0, x1) = sanitize_range(x0, x1);
            let (y0, y1) = sanitize_range(y0, y1);
            return Some(((x0, y0), (x1, y1)));
        }
        let mut pts: Vec<Point> = Vec::new();
        for a in &self.areas {
            pts.extend(finite_vertices(&a.polygon));
        }
        for p in &self.paths {
            pts.extend(finite_vertices(&p.points));
        }
        for b in &self.buoys {
            let r = if b.radius.is_finite() {
                b.radius.abs()
            } else {
                0.0
            };
            pts.extend(finite_vertices(&[
                (b.pos.0 - r, b.pos.1 - r),
                (b.pos.0 + r, b.pos.1 + r),
            ]));
        }
        pts.extend(finite_vertices(
            &self.markers.iter().map(|m| m.pos).collect::<Vec<_>>(),
        ));
        let first = *pts.first()?;
        let (mut lo, mut hi) = (first, first);
        for &(x, y) in &pts {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        let pad = 0.03 * (hi.0 - lo.0).max(hi.1 - lo.1).max(1.0);
        let (x0, x1) = sanitize_range(lo.0 - pad, hi.0 + pad);
        let (y0, y1) = sanitize_range(lo.1 - pad, hi.1 + pad);
        Some(((x0, y0), (x1, y1)))
    }

    fn legend(&self) -> Vec<LegendEntry> {
        let mut out: Vec<LegendEntry> = Vec::new();
        let colors = self.path_colors();
        for kind in [PathKind::Own, PathKind::Planned, PathKind::Baseline] {
            for (p, &c) in self.paths.iter().zip(&colors) {
                if p.kind == kind && !p.name.is_empty() {
                    out.push(LegendEntry {
                        label: p.name.clone(),
                        swatch: Swatch::Line(Self::stroke_of(kind, c)),
                    });
                }
            }
        }
        if self.markers.iter().any(|m| m.kind == MarkerKind::Start) {
            out.push(LegendEntry {
                label: "start".into(),
                swatch: Swatch::Dot(Color::WHITE, INK),
            });
        }
        if self.markers.iter().any(|m| m.kind == MarkerKind::Goal) {
            out.push(LegendEntry {
                label: "goal".into(),
                swatch: Swatch::Star(INK),
            });
        }
        if !self.buoys.is_empty() {
            out.push(LegendEntry {
                label: "buoy".into(),
                swatch: Swatch::Dot(OKABE_ITO[1], BUOY_EDGE),
            });
        }
        for a in &self.areas {
            if !a.name.is_empty() && !out.iter().any(|e| e.label == a.name) {
                out.push(LegendEntry {
                    label: a.name.clone(),
                    swatch: Swatch::Patch(a.fill, a.stroke),
                });
            }
        }
        out
    }

    /// The map frame: plot rectangle and the world rectangle it shows, equal aspect.
    pub fn frame(&self) -> Frame {
        self.layout().0
    }

    fn layout(&self) -> (Frame, Ticks, Ticks, Vec<LegendEntry>) {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let ((wx0, wy0), (wx1, wy1)) = self.world_bounds().unwrap_or(((0.0, 0.0), (100.0, 100.0)));
        let legend = self.legend();
        let lw = legend_width(&legend);
        let (_, top) = title_block(&self.title);
        let bottom = h - x_axis_room(&self.x_label, 1);
        let yt0 = ticks_within(wy0, wy1, (((bottom - top) / 80.0) as usize).clamp(2, 10));
        let left = PAD
            + y_label_room(&self.y_label)
            + widest(&yt0.labels(), TICK_SIZE)
            + TICK_GAP
            + TICK_LEN;
        let right = w - PAD - if lw > 0.0 { lw + 24.0 } else { 12.0 };
        let (aw, ah) = ((right - left).max(10.0), (bottom - top).max(10.0));
        let (ww, wh) = (wx1 - wx0, wy1 - wy0);
        let scale = (aw / ww).min(ah / wh);
        // Widen the world rectangle on the slack axis so it fills the available area.
        let (cx, cy) = ((wx0 + wx1) / 2.0, (wy0 + wy1) / 2.0);
        let (hw, hh) = (aw / scale / 2.0, ah / scale / 2.0);
        let frame = Frame {
            left,
            top,
            right: left + aw,
            bottom: top + ah,
            x_lo: cx - hw,
            x_hi: cx + hw,
            y_lo: cy - hh,
            y_hi: cy + hh,
        };
        let xt = ticks_within(frame.x_lo, frame.x_hi, ((aw / 110.0) as usize).clamp(2, 10));
        let yt = ticks_within(frame.y_lo, frame.y_hi, ((ah / 80.0) as usize).clamp(2, 10));
        (frame, xt, yt, legend)
    }

    /// The map as a scene.
    pub fn scene(&self) -> Scene {
        let (f, xt, yt, legend) = self.layout();
        let rect = f.rect();
        let mut scene = Scene::new(self.width, self.height);
        let to_px = |p: (f64, f64)| (f.x_px(p.0), f.y_px(p.1));
        let scale = f.width() / (f.x_hi - f.x_lo);
        scene.rect(
            f.left,
            f.top,
            f.width(),
            f.height(),
            Some(self.background),
            None,
        );

        for a in &self.areas {
            let poly: Vec<Point> = finite_vertices(&a.polygon).into_iter().map(to_px).collect();
            let clipped = clip_polygon(&poly, rect);
            if clipped.len() >= 3 {
                scene.polygon(clipped, a.fill, None);
            }
            if let Some(sc) = a.stroke {
                let mut ring = poly.clone();
                if let Some(&p0) = poly.first() {
                    ring.push(p0);
                }
                for piece in clip_polyline(&ring, rect) {
                    scene.polyline(piece, Stroke::solid(sc, 1.2));
                }
            }
        }
        for b in &self.buoys {
            let (x, y) = to_px(b.pos);
            let r = if b.radius.is_finite() {
                (b.radius.abs() * scale).max(3.5)
            } else {
                3.5
            };
            if x.is_finite()
                && y.is_finite()
                && x >= rect.0
                && x <= rect.2
                && y >= rect.1
                && y <= rect.3
            {
                scene.circle(
                    x,
                    y,
                    r,
                    Some(OKABE_ITO[1]),
                    Some(Stroke::solid(BUOY_EDGE, 1.0)),
                );
            }
        }
        let colors = self.path_colors();
        for kind in [PathKind::Baseline, PathKind::Planned, PathKind::Own] {
            for (p, &c) in self.paths.iter().zip(&colors) {
                if p.kind != kind {
                    continue;
                }
                let st = Self::stroke_of(kind, c);
                let px: Vec<Point> = p.points.iter().map(|&q| to_px(q)).collect();
                for run in finite_runs(&px) {
                    for piece in clip_polyline(&run, rect) {
                        scene.polyline(piece, st.clone());
                    }
                }
            }
        }
        for m in &self.markers {
            let (x, y) = to_px(m.pos);
            if !(x.is_finite()
                && y.is_finite()
                && x >= rect.0
                && x <= rect.2
                && y >= rect.1
                && y <= rect.3)
            {
                continue;
            }
            let c = m.color.unwrap_or(INK);
            match m.kind {
                MarkerKind::Start => {
                    scene.circle(x, y, 5.5, Some(Color::WHITE), Some(Stroke::solid(c, 2.2)))
                }
                MarkerKind::Goal => {
                    scene.polygon(star((x, y), 8.5), c, Some(Stroke::solid(INK, 1.0)))
                }
            }
            if !m.label.is_empty() {
                scene.text(Text::new(x + 10.0, y - 8.0, m.label.clone(), NOTE_SIZE).color(INK));
            }
        }

        scene.rect(
            f.left,
            f.top,
            f.width(),
            f.height(),
            None,
            Some(Stroke::solid(AXIS, 1.2)),
        );
        draw_y_ticks(&mut scene, &f, &yt, false);
        draw_x_ticks(&mut scene, &f, &xt, false);
        draw_scale_bar(&mut scene, &f, scale);
        draw_north_arrow(&mut scene, &f);
        draw_y_label(&mut scene, &self.y_label, &f);
        draw_x_label(&mut scene, &self.x_label, &f);
        draw_title(&mut scene, &self.title, (f.left + f.right) / 2.0);
        if !legend.is_empty() {
            draw_legend(&mut scene, f.right + 24.0, f.top, &legend);
        }
        if self.world_bounds().is_none() {
            draw_no_data(&mut scene, &f);
        }
        scene
    }
}

/// Outline of buoys.
const BUOY_EDGE: Color = Color::hex(0x6b4a00);

/// The largest 1, 2 or 5 times a power of ten not above `v`.
fn floor_125(v: f64) -> f64 {
    let mag = 10f64.powf(v.log10().floor());
    let f = v / mag;
    mag * if f >= 5.0 {
        5.0
    } else if f >= 2.0 {
        2.0
    } else {
        1.0
    }
}

/// A scale bar about a fifth of the map wide, bottom left, on a white backing.
fn draw_scale_bar(scene: &mut Scene, f: &Frame, px_per_m: f64) {
    let len = floor_125(f.width() * 0.22 / px_per_m);
    if !(len.is_finite() && len > 0.0) {
        return;
    }
    let px = len * px_per_m;
    let label = if len >= 1000.0 {
        format!(
            "{} km",
            format_number(len / 1000.0, decimals_for(len / 1000.0), "")
        )
    } else {
        format!("{} m", format_number(len, decimals_for(len), ""))
    };
    let (x0, y) = (f.left + 16.0, f.bottom - 16.0);
    let back = Color::WHITE.with_opacity(0.8);
    scene.rect(
        x0 - 8.0,
        y - 12.0 - cap_height(NOTE_SIZE) - 6.0,
        px + 16.0,
        cap_height(NOTE_SIZE) + 26.0,
        Some(back),
        None,
    );
    scene.rect(x0, y - 2.5, px / 2.0, 5.0, Some(INK), None);
    scene.rect(
        x0 + px / 2.0,
        y - 2.5,
        px / 2.0,
        5.0,
        Some(Color::WHITE),
        None,
    );
    scene.rect(x0, y - 2.5, px, 5.0, None, Some(Stroke::solid(INK, 1.0)));
    scene.text(
        Text::new(x0 + px / 2.0, y - 8.0, label, NOTE_SIZE)
            .anchor(Anchor::Middle)
            .color(INK),
    );
}

/// An arrow pointing up with "N" under it, top right inside the frame.
fn draw_north_arrow(scene: &mut Scene, f: &Frame) {
    let (cx, ty) = (f.right - 24.0, f.top + 12.0);
    let back = Color::WHITE.with_opacity(0.8);
    scene.rect(cx - 12.0, ty - 5.0, 24.0, 44.0, Some(back), None);
    scene.polygon(
        vec![
            (cx, ty),
            (cx + 7.0, ty + 17.0),
            (cx, ty + 12.5),
            (cx - 7.0, ty + 17.0),
        ],
        INK,
        None,
    );
    scene.text(
        Text::new(cx, ty + 34.0, "N", LABEL_SIZE)
            .anchor(Anchor::Middle)
            .color(INK)
            .bold(),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::scene::Item;

    fn demo() -> MapPlot {
        MapPlot::new("map")
            .area(MapArea::water(
                "water",
                vec![(0.0, 0.0), (400.0, 0.0), (400.0, 200.0), (0.0, 200.0)],
            ))
            .path(
                "usv",
                PathKind::Own,
                vec![
                    (10.0, 10.0),
                    (f64::NAN, 0.0),
                    (200.0, 100.0),
                    (390.0, 190.0),
                ],
            )
            .path(
                "baseline",
                PathKind::Baseline,
                vec![(10.0, 10.0), (390.0, 190.0)],
            )
            .marker(MarkerKind::Start, (10.0, 10.0), None, "")
            .marker(MarkerKind::Goal, (f64::NAN, 190.0), None, "")
    }

    #[test]
    fn equal_aspect_and_north_up() {
        let m = demo();
        let f = m.frame();
        let sx = f.x_px(100.0) - f.x_px(0.0);
        let sy = f.y_px(0.0) - f.y_px(100.0);
        assert!(sx > 0.0 && (sx - sy).abs() < 1e-9, "{sx} {sy}");
        assert!(f.x_lo <= 0.0 && f.x_hi >= 400.0 && f.y_lo <= 0.0 && f.y_hi >= 200.0);
    }

    #[test]
    fn paths_break_at_nan_and_use_their_styles() {
        let scene = demo().scene();
        let usv = series_color(0);
        let own: Vec<_> = scene
            .items
            .iter()
            .filter_map(|it| match it {
                Item::Polyline { points, stroke }
                    if stroke.color == usv && stroke.dash.is_none() =>
                {
                    Some(points.len())
                }
                _ => None,
            })
            .collect();
        // The lone first point (a dot), the run after the NaN, the legend sample.
        assert_eq!(own, vec![1, 2, 2]);
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Polyline { stroke, .. }
            if stroke.color == BASELINE && stroke.dash.is_some()))
        );
        let svg = scene.to_svg();
        assert!(svg.contains(">baseline</text>") && svg.contains(">start</text>"));
    }

    #[test]
    fn scale_bar_is_a_round_length() {
        assert_eq!(floor_125(430.0), 200.0);
        assert_eq!(floor_125(99.0), 50.0);
        assert_eq!(floor_125(1.0), 1.0);
    }

    #[test]
    fn empty_map_says_no_data() {
        let scene = MapPlot::new("").scene();
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Text(t) if t.text == "no data"))
        );
    }
}
