//! Data-driven tests of the NMEA 0183 bridge: a recorded sentence stream with injected
//! faults (`tests/data/sf_bay_stream.nmea`), public AIS sample payloads with their
//! published decoded values, round trips through an independent 6-bit encoder written
//! here, framing under arbitrary read splits, and the HTC command sentence.

use std::f32::consts::{FRAC_PI_2, PI};

use portpilot_hil::nmea::ais::{AisMessage, FragmentAssembler, decode_payload};
use portpilot_hil::nmea::sentence::checksum;
use portpilot_hil::nmea::{
    AutopilotConfig, EncodeError, NmeaBridge, NmeaConfig, NmeaCounters, Rejection, Sentence,
    encode_command, encode_htc, encode_setpoint, parse_line,
};
use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::messages::{Command, MAX_WAYPOINTS, Mission, Mode, SensorFrame};
use portpilot_protocol::{BOUNDARY_DIRS, RADAR_MAX_RANGE_M, RADAR_SECTORS};

const STREAM: &[u8] = include_bytes!("data/sf_bay_stream.nmea");
const SF_ORIGIN: GeoOrigin = GeoOrigin {
    lat_deg: 37.805,
    lon_deg: -122.38,
};
const T0: u64 = 1_000_000_000_000;

fn config() -> NmeaConfig {
    NmeaConfig {
        contact_range_m: 10_000.0,
        ..NmeaConfig::new(7, SF_ORIGIN)
    }
}

/// `$`/`!` + body + `*hh` + CR LF with the correct checksum.
fn sentence(start: char, body: &str) -> String {
    format!("{start}{body}*{:02X}\r\n", checksum(body.as_bytes()))
}

// ---------------------------------------------------------------------------------------
// An independent AIS encoder: bit writer and 6-bit armouring.

#[derive(Default)]
struct BitWriter {
    bits: Vec<bool>,
}

impl BitWriter {
    fn put(&mut self, value: i64, n: usize) {
        for i in (0..n).rev() {
            self.bits.push((value >> i) & 1 == 1);
        }
    }
    /// Armoured payload and fill bits.
    fn armour(&self) -> (String, u8) {
        let fill = (6 - self.bits.len() % 6) % 6;
        let mut bits = self.bits.clone();
        bits.extend(std::iter::repeat_n(false, fill));
        let s = bits
            .chunks(6)
            .map(|c| {
                let v = c.iter().fold(0u8, |a, &b| (a << 1) | u8::from(b));
                char::from(if v < 40 { v + 48 } else { v + 56 })
            })
            .collect();
        (s, fill as u8)
    }
}

#[derive(Clone, Copy, Debug)]
struct Report {
    msg_type: u8,
    mmsi: u32,
    sog_raw: u32,
    lon_raw: i32,
    lat_raw: i32,
    cog_raw: u32,
    heading: u32,
    second: u32,
}

fn encode_report(r: &Report) -> (String, u8) {
    let mut w = BitWriter::default();
    w.put(i64::from(r.msg_type), 6);
    w.put(0, 2);
    w.put(i64::from(r.mmsi), 30);
    if r.msg_type == 18 {
        w.put(0, 8);
    } else {
        w.put(0, 4); // under way using engine
        w.put(-128, 8); // ROT not available
    }
    w.put(i64::from(r.sog_raw), 10);
    w.put(1, 1);
    w.put(i64::from(r.lon_raw), 28);
    w.put(i64::from(r.lat_raw), 27);
    w.put(i64::from(r.cog_raw), 12);
    w.put(i64::from(r.heading), 9);
    w.put(i64::from(r.second), 6);
    if r.msg_type == 18 {
        w.put(0, 2);
        w.put(0b1_0_1_1_1_0, 6); // cs, display, dsc, band, msg22, assigned
        w.put(1, 1); // raim
        w.put(0, 20);
    } else {
        w.put(0, 2);
        w.put(0, 3);
        w.put(1, 1); // raim
        w.put(0, 19);
    }
    w.armour()
}

/// VDM (or VDO) sentences carrying `payload` in `parts` fragments with sequential id `seq`.
fn vdm_sentences(own: bool, payload: &str, fill: u8, parts: usize, seq: u8) -> Vec<String> {
    let id = if own { "VDO" } else { "VDM" };
    let chunk = payload.len().div_ceil(parts);
    let pieces: Vec<&str> = (0..parts)
        .map(|i| &payload[(i * chunk).min(payload.len())..((i + 1) * chunk).min(payload.len())])
        .collect();
    pieces
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let seq = if parts > 1 {
                seq.to_string()
            } else {
                String::new()
            };
            let f = if i + 1 == parts { fill } else { 0 };
            sentence('!', &format!("AI{id},{parts},{},{seq},A,{p},{f}", i + 1))
        })
        .collect()
}

/// A small deterministic generator (SplitMix64) for structured random inputs.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn position(m: AisMessage) -> portpilot_hil::nmea::AisPosition {
    match m {
        AisMessage::Position(p) => p,
        other => panic!("not a position report: {other:?}"),
    }
}

fn round_to(v: f64, decimals: i32) -> f64 {
    let k = 10f64.powi(decimals);
    (v * k).round() / k
}

// ---------------------------------------------------------------------------------------
// Public AIS samples (pyais test suite; values cross-checked by its maintainers).

#[test]
fn public_class_a_samples_decode_to_published_values() {
    let p = position(decode_payload(b"15M67FC000G?ufbE`FepT@3n00Sa", 0).unwrap());
    assert_eq!(
        (p.msg_type, p.mmsi, p.nav_status),
        (1, 366_053_209, Some(3))
    );
    assert_eq!(p.sog_kn, Some(0.0));
    assert_eq!(round_to(p.lon_deg.unwrap(), 6), -122.341618);
    assert_eq!(round_to(p.lat_deg.unwrap(), 6), 37.802118);
    assert_eq!(p.cog_deg, Some(219.3));
    assert_eq!(p.heading_deg, Some(1));
    assert_eq!(p.utc_second, Some(59));
    assert!(!p.high_accuracy && !p.raim);

    let p = position(decode_payload(b"15NPOOPP00o?b=bE`UNv4?w428D;", 0).unwrap());
    assert_eq!(
        (p.msg_type, p.mmsi, p.nav_status),
        (1, 367_533_950, Some(0))
    );
    assert_eq!(p.sog_kn, Some(0.0));
    assert_eq!(round_to(p.lat_deg.unwrap(), 4), 37.8084);
    assert_eq!(round_to(p.lon_deg.unwrap(), 4), -122.4082);
    assert_eq!(p.cog_deg, None, "COG 360.0 is 'not available'");
    assert_eq!(p.heading_deg, None, "heading 511 is 'not available'");
    assert_eq!(p.utc_second, Some(34));
    assert!(p.high_accuracy && p.raim);

    let p = position(decode_payload(b"181:Kjh01ewHFRPDK1s3IRcn06sd", 0).unwrap());
    assert_eq!(
        (p.mmsi, p.sog_kn, p.cog_deg),
        (538_090_443, Some(10.9), Some(87.0))
    );

    let p = position(decode_payload(b"35NSH95001G?wopE`beasVk@0E5:", 0).unwrap());
    assert_eq!(
        (p.msg_type, p.mmsi, p.nav_status),
        (3, 367_581_220, Some(5))
    );
    assert_eq!(p.sog_kn, Some(0.1));
    assert_eq!(round_to(p.lat_deg.unwrap(), 4), 37.8107);
    assert_eq!(round_to(p.lon_deg.unwrap(), 4), -122.3343);
    assert_eq!(
        (p.cog_deg, p.heading_deg, p.utc_second),
        (Some(254.2), Some(217), Some(40))
    );

    let p = position(decode_payload(b"15NG6V0P01G?cFhE`R2IU?wn28R>", 0).unwrap());
    assert_eq!(
        (p.mmsi, p.sog_kn, p.cog_deg),
        (367_380_120, Some(0.1), Some(245.2))
    );
    assert_eq!(round_to(p.lon_deg.unwrap(), 5), -122.40433);
    assert_eq!(round_to(p.lat_deg.unwrap(), 5), 37.80695);
    assert_eq!((p.heading_deg, p.utc_second), (None, Some(59)));
}

