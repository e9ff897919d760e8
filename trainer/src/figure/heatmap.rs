//! Heatmaps: a rows x columns matrix of values (e.g. success rate per method and stage)
//! coloured on a sequential scale, each cell's number printed in it (white on dark
//! cells), row and column labels, and a colour bar.
//!
//! Rows may be ragged; missing and non-finite cells are drawn light grey with "n/a".
//! Cell edges sit on whole pixels so adjacent cells meet without seams.

use super::chart::*;
use super::color::{Color, ColorScale};
use super::font::{cap_height, descent, text_width};
use super::scene::{Anchor, Scene, Stroke, Text};

/// Fill of cells without a value.
const MISSING: Color = Color::hex(0xeeeeee);
/// Width of the colour bar.
const BAR_W: f64 = 16.0;
/// Gap between the cells and the colour bar.
const BAR_GAP: f64 = 22.0;

/// A heatmap; build with the methods, draw with [`Heatmap::scene`].
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    /// Title above the cells (empty: none).
    pub title: String,
    /// Label under the column labels.
    pub x_label: String,
    /// Label left of the row labels.
    pub y_label: String,
    /// Row labels, top to bottom.
    pub row_labels: Vec<String>,
    /// Column labels, left to right.
    pub col_labels: Vec<String>,
    /// Values, `values[row][col]`.
    pub values: Vec<Vec<f64>>,
    /// Value range of the colour scale; `None` spans the finite values.
    pub range: Option<(f64, f64)>,
    /// The colour scale.
    pub scale: ColorScale,
    /// Decimals of printed values; `None` picks from the magnitude.
    pub decimals: Option<usize>,
    /// Label beside the colour bar.
    pub colorbar_label: String,
    /// Canvas width in pixels (default 960).
    pub width: u32,
    /// Canvas height in pixels (default 600).
    pub height: u32,
}

impl Heatmap {
    /// An empty 960 x 600 heatmap on the viridis scale.
    pub fn new(title: impl Into<String>) -> Heatmap {
        Heatmap {
            title: title.into(),
            x_label: String::new(),
            y_label: String::new(),
            row_labels: Vec::new(),
            col_labels: Vec::new(),
            values: Vec::new(),
            range: None,
            scale: ColorScale::Viridis,
            decimals: None,
            colorbar_label: String::new(),
            width: 960,
            height: 600,
        }
    }

    /// With this canvas size.
    pub fn size(mut self, width: u32, height: u32) -> Heatmap {
        self.width = width;
        self.height = height;
        self
    }

    /// With these values (`values[row][col]`).
    pub fn values(mut self, values: Vec<Vec<f64>>) -> Heatmap {
        self.values = values;
        self
    }

    /// With these row labels.
    pub fn rows<S: Into<String>>(mut self, labels: impl IntoIterator<Item = S>) -> Heatmap {
        self.row_labels = labels.into_iter().map(Into::into).collect();
        self
    }

    /// With these column labels.
    pub fn cols<S: Into<String>>(mut self, labels: impl IntoIterator<Item = S>) -> Heatmap {
        self.col_labels = labels.into_iter().map(Into::into).collect();
        self
    }

