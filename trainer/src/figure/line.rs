//! Line charts: named `(x, y)` series (e.g. success rate against agent steps, one per
//! method), each with an optional shaded band (e.g. mean ± std over seeds), vertical
//! dashed markers with labels (e.g. curriculum stage boundaries), light grid, legend.
//!
//! The x axis is tight (it spans the data, or `x_range`, with nice ticks inside); the y
//! axis is widened to nice ticks unless `y_range` fixes it. Lines and bands are clipped
//! to the plot area. A point with a non-finite coordinate is skipped and the line breaks
//! there; a band point with a non-finite bound is skipped likewise. A chart without any
//! finite point draws its axes and "no data".

use super::chart::*;
use super::color::{Color, series_color};
use super::font::{cap_height, text_width};
use super::scene::{Anchor, Point, Scene, Stroke, Text};

/// Line width of series, in pixels.
const LINE_WIDTH: f64 = 2.2;
/// Opacity of bands.
const BAND_OPACITY: f64 = 0.2;

/// One line of a [`LineChart`].
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend name (an empty name is left out of the legend).
    pub name: String,
    /// Data points in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Shaded band `(lower, upper)` per point, aligned with `points`.
    pub band: Option<Vec<(f64, f64)>>,
    /// Colour; `None` takes the palette colour of the series' position.
    pub color: Option<Color>,
    /// Dash pattern in pixels; `None` is solid.
    pub dash: Option<Vec<f64>>,
}

impl Series {
    /// A solid series without band.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            band: None,
            color: None,
            dash: None,
        }
    }

    /// With a band of `(lower, upper)` per point.
    pub fn with_band(mut self, band: Vec<(f64, f64)>) -> Series {
        self.band = Some(band);
        self
    }

    /// With a band of `y ± std[i]` per point (points without a std get no band).
    pub fn with_std(mut self, std: &[f64]) -> Series {
        let band = self
            .points
            .iter()
            .enumerate()
            .map(|(i, &(_, y))| {
                std.get(i)
                    .map_or((f64::NAN, f64::NAN), |s| (y - s.abs(), y + s.abs()))
            })
            .collect();
        self.band = Some(band);
        self
    }

    /// In this colour.
    pub fn color(mut self, color: Color) -> Series {
        self.color = Some(color);
        self
    }

    /// Dashed with this pattern.
    pub fn dashed(mut self, pattern: &[f64]) -> Series {
        self.dash = Some(pattern.to_vec());
        self
    }
}

/// A labelled vertical dashed line at data `x`.
#[derive(Clone, Debug, PartialEq)]
pub struct VMarker {
    /// Data x.
    pub x: f64,
    /// Label written above the plot at the line (may be empty).
    pub label: String,
}

/// A line chart; build with the methods, draw with [`LineChart::scene`].
#[derive(Clone, Debug, PartialEq)]
pub struct LineChart {
    /// Title above the plot (empty: none).
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The lines, drawn in order.
    pub series: Vec<Series>,
    /// Vertical markers.
    pub markers: Vec<VMarker>,
    /// Fixed x range; `None` spans the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; `None` fits the data with nice ticks.
    pub y_range: Option<(f64, f64)>,
    /// Canvas width in pixels (default 960).
    pub width: u32,
    /// Canvas height in pixels (default 600).
    pub height: u32,
}

/// Where a marker and its label go.
#[derive(Clone, Copy, Debug)]
struct PlacedMarker {
    /// Pixel x of the line.
    px: f64,
    /// Pixel x of the label's anchor.
    ax: f64,
    /// The label's anchor.
    anchor: Anchor,
    /// Label row above the plot (0 lowest).
    row: usize,
    /// Whether it has a label.
    labelled: bool,
}

struct Layout {
    frame: Frame,
    xt: Ticks,
    yt: Ticks,
    legend: Vec<LegendEntry>,
    /// Per marker; `None` when off the axis.
    markers: Vec<Option<PlacedMarker>>,
    has_data: bool,
}

impl LineChart {
    /// An empty 960 x 600 chart.
    pub fn new(title: impl Into<String>) -> LineChart {
        LineChart {
            title: title.into(),
            x_label: String::new(),
            y_label: String::new(),
            series: Vec::new(),
            markers: Vec::new(),
            x_range: None,
            y_range: None,
            width: 960,
            height: 600,
        }
    }

    /// With this canvas size.
    pub fn size(mut self, width: u32, height: u32) -> LineChart {
        self.width = width;
        self.height = height;
        self
    }

