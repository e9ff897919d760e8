//! Environmental disturbances: wind, waves and current acting on a vessel.
//!
//! One [`Disturbance`] per episode (per world) holds the seeded state of the weather: the
//! wind gust process, a few wave components and the clock. Each vessel's loads come from
//! [`Disturbance::forces`] as body-frame forces plus the world current, ready for
//! `crate::vessel::step`. With everything off ([`DisturbanceConfig::calm`], stage 1) the
//! forces and current are exactly zero.
//!
//! **Directions.** All directions are world angles (rad, counter-clockwise from east) of the
//! way the wind blows, the waves travel or the current sets: *towards*, as a velocity
//! vector points. Meteorologists give wind as the compass direction it comes *from*; convert
//! with [`towards_from_compass_from_deg`].
//!
//! **Wind** (Fossen 2021, ch. 10, simplified large-angle model). Let `(a_x, a_y)` be the air
//! velocity relative to the hull, in the body frame, and `V_r` its magnitude. Then
//! `X = 0.5 rho_a c_x A_F V_r a_x`, `Y = 0.5 rho_a c_y A_L V_r a_y` and `N = x_cp Y`. These
//! are `C_X = c_x cos(gamma)` and `C_Y = c_y sin(gamma)` of the relative wind angle `gamma`,
//! with the frontal and lateral windage areas `A_F = B h` and `A_L = L h` (coefficients and
//! areas in `crate::vessel::VesselParams`). The hull's surge damping was identified in still
//! air, so it already contains the drag of the vessel's own motion. The wind load is
//! therefore the force in the relative wind *minus* the force in still air: it is zero
//! without wind, and a vessel held still feels exactly the wind.
//!
//! **Gusts.** The wind speed is `V_mean + g(t)`, clipped at 0, and `g` is a first-order
//! Gauss-Markov (Ornstein-Uhlenbeck) process. Its standard deviation is `gust_std`, its
//! correlation time `gust_time_constant`, and it is sampled exactly:
//! `g' = g e^(-dt/T) + sigma sqrt(1 - e^(-2 dt/T)) n`. [`Disturbance::advance`] draws a new
//! sample at the end of each tick, and [`Disturbance::forces`] interpolates linearly within
//! the tick. The gust correlation time (seconds) is long compared with the 0.5 s tick. The
//! gust changes the speed only, not the direction, and is the same everywhere in the port.
//!
//! **Waves: second-order drift only.** A small vessel is moved by the waves' slowly varying
//! drift force. The first-order (wave-frequency) forces only make it oscillate by a few
//! centimetres, about its track: for the Otter at `Hs = 0.4 m`, ~5 cm of sway. They are left
//! out. The sea is long-crested: [`WAVE_COMPONENTS`] components of amplitude `a_i` and
//! frequency `omega_i`. The frequencies are drawn one per equal band of
//! `[0.75, 1.75] omega_p`, and the amplitudes follow the Pierson-Moskowitz shape at those
//! frequencies, scaled so that `sum a_i^2 / 2 = Hs^2 / 16` exactly. The phases are random,
//! and the wave numbers follow deep water, `k_i = omega_i^2 / g` (harbour basins of 10-15 m
//! are deep for `lambda ~ 10 m`). Newman's approximation with a frequency-independent drift
//! coefficient gives the drift in terms of the squared wave envelope at the vessel,
//! `E^2(t) = |sum a_i exp(i theta_i)|^2`, where `theta_i = omega_i t - k_i (x, y).d_w + eps_i`.
//! Because the phases depend on the position, the encounter frequency comes out of the
//! formula. The mean of `E^2` is `sum a_i^2 = Hs^2 / 8`. The force and moment are:
//!
//! ```text
//! F = 0.5 rho g C_drift E^2 (B |cos b| + L |sin b|)   along the waves, b relative to the bow
//! X = F cos b,  Y = F sin b,  N = -0.5 rho g C_drift E^2 L (0.1 L) sin 2b
//! ```
//!
//! The wave yaw moment turns a drifting hull beam-on to the sea, as ships lie.
//!
//! **Current**: a constant, irrotational world vector. It enters the vessel's kinematics
//! (the hull's velocities are through the water) and the relative wind.
//!
//! Architecture invariant: deterministic given the seed (PCG64), and no allocation once
//! constructed. Stage presets are [`DisturbanceConfig::calm`],
//! [`DisturbanceConfig::moderate_waves`] and [`DisturbanceConfig::wind_and_waves`].

use core::f64::consts::{FRAC_PI_2, TAU};

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::vessel::{EnvForces, VesselParams, VesselState, sin_cos, wrap_pi};

