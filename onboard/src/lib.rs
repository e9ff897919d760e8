//! `portpilot-onboard`: the onboard autopilot — allocation-free fixed-tick LSTM inference,
//! ship-domain and COLREG geometry, the safety shield and failsafes.
//!
//! Architecture invariant: the library core never allocates, blocks, panics or does I/O
//! after construction; the geometry here is shared with the simulator, which calls it
//! rather than keeping a copy.
//!
//! # Code map
//!
//! * [`autopilot`]: [`Autopilot`] — construction (policy loading, configuration) and the
//!   tick: decode -> failsafe -> tracker -> observe -> LSTM step -> shield -> command.
//! * [`policy`]: policy-file loading and the golden-vector self-test; [`LoadError`].
//! * [`lstm`]: the batch-1, single-step network ([`lstm::Network`]).
//! * [`failsafe`]: the failsafe state machine with an injected clock.
//! * [`tracker`]: the multi-target tracker (radar plots and AIS reports -> tracks).
//! * [`shield`]: the ship-domain / obstacle shield over a short prediction horizon.
//! * [`domain`], [`colreg`]: ship domain and COLREG encounter geometry (also used by the
//!   simulator).
//! * `node` (feature `node`): zenoh session settings shared by every portpilot process.
//! * `realtime` (feature `node`): `SCHED_FIFO` and locked memory for control processes.
//! * `shared_weights` (feature `node`): one mapped copy of a policy's packed weights for
//!   every autopilot process of a host.
//!   The binary `portpilot-onboard` (`src/bin/portpilot-onboard/`) wraps the core in its
//!   zenoh I/O thread and fixed-tick loop.

#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod autopilot;
pub mod colreg;
pub mod domain;
pub mod failsafe;
pub mod lstm;
#[cfg(feature = "node")]
pub mod node;
pub mod policy;
#[cfg(feature = "node")]
pub mod realtime;
#[cfg(feature = "node")]
pub mod shared_weights;
pub mod shield;
#[cfg(feature = "node")]
pub mod stop;
pub mod tracker;

pub use autopilot::{Autopilot, AutopilotConfig, FrameInput, MissionOutcome, MissionRefusal};
pub use policy::LoadError;
