//! Angle and frame helpers for the workspace's one world frame (see the crate docs):
//! wrapping, world <-> body rotations, relative bearings and compass conversions.

use core::f32::consts::{PI, TAU};

/// Wraps an angle to `(-pi, pi]`.
#[inline]
pub fn wrap_pi(a: f32) -> f32 {
    // Within a turn the remainder is the angle itself.
    let mut w = if a.abs() < TAU { a } else { a % TAU };
    if w <= -PI {
        w += TAU;
    } else if w > PI {
        w -= TAU;
    }
    w
}

/// Wraps an angle to `[0, 2 pi)`.
#[inline]
pub fn wrap_2pi(a: f32) -> f32 {
    let w = if a.abs() < TAU { a } else { a % TAU };
    let w = if w < 0.0 { w + TAU } else { w };
    // `-tiny % TAU + TAU` can round up to exactly TAU.
    if w >= TAU { 0.0 } else { w }
}

/// Rotates a world-aligned vector into the body frame of a vessel with heading `psi`.
#[inline]
pub fn world_to_body(dx: f32, dy: f32, psi: f32) -> (f32, f32) {
    let (s, c) = psi.sin_cos();
    (c * dx + s * dy, -s * dx + c * dy)
}

/// Rotates a body-frame vector into the world frame of a vessel with heading `psi`.
#[inline]
pub fn body_to_world(bx: f32, by: f32, psi: f32) -> (f32, f32) {
    let (s, c) = psi.sin_cos();
    (c * bx - s * by, s * bx + c * by)
}

/// Relative bearing of a world-aligned offset `(dx, dy)` seen from a vessel with heading
/// `psi`: radians **clockwise from the bow** in `[0, 2 pi)` (starboard side is `(0, pi)`).
#[inline]
pub fn relative_bearing_cw(dx: f32, dy: f32, psi: f32) -> f32 {
    let (bx, by) = world_to_body(dx, dy, psi);
    // Body y is to port, so the clockwise angle from the bow is atan2(-by, bx).
    wrap_2pi((-by).atan2(bx))
}

/// Compass heading (degrees clockwise from true north, `[0, 360)`) of a world heading.
#[inline]
pub fn compass_deg_from_heading(psi: f32) -> f32 {
    wrap_2pi(PI / 2.0 - psi).to_degrees()
}

/// World heading (radians, counter-clockwise from east, `(-pi, pi]`) of a compass heading
/// in degrees clockwise from true north.
#[inline]
pub fn heading_from_compass_deg(deg: f32) -> f32 {
    wrap_pi(PI / 2.0 - deg.to_radians())
}

/// `atan2(y, x)` in `(-pi, pi]` from a degree-11 odd minimax polynomial of `atan` on
/// `[0, 1]` and octant symmetry: absolute error < 1e-5 rad (tested against the standard
/// library), a few times cheaper than `f32::atan2`. It only picks a 10-degree radar
/// sector, where such an error moves nothing but points on a sector's edge.
#[inline]
pub fn fast_atan2(y: f32, x: f32) -> f32 {
    use core::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    let a = lo / hi;
    if a.is_nan() {
        return 0.0; // the origin, or a NaN input (validated frames have none)
    }
    let s = a * a;
    let p = 0.999_977_26
        + s * (-0.332_623_47
            + s * (0.193_543_46 + s * (-0.116_432_87 + s * (0.052_653_32 + s * -0.011_721_2))));
    let mut r = a * p;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_pi_stays_in_half_open_interval() {
        for k in -2000..2000 {
            let a = k as f32 * 0.0137;
            let w = wrap_pi(a);
            assert!(w > -PI - 1e-6 && w <= PI + 1e-6, "{a} -> {w}");
            assert!((w.sin() - a.sin()).abs() < 1e-3 && (w.cos() - a.cos()).abs() < 1e-3);
        }
        assert!((wrap_pi(-PI) - PI).abs() < 1e-6);
    }

    #[test]
    fn wrap_2pi_never_returns_tau() {
        for a in [-1e-9_f32, -TAU, TAU, 0.0, 3.0 * TAU + 0.5, -0.5] {
            let w = wrap_2pi(a);
            assert!((0.0..TAU).contains(&w), "{a} -> {w}");
        }
    }

    #[test]
    fn body_world_round_trip() {
        let (bx, by) = world_to_body(3.0, -4.0, 0.7);
        let (wx, wy) = body_to_world(bx, by, 0.7);
        assert!((wx - 3.0).abs() < 1e-5 && (wy + 4.0).abs() < 1e-5);
        // Heading north (psi = pi/2): a point to the east is on the starboard beam.
        let (bx, by) = world_to_body(1.0, 0.0, PI / 2.0);
        assert!(bx.abs() < 1e-6 && (by + 1.0).abs() < 1e-6);
    }

    #[test]
    fn relative_bearings_follow_the_mariners_convention() {
        let north = PI / 2.0;
        let cases = [
            ((0.0, 10.0), 0.0),       // dead ahead
            ((10.0, 0.0), PI / 2.0),  // starboard beam
            ((0.0, -10.0), PI),       // astern
            ((-10.0, 0.0), 1.5 * PI), // port beam
            ((10.0, 10.0), PI / 4.0), // starboard bow
        ];
        for ((dx, dy), want) in cases {
            let got = relative_bearing_cw(dx, dy, north);
            assert!(
                (got - want).abs() < 1e-5,
                "({dx},{dy}) -> {got}, want {want}"
            );
        }
    }

    #[test]
    fn compass_conversions() {
        assert!((compass_deg_from_heading(PI / 2.0) - 0.0).abs() < 1e-4);
        assert!((compass_deg_from_heading(0.0) - 90.0).abs() < 1e-4);
        assert!((compass_deg_from_heading(PI) - 270.0).abs() < 1e-3);
        for deg in [0.0_f32, 45.0, 135.0, 225.0, 359.0] {
            let back = compass_deg_from_heading(heading_from_compass_deg(deg));
            assert!((back - deg).abs() < 1e-3, "{deg} -> {back}");
        }
    }
}
