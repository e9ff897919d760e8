//! The sensor models of a USV: a rotating radar that produces plots and the 36-sector
//! range picture, and the AIS reports of the vessels that carry a transponder. Seeded and
//! deterministic; configured per stage by preset name (`sim/stages.toml`) and per
//! scenario file.
//!
//! Architecture invariant: what a USV senses of other vessels reaches it only through
//! these models' output in its `SensorFrame` (radar plots, AIS reports and the range
//! picture); no true position or velocity of another vessel is copied into a frame.
//!
//! # Radar
//!
//! The antenna turns clockwise relative to the hull once every `sweep_period_s`; a frame
//! carries what it swept since the previous frame (its [`RadarScan`]): 72 deg per 0.5 s
//! tick at the default 2.5 s (24 rpm, the slow end of small-craft radars). For every
//! point target (hulls, buoys and obstacle circles) whose bearing was swept:
//!
//! * **Line of sight**: land and quays between the antenna and the target hide it; so
//!   does a nearer hull, buoy or obstacle whose angular extent covers the target's
//!   bearing (`hull_shadowing`).
//! * **Detection** with probability `pd = pd_max / (1 + (R / R50)^4)`, where
//!   `R50 = range_half_pd_m * sqrt(radius / 1 m)`: the radar equation's `R^-4` with a
//!   cross-section that grows with the square of the hull size. At the full model's
//!   defaults a 2 m hull is seen 95 % of the time at 100 m and 80 % at 200 m, a 1 m kayak
//!   65 % at 200 m.
//! * A detected hull gives a **plot**: the range of its centre and its bearing, with
//!   Gaussian errors `range_sigma_m`, `bearing_sigma_deg`. The plot extractor masks what
//!   the chart holds: land, quays, buoys and obstacles give no plots (they are in the
//!   range picture), so the tracker's slots go to vessels.
//! * **Clutter**: about `clutter_per_sweep` false plots per turn (Poisson), spread
//!   uniformly over the swept part of the ring from 5 m to `clutter_range_m` around the
//!   own ship: sea clutter of a small radar close to the water.
//!
//! The **range picture** (`SensorFrame::radar`) is built from the same sweep: 72
//! azimuth cells of 5 deg, fixed to north (a stabilised picture), each refreshed when the
//! antenna sweeps it with the nearest return along its centre line (land, quays,
//! obstacle polygons) or of a detected point target's near edge in its extent, with the
//! same range error. Body sector `s` reads the nearest of the cells whose centres lie in
//! it. Cells not swept this tick keep what the antenna saw of them up to one turn ago,
//! from where the own ship then was. Clutter is left out of the picture: a scan-to-scan
//! clutter map removes uncorrelated returns from the video, while the plot extractor
//! works scan by scan.
//!
//! # AIS (ITU-R M.1371)
//!
//! Every vessel with a transponder reports its own GNSS position (a Gauss-Markov error
//! of `gnss_sigma_m` with correlation time `gnss_correlation_s`), course and speed over
//! ground (Gaussian errors), at the class interval: class A every 10 s under way and
//! every 3 1/3 s while changing course (turn rate above `turning_rate_deg_s`), class B
//! every 30 s. Each report's position is the fix of `latency_s` before its reception;
//! each receiver loses a report with probability `loss_probability` (slot collisions,
//! fading). The USVs of the fleet carry `usv_class`; each target ship carries a class
//! drawn from `target_classes` (a scenario sets it per target: a dinghy or a kayak has
//! none).

use crate::world::DT;
use core::f64::consts::TAU;
use portpilot_protocol::messages::{AisReport, RadarPlot, RadarScan};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;
use serde::Deserialize;

/// Azimuth cells of the stabilised range picture (5 deg each).
pub const PICTURE_CELLS: usize = 72;

/// Width of one azimuth cell, rad.
pub const CELL_WIDTH: f64 = TAU / PICTURE_CELLS as f64;

/// An AIS transponder class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AisClass {
    /// No transponder (a dinghy, a kayak, a small work boat).
    None,
    /// Class A (SOLAS ships, port craft): 10 s under way, 3 1/3 s while turning.
    #[default]
    A,
    /// Class B (small craft): 30 s.
    B,
}