#[test]
fn public_class_b_samples_decode_to_published_values() {
    let p = position(decode_payload(b"B5NJ;PP005l4ot5Isbl03wsUkP06", 0).unwrap());
    assert_eq!((p.msg_type, p.mmsi, p.nav_status), (18, 367_430_530, None));
    assert_eq!(p.sog_kn, Some(0.0));
    assert_eq!(round_to(p.lat_deg.unwrap(), 2), 37.79);
    assert_eq!(round_to(p.lon_deg.unwrap(), 2), -122.27);
    assert_eq!(
        (p.cog_deg, p.heading_deg, p.utc_second),
        (Some(0.0), None, Some(55))
    );

    let p = position(decode_payload(b"B5NJ;PP2aUl4ot5Isbl6GwsUkP06", 0).unwrap());
    assert_eq!((p.sog_kn, p.cog_deg), (Some(67.8), Some(10.1)));
}

#[test]
fn not_available_values_are_none() {
    // Type 18 with lat 91, lon 181, SOG 1023, COG 3600, heading 511 (pyais sample).
    let p = position(decode_payload(b"B>qc:003wk?8mP=18D3Q3wgTiT;T", 0).unwrap());
    assert_eq!((p.msg_type, p.mmsi), (18, 1_000_000_000));
    assert_eq!(
        (p.lat_deg, p.lon_deg, p.sog_kn, p.cog_deg, p.heading_deg),
        (None, None, None, None, None)
    );
    assert_eq!(p.utc_second, Some(31));

    // Through the bridge: a report without position is counted and changes nothing.
    let mut b = NmeaBridge::new(config());
    b.push_bytes(T0, b"!AIVDM,1,1,,,B>qc:003wk?8mP=18D3Q3wgTiT;T,0*11\r\n");
    assert_eq!(b.counters().ais_no_position, 1);
    assert!(b.targets().is_empty());
}

#[test]
fn public_multi_fragment_message_assembles() {
    let mut b = NmeaBridge::new(config());
    let parts: [&[u8]; 2] = [
        b"!AIVDM,2,1,4,A,55O0W7`00001L@gCWGA2uItLth@DqtL5@F22220j1h742t0Ht0000000,0*08",
        b"!AIVDM,2,2,4,A,000000000000000,2*20",
    ];
    let mut asm = FragmentAssembler::new(2_000_000_000);
    let mut abandoned = 0;
    let frags: Vec<_> = parts
        .iter()
        .map(|l| match parse_line(l, true).unwrap() {
            Sentence::Vdm(f) => f,
            other => panic!("{other:?}"),
        })
        .collect();
    assert!(asm.push(T0, &frags[0], &mut abandoned).is_ok());
    let done = asm.push(T0, &frags[1], &mut abandoned).unwrap();
    assert_eq!(
        done,
        portpilot_hil::nmea::ais::Assembly::Complete {
            own: false,
            message: AisMessage::Other {
                msg_type: 5,
                mmsi: 368_060_190
            }
        }
    );
    assert_eq!(abandoned, 0);

    // Out of order: the second fragment first is an orphan, the first then waits forever.
    for l in [parts[1], parts[0]] {
        b.push_bytes(T0, l);
        b.push_bytes(T0, b"\r\n");
    }
    assert_eq!(b.counters().ais_fragment_error, 1);
    b.expire(T0 + 3_000_000_000);
    assert_eq!(
        b.counters().ais_fragment_error,
        2,
        "timed-out message counted"
    );
}

// ---------------------------------------------------------------------------------------
// Round trips through the test's own encoder.

#[test]
fn encoded_reports_round_trip_across_fragments() {
    let mut rng = Rng(42);
    for i in 0..500 {
        let msg_type = [1u8, 2, 3, 18][i % 4];
        let r = Report {
            msg_type,
            mmsi: 200_000_000 + rng.below(575_000_000) as u32,
            sog_raw: rng.below(1024) as u32,
            lon_raw: rng.below(2 * 108_000_000 + 1) as i32 - 108_000_000,
            lat_raw: rng.below(2 * 54_000_000 + 1) as i32 - 54_000_000,
            cog_raw: rng.below(3601) as u32,
            heading: [rng.below(360) as u32, 511][usize::from(rng.below(4) == 0)],
            second: rng.below(64) as u32,
        };
        let (payload, fill) = encode_report(&r);
        assert_eq!(payload.len(), 28);
        let parts = 1 + (i % 3);
        let mut b = NmeaBridge::new(config());
        for s in vdm_sentences(false, &payload, fill, parts, (i % 10) as u8) {
            b.push_bytes(T0, s.as_bytes());
        }
        let c = b.counters();
        assert_eq!(c.malformed(), 0, "{r:?}: {c:?}");
        let t = b
            .target(r.mmsi)
            .unwrap_or_else(|| panic!("{r:?} not decoded"));
        assert_eq!(t.msg_type, msg_type);
        assert_eq!(t.lat_deg, f64::from(r.lat_raw) / 600_000.0);
        assert_eq!(t.lon_deg, f64::from(r.lon_raw) / 600_000.0);
        match (t.sog_m_s, r.sog_raw) {
            (None, 1023) => {}
            (Some(v), raw) => assert!((v - f64::from(raw) / 10.0 * 1852.0 / 3600.0).abs() < 1e-12),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            t.cog_deg,
            (r.cog_raw != 3600).then(|| f64::from(r.cog_raw) / 10.0)
        );
        assert_eq!(
            t.heading_deg,
            (r.heading != 511).then_some(r.heading as u16)
        );
        // The same payload decodes directly to the same values.
        let p = position(decode_payload(payload.as_bytes(), fill).unwrap());
        assert_eq!(
            (p.mmsi, p.utc_second),
            (r.mmsi, (r.second < 60).then_some(r.second as u8))
        );
        assert!(p.raim && p.high_accuracy);
    }
}

#[test]
fn fill_bits_and_invalid_armour_are_payload_errors() {
    let r = Report {
        msg_type: 1,
        mmsi: 244_123_456,
        sog_raw: 50,
        lon_raw: 4 * 600_000,
        lat_raw: 52 * 600_000,
        cog_raw: 900,
        heading: 90,
        second: 10,
    };
    let (payload, _) = encode_report(&r);
    // 168 bits: dropping 6 bits of padding-worth leaves too few bits for the RAIM flag.
    assert!(decode_payload(payload.as_bytes(), 0).is_ok());
    assert!(decode_payload(&payload.as_bytes()[..24], 5).is_err());
    let mut b = NmeaBridge::new(config());
    for bad in ["X", "x", "~", " ", "\\"] {
        let p = format!("{}{bad}{}", &payload[..10], &payload[11..]);
        b.push_bytes(T0, sentence('!', &format!("AIVDM,1,1,,A,{p},0")).as_bytes());
    }
    // 'X' (88) and 'x' (120) are just outside the two armouring ranges.
    let c = b.counters();
    assert_eq!((c.ais_payload_error, c.sentences_ok), (5, 0), "{c:?}");
    assert_eq!(c.malformed(), 5);
}