    /// With axis labels (under the columns, left of the rows).
    pub fn axis_labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Heatmap {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    /// With a fixed colour range.
    pub fn range(mut self, lo: f64, hi: f64) -> Heatmap {
        self.range = Some((lo, hi));
        self
    }

    /// On this colour scale.
    pub fn scale(mut self, scale: ColorScale) -> Heatmap {
        self.scale = scale;
        self
    }

    /// Printing values with this many decimals.
    pub fn decimals(mut self, decimals: usize) -> Heatmap {
        self.decimals = Some(decimals);
        self
    }

    /// With a label beside the colour bar.
    pub fn colorbar_label(mut self, label: impl Into<String>) -> Heatmap {
        self.colorbar_label = label.into();
        self
    }

    fn value(&self, r: usize, c: usize) -> f64 {
        self.values
            .get(r)
            .and_then(|row| row.get(c))
            .copied()
            .filter(|v| v.is_finite())
            .unwrap_or(f64::NAN)
    }

    /// The cell area: data x runs over `0..cols` left to right, data y over `0..rows`
    /// bottom to top (row 0 is the top row, spanning y `rows-1..rows`).
    pub fn frame(&self) -> Frame {
        self.layout().0
    }

    fn dims(&self) -> (usize, usize) {
        let rows = self.values.len().max(self.row_labels.len());
        let cols = self
            .values
            .iter()
            .map(Vec::len)
            .fold(self.col_labels.len(), usize::max);
        (rows, cols)
    }

    fn color_range(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in self.values.iter().flatten().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        let (lo, hi) = self.range.unwrap_or((lo, hi));
        sanitize_range(lo, hi)
    }

    fn layout(&self) -> (Frame, Ticks, Vec<Vec<String>>) {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (rows, cols) = self.dims();
        let (lo, hi) = self.color_range();
        let (_, top) = title_block(&self.title);
        let bt = ticks_within(lo, hi, 5);
        let bar_labels = widest(&bt.labels(), TICK_SIZE);
        let bar_title = if self.colorbar_label.is_empty() {
            0.0
        } else {
            10.0 + cap_height(LABEL_SIZE) + descent(LABEL_SIZE)
        };
        let right = w - PAD - BAR_GAP - BAR_W - TICK_LEN - TICK_GAP - bar_labels - bar_title;
        let left = PAD + y_label_room(&self.y_label) + widest(&self.row_labels, TICK_SIZE) + 8.0;
        let cell_w = (right - left) / cols.max(1) as f64;
        let labels: Vec<Vec<String>> = (0..cols)
            .map(|c| {
                wrap(
                    self.col_labels.get(c).map_or("", String::as_str),
                    TICK_SIZE,
                    cell_w - 6.0,
                    3,
                )
            })
            .collect();
        let lines = labels.iter().map(Vec::len).max().unwrap_or(1).max(1);
        let bottom = h - x_axis_room(&self.x_label, lines);
        let frame = Frame {
            left: left.round(),
            top: top.round(),
            right: right.round(),
            bottom: bottom.round(),
            x_lo: 0.0,
            x_hi: cols.max(1) as f64,
            y_lo: 0.0,
            y_hi: rows.max(1) as f64,
        };
        (frame, bt, labels)
    }

    /// The heatmap as a scene.
    pub fn scene(&self) -> Scene {
        let (f, bt, col_lines) = self.layout();
        let (rows, cols) = self.dims();
        let (lo, hi) = self.color_range();
        let mut scene = Scene::new(self.width, self.height);
        let edge_x = |c: usize| f.x_px(c as f64).round();
        let edge_y = |r: usize| f.y_px((rows - r) as f64).round();
        let mag = self
            .values
            .iter()
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let d = self.decimals.unwrap_or(if mag < 10.0 {
            2
        } else if mag < 100.0 {
            1
        } else {
            0
        });

        for r in 0..rows {
            for c in 0..cols {
                let (x0, x1, y0, y1) = (edge_x(c), edge_x(c + 1), edge_y(r), edge_y(r + 1));
                let v = self.value(r, c);
                let fill = if v.is_finite() {
                    self.scale.at((v - lo) / (hi - lo))
                } else {
                    MISSING
                };
                scene.rect(x0, y0, x1 - x0, y1 - y0, Some(fill), None);
                let text = if v.is_finite() {
                    format_number(v, d, "")
                } else {
                    "n/a".to_string()
                };
                let ink = if !v.is_finite() {
                    MUTED
                } else if fill.luminance() < 0.3 {
                    Color::WHITE
                } else {
                    INK
                };
                let mut size = TICK_SIZE.min((y1 - y0) * 0.45);
                let tw = text_width(&text, size);
                if tw > x1 - x0 - 4.0 {
                    size *= (x1 - x0 - 4.0) / tw;
                }
                if size >= 6.0 {
                    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0 + cap_height(size) / 2.0);
                    scene.text(
                        Text::new(cx, cy, text, size)
                            .anchor(Anchor::Middle)
                            .color(ink),
                    );
                }
            }
        }
        if rows > 0 && cols > 0 {
            // Thin white separators read better than touching colours.
            let sep = Stroke::solid(Color::WHITE, 1.0);
            for c in 1..cols {
                scene.line((edge_x(c), f.top), (edge_x(c), f.bottom), sep.clone());
            }
            for r in 1..rows {
                scene.line((f.left, edge_y(r)), (f.right, edge_y(r)), sep.clone());
            }
        } else {
            scene.rect(
                f.left,
                f.top,
                f.width(),
                f.height(),
                None,
                Some(Stroke::solid(GRID, 1.0)),
            );
            draw_no_data(&mut scene, &f);
        }
        for r in 0..rows {
            let label = self.row_labels.get(r).cloned().unwrap_or_default();
            let y = (edge_y(r) + edge_y(r + 1)) / 2.0 + cap_height(TICK_SIZE) / 2.0;
            scene.text(
                Text::new(f.left - 8.0, y, label, TICK_SIZE)
                    .anchor(Anchor::End)
                    .color(INK),
            );
        }
        for (c, lines) in col_lines.iter().enumerate() {
            let cx = (edge_x(c) + edge_x(c + 1)) / 2.0;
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
        }

        // Colour bar: whole-pixel steps from the scale, ticks on its right.
        let bx = f.right + BAR_GAP;
        let steps = (f.height() / 2.0).clamp(2.0, 128.0) as usize;
        for k in 0..steps {
            let y0 = (f.top + f.height() * k as f64 / steps as f64).round();
            let y1 = (f.top + f.height() * (k + 1) as f64 / steps as f64).round();
            let t = 1.0 - (k as f64 + 0.5) / steps as f64;
            scene.rect(bx, y0, BAR_W, y1 - y0, Some(self.scale.at(t)), None);
        }
        scene.rect(
            bx,
            f.top,
            BAR_W,
            f.height(),
            None,
            Some(Stroke::solid(AXIS, 0.8)),
        );
        let to_bar = |v: f64| f.bottom - (v - lo) / (hi - lo) * f.height();
        for (v, label) in bt.values.iter().zip(bt.labels()) {
            let y = to_bar(*v);
            scene.line(
                (bx + BAR_W, y),
                (bx + BAR_W + TICK_LEN, y),
                Stroke::solid(AXIS, 1.0),
            );
            let x = bx + BAR_W + TICK_LEN + TICK_GAP;
            scene.text(Text::new(x, y + cap_height(TICK_SIZE) / 2.0, label, TICK_SIZE).color(INK));
        }
        if !self.colorbar_label.is_empty() {
            let x = f64::from(self.width) - PAD - descent(LABEL_SIZE);
            let cy = (f.top + f.bottom) / 2.0;
            scene.text(
                Text::new(x, cy, self.colorbar_label.clone(), LABEL_SIZE)
                    .anchor(Anchor::Middle)
                    .color(INK)
                    .vertical(),
            );
        }
        draw_y_label(&mut scene, &self.y_label, &f);
        draw_x_label(&mut scene, &self.x_label, &f);
        draw_title(&mut scene, &self.title, (f.left + f.right) / 2.0);
        scene
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::figure::scene::Item;

    #[test]
    fn cells_get_scale_colours_and_numbers() {
        let hm = Heatmap::new("h")
            .rows(["a", "b"])
            .cols(["x", "y", "z"])
            .values(vec![vec![0.0, 0.5, 1.0], vec![f64::NAN, 0.25]])
            .range(0.0, 1.0);
        let scene = hm.scene();
        let texts: Vec<&str> = scene
            .items
            .iter()
            .filter_map(|it| {
                if let Item::Text(t) = it {
                    Some(t.text.as_str())
                } else {
                    None
                }
            })
            .collect();
        for want in ["0", "0.50", "1.00", "0.25", "n/a"] {
            assert!(texts.contains(&want), "{want} in {texts:?}");
        }
        assert_eq!(texts.iter().filter(|t| **t == "n/a").count(), 2);
        let f = hm.frame();
        let pm = scene.render();
        // Top-left cell is value 0 -> the scale's low end, sampled off its number.
        let px = pm
            .pixel(f.left as u32 + 3, f.top as u32 + 3)
            .expect("inside");
        let c = ColorScale::Viridis.at(0.0);
        assert_eq!(px, [c.r, c.g, c.b]);
    }

    #[test]
    fn empty_heatmap_says_no_data() {
        let scene = Heatmap::new("h").scene();
        assert!(
            scene
                .items
                .iter()
                .any(|it| matches!(it, Item::Text(t) if t.text == "no data"))
        );
        let _ = scene.render();
    }
}
