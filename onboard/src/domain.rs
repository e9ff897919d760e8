//! Ship domain: the anisotropic elliptical safety region around a vessel, made of four
//! quarter-ellipses in the body frame. Invariant: membership depends only on a point's
//! body-frame offset (so it is invariant under world rotation and translation), and every
//! function here is pure `f32` arithmetic that never allocates or panics.
//!
//! # Geometry
//!
//! In the body frame (`x` forward, `y` to port, see `portpilot_protocol::frame`) the domain
//! boundary is
//!
//! ```text
//!                       +x (bow)
//!                        |
//!                      fore
//!            port        |        starboard
//!      +y <-------------(G)-------------> -y
//!                        |
//!                       aft
//!                        |
//! ```
//!
//! `(bx / Rx)^2 + (by / Ry)^2 = 1` with `Rx = fore` for `bx >= 0`, `aft` for `bx < 0`, and
//! `Ry = port` for `by >= 0`, `starboard` for `by < 0`. The four quarter-ellipses meet with
//! a common tangent on the axes, so the boundary is smooth wherever two adjacent radii are
//! equal and always continuous. The *normalised distance*
//! `sqrt((bx / Rx)^2 + (by / Ry)^2)` is `< 1` inside, `1` on the boundary and `> 1`
//! outside; it is the continuous proximity measure the reward and the shield use.

use portpilot_protocol::frame::world_to_body;

/// Default forward radius [`ShipDomain::fore`], m.
///
/// 20 m = 10 hull lengths of a 2 m USV, 10 s at its 2 m/s cruise and 5 s of closing in a
/// head-on encounter between two cruising USVs (4 m/s): room for a clear starboard
/// alteration at the USV's turn rate before the bows meet. Empirical domains (the
/// Fujii–Tanaka ellipse, Goodwin's sector domain; reviewed by Szlapczynski & Szlapczynska
/// 2017, the paper's reference) are longest ahead, several ship lengths at harbour speeds.
pub const DEFAULT_FORE_M: f32 = 20.0;

/// Default aft radius [`ShipDomain::aft`], m.
///
/// 8 m = 4 hull lengths. Goodwin's domain is smallest astern: a vessel coming up from
/// astern is the overtaking (give-way) vessel under Rule 13, and the own ship's own wake
/// makes close approaches from astern rare.
pub const DEFAULT_AFT_M: f32 = 8.0;

/// Default port radius [`ShipDomain::port`], m.
///
/// 8 m = 4 hull lengths: traffic on the port side is the give-way vessel in a crossing
/// (Rule 15) and passes port-to-port after a head-on (Rule 14), so less clearance is
/// claimed there than to starboard, as in Goodwin's sectors.
pub const DEFAULT_PORT_M: f32 = 8.0;

/// Default starboard radius [`ShipDomain::starboard`], m.
///
/// 14 m = 7 hull lengths: Goodwin's domain is largest to starboard, the side from which
/// the vessels the own ship must give way to (Rule 15) approach, so an intruder there is
/// flagged early enough for the own ship to keep out of the way.
pub const DEFAULT_STARBOARD_M: f32 = 14.0;

/// An anisotropic elliptical ship domain, centred on the vessel's reference point and
/// fixed to its body frame (it turns with the heading `psi`).
///
/// All radii are semi-axes in metres and must be finite and strictly positive
/// ([`ShipDomain::validate`]); the geometry functions return non-finite values, never
/// panic, when they are not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipDomain {
    /// Semi-axis along body `+x` (ahead of the vessel), m.
    pub fore: f32,
    /// Semi-axis along body `-x` (astern), m.
    pub aft: f32,
    /// Semi-axis along body `+y` (to port), m.
    pub port: f32,
    /// Semi-axis along body `-y` (to starboard), m.
    pub starboard: f32,
}

