//! Colours: an 8-bit sRGB colour with straight alpha, the Okabe–Ito categorical palette
//! (distinguishable under the common colour-vision deficiencies) and two sequential
//! scales for heatmaps.

/// An sRGB colour with straight (not premultiplied) alpha, 8 bits per channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Color {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
    /// Opacity: 0 transparent, 255 opaque.
    pub a: u8,
}

impl Color {
    /// Opaque white.
    pub const WHITE: Color = Color::hex(0xffffff);
    /// Opaque black.
    pub const BLACK: Color = Color::hex(0x000000);

    /// An opaque colour from its channels.
    pub const fn rgb(r: u8, g: u8, b: u8) -> Color {
        Color { r, g, b, a: 255 }
    }

    /// An opaque colour from `0xRRGGBB`.
    pub const fn hex(rgb: u32) -> Color {
        Color::rgb((rgb >> 16) as u8, (rgb >> 8) as u8, rgb as u8)
    }

    /// The same colour with opacity `a` (0..=255).
    pub const fn with_alpha(self, a: u8) -> Color {
        Color { a, ..self }
    }

    /// The same colour with opacity `opacity` in `0..=1` (clamped; NaN is opaque).
    pub fn with_opacity(self, opacity: f64) -> Color {
        let o = if opacity.is_nan() {
            1.0
        } else {
            opacity.clamp(0.0, 1.0)
        };
        self.with_alpha((o * 255.0).round() as u8)
    }

    /// Opacity as a fraction in `0..=1`.
    pub fn opacity(self) -> f64 {
        f64::from(self.a) / 255.0
    }

    /// `#rrggbb` (alpha is written separately, as an SVG opacity attribute).
    pub fn to_hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.r, self.g, self.b)
    }

    /// WCAG relative luminance in `0..=1` (alpha ignored).
    pub fn luminance(self) -> f64 {
        fn lin(c: u8) -> f64 {
            let c = f64::from(c) / 255.0;
            if c <= 0.040_45 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        }
        0.2126 * lin(self.r) + 0.7152 * lin(self.g) + 0.0722 * lin(self.b)
    }

    /// Linear interpolation between two colours per channel, `t` in `0..=1` (clamped).
    pub fn lerp(a: Color, b: Color, t: f64) -> Color {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let mix = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round() as u8;
        Color {
            r: mix(a.r, b.r),
            g: mix(a.g, b.g),
            b: mix(a.b, b.b),
            a: mix(a.a, b.a),
        }
    }
}

/// The eight Okabe–Ito colours in their published order: black, orange, sky blue,
/// bluish green, yellow, blue, vermillion, reddish purple.
pub const OKABE_ITO: [Color; 8] = [
    Color::hex(0x000000),
    Color::hex(0xe69f00),
    Color::hex(0x56b4e9),
    Color::hex(0x009e73),
    Color::hex(0xf0e442),
    Color::hex(0x0072b2),
    Color::hex(0xd55e00),
    Color::hex(0xcc79a7),
];

/// The Okabe–Ito colours in the order series are coloured: the strongest on white first
/// (blue, orange, bluish green, vermillion, reddish purple, sky blue), yellow and black
/// last.
pub fn palette() -> [Color; 8] {
    [
        OKABE_ITO[5],
        OKABE_ITO[1],
        OKABE_ITO[3],
        OKABE_ITO[6],
        OKABE_ITO[7],
        OKABE_ITO[2],
        OKABE_ITO[4],
        OKABE_ITO[0],
    ]
}

/// Colour of the `i`-th series: [`palette`] repeated.
pub fn series_color(i: usize) -> Color {
    palette()[i % 8]
}

/// A sequential colour scale from low (`t = 0`) to high (`t = 1`) values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorScale {
    /// Dark purple through blue and green to yellow; perceptually uniform.
    #[default]
    Viridis,
    /// White to dark blue (single hue; low values nearly vanish).
    Blues,
}

const VIRIDIS: [u32; 11] = [
    0x440154, 0x482475, 0x414487, 0x355f8d, 0x2a788e, 0x21918c, 0x22a884, 0x44bf70, 0x7ad151,
    0xbddf26, 0xfde725,
];
const BLUES: [u32; 9] = [
    0xf7fbff, 0xdeebf7, 0xc6dbef, 0x9ecae1, 0x6baed6, 0x4292c6, 0x2171b5, 0x08519c, 0x08306b,
];

impl ColorScale {
    /// The colour at `t` in `0..=1` (clamped; NaN maps to 0).
    pub fn at(self, t: f64) -> Color {
        let stops: &[u32] = match self {
            ColorScale::Viridis => &VIRIDIS,
            ColorScale::Blues => &BLUES,
        };
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let pos = t * (stops.len() - 1) as f64;
        let i = (pos.floor() as usize).min(stops.len() - 2);
        Color::lerp(
            Color::hex(stops[i]),
            Color::hex(stops[i + 1]),
            pos - i as f64,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_is_okabe_ito_reordered() {
        let mut p = palette().to_vec();
        let mut o = OKABE_ITO.to_vec();
        p.sort_by_key(|c| (c.r, c.g, c.b));
        o.sort_by_key(|c| (c.r, c.g, c.b));
        assert_eq!(p, o);
        assert_eq!(series_color(9), palette()[1]);
    }

    #[test]
    fn scales_hit_their_end_stops_and_clamp() {
        assert_eq!(ColorScale::Viridis.at(0.0), Color::hex(0x440154));
        assert_eq!(ColorScale::Viridis.at(1.0), Color::hex(0xfde725));
        assert_eq!(ColorScale::Viridis.at(7.0), Color::hex(0xfde725));
        assert_eq!(ColorScale::Blues.at(f64::NAN), Color::hex(0xf7fbff));
        assert!(ColorScale::Viridis.at(0.1).luminance() < ColorScale::Viridis.at(0.9).luminance());
    }
}
