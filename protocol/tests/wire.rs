//! Wire-format tests at the crate boundary: round trips over many random messages of
//! every kind, every truncation, every single-bit flip, and random garbage.

use portpilot_protocol::messages::{
    AisReport, BOUNDARY_DIRS, BOUNDARY_MAX_RANGE_M, MAX_ABS_POSITION_M, MAX_ABS_SURGE_DEMAND,
    MAX_ABS_YAW_RATE, MAX_AIS_REPORTS, MAX_PLOTS, MAX_WAYPOINTS, OwnState, RADAR_MAX_RANGE_M,
    RADAR_SECTORS, RadarPlot, RadarScan, Waypoint,
};
use portpilot_protocol::wire::{self, HEADER_LEN, Kind, WireError, WireMessage};
use portpilot_protocol::{Command, Mission, Mode, Reasons, SensorFrame, Status};
use proptest::prelude::*;

const CASES: u32 = 100_000;

fn own() -> impl Strategy<Value = OwnState> {
    (
        -5000.0f32..5000.0,
        -5000.0f32..5000.0,
        -core::f32::consts::PI..core::f32::consts::PI,
        -3.0f32..3.0,
        -1.0f32..1.0,
        -1.0f32..1.0,
    )
        .prop_map(|(x, y, psi, u, v, r)| OwnState { x, y, psi, u, v, r })
}

fn plot() -> impl Strategy<Value = RadarPlot> {
    (
        0.0f32..=RADAR_MAX_RANGE_M,
        0.0f32..core::f32::consts::TAU,
        any::<bool>(),
    )
        .prop_map(|(range_m, bearing, valid)| {
            if valid {
                RadarPlot {
                    range_m,
                    bearing,
                    valid,
                }
            } else {
                RadarPlot::default()
            }
        })
}

fn ais() -> impl Strategy<Value = AisReport> {
    (
        1u32..1_000_000_000,
        (-5000.0f32..5000.0, -5000.0f32..5000.0),
        -core::f32::consts::PI..core::f32::consts::PI,
        0.0f32..10.0,
        0.0f32..30.0,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(mmsi, (x, y), cog, sog, age_s, class_b, valid)| {
            if valid {
                AisReport {
                    mmsi,
                    x,
                    y,
                    cog,
                    sog,
                    age_s,
                    class_b,
                    valid,
                }
            } else {
                AisReport::default()
            }
        })
}

fn sensor_frame() -> impl Strategy<Value = SensorFrame> {
    (
        (any::<u32>(), any::<u64>(), any::<u64>()),
        own(),
        (-5000.0f32..5000.0, -5000.0f32..5000.0),
        prop::array::uniform32(0.0f32..=RADAR_MAX_RANGE_M),
        prop::array::uniform4(0.0f32..=RADAR_MAX_RANGE_M),
        (
            0.0f32..core::f32::consts::TAU,
            0.0f32..=core::f32::consts::TAU,
        ),
        prop::array::uniform32(plot()),
        prop::array::uniform8(ais()),
        prop::array::uniform8(0.0f32..=BOUNDARY_MAX_RANGE_M),
    )
        .prop_map(
            |(
                (vessel_id, seq, stamp_ns),
                own,
                (goal_x, goal_y),
                r32,
                r4,
                (start, width),
                plots,
                ais,
                boundary,
            )| {
                let mut radar = [0.0; RADAR_SECTORS];
                for (slot, v) in radar.iter_mut().zip(r32.iter().chain(r4.iter())) {
                    *slot = *v;
                }
                SensorFrame {
                    vessel_id,
                    seq,
                    stamp_ns,
                    mission: (seq >> 40) as u32 ^ vessel_id.rotate_left(7),
                    own,
                    goal_x,
                    goal_y,
                    radar,
                    scan: RadarScan { start, width },
                    plots,
                    ais,
                    boundary,
                }
            },
        )
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Autonomous),
        Just(Mode::ShieldOverride),
        Just(Mode::Failsafe)
    ]
}

fn command() -> impl Strategy<Value = Command> {
    (
        any::<u32>(),
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        -MAX_ABS_YAW_RATE..=MAX_ABS_YAW_RATE,
        -MAX_ABS_SURGE_DEMAND..=MAX_ABS_SURGE_DEMAND,
        mode(),
        any::<u32>(),
    )
        .prop_map(
            |(vessel_id, seq, stamp_ns, sensor_seq, yaw_rate, surge_speed, mode, r)| Command {
                vessel_id,
                seq,
                stamp_ns,
                sensor_seq,
                yaw_rate,
                surge_speed,
                mode,
                reasons: Reasons(r & Reasons::ALL.0),
            },
        )
}