/// Density of air, kg/m^3 (ISA sea level, 15 degC).
pub const AIR_DENSITY: f64 = 1.225;
/// Density of sea water, kg/m^3.
pub const WATER_DENSITY: f64 = 1025.0;
/// Acceleration of gravity, m/s^2.
pub const GRAVITY: f64 = 9.81;
/// Number of wave components of the irregular sea.
pub const WAVE_COMPONENTS: usize = 5;
/// Arm of the wave-drift yaw moment as a fraction of the hull length (see the module docs).
pub const WAVE_YAW_ARM_FRACTION: f64 = 0.1;

/// World direction (rad, counter-clockwise from east, `(-pi, pi]`) that a wind, sea or
/// current *coming from* the compass direction `from_deg` (degrees clockwise from north,
/// the meteorological convention) moves *towards*. A northerly (`0 deg`) blows towards
/// south: `-pi/2`.
pub fn towards_from_compass_from_deg(from_deg: f64) -> f64 {
    // Towards = from + 180 deg (compass), and a compass angle c is the world angle 90 deg - c.
    wrap_pi(FRAC_PI_2 - (from_deg + 180.0).to_radians())
}

/// Weather of an episode. [`Default`] is all off (stage 1). In TOML every field is optional
/// and unknown fields are rejected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Mean wind speed at the vessel's windage (about 1 m above the water), m/s. A 10 m
    /// anemometer reads ~25 % more over open water. Default 0 (off).
    pub wind_speed: f64,
    /// Direction the wind blows *towards*, world rad (counter-clockwise from east). Default 0.
    /// See [`towards_from_compass_from_deg`] for compass "from" directions.
    pub wind_direction: f64,
    /// Standard deviation of the gusts about the mean wind speed, m/s. Default 0 (steady).
    pub gust_std: f64,
    /// Correlation time of the gusts (Gauss-Markov time constant), s. Default 8 s.
    pub gust_time_constant: f64,
    /// Significant wave height `Hs`, m. Default 0 (off).
    pub wave_hs: f64,
    /// Peak period `Tp` of the wave spectrum, s. Default 3 s.
    pub wave_tp: f64,
    /// Direction the waves travel *towards*, world rad. Default 0.
    pub wave_direction: f64,
    /// Current speed, m/s. Default 0 (off).
    pub current_speed: f64,
    /// Direction the current sets *towards*, world rad. Default 0.
    pub current_direction: f64,
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        Self::calm()
    }
}

/// A field of a [`DisturbanceConfig`] that is non-finite or out of range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidDisturbance(pub &'static str);

impl core::fmt::Display for InvalidDisturbance {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "disturbance setting `{}` is non-finite or out of range",
            self.0
        )
    }
}

impl std::error::Error for InvalidDisturbance {}

impl DisturbanceConfig {
    /// No wind, waves or current: stages 1 and 2a.
    pub const fn calm() -> Self {
        Self {
            wind_speed: 0.0,
            wind_direction: 0.0,
            gust_std: 0.0,
            gust_time_constant: 8.0,
            wave_hs: 0.0,
            wave_tp: 3.0,
            wave_direction: 0.0,
            current_speed: 0.0,
            current_direction: 0.0,
        }
    }

    /// Stage 2b (Singapore, Pasir Panjang; the paper lists "waves" only): `Hs` 0.25 m,
    /// `Tp` 3 s, no wind, no current. The terminal waters are sheltered by the southern
    /// islands, and their sea is short chop plus ship wakes a few decimetres high.
    pub const fn moderate_waves() -> Self {
        Self {
            wave_hs: 0.25,
            wave_tp: 3.0,
            ..Self::calm()
        }
    }

    /// Stage 3 (Rotterdam; "wind + waves"), sized for sheltered harbour water:
    /// * wind 7 m/s at the hull (~8.5 m/s at 10 m, Beaufort 4-5), gusts 1.2 m/s std
    ///   (turbulence intensity ~17 %, typical near the surface among port structures), 8 s
    ///   correlation time;
    /// * a wind sea along the wind, `Hs` 0.4 m and `Tp` 2.6 s. This is the fetch-limited
    ///   JONSWAP growth for 8.5 m/s over ~8 km of basin and river:
    ///   `g Hs / U^2 = 1.6e-3 (g F / U^2)^(1/2)`, `g Tp / U = 0.286 (g F / U^2)^(1/3)`;
    /// * a 0.3 m/s current, a moderate tidal set in the river and harbour basins.
    ///
    /// All directions are 0. Rotate the whole weather per episode with
    /// [`DisturbanceConfig::rotated`].
    pub const fn wind_and_waves() -> Self {
        Self {
            wind_speed: 7.0,
            gust_std: 1.2,
            gust_time_constant: 8.0,
            wave_hs: 0.4,
            wave_tp: 2.6,
            current_speed: 0.3,
            ..Self::calm()
        }
    }