// ---------------------------------------------------------------------------------------
// The recorded stream.

fn expected_stream_counters() -> NmeaCounters {
    NmeaCounters {
        bytes_in: STREAM.len() as u64,
        sentences_ok: 15,
        garbage_bytes: 13,
        overlong: 1,
        truncated: 1,
        bad_character: 1,
        missing_checksum: 1,
        bad_checksum: 2,
        bad_tag_block: 1,
        unknown_sentence: 2,
        unparsable_field: 2,
        not_valid: 2,
        ais_fragment_error: 1,
        ais_payload_error: 2,
        ais_unsupported_type: 1,
        ais_no_position: 0,
        ais_targets_evicted: 0,
        ais_no_motion: 0,
        contacts_dropped: 0,
        waypoints_evicted: 0,
        route_sequence_error: 0,
        route_unknown_waypoint: 0,
        route_too_long: 0,
        route_out_of_envelope: 0,
        routes_accepted: 0,
        routes_unchanged: 0,
    }
}

fn run_stream(chunks: &[&[u8]]) -> (NmeaCounters, SensorFrame, Vec<u32>) {
    let mut b = NmeaBridge::new(config());
    for c in chunks {
        b.push_bytes(T0, c);
    }
    let mut f = SensorFrame::default();
    b.fill_frame(T0, &mut f);
    let mut mmsis: Vec<u32> = b.targets().iter().map(|t| t.mmsi).collect();
    mmsis.sort_unstable();
    (b.counters(), f, mmsis)
}

#[test]
fn recorded_stream_counts_every_injected_fault() {
    let (c, _, mmsis) = run_stream(&[STREAM]);
    assert_eq!(c, expected_stream_counters());
    assert_eq!(c.malformed(), 12);
    assert_eq!(
        mmsis,
        vec![
            366_053_209,
            367_380_120,
            367_430_530,
            367_533_950,
            367_581_220,
            538_090_443
        ]
    );
}

#[test]
fn recorded_stream_fills_the_frame() {
    let mut b = NmeaBridge::new(config());
    b.set_goal(120.0, -40.0);
    b.push_bytes(T0, STREAM);
    let mut f = SensorFrame::default();
    let st = b.fill_frame(T0, &mut f);
    assert!(st.own_complete() && st.heading_fresh && st.yaw_rate_fresh && !st.position_from_vdo);
    assert_eq!((f.vessel_id, f.seq, f.stamp_ns), (7, 1, T0));
    assert_eq!((f.goal_x, f.goal_y), (120.0, -40.0));
    // The bridge's orders are its goal: the frames carry that mission's number, and a
    // new goal is a new mission under a later issue.
    let m = b.mission(T0);
    assert_eq!((m.vessel_id, m.issue, m.mission), (7, 1, f.mission));
    assert_eq!((m.goal_x, m.goal_y, m.route_len), (120.0, -40.0, 0));
    assert!(m.validate().is_ok());
    let mut again = b.clone();
    again.set_goal(0.0, 10.0);
    let m2 = again.mission(T0);
    assert_eq!((m2.issue, m2.mission), (2, m.mission + 1));
    // Own ship: 37 48.3 N, 122 22.8 W = the origin; HDT 090 = east = psi 0; 5 kn east.
    assert!(f.own.x.abs() < 1e-3 && f.own.y.abs() < 1e-3, "{:?}", f.own);
    assert!(f.own.psi.abs() < 1e-6);
    let u = 5.0 * 1852.0 / 3600.0;
    assert!((f.own.u - u).abs() < 1e-4 && f.own.v.abs() < 1e-4);
    // ROT +6 deg/min = bow to starboard = negative yaw rate.
    assert!((f.own.r + 6f32.to_radians() / 60.0).abs() < 1e-7);
    assert_eq!(f.radar, [RADAR_MAX_RANGE_M; RADAR_SECTORS]);
    assert_eq!(
        f.boundary,
        [portpilot_protocol::messages::BOUNDARY_MAX_RANGE_M; BOUNDARY_DIRS]
    );
    assert!(f.validate().is_ok());

    // AIS reports received since the last frame, within the 10 km test range, as
    // reported: 538090443 reported off Portugal and the class B 367430530 (10.2 km
    // east) are out.
    assert_eq!((st.ais_reports, st.targets), (4, 6));
    let valid: Vec<_> = f.ais.iter().filter(|a| a.valid).collect();
    assert_eq!(valid.len(), 4);
    let t = b.target(366_053_209).unwrap();
    let (tx, ty) = SF_ORIGIN.to_local(t.lat_deg, t.lon_deg);
    let r = valid
        .iter()
        .find(|r| r.mmsi == 366_053_209)
        .expect("the stationary target's report");
    assert!((r.x as f64 - tx).abs() < 0.01 && (r.y as f64 - ty).abs() < 0.01);
    assert!(r.sog == 0.0 && r.age_s == 0.0 && !r.class_b, "{r:?}");
    // Each report goes out once: the next frame has none.
    let mut g = SensorFrame::default();
    let st2 = b.fill_frame(T0 + 500_000_000, &mut g);
    assert!(st2.ais_reports == 0 && g.ais.iter().all(|a| !a.valid));
    assert!(
        tx > 3000.0 && ty < 0.0,
        "366053209 is east-south-east of the origin"
    );
}

#[test]
fn partial_reads_split_at_every_offset_give_the_same_result() {
    let whole = run_stream(&[STREAM]);
    for k in 0..=STREAM.len() {
        let (a, b) = STREAM.split_at(k);
        assert_eq!(run_stream(&[a, b]), whole, "split at {k}");
    }
    let bytes: Vec<&[u8]> = STREAM.chunks(1).collect();
    assert_eq!(run_stream(&bytes), whole, "byte by byte");
    let mut rng = Rng(7);
    for _ in 0..50 {
        let mut cuts: Vec<usize> = (0..8)
            .map(|_| rng.below(STREAM.len() as u64) as usize)
            .collect();
        cuts.sort_unstable();
        let mut chunks = Vec::new();
        let mut prev = 0;
        for c in cuts.into_iter().chain([STREAM.len()]) {
            chunks.push(&STREAM[prev..c]);
            prev = c;
        }
        assert_eq!(run_stream(&chunks), whole);
    }
}

// ---------------------------------------------------------------------------------------
// Checksums, truncation, framing.

#[test]
fn every_single_bit_flip_is_rejected() {
    let lines = [
        sentence('$', "HEHDT,274.5,T"),
        sentence(
            '$',
            "GPRMC,120000.00,A,3748.3000,N,12222.8000,W,4.2,271.3,010126,,,A",
        ),
        "!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5C\r\n".to_string(),
    ];
    for line in &lines {
        let body = line.trim_end().as_bytes();
        let mut b = NmeaBridge::new(config());
        assert!(b.push_line(T0, body).is_ok(), "{line}");
        let mut flips = 0;
        for i in 0..body.len() {
            for bit in 0..8 {
                let mut m = body.to_vec();
                m[i] ^= 1 << bit;
                flips += 1;
                assert!(
                    b.push_line(T0, &m).is_err(),
                    "flip byte {i} bit {bit}: {}",
                    String::from_utf8_lossy(&m)
                );
            }
        }
        let c = b.counters();
        assert_eq!(c.sentences_ok, 1);
        assert_eq!(c.malformed(), flips, "{c:?}");
    }
}