fn status() -> impl Strategy<Value = Status> {
    (
        (
            any::<u32>(),
            any::<u64>(),
            any::<u64>(),
            mode(),
            any::<u32>(),
            any::<u32>(),
        ),
        prop::array::uniform18(any::<u64>()),
    )
        .prop_map(|((vessel_id, seq, stamp_ns, mode, last, max), c)| Status {
            vessel_id,
            seq,
            stamp_ns,
            mode,
            last_tick_ns: last,
            max_tick_ns: max,
            ticks: c[0],
            overruns: c[1],
            frames_ok: c[2],
            frames_crc: c[3],
            frames_malformed: c[4],
            frames_invalid: c[5],
            frames_out_of_order: c[6],
            frames_missed: c[7],
            stale_events: c[8],
            stuck_events: c[9],
            policy_non_finite: c[10],
            shield_overrides: c[11],
            failsafe_ticks: c[12],
            contacts_rejected: c[13],
            tracker_overflow: c[14],
            missions_accepted: c[15],
            missions_refused: c[16],
            frames_foreign_mission: c[17],
        })
}

fn mission() -> impl Strategy<Value = Mission> {
    let p = MAX_ABS_POSITION_M;
    (
        (any::<u32>(), any::<u64>(), any::<u64>(), any::<u32>()),
        (-p..=p, -p..=p),
        0..=MAX_WAYPOINTS,
        prop::array::uniform16((-p..=p, -p..=p)),
    )
        .prop_map(|((vessel_id, issue, stamp_ns, number), (gx, gy), n, pts)| {
            let mut m = Mission {
                vessel_id,
                issue,
                stamp_ns,
                ..Mission::direct(vessel_id, issue, number, gx, gy)
            };
            m.route_len = n as u32;
            for (w, (x, y)) in m.route.iter_mut().zip(pts).take(n) {
                *w = Waypoint { x, y };
            }
            m
        })
}