/// Radar model parameters: meaning, unit and default (the `full` preset) on each field.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadarModel {
    /// Time of one antenna turn, s. Default 2.5 (24 rpm). At or below the tick period
    /// (0.5 s) every frame carries a full turn.
    pub sweep_period_s: f64,
    /// Range error (standard deviation), m. Default 1.5: a few metres at 95 %, the scale
    /// of a small X-band radar or lidar on a 2 m hull.
    pub range_sigma_m: f64,
    /// Bearing error (standard deviation), deg. Default 1.0 (about 2 deg at 95 %, IMO
    /// MSC.192(79)'s figure for a ship's radar).
    pub bearing_sigma_deg: f64,
    /// Detection probability at short range. Default 0.95.
    pub pd_max: f64,
    /// Range at which a 1 m radius target is detected with probability `pd_max / 2`, m.
    /// Default 300.
    pub range_half_pd_m: f64,
    /// Mean false plots per antenna turn. Default 2.
    pub clutter_per_sweep: f64,
    /// Clutter lies within this range of the own ship, m. Default 40.
    pub clutter_range_m: f64,
    /// Nearer hulls, buoys and obstacles hide what lies behind them. Default `true`.
    pub hull_shadowing: bool,
}

impl Default for RadarModel {
    fn default() -> Self {
        Self {
            sweep_period_s: 2.5,
            range_sigma_m: 1.5,
            bearing_sigma_deg: 1.0,
            pd_max: 0.95,
            range_half_pd_m: 300.0,
            clutter_per_sweep: 2.0,
            clutter_range_m: 40.0,
            hull_shadowing: true,
        }
    }
}

/// AIS model parameters: meaning, unit and default (the `full` preset) on each field.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AisModel {
    /// Class A reporting interval under way, s. Default 10.
    pub class_a_interval_s: f64,
    /// Class A reporting interval while changing course, s. Default 10/3.
    pub class_a_turning_interval_s: f64,
    /// A class A station counts as changing course above this turn rate, deg/s.
    /// Default 1.
    pub turning_rate_deg_s: f64,
    /// Class B reporting interval, s. Default 30.
    pub class_b_interval_s: f64,
    /// Probability that a receiver loses a report. Default 0.08.
    pub loss_probability: f64,
    /// GNSS position error (standard deviation per axis), m. Default 4.
    pub gnss_sigma_m: f64,
    /// Correlation time of the GNSS error, s. Default 60.
    pub gnss_correlation_s: f64,
    /// Speed-over-ground error, m/s. Default 0.1.
    pub sog_sigma_m_s: f64,
    /// Course-over-ground error, deg. Default 3.
    pub cog_sigma_deg: f64,
    /// `[min, max]` delay between a report's position fix and its reception, s.
    /// Default `[0.3, 2.0]`.
    pub latency_s: [f64; 2],
}

impl Default for AisModel {
    fn default() -> Self {
        Self {
            class_a_interval_s: 10.0,
            class_a_turning_interval_s: 10.0 / 3.0,
            turning_rate_deg_s: 1.0,
            class_b_interval_s: 30.0,
            loss_probability: 0.08,
            gnss_sigma_m: 4.0,
            gnss_correlation_s: 60.0,
            sog_sigma_m_s: 0.1,
            cog_sigma_deg: 3.0,
            latency_s: [0.3, 2.0],
        }
    }
}

/// The sensors of every USV of a world (defaults: the `full` preset).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorModel {
    /// The radar.
    pub radar: RadarModel,
    /// AIS reception and the transponders' reporting.
    pub ais: AisModel,
    /// Weights of the transponder classes drawn for target ships `[A, B, none]`.
    /// Default `[0.5, 0.3, 0.2]`.
    pub target_classes: [f64; 3],
    /// The transponder of the fleet's USVs. Default class B.
    pub usv_class: AisClass,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self::full()
    }
}

/// Names accepted for a sensor preset (see [`SensorModel::preset`]).
pub const SENSOR_PRESETS: [&str; 3] = ["perfect", "clean", "full"];

/// Why a sensor model was refused: the field and its accepted range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidSensorModel(pub &'static str);

impl core::fmt::Display for InvalidSensorModel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "invalid sensor model: {}", self.0)
    }
}

impl std::error::Error for InvalidSensorModel {}