    /// With this x axis label.
    pub fn x_label(mut self, label: impl Into<String>) -> LineChart {
        self.x_label = label.into();
        self
    }

    /// With this y axis label.
    pub fn y_label(mut self, label: impl Into<String>) -> LineChart {
        self.y_label = label.into();
        self
    }

    /// With one more series.
    pub fn series(mut self, series: Series) -> LineChart {
        self.series.push(series);
        self
    }

    /// With one more vertical marker.
    pub fn marker(mut self, x: f64, label: impl Into<String>) -> LineChart {
        self.markers.push(VMarker {
            x,
            label: label.into(),
        });
        self
    }

    /// With a fixed x range.
    pub fn x_range(mut self, lo: f64, hi: f64) -> LineChart {
        self.x_range = Some((lo, hi));
        self
    }

    /// With a fixed y range.
    pub fn y_range(mut self, lo: f64, hi: f64) -> LineChart {
        self.y_range = Some((lo, hi));
        self
    }

    /// Colour of series `i`.
    fn color_of(&self, i: usize) -> Color {
        self.series[i].color.unwrap_or_else(|| series_color(i))
    }

    fn stroke_of(&self, i: usize) -> Stroke {
        Stroke {
            color: self.color_of(i),
            width: LINE_WIDTH,
            dash: self.series[i].dash.clone(),
        }
    }

    /// The plot area and its data ranges.
    pub fn frame(&self) -> Frame {
        self.layout().frame
    }