fn round_trip<M: WireMessage + PartialEq + core::fmt::Debug>(m: &M) -> Result<(), TestCaseError> {
    let mut buf = [0u8; 1024];
    let n = m
        .encode(&mut buf)
        .map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert_eq!(n, M::WIRE_LEN);
    let back = M::decode(&buf[..n]).map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert_eq!(&back, m);
    // Decoding into an existing value gives the same.
    let mut into = M::decode(&buf[..n]).unwrap();
    into.decode_from(&buf[..n]).unwrap();
    prop_assert_eq!(&into, m);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn sensor_frames_round_trip(f in sensor_frame()) {
        round_trip(&f)?;
    }

    #[test]
    fn commands_round_trip(c in command()) {
        round_trip(&c)?;
    }

    #[test]
    fn statuses_round_trip(s in status()) {
        round_trip(&s)?;
    }

    #[test]
    fn missions_round_trip(m in mission()) {
        round_trip(&m)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random garbage of any length, with or without a valid magic, never panics and is
    /// never accepted as a message.
    #[test]
    fn garbage_never_panics(mut bytes in prop::collection::vec(any::<u8>(), 0..600), magic in any::<bool>()) {
        if magic && bytes.len() >= 4 {
            bytes[..4].copy_from_slice(&wire::MAGIC);
        }
        prop_assert!(SensorFrame::decode(&bytes).is_err());
        prop_assert!(Command::decode(&bytes).is_err());
        prop_assert!(Status::decode(&bytes).is_err());
        prop_assert!(Mission::decode(&bytes).is_err());
        let _ = wire::peek_header(&bytes);
    }
}

fn sample_frame() -> SensorFrame {
    let mut f = SensorFrame {
        vessel_id: 3,
        seq: 42,
        stamp_ns: 21_000_000_000,
        own: OwnState {
            x: 12.5,
            y: -30.0,
            psi: 1.0,
            u: 2.0,
            v: 0.1,
            r: -0.05,
        },
        goal_x: 300.0,
        goal_y: 250.0,
        ..SensorFrame::default()
    };
    f.radar[4] = 80.0;
    f.scan = RadarScan {
        start: 1.0,
        width: 1.25,
    };
    f.plots[0] = RadarPlot {
        range_m: 41.2,
        bearing: 1.3,
        valid: true,
    };
    f.ais[MAX_AIS_REPORTS - 1] = AisReport {
        mmsi: 244_000_003,
        x: 52.0,
        y: -20.0,
        cog: 3.0,
        sog: 1.5,
        age_s: 0.8,
        class_b: true,
        valid: true,
    };
    f
}

fn encoded<M: WireMessage>(m: &M) -> Vec<u8> {
    let mut buf = vec![0u8; M::WIRE_LEN];
    m.encode(&mut buf).unwrap();
    buf
}

/// A decoder of one message kind, reporting only the outcome.
type Decode = fn(&[u8]) -> Result<(), WireError>;

fn all_kinds() -> Vec<(Vec<u8>, Decode)> {
    let cmd = Command {
        vessel_id: 3,
        seq: 7,
        stamp_ns: 9,
        sensor_seq: 42,
        yaw_rate: -0.2,
        surge_speed: 1.5,
        mode: Mode::ShieldOverride,
        reasons: Reasons::SHIELD_VESSEL,
    };
    let st = Status {
        vessel_id: 3,
        ticks: 100,
        frames_crc: 2,
        ..Status::default()
    };
    vec![
        (encoded(&sample_frame()), |b| {
            SensorFrame::decode(b).map(|_| ())
        }),
        (encoded(&cmd), |b| Command::decode(b).map(|_| ())),
        (encoded(&st), |b| Status::decode(b).map(|_| ())),
        (encoded(&sample_mission()), |b| {
            Mission::decode(b).map(|_| ())
        }),
    ]
}

fn sample_mission() -> Mission {
    let mut m = Mission::direct(3, 5, 17, 300.0, 250.0);
    m.stamp_ns = 9_000_000_000;
    m.route_len = 2;
    m.route[0] = Waypoint { x: 50.0, y: 20.0 };
    m.route[1] = Waypoint { x: 180.0, y: 90.0 };
    m
}

#[test]
fn mission_rejections_name_the_field() {
    let mut buf = vec![0u8; Mission::WIRE_LEN];
    let refused = |m: &Mission| {
        let mut buf = vec![0u8; Mission::WIRE_LEN];
        let enc = m.encode(&mut buf).map(|_| ());
        m.encode_unvalidated(&mut buf).unwrap();
        let dec = Mission::decode(&buf).map(|_| ());
        assert_eq!(enc, dec, "the encoder refuses what the decoder does");
        dec.unwrap_err()
    };
    let good = sample_mission();
    assert_eq!(Mission::decode(&encoded(&good)), Ok(good));
    assert_eq!(good.waypoints().len(), 2);

    let mut m = good;
    m.route_len = MAX_WAYPOINTS as u32 + 1;
    assert_eq!(refused(&m), WireError::OutOfRange("route_len"));
    m.route_len = u32::MAX;
    assert_eq!(refused(&m), WireError::OutOfRange("route_len"));
    assert!(
        m.waypoints().len() <= MAX_WAYPOINTS,
        "never reads past the route"
    );

    let mut m = good;
    m.goal_x = f32::NAN;
    assert_eq!(refused(&m), WireError::NonFinite("goal_x"));
    let mut m = good;
    m.goal_y = -MAX_ABS_POSITION_M * 1.01;
    assert_eq!(refused(&m), WireError::OutOfRange("goal_y"));

    let mut m = good;
    m.route[1].x = f32::INFINITY;
    assert_eq!(refused(&m), WireError::NonFinite("route.x"));
    let mut m = good;
    m.route[0].y = MAX_ABS_POSITION_M * 2.0;
    assert_eq!(refused(&m), WireError::OutOfRange("route.y"));
    // A slot past the route's length must be zero: one message, one encoding.
    let mut m = good;
    m.route[2].x = 1.0;
    assert_eq!(refused(&m), WireError::OutOfRange("route.unused"));
    let mut m = good;
    m.route[MAX_WAYPOINTS - 1].y = f32::NAN;
    assert_eq!(refused(&m), WireError::OutOfRange("route.unused"));

    // A full route is accepted.
    let mut m = good;
    m.route_len = MAX_WAYPOINTS as u32;
    for (i, w) in m.route.iter_mut().enumerate() {
        *w = Waypoint {
            x: i as f32 * 10.0,
            y: -(i as f32),
        };
    }
    m.encode(&mut buf).unwrap();
    assert_eq!(Mission::decode(&buf), Ok(m));

    // Another kind at the mission's length is not a mission, nor a mission another kind.
    let mut b = encoded(&good);
    b[5] = Kind::SensorFrame as u8;
    reseal(&mut b);
    assert_eq!(
        Mission::decode(&b),
        Err(WireError::WrongKind {
            expected: Kind::Mission as u8,
            got: 1
        })
    );
    assert!(matches!(
        SensorFrame::decode(&encoded(&good)),
        Err(WireError::ShortBuffer { .. })
    ));
    assert!(matches!(
        Mission::decode(&encoded(&sample_frame())),
        Err(WireError::TrailingBytes { .. })
    ));
    // Another build's mission layout (here: 8 waypoints) is a schema mismatch.
    let mut b = encoded(&good);
    b.truncate(Mission::WIRE_LEN - 8 * 8);
    b[8..12].copy_from_slice(&0x1234_5678u32.to_le_bytes());
    reseal(&mut b);
    assert!(matches!(
        Mission::decode(&b),
        Err(WireError::SchemaMismatch {
            got: 0x1234_5678,
            ..
        })
    ));
}

#[test]
fn a_status_of_the_earlier_layout_is_a_schema_mismatch() {
    // 15 counters, 136 bytes of body, under its own schema hash: refused as a peer
    // with another layout, not as a truncated message.
    let mut b = encoded(&Status::default());
    b.truncate(32 + 136 + 4);
    b[8..12].copy_from_slice(&0x0bad_0015u32.to_le_bytes());
    reseal(&mut b);
    assert_eq!(
        Status::decode(&b),
        Err(WireError::SchemaMismatch {
            expected: Status::SCHEMA_HASH,
            got: 0x0bad_0015
        })
    );
}

#[test]
fn every_truncation_is_a_short_buffer() {
    for (bytes, decode) in all_kinds() {
        for n in 0..bytes.len() {
            assert_eq!(
                decode(&bytes[..n]),
                Err(WireError::ShortBuffer {
                    needed: bytes.len(),
                    got: n
                }),
                "length {n}"
            );
        }
        assert_eq!(decode(&bytes), Ok(()));
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(
            decode(&longer),
            Err(WireError::TrailingBytes { .. })
        ));
    }
}

