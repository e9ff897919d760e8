//! `portpilot-hil`: software- and hardware-in-the-loop — the simulator as a zenoh node, SIL orchestration, MCAP recording and replay, the NMEA 0183 bridge.
//!
//! Modules:
//! * [`nmea`]: the NMEA 0183 bridge library — byte-stream framing, checksummed HDT/THS,
//!   ROT, RMC and AIS VDM/VDO parsing into `SensorFrame` fields, and `Command` ->
//!   heading/track control (HTC) sentences for a vessel's autopilot.
//! * [`record`]: MCAP recording of SIL runs (raw wire channels plus Foxglove JSON
//!   channels) and crash-tolerant reading back for replay.

pub mod faults;
pub mod latency;
pub mod nmea;
pub mod nmea_node;
pub mod record;
pub mod recording;
pub mod replay;
pub mod security;
pub mod sil;
pub mod simnode;