    fn layout(&self) -> Layout {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for s in &self.series {
            for (i, &(x, y)) in s.points.iter().enumerate() {
                if !x.is_finite() {
                    continue;
                }
                if y.is_finite() {
                    xs.push(x);
                    ys.push(y);
                }
                if let Some(&(lo, hi)) = s.band.as_ref().and_then(|b| b.get(i))
                    && lo.is_finite()
                    && hi.is_finite()
                {
                    xs.push(x);
                    ys.extend([lo, hi]);
                }
            }
        }
        let has_data = !xs.is_empty();
        xs.extend(self.markers.iter().map(|m| m.x).filter(|x| x.is_finite()));
        let span = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) }
        };
        let (_, top0) = title_block(&self.title);
        let bottom = h - x_axis_room(&self.x_label, 1);
        let y_intervals = (((bottom - top0) / 70.0) as usize).clamp(2, 10);
        let yt = match self.y_range {
            Some((lo, hi)) => ticks_within(lo, hi, y_intervals),
            None => {
                let (lo, hi) = span(&ys);
                nice_ticks(lo, hi, y_intervals)
            }
        };
        let left = PAD
            + y_label_room(&self.y_label)
            + widest(&yt.labels(), TICK_SIZE)
            + TICK_GAP
            + TICK_LEN;

        let legend: Vec<LegendEntry> = (0..self.series.len())
            .filter(|&i| !self.series[i].name.is_empty())
            .map(|i| {
                let st = self.stroke_of(i);
                let swatch = if self.series[i].band.is_some() {
                    Swatch::Band(st, self.color_of(i).with_opacity(BAND_OPACITY))
                } else {
                    Swatch::Line(st)
                };
                LegendEntry {
                    label: self.series[i].name.clone(),
                    swatch,
                }
            })
            .collect();
        let lw = legend_width(&legend);
        let mut right = w - PAD - if lw > 0.0 { lw + 24.0 } else { 0.0 };
        let (xlo, xhi) = self.x_range.unwrap_or_else(|| span(&xs));
        let (xlo, xhi) = sanitize_range(xlo, xhi);
        let x_intervals = (((right - left) / 110.0) as usize).clamp(2, 10);
        let xt = ticks_within(xlo, xhi, x_intervals);
        if lw == 0.0 {
            // Room for half of the last tick label past the plot's right edge.
            if let Some(last) = xt.labels().last() {
                right = right.min(w - PAD - text_width(last, TICK_SIZE) / 2.0);
            }
        }

        let mut frame = Frame {
            left,
            top: top0,
            right,
            bottom,
            x_lo: xt.lo,
            x_hi: xt.hi,
            y_lo: yt.lo,
            y_hi: yt.hi,
        };
        let markers = place_marker_labels(&self.markers, &frame);
        let rows = markers
            .iter()
            .flatten()
            .filter(|m| m.labelled)
            .map(|m| m.row + 1)
            .max()
            .unwrap_or(0);
        frame.top = top0 + rows as f64 * line_height(NOTE_SIZE) + if rows == 0 { 0.0 } else { 4.0 };
        Layout {
            frame,
            xt,
            yt,
            legend,
            markers,
            has_data,
        }
    }

    /// The chart as a scene.
    pub fn scene(&self) -> Scene {
        let lay = self.layout();
        let f = &lay.frame;
        let mut scene = Scene::new(self.width, self.height);
        draw_y_ticks(&mut scene, f, &lay.yt, true);
        draw_x_ticks(&mut scene, f, &lay.xt, true);

        for (m, placed) in self.markers.iter().zip(&lay.markers) {
            let Some(PlacedMarker {
                px,
                ax,
                anchor,
                row,
                ..
            }) = *placed
            else {
                continue;
            };
            let base = f.top - 6.0 - row as f64 * line_height(NOTE_SIZE);
            let top = if m.label.is_empty() {
                f.top
            } else {
                base - cap_height(NOTE_SIZE)
            };
            scene.line(
                (px, top),
                (px, f.bottom),
                Stroke::dashed(MUTED, 1.2, &[5.0, 4.0]),
            );
            if !m.label.is_empty() {
                scene.text(
                    Text::new(ax, base, m.label.clone(), NOTE_SIZE)
                        .anchor(anchor)
                        .color(MUTED),
                );
            }
        }

        let rect = f.rect();
        let to_px = |x: f64, y: f64| (f.x_px(x), f.y_px(y));
        for (i, s) in self.series.iter().enumerate() {
            let Some(band) = &s.band else { continue };
            let fill = self.color_of(i).with_opacity(BAND_OPACITY);
            // Runs of consecutive points whose x and both bounds are finite.
            let pts: Vec<(f64, f64, f64)> = s
                .points
                .iter()
                .zip(band)
                .map(|(&(x, _), &(lo, hi))| (x, lo, hi))
                .collect();
            for run in
                pts.split(|&(x, lo, hi)| !(x.is_finite() && lo.is_finite() && hi.is_finite()))
            {
                if run.len() < 2 {
                    continue;
                }
                let mut poly: Vec<Point> = run.iter().map(|&(x, _, hi)| to_px(x, hi)).collect();
                poly.extend(run.iter().rev().map(|&(x, lo, _)| to_px(x, lo)));
                let poly = clip_polygon(&poly, rect);
                if poly.len() >= 3 {
                    scene.polygon(poly, fill, None);
                }
            }
        }
        for (i, s) in self.series.iter().enumerate() {
            let st = self.stroke_of(i);
            let px: Vec<Point> = s
                .points
                .iter()
                .map(|&(x, y)| {
                    if x.is_finite() && y.is_finite() {
                        to_px(x, y)
                    } else {
                        (f64::NAN, f64::NAN)
                    }
                })
                .collect();
            for run in super::scene::finite_runs(&px) {
                if run.len() == 1 {
                    let (x, y) = run[0];
                    if x >= rect.0 && x <= rect.2 && y >= rect.1 && y <= rect.3 {
                        scene.circle(x, y, LINE_WIDTH * 1.4, Some(st.color), None);
                    }
                    continue;
                }
                for piece in clip_polyline(&run, rect) {
                    scene.polyline(piece, st.clone());
                }
            }
        }

        draw_axis_lines(&mut scene, f);
        draw_y_label(&mut scene, &self.y_label, f);
        draw_x_label(&mut scene, &self.x_label, f);
        draw_title(&mut scene, &self.title, (f.left + f.right) / 2.0);
        if !lay.legend.is_empty() {
            draw_legend(&mut scene, f.right + 24.0, f.top, &lay.legend);
        }
        if !lay.has_data {
            draw_no_data(&mut scene, f);
        }
        scene
    }
}