#[test]
fn truncated_lines_are_dropped_and_counted() {
    let line = sentence(
        '$',
        "GPRMC,120000.00,A,3748.3000,N,12222.8000,W,4.2,271.3,010126,,,A",
    );
    let full = line.trim_end();
    let mut b = NmeaBridge::new(config());
    for n in 1..full.len() {
        b.push_bytes(T0, &full.as_bytes()[..n]);
        b.push_bytes(T0, b"\r\n");
    }
    let c = b.counters();
    assert_eq!(c.sentences_ok, 0);
    assert_eq!(c.malformed(), (full.len() - 1) as u64, "{c:?}");
    // A truncated line followed directly by the next sentence (lost terminator).
    let mut b = NmeaBridge::new(config());
    b.push_bytes(T0, &full.as_bytes()[..30]);
    b.push_bytes(T0, sentence('$', "HEHDT,10.0,T").as_bytes());
    let c = b.counters();
    assert_eq!((c.truncated, c.sentences_ok), (1, 1));
}

#[test]
fn line_length_limit_and_lenient_options() {
    // Exactly the limit passes, one more byte is overlong.
    let mk = |len: usize| {
        let mut body = String::from("GPTXT,01,01,02,");
        while body.len() + 4 < len {
            body.push('A');
        }
        sentence('$', &body)
    };
    let ok = mk(82);
    assert_eq!(ok.trim_end().len(), 82);
    let long = mk(83);
    assert_eq!(long.trim_end().len(), 83);
    let mut b = NmeaBridge::new(config());
    b.push_bytes(T0, ok.as_bytes());
    b.push_bytes(T0, long.as_bytes());
    let c = b.counters();
    assert_eq!((c.unknown_sentence, c.overlong), (1, 1));

    // Checksums optional: a sentence without one is accepted, a wrong one still is not.
    let mut b = NmeaBridge::new(NmeaConfig {
        require_checksum: false,
        ..config()
    });
    b.push_bytes(T0, b"$HEHDT,45.0,T\r\n$HEHDT,45.0,T*00\r\n");
    let c = b.counters();
    assert_eq!((c.sentences_ok, c.bad_checksum), (1, 1));
    assert!((b.heading_psi(T0).unwrap() - FRAC_PI_2 / 2.0).abs() < 1e-6);
}

#[test]
fn random_bytes_never_panic_and_every_line_is_accounted() {
    let mut rng = Rng(99);
    let alphabet = b"$!\\*,.0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefw`?@\r\n";
    for round in 0..40 {
        let mut bytes: Vec<u8> = Vec::new();
        for _ in 0..4000 {
            match rng.below(10) {
                0 => bytes.push(rng.below(256) as u8),
                1 => {
                    let i = rng.below(STREAM.len() as u64) as usize;
                    let n = rng.below(90) as usize;
                    bytes.extend_from_slice(&STREAM[i..(i + n).min(STREAM.len())]);
                }
                _ => bytes.push(alphabet[rng.below(alphabet.len() as u64) as usize]),
            }
        }
        let mut b = NmeaBridge::new(config());
        for chunk in bytes.chunks(1 + round) {
            b.push_bytes(T0 + round as u64, chunk);
        }
        let mut f = SensorFrame::default();
        b.fill_frame(T0 + 10, &mut f);
        assert_eq!(b.counters().bytes_in, bytes.len() as u64);
        assert!(b.targets().len() <= b.config().max_targets);
    }
}

// ---------------------------------------------------------------------------------------
// Conventions and the own-ship / target state.

#[test]
fn heading_and_rate_conventions() {
    let mut b = NmeaBridge::new(config());
    let mut f = SensorFrame::default();
    for (deg, psi) in [
        (0.0, FRAC_PI_2),
        (90.0, 0.0),
        (180.0, -FRAC_PI_2),
        (270.0, PI),
        (45.0, FRAC_PI_2 / 2.0),
    ] {
        b.push_bytes(T0, sentence('$', &format!("HEHDT,{deg:.1},T")).as_bytes());
        b.fill_frame(T0, &mut f);
        let err = portpilot_protocol::frame::wrap_pi(f.own.psi - psi);
        assert!(
            err.abs() < 1e-6,
            "{deg} deg -> {} rad, want {psi}",
            f.own.psi
        );
    }
    // THS modes: A/E/S accepted, M/V not valid.
    for (mode, ok) in [
        ('A', true),
        ('E', true),
        ('S', true),
        ('M', false),
        ('V', false),
    ] {
        let r = b.push_line(T0, sentence('$', &format!("INTHS,10.0,{mode}")).as_bytes());
        assert_eq!(r.is_ok(), ok, "{mode}");
    }
    // ROT: -30 deg/min = bow to port = positive (CCW) yaw rate.
    b.push_bytes(T0, sentence('$', "HEROT,-30.0,A").as_bytes());
    b.fill_frame(T0, &mut f);
    assert!((f.own.r - 0.5f32.to_radians()).abs() < 1e-7);
    assert_eq!(
        b.push_line(T0, sentence('$', "HEROT,-30.0,V").as_bytes()),
        Err(Rejection::NotValid)
    );
    // Stale rate reads zero and is reported.
    let st = b.fill_frame(T0 + 5_000_000_000, &mut f);
    assert!(!st.yaw_rate_fresh && f.own.r == 0.0 && !st.heading_fresh);
}

#[test]
fn position_converts_to_the_local_frame_and_velocity_to_the_body_frame() {
    let mut b = NmeaBridge::new(config());
    // 0.1' north and 0.1' east of the origin; 2 kn over ground towards north; heading east.
    b.push_bytes(
        T0,
        sentence(
            '$',
            "GPRMC,101500,A,3748.4000,N,12222.7000,W,2.0,0.0,010126,,",
        )
        .as_bytes(),
    );
    b.push_bytes(T0, sentence('$', "HEHDT,90.0,T").as_bytes());
    let mut f = SensorFrame::default();
    let st = b.fill_frame(T0, &mut f);
    assert!(st.own_complete());
    let (x, y) = SF_ORIGIN.to_local(37.805 + 0.1 / 60.0, -122.38 + 0.1 / 60.0);
    assert!((f64::from(f.own.x) - x).abs() < 1e-3 && (f64::from(f.own.y) - y).abs() < 1e-3);
    assert!(
        (y - 185.2).abs() < 1.0 && (x - 146.3).abs() < 1.0,
        "({x}, {y})"
    );
    // Moving north while heading east: pure sway to port (body y positive).
    let sog = 2.0 * 1852.0 / 3600.0;
    assert!(
        f.own.u.abs() < 1e-5 && (f.own.v - sog).abs() < 1e-5,
        "{:?}",
        f.own
    );
    // Dead reckoning to a later frame: 1 s later, `sog` metres further north.
    b.fill_frame(T0 + 1_000_000_000, &mut f);
    assert!((f64::from(f.own.y) - (y + f64::from(sog))).abs() < 1e-3);
    // The UTC clock of the fix is kept.
    let (d, t) = b.gnss_utc().unwrap();
    assert_eq!(
        (d.year, d.month, d.day, t.hour, t.minute),
        (2026, 1, 1, 10, 15)
    );
    // Without a heading sensor, COG stands in when moving.
    let mut b = NmeaBridge::new(config());
    b.push_bytes(
        T0,
        sentence(
            '$',
            "GPRMC,101500,A,3748.3000,N,12222.8000,W,4.0,180.0,010126,,",
        )
        .as_bytes(),
    );
    let st = b.fill_frame(T0, &mut f);
    assert!(st.heading_from_cog && !st.heading_fresh && st.own_complete());
    assert!((f.own.psi + FRAC_PI_2).abs() < 1e-6 && (f.own.u - 4.0 * 1852.0 / 3600.0).abs() < 1e-5);
}

