//! The 3-DOF vessel model and its low-level controller.
//!
//! A small twin-thruster USV (default numbers: the Maritime Robotics Otter, 2 m long) in
//! the horizontal plane, after Fossen's maneuvering model
//!
//! ```text
//! M nu_dot + C(nu) nu + D(nu) nu = tau + tau_env        nu  = (u, v, r), through the water
//! eta_dot = R(psi) nu + V_current                       eta = (x, y, psi), world frame
//! ```
//!
//! in the workspace's one frame (see `portpilot_protocol`): world `x` east, `y` north, heading
//! `psi` counter-clockwise from east; body `x` forward, `y` to port; sway `v` positive to port;
//! yaw rate `r` positive counter-clockwise, so a starboard turn has `r < 0`.
//!
//! * `M = diag(m - X_udot, m - Y_vdot, I_z - N_rdot)`: rigid body plus added mass, body
//!   origin at the centre of gravity (so `M_RB` is diagonal).
//! * `C(nu) nu = C_RB(nu) nu + s C_A(nu) nu`, with
//!   `C_RB nu = (-m v r, m u r, 0)` and `C_A nu = (-A22 v r, A11 u r, (A22 - A11) u v)`
//!   (`A11 = -X_udot`, `A22 = -Y_vdot`). The last entry is the Munk moment; `s` is
//!   [`VesselParams::added_mass_coriolis_scale`]. It scales all of `C_A` together, which
//!   keeps `C` skew-symmetric, so the Coriolis terms never add or remove energy.
//! * `D(nu) nu = -(X_u u + X_|u|u |u| u, Y_v v + Y_|v|v |v| v, N_r r + N_|r|r |r| r)`:
//!   linear plus quadratic damping, with hydrodynamic derivatives in Fossen's sign
//!   convention (all negative).
//! * `tau = (F_l + F_r, 0, l (F_r - F_l))`: differential thrust, thrusters at `y = +-l`.
//!   The starboard (right) thruster is at `y = -l`, so pushing it harder gives a positive,
//!   counter-clockwise (port-turning) moment.
//! * The current is constant in the world frame (irrotational), so the equations hold for the
//!   velocity relative to the water, and the current only enters the kinematics. The state's
//!   `u, v` are therefore speeds *through the water*.
//!
//! **Actuators.** Each thruster's force follows its command through a first-order lag with
//! time constant [`VesselParams::thruster_time_constant`]. Together with the hull's inertia
//! this gives the turning delay. Forces are held within `[-thrust_max_reverse,
//! thrust_max_forward]` at every sub-step.
//!
//! **Low-level controller** ([`Controller`]). This is what the policy's `(yaw_rate, surge)`
//! demand drives. A feed-forward from the damping and Coriolis model plus PI feedback on the
//! surge and yaw-rate errors gives a surge force and a yaw moment. These go through the
//! differential-thrust allocation with yaw priority: when the thrusters cannot deliver both,
//! the turn is kept and the surge force reduced. Back-calculation anti-windup keeps both
//! integrators bounded.
//!
//! **Integration.** [`step`] advances one physics sub-step of `dt` (0.05 s in the world, see
//! [`SUBSTEP_S`]) with a linearly-implicit Euler scheme, in this order:
//!
//! 1. thruster lag, backward Euler: `F += dt / (T + dt) (F_cmd - F)`;
//! 2. velocities: damping implicit with its coefficient frozen at the start of the step,
//!    Coriolis and forces explicit, e.g.
//!    `u' = (m11 u + dt (tau_x + cor_x)) / (m11 + dt (-X_u - X_|u|u |u|))`;
//! 3. pose with the new velocities, rotated at the mid-step heading `psi + dt r' / 2`
//!    (semi-implicit, symplectic-Euler style).
//!
//! The damping never overshoots, whatever the speed or `dt`, and steady states are exact
//! (at equilibrium the implicit and explicit forms agree). The only explicit terms are the
//! energy-neutral Coriolis rotations (per-step growth `~(dt r)^2 / 2`, far below the damping)
//! and the bounded forces. The model runs stably at `dt = 0.05 s` under any demand
//! (tested for 10 minutes of random demands).
//!
//! **Measured figures** with the defaults (see the tests):
//! * top speed at full thrust 3.12 m/s (2 x 119.7 N, ~6 kn);
//! * a step in yaw-rate demand from 0 to 0.35 rad/s at 2 m/s cruise: 0.053 rad/s (15 % of
//!   the demand) after 0.2 s, 90 % after 0.85 s (the tests require < 2.5 s), settled to well
//!   within 1 % (the tests require 5 %), with the speed held;
//! * the full 0.35 rad/s turn is also held at the 2.5 m/s maximum surge demand, with the
//!   speed held too (thrusters at 108 and 66 N of their 119.7 N);
//! * release build, reference machine (2 vCPU, noisy): one [`step`] ~43 ns. A tick of one
//!   vessel ([`step_tick`]) in stage-3 weather, including ten
//!   `crate::disturbance::Disturbance::forces` calls at ~85-100 ns each, takes ~1.4 us,
//!   i.e. ~700 k vessel ticks/s per core (ignored tests `bench_step_ns`, `bench_forces_ns`).
//!
//! Architecture invariant: no allocation and no panics on the step path. Non-finite
//! demands mean "thrusters off" (commands zero, integrators reset), never a NaN state.

use core::f64::consts::{PI, TAU};

use portpilot_protocol::{PHYSICS_SUBSTEPS, TICK_PERIOD_NS};
use serde::{Deserialize, Serialize};

/// One physics sub-step, s: [`TICK_PERIOD_NS`] split into [`PHYSICS_SUBSTEPS`] (0.05 s).
pub const SUBSTEP_S: f64 = TICK_PERIOD_NS as f64 / 1e9 / PHYSICS_SUBSTEPS as f64;

/// Bound applied to both demand components (rad/s, m/s) before the controller uses them.
/// It sits far above anything the vessel can reach, so it never changes behaviour, and it
/// keeps absurd finite demands (`1e300`) from overflowing the feed-forward.
pub const DEMAND_LIMIT: f64 = 10.0;

