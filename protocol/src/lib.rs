//! `portpilot-protocol`: the contracts every other crate shares — messages, their wire
//! format, the observation builder, the action mapping, the policy-file format and the
//! zenoh key expressions.
//!
//! Architecture invariant: this crate is the *only* place that defines a wire encoding,
//! the observation normalisation, the action scaling, or the LSTM weight layout. Nothing
//! here allocates on the per-tick paths (encode, decode, observe); only the policy-file
//! reader and writer, which run at start-up, do.
//!
//! # World frame and units
//!
//! One frame for the whole workspace:
//!
//! * **World frame**: local tangent plane, `x` east, `y` north, metres, origin at the map's
//!   geodetic origin ([`geo`] converts to latitude/longitude).
//! * **Body frame**: `x` forward (bow), `y` to port (left); right-handed with `z` up.
//! * **Heading** `psi`: the direction of the bow, radians, measured **counter-clockwise
//!   from world `+x` (east)**, wrapped to `(-pi, pi]`. A compass heading is
//!   `90 deg - psi` (see [`frame::compass_deg_from_heading`]).
//! * **Surge** `u` (m/s, along body `x`), **sway** `v` (m/s, along body `y`, positive to
//!   port); in a `SensorFrame` both are the velocity over ground (current included) and **yaw rate** `r` (rad/s, positive counter-clockwise, i.e. turning to
//!   port). A starboard turn is a **negative** yaw rate.
//! * **Relative bearing** of a point, as mariners use it: degrees or radians measured
//!   **clockwise from the bow**, in `[0, 2 pi)`; starboard side is `(0, pi)`. See
//!   [`frame::relative_bearing_cw`].
//! * Time: nanoseconds (`u64`) on the wire, seconds (`f32`/`f64`) in computations.
//!
//! All quantities are SI (m, s, rad, m/s, rad/s).

#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod action;
pub mod crc32c;
pub mod frame;
pub mod geo;
pub mod keys;
pub mod mathf;
pub mod messages;
pub mod observation;
pub mod policy;
pub mod route;
pub mod wire;

pub use action::{ACTION_DIM, ActionSpec};
pub use messages::{
    AisReport, BOUNDARY_DIRS, Command, MAX_AIS_REPORTS, MAX_PLOTS, MAX_TRACKS, MAX_WAYPOINTS,
    Mission, Mode, RADAR_MAX_RANGE_M, RADAR_SECTORS, RadarPlot, RadarScan, Reasons, SensorFrame,
    Status, Track, Waypoint,
};
pub use observation::{OBS_DIM, ObservationLayout, observe};
pub use route::RouteFollower;
pub use wire::{WireError, WireMessage};

/// The policy's decision period: one observation, one LSTM step, one command.
///
/// 0.5 s: a ~2 m USV at its 2 m/s cruise covers 1 m per tick, a twentieth of its ship
/// domain's forward radius, so a decision every tick is fine-grained enough to avoid a
/// target closing at 4 m/s with many ticks to spare, while a 300 s port transit stays
/// at ~600 decisions — a horizon PPO with `gamma = 0.99` can credit. The simulator
/// integrates the dynamics in [`PHYSICS_SUBSTEPS`] sub-steps per tick.
pub const TICK_PERIOD_NS: u64 = 500_000_000;

/// Physics sub-steps per decision tick: 10 sub-steps of 0.05 s, well below the USV's
/// shortest time constants (actuator lag ~0.3 s, yaw ~1 s).
pub const PHYSICS_SUBSTEPS: u32 = 10;

/// [`TICK_PERIOD_NS`] in seconds.
pub const TICK_PERIOD_S: f32 = TICK_PERIOD_NS as f32 * 1e-9;