impl Default for ShipDomain {
    /// The domain of a ~2 m USV at ~2 m/s cruise in harbour waters:
    /// [`DEFAULT_FORE_M`], [`DEFAULT_AFT_M`], [`DEFAULT_PORT_M`], [`DEFAULT_STARBOARD_M`].
    #[inline]
    fn default() -> Self {
        Self {
            fore: DEFAULT_FORE_M,
            aft: DEFAULT_AFT_M,
            port: DEFAULT_PORT_M,
            starboard: DEFAULT_STARBOARD_M,
        }
    }
}

impl ShipDomain {
    /// A domain with the given semi-axes, m (fore, aft, port, starboard).
    #[inline]
    pub const fn new(fore: f32, aft: f32, port: f32, starboard: f32) -> Self {
        Self {
            fore,
            aft,
            port,
            starboard,
        }
    }

    /// This domain with every radius multiplied by `k` (dimensionless; e.g. a speed- or
    /// visibility-dependent enlargement). `k` must be finite and `> 0` for the result to
    /// pass [`ShipDomain::validate`].
    #[inline]
    pub fn scaled(&self, k: f32) -> Self {
        Self {
            fore: self.fore * k,
            aft: self.aft * k,
            port: self.port * k,
            starboard: self.starboard * k,
        }
    }

    /// `true` when all four radii are finite and strictly positive, m.
    #[inline]
    pub fn validate(&self) -> bool {
        [self.fore, self.aft, self.port, self.starboard]
            .iter()
            .all(|r| r.is_finite() && *r > 0.0)
    }

    /// The largest of the four radii, m: no point farther than this from the centre can
    /// be inside the domain (a cheap range cull before [`ShipDomain::normalized_distance`]).
    #[inline]
    pub fn max_radius(&self) -> f32 {
        self.fore.max(self.aft).max(self.port).max(self.starboard)
    }

    /// Normalised distance of a body-frame offset `(bx, by)` (m; `x` forward, `y` to
    /// port): `sqrt((bx / Rx)^2 + (by / Ry)^2)` with the radii of the quadrant the point
    /// lies in. Dimensionless: `< 1` inside, `1` on the boundary, `> 1` outside; `0` at the
    /// centre.
    #[inline]
    pub fn normalized_distance(&self, bx: f32, by: f32) -> f32 {
        let rx = if bx >= 0.0 { self.fore } else { self.aft };
        let ry = if by >= 0.0 { self.port } else { self.starboard };
        (bx / rx).hypot(by / ry)
    }

    /// `true` when the body-frame offset `(bx, by)` (m) lies inside or on the boundary of
    /// the domain (normalised distance `<= 1`). Non-finite inputs give `false`.
    #[inline]
    pub fn contains_body(&self, bx: f32, by: f32) -> bool {
        self.normalized_distance(bx, by) <= 1.0
    }

    /// Normalised distance (see [`ShipDomain::normalized_distance`]) of the world point
    /// `(px, py)` (m) from the domain of a vessel at `(own_x, own_y)` (m, world) with
    /// heading `own_psi` (rad, counter-clockwise from east).
    #[inline]
    pub fn normalized_distance_world(
        &self,
        own_x: f32,
        own_y: f32,
        own_psi: f32,
        px: f32,
        py: f32,
    ) -> f32 {
        let (bx, by) = world_to_body(px - own_x, py - own_y, own_psi);
        self.normalized_distance(bx, by)
    }

    /// `true` when the world point `(px, py)` (m) lies inside or on the domain of a vessel
    /// at `(own_x, own_y)` (m, world) with heading `own_psi` (rad, counter-clockwise from
    /// east).
    #[inline]
    pub fn contains_world(&self, own_x: f32, own_y: f32, own_psi: f32, px: f32, py: f32) -> bool {
        self.normalized_distance_world(own_x, own_y, own_psi, px, py) <= 1.0
    }