/// Physical and control parameters of one vessel type. Defaults: the Maritime Robotics
/// Otter USV.
///
/// Main sources: Fossen's MSS toolbox model of the Otter (`VESSELS/models/otter.m`, github
/// `cybergalactic/MSS`) and T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion
/// Control*, 2nd ed., Wiley 2021 (cited as "Fossen 2021"). Hydrodynamic derivatives use
/// Fossen's sign convention: added masses and damping derivatives are negative.
/// [`VesselParams::validate`] checks the signs and ranges.
///
/// In a TOML file every field is optional (missing ones take the default) and unknown
/// fields are rejected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VesselParams {
    // --- Rigid body -------------------------------------------------------------------
    /// Mass `m`, kg. Default 55 kg, the Otter's mass in MSS `otter.m`, including a light
    /// sensor payload. MSS's example adds 25 kg; set 80 for a heavily loaded vessel.
    pub mass: f64,
    /// Yaw moment of inertia about the centre of gravity `I_z`, kg m^2. Default 13.75 =
    /// `m (0.25 L)^2`, MSS `otter.m`'s radius of gyration `R66 = 0.25 L`.
    pub iz: f64,

    // --- Added mass (negative) --------------------------------------------------------
    /// Surge added mass `X_udot`, kg (negative). Default -5.5 = -0.1 m. Söding's (1982)
    /// estimate `A11 = 2.7 rho nabla^(5/3) / L^2`, which MSS `addedMassSurge` uses, gives
    /// 5.3 kg for the Otter; rounded to a tenth of the mass.
    pub x_udot: f64,
    /// Sway added mass `Y_vdot`, kg (negative). Default -82.5 = -1.5 m (MSS `otter.m`).
    pub y_vdot: f64,
    /// Yaw added inertia `N_rdot`, kg m^2 (negative). Default -23.375 = -1.7 I_z
    /// (MSS `otter.m`).
    pub n_rdot: f64,
    /// Fraction `s` of the ideal-flow added-mass Coriolis matrix `C_A` kept, 0..1. Default
    /// 0.1. At full strength (1) its Munk moment `(A22 - A11) u v` makes the open-loop hull
    /// strongly unstable in yaw (unstable pole ~+1.4 rad/s at 2.5 m/s). On real hulls the
    /// viscous lift of hull and skegs aft of the centre of gravity largely cancels that
    /// moment, but a diagonal damping model has no such term. MSS `otter.m` offers to drop
    /// `C_A`'s yaw coupling altogether "if stability problems". 0.1 is the round fraction that
    /// keeps the open-loop hull directionally stable (Routh: `|Y_v| |N_r| > (m + s A11)
    /// s (A22 - A11) u^2`) up to top speed.
    pub added_mass_coriolis_scale: f64,

    // --- Damping (negative) -----------------------------------------------------------
    /// Linear surge damping `X_u`, N s/m (negative). Default -30. Together with
    /// [`VesselParams::x_uu`] it makes the full bollard thrust (2 x 119.7 N) balance the
    /// drag at 3.12 m/s, MSS `otter.m`'s 6 kn top speed. MSS uses a purely linear
    /// `X_u = -24.4 g / U_max`; here 40 % of the drag at top speed is linear and 60 %
    /// quadratic, as a displacement hull at `Fn ~ 0.7` has mostly speed-squared resistance.
    pub x_u: f64,
    /// Linear sway damping `Y_v`, N s/m (negative). Default -137.5 = -(m - Y_vdot) / T_sway
    /// with MSS `otter.m`'s sway time constant `T_sway = 1 s`.
    pub y_v: f64,
    /// Linear yaw damping `N_r`, N m s/rad (negative). Default -37.125 =
    /// -(I_z - N_rdot) / T_yaw with MSS `otter.m`'s yaw time constant `T_yaw = 1 s`.
    pub n_r: f64,
    /// Quadratic surge damping `X_|u|u`, N s^2/m^2 (negative). Default -15 (see
    /// [`VesselParams::x_u`]).
    pub x_uu: f64,
    /// Quadratic sway damping `Y_|v|v`, N s^2/m^2 (negative). Default -275 = cross-flow drag
    /// `-0.5 rho C_d (2 L T)` of the two pontoons: `rho` 1025 kg/m^3, `C_d` 1.0 (2-D
    /// cross-flow of a blunt section, Hoerner), draft `T` 0.134 m (MSS `otter.m` at 55 kg),
    /// `L` 2 m (Fossen 2021, strip-theory cross-flow drag).
    pub y_vv: f64,
    /// Quadratic yaw damping `N_|r|r`, N m s^2/rad^2 (negative). Default -68.7 = the same
    /// strips integrated for yaw: `-0.5 rho C_d (2 T) * integral |x|^3 dx` over `[-L/2, L/2]`.
    pub n_rr: f64,

    // --- Thrusters --------------------------------------------------------------------
    /// Lateral arm `l` of each thruster, m: half the distance between the two thrusters.
    /// Default 0.395 m, the Otter's pontoon offset (MSS `otter.m` `y_pont`).
    pub thruster_arm: f64,
    /// Maximum forward thrust of one thruster, N. Default 119.7 N = half of the Otter's
    /// 24.4 kgf bollard pull (MSS `otter.m`, `k_pos n_max^2`).
    pub thrust_max_forward: f64,
    /// Maximum reverse thrust of one thruster, N, as a positive magnitude. Default 66.7 N =
    /// half of the 13.6 kgf reverse bollard pull (MSS `otter.m`, `k_neg n_min^2`).
    pub thrust_max_reverse: f64,
    /// Thruster time constant, s: first-order lag from commanded to actual force. It stands
    /// for motor spin-up and the propeller's inflow building up, which is the turning delay.
    /// Default 0.3 s. MSS models a faster 0.1 s shaft lag only, but an electric thruster's
    /// force lags its command by a few tenths of a second.
    pub thruster_time_constant: f64,

    // --- Geometry ---------------------------------------------------------------------
    /// Hull length overall, m. Default 2.0 m (Otter). Used for the collision radius, the
    /// lateral windage area and the wave-drift lengths.
    pub length: f64,
    /// Hull beam, m. Default 1.08 m (Otter). Used for the collision radius, the frontal
    /// windage area and the wave-drift lengths.
    pub beam: f64,

    // --- Environmental loads (used by `crate::disturbance`) -------------------------------
    /// Mean height of the above-water profile, m. The frontal windage area is
    /// `beam * windage_height` and the lateral one `length * windage_height`. Default 0.35 m,
    /// an estimate for the Otter's low profile: pontoons, deck box and a short sensor mast.
    pub windage_height: f64,
    /// Head-wind drag coefficient `c_x` on the frontal area, -. Default 0.7. Fossen 2021 gives
    /// `0.5..0.9` for `C_X(gamma) = c_x cos(gamma)`.
    pub wind_cx: f64,
    /// Beam-wind drag coefficient `c_y` on the lateral area, -. Default 0.9. Fossen 2021 gives
    /// `0.7..0.95` for `C_Y(gamma) = c_y sin(gamma)`.
    pub wind_cy: f64,
    /// Longitudinal position of the lateral wind centre of pressure, m forward of the centre
    /// of gravity. The yaw moment is `Y_wind * wind_cp_x`. Default -0.1 m, slightly aft
    /// because of the mast and antennas, so the drifting hull slowly turns its bow into the
    /// wind.
    pub wind_cp_x: f64,
    /// Second-order wave-drift coefficient, -: the fraction of the mean drift on a fully
    /// reflecting vertical wall, `0.5 rho g a^2` per metre of projected waterline
    /// (Faltinsen 1990, *Sea Loads on Ships and Offshore Structures*, ch. 5). Default 0.05.
    /// A 2 m hull in 10 m harbour waves (`L / lambda ~ 0.2`) reflects little, and its drift
    /// coefficient is a few percent of the wall value.
    pub wave_drift_coeff: f64,

    // --- Low-level controller -----------------------------------------------------------
    /// Surge-speed proportional gain, N per m/s. Default 80. With the feed-forward the speed
    /// error decays with a time constant of ~0.4 s at cruise, slower than the thruster lag.
    pub surge_kp: f64,
    /// Surge-speed integral gain, N per m (N/s per m/s of error). Default 40. It removes the
    /// steady error left by model mismatch and steady wind or wave drift.
    pub surge_ki: f64,
    /// Yaw-rate proportional gain, N m per rad/s. Default 40. This roughly doubles the hull's
    /// own yaw damping and gives a ~0.3 s closed-loop yaw time constant, about the thruster
    /// lag.
    pub yaw_kp: f64,
    /// Yaw-rate integral gain, N m per rad (N m/s per rad/s of error). Default 20.
    pub yaw_ki: f64,
    /// Anti-windup tracking time constant, s (back-calculation). Each integrator is pulled
    /// towards the value the saturated thrusters can actually deliver at rate `1 / T`.
    /// Default 0.5 s.
    pub antiwindup_time: f64,
}

