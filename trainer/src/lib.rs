//! `portpilot-trainer`: shared recurrent PPO with curriculum over the simulator, baselines, ablations, evaluation and the report.
//!
//! [`net`] is the LSTM actor-critic's batched forward/backward over one parameter
//! arena; [`adam`] the optimiser and gradient clipping over that arena.

pub mod adam;
pub mod baselines;
pub mod checkpoint;
pub mod classical;
pub mod config;
pub mod curriculum;
pub mod eval;
pub mod figure;
pub mod net;
pub mod ppo;
pub mod sharing;
pub mod study;
pub mod train;