impl SensorModel {
    /// The full error model of stages 2 and 3: every default above.
    pub fn full() -> Self {
        Self {
            radar: RadarModel::default(),
            ais: AisModel::default(),
            target_classes: [0.5, 0.3, 0.2],
            usv_class: AisClass::B,
        }
    }

    /// Stage 1: a slow sweep and the same tracker, but every target seen, small errors,
    /// no clutter, every target ship on class A AIS, no lost reports.
    pub fn clean() -> Self {
        Self {
            radar: RadarModel {
                range_sigma_m: 0.5,
                bearing_sigma_deg: 0.3,
                pd_max: 1.0,
                range_half_pd_m: 5000.0,
                clutter_per_sweep: 0.0,
                ..RadarModel::default()
            },
            ais: AisModel {
                loss_probability: 0.0,
                gnss_sigma_m: 1.0,
                sog_sigma_m_s: 0.05,
                cog_sigma_deg: 1.0,
                latency_s: [0.2, 0.5],
                ..AisModel::default()
            },
            target_classes: [1.0, 0.0, 0.0],
            usv_class: AisClass::B,
        }
    }

    /// Ideal sensors: a full radar turn every tick, no errors, every target seen unless
    /// land hides it; every vessel on error-free class A AIS without losses or latency.
    /// For measuring what the sensor errors cost.
    pub fn perfect() -> Self {
        Self {
            radar: RadarModel {
                sweep_period_s: DT,
                range_sigma_m: 0.0,
                bearing_sigma_deg: 0.0,
                pd_max: 1.0,
                range_half_pd_m: f64::INFINITY,
                clutter_per_sweep: 0.0,
                clutter_range_m: 40.0,
                hull_shadowing: false,
            },
            ais: AisModel {
                loss_probability: 0.0,
                gnss_sigma_m: 0.0,
                sog_sigma_m_s: 0.0,
                cog_sigma_deg: 0.0,
                latency_s: [0.0, 0.0],
                ..AisModel::default()
            },
            target_classes: [1.0, 0.0, 0.0],
            usv_class: AisClass::A,
        }
    }

