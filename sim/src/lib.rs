//! `portpilot-sim`: the port world — 3-DOF vessel dynamics, disturbances, port maps,
//! scripted traffic, sensing that fills `SensorFrame`s, reward, curriculum stages and
//! episode metrics.
//!
//! Architecture invariant: the simulator never builds a policy input itself; it fills
//! `portpilot_protocol::SensorFrame`s and the protocol's `observe` does the rest. It knows
//! nothing of zenoh, MCAP or the file system, and its step path does not allocate.

pub mod disturbance;
pub mod map;
pub mod vessel;
