//! Range checks of user settings: one error type, [`InvalidSetting`], that names the
//! field, the value given and the accepted range, and the checks of the simulator's own
//! settings (reward weights, curriculum stages with their sensor models). The trainer's
//! configurations check their fields with the same helpers, so every refusal reads the
//! same way: `` `reward.lambda_prox` = -1 is outside its accepted range [0, 1000] ``.
//!
//! Invariant: a check accepts a value only inside its printed range, and NaN is inside
//! no range.

use core::fmt;

use crate::reward::RewardConfig;
use crate::stage::Stage;

/// A setting refused for its value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidSetting {
    /// The field, as its configuration file names it (`reward.d_min`, `stage 2b:
    /// sensors`).
    pub field: String,
    /// The value given, as printed.
    pub value: String,
    /// The accepted range or set, as printed (`[0, 1]`, `(0, 4096]`, `a curriculum stage`).
    pub accepted: String,
}

impl fmt::Display for InvalidSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` = {} is outside its accepted range {}",
            self.field, self.value, self.accepted
        )
    }
}

impl std::error::Error for InvalidSetting {}

impl InvalidSetting {
    /// The same error with `prefix.` before the field name (a nested configuration).
    pub fn within(mut self, prefix: &str) -> Self {
        self.field = format!("{prefix}.{}", self.field);
        self
    }
}

/// An interval of real numbers, each end open or closed (infinite ends are open).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
    lo_open: bool,
    hi_open: bool,
}

impl Interval {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: false,
            hi_open: false,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: true,
            hi_open: false,
        }
    }

    /// `[lo, hi)`.
    pub const fn below(lo: f64, hi: f64) -> Self {
        Self {
            lo,
            hi,
            lo_open: false,
            hi_open: true,
        }
    }

    /// Whether `v` lies inside (never for NaN).
    pub fn contains(&self, v: f64) -> bool {
        let lo_ok = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        let hi_ok = if self.hi_open {
            v < self.hi
        } else {
            v <= self.hi
        };
        lo_ok && hi_ok
    }
}

impl fmt::Display for Interval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let l = if self.lo_open { '(' } else { '[' };
        let r = if self.hi_open { ')' } else { ']' };
        write!(f, "{l}{}, {}{r}", self.lo, self.hi)
    }
}

/// Checks a real-valued setting: finite and inside `range`.
///
/// # Errors
///
/// [`InvalidSetting`] naming `field`, the value and the range.
pub fn real(field: &str, v: impl Into<f64>, range: Interval) -> Result<(), InvalidSetting> {
    let v: f64 = v.into();
    if v.is_finite() && range.contains(v) {
        Ok(())
    } else {
        Err(InvalidSetting {
            field: field.to_string(),
            value: format!("{v}"),
            accepted: range.to_string(),
        })
    }
}

/// Checks an integer setting: inside `[lo, hi]`.
///
/// # Errors
///
/// [`InvalidSetting`] naming `field`, the value and the range.
pub fn int(
    field: &str,
    v: impl TryInto<u64> + Copy + fmt::Display,
    lo: u64,
    hi: u64,
) -> Result<(), InvalidSetting> {
    match v.try_into() {
        Ok(x) if (lo..=hi).contains(&x) => Ok(()),
        _ => Err(InvalidSetting {
            field: field.to_string(),
            value: v.to_string(),
            accepted: format!("[{lo}, {hi}]"),
        }),
    }
}

/// A refusal of `field = value` with an accepted set described in words.
pub fn not_one_of(
    field: &str,
    value: impl fmt::Display,
    accepted: impl fmt::Display,
) -> InvalidSetting {
    InvalidSetting {
        field: field.to_string(),
        value: value.to_string(),
        accepted: accepted.to_string(),
    }
}

/// Largest absolute reward weight or terminal reward accepted. The defaults are at most
/// 1; a thousand times that still trains (if badly), and larger values are typos.
pub const MAX_REWARD_WEIGHT: f64 = 1000.0;

impl RewardConfig {
    /// Checks every weight (see the field docs for their meaning): the dense-term
    /// weights and risk weights in `[0, MAX_REWARD_WEIGHT]` (a negative one would reward
    /// what the term penalises), the proximity threshold `d_min` in `(0, 1000]` m, the
    /// look-ahead and `xte_free_m` in `[0, 1000]` m and `xte_full_m` above `xte_free_m`
    /// (at most 2000 m), the
    /// success reward in `[0, MAX_REWARD_WEIGHT]` and the collision and timeout rewards
    /// in `[-MAX_REWARD_WEIGHT, 0]`.
    ///
    /// # Errors
    ///
    /// The first field out of range, named as in a configuration file.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let w = Interval::closed(0.0, MAX_REWARD_WEIGHT);
        real("lambda_yaw", self.lambda_yaw, w)?;
        real("lambda_dist", self.lambda_dist, w)?;
        real(
            "look_ahead_m",
            self.look_ahead_m,
            Interval::closed(0.0, 1000.0),
        )?;
        real("lambda_xte", self.lambda_xte, w)?;
        real("xte_free_m", self.xte_free_m, Interval::closed(0.0, 1000.0))?;
        real(
            "xte_full_m",
            self.xte_full_m,
            Interval::above(self.xte_free_m, 2000.0),
        )?;
        real("w_reg", self.w_reg, w)?;
        real("lambda_prox", self.lambda_prox, w)?;
        real("d_min", self.d_min, Interval::above(0.0, 1000.0))?;
        real("lambda_risk", self.lambda_risk, w)?;
        real("lambda_risk_land", self.lambda_risk_land, w)?;
        real("w_action", self.w_action, w)?;
        real("w_cross_ahead", self.w_cross_ahead, w)?;
        real("w_stand_on", self.w_stand_on, w)?;
        real("w_clearance", self.w_clearance, w)?;
        real(
            "clearance_m",
            self.clearance_m,
            Interval::above(0.0, 1000.0),
        )?;
        real("success", self.success, w)?;
        let penalty = Interval::closed(-MAX_REWARD_WEIGHT, 0.0);
        real("collision", self.collision, penalty)?;
        real("timeout", self.timeout, penalty)?;
        Ok(())
    }
}

/// Most learning vessels, or target ships, a stage may hold (a world holds at most
/// [`crate::MAX_VESSELS`] vessels of both kinds).
pub const MAX_STAGE_VESSELS: u64 = crate::MAX_VESSELS as u64;

impl Stage {
    /// Checks every field of the stage (its sensor model included): a known map and
    /// disturbance preset, `usvs` in `[1, 64]` and `usvs + targets` at most
    /// [`crate::MAX_VESSELS`], target-behaviour weights in `[0, 1]` with a positive sum
    /// when there are targets, `extra_buoys` in `[0, 1000]`, `max_ticks` in `[1, 100000]`,
    /// route lengths in `(0, 50000]` m with `min <= max`, and the sensor noise standard
    /// deviations in `[0, 50]` m (radar range and track position) and `[0, 10]` m/s
    /// (track velocity).
    ///
    /// # Errors
    ///
    /// The first field out of range, named `stage <name>: <field>`.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let f = |field: &str| format!("stage {}: {field}", self.name);
        let base = self.map.strip_suffix("_mirrored").unwrap_or(&self.map);
        if crate::map::builtin_source(base).is_none()
            && crate::harbour::pool_of(&self.map).is_none()
            && crate::harbour::seed_of(&self.map).is_none()
        {
            return Err(not_one_of(
                &f("map"),
                &self.map,
                format!(
                    "a built-in map ({}), a generated-harbour pool (harbour, harbour_heldout) \
                     or harbour_<seed>",
                    crate::map::BUILTIN_NAMES.join(", ")
                ),
            ));
        }
        if crate::disturbance::DisturbanceConfig::preset(&self.disturbance).is_none() {
            return Err(not_one_of(
                &f("disturbance"),
                &self.disturbance,
                "a disturbance preset",
            ));
        }
        int(&f("usvs"), self.usvs, 1, MAX_STAGE_VESSELS)?;
        int(
            &f("targets"),
            self.targets,
            0,
            MAX_STAGE_VESSELS.saturating_sub(self.usvs as u64),
        )?;
        for (k, &b) in self.behaviours.iter().enumerate() {
            real(
                &f(&format!("behaviours[{k}]")),
                b,
                Interval::closed(0.0, 1.0),
            )?;
        }
        let sum: f64 = self.behaviours.iter().sum();
        if self.targets > 0 && sum <= 0.0 {
            return Err(not_one_of(
                &f("behaviours"),
                format!("{:?}", self.behaviours),
                "weights with a positive sum",
            ));
        }
        int(&f("extra_buoys"), self.extra_buoys, 0, 1000)?;
        int(&f("max_ticks"), self.max_ticks, 1, 100_000)?;
        let route = Interval::above(0.0, 50_000.0);
        real(&f("route_m[0]"), self.route_m[0], route)?;
        real(
            &f("route_m[1]"),
            self.route_m[1],
            Interval::closed(self.route_m[0], 50_000.0),
        )?;
        let model = crate::sensors::SensorModel::preset(&self.sensors).ok_or_else(|| {
            not_one_of(
                &f("sensors"),
                format!("{:?}", self.sensors),
                format!("one of {:?}", crate::sensors::SENSOR_PRESETS),
            )
        })?;
        model
            .validate()
            .map_err(|e| not_one_of(&f("sensors"), &self.sensors, e.0))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_stage_and_the_default_reward_are_valid() {
        for s in crate::stage::all() {
            assert_eq!(s.validate(), Ok(()), "{}", s.name);
        }
        assert_eq!(RewardConfig::default().validate(), Ok(()));
    }

    #[test]
    fn a_refusal_names_the_field_its_value_and_the_range() {
        let bad = RewardConfig {
            lambda_prox: f64::NAN,
            ..RewardConfig::default()
        };
        let e = bad.validate().unwrap_err();
        assert_eq!(
            e.within("reward").to_string(),
            "`reward.lambda_prox` = NaN is outside its accepted range [0, 1000]"
        );
        let bad = RewardConfig {
            collision: 1.0,
            ..RewardConfig::default()
        };
        assert_eq!(
            bad.validate().unwrap_err().to_string(),
            "`collision` = 1 is outside its accepted range [-1000, 0]"
        );
        let bad = RewardConfig {
            d_min: 0.0,
            ..RewardConfig::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("(0, 1000]")
        );
    }

    #[test]
    fn stages_with_bad_fields_are_refused_by_name() {
        let base = crate::stage::by_name("2b").unwrap().clone();
        type Edit = fn(&mut Stage);
        let cases: [(Edit, &str); 8] = [
            (|s| s.usvs = 0, "stage 2b: usvs"),
            (|s| s.targets = 64, "stage 2b: targets"),
            (|s| s.behaviours = [0.0; 3], "stage 2b: behaviours"),
            (
                |s| s.behaviours[1] = f64::INFINITY,
                "stage 2b: behaviours[1]",
            ),
            (|s| s.route_m = [500.0, 100.0], "stage 2b: route_m[1]"),
            (|s| s.sensors = "foggy".into(), "stage 2b: sensors"),
            (|s| s.map = "atlantis".into(), "stage 2b: map"),
            (|s| s.max_ticks = 0, "stage 2b: max_ticks"),
        ];
        for (edit, field) in cases {
            let mut s = base.clone();
            edit(&mut s);
            let e = s.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }

    #[test]
    fn intervals_print_and_hold_what_they_say() {
        assert_eq!(Interval::above(0.0, 1.0).to_string(), "(0, 1]");
        assert_eq!(Interval::below(0.0, 1.0).to_string(), "[0, 1)");
        assert!(!Interval::closed(0.0, 1.0).contains(f64::NAN));
        assert!(!Interval::above(0.0, 1.0).contains(0.0));
        assert!(!Interval::below(0.0, 1.0).contains(1.0));
        assert!(real("x", f64::INFINITY, Interval::closed(f64::MIN, f64::MAX)).is_err());
        assert!(int("n", 5usize, 1, 4).is_err());
        assert!(int("n", 4usize, 1, 4).is_ok());
    }
}