    /// The preset named `name` ([`SENSOR_PRESETS`]), or `None`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "perfect" => Some(Self::perfect()),
            "clean" => Some(Self::clean()),
            "full" => Some(Self::full()),
            _ => None,
        }
    }

    /// Checks every field; the error names the first field out of its range.
    pub fn validate(&self) -> Result<(), InvalidSensorModel> {
        let r = &self.radar;
        let a = &self.ais;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let checks: [(bool, &'static str); 17] = [
            (
                r.sweep_period_s.is_finite() && (0.05..=60.0).contains(&r.sweep_period_s),
                "radar.sweep_period_s must be in [0.05, 60] s",
            ),
            (
                nonneg(r.range_sigma_m) && r.range_sigma_m <= 50.0,
                "radar.range_sigma_m must be in [0, 50] m",
            ),
            (
                nonneg(r.bearing_sigma_deg) && r.bearing_sigma_deg <= 20.0,
                "radar.bearing_sigma_deg must be in [0, 20] deg",
            ),
            (
                (0.0..=1.0).contains(&r.pd_max),
                "radar.pd_max must be in [0, 1]",
            ),
            (
                r.range_half_pd_m > 0.0 && !r.range_half_pd_m.is_nan(),
                "radar.range_half_pd_m must be > 0 (inf: no fall-off)",
            ),
            (
                nonneg(r.clutter_per_sweep) && r.clutter_per_sweep <= 100.0,
                "radar.clutter_per_sweep must be in [0, 100]",
            ),
            (
                r.clutter_range_m.is_finite() && (1.0..=200.0).contains(&r.clutter_range_m),
                "radar.clutter_range_m must be in [1, 200] m",
            ),
            (
                a.class_a_interval_s.is_finite() && (0.5..=600.0).contains(&a.class_a_interval_s),
                "ais.class_a_interval_s must be in [0.5, 600] s",
            ),
            (
                a.class_a_turning_interval_s.is_finite()
                    && (0.5..=600.0).contains(&a.class_a_turning_interval_s),
                "ais.class_a_turning_interval_s must be in [0.5, 600] s",
            ),
            (
                nonneg(a.turning_rate_deg_s),
                "ais.turning_rate_deg_s must be finite and >= 0",
            ),
            (
                a.class_b_interval_s.is_finite() && (0.5..=600.0).contains(&a.class_b_interval_s),
                "ais.class_b_interval_s must be in [0.5, 600] s",
            ),
            (
                (0.0..=1.0).contains(&a.loss_probability),
                "ais.loss_probability must be in [0, 1]",
            ),
            (
                nonneg(a.gnss_sigma_m) && a.gnss_sigma_m <= 100.0,
                "ais.gnss_sigma_m must be in [0, 100] m",
            ),
            (
                a.gnss_correlation_s.is_finite() && a.gnss_correlation_s > 0.0,
                "ais.gnss_correlation_s must be finite and > 0",
            ),
            (
                nonneg(a.sog_sigma_m_s) && nonneg(a.cog_sigma_deg) && a.cog_sigma_deg <= 45.0,
                "ais.sog_sigma_m_s must be >= 0 and ais.cog_sigma_deg in [0, 45]",
            ),
            (
                nonneg(a.latency_s[0])
                    && a.latency_s[1].is_finite()
                    && a.latency_s[0] <= a.latency_s[1]
                    && a.latency_s[1] <= 20.0,
                "ais.latency_s must be [min, max] with 0 <= min <= max <= 20 s",
            ),
            (
                self.target_classes.iter().all(|&w| nonneg(w))
                    && self.target_classes.iter().sum::<f64>() > 0.0,
                "target_classes must be three weights >= 0 with a positive sum",
            ),
        ];
        for (ok, why) in checks {
            if !ok {
                return Err(InvalidSensorModel(why));
            }
        }
        Ok(())
    }

    /// Detection probability of a target of `radius` m at `range` m.
    #[inline]
    pub fn pd(&self, range: f64, radius: f64) -> f64 {
        let r = &self.radar;
        let r50 = r.range_half_pd_m * radius.max(0.05).sqrt();
        if !r50.is_finite() {
            return r.pd_max;
        }
        let q = range / r50;
        let q2 = q * q;
        r.pd_max / (1.0 + q2 * q2)
    }

    /// Antenna turn swept in one tick, rad (at most a full turn).
    #[inline]
    pub fn sweep_per_tick(&self) -> f64 {
        (TAU * DT / self.radar.sweep_period_s).min(TAU)
    }

    /// Draws a target ship's transponder class.
    pub fn draw_target_class(&self, rng: &mut Pcg64) -> AisClass {
        let [a, b, n] = self.target_classes;
        let u = rng.random_range(0.0..(a + b + n).max(1e-12));
        if u < a {
            AisClass::A
        } else if u < a + b {
            AisClass::B
        } else {
            AisClass::None
        }
    }
}

/// A standard normal draw.
#[inline]
pub(crate) fn gauss(rng: &mut Pcg64) -> f64 {
    StandardNormal.sample(rng)
}

/// One USV's radar: antenna phase and the stabilised picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadarState {
    /// Bearing of the antenna, rad clockwise from the bow, `[0, 2 pi)`.
    pub phase: f64,
    /// Nearest return per azimuth cell (cell `c` covers world angles
    /// `[c, c + 1) * CELL_WIDTH`, counter-clockwise from east), m.
    pub cells: [f32; PICTURE_CELLS],
    /// Whether the next frame is the episode's first (a full turn is swept).
    pub first: bool,
}

impl RadarState {
    /// A radar at a random antenna phase, picture empty, before its first frame.
    pub fn new(rng: &mut Pcg64) -> Self {
        Self {
            phase: rng.random_range(0.0..TAU),
            cells: [portpilot_protocol::RADAR_MAX_RANGE_M; PICTURE_CELLS],
            first: true,
        }
    }

    /// The sector this tick sweeps (and advances the antenna past it).
    pub fn sweep(&mut self, model: &SensorModel) -> RadarScan {
        let width = if self.first {
            TAU
        } else {
            model.sweep_per_tick()
        };
        self.first = false;
        let scan = RadarScan {
            start: self.phase as f32,
            width: width as f32,
        };
        self.phase = crate::vessel::wrap_tau(self.phase + width);
        scan
    }
}

/// One vessel's AIS transponder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AisTransponder {
    /// Class (`None`: the vessel transmits nothing).
    pub class: AisClass,
    /// MMSI.
    pub mmsi: u32,
    /// Episode time of the next report, s.
    pub next_s: f64,
    /// GNSS error, east and north, m.
    pub gnss: (f64, f64),
}