fn report_sentence(mmsi: u32, lat: f64, lon: f64, sog_kn: f64, cog: f64) -> String {
    let (p, fill) = encode_report(&Report {
        msg_type: 1,
        mmsi,
        sog_raw: (sog_kn * 10.0).round() as u32,
        lon_raw: (lon * 600_000.0).round() as i32,
        lat_raw: (lat * 600_000.0).round() as i32,
        cog_raw: (cog * 10.0).round() as u32,
        heading: 511,
        second: 0,
    });
    vdm_sentences(false, &p, fill, 1, 0).remove(0)
}

fn own_at_origin(b: &mut NmeaBridge, now: u64) {
    b.push_bytes(
        now,
        sentence(
            '$',
            "GPRMC,101500,A,3748.3000,N,12222.8000,W,0.0,0.0,010126,,",
        )
        .as_bytes(),
    );
    b.push_bytes(now, sentence('$', "HEHDT,0.0,T").as_bytes());
}

#[test]
fn contacts_go_out_once_within_range_and_capacity() {
    let mut b = NmeaBridge::new(NmeaConfig {
        contact_range_m: 1000.0,
        ..config()
    });
    own_at_origin(&mut b, T0);
    // Twelve targets due north at 50, 100, ... 600 m, one at 1.5 km: thirteen stations
    // before one frame, which holds MAX_AIS_REPORTS; the oldest five are dropped.
    for k in 1..=12u32 {
        let lat = 37.805 + f64::from(50 * k) / 1852.0 / 60.0 * 1852.0 / 1853.0;
        b.push_bytes(
            T0,
            report_sentence(300_000_000 + k, lat, -122.38, 0.0, 0.0).as_bytes(),
        );
    }
    b.push_bytes(
        T0,
        report_sentence(399_000_000, 37.805 + 1500.0 / 111_000.0, -122.38, 0.0, 0.0).as_bytes(),
    );
    let mut f = SensorFrame::default();
    let st = b.fill_frame(T0 + 500_000_000, &mut f);
    assert_eq!(b.counters().contacts_dropped, 5);
    // The newest eight: stations 6..=12 in range, the one at 1.5 km left out.
    assert_eq!((st.ais_reports, st.targets), (7, 13));
    for (i, r) in f.ais.iter().take(7).enumerate() {
        assert!(
            r.valid && r.mmsi == 300_000_006 + i as u32 && r.x.abs() < 0.5,
            "{i}: {r:?}"
        );
        assert!((r.y - 50.0 * (i as f32 + 6.0)).abs() < 2.0, "{i}: {r:?}");
        assert!((r.age_s - 0.5).abs() < 1e-6);
    }
    assert!(!f.ais[7].valid);
    assert!(f.validate().is_ok());
    // A moving target's report keeps its reported position and its age: the tracker
    // carries it forward. 10 kn east, 6 s old.
    let mut b = NmeaBridge::new(config());
    own_at_origin(&mut b, T0);
    b.push_bytes(
        T0,
        report_sentence(301_000_001, 37.805, -122.38, 10.0, 90.0).as_bytes(),
    );
    b.fill_frame(T0 + 6_000_000_000, &mut f);
    let v = 10.0 * 1852.0 / 3600.0;
    let r = f.ais[0];
    assert!(
        r.valid && r.x.abs() < 0.05 && (r.sog - v).abs() < 1e-3,
        "{r:?}"
    );
    assert!(r.cog.abs() < 1e-6, "east is world angle 0: {r:?}");
    assert!((r.age_s - 6.0).abs() < 1e-6);
    // Forgotten from the table after 600 s.
    let st = b.fill_frame(T0 + 601_000_000_000, &mut f);
    assert_eq!(st.targets, 0);
}

#[test]
fn radar_target_sentences_become_plots() {
    let mut b = NmeaBridge::new(config());
    own_at_origin(&mut b, T0);
    // Heading 090 true (east) for this test.
    b.push_bytes(T0, sentence('$', "HEHDT,90.0,T").as_bytes());
    // Target 1: 0.05 nm at 045 relative; target 2: 100 m at 180 true (south: 090
    // relative to an eastbound ship); target 3: lost; target 4: beyond radar range.
    for body in [
        "RATTM,01,0.05,45.0,R,1.0,270.0,T,0.01,1.0,N,,T,,",
        "RATTM,02,0.1,180.0,T,0.0,0.0,T,0.1,0.0,K,,T,,",
        "RATTM,03,0.05,10.0,R,0.0,0.0,T,,,N,,L,,",
        "RATTM,04,0.5,10.0,R,0.0,0.0,T,,,N,,T,,",
    ] {
        b.push_bytes(T0, sentence('$', body).as_bytes());
    }
    // Target 5 by position: 100 m north of the origin (270 relative to an eastbound ship).
    let north = 100.0 / 111_000.0;
    let lat_min = (37.805 + north - 37.0) * 60.0;
    b.push_bytes(
        T0,
        sentence(
            '$',
            &format!("RATLL,05,37{lat_min:07.4},N,12222.8000,W,,,T,"),
        )
        .as_bytes(),
    );
    let mut f = SensorFrame::default();
    let st = b.fill_frame(T0, &mut f);
    assert_eq!(st.plots, 3, "{:?}", f.plots);
    assert_eq!(b.counters().not_valid, 1, "the lost target");
    let p = f.plots;
    assert!((p[0].range_m - 92.6).abs() < 0.01 && (p[0].bearing - 45f32.to_radians()).abs() < 1e-5);
    assert!(
        (p[1].range_m - 100.0).abs() < 0.01 && (p[1].bearing - 90f32.to_radians()).abs() < 1e-4
    );
    assert!((p[2].range_m - 100.0).abs() < 1.0, "{:?}", p[2]);
    assert!(
        (p[2].bearing - 270f32.to_radians()).abs() < 0.01,
        "{:?}",
        p[2]
    );
    assert_eq!(f.scan.width, 0.0, "an ARPA reports targets, not sweeps");
    // Sent once.
    let st = b.fill_frame(T0 + 500_000_000, &mut f);
    assert!(st.plots == 0 && f.plots.iter().all(|p| !p.valid));
}

#[test]
fn target_table_is_bounded_and_evicts_the_oldest() {
    let mut b = NmeaBridge::new(NmeaConfig {
        max_targets: 3,
        ..config()
    });
    for k in 0..5u32 {
        let now = T0 + u64::from(k) * 1_000_000_000;
        b.push_bytes(
            now,
            report_sentence(211_000_000 + k, 37.8, -122.4, 1.0, 10.0).as_bytes(),
        );
        if k == 2 {
            // The first target reports again, so the second is now the oldest.
            let later = now + 500_000_000;
            b.push_bytes(
                later,
                report_sentence(211_000_000, 37.8, -122.4, 1.0, 10.0).as_bytes(),
            );
        }
    }
    let mut held: Vec<u32> = b.targets().iter().map(|t| t.mmsi - 211_000_000).collect();
    held.sort_unstable();
    assert_eq!(held, vec![0, 3, 4]);
    assert_eq!(b.counters().ais_targets_evicted, 2);
    assert_eq!(b.target(211_000_000).unwrap().reports, 2);
}