    /// The preset named `name`: `"calm"`, `"moderate_waves"` or `"wind_and_waves"` (the
    /// names stage files use), or `None`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "calm" => Some(Self::calm()),
            "moderate_waves" => Some(Self::moderate_waves()),
            "wind_and_waves" => Some(Self::wind_and_waves()),
            _ => None,
        }
    }

    /// The same weather with every direction turned by `angle` rad (counter-clockwise).
    pub fn rotated(self, angle: f64) -> Self {
        Self {
            wind_direction: wrap_pi(self.wind_direction + angle),
            wave_direction: wrap_pi(self.wave_direction + angle),
            current_direction: wrap_pi(self.current_direction + angle),
            ..self
        }
    }

    /// Whether wind, gusts, waves and current are all off.
    pub fn is_off(&self) -> bool {
        self.wind_speed == 0.0
            && self.gust_std == 0.0
            && self.wave_hs == 0.0
            && self.current_speed == 0.0
    }

    /// Checks that speeds, heights and the gust standard deviation are finite and `>= 0`,
    /// directions finite, and periods and time constants finite and `> 0`.
    pub fn validate(&self) -> Result<(), InvalidDisturbance> {
        let non_negative = [
            (self.wind_speed, "wind_speed"),
            (self.gust_std, "gust_std"),
            (self.wave_hs, "wave_hs"),
            (self.current_speed, "current_speed"),
        ];
        for (v, name) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InvalidDisturbance(name));
            }
        }
        for (v, name) in [
            (self.gust_time_constant, "gust_time_constant"),
            (self.wave_tp, "wave_tp"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidDisturbance(name));
            }
        }
        for (v, name) in [
            (self.wind_direction, "wind_direction"),
            (self.wave_direction, "wave_direction"),
            (self.current_direction, "current_direction"),
        ] {
            if !v.is_finite() {
                return Err(InvalidDisturbance(name));
            }
        }
        Ok(())
    }
}

/// One regular wave component of the irregular sea.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct WaveComponent {
    /// Amplitude, m.
    amplitude: f64,
    /// Circular frequency, rad/s.
    omega: f64,
    /// Deep-water wave number `omega^2 / g`, rad/m.
    k: f64,
    /// Phase, rad.
    phase: f64,
}

/// The seeded weather of one episode: gust state, wave components, clock. Deterministic:
/// the same configuration and seed always give the same sequence of forces.
#[derive(Debug, Clone)]
pub struct Disturbance {
    /// The sanitised configuration this was built from.
    cfg: DisturbanceConfig,
    /// Gust noise source.
    rng: Pcg64,
    /// Start of the current gust interval, s.
    t_prev: f64,
    /// End of the current gust interval (the clock), s.
    t_now: f64,
    /// Gust at `t_prev`, m/s.
    gust_prev: f64,
    /// Gust at `t_now`, m/s.
    gust_now: f64,
    /// Unit vector the wind blows towards (world).
    wind_dir: (f64, f64),
    /// Unit vector the waves travel towards (world).
    wave_dir: (f64, f64),
    /// World current velocity, m/s.
    current: (f64, f64),
    /// Whether any wind (mean or gust) acts.
    wind_on: bool,
    /// Whether waves act.
    waves_on: bool,
    /// The irregular sea, [`WAVE_COMPONENTS`] components.
    waves: [WaveComponent; WAVE_COMPONENTS],
}

impl Disturbance {
    /// Builds the weather of `cfg` from `seed`. It draws the wave frequencies and phases and
    /// the initial gust (from the gusts' stationary distribution) with
    /// `Pcg64::seed_from_u64(seed)`, and sets the clock to 0.
    ///
    /// Fields that [`DisturbanceConfig::validate`] would reject are sanitised: a
    /// non-finite or negative magnitude turns that effect off, a non-finite direction becomes
    /// 0, and a non-positive period or time constant turns waves or gusts off. No panics.
    pub fn new(cfg: &DisturbanceConfig, seed: u64) -> Self {
        let cfg = sanitise(*cfg);
        let mut rng = Pcg64::seed_from_u64(seed);

        let mut waves = [WaveComponent::default(); WAVE_COMPONENTS];
        let waves_on = cfg.wave_hs > 0.0;
        if waves_on {
            let omega_p = TAU / cfg.wave_tp;
            let (lo, hi) = (0.75 * omega_p, 1.75 * omega_p);
            let band = (hi - lo) / WAVE_COMPONENTS as f64;
            let mut var = 0.0;
            for (i, w) in waves.iter_mut().enumerate() {
                let omega = lo + band * (i as f64 + rng.random::<f64>());
                // Pierson-Moskowitz shape S ~ omega^-5 exp(-1.25 (omega_p / omega)^4); the
                // constant cancels in the normalisation below.
                let x = omega_p / omega;
                let s = omega.powi(-5) * (-1.25 * x.powi(4)).exp();
                let a2 = s * band;
                var += a2;
                *w = WaveComponent {
                    amplitude: a2, // squared for now
                    omega,
                    k: omega * omega / GRAVITY,
                    phase: TAU * rng.random::<f64>(),
                };
            }
            // sum a_i^2 / 2 = Hs^2 / 16.
            let target = cfg.wave_hs * cfg.wave_hs / 8.0;
            for w in &mut waves {
                w.amplitude = (w.amplitude / var * target).sqrt();
            }
        }

        let gust_on = cfg.gust_std > 0.0;
        let n0: f64 = rng.sample(StandardNormal);
        let gust0 = if gust_on { cfg.gust_std * n0 } else { 0.0 };
        let (ws, wc) = cfg.wind_direction.sin_cos();
        let (vs, vc) = cfg.wave_direction.sin_cos();
        let (cs, cc) = cfg.current_direction.sin_cos();
        Self {
            cfg,
            rng,
            t_prev: 0.0,
            t_now: 0.0,
            gust_prev: gust0,
            gust_now: gust0,
            wind_dir: (wc, ws),
            wave_dir: (vc, vs),
            current: (cfg.current_speed * cc, cfg.current_speed * cs),
            wind_on: cfg.wind_speed > 0.0 || gust_on,
            waves_on,
            waves,
        }
    }