impl Default for VesselParams {
    fn default() -> Self {
        Self::OTTER
    }
}

/// A parameter failed [`VesselParams::validate`]; names the offending field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidParam(pub &'static str);

impl core::fmt::Display for InvalidParam {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "vessel parameter `{}` is non-finite or out of range",
            self.0
        )
    }
}

impl std::error::Error for InvalidParam {}

impl VesselParams {
    /// The Maritime Robotics Otter (the [`Default`]); see each field for its source.
    pub const OTTER: Self = Self {
        mass: 55.0,
        iz: 13.75,
        x_udot: -5.5,
        y_vdot: -82.5,
        n_rdot: -23.375,
        added_mass_coriolis_scale: 0.1,
        x_u: -30.0,
        y_v: -137.5,
        n_r: -37.125,
        x_uu: -15.0,
        y_vv: -275.0,
        n_rr: -68.7,
        thruster_arm: 0.395,
        thrust_max_forward: 119.7,
        thrust_max_reverse: 66.7,
        thruster_time_constant: 0.3,
        length: 2.0,
        beam: 1.08,
        windage_height: 0.35,
        wind_cx: 0.7,
        wind_cy: 0.9,
        wind_cp_x: -0.1,
        wave_drift_coeff: 0.05,
        surge_kp: 80.0,
        surge_ki: 40.0,
        yaw_kp: 40.0,
        yaw_ki: 20.0,
        antiwindup_time: 0.5,
    };

    /// Checks that every field is finite and has a sign and range that keep the model
    /// physical: positive mass, inertia, thrust and geometry; added masses and damping
    /// derivatives `<= 0` (linear damping `< 0`); gains `>= 0`; `C_A` scale in `[0, 1]`.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        let positive = [
            (self.mass, "mass"),
            (self.iz, "iz"),
            (self.thruster_arm, "thruster_arm"),
            (self.thrust_max_forward, "thrust_max_forward"),
            (self.length, "length"),
            (self.beam, "beam"),
            (self.antiwindup_time, "antiwindup_time"),
        ];
        let negative = [(self.x_u, "x_u"), (self.y_v, "y_v"), (self.n_r, "n_r")];
        let non_positive = [
            (self.x_udot, "x_udot"),
            (self.y_vdot, "y_vdot"),
            (self.n_rdot, "n_rdot"),
            (self.x_uu, "x_uu"),
            (self.y_vv, "y_vv"),
            (self.n_rr, "n_rr"),
        ];
        let non_negative = [
            (self.thrust_max_reverse, "thrust_max_reverse"),
            (self.thruster_time_constant, "thruster_time_constant"),
            (self.windage_height, "windage_height"),
            (self.wind_cx, "wind_cx"),
            (self.wind_cy, "wind_cy"),
            (self.wave_drift_coeff, "wave_drift_coeff"),
            (self.surge_kp, "surge_kp"),
            (self.surge_ki, "surge_ki"),
            (self.yaw_kp, "yaw_kp"),
            (self.yaw_ki, "yaw_ki"),
        ];
        for (v, name) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(InvalidParam(name));
            }
        }
        for (v, name) in negative {
            if !(v.is_finite() && v < 0.0) {
                return Err(InvalidParam(name));
            }
        }
        for (v, name) in non_positive {
            if !(v.is_finite() && v <= 0.0) {
                return Err(InvalidParam(name));
            }
        }
        for (v, name) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(InvalidParam(name));
            }
        }
        let s = self.added_mass_coriolis_scale;
        if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
            return Err(InvalidParam("added_mass_coriolis_scale"));
        }
        if !self.wind_cp_x.is_finite() {
            return Err(InvalidParam("wind_cp_x"));
        }
        Ok(())
    }

    /// Radius of the circle that circumscribes the hull's `length x beam` rectangle, m
    /// (1.14 m for the Otter): the conservative collision radius.
    pub fn collision_radius(&self) -> f64 {
        0.5 * self.length.hypot(self.beam)
    }

    /// Steady straight-line speed through still water with both thrusters at full forward
    /// thrust, m/s: the positive root of `-X_u u - X_|u|u u^2 = 2 F_max`.
    pub fn top_speed(&self) -> f64 {
        let a = -self.x_uu;
        let b = -self.x_u;
        let f = 2.0 * self.thrust_max_forward;
        if a > 0.0 {
            (-b + (b * b + 4.0 * a * f).sqrt()) / (2.0 * a)
        } else {
            f / b
        }
    }

    /// Total surge mass `m - X_udot`, kg.
    #[inline]
    fn m11(&self) -> f64 {
        self.mass - self.x_udot
    }

    /// Total sway mass `m - Y_vdot`, kg.
    #[inline]
    fn m22(&self) -> f64 {
        self.mass - self.y_vdot
    }

    /// Total yaw inertia `I_z - N_rdot`, kg m^2.
    #[inline]
    fn m33(&self) -> f64 {
        self.iz - self.n_rdot
    }
}

