//! Grouped bar charts: categories (e.g. metrics) along x, one bar per group (e.g. method
//! or ablation) in each category, optional error bars (e.g. std over seeds) and value
//! labels, legend of the groups.
//!
//! Bars grow from zero (or from the nearer end of a fixed range that excludes zero) and
//! are clipped to the range. A non-finite value leaves its bar out; a non-finite error
//! leaves its error bar out; a negative error counts as its magnitude.

use super::chart::*;
use super::color::{Color, series_color};
use super::font::cap_height;
use super::scene::{Anchor, Scene, Stroke, Text};

/// Fraction of a category's slot that its bars fill.
const GROUP_FILL: f64 = 0.78;

/// One group of bars (one bar per category).
#[derive(Clone, Debug, PartialEq)]
pub struct BarGroup {
    /// Legend name.
    pub name: String,
    /// Value per category.
    pub values: Vec<f64>,
    /// Error (half-length of the error bar) per category.
    pub errors: Option<Vec<f64>>,
    /// Colour; `None` takes the palette colour of the group's position.
    pub color: Option<Color>,
}

impl BarGroup {
    /// A group without error bars.
    pub fn new(name: impl Into<String>, values: Vec<f64>) -> BarGroup {
        BarGroup {
            name: name.into(),
            values,
            errors: None,
            color: None,
        }
    }

    /// With error bars of these half-lengths.
    pub fn with_errors(mut self, errors: Vec<f64>) -> BarGroup {
        self.errors = Some(errors);
        self
    }

    /// In this colour.
    pub fn color(mut self, color: Color) -> BarGroup {
        self.color = Some(color);
        self
    }

    fn error(&self, c: usize) -> Option<f64> {
        self.errors
            .as_ref()?
            .get(c)
            .map(|e| e.abs())
            .filter(|e| e.is_finite())
    }
}

/// A grouped bar chart; build with the methods, draw with [`BarChart::scene`].
#[derive(Clone, Debug, PartialEq)]
pub struct BarChart {
    /// Title above the plot (empty: none).
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// Category labels along x.
    pub categories: Vec<String>,
    /// The groups, left to right within each category.
    pub groups: Vec<BarGroup>,
    /// Fixed value range; `None` fits zero, the values and their error bars.
    pub y_range: Option<(f64, f64)>,
    /// Print each value above its bar.
    pub show_values: bool,
    /// Decimals of printed values; `None` picks from the tick step.
    pub decimals: Option<usize>,
    /// Canvas width in pixels (default 960).
    pub width: u32,
    /// Canvas height in pixels (default 600).
    pub height: u32,
}

/// Where a bar is drawn, in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarRect {
    /// Left edge.
    pub x: f64,
    /// Top edge.
    pub y: f64,
    /// Width.
    pub w: f64,
    /// Height.
    pub h: f64,
}

struct Layout {
    frame: Frame,
    yt: Ticks,
    n_cat: usize,
    labels: Vec<Vec<String>>,
    legend: Vec<LegendEntry>,
}

impl BarChart {
    /// An empty 960 x 600 chart.
    pub fn new(title: impl Into<String>) -> BarChart {
        BarChart {
            title: title.into(),
            x_label: String::new(),
            y_label: String::new(),
            categories: Vec::new(),
            groups: Vec::new(),
            y_range: None,
            show_values: false,
            decimals: None,
            width: 960,
            height: 600,
        }
    }

    /// With this canvas size.
    pub fn size(mut self, width: u32, height: u32) -> BarChart {
        self.width = width;
        self.height = height;
        self
    }

    /// With this x axis label.
    pub fn x_label(mut self, label: impl Into<String>) -> BarChart {
        self.x_label = label.into();
        self
    }

    /// With this y axis label.
    pub fn y_label(mut self, label: impl Into<String>) -> BarChart {
        self.y_label = label.into();
        self
    }

    /// With these category labels.
    pub fn categories<S: Into<String>>(mut self, labels: impl IntoIterator<Item = S>) -> BarChart {
        self.categories = labels.into_iter().map(Into::into).collect();
        self
    }

    /// With one more group.
    pub fn group(mut self, group: BarGroup) -> BarChart {
        self.groups.push(group);
        self
    }

    /// With a fixed value range.
    pub fn y_range(mut self, lo: f64, hi: f64) -> BarChart {
        self.y_range = Some((lo, hi));
        self
    }

    /// Printing (or not) each value above its bar, with `decimals` decimals (`None`: auto).
    pub fn show_values(mut self, show: bool, decimals: Option<usize>) -> BarChart {
        self.show_values = show;
        self.decimals = decimals;
        self
    }

    fn color_of(&self, g: usize) -> Color {
        self.groups[g].color.unwrap_or_else(|| series_color(g))
    }

    /// The plot area; data x runs over `0..categories`, category `c` centred at `c + 0.5`.
    pub fn frame(&self) -> Frame {
        self.layout().frame
    }