    /// The (sanitised) configuration.
    pub fn config(&self) -> &DisturbanceConfig {
        &self.cfg
    }

    /// The clock, s: the sum of all [`Disturbance::advance`] steps.
    pub fn time(&self) -> f64 {
        self.t_now
    }

    /// Advances the clock by `dt` s and draws the gust at the new time. Call it once per
    /// decision tick, *before* stepping the vessels through `[time_before, time()]`. Forces
    /// at sub-step times inside that interval interpolate the gust. A `dt` that is not finite
    /// and positive does nothing.
    pub fn advance(&mut self, dt: f64) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        self.t_prev = self.t_now;
        self.gust_prev = self.gust_now;
        self.t_now += dt;
        let n: f64 = self.rng.sample(StandardNormal);
        if self.cfg.gust_std > 0.0 {
            let phi = (-dt / self.cfg.gust_time_constant).exp();
            self.gust_now =
                phi * self.gust_now + self.cfg.gust_std * (1.0 - phi * phi).max(0.0).sqrt() * n;
        }
    }

    /// The gust at the clock, m/s (deviation from the mean wind speed).
    pub fn gust(&self) -> f64 {
        self.gust_now
    }

    /// Wind speed at time `t`, m/s: the mean plus the gust, linearly interpolated within the
    /// last [`Disturbance::advance`] interval (held outside it), clipped at 0.
    #[inline]
    pub fn wind_speed_at(&self, t: f64) -> f64 {
        let span = self.t_now - self.t_prev; // 0 before the first advance
        let w = if span > 0.0 && t.is_finite() {
            ((t - self.t_prev) / span).clamp(0.0, 1.0)
        } else {
            1.0
        };
        (self.cfg.wind_speed + self.gust_prev + w * (self.gust_now - self.gust_prev)).max(0.0)
    }

    /// World current velocity `(east, north)`, m/s.
    #[inline]
    pub fn current(&self) -> (f64, f64) {
        self.current
    }

    /// Wind and wave loads on a vessel at time `t` (s, on the clock of
    /// [`Disturbance::advance`]) in `state`. Forces are in the body frame at the centre of
    /// gravity, and the current is included. Exactly [`EnvForces::ZERO`] when everything is
    /// off. Allocation-free; its cost is dominated by the wave components' `sin_cos`.
    #[inline]
    pub fn forces(&self, t: f64, state: &VesselState, params: &VesselParams) -> EnvForces {
        let (cx, cy) = self.current;
        let mut f = EnvForces {
            current_x: cx,
            current_y: cy,
            ..EnvForces::ZERO
        };
        if !(self.wind_on || self.waves_on) {
            return f;
        }
        let (sn, cs) = sin_cos(state.psi);
        if self.wind_on {
            let w = self.wind_speed_at(t);
            // Vessel velocity over ground (world), then air relative to the hull (body).
            let gx = cs * state.u - sn * state.v + cx;
            let gy = sn * state.u + cs * state.v + cy;
            let (rx, ry) = (w * self.wind_dir.0 - gx, w * self.wind_dir.1 - gy);
            let (ax, ay) = (cs * rx + sn * ry, -sn * rx + cs * ry);
            let (bx, by) = (-(cs * gx + sn * gy), -(-sn * gx + cs * gy)); // still air
            let (x1, y1) = wind_load(params, ax, ay);
            let (x0, y0) = wind_load(params, bx, by);
            f.surge += x1 - x0;
            f.sway += y1 - y0;
            f.yaw += (y1 - y0) * params.wind_cp_x;
        }
        if self.waves_on {
            let along = state.x * self.wave_dir.0 + state.y * self.wave_dir.1;
            let (mut re, mut im) = (0.0, 0.0);
            for c in &self.waves {
                let (s, co) = sin_cos(c.omega * t - c.k * along + c.phase);
                re += c.amplitude * co;
                im += c.amplitude * s;
            }
            let e2 = re * re + im * im;
            // Wave travel direction in the body frame.
            let cb = cs * self.wave_dir.0 + sn * self.wave_dir.1;
            let sb = -sn * self.wave_dir.0 + cs * self.wave_dir.1;
            let q = 0.5 * WATER_DENSITY * GRAVITY * params.wave_drift_coeff * e2;
            let mag = q * (params.beam * cb.abs() + params.length * sb.abs());
            f.surge += mag * cb;
            f.sway += mag * sb;
            f.yaw -= q * params.length * (WAVE_YAW_ARM_FRACTION * params.length) * (2.0 * sb * cb);
        }
        f
    }
}