/// A vessel's dynamic state. Pose in the world frame, velocities in the body frame and
/// through the water, actual (lagged) thruster forces.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VesselState {
    /// World east position of the centre of gravity, m.
    pub x: f64,
    /// World north position of the centre of gravity, m.
    pub y: f64,
    /// Heading, rad, counter-clockwise from east, kept in `(-pi, pi]`.
    pub psi: f64,
    /// Surge speed through the water, m/s (body `x`, forward).
    pub u: f64,
    /// Sway speed through the water, m/s (body `y`, positive to port).
    pub v: f64,
    /// Yaw rate, rad/s, positive counter-clockwise (a port turn).
    pub r: f64,
    /// Actual force of the left (port) thruster, N, positive forward.
    pub thrust_left: f64,
    /// Actual force of the right (starboard) thruster, N, positive forward.
    pub thrust_right: f64,
}

impl VesselState {
    /// A vessel at rest at `(x, y)` with heading `psi` (wrapped to `(-pi, pi]`), thrusters
    /// idle.
    pub fn at_rest(x: f64, y: f64, psi: f64) -> Self {
        Self {
            x,
            y,
            psi: wrap_pi(psi),
            ..Self::default()
        }
    }

    /// Velocity through the water rotated into the world frame, `(east, north)` m/s. This is
    /// the velocity over ground *without* the current; add `crate::disturbance`'s current
    /// (or use [`VesselState::velocity_over_ground`]) for the over-ground velocity.
    #[inline]
    pub fn velocity_world(&self) -> (f64, f64) {
        let (s, c) = self.psi.sin_cos();
        (c * self.u - s * self.v, s * self.u + c * self.v)
    }

    /// Velocity over ground `(east, north)`, m/s: [`VesselState::velocity_world`] plus the
    /// world current `(cx, cy)`.
    #[inline]
    pub fn velocity_over_ground(&self, current: (f64, f64)) -> (f64, f64) {
        let (vx, vy) = self.velocity_world();
        (vx + current.0, vy + current.1)
    }

    /// Speed through the water `sqrt(u^2 + v^2)`, m/s.
    #[inline]
    pub fn speed(&self) -> f64 {
        self.u.hypot(self.v)
    }
}

/// What the policy (via `portpilot_protocol::ActionSpec::to_demands`) or a scripted
/// controller asks of the vessel, in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Demand {
    /// Yaw-rate demand, rad/s, positive counter-clockwise (port). `ActionSpec` limits it to
    /// +-0.35 rad/s.
    pub yaw_rate: f64,
    /// Surge-speed demand through the water, m/s. `ActionSpec` gives `0..2.5` m/s; negative
    /// values (astern) are also tracked.
    pub surge: f64,
}

impl Demand {
    /// Thrusters off: a non-finite demand makes the controller command zero thrust and reset
    /// its integrators (a comms loss or an explicit stop of the propulsion).
    pub const THRUSTERS_OFF: Self = Self {
        yaw_rate: f64::NAN,
        surge: f64::NAN,
    };

    /// A demand of `yaw_rate` rad/s and `surge` m/s.
    pub const fn new(yaw_rate: f64, surge: f64) -> Self {
        Self { yaw_rate, surge }
    }

    /// Whether both components are finite, i.e. the thrusters are driven.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.yaw_rate.is_finite() && self.surge.is_finite()
    }
}

/// Environmental loads on one vessel during one sub-step. Forces in the body frame at the
/// centre of gravity, current in the world frame. Produced by
/// `crate::disturbance::Disturbance::forces`, or [`EnvForces::ZERO`] for calm water.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnvForces {
    /// Surge force, N (body `x`, forward).
    pub surge: f64,
    /// Sway force, N (body `y`, to port).
    pub sway: f64,
    /// Yaw moment, N m, positive counter-clockwise.
    pub yaw: f64,
    /// World current towards east, m/s.
    pub current_x: f64,
    /// World current towards north, m/s.
    pub current_y: f64,
}

impl EnvForces {
    /// No wind, waves or current.
    pub const ZERO: Self = Self {
        surge: 0.0,
        sway: 0.0,
        yaw: 0.0,
        current_x: 0.0,
        current_y: 0.0,
    };
}

/// The low-level speed and yaw-rate controller of one vessel: feed-forward from the model,
/// PI feedback, differential-thrust allocation with yaw priority, back-calculation
/// anti-windup. Its only state is the two integrators. Gains live in [`VesselParams`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Controller {
    /// Surge integrator, N.
    surge_integral: f64,
    /// Yaw-rate integrator, N m.
    yaw_integral: f64,
}

impl Controller {
    /// A controller with empty integrators.
    pub const fn new() -> Self {
        Self {
            surge_integral: 0.0,
            yaw_integral: 0.0,
        }
    }

    /// Empties the integrators (e.g. at an episode reset).
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The integrators `(surge N, yaw N m)`, for telemetry and tests.
    pub fn integrals(&self) -> (f64, f64) {
        (self.surge_integral, self.yaw_integral)
    }