#[test]
fn vdo_is_the_own_ship() {
    let mut b = NmeaBridge::new(config());
    // Own ship's transponder (pyais sample): SOG 67.8 kn, COG 10.1.
    b.push_bytes(T0, b"!AIVDO,1,1,,A,B5NJ;PP2aUl4ot5Isbl6GwsUkP06,0*35\r\n");
    assert_eq!(b.own_mmsi(), Some(367_430_530));
    // The same station heard on VDM is not a target.
    b.push_bytes(T0, b"!AIVDM,1,1,,A,B5NJ;PP005l4ot5Isbl03wsUkP06,0*76\r\n");
    assert!(b.targets().is_empty());
    let mut f = SensorFrame::default();
    let st = b.fill_frame(T0, &mut f);
    assert!(st.position_from_vdo && st.position_fresh && st.heading_from_cog);
    let p = position(decode_payload(b"B5NJ;PP2aUl4ot5Isbl6GwsUkP06", 0).unwrap());
    let (x, y) = SF_ORIGIN.to_local(p.lat_deg.unwrap(), p.lon_deg.unwrap());
    assert!((f64::from(f.own.x) - x).abs() < 0.01 && (f64::from(f.own.y) - y).abs() < 0.01);
    // An RMC fix takes precedence while fresh.
    own_at_origin(&mut b, T0 + 1);
    let st = b.fill_frame(T0 + 2, &mut f);
    assert!(!st.position_from_vdo && f.own.x.abs() < 1e-3);
}

#[test]
fn fragment_errors_are_counted_once_per_fault() {
    let (p, fill) = encode_report(&Report {
        msg_type: 3,
        mmsi: 244_000_001,
        sog_raw: 12,
        lon_raw: 0,
        lat_raw: 0,
        cog_raw: 0,
        heading: 0,
        second: 0,
    });
    let parts = vdm_sentences(false, &p, fill, 3, 6);
    let mut b = NmeaBridge::new(config());
    // Lost middle fragment: one error when the third arrives.
    b.push_bytes(T0, parts[0].as_bytes());
    b.push_bytes(T0, parts[2].as_bytes());
    assert_eq!(b.counters().ais_fragment_error, 1);
    // Lost last fragment, then the same sequential id restarts: one error, then success.
    b.push_bytes(T0, parts[0].as_bytes());
    b.push_bytes(T0, parts[1].as_bytes());
    for s in &parts {
        b.push_bytes(T0, s.as_bytes());
    }
    assert_eq!(b.counters().ais_fragment_error, 2);
    assert!(b.target(244_000_001).is_some());
    // Inconsistent fragment count.
    b.push_bytes(T0, parts[0].as_bytes());
    b.push_bytes(
        T0,
        sentence('!', &format!("AIVDM,2,2,6,A,{},{fill}", &p[20..])).as_bytes(),
    );
    assert_eq!(b.counters().ais_fragment_error, 3);
    // Fragment timeout.
    b.push_bytes(T0, parts[0].as_bytes());
    b.push_bytes(T0 + 2_500_000_000, parts[1].as_bytes());
    assert_eq!(
        b.counters().ais_fragment_error,
        5,
        "timed out, then the orphan"
    );
}

// ---------------------------------------------------------------------------------------
// The voyage plan: WPL waypoints and RTE routes.

/// Degrees to NMEA `ddmm.mmmm,H` (latitude) or `dddmm.mmmm,H` (longitude).
fn nmea_coordinate(deg: f64, lat: bool) -> String {
    let (pos, neg, width) = if lat { ('N', 'S', 2) } else { ('E', 'W', 3) };
    let a = deg.abs();
    let d = a.trunc();
    let m = (a - d) * 60.0;
    let hemi = if deg < 0.0 { neg } else { pos };
    format!("{:0width$}{m:07.4},{hemi}", d as u32)
}

fn wpl(id: &str, lat: f64, lon: f64) -> String {
    sentence(
        '$',
        &format!(
            "GPWPL,{},{},{id}",
            nmea_coordinate(lat, true),
            nmea_coordinate(lon, false)
        ),
    )
}

fn rte(total: usize, number: usize, route: &str, ids: &[&str]) -> String {
    sentence(
        '$',
        &format!("GPRTE,{total},{number},c,{route},{}", ids.join(",")),
    )
}

/// Four waypoints north-east of the SF origin, about 150 m apart: (id, lat, lon).
const PLAN: [(&str, f64, f64); 4] = [
    ("W1", 37.805 + 0.1 / 60.0, -122.38 + 0.1 / 60.0),
    ("W2", 37.805 + 0.2 / 60.0, -122.38 + 0.3 / 60.0),
    ("W3", 37.805 + 0.35 / 60.0, -122.38 + 0.6 / 60.0),
    ("W4", 37.805 + 0.5 / 60.0, -122.38 + 0.8 / 60.0),
];

/// The plan as a plotter sends it: the WPLs, then the route R1 in two RTE sentences.
fn plan_sentences() -> String {
    let mut s: String = PLAN.iter().map(|&(id, la, lo)| wpl(id, la, lo)).collect();
    s += &rte(2, 1, "R1", &["W1", "W2"]);
    s += &rte(2, 2, "R1", &["W3", "W4"]);
    s
}

/// A bridge with a configured goal (mission 1) that has then received the plan.
fn bridge_with_plan() -> NmeaBridge {
    let mut b = NmeaBridge::new(config());
    b.set_goal(120.0, -40.0);
    b.push_bytes(T0, plan_sentences().as_bytes());
    b
}

/// Whether a held waypoint is at the plan entry's position (to 1e-9 degrees).
fn near(held: Option<(f64, f64)>, (_, lat, lon): (&str, f64, f64)) -> bool {
    held.is_some_and(|(la, lo)| (la - lat).abs() < 1e-9 && (lo - lon).abs() < 1e-9)
}

fn assert_same_mission(b: &NmeaBridge, before: &Mission, what: &str) {
    let m = b.mission(T0);
    assert!(
        m.issue == before.issue && m.same_orders(before),
        "{what}: {m:?} replaced {before:?}"
    );
    let mut f = SensorFrame::default();
    b.clone().fill_frame(T0, &mut f);
    assert_eq!(
        (f.mission, f.goal_x, f.goal_y),
        (before.mission, before.goal_x, before.goal_y),
        "{what}"
    );
}

