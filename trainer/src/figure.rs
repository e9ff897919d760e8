//! The report's figures: one figure description rendered to both SVG and PNG, with
//! nothing beyond `std`.
//!
//! ```text
//! LineChart  BarChart  Heatmap  MapPlot      plain data -> Scene  (line, bar, heatmap, map;
//!        \       |        |       /                                shared: chart)
//!                   Scene                     size, background, [Item] in pixels  (scene)
//!              to_svg /   \ render
//!        SVG elements       Pixmap (RGB8)     (svg)  (raster, font)
//!                             | to_png
//!                            PNG               (png: chunks, CRC-32; deflate: zlib, LZ77+Huffman)
//! ```
//!
//! A chart builder lays out title, axes with nice ticks, grid, legend and data, and
//! emits a [`Scene`]: polylines (width, optional dashes), filled polygons, rects,
//! circles and text, all in pixel coordinates. The scene is the only thing either
//! renderer sees, so both draw the same geometry: strokes have round joins and caps in
//! both, fills use the non-zero rule in both, dashes are in pixels in both. Text is
//! measured by the built-in stroke font's advance widths (Helvetica's); the rasteriser
//! draws that font, and the SVG pins each `<text>` to the same width with `textLength`,
//! so layout holds whatever font the SVG viewer substitutes. Two raster-only details
//! keep PNGs small and crisp without moving anything visibly: each glyph starts on a
//! whole pixel (so repeated glyphs rasterise identically), and anti-aliased coverage is
//! rounded to 1/64 steps.
//!
//! Colours come from the Okabe–Ito palette ([`palette`]), distinguishable under the
//! common colour-vision deficiencies; heatmaps use a sequential [`ColorScale`].
//!
//! Non-finite data never panics and never reaches the output: chart builders skip
//! points with a NaN or infinite coordinate (a line breaks there), and the renderers
//! skip any primitive geometry that is still non-finite (see [`scene`]). A chart without
//! any finite data draws its axes and "no data".
//!
//! ```no_run
//! use portpilot_trainer::figure::{LineChart, Series};
//! let chart = LineChart::new("Success rate")
//!     .x_label("agent steps")
//!     .y_label("success rate")
//!     .series(Series::new("PPO-LSTM", vec![(0.0, 0.1), (1e6, 0.6), (2e6, 0.9)]).with_std(&[0.05, 0.1, 0.04]))
//!     .marker(1e6, "stage 2")
//!     .y_range(0.0, 1.0);
//! chart.scene().write_files(std::path::Path::new("success")).unwrap();
//! ```
//!
//! **Invariant:** no figure code depends on the simulator or trainer types; callers
//! convert their data to points and labels.

pub mod bar;
pub mod chart;
pub mod color;
pub mod deflate;
pub mod font;
pub mod heatmap;
pub mod line;
pub mod map;
pub mod png;
pub mod raster;
pub mod scene;
pub mod svg;
#[cfg(test)]
mod tests;

pub use bar::{BarChart, BarGroup, BarRect};
pub use chart::{Frame, Ticks, nice_step, nice_ticks, ticks_within};
pub use color::{Color, ColorScale, OKABE_ITO, palette, series_color};
pub use heatmap::Heatmap;
pub use line::{LineChart, Series, VMarker};
pub use map::{Buoy, MapArea, MapMarker, MapPath, MapPlot, MarkerKind, PathKind};
pub use raster::Pixmap;
pub use scene::{Anchor, Item, Point, Scene, Stroke, Text};