    /// Distance from the centre to the boundary, m, along the body-frame direction
    /// `body_angle_ccw` (rad, counter-clockwise from the bow: `0` ahead, `pi/2` to port,
    /// `pi` astern, `-pi/2` to starboard). Equals the matching semi-axis on the axes.
    #[inline]
    pub fn radius_towards(&self, body_angle_ccw: f32) -> f32 {
        let (s, c) = body_angle_ccw.sin_cos();
        // The point r * (c, s) is on the boundary when r * |(c / Rx, s / Ry)| = 1.
        1.0 / self.normalized_distance(c, s)
    }
}

/// Normalised distance (dimensionless; `< 1` means intrusion) of a target at the world
/// point `(target_x, target_y)` (m) in the ship domain `domain` of the own vessel at
/// `(own_x, own_y)` (m, world) with heading `own_psi` (rad, counter-clockwise from east).
///
/// The domain is the own ship's: to ask whether the own ship intrudes on a target's
/// domain, swap the roles and pass the target's position and heading as `own_*`.
#[inline]
pub fn domain_intrusion(
    domain: &ShipDomain,
    own_x: f32,
    own_y: f32,
    own_psi: f32,
    target_x: f32,
    target_y: f32,
) -> f32 {
    domain.normalized_distance_world(own_x, own_y, own_psi, target_x, target_y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::{FRAC_PI_2, PI, TAU};
    use portpilot_protocol::frame::body_to_world;

    const TOL: f32 = 1e-5;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn default_is_valid_and_matches_documented_radii() {
        let d = ShipDomain::default();
        assert!(d.validate());
        assert_eq!(d, ShipDomain::new(20.0, 8.0, 8.0, 14.0));
        assert_eq!(d.max_radius(), 20.0);
    }

    #[test]
    fn validate_rejects_non_positive_and_non_finite_radii() {
        let good = ShipDomain::default();
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(!ShipDomain { fore: bad, ..good }.validate(), "fore {bad}");
            assert!(!ShipDomain { aft: bad, ..good }.validate(), "aft {bad}");
            assert!(!ShipDomain { port: bad, ..good }.validate(), "port {bad}");
            assert!(
                !ShipDomain {
                    starboard: bad,
                    ..good
                }
                .validate(),
                "starboard {bad}"
            );
        }
        assert!(!good.scaled(0.0).validate());
        assert!(good.scaled(0.5).validate());
    }

    #[test]
    fn boundary_points_in_each_quadrant_have_normalized_distance_one() {
        let d = ShipDomain::default();
        // (Rx, Ry, sign x, sign y) per quadrant: fore-port, fore-starboard, aft-port,
        // aft-starboard.
        let quadrants = [
            (d.fore, d.port, 1.0, 1.0),
            (d.fore, d.starboard, 1.0, -1.0),
            (d.aft, d.port, -1.0, 1.0),
            (d.aft, d.starboard, -1.0, -1.0),
        ];
        for (rx, ry, sx, sy) in quadrants {
            for k in 0..=16 {
                let t = k as f32 / 16.0 * FRAC_PI_2;
                let (bx, by) = (sx * rx * t.cos(), sy * ry * t.sin());
                let n = d.normalized_distance(bx, by);
                assert!(close(n, 1.0, TOL), "({bx}, {by}) -> {n}");
                assert!(d.contains_body(bx * 0.99, by * 0.99));
                assert!(!d.contains_body(bx * 1.01, by * 1.01));
            }
        }
    }

    #[test]
    fn axis_points_and_centre() {
        let d = ShipDomain::default();
        assert_eq!(d.normalized_distance(0.0, 0.0), 0.0);
        assert!(close(d.normalized_distance(20.0, 0.0), 1.0, TOL));
        assert!(close(d.normalized_distance(-8.0, 0.0), 1.0, TOL));
        assert!(close(d.normalized_distance(0.0, 8.0), 1.0, TOL));
        assert!(close(d.normalized_distance(0.0, -14.0), 1.0, TOL));
        // Linear in the offset along any ray.
        assert!(close(d.normalized_distance(10.0, 0.0), 0.5, TOL));
        assert!(close(d.normalized_distance(0.0, -28.0), 2.0, TOL));
    }

    #[test]
    fn inside_and_outside_are_anisotropic() {
        let d = ShipDomain::default();
        // 12 m: inside ahead and to starboard, outside astern and to port.
        assert!(d.contains_body(12.0, 0.0));
        assert!(d.contains_body(0.0, -12.0));
        assert!(!d.contains_body(-12.0, 0.0));
        assert!(!d.contains_body(0.0, 12.0));
        assert!(!d.contains_body(f32::NAN, 0.0));
        assert!(!d.contains_body(f32::INFINITY, 0.0));
    }

    #[test]
    fn radius_towards_matches_axes_and_boundary() {
        let d = ShipDomain::default();
        let axes = [
            (0.0, d.fore),
            (FRAC_PI_2, d.port),
            (PI, d.aft),
            (-FRAC_PI_2, d.starboard),
            (1.5 * PI, d.starboard),
        ];
        for (a, want) in axes {
            let got = d.radius_towards(a);
            assert!(close(got, want, 1e-4), "{a} -> {got}, want {want}");
        }
        for k in 0..72 {
            let a = k as f32 / 72.0 * TAU - PI;
            let r = d.radius_towards(a);
            assert!(r > 0.0 && r <= d.max_radius() * (1.0 + TOL));
            let n = d.normalized_distance(r * a.cos(), r * a.sin());
            assert!(close(n, 1.0, 1e-4), "{a}: r {r} -> n {n}");
        }
    }

    #[test]
    fn scaled_scales_radii_and_distances() {
        let d = ShipDomain::default();
        let s = d.scaled(2.0);
        assert_eq!(s, ShipDomain::new(40.0, 16.0, 16.0, 28.0));
        let (bx, by) = (7.0, -5.0);
        assert!(close(
            s.normalized_distance(bx, by),
            0.5 * d.normalized_distance(bx, by),
            TOL
        ));
        assert!(close(
            s.radius_towards(0.7),
            2.0 * d.radius_towards(0.7),
            TOL
        ));
    }

    #[test]
    fn world_membership_is_invariant_under_rotation_and_translation() {
        let d = ShipDomain::default();
        let body_points = [
            (15.0, 3.0),
            (-6.0, -4.0),
            (2.0, 7.5),
            (0.0, -13.0),
            (19.0, -2.0),
            (-9.0, 0.0),
            (5.0, 9.0),
        ];
        let poses = [
            (0.0, 0.0, 0.0),
            (123.4, -56.7, 0.9),
            (-800.0, 310.0, PI),
            (42.0, 42.0, -2.3),
            (1000.0, -1000.0, FRAC_PI_2),
        ];
        for (ox, oy, psi) in poses {
            for (bx, by) in body_points {
                let (wx, wy) = body_to_world(bx, by, psi);
                let (px, py) = (ox + wx, oy + wy);
                let want = d.normalized_distance(bx, by);
                let got = domain_intrusion(&d, ox, oy, psi, px, py);
                assert!(
                    close(got, want, 1e-4),
                    "pose ({ox},{oy},{psi}) body ({bx},{by})"
                );
                assert_eq!(
                    d.contains_world(ox, oy, psi, px, py),
                    d.contains_body(bx, by)
                );
            }
        }
    }

    #[test]
    fn world_frame_orientation_follows_the_protocol() {
        let d = ShipDomain::default();
        // Heading north: a point 12 m east is on the starboard beam (inside, R = 14),
        // 12 m west is on the port beam (outside, R = 8).
        let north = FRAC_PI_2;
        assert!(d.contains_world(0.0, 0.0, north, 12.0, 0.0));
        assert!(!d.contains_world(0.0, 0.0, north, -12.0, 0.0));
        // 15 m north is ahead (inside), 15 m south is astern (outside).
        assert!(d.contains_world(0.0, 0.0, north, 0.0, 15.0));
        assert!(!d.contains_world(0.0, 0.0, north, 0.0, -15.0));
    }
}