    /// Thruster force commands `(left, right)`, N, each within the thruster's limits, for
    /// `demand` in `state`, and advances the integrators by `dt` s.
    ///
    /// ```text
    /// tau_x = -(X_u u_d + X_|u|u |u_d| u_d) - (m + s A22) v r  + Kp_u e_u + I_u
    /// tau_n = -(N_r r_d + N_|r|r |r_d| r_d) + s (A22 - A11) u v + Kp_r e_r + I_r
    /// I_dot = Ki e + (tau_delivered - tau) / T_aw
    /// ```
    ///
    /// A non-finite demand gives `(0, 0)` and resets the integrators.
    pub fn command(
        &mut self,
        p: &VesselParams,
        state: &VesselState,
        demand: Demand,
        dt: f64,
    ) -> (f64, f64) {
        if !demand.is_finite() {
            self.reset();
            return (0.0, 0.0);
        }
        let u_d = demand.surge.clamp(-DEMAND_LIMIT, DEMAND_LIMIT);
        let r_d = demand.yaw_rate.clamp(-DEMAND_LIMIT, DEMAND_LIMIT);
        let VesselState { u, v, r, .. } = *state;
        let s = p.added_mass_coriolis_scale;
        let (a11, a22) = (-p.x_udot, -p.y_vdot);

        let e_u = u_d - u;
        let e_r = r_d - r;
        let ff_x = -(p.x_u * u_d + p.x_uu * u_d.abs() * u_d) - (p.mass + s * a22) * v * r;
        let ff_n = -(p.n_r * r_d + p.n_rr * r_d.abs() * r_d) + s * (a22 - a11) * u * v;
        let tau_x = ff_x + p.surge_kp * e_u + self.surge_integral;
        let tau_n = ff_n + p.yaw_kp * e_r + self.yaw_integral;

        let (fl, fr) = allocate(p, tau_x, tau_n);
        let delivered_x = fl + fr;
        let delivered_n = p.thruster_arm * (fr - fl);

        // Back-calculation; the tracking gain is capped at 1 per step so a tiny `T_aw`
        // cannot make the integrator oscillate. The clamps bound the integrators to what
        // the thrusters could ever deliver, and `max`/`min` also scrub a NaN.
        let k_aw = (dt / p.antiwindup_time).min(1.0);
        let lim_x = 2.0 * p.thrust_max_forward;
        let lim_n = p.thruster_arm * (p.thrust_max_forward + p.thrust_max_reverse);
        self.surge_integral =
            (self.surge_integral + dt * p.surge_ki * e_u + k_aw * (delivered_x - tau_x))
                .max(-lim_x)
                .min(lim_x);
        self.yaw_integral =
            (self.yaw_integral + dt * p.yaw_ki * e_r + k_aw * (delivered_n - tau_n))
                .max(-lim_n)
                .min(lim_n);
        (fl, fr)
    }
}

/// Differential-thrust allocation with yaw priority: the thruster forces `(left, right)`
/// closest to the surge force `tau_x` (N) and yaw moment `tau_n` (N m), with
/// `tau_x = F_l + F_r` and `tau_n = l (F_r - F_l)`.
///
/// The difference `F_r - F_l = tau_n / l` is delivered first, clipped only to what the
/// thrusters can span (`F_fwd + F_rev`). The common part `(F_l + F_r) / 2` then gets what
/// room is left, so at saturation the turn is kept and the surge force reduced. Each result
/// is within `[-thrust_max_reverse, thrust_max_forward]`. No branches, no panics (also for
/// inconsistent limits).
#[inline]
pub fn allocate(p: &VesselParams, tau_x: f64, tau_n: f64) -> (f64, f64) {
    let hi = p.thrust_max_forward;
    let lo = -p.thrust_max_reverse;
    let span = hi - lo;
    let diff = (tau_n / p.thruster_arm).max(-span).min(span);
    let half = 0.5 * diff.abs();
    let common = (0.5 * tau_x).max(lo + half).min(hi - half);
    let fl = (common - 0.5 * diff).max(lo).min(hi);
    let fr = (common + 0.5 * diff).max(lo).min(hi);
    (fl, fr)
}

/// Advances one vessel by ONE physics sub-step of `dt` seconds (0.05 s in the world): the
/// controller turns `demand` into thrust commands, the thrusters lag towards them, and the
/// dynamics integrate with `env`'s forces and current (see the module docs for the scheme).
///
/// A `dt` that is not finite and positive leaves everything unchanged. No allocation, no
/// panics; a non-finite demand means thrusters off.
#[inline]
pub fn step(
    params: &VesselParams,
    ctrl: &mut Controller,
    state: &mut VesselState,
    demand: Demand,
    env: &EnvForces,
    dt: f64,
) {
    if !(dt > 0.0 && dt.is_finite()) {
        return;
    }
    let p = params;
    let (cmd_l, cmd_r) = ctrl.command(p, state, demand, dt);

    // 1. Actuator lag (backward Euler; alpha in (0, 1], exactly 1 for T = 0).
    let alpha = dt / (p.thruster_time_constant.max(0.0) + dt);
    let hi = p.thrust_max_forward;
    let lo = -p.thrust_max_reverse;
    let fl = (state.thrust_left + alpha * (cmd_l - state.thrust_left))
        .max(lo)
        .min(hi);
    let fr = (state.thrust_right + alpha * (cmd_r - state.thrust_right))
        .max(lo)
        .min(hi);
    state.thrust_left = fl;
    state.thrust_right = fr;

    // 2. Velocities: linearly-implicit damping, explicit Coriolis and forces.
    let VesselState { u, v, r, .. } = *state;
    let s = p.added_mass_coriolis_scale;
    let (a11, a22) = (-p.x_udot, -p.y_vdot);
    let (m11, m22, m33) = (p.m11(), p.m22(), p.m33());

    let cor_x = (p.mass + s * a22) * v * r;
    let cor_y = -(p.mass + s * a11) * u * r;
    let cor_n = -s * (a22 - a11) * u * v;
    let tau_x = fl + fr + env.surge;
    let tau_y = env.sway;
    let tau_n = p.thruster_arm * (fr - fl) + env.yaw;

    let d_u = -(p.x_u + p.x_uu * u.abs());
    let d_v = -(p.y_v + p.y_vv * v.abs());
    let d_r = -(p.n_r + p.n_rr * r.abs());
    let u1 = (m11 * u + dt * (tau_x + cor_x)) / (m11 + dt * d_u);
    let v1 = (m22 * v + dt * (tau_y + cor_y)) / (m22 + dt * d_v);
    let r1 = (m33 * r + dt * (tau_n + cor_n)) / (m33 + dt * d_r);
    state.u = u1;
    state.v = v1;
    state.r = r1;

    // 3. Pose, rotating the new body velocity at the mid-step heading.
    let (sn, cs) = sin_cos(state.psi + 0.5 * dt * r1);
    state.x += dt * (cs * u1 - sn * v1 + env.current_x);
    state.y += dt * (sn * u1 + cs * v1 + env.current_y);
    state.psi = wrap_pi(state.psi + dt * r1);
}

