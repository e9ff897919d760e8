//! The fuzzing corpora as regression inputs of the normal suite: every committed input
//! of every target in `fuzz/corpus/` (crash reproducers included, once one is found and
//! fixed) is run through the same checks as its `cargo fuzz` target, on the stable
//! toolchain, so no fixed crash can come back unnoticed.

use std::path::{Path, PathBuf};

use portpilot_hil::nmea::{NmeaBridge, NmeaConfig, parse_line};
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig, FrameInput};
use portpilot_protocol::crc32c::crc32c;
use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::policy::{Expect, Policy};
use portpilot_protocol::wire::{self, TRAILER_LEN, WireMessage};
use portpilot_protocol::{Command, Mission, SensorFrame, Status, TICK_PERIOD_NS, WireError};

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: empty corpus", dir.display());
    files
        .into_iter()
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect()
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

#[test]
fn the_wire_decoder_corpus_replays_cleanly() {
    let policy = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/default.safetensors"
    ))
    .unwrap();
    let mut ap = Autopilot::new(&policy, AutopilotConfig::default()).unwrap();
    let mut tick = 0u64;
    let mut missions = 0;
    for (path, raw) in corpus("wire_decode") {
        missions += usize::from(Mission::decode(&raw).is_ok());
        let mut sealed = raw.clone();
        if let Some(n) = sealed.len().checked_sub(TRAILER_LEN) {
            let crc = crc32c(&sealed[..n]);
            sealed[n..].copy_from_slice(&crc.to_le_bytes());
        }
        for data in [&raw[..], &sealed[..]] {
            let _ = wire::peek_header(data);
            round_trip::<SensorFrame>(data);
            round_trip::<Command>(data);
            round_trip::<Status>(data);
            round_trip::<Mission>(data);
            let _ = ap.mission_bytes(data);
            if let Ok(f) = SensorFrame::decode(data) {
                let issue = ap.mission().map_or(1, |m| m.issue.saturating_add(1));
                let _ = ap.set_mission(&Mission::direct(f.vessel_id, issue, f.mission, 0.0, 0.0));
            }
            tick += 1;
            let c = ap.tick(tick * TICK_PERIOD_NS, FrameInput::Bytes(data));
            assert!(c.validate().is_ok(), "{}: {c:?}", path.display());
            let c = ap.tick_on_arrival(data);
            assert!(c.validate().is_ok(), "{}: {c:?}", path.display());
        }
    }
    assert!(missions >= 2, "the corpus holds mission seeds");
    assert!(ap.status().missions_accepted > 0 && ap.status().frames_ok > 0);
}

#[test]
fn the_policy_file_corpus_replays_cleanly() {
    let mut accepted = 0;
    for (path, data) in corpus("policy_file") {
        if let Ok(p) = Policy::from_bytes(&data, &Expect::default()) {
            accepted += 1;
            let again = p.to_bytes().expect("an accepted policy writes");
            let q = Policy::from_bytes(&again, &Expect::default()).expect("and reads back");
            assert_eq!(p.tensors, q.tensors, "{}", path.display());
        }
        let _ = Autopilot::new(&data, AutopilotConfig::default());
    }
    assert!(accepted > 0, "the corpus holds loadable files");
}

#[test]
fn the_scenario_and_map_corpus_replays_cleanly() {
    for (_, data) in corpus("scenario_map") {
        let Ok(text) = std::str::from_utf8(&data) else {
            continue;
        };
        if let Ok(map) = portpilot_sim::map::from_toml_str(text) {
            let b = map.extent();
            let (x, y) = (0.5 * (b.min_x + b.max_x), 0.5 * (b.min_y + b.max_y));
            let _ = map.is_navigable(x, y);
            let _ = map.clearance(x, y, 200.0);
            let _ = map.raycast(x, y, 1.0, 0.0, 500.0, portpilot_sim::map::Layers::ALL);
        }
        let _ = portpilot_sim::scenario::from_toml_str(text);
    }
}

#[test]
fn the_nmea_corpus_replays_cleanly() {
    let origin = GeoOrigin {
        lat_deg: 51.95,
        lon_deg: 4.05,
    };
    for (path, data) in corpus("nmea") {
        let mut bridge = NmeaBridge::new(NmeaConfig::new(0, origin));
        let Some((&s, rest)) = data.split_first() else {
            continue;
        };
        let step = usize::from(s % 64) + 1;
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
            Ok(_) => assert!(SensorFrame::decode(&buf).is_ok(), "{}", path.display()),
            Err(e) => assert!(
                matches!(e, WireError::NonFinite(_) | WireError::OutOfRange(_)),
                "{}: {e:?}",
                path.display()
            ),
        }
    }
}