/// Rows for marker labels above the plot (row 0 lowest); a marker's line reaches up to
/// its label. Placed right to left, each label takes the lowest row where it overlaps
/// no label in that row and no line reaching that row, and where its own line crosses
/// no label below it; past four rows labels may overlap.
fn place_marker_labels(markers: &[VMarker], f: &Frame) -> Vec<Option<PlacedMarker>> {
    const GAP: f64 = 6.0;
    let mut out = vec![None; markers.len()];
    let mut order: Vec<usize> = (0..markers.len())
        .filter(|&i| {
            let x = markers[i].x;
            x.is_finite() && x >= f.x_lo && x <= f.x_hi
        })
        .collect();
    order.sort_by(|&a, &b| markers[b].x.total_cmp(&markers[a].x));
    // (line x, label x0, label x1, row, has label)
    let mut placed: Vec<(f64, f64, f64, usize, bool)> = Vec::new();
    for i in order {
        let px = f.x_px(markers[i].x);
        let labelled = !markers[i].label.is_empty();
        let lw = text_width(&markers[i].label, NOTE_SIZE);
        let (ax, anchor, x0, x1) = if px + 4.0 + lw <= f.right + PAD {
            (px + 4.0, Anchor::Start, px + 4.0, px + 4.0 + lw)
        } else {
            (px - 4.0, Anchor::End, px - 4.0 - lw, px - 4.0)
        };
        let free = |r: usize| {
            placed.iter().all(|&(qx, q0, q1, qr, ql)| {
                let same_row = ql && qr == r && x0 < q1 + GAP && q0 < x1 + GAP;
                let their_line = ql && qr >= r && qx >= x0 - GAP / 2.0 && qx <= x1 + GAP / 2.0;
                let my_line = ql && qr < r && px >= q0 - GAP / 2.0 && px <= q1 + GAP / 2.0;
                !(same_row || their_line || my_line)
            })
        };
        let row = if labelled {
            (0..4).find(|&r| free(r)).unwrap_or(3)
        } else {
            0
        };
        placed.push((px, x0, x1, row, labelled));
        out[i] = Some(PlacedMarker {
            px,
            ax,
            anchor,
            row,
            labelled,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::scene::Item;

    fn polylines_of(scene: &Scene, color: Color) -> Vec<Vec<Point>> {
        scene
            .items
            .iter()
            .filter_map(|it| match it {
                Item::Polyline { points, stroke } if stroke.color == color => Some(points.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn nan_points_are_skipped_and_break_the_line() {
        let c = Color::hex(0x123456);
        let pts = vec![
            (0.0, 0.1),
            (1.0, 0.2),
            (2.0, f64::NAN),
            (3.0, 0.4),
            (4.0, 0.45),
            (f64::INFINITY, 0.5),
            (5.0, 0.6),
        ];
        let chart = LineChart::new("t")
            .series(Series::new("a", pts).color(c))
            .y_range(0.0, 1.0);
        let scene = chart.scene();
        let lines = polylines_of(&scene, c);
        let f = chart.frame();
        // Legend swatch plus the two runs of two points each; (5, 0.6) alone is a dot.
        let data: Vec<_> = lines.into_iter().filter(|l| l[0].0 < f.right).collect();
        assert_eq!(data.len(), 2, "{data:?}");
        assert!(
            (data[0][0].0 - f.x_px(0.0)).abs() < 1e-9 && (data[0][1].1 - f.y_px(0.2)).abs() < 1e-9
        );
        assert!((data[1][0].0 - f.x_px(3.0)).abs() < 1e-9);
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Circle { fill: Some(k), .. } if *k == c))
        );
        assert!(scene.to_svg().contains(">a</text>"));
    }

    #[test]
    fn empty_chart_says_no_data() {
        let scene = LineChart::new("empty")
            .series(Series::new("a", vec![(f64::NAN, 1.0)]))
            .scene();
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Text(t) if t.text == "no data"))
        );
        let scene = LineChart::new("").scene();
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Text(t) if t.text == "no data"))
        );
        let _ = scene.render();
    }

    #[test]
    fn band_is_clipped_to_the_plot() {
        let c = Color::hex(0x0072b2);
        let s = Series::new("a", vec![(0.0, 0.5), (1.0, 0.9)])
            .color(c)
            .with_std(&[0.3, 0.3]);
        let chart = LineChart::new("").series(s).y_range(0.0, 1.0);
        let f = chart.frame();
        for it in &chart.scene().items {
            if let Item::Polygon { points, .. } = it {
                assert!(
                    points
                        .iter()
                        .all(|p| p.1 >= f.top - 1e-9 && p.1 <= f.bottom + 1e-9)
                );
            }
        }
    }

    #[test]
    fn crowded_marker_labels_take_separate_rows() {
        let chart = LineChart::new("m")
            .series(Series::new("a", vec![(0.0, 0.0), (100.0, 1.0)]))
            .marker(50.0, "stage 2a")
            .marker(51.0, "stage 2b");
        let lay = chart.layout();
        let rows: Vec<usize> = lay
            .markers
            .iter()
            .map(|m| m.map_or(99, |m| m.row))
            .collect();
        // The right label stays low; the left one goes up, so neither line crosses a label.
        assert_eq!(rows, vec![1, 0]);
    }
}
