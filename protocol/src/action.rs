//! The action space: the policy's normalised 2-vector and its mapping to the vessel's
//! yaw-rate and surge-speed demands (the paper's `[angular_z, linear_x] = [r, u]`).
//!
//! Architecture invariant: the only place the action is scaled. The trainer, the
//! simulator's scripted controllers and the onboard autopilot all go through
//! [`ActionSpec::to_demands`] / [`ActionSpec::from_demands`].

use serde::{Deserialize, Serialize};

/// Action dimension: `[yaw-rate, surge-speed]`, each normalised to `[-1, 1]`.
pub const ACTION_DIM: usize = 2;

/// Scaling of the normalised action; recorded in every policy file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    /// Yaw-rate demand at `a[0] = +1` (port turn; `-1` is the same rate to starboard),
    /// rad/s. Default 0.35 rad/s (20 deg/s): what a 2 m twin-thruster USV turns at
    /// cruise without broaching.
    pub yaw_rate_max: f32,
    /// Surge demand at `a[1] = -1`, m/s. Default 0: the vessel may stop, never reverse.
    pub surge_min: f32,
    /// Surge demand at `a[1] = +1`, m/s. Default 2.5 m/s (~5 kn), a small USV's top speed
    /// in harbour.
    pub surge_max: f32,
}

impl Default for ActionSpec {
    fn default() -> Self {
        Self {
            yaw_rate_max: 0.35,
            surge_min: 0.0,
            surge_max: 2.5,
        }
    }
}

impl ActionSpec {
    /// Demands `(yaw_rate rad/s, surge m/s)` of a normalised action, clipped to `[-1, 1]`.
    /// A non-finite component maps to NaN, so callers' finiteness checks see it.
    #[inline]
    pub fn to_demands(&self, a: [f32; ACTION_DIM]) -> (f32, f32) {
        let [a0, a1] = a;
        let c0 = if a0.is_finite() {
            a0.clamp(-1.0, 1.0)
        } else {
            f32::NAN
        };
        let c1 = if a1.is_finite() {
            a1.clamp(-1.0, 1.0)
        } else {
            f32::NAN
        };
        let yaw = c0 * self.yaw_rate_max;
        let surge = self.surge_min + 0.5 * (c1 + 1.0) * (self.surge_max - self.surge_min);
        (yaw, surge)
    }

    /// The normalised action of demands, clipped to `[-1, 1]` (inverse of `to_demands`).
    #[inline]
    pub fn from_demands(&self, yaw_rate: f32, surge: f32) -> [f32; ACTION_DIM] {
        let a0 = (yaw_rate / self.yaw_rate_max).clamp(-1.0, 1.0);
        let a1 = (2.0 * (surge - self.surge_min) / (self.surge_max - self.surge_min) - 1.0)
            .clamp(-1.0, 1.0);
        [a0, a1]
    }

    /// Whether the spec is usable (finite, positive ranges).
    pub fn is_valid(&self) -> bool {
        self.yaw_rate_max.is_finite()
            && self.yaw_rate_max > 0.0
            && self.surge_min.is_finite()
            && self.surge_max.is_finite()
            && self.surge_max > self.surge_min
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extremes_and_round_trip() {
        let s = ActionSpec::default();
        assert_eq!(s.to_demands([1.0, 1.0]), (0.35, 2.5));
        assert_eq!(s.to_demands([-1.0, -1.0]), (-0.35, 0.0));
        assert_eq!(s.to_demands([5.0, -9.0]), (0.35, 0.0), "clipped");
        let (y, u) = s.to_demands([0.3, -0.2]);
        let back = s.from_demands(y, u);
        assert!((back[0] - 0.3).abs() < 1e-6 && (back[1] + 0.2).abs() < 1e-6);
        assert!(s.to_demands([f32::NAN, 0.0]).0.is_nan());
    }
}