impl AisTransponder {
    /// A transponder of `class` whose first report falls at a random time within its
    /// interval, with a GNSS error drawn from its stationary distribution.
    pub fn new(class: AisClass, mmsi: u32, model: &AisModel, rng: &mut Pcg64) -> Self {
        let interval = match class {
            AisClass::B => model.class_b_interval_s,
            _ => model.class_a_interval_s,
        };
        let s = model.gnss_sigma_m;
        Self {
            class,
            mmsi,
            next_s: rng.random_range(0.0..interval),
            gnss: (s * gauss(rng), s * gauss(rng)),
        }
    }

    /// Advances the GNSS error by `dt` s and, when a report is due at `time`, returns it
    /// for a vessel at `(x, y)` moving at `(vx, vy)` over ground and turning at `rate`
    /// rad/s (the position is the fix of one latency ago).
    #[allow(clippy::too_many_arguments)]
    pub fn tick(
        &mut self,
        model: &AisModel,
        time: f64,
        (x, y): (f64, f64),
        (vx, vy): (f64, f64),
        rate: f64,
        rng: &mut Pcg64,
    ) -> Option<AisReport> {
        if self.class == AisClass::None {
            return None;
        }
        let a = (-DT / model.gnss_correlation_s).exp();
        let b = model.gnss_sigma_m * (1.0 - a * a).max(0.0).sqrt();
        self.gnss = (
            a * self.gnss.0 + b * gauss(rng),
            a * self.gnss.1 + b * gauss(rng),
        );
        if time < self.next_s {
            return None;
        }
        let turning = rate.abs().to_degrees() > model.turning_rate_deg_s;
        let interval = match (self.class, turning) {
            (AisClass::B, _) => model.class_b_interval_s,
            (_, true) => model.class_a_turning_interval_s,
            _ => model.class_a_interval_s,
        };
        self.next_s = time + interval;
        let [lo, hi] = model.latency_s;
        let latency = if hi > lo {
            rng.random_range(lo..hi)
        } else {
            lo
        };
        let speed = vx.hypot(vy);
        let sog = (speed + model.sog_sigma_m_s * gauss(rng)).max(0.0);
        let cog = vy.atan2(vx) + model.cog_sigma_deg.to_radians() * gauss(rng);
        Some(AisReport {
            mmsi: self.mmsi,
            x: (x - vx * latency + self.gnss.0) as f32,
            y: (y - vy * latency + self.gnss.1) as f32,
            cog: crate::vessel::wrap_pi(cog) as f32,
            sog: sog as f32,
            age_s: latency as f32,
            class_b: self.class == AisClass::B,
            valid: true,
        })
    }
}

/// A radar plot of a target at `range` m (centre) and bearing `bearing` rad (clockwise
/// from the bow), with the model's errors.
pub(crate) fn noisy_plot(
    model: &RadarModel,
    range: f64,
    bearing: f64,
    rng: &mut Pcg64,
) -> RadarPlot {
    let r = (range + model.range_sigma_m * gauss(rng))
        .clamp(0.0, f64::from(portpilot_protocol::RADAR_MAX_RANGE_M));
    let b = crate::vessel::wrap_tau(bearing + model.bearing_sigma_deg.to_radians() * gauss(rng));
    RadarPlot {
        range_m: r as f32,
        // `rem_euclid` of a tiny negative value can round to exactly 2 pi.
        bearing: if b >= TAU { 0.0 } else { b as f32 },
        valid: true,
    }
}