/// Advances one vessel by one decision tick: [`PHYSICS_SUBSTEPS`] sub-steps of
/// [`SUBSTEP_S`], holding `demand`.
///
/// `env(t, &state)` is called at the start of every sub-step, with `t = t0 + k * SUBSTEP_S`
/// (`k = 0..PHYSICS_SUBSTEPS`) and the current state, and returns that sub-step's loads. A
/// closure over a `crate::disturbance::Disturbance` evaluates wind and waves per sub-step
/// without allocating; `|_, _| EnvForces::ZERO` is calm water. The closure is a generic
/// parameter, so the call is monomorphised and inlined.
///
/// ```
/// use portpilot_sim::disturbance::{Disturbance, DisturbanceConfig};
/// use portpilot_sim::vessel::{step_tick, Controller, Demand, VesselParams, VesselState};
///
/// let params = VesselParams::default();
/// let mut dist = Disturbance::new(&DisturbanceConfig::wind_and_waves(), 7);
/// let (mut ctrl, mut state) = (Controller::new(), VesselState::at_rest(0.0, 0.0, 0.0));
/// for _ in 0..20 {
///     let t0 = dist.time();
///     dist.advance(portpilot_protocol::TICK_PERIOD_S as f64); // once per tick, shared
///     step_tick(&params, &mut ctrl, &mut state, Demand::new(0.0, 2.0), t0, |t, s| {
///         dist.forces(t, s, &params)
///     });
/// }
/// assert!(state.u > 1.5);
/// ```
#[inline]
pub fn step_tick<F>(
    params: &VesselParams,
    ctrl: &mut Controller,
    state: &mut VesselState,
    demand: Demand,
    t0: f64,
    mut env: F,
) where
    F: FnMut(f64, &VesselState) -> EnvForces,
{
    for k in 0..PHYSICS_SUBSTEPS {
        let t = t0 + f64::from(k) * SUBSTEP_S;
        let e = env(t, state);
        step(params, ctrl, state, demand, &e, SUBSTEP_S);
    }
}

/// `(sin x, cos x)` for the step paths (vessel heading, wave phases). The argument is
/// reduced to `r` in `[-pi/4, pi/4]` (Cody-Waite with a two-part `pi/2`), then Taylor
/// polynomials of degree 13 and 14 give the result, with the quadrant applied by selects.
/// Absolute error below `1e-12` for `|x| < 1e6` (test
/// `disturbance::tests::sin_cos_matches_std`). It uses only basic IEEE operations, so the
/// result is the same on every platform, and it is faster than `f64::sin_cos`. Every vessel
/// sub-step needs one, and the waves one per component.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const FRAC_2_PI: f64 = core::f64::consts::FRAC_2_PI;
    const PIO2_HI: f64 = 1.570_796_326_734_125_6; // first 33 bits of pi/2
    const PIO2_LO: f64 = 6.077_100_506_506_192e-11; // pi/2 - PIO2_HI
    // Round to nearest by truncating `x 2/pi +- 0.5`: one conversion instruction, where
    // `f64::round` is a library call on baseline x86-64.
    let quadrant = (x * FRAC_2_PI + 0.5_f64.copysign(x)) as i64; // saturating
    let q = quadrant as f64;
    let r = (x - q * PIO2_HI) - q * PIO2_LO;
    let r2 = r * r;
    let s = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0
                    + r2 * (-1.0 / 5040.0
                        + r2 * (1.0 / 362_880.0
                            + r2 * (-1.0 / 39_916_800.0 + r2 * (1.0 / 6_227_020_800.0)))))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0
                            + r2 * (1.0 / 479_001_600.0 - r2 * (1.0 / 87_178_291_200.0)))))));
    let (a, b) = if quadrant & 1 == 0 { (s, c) } else { (c, s) };
    let sin = if quadrant & 2 == 0 { a } else { -a };
    let cos = if quadrant.wrapping_add(1) & 2 == 0 {
        b
    } else {
        -b
    };
    (sin, cos)
}

/// Wraps an angle to `(-pi, pi]`. One predictable comparison for angles already within a
/// turn of the interval, a remainder otherwise.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    if a > PI {
        if a <= PI + TAU { a - TAU } else { wrap_far(a) }
    } else if a <= -PI {
        if a > -PI - TAU { a + TAU } else { wrap_far(a) }
    } else {
        a
    }
}

/// `a.rem_euclid(TAU)`, bit for bit, without the remainder for angles within a turn of
/// `[0, TAU)`.
#[inline]
pub fn wrap_tau(a: f64) -> f64 {
    if a.abs() < TAU {
        if a < 0.0 { a + TAU } else { a }
    } else {
        a.rem_euclid(TAU)
    }
}

