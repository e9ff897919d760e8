//! Fuzz target: the NMEA 0183 / AIS bridge (framing, checksums, HDT/THS/ROT/RMC, AIS
//! VDM/VDO with multi-fragment assembly, WPL waypoints and multi-sentence RTE routes) on
//! arbitrary bytes, read in arbitrary pieces,
//! and the frame it builds. Nothing may panic; the frame either validates or is refused
//! by the encoder with a field error.
#![no_main]

/// `portpilot_hil::nmea`, the very source files, compiled into this target.
#[allow(dead_code, unused_imports)]
#[path = "../../hil/src/nmea/mod.rs"]
mod nmea;

use libfuzzer_sys::fuzz_target;
use nmea::{NmeaBridge, NmeaConfig, parse_line};
use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::{SensorFrame, WireMessage};

fuzz_target!(|data: &[u8]| {
    let origin = GeoOrigin {
        lat_deg: 51.95,
        lon_deg: 4.05,
    };
    let mut bridge = NmeaBridge::new(NmeaConfig::new(0, origin));
    // The first byte picks the read size, so sentences split anywhere.
    let (step, rest) = match data.split_first() {
        Some((&s, rest)) => (usize::from(s % 64) + 1, rest),
        None => return,
    };
    let mut now = 0u64;
    for chunk in rest.chunks(step) {
        now += 100_000_000;
        bridge.push_bytes(now, chunk);
    }
    for line in rest.split(|&b| b == b'\n') {
        let _ = parse_line(line, true);
        let _ = parse_line(line, false);
    }
    let mut frame = SensorFrame::default();
    let _ = bridge.fill_frame(now, &mut frame);
    let mut buf = [0u8; SensorFrame::WIRE_LEN];
    match frame.encode(&mut buf) {
        Ok(_) => assert!(SensorFrame::decode(&buf).is_ok()),
        Err(e) => assert!(matches!(
            e,
            portpilot_protocol::WireError::NonFinite(_)
                | portpilot_protocol::WireError::OutOfRange(_)
        )),
    }
});