/// Quadratic wind drag `(X, Y)`, N, for air moving at `(ax, ay)` m/s relative to the hull
/// (body frame).
#[inline]
fn wind_load(p: &VesselParams, ax: f64, ay: f64) -> (f64, f64) {
    let q = 0.5 * AIR_DENSITY * (ax * ax + ay * ay).sqrt() * p.windage_height;
    (q * p.wind_cx * p.beam * ax, q * p.wind_cy * p.length * ay)
}

/// Replaces settings that [`DisturbanceConfig::validate`] rejects with "off" values.
fn sanitise(mut c: DisturbanceConfig) -> DisturbanceConfig {
    let mag = |v: f64| if v.is_finite() && v > 0.0 { v } else { 0.0 };
    let dir = |v: f64| if v.is_finite() { wrap_pi(v) } else { 0.0 };
    c.wind_speed = mag(c.wind_speed);
    c.gust_std = mag(c.gust_std);
    c.wave_hs = mag(c.wave_hs);
    c.current_speed = mag(c.current_speed);
    c.wind_direction = dir(c.wind_direction);
    c.wave_direction = dir(c.wave_direction);
    c.current_direction = dir(c.current_direction);
    if !(c.gust_time_constant.is_finite() && c.gust_time_constant > 0.0) {
        c.gust_std = 0.0;
        c.gust_time_constant = DisturbanceConfig::calm().gust_time_constant;
    }
    if !(c.wave_tp.is_finite() && c.wave_tp > 0.0) {
        c.wave_hs = 0.0;
        c.wave_tp = DisturbanceConfig::calm().wave_tp;
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
    /// result would read as an error of 0 and pass the check.
    fn worse(worst: f64, err: f64) -> f64 {
        if err.is_nan() || err > worst {
            err
        } else {
            worst
        }
    }
    use crate::vessel::{Controller, Demand, SUBSTEP_S, step_tick};
    use core::f64::consts::PI;
    use portpilot_protocol::TICK_PERIOD_S;

    const P: VesselParams = VesselParams::OTTER;
    const TICK: f64 = TICK_PERIOD_S as f64;

    fn moving(psi: f64, u: f64) -> VesselState {
        VesselState {
            u,
            ..VesselState::at_rest(10.0, -5.0, psi)
        }
    }

    #[test]
    fn sin_cos_matches_std() {
        let mut worst: f64 = 0.0;
        for k in -200_000..200_000 {
            let x = f64::from(k) * 0.013_7 + 1e-3 * f64::from(k % 7);
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worse(worse(worst, (s - s0).abs()), (c - c0).abs());
        }
        for x in [0.0, 1e5, -1e5, 9.99e5, FRAC_PI_2, PI, -PI, 3.0 * FRAC_PI_2] {
            let (s, c) = sin_cos(x);
            worst = worse(worse(worst, (s - x.sin()).abs()), (c - x.cos()).abs());
        }
        assert!(worst < 1e-12, "worst error {worst:e}");
    }

    #[test]
    fn off_gives_exactly_zero() {
        let mut d = Disturbance::new(&DisturbanceConfig::default(), 3);
        assert!(DisturbanceConfig::calm().is_off());
        for k in 0..200 {
            d.advance(TICK);
            let s = VesselState {
                v: 0.3,
                r: 0.1,
                ..moving(0.1 * f64::from(k), 2.5)
            };
            let f = d.forces(d.time(), &s, &P);
            assert_eq!(f, EnvForces::ZERO);
        }
        assert_eq!(d.current(), (0.0, 0.0));
    }

    #[test]
    fn presets_are_valid_and_toml_loads() {
        for c in [
            DisturbanceConfig::calm(),
            DisturbanceConfig::moderate_waves(),
            DisturbanceConfig::wind_and_waves(),
        ] {
            assert_eq!(c.validate(), Ok(()));
        }
        assert_eq!(
            DisturbanceConfig::preset("wind_and_waves"),
            Some(DisturbanceConfig::wind_and_waves())
        );
        assert_eq!(
            DisturbanceConfig::preset("calm"),
            Some(DisturbanceConfig::default())
        );
        assert_eq!(DisturbanceConfig::preset("storm"), None);
        let c: DisturbanceConfig = toml::from_str("wind_speed = 5.0\nwave_hs = 0.2\n").unwrap();
        assert_eq!(c.wind_speed, 5.0);
        assert_eq!(c.gust_std, 0.0);
        assert!(toml::from_str::<DisturbanceConfig>("wind = 5.0\n").is_err());
        let bad = DisturbanceConfig {
            wave_tp: 0.0,
            ..DisturbanceConfig::moderate_waves()
        };
        assert_eq!(bad.validate(), Err(InvalidDisturbance("wave_tp")));
        // ... and the sanitised weather has the waves off rather than NaN.
        let d = Disturbance::new(&bad, 1);
        assert_eq!(d.forces(1.0, &moving(0.0, 1.0), &P), EnvForces::ZERO);
    }

    #[test]
    fn compass_from_helper() {
        // A northerly blows towards the south, a westerly towards the east.
        assert!((towards_from_compass_from_deg(0.0) + PI / 2.0).abs() < 1e-12);
        assert!(towards_from_compass_from_deg(270.0).abs() < 1e-12);
        assert!((towards_from_compass_from_deg(90.0) - PI).abs() < 1e-12);
        assert!((towards_from_compass_from_deg(180.0) - PI / 2.0).abs() < 1e-12);
    }

    fn trace(cfg: &DisturbanceConfig, seed: u64) -> Vec<EnvForces> {
        let mut d = Disturbance::new(cfg, seed);
        let mut out = Vec::new();
        for k in 0..400 {
            let t0 = d.time();
            d.advance(TICK);
            let s = moving(0.01 * f64::from(k), 2.0);
            out.push(d.forces(t0 + 0.2, &s, &P));
        }
        out
    }

    #[test]
    fn same_seed_same_forces_different_seed_different() {
        let cfg = DisturbanceConfig::wind_and_waves().rotated(0.7);
        let (a, b, c) = (trace(&cfg, 11), trace(&cfg, 11), trace(&cfg, 12));
        let bits = |v: &[EnvForces]| {
            v.iter()
                .flat_map(|f| [f.surge, f.sway, f.yaw].map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_ne!(bits(&a), bits(&c));
        // Waves alone also depend on the seed (through the phases).
        let w = DisturbanceConfig::moderate_waves();
        assert_ne!(bits(&trace(&w, 1)), bits(&trace(&w, 2)));
    }

    /// Mean world-frame wind force on a vessel held still at heading `psi`.
    fn mean_wind_force(speed: f64, gust: f64, dir: f64, psi: f64) -> (f64, f64) {
        let cfg = DisturbanceConfig {
            wind_speed: speed,
            wind_direction: dir,
            gust_std: gust,
            ..DisturbanceConfig::calm()
        };
        let mut d = Disturbance::new(&cfg, 5);
        let s = VesselState::at_rest(0.0, 0.0, psi);
        let (sn, cs) = psi.sin_cos();
        let (mut fx, mut fy) = (0.0, 0.0);
        let n = 40_000;
        for _ in 0..n {
            let t0 = d.time();
            d.advance(TICK);
            let f = d.forces(t0 + 0.25, &s, &P);
            fx += cs * f.surge - sn * f.sway;
            fy += sn * f.surge + cs * f.sway;
        }
        (fx / f64::from(n), fy / f64::from(n))
    }

    #[test]
    fn wind_on_a_held_vessel_points_downwind_and_scales_with_v_squared() {
        let dir: f64 = 0.4;
        let (wx, wy) = (dir.cos(), dir.sin());
        for rel in [0.0, PI / 4.0, PI / 2.0, PI, -2.5] {
            let psi = dir + rel;
            let (fx, fy) = mean_wind_force(4.0, 0.5, dir, psi);
            let (gx, gy) = mean_wind_force(8.0, 0.5, dir, psi);
            let (m1, m2) = (fx.hypot(fy), gx.hypot(gy));
            let along = (fx * wx + fy * wy) / m1;
            assert!(along > 0.7, "rel {rel}: force not downwind ({fx}, {fy})");
            // Bow, beam and stern winds: the force is along the wind.
            if (rel % (PI / 2.0)).abs() < 1e-9 {
                assert!(along > 0.999, "rel {rel}: along {along}");
            }
            let ratio = m2 / m1;
            assert!((ratio - 4.0).abs() < 0.4, "rel {rel}: ratio {ratio}");
        }
        // Beam wind of 7 m/s on the Otter: 0.5 rho c_y L h V^2 ~ 19 N.
        let (fx, fy) = mean_wind_force(7.0, 0.0, FRAC_PI_2, 0.0);
        assert!(fx.abs() < 1e-9 && (fy - 18.9).abs() < 0.2, "({fx}, {fy})");
    }

    #[test]
    fn gusts_have_the_configured_std_dev() {
        let cfg = DisturbanceConfig {
            wind_speed: 6.0,
            gust_std: 1.5,
            ..DisturbanceConfig::calm()
        };
        let mut d = Disturbance::new(&cfg, 99);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            d.advance(TICK);
            let g = d.gust();
            s1 += g;
            s2 += g * g;
        }
        let mean = s1 / f64::from(n);
        let std = (s2 / f64::from(n) - mean * mean).sqrt();
        eprintln!("gust mean {mean:.4} std {std:.4} (want 0, 1.5)");
        assert!((std - 1.5).abs() < 0.15 * 1.5, "std {std}");
        assert!(mean.abs() < 0.1, "mean {mean}");
        // Correlated over the time constant: lag-one-tick autocorrelation ~ exp(-0.5 / 8).
        let mut d = Disturbance::new(&cfg, 100);
        let (mut c, mut v, mut prev) = (0.0, 0.0, d.gust());
        for _ in 0..n {
            d.advance(TICK);
            c += prev * d.gust();
            v += prev * prev;
            prev = d.gust();
        }
        let rho = c / v;
        assert!(
            (rho - (-TICK / 8.0).exp()).abs() < 0.02,
            "autocorrelation {rho}"
        );
    }

    #[test]
    fn wave_drift_is_along_the_waves_and_scales_with_hs_squared() {
        let mean_drift = |hs: f64, psi: f64| {
            let cfg = DisturbanceConfig {
                wave_hs: hs,
                wave_tp: 3.0,
                wave_direction: 1.0,
                ..DisturbanceConfig::calm()
            };
            let d = Disturbance::new(&cfg, 8);
            let s = VesselState::at_rest(0.0, 0.0, psi);
            let (sn, cs) = psi.sin_cos();
            let (mut fx, mut fy) = (0.0, 0.0);
            let n = 20_000;
            for k in 0..n {
                let f = d.forces(f64::from(k) * 0.37, &s, &P);
                fx += cs * f.surge - sn * f.sway;
                fy += sn * f.surge + cs * f.sway;
            }
            (fx / f64::from(n), fy / f64::from(n))
        };
        let (fx, fy) = mean_drift(0.4, 1.0 + FRAC_PI_2); // beam seas
        let along = (fx * 1.0f64.cos() + fy * 1.0f64.sin()) / fx.hypot(fy);
        assert!(along > 0.999, "along {along}");
        // Mean: 0.5 rho g C (Hs^2 / 8) L = 10.05 N in beam seas (within sampling error).
        let want = 0.5 * WATER_DENSITY * GRAVITY * P.wave_drift_coeff * 0.02 * P.length;
        assert!(
            (fx.hypot(fy) - want).abs() < 0.15 * want,
            "{} vs {want}",
            fx.hypot(fy)
        );
        let (gx, gy) = mean_drift(0.2, 1.0 + FRAC_PI_2);
        let ratio = fx.hypot(fy) / gx.hypot(gy);
        assert!((ratio - 4.0).abs() < 0.4, "ratio {ratio}");
    }

    #[test]
    fn drifting_vessel_goes_downwind_and_downstream() {
        // Wind towards east, current towards north, thrusters off.
        let cfg = DisturbanceConfig {
            wind_speed: 8.0,
            wind_direction: 0.0,
            current_speed: 0.3,
            current_direction: FRAC_PI_2,
            ..DisturbanceConfig::calm()
        };
        let mut d = Disturbance::new(&cfg, 4);
        let mut s = VesselState::at_rest(0.0, 0.0, 2.0);
        let mut c = Controller::new();
        for _ in 0..240 {
            let t0 = d.time();
            d.advance(TICK);
            step_tick(&P, &mut c, &mut s, Demand::THRUSTERS_OFF, t0, |t, st| {
                d.forces(t, st, &P)
            });
        }
        // 120 s: the current alone carries it 36 m north; the wind pushes it east.
        eprintln!(
            "drift after 120 s: ({:.2}, {:.2}) m, psi {:.2}",
            s.x, s.y, s.psi
        );
        assert!(s.x > 2.0, "downwind x = {}", s.x);
        assert!((s.y - 36.0).abs() < 6.0, "downstream y = {}", s.y);
        assert_eq!((s.thrust_left, s.thrust_right), (0.0, 0.0));
        // Current alone, from rest: the hull moves exactly with the water.
        let cfg = DisturbanceConfig {
            current_speed: 0.5,
            current_direction: -1.0,
            ..DisturbanceConfig::calm()
        };
        let d = Disturbance::new(&cfg, 4);
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        for _ in 0..20 {
            step_tick(&P, &mut c, &mut s, Demand::THRUSTERS_OFF, 0.0, |t, st| {
                d.forces(t, st, &P)
            });
        }
        let want = (5.0 * (-1.0f64).cos(), 5.0 * (-1.0f64).sin());
        assert!((s.x - want.0).abs() < 1e-9 && (s.y - want.1).abs() < 1e-9);
        assert_eq!(d.current(), (0.5 * (-1.0f64).cos(), 0.5 * (-1.0f64).sin()));
    }

    #[test]
    fn stage_three_loads_stay_well_below_the_thrust() {
        let total = 2.0 * P.thrust_max_forward;
        let yaw_max = P.thruster_arm * (P.thrust_max_forward + P.thrust_max_reverse);
        let mut worst_f: f64 = 0.0;
        let mut worst_n: f64 = 0.0;
        let mut mean_f = 0.0;
        let mut count = 0.0;
        for seed in 0..4 {
            let cfg = DisturbanceConfig::wind_and_waves().rotated(0.3 * seed as f64);
            let mut d = Disturbance::new(&cfg, seed);
            for k in 0..14_400 {
                // Two hours per seed, all headings and speeds.
                let t0 = d.time();
                d.advance(TICK);
                let psi = 0.0137 * f64::from(k);
                let u = [0.0, 1.0, 2.5][k as usize % 3];
                let s = VesselState {
                    x: 0.8 * f64::from(k),
                    ..moving(psi, u)
                };
                for j in 0..10 {
                    let f = d.forces(t0 + f64::from(j) * SUBSTEP_S, &s, &P);
                    let m = f.surge.hypot(f.sway);
                    worst_f = worse(worst_f, m);
                    worst_n = worse(worst_n, f.yaw.abs());
                    mean_f += m;
                    count += 1.0;
                }
            }
        }
        mean_f /= count;
        eprintln!(
            "stage 3 loads: mean |F| {mean_f:.1} N, max |F| {worst_f:.1} N ({:.0} % of {total:.0} N), \
             max |N| {worst_n:.1} N m ({:.0} % of {yaw_max:.0} N m)",
            100.0 * worst_f / total,
            100.0 * worst_n / yaw_max
        );
        assert!(worst_f < 0.4 * total, "max force {worst_f}");
        assert!(worst_n < 0.4 * yaw_max, "max moment {worst_n}");
        assert!(mean_f > 2.0, "stage 3 is not calm: {mean_f}");
    }

    #[test]
    fn vessel_stays_controllable_in_stage_three() {
        // Cruise at 2 m/s into, across and with the weather: speed holds within 10 %, and the
        // heading drifts little.
        for rel in [0.0, FRAC_PI_2, PI, -2.0] {
            let cfg = DisturbanceConfig::wind_and_waves().rotated(rel);
            let mut d = Disturbance::new(&cfg, 21);
            let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
            let mut c = Controller::new();
            let mut err_sum = 0.0;
            let mut n = 0.0;
            for k in 0..600 {
                let t0 = d.time();
                d.advance(TICK);
                step_tick(&P, &mut c, &mut s, Demand::new(0.0, 2.0), t0, |t, st| {
                    d.forces(t, st, &P)
                });
                if k > 60 {
                    err_sum += (s.u - 2.0).abs();
                    n += 1.0;
                }
            }
            let mean_err = err_sum / n;
            assert!(mean_err < 0.2, "rel {rel}: mean surge error {mean_err}");
            assert!(s.r.abs() < 0.1, "rel {rel}: r {}", s.r);
        }
    }

    /// `cargo test -p portpilot-sim --release -- --ignored --nocapture bench_forces_ns`
    #[test]
    #[ignore]
    fn bench_forces_ns() {
        let mut d = Disturbance::new(&DisturbanceConfig::wind_and_waves(), 1);
        d.advance(TICK);
        let n = 5_000_000u32;
        let mut acc = 0.0;
        let t = std::time::Instant::now();
        for k in 0..n {
            let s = moving(1e-6 * f64::from(k), 2.0);
            let f = d.forces(std::hint::black_box(0.1 + 1e-7 * f64::from(k)), &s, &P);
            acc += f.surge + f.sway + f.yaw;
        }
        let ns = t.elapsed().as_secs_f64() * 1e9 / f64::from(n);
        eprintln!("Disturbance::forces (wind + waves): {ns:.1} ns per call ({acc})");
        // A full tick of one vessel: disturbance + dynamics.
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        let ticks = 1_000_000u32;
        let t = std::time::Instant::now();
        for k in 0..ticks {
            let t0 = d.time();
            if k % 10 == 0 {
                d.advance(TICK);
            }
            let dem = Demand::new(if k & 64 == 0 { 0.3 } else { -0.3 }, 2.0);
            step_tick(&P, &mut c, &mut s, dem, t0, |t, st| d.forces(t, st, &P));
        }
        let per_tick = t.elapsed().as_secs_f64() / f64::from(ticks);
        eprintln!(
            "vessel tick with stage-3 weather: {:.0} ns ({:.0} vessel ticks/s) ({s:?})",
            per_tick * 1e9,
            1.0 / per_tick
        );
    }
}
