//! `portpilot-onboard`: the onboard autopilot — allocation-free fixed-tick LSTM inference,
//! ship-domain and COLREG geometry, the safety shield and failsafes.
//!
//! Architecture invariant: the library core never allocates, blocks, panics or does I/O
//! after construction; the geometry here is shared with the simulator, which calls it
//! rather than keeping a copy.

#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod colreg;
pub mod domain;