#[cold]
fn wrap_far(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let w = a.rem_euclid(TAU); // [0, TAU)
    if w > PI { w - TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    const P: VesselParams = VesselParams::OTTER;

    /// Runs `seconds` of simulated time at a constant demand in calm water.
    fn run(ctrl: &mut Controller, s: &mut VesselState, d: Demand, seconds: f64) {
        let n = (seconds / SUBSTEP_S).round() as usize;
        for _ in 0..n {
            step(&P, ctrl, s, d, &EnvForces::ZERO, SUBSTEP_S);
        }
    }

    #[test]
    fn defaults_are_valid_and_consistent() {
        assert_eq!(P.validate(), Ok(()));
        assert_eq!(VesselParams::default(), P);
        let top = P.top_speed();
        assert!(top > 2.5 * 1.1 && top < 3.5, "top speed {top}");
        assert!((P.collision_radius() - 1.136).abs() < 0.01);
        let mut bad = P;
        bad.x_u = 5.0;
        assert_eq!(bad.validate(), Err(InvalidParam("x_u")));
        bad = P;
        bad.mass = f64::NAN;
        assert_eq!(bad.validate(), Err(InvalidParam("mass")));
    }

    #[test]
    fn toml_overrides_some_fields_and_rejects_unknown_ones() {
        let p: VesselParams = toml::from_str("mass = 80.0\nyaw_kp = 50.0\n").unwrap();
        assert_eq!(p.mass, 80.0);
        assert_eq!(p.yaw_kp, 50.0);
        assert_eq!(p.iz, P.iz);
        assert!(toml::from_str::<VesselParams>("mass = 80.0\nmasss = 1.0\n").is_err());
    }

    #[test]
    fn straight_line_speed_settles_at_the_demand() {
        for target in [0.0, 1.0, 2.0, 2.5] {
            let mut c = Controller::new();
            let mut s = VesselState::at_rest(0.0, 0.0, 0.3);
            // From rest, then hold for a minute.
            run(&mut c, &mut s, Demand::new(0.0, target), 60.0);
            let err = (s.u - target).abs();
            assert!(
                err <= 0.02 * target.max(0.05),
                "demand {target}: u = {}",
                s.u
            );
            assert!(
                s.v.abs() < 1e-9 && s.r.abs() < 1e-9,
                "straight: v {} r {}",
                s.v,
                s.r
            );
            assert!((s.psi - 0.3).abs() < 1e-9);
        }
        // And down to zero from cruise.
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        run(&mut c, &mut s, Demand::new(0.0, 2.5), 30.0);
        run(&mut c, &mut s, Demand::new(0.0, 0.0), 60.0);
        assert!(s.u.abs() < 0.01, "stopped: u = {}", s.u);
    }

    #[test]
    fn yaw_rate_step_shows_the_lag_then_settles() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        run(&mut c, &mut s, Demand::new(0.0, 2.0), 30.0);
        let demand = Demand::new(0.35, 2.0);
        let mut t = 0.0;
        let mut r_at_02 = f64::NAN;
        let mut t90 = f64::NAN;
        while t < 40.0 {
            step(&P, &mut c, &mut s, demand, &EnvForces::ZERO, SUBSTEP_S);
            t += SUBSTEP_S;
            if (t - 0.2).abs() < 1e-9 {
                r_at_02 = s.r;
            }
            if t90.is_nan() && s.r >= 0.9 * 0.35 {
                t90 = t;
            }
        }
        eprintln!(
            "yaw step: r(0.2 s) = {r_at_02:.4} rad/s, t90 = {t90:.2} s, r = {:.4}",
            s.r
        );
        assert!(r_at_02 < 0.3 * 0.35, "no lag: r(0.2 s) = {r_at_02}");
        assert!(t90 < 2.5, "90 % rise time {t90} s");
        assert!((s.r - 0.35).abs() < 0.05 * 0.35, "settled r = {}", s.r);
        // Cruise turn at 0.35 rad/s is achievable without losing speed.
        assert!((s.u - 2.0).abs() < 0.05 * 2.0, "u in turn = {}", s.u);
    }

    #[test]
    fn full_rate_turn_at_max_surge_keeps_the_turn() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        run(&mut c, &mut s, Demand::new(-0.35, 2.5), 40.0);
        eprintln!(
            "full turn at max surge: r = {:.4} rad/s, u = {:.3} m/s, F = ({:.1}, {:.1}) N",
            s.r, s.u, s.thrust_left, s.thrust_right
        );
        assert!((s.r + 0.35).abs() < 0.05 * 0.35, "r = {}", s.r);
        assert!((s.u - 2.5).abs() < 0.02 * 2.5, "u = {}", s.u);
        assert!(s.thrust_left < P.thrust_max_forward, "saturated: {s:?}");
    }

    #[test]
    fn starboard_turn_has_negative_rate_and_decreasing_heading() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.5);
        run(&mut c, &mut s, Demand::new(0.0, 1.5), 20.0);
        let psi0 = s.psi;
        run(&mut c, &mut s, Demand::new(-0.2, 1.5), 3.0);
        assert!(s.r < -0.1, "r = {}", s.r);
        assert!(s.psi < psi0 - 0.2, "psi {psi0} -> {}", s.psi);
        // Starboard turn: the left (port) thruster pushes harder.
        assert!(s.thrust_left > s.thrust_right);
        // Sway drifts outwards (to port) in a starboard turn.
        assert!(s.v > 0.0, "v = {}", s.v);
        // Heading north, turning to starboard moves the vessel east.
        let mut s = VesselState::at_rest(0.0, 0.0, PI / 2.0);
        let mut c = Controller::new();
        run(&mut c, &mut s, Demand::new(-0.3, 1.5), 8.0);
        assert!(s.x > 1.0, "x = {}", s.x);
    }

    #[test]
    fn thrust_stays_within_limits_under_absurd_demands() {
        let demands = [
            Demand::new(1e6, 1e6),
            Demand::new(-1e6, 1e6),
            Demand::new(1e6, -1e6),
            Demand::new(-1e6, -1e6),
            Demand::new(0.0, 1e6),
            Demand::new(1e300, -1e300),
            Demand::new(f64::MAX, f64::MIN),
        ];
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        for d in demands {
            for _ in 0..400 {
                step(&P, &mut c, &mut s, d, &EnvForces::ZERO, SUBSTEP_S);
                for f in [s.thrust_left, s.thrust_right] {
                    assert!(
                        (-P.thrust_max_reverse..=P.thrust_max_forward).contains(&f),
                        "{d:?}: thrust {f}"
                    );
                }
                let (iu, ir) = c.integrals();
                assert!(iu.is_finite() && ir.is_finite());
            }
        }
        assert!(s.u.is_finite() && s.r.is_finite() && s.x.is_finite());
    }

    #[test]
    fn yaw_priority_keeps_the_turn_when_saturated() {
        // Demand more than the thrusters can give in both axes: the moment survives.
        let (fl, fr) = allocate(&P, 1e4, 30.0);
        assert!((P.thruster_arm * (fr - fl) - 30.0).abs() < 1e-9);
        assert!(fr <= P.thrust_max_forward && fl <= P.thrust_max_forward);
        // Unsaturated: exact.
        let (fl, fr) = allocate(&P, 100.0, 10.0);
        assert!((fl + fr - 100.0).abs() < 1e-9);
        assert!((P.thruster_arm * (fr - fl) - 10.0).abs() < 1e-9);
        // Port turn: the right thruster pushes harder.
        assert!(fr > fl);
    }

    #[test]
    fn top_speed_at_full_thrust() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        run(&mut c, &mut s, Demand::new(0.0, 9.0), 60.0);
        eprintln!("top speed {:.3} m/s (analytic {:.3})", s.u, P.top_speed());
        assert!((2.6..3.5).contains(&s.u), "top speed {}", s.u);
        assert!((s.u - P.top_speed()).abs() < 1e-3);
        assert!((s.thrust_left - P.thrust_max_forward).abs() < 1e-9);
    }

    #[test]
    fn non_finite_demand_means_thrusters_off() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        run(&mut c, &mut s, Demand::new(0.1, 2.0), 10.0);
        for d in [
            Demand::THRUSTERS_OFF,
            Demand::new(f64::INFINITY, 1.0),
            Demand::new(0.0, f64::NAN),
        ] {
            let mut c2 = c;
            let mut s2 = s;
            run(&mut c2, &mut s2, d, 20.0);
            assert_eq!(c2.integrals(), (0.0, 0.0));
            assert!(s2.thrust_left.abs() < 1e-6 && s2.thrust_right.abs() < 1e-6);
            assert!(
                s2.u.is_finite() && s2.u.abs() < 0.2,
                "coasted to u = {}",
                s2.u
            );
        }
    }

    #[test]
    fn bad_dt_is_a_no_op() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(1.0, 2.0, 0.0);
        s.u = 1.0;
        let before = (c, s);
        for dt in [0.0, -0.05, f64::NAN, f64::INFINITY] {
            step(
                &P,
                &mut c,
                &mut s,
                Demand::new(0.1, 1.0),
                &EnvForces::ZERO,
                dt,
            );
        }
        assert_eq!((c, s), before);
    }

    #[test]
    fn heading_stays_wrapped() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 3.0);
        for _ in 0..4000 {
            step(
                &P,
                &mut c,
                &mut s,
                Demand::new(0.35, 1.0),
                &EnvForces::ZERO,
                SUBSTEP_S,
            );
            assert!(s.psi > -PI && s.psi <= PI, "psi {}", s.psi);
        }
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(100.0) - (100.0_f64).sin().atan2((100.0_f64).cos())).abs() < 1e-9);
    }

    #[test]
    fn determinism_bit_identical() {
        let sim = || {
            let mut rng = Pcg64::seed_from_u64(42);
            let mut c = Controller::new();
            let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
            let mut trace = Vec::new();
            for _ in 0..500 {
                let d = Demand::new(rng.random_range(-0.35..0.35), rng.random_range(0.0..2.5));
                let env = EnvForces {
                    surge: 3.0,
                    sway: -5.0,
                    yaw: 0.5,
                    current_x: 0.1,
                    current_y: 0.0,
                };
                step_tick(&P, &mut c, &mut s, d, 0.0, |_, _| env);
                trace.push(s);
            }
            trace
        };
        let (a, b) = (sim(), sim());
        assert!(a.iter().zip(&b).all(|(x, y)| {
            [
                x.x,
                x.y,
                x.psi,
                x.u,
                x.v,
                x.r,
                x.thrust_left,
                x.thrust_right,
            ]
            .iter()
            .zip([
                y.x,
                y.y,
                y.psi,
                y.u,
                y.v,
                y.r,
                y.thrust_left,
                y.thrust_right,
            ])
            .all(|(p, q)| p.to_bits() == q.to_bits())
        }));
    }

    #[test]
    fn step_tick_is_ten_substeps() {
        let d = Demand::new(0.2, 1.5);
        let (mut c1, mut s1) = (Controller::new(), VesselState::at_rest(0.0, 0.0, 0.0));
        let (mut c2, mut s2) = (c1, s1);
        let mut times = Vec::new();
        step_tick(&P, &mut c1, &mut s1, d, 10.0, |t, _| {
            times.push(t);
            EnvForces::ZERO
        });
        for _ in 0..PHYSICS_SUBSTEPS {
            step(&P, &mut c2, &mut s2, d, &EnvForces::ZERO, SUBSTEP_S);
        }
        assert_eq!(s1, s2);
        assert_eq!(times.len(), PHYSICS_SUBSTEPS as usize);
        assert!((times[9] - 10.45).abs() < 1e-12);
        assert!((SUBSTEP_S - 0.05).abs() < 1e-15);
    }

    #[test]
    fn stable_for_ten_minutes_of_random_demands() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        let ticks = (600.0 / (SUBSTEP_S * f64::from(PHYSICS_SUBSTEPS))) as usize;
        let mut max_speed: f64 = 0.0;
        let mut max_rate: f64 = 0.0;
        for k in 0..ticks {
            // Mostly in-range demands, some absurd ones and a few non-finite.
            let d = match k % 50 {
                0 => Demand::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0)),
                1 => Demand::THRUSTERS_OFF,
                _ => Demand::new(rng.random_range(-0.35..=0.35), rng.random_range(0.0..=2.5)),
            };
            let env = EnvForces {
                surge: rng.random_range(-30.0..30.0),
                sway: rng.random_range(-30.0..30.0),
                yaw: rng.random_range(-5.0..5.0),
                current_x: 0.3,
                current_y: -0.2,
            };
            step_tick(&P, &mut c, &mut s, d, 0.0, |_, _| env);
            for q in [
                s.x,
                s.y,
                s.psi,
                s.u,
                s.v,
                s.r,
                s.thrust_left,
                s.thrust_right,
            ] {
                assert!(q.is_finite(), "tick {k}: {s:?}");
            }
            max_speed = max_speed.max(s.speed());
            max_rate = max_rate.max(s.r.abs());
        }
        eprintln!("random demands: max speed {max_speed:.3} m/s, max |r| {max_rate:.3} rad/s");
        assert!(max_speed < 3.5, "max speed {max_speed}");
        assert!(max_rate < 2.5, "max |r| {max_rate}");
    }

    /// `cargo test -p portpilot-sim --release -- --ignored --nocapture bench_step_ns`
    #[test]
    #[ignore]
    fn bench_step_ns() {
        let mut c = Controller::new();
        let mut s = VesselState::at_rest(0.0, 0.0, 0.0);
        let n = 20_000_000u32;
        let env = EnvForces {
            surge: 1.0,
            sway: 2.0,
            yaw: 0.1,
            current_x: 0.1,
            current_y: 0.1,
        };
        let t = std::time::Instant::now();
        for k in 0..n {
            let d = Demand::new(if k & 4096 == 0 { 0.3 } else { -0.3 }, 2.0);
            step(&P, &mut c, std::hint::black_box(&mut s), d, &env, SUBSTEP_S);
        }
        let ns = t.elapsed().as_secs_f64() * 1e9 / f64::from(n);
        eprintln!("vessel::step: {ns:.1} ns per sub-step ({s:?})");
    }
}