    fn layout(&self) -> Layout {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let n_cat = self
            .groups
            .iter()
            .map(|g| g.values.len())
            .fold(self.categories.len(), usize::max);
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for g in &self.groups {
            for (c, &v) in g.values.iter().enumerate() {
                if v.is_finite() {
                    let e = g.error(c).unwrap_or(0.0);
                    lo = lo.min(v - e);
                    hi = hi.max(v + e);
                }
            }
        }
        let (_, top) = title_block(&self.title);
        let est_bottom = h - x_axis_room(&self.x_label, 1);
        let y_intervals = (((est_bottom - top) / 70.0) as usize).clamp(2, 10);
        let yt = match self.y_range {
            Some((a, b)) => ticks_within(a, b, y_intervals),
            None => nice_ticks(lo, hi, y_intervals),
        };
        let left = PAD
            + y_label_room(&self.y_label)
            + widest(&yt.labels(), TICK_SIZE)
            + TICK_GAP
            + TICK_LEN;
        let legend: Vec<LegendEntry> = (0..self.groups.len())
            .filter(|&g| !self.groups[g].name.is_empty())
            .map(|g| LegendEntry {
                label: self.groups[g].name.clone(),
                swatch: Swatch::Patch(self.color_of(g), None),
            })
            .collect();
        let lw = legend_width(&legend);
        let right = w - PAD - if lw > 0.0 { lw + 24.0 } else { 0.0 };
        let slot = (right - left) / n_cat.max(1) as f64;
        let labels: Vec<Vec<String>> = (0..n_cat)
            .map(|c| {
                wrap(
                    self.categories.get(c).map_or("", String::as_str),
                    TICK_SIZE,
                    slot - 8.0,
                    3,
                )
            })
            .collect();
        let lines = labels.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let bottom = h - x_axis_room(&self.x_label, lines);
        let frame = Frame {
            left,
            top,
            right,
            bottom,
            x_lo: 0.0,
            x_hi: n_cat.max(1) as f64,
            y_lo: yt.lo,
            y_hi: yt.hi,
        };
        Layout {
            frame,
            yt,
            n_cat,
            labels,
            legend,
        }
    }

    /// Pixel rectangle of the bar of group `g` in category `c` (`None` if not drawn).
    pub fn bar_rect(&self, c: usize, g: usize) -> Option<BarRect> {
        bar_rect(self, &self.layout(), c, g)
    }

    /// The chart as a scene.
    pub fn scene(&self) -> Scene {
        let lay = self.layout();
        let f = &lay.frame;
        let mut scene = Scene::new(self.width, self.height);
        draw_y_ticks(&mut scene, f, &lay.yt, true);
        let d = self
            .decimals
            .unwrap_or_else(|| decimals_for(lay.yt.step) + 1)
            .min(6);
        let err_stroke = Stroke::solid(INK, 1.4);
        for (g, group) in self.groups.iter().enumerate() {
            for c in 0..lay.n_cat {
                let Some(r) = bar_rect(self, &lay, c, g) else {
                    continue;
                };
                scene.rect(r.x, r.y, r.w, r.h, Some(self.color_of(g)), None);
                let v = group.values[c];
                let cx = r.x + r.w / 2.0;
                let mut label_y = if v >= 0.0 { r.y } else { r.y + r.h };
                if let Some(e) = group.error(c) {
                    let (a, b) = ((v - e).clamp(f.y_lo, f.y_hi), (v + e).clamp(f.y_lo, f.y_hi));
                    let (ya, yb) = (f.y_px(a), f.y_px(b));
                    scene.line((cx, ya), (cx, yb), err_stroke.clone());
                    let cap = (r.w * 0.3).clamp(2.0, 9.0);
                    for (val, y) in [(v - e, ya), (v + e, yb)] {
                        if val >= f.y_lo && val <= f.y_hi {
                            scene.line((cx - cap, y), (cx + cap, y), err_stroke.clone());
                        }
                    }
                    label_y = if v >= 0.0 {
                        label_y.min(yb)
                    } else {
                        label_y.max(ya)
                    };
                }
                if self.show_values {
                    let text = format_number(v, d, "");
                    let y = if v >= 0.0 {
                        label_y - 4.0
                    } else {
                        label_y + 4.0 + cap_height(NOTE_SIZE)
                    };
                    scene.text(
                        Text::new(cx, y, text, NOTE_SIZE)
                            .anchor(Anchor::Middle)
                            .color(INK),
                    );
                }
            }
        }
        // Category labels and separators.
        let slot = f.width() / lay.n_cat.max(1) as f64;
        for (c, lines) in lay.labels.iter().enumerate() {
            let cx = f.left + slot * (c as f64 + 0.5);
            for (k, line) in lines.iter().enumerate() {
                let y = f.bottom
                    + TICK_LEN
                    + TICK_GAP
                    + cap_height(TICK_SIZE)
                    + k as f64 * line_height(TICK_SIZE);
                scene.text(
                    Text::new(cx, y, line.clone(), TICK_SIZE)
                        .anchor(Anchor::Middle)
                        .color(INK),
                );
            }
            if c > 0 {
                let x = f.left + slot * c as f64;
                scene.line(
                    (x, f.bottom),
                    (x, f.bottom + TICK_LEN),
                    Stroke::solid(AXIS, 1.0),
                );
            }
        }
        if f.y_lo < 0.0 && f.y_hi > 0.0 {
            let y = f.y_px(0.0);
            scene.line((f.left, y), (f.right, y), Stroke::solid(AXIS, 1.0));
        }
        draw_axis_lines(&mut scene, f);
        draw_y_label(&mut scene, &self.y_label, f);
        draw_x_label(&mut scene, &self.x_label, f);
        draw_title(&mut scene, &self.title, (f.left + f.right) / 2.0);
        if !lay.legend.is_empty() {
            draw_legend(&mut scene, f.right + 24.0, f.top, &lay.legend);
        }
        let any = self
            .groups
            .iter()
            .any(|g| g.values.iter().any(|v| v.is_finite()));
        if !any {
            draw_no_data(&mut scene, f);
        }
        scene
    }
}