/// A Poisson draw of small mean (inversion; `mean` is a few at most).
pub(crate) fn poisson(mean: f64, rng: &mut Pcg64) -> u32 {
    if mean.is_nan() || mean <= 0.0 {
        return 0;
    }
    let l = (-mean).exp();
    let mut k = 0;
    let mut p: f64 = rng.random();
    while p > l && k < 64 {
        k += 1;
        p *= rng.random::<f64>();
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn presets_are_valid_and_named() {
        for name in SENSOR_PRESETS {
            SensorModel::preset(name).unwrap().validate().unwrap();
        }
        assert!(SensorModel::preset("noisy").is_none());
    }

    #[test]
    fn detection_falls_with_range_and_rises_with_size() {
        let m = SensorModel::full();
        assert!(m.pd(50.0, 1.0) > 0.94);
        let (near, far) = (m.pd(100.0, 1.0), m.pd(200.0, 1.0));
        assert!(near > far && far > 0.75 && far < 0.85, "{near} {far}");
        assert!(m.pd(200.0, 0.5) < far);
        assert!(m.pd(200.0, 3.0) > far);
        assert_eq!(SensorModel::perfect().pd(199.0, 0.1), 1.0);
    }

    #[test]
    fn validation_names_the_field() {
        let mut m = SensorModel::full();
        m.radar.pd_max = 1.5;
        assert!(m.validate().unwrap_err().0.contains("pd_max"));
        let mut m = SensorModel::full();
        m.ais.latency_s = [2.0, 1.0];
        assert!(m.validate().unwrap_err().0.contains("latency_s"));
        let mut m = SensorModel::full();
        m.radar.range_sigma_m = f64::NAN;
        assert!(m.validate().unwrap_err().0.contains("range_sigma_m"));
    }

    #[test]
    fn class_a_reports_every_ten_seconds_and_faster_while_turning() {
        let model = AisModel::default();
        let mut rng = Pcg64::seed_from_u64(3);
        let mut tx = AisTransponder::new(AisClass::A, 7, &model, &mut rng);
        let mut times = Vec::new();
        let mut t = 0.0;
        while t < 200.0 {
            let rate = if t > 100.0 { 0.1 } else { 0.0 };
            if tx
                .tick(&model, t, (0.0, 0.0), (1.0, 0.0), rate, &mut rng)
                .is_some()
            {
                times.push(t);
            }
            t += DT;
        }
        let gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let steady = gaps.iter().filter(|&&g| (g - 10.0).abs() < 0.6).count();
        let turning = gaps.iter().filter(|&&g| (g - 3.5).abs() < 0.6).count();
        assert!(steady >= 8 && turning >= 25, "{gaps:?}");
        let mut b = AisTransponder::new(AisClass::B, 8, &model, &mut rng);
        let n = (0..1200)
            .filter(|&k| {
                b.tick(
                    &model,
                    f64::from(k) * DT,
                    (0.0, 0.0),
                    (1.0, 0.0),
                    0.0,
                    &mut rng,
                )
                .is_some()
            })
            .count();
        assert!((19..=21).contains(&n), "class B reports in 600 s: {n}");
        let mut none = AisTransponder::new(AisClass::None, 9, &model, &mut rng);
        assert!((0..100).all(|k| {
            none.tick(&model, f64::from(k), (0.0, 0.0), (1.0, 0.0), 0.0, &mut rng)
                .is_none()
        }));
    }

    #[test]
    fn ais_position_is_the_fix_of_one_latency_ago_plus_gnss_error() {
        let model = AisModel {
            gnss_sigma_m: 0.0,
            sog_sigma_m_s: 0.0,
            cog_sigma_deg: 0.0,
            latency_s: [1.0, 1.0],
            ..AisModel::default()
        };
        let mut rng = Pcg64::seed_from_u64(1);
        let mut tx = AisTransponder::new(AisClass::A, 5, &model, &mut rng);
        tx.next_s = 0.0;
        let r = tx
            .tick(&model, 0.0, (100.0, 50.0), (2.0, 0.0), 0.0, &mut rng)
            .unwrap();
        assert_eq!(
            (r.x, r.y, r.sog, r.age_s, r.mmsi),
            (98.0, 50.0, 2.0, 1.0, 5)
        );
        assert!(r.cog.abs() < 1e-6);
    }

    #[test]
    fn the_antenna_turns_once_per_sweep_period() {
        let m = SensorModel::full();
        let mut rng = Pcg64::seed_from_u64(2);
        let mut r = RadarState::new(&mut rng);
        let first = r.sweep(&m);
        assert!((f64::from(first.width) - TAU).abs() < 1e-6);
        let total: f64 = (0..5).map(|_| f64::from(r.sweep(&m).width)).sum();
        assert!((total - TAU).abs() < 1e-4, "{total}");
        assert!(poisson(0.0, &mut rng) == 0);
        let mean = (0..20_000)
            .map(|_| f64::from(poisson(0.4, &mut rng)))
            .sum::<f64>()
            / 20_000.0;
        assert!((mean - 0.4).abs() < 0.02, "{mean}");
    }
}
