//! Geodetic origin of a map and the conversion between the local world frame (metres
//! east/north of the origin) and WGS-84 latitude/longitude, for charts and Foxglove.
//!
//! An equirectangular projection on a local spherical-earth radius of curvature: over
//! the few kilometres of a port map its error is below a centimetre per 100 m, far
//! below what a chart display resolves.

/// WGS-84 semi-major axis, m.
const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// A map's geodetic origin: the world frame's `(0, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude of the origin, degrees north.
    pub lat_deg: f64,
    /// Longitude of the origin, degrees east.
    pub lon_deg: f64,
}

impl GeoOrigin {
    /// Radii of curvature at the origin: (meridional `M`, prime vertical `N`), metres.
    fn radii(&self) -> (f64, f64) {
        let s = self.lat_deg.to_radians().sin();
        let w = (1.0 - WGS84_E2 * s * s).sqrt();
        let n = WGS84_A / w;
        let m = WGS84_A * (1.0 - WGS84_E2) / (w * w * w);
        (m, n)
    }

    /// Latitude and longitude (degrees) of a world point `(x east, y north)` in metres.
    pub fn to_lat_lon(&self, x: f64, y: f64) -> (f64, f64) {
        let (m, n) = self.radii();
        let lat = self.lat_deg + (y / m).to_degrees();
        let lon = self.lon_deg + (x / (n * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon)
    }

    /// World point `(x east, y north)` in metres of a latitude and longitude in degrees.
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let (m, n) = self.radii();
        let y = (lat_deg - self.lat_deg).to_radians() * m;
        let x = (lon_deg - self.lon_deg).to_radians() * n * self.lat_deg.to_radians().cos();
        (x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_minute_of_latitude_is_about_one_nautical_mile() {
        let o = GeoOrigin {
            lat_deg: 51.9,
            lon_deg: 4.4,
        };
        let (_, y) = o.to_local(51.9 + 1.0 / 60.0, 4.4);
        assert!((y - 1853.0).abs() < 5.0, "{y}");
    }

    #[test]
    fn round_trip_over_a_port() {
        let o = GeoOrigin {
            lat_deg: 1.27,
            lon_deg: 103.76,
        };
        for (x, y) in [(0.0, 0.0), (1500.0, -800.0), (-3000.0, 2500.0)] {
            let (lat, lon) = o.to_lat_lon(x, y);
            let (bx, by) = o.to_local(lat, lon);
            assert!((bx - x).abs() < 1e-6 && (by - y).abs() < 1e-6);
        }
    }
}