#[test]
fn route_over_waypoints_becomes_the_mission() {
    let b = bridge_with_plan();
    let c = b.counters();
    assert_eq!(
        (c.sentences_ok, c.routes_accepted, c.malformed()),
        (6, 1, 0),
        "{c:?}"
    );
    assert_eq!(b.waypoint_count(), 4);
    assert!(near(b.waypoint("W3"), PLAN[2]));

    // The route is a new mission after the configured goal's: number and issue +1.
    let m = b.mission(T0);
    assert_eq!((m.vessel_id, m.issue, m.mission, m.route_len), (7, 2, 2, 3));
    assert!(m.validate().is_ok(), "{m:?}");
    let local = PLAN.map(|(_, la, lo)| SF_ORIGIN.to_local(la, lo));
    for (w, &(x, y)) in m.waypoints().iter().zip(&local[..3]) {
        assert!(
            (f64::from(w.x) - x).abs() < 0.5 && (f64::from(w.y) - y).abs() < 0.5,
            "{w:?} vs ({x}, {y})"
        );
    }
    // The last waypoint is the goal, not repeated in the route.
    let (gx, gy) = local[3];
    assert!((f64::from(m.goal_x) - gx).abs() < 0.5 && (f64::from(m.goal_y) - gy).abs() < 0.5);
    assert!(gx > 1000.0 && gy > 900.0, "W4 is north-east: ({gx}, {gy})");
    assert!(m.route[3..].iter().all(|w| w.x == 0.0 && w.y == 0.0));

    // The frames follow: the route's goal and mission number.
    let mut b = b;
    let mut f = SensorFrame::default();
    b.fill_frame(T0, &mut f);
    assert_eq!(
        (f.mission, f.goal_x, f.goal_y),
        (m.mission, m.goal_x, m.goal_y)
    );

    // set_goal still issues a direct mission, replacing the route.
    b.set_goal(10.0, 20.0);
    let d = b.mission(T0);
    assert_eq!((d.issue, d.mission, d.route_len), (3, 3, 0));
    assert_eq!((d.goal_x, d.goal_y), (10.0, 20.0));
    assert!(d.route.iter().all(|w| w.x == 0.0 && w.y == 0.0));

    // Without a configured goal the route is the first mission; a one-waypoint route is
    // a direct mission to it.
    let mut b = NmeaBridge::new(config());
    b.push_bytes(T0, wpl("A", PLAN[0].1, PLAN[0].2).as_bytes());
    b.push_bytes(T0, rte(1, 1, "7", &["A"]).as_bytes());
    let m = b.mission(T0);
    assert_eq!((m.issue, m.mission, m.route_len), (1, 1, 0));
    assert!((f64::from(m.goal_x) - local[0].0).abs() < 0.5);
}

#[test]
fn identical_route_resent_keeps_the_mission() {
    let mut b = bridge_with_plan();
    let before = b.mission(T0);
    // A plotter repeats its plan every few seconds.
    for k in 1..=3 {
        b.push_bytes(T0 + k, plan_sentences().as_bytes());
    }
    assert_same_mission(&b, &before, "re-sent plan");
    let c = b.counters();
    assert_eq!(
        (c.routes_accepted, c.routes_unchanged, c.malformed()),
        (1, 3, 0)
    );
    assert_eq!(b.waypoint_count(), 4);
    // A moved waypoint is a new route: new mission.
    b.push_bytes(T0, wpl("W2", PLAN[1].1 + 0.01 / 60.0, PLAN[1].2).as_bytes());
    b.push_bytes(T0, rte(2, 1, "R1", &["W1", "W2"]).as_bytes());
    b.push_bytes(T0, rte(2, 2, "R1", &["W3", "W4"]).as_bytes());
    let m = b.mission(T0);
    assert_eq!((m.issue, m.mission), (before.issue + 1, before.mission + 1));
    assert!(m.route[1].y > before.route[1].y + 15.0);
}

#[test]
fn bad_routes_are_refused_counted_and_keep_the_mission() {
    let mut b = bridge_with_plan();
    let before = b.mission(T0);
    let counted = |b: &NmeaBridge| {
        let c = b.counters();
        (
            c.route_unknown_waypoint,
            c.route_sequence_error,
            c.route_too_long,
            c.route_out_of_envelope,
            c.unparsable_field,
        )
    };

    // A waypoint no WPL named.
    b.push_bytes(T0, rte(1, 1, "R2", &["W1", "NOPE"]).as_bytes());
    assert_eq!(counted(&b), (1, 0, 0, 0, 0));
    assert_same_mission(&b, &before, "unknown waypoint");

    // Sentence 2 before sentence 1: an orphan, and sentence 1 alone completes nothing.
    b.push_bytes(T0, rte(2, 2, "R3", &["W3", "W4"]).as_bytes());
    b.push_bytes(T0, rte(2, 1, "R3", &["W1", "W2"]).as_bytes());
    assert_eq!(counted(&b), (1, 1, 0, 0, 0));
    assert_same_mission(&b, &before, "wrong order");
    // A skipped sentence (1, 3 of 3), starting over the unfinished R3: two faults.
    b.push_bytes(T0, rte(3, 1, "R3", &["W4", "W3"]).as_bytes());
    b.push_bytes(T0, rte(3, 3, "R3", &["W1"]).as_bytes());
    assert_eq!(counted(&b), (1, 3, 0, 0, 0));
    // Mixed routes: sentence 2 of another route drops the pending one.
    b.push_bytes(T0, rte(2, 1, "R4", &["W4", "W3"]).as_bytes());
    b.push_bytes(T0, rte(2, 2, "R5", &["W2", "W1"]).as_bytes());
    assert_eq!(counted(&b), (1, 4, 0, 0, 0));
    // The same route id, but a different sentence count or mode.
    b.push_bytes(T0, rte(2, 1, "R4", &["W4", "W3"]).as_bytes());
    b.push_bytes(T0, rte(3, 2, "R4", &["W2", "W1"]).as_bytes());
    b.push_bytes(T0, rte(2, 1, "R4", &["W4", "W3"]).as_bytes());
    b.push_bytes(T0, sentence('$', "GPRTE,2,2,w,R4,W2,W1").as_bytes());
    assert_eq!(counted(&b), (1, 6, 0, 0, 0));
    // A route whose next sentence comes too late: timed out, then an orphan.
    b.push_bytes(T0, rte(2, 1, "R6", &["W4", "W3"]).as_bytes());
    b.push_bytes(
        T0 + 6_000_000_000,
        rte(2, 2, "R6", &["W2", "W1"]).as_bytes(),
    );
    assert_eq!(counted(&b), (1, 8, 0, 0, 0));
    assert_same_mission(&b, &before, "mixed and late sentences");

    // 20 waypoints (all known) in three sentences: one more than 16 + the goal is refused.
    let ids: Vec<String> = (0..20).map(|i| format!("P{i:02}")).collect();
    for (i, id) in ids.iter().enumerate() {
        let d = i as f64 * 0.05 / 60.0;
        b.push_bytes(T0, wpl(id, PLAN[0].1 + d, PLAN[0].2 + d).as_bytes());
    }
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    let send = |b: &mut NmeaBridge, ids: &[&str]| {
        let parts: Vec<&[&str]> = ids.chunks(7).collect();
        for (k, p) in parts.iter().enumerate() {
            b.push_bytes(T0, rte(parts.len(), k + 1, "LONG", p).as_bytes());
        }
    };
    send(&mut b, &ids);
    assert_eq!(counted(&b), (1, 8, 1, 0, 0));
    assert_same_mission(&b, &before, "20 waypoints");

    // A waypoint 111 km north: outside the frames' envelope.
    b.push_bytes(T0, wpl("FAR", PLAN[0].1 + 1.0, PLAN[0].2).as_bytes());
    b.push_bytes(T0, rte(1, 1, "R7", &["W1", "FAR"]).as_bytes());
    assert_eq!(counted(&b), (1, 8, 1, 1, 0));
    assert_same_mission(&b, &before, "out of the envelope");

    // Malformed fields: coordinate, hemisphere, identifier length, count, number, mode,
    // empty waypoint identifier, no waypoints.
    for body in [
        "GPWPL,37x8.4000,N,12222.7000,W,W1",
        "GPWPL,3748.4000,X,12222.7000,W,W1",
        "GPWPL,3748.4000,N,12222.7000,W,",
        "GPWPL,3748.4000,N,12222.7000,W,ABCDEFGHIJKLMNOPQ",
        "GPRTE,0,1,c,R1,W1",
        "GPRTE,2,3,c,R1,W1",
        "GPRTE,1,1,x,R1,W1",
        "GPRTE,1,1,c,R1,W1,,W2",
        "GPRTE,1,1,c,R1",
        "GPRTE,1,1,c,R1,",
        "GPRTE,1,x,c,R1,W1",
    ] {
        assert_eq!(
            b.push_line(T0, sentence('$', body).as_bytes()),
            Err(Rejection::UnparsableField),
            "{body}"
        );
    }
    assert_eq!(counted(&b), (1, 8, 1, 1, 11));
    assert!(
        near(b.waypoint("W1"), PLAN[0]),
        "a bad WPL leaves W1 as it was"
    );
    assert_same_mission(&b, &before, "malformed fields");
    let c = b.counters();
    assert_eq!((c.routes_accepted, c.routes_unchanged), (1, 0));

    // The longest route accepted: 17 waypoints, 16 of them before the goal.
    send(&mut b, &ids[..MAX_WAYPOINTS + 1]);
    let m = b.mission(T0);
    assert_eq!(
        (m.issue, m.route_len),
        (before.issue + 1, MAX_WAYPOINTS as u32)
    );
    assert!(m.validate().is_ok());
    let (gx, gy) = SF_ORIGIN.to_local(PLAN[0].1 + 0.8 / 60.0, PLAN[0].2 + 0.8 / 60.0);
    assert!((f64::from(m.goal_x) - gx).abs() < 0.5 && (f64::from(m.goal_y) - gy).abs() < 0.5);
}

