//! Fuzz target: the wire decoder of every message kind, and the autopilot's mission
//! handler and tick on the bytes. Nothing may panic; an accepted message re-encodes to
//! exactly its bytes, and every command the tick gives is itself a valid message. Each
//! input is also tried with its trailer recomputed (a valid CRC), so the search reaches
//! the header and field checks behind the checksum instead of stopping at it. Every
//! input is offered to the autopilot as a mission; a frame's own mission is also given
//! (as its mission authority would), so frames reach the policy and not only the
//! foreign-mission drop.
#![no_main]

use std::cell::RefCell;

use libfuzzer_sys::fuzz_target;
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig, FrameInput};
use portpilot_protocol::crc32c::crc32c;
use portpilot_protocol::wire::{self, TRAILER_LEN, WireMessage};
use portpilot_protocol::{Command, Mission, SensorFrame, Status, TICK_PERIOD_NS};

const POLICY: &[u8] = include_bytes!("../../policies/default.safetensors");

thread_local! {
    static AP: RefCell<(Autopilot, u64)> = RefCell::new((
        Autopilot::new(POLICY, AutopilotConfig::default()).expect("the shipped policy loads"),
        0,
    ));
}

fn round_trip<M: WireMessage>(data: &[u8]) {
    if let Ok(m) = M::decode(data) {
        let mut out = vec![0u8; M::WIRE_LEN];
        let n = m.encode(&mut out).expect("an accepted message encodes");
        assert_eq!(
            &out[..n],
            data,
            "an accepted message re-encodes to its bytes"
        );
    }
}

fn resealed(data: &[u8]) -> Vec<u8> {
    let mut b = data.to_vec();
    if let Some(n) = b.len().checked_sub(TRAILER_LEN) {
        let crc = crc32c(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
    }
    b
}

fuzz_target!(|raw: &[u8]| {
    let sealed = resealed(raw);
    for data in [raw, &sealed[..]] {
        check(data);
    }
});

fn check(data: &[u8]) {
    let _ = wire::peek_header(data);
    round_trip::<SensorFrame>(data);
    round_trip::<Command>(data);
    round_trip::<Status>(data);
    round_trip::<Mission>(data);
    AP.with(|cell| {
        let (ap, tick) = &mut *cell.borrow_mut();
        *tick += 1;
        let _ = ap.mission_bytes(data);
        if let Ok(f) = SensorFrame::decode(data) {
            let issue = ap.mission().map_or(1, |m| m.issue.saturating_add(1));
            let _ = ap.set_mission(&Mission::direct(f.vessel_id, issue, f.mission, 0.0, 0.0));
        }
        let now = tick.saturating_mul(TICK_PERIOD_NS);
        let cmd = ap.tick(now, FrameInput::Bytes(data));
        assert!(cmd.validate().is_ok(), "{cmd:?}");
        let cmd = ap.tick_on_arrival(data);
        assert!(cmd.validate().is_ok(), "{cmd:?}");
    });
}