#[test]
fn every_single_bit_flip_is_rejected_with_the_right_error() {
    for (bytes, decode) in all_kinds() {
        for bit in 0..bytes.len() * 8 {
            let mut b = bytes.clone();
            b[bit / 8] ^= 1 << (bit % 8);
            let err = decode(&b).expect_err("flip accepted");
            if bit < 32 {
                assert_eq!(err, WireError::BadMagic, "bit {bit}");
            } else {
                assert!(
                    matches!(err, WireError::CrcMismatch { .. }),
                    "bit {bit}: {err:?}"
                );
            }
        }
    }
}

/// Re-seals a modified buffer with a valid CRC, as a peer with another build would send.
fn reseal(b: &mut [u8]) {
    let n = b.len() - 4;
    let crc = portpilot_protocol::crc32c::crc32c(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn header_rejections_name_their_reason() {
    let good = encoded(&sample_frame());

    let mut b = good.clone();
    b[4] = 3;
    reseal(&mut b);
    assert_eq!(SensorFrame::decode(&b), Err(WireError::UnknownVersion(3)));

    // A version-1 frame (tracks, 440 bytes) is refused for its version, not misread
    // and not reported as a short buffer.
    let mut old = good[..440].to_vec();
    old[4] = 1;
    reseal(&mut old);
    let e = SensorFrame::decode(&old).unwrap_err();
    assert_eq!(e, WireError::UnknownVersion(1));
    assert_eq!(
        e.to_string(),
        "unknown wire version 1 (this build speaks 2)"
    );

    // A command is not a sensor frame, even at the right length and CRC.
    let cmd = encoded(&Command::default());
    assert_eq!(Command::decode(&cmd).map(|_| ()), Ok(()),);
    let mut b = good.clone();
    b[5] = Kind::Command as u8;
    reseal(&mut b);
    assert_eq!(
        SensorFrame::decode(&b),
        Err(WireError::WrongKind {
            expected: 1,
            got: 2
        })
    );

    let mut b = good.clone();
    b[8] ^= 0x55;
    reseal(&mut b);
    assert!(matches!(
        SensorFrame::decode(&b),
        Err(WireError::SchemaMismatch { .. })
    ));

    let mut b = good.clone();
    b[6] = 1;
    reseal(&mut b);
    assert_eq!(
        SensorFrame::decode(&b),
        Err(WireError::OutOfRange("header.reserved"))
    );
}

#[test]
fn field_rejections_name_the_field() {
    let mut f = sample_frame();
    f.own.u = f32::NAN;
    let mut buf = vec![0u8; SensorFrame::WIRE_LEN];
    assert_eq!(
        f.encode(&mut buf),
        Err(WireError::NonFinite("own.u")),
        "encoder refuses too"
    );
    f.encode_unvalidated(&mut buf).unwrap();
    assert_eq!(
        SensorFrame::decode(&buf),
        Err(WireError::NonFinite("own.u"))
    );

    let mut f = sample_frame();
    f.radar[7] = RADAR_MAX_RANGE_M + 1.0;
    f.encode_unvalidated(&mut buf).unwrap();
    assert_eq!(
        SensorFrame::decode(&buf),
        Err(WireError::OutOfRange("radar"))
    );

    let mut f = sample_frame();
    f.scan.width = 7.0;
    f.encode_unvalidated(&mut buf).unwrap();
    assert_eq!(
        SensorFrame::decode(&buf),
        Err(WireError::OutOfRange("scan.width"))
    );

    // A contact's fields are the tracker's to judge, one contact at a time: a NaN plot
    // or an out-of-range AIS report decodes (and is counted and dropped onboard).
    let mut f = sample_frame();
    f.plots[MAX_PLOTS - 1] = RadarPlot {
        range_m: f32::NAN,
        bearing: 9.0,
        valid: true,
    };
    f.ais[0].sog = -4.0;
    f.ais[0].valid = true;
    f.encode(&mut buf).unwrap();
    assert_eq!(
        SensorFrame::decode(&buf).map(|d| d.plots[MAX_PLOTS - 1].valid),
        Ok(true)
    );

    let mut f = sample_frame();
    f.boundary[BOUNDARY_DIRS - 1] = f32::INFINITY;
    f.encode_unvalidated(&mut buf).unwrap();
    assert_eq!(
        SensorFrame::decode(&buf),
        Err(WireError::NonFinite("boundary"))
    );

    // A plot flag other than 0/1, an AIS flag above 3.
    let good = encoded(&sample_frame());
    let mut b = good.clone();
    let plots0 = HEADER_LEN + 4 * (1 + 8 + RADAR_SECTORS + 2);
    b[plots0 + 8] = 2;
    reseal(&mut b);
    assert_eq!(
        SensorFrame::decode(&b),
        Err(WireError::OutOfRange("plot.flags"))
    );
    let mut b = good.clone();
    let ais0 = plots0 + 12 * MAX_PLOTS;
    b[ais0 + 24] = 4;
    reseal(&mut b);
    assert_eq!(
        SensorFrame::decode(&b),
        Err(WireError::OutOfRange("ais.flags"))
    );

    // Command: unknown mode byte, undefined reason bit, yaw rate out of range.
    let c = Command {
        yaw_rate: 0.1,
        surge_speed: 1.0,
        ..Command::default()
    };
    let good = encoded(&c);
    let mut b = good.clone();
    b[HEADER_LEN + 16] = 9;
    reseal(&mut b);
    assert_eq!(Command::decode(&b), Err(WireError::OutOfRange("mode")));
    let mut b = good.clone();
    b[HEADER_LEN + 23] = 0x80;
    reseal(&mut b);
    assert_eq!(Command::decode(&b), Err(WireError::OutOfRange("reasons")));
    let c = Command {
        yaw_rate: 50.0,
        ..Command::default()
    };
    let mut buf = vec![0u8; Command::WIRE_LEN];
    assert_eq!(c.encode(&mut buf), Err(WireError::OutOfRange("yaw_rate")));
}

#[test]
fn encode_refuses_a_short_output_buffer() {
    let mut small = [0u8; 10];
    assert_eq!(
        sample_frame().encode(&mut small),
        Err(WireError::ShortBuffer {
            needed: SensorFrame::WIRE_LEN,
            got: 10
        })
    );
}

#[test]
fn sizes_and_header_are_as_documented() {
    assert_eq!(SensorFrame::WIRE_LEN, 32 + 828 + 4);
    assert_eq!(Command::WIRE_LEN, 32 + 24 + 4);
    assert_eq!(Status::WIRE_LEN, 32 + 160 + 4);
    assert_eq!(Mission::WIRE_LEN, 32 + 144 + 4);
    let m = encoded(&sample_mission());
    let h = wire::peek_header(&m).unwrap();
    assert_eq!(
        (h.kind, h.vessel_id, h.seq, h.stamp_ns),
        (4, 3, 5, 9_000_000_000),
        "the header's sequence number is the issue"
    );
    let b = encoded(&sample_frame());
    assert_eq!(&b[..4], b"PPLT");
    let h = wire::peek_header(&b).unwrap();
    assert_eq!(
        (h.version, h.kind, h.vessel_id, h.seq, h.stamp_ns),
        (2, 1, 3, 42, 21_000_000_000)
    );
    assert_eq!(h.schema, SensorFrame::SCHEMA_HASH);
    assert_ne!(SensorFrame::SCHEMA_HASH, Command::SCHEMA_HASH);
}
