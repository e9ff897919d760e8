//! `portpilot-sim`: the port world — 3-DOF vessel dynamics, disturbances, port maps,
//! scripted traffic, sensing that fills `SensorFrame`s, reward, curriculum stages and
//! episode metrics, and the vectorised batch API for training.
//!
//! Architecture invariant: the simulator never builds a policy input itself; it fills
//! `portpilot_protocol::SensorFrame`s, the onboard tracker turns their contacts into
//! tracks and the protocol's `observe` does the rest ([`perception`]). It knows
//! nothing of zenoh, MCAP or the file system, and its step path does not allocate.

pub mod batch;
pub mod disturbance;
pub mod harbour;
pub mod map;
pub mod metrics;
pub mod perception;
pub mod plan;
pub mod render;
pub mod reward;
pub mod routing;
pub mod scenario;
pub mod sensing;
pub mod sensor_quality;
pub mod sensors;
pub mod stage;
pub mod traffic;
pub mod validate;
pub mod vessel;
pub mod world;

/// Most vessels (USVs + targets) one world holds: the 12v12 suite needs 24.
pub const MAX_VESSELS: usize = 64;