fn bar_rect(chart: &BarChart, lay: &Layout, c: usize, g: usize) -> Option<BarRect> {
    let f = &lay.frame;
    let v = *chart.groups.get(g)?.values.get(c)?;
    if !v.is_finite() {
        return None;
    }
    let slot = f.width() / lay.n_cat.max(1) as f64;
    let bar_w = slot * GROUP_FILL / chart.groups.len() as f64;
    let x = f.left + slot * c as f64 + slot * (1.0 - GROUP_FILL) / 2.0 + bar_w * g as f64;
    let gap = if bar_w > 8.0 { 1.0 } else { bar_w * 0.08 };
    let base = 0.0f64.clamp(f.y_lo, f.y_hi);
    let vc = v.clamp(f.y_lo, f.y_hi);
    let (y0, y1) = (f.y_px(vc.max(base)), f.y_px(vc.min(base)));
    Some(BarRect {
        x: x + gap,
        y: y0,
        w: bar_w - 2.0 * gap,
        h: y1 - y0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::scene::Item;

    #[test]
    fn bars_and_error_bars_sit_at_their_values() {
        let blue = Color::hex(0x0072b2);
        let chart = BarChart::new("bars")
            .categories(["success", "collision"])
            .group(
                BarGroup::new("ppo", vec![0.5, 0.25])
                    .with_errors(vec![0.15, f64::NAN])
                    .color(blue),
            )
            .group(BarGroup::new("sac", vec![f64::NAN, 0.75]))
            .y_range(0.0, 1.0);
        let f = chart.frame();
        assert!((f.y_px(0.5) - (f.top + f.bottom) / 2.0).abs() < 1e-9);
        let r = chart.bar_rect(0, 0).expect("bar drawn");
        assert!((r.y - f.y_px(0.5)).abs() < 1e-9 && (r.y + r.h - f.bottom).abs() < 1e-9);
        assert!(chart.bar_rect(0, 1).is_none());

        let pm = chart.scene().render();
        let cx = (r.x + r.w / 2.0 + 4.0) as u32; // beside the error bar's stem
        let top = f.y_px(0.5);
        let at = |y: f64| pm.pixel(cx, y as u32).expect("inside");
        assert_eq!(at(top + 2.0), [0x00, 0x72, 0xb2]);
        assert_eq!(at(f.bottom - 2.0), [0x00, 0x72, 0xb2]);
        assert_eq!(at(top - 3.0), [255, 255, 255]);
        // Error bar caps at 0.35 and 0.65 (no grid line there).
        let cap_hi = f.y_px(0.65);
        assert!(at(cap_hi)[0] < 128, "{:?}", at(cap_hi));
        assert_eq!(at(cap_hi - 3.0), [255, 255, 255]);
        let cap_lo = f.y_px(0.35);
        assert!(at(cap_lo)[0] < 128);
        assert_eq!(at(cap_lo + 3.0), [0x00, 0x72, 0xb2]);

        let scene = chart.scene();
        let n_bars = scene
            .items
            .iter()
            .filter(|it| matches!(it, Item::Rect { x, .. } if *x < f.right))
            .count();
        assert_eq!(n_bars, 3);
    }

    #[test]
    fn negative_values_grow_down_from_zero() {
        let chart = BarChart::new("")
            .categories(["a"])
            .group(BarGroup::new("g", vec![-2.0]));
        let f = chart.frame();
        let r = chart.bar_rect(0, 0).expect("bar");
        assert!((r.y - f.y_px(0.0)).abs() < 1e-9 && (r.y + r.h - f.y_px(-2.0)).abs() < 1e-9);
    }

    #[test]
    fn no_groups_says_no_data() {
        let scene = BarChart::new("x").categories(["a", "b"]).scene();
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Text(t) if t.text == "no data"))
        );
        let _ = scene.render();
    }
}