#[test]
fn waypoint_table_is_bounded_and_evicts_the_oldest() {
    let mut b = NmeaBridge::new(config());
    for i in 0..64 {
        b.push_bytes(T0, wpl(&format!("Q{i}"), PLAN[0].1, PLAN[0].2).as_bytes());
    }
    // A re-sent identifier moves its waypoint in place and counts as the newest.
    b.push_bytes(T0, wpl("Q0", PLAN[1].1, PLAN[1].2).as_bytes());
    assert_eq!(
        (b.waypoint_count(), b.counters().waypoints_evicted),
        (64, 0)
    );
    assert!(near(b.waypoint("Q0"), PLAN[1]));
    b.push_bytes(T0, wpl("NEW", PLAN[2].1, PLAN[2].2).as_bytes());
    assert_eq!(
        (b.waypoint_count(), b.counters().waypoints_evicted),
        (64, 1)
    );
    assert!(b.waypoint("Q1").is_none(), "the oldest goes");
    assert!(b.waypoint("Q0").is_some() && b.waypoint("NEW").is_some());
    assert_eq!(b.counters().sentences_ok, 66);
}

// ---------------------------------------------------------------------------------------
// The command side.

fn split_checked(s: &str) -> Vec<String> {
    let line = s.strip_suffix("\r\n").expect("CR LF");
    let (body, cs) = line[1..].split_once('*').expect("checksum");
    assert_eq!(cs, format!("{:02X}", checksum(body.as_bytes())));
    assert!(parse_line(line.as_bytes(), true) != Err(Rejection::BadChecksum));
    body.split(',').map(str::to_string).collect()
}

fn cmd(yaw_rate: f32, surge: f32) -> Command {
    Command {
        vessel_id: 7,
        seq: 42,
        yaw_rate,
        surge_speed: surge,
        ..Command::default()
    }
}

#[test]
fn htc_heading_to_steer_and_rate() {
    let cfg = AutopilotConfig::default();
    let mut out = String::new();
    // Heading east, starboard turn at 0.1 rad/s for 2 s: 90 + 11.46 deg.
    encode_htc(&cmd(-0.1, 1.5), 0.0, &cfg, &mut out).unwrap();
    let f = split_checked(&out);
    assert_eq!(f.len(), 14);
    assert_eq!(f[0], "INHTC");
    assert_eq!(
        (f[1].as_str(), f[4].as_str(), f[5].as_str(), f[13].as_str()),
        ("V", "H", "T", "T")
    );
    assert_eq!(f[9], "343.8", "0.1 rad/s = 343.8 deg/min");
    assert_eq!(f[10], "101.5");
    // Heading north, port turn across 000: 360 - 11.46.
    out.clear();
    encode_htc(&cmd(0.1, 1.5), FRAC_PI_2, &cfg, &mut out).unwrap();
    let f = split_checked(&out);
    assert_eq!((f[9].as_str(), f[10].as_str()), ("343.8", "348.5"));
    // Hold heading: no rate commanded, heading-to-steer = present heading (west = 270).
    out.clear();
    encode_htc(&cmd(0.0, 1.0), PI, &cfg, &mut out).unwrap();
    let f = split_checked(&out);
    assert_eq!(
        (f[5].as_str(), f[9].as_str(), f[10].as_str()),
        ("N", "", "270.0")
    );
    // Offset limit: 5 rad/s for 2 s is clamped to 90 deg to starboard.
    out.clear();
    encode_htc(&cmd(-5.0, 1.0), FRAC_PI_2, &cfg, &mut out).unwrap();
    assert_eq!(split_checked(&out)[10], "90.0");
}

#[test]
fn command_sentences_and_rejections() {
    let cfg = AutopilotConfig {
        talker: *b"EC",
        ..AutopilotConfig::default()
    };
    let mut out = String::new();
    let c = Command {
        mode: Mode::ShieldOverride,
        ..cmd(-0.25, 2.0)
    };
    encode_command(&c, 0.3, &cfg, &mut out).unwrap();
    let lines: Vec<&str> = out.split_inclusive("\r\n").collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(split_checked(lines[0])[0], "ECHTC");
    assert_eq!(
        split_checked(lines[1]),
        vec!["PPPLC", "-0.2500", "2.000", "S", "42"]
    );
    // The setpoint is a proprietary sentence: the bridge counts it as unknown, not malformed.
    assert_eq!(
        parse_line(lines[1].trim_end().as_bytes(), true),
        Err(Rejection::UnknownSentence)
    );

    out.clear();
    assert!(matches!(
        encode_command(&cmd(f32::NAN, 1.0), 0.0, &cfg, &mut out),
        Err(EncodeError::InvalidCommand(_))
    ));
    assert_eq!(
        encode_command(&cmd(0.1, 1.0), f32::INFINITY, &cfg, &mut out),
        Err(EncodeError::NonFiniteHeading)
    );
    let bad = AutopilotConfig {
        talker: *b"i1",
        ..cfg
    };
    assert_eq!(
        encode_htc(&cmd(0.1, 1.0), 0.0, &bad, &mut out),
        Err(EncodeError::BadTalker)
    );
    assert!(encode_setpoint(&cmd(0.0, 99.0), &mut out).is_err());
    assert!(out.is_empty(), "nothing written on error");

    // Without the setpoint sentence only HTC is written.
    let only = AutopilotConfig {
        setpoint_sentence: false,
        ..cfg
    };
    encode_command(&cmd(0.0, 1.0), 0.0, &only, &mut out).unwrap();
    assert_eq!(out.matches("\r\n").count(), 1);
}
