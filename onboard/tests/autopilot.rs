//! The autopilot tick end to end: start-up, wire decoding paths, hold, failsafe and
//! recovery (with the LSTM reset), the shield in the loop, command and status fields,
//! and determinism (record A == record B == replay of A).

mod common;

use common::{
    boxed_in, clutter, config, constant_policy, head_on, mission, open_water, pilot, pilot_with,
    quay_ahead, small_policy, trigger_policy,
};
use portpilot_onboard::autopilot::{
    Autopilot, AutopilotConfig, FrameInput, MissionOutcome, MissionRefusal,
};
use portpilot_protocol::messages::SensorFrame;
use portpilot_protocol::{
    Command, Mission, Mode, Reasons, TICK_PERIOD_NS, Waypoint, WireError, WireMessage,
};

const T: u64 = TICK_PERIOD_NS;

fn bytes(f: &SensorFrame) -> Vec<u8> {
    let mut b = vec![0u8; SensorFrame::WIRE_LEN];
    f.encode(&mut b).unwrap();
    b
}

fn straight_pilot() -> Autopilot {
    // Mean [0, 0.6]: yaw 0, surge 0.5 * 1.6 * 2.5 = 2 m/s.
    pilot(&constant_policy(0.0, 0.6))
}

/// Ticks `n` open-water frames (seq `seq..`, ticks `tick..`) and returns the last command.
fn feed_open(ap: &mut Autopilot, tick: u64, seq: u64, n: u64) -> Command {
    let mut c = Command::default();
    for k in 0..n {
        c = ap.tick(
            (tick + k) * T,
            FrameInput::Bytes(&bytes(&open_water(seq + k, 2.0))),
        );
    }
    c
}

#[test]
fn starts_in_failsafe_and_goes_autonomous_on_the_first_frame() {
    let mut ap = straight_pilot();
    let c = ap.tick(0, FrameInput::Nothing);
    assert_eq!(c.mode, Mode::Failsafe);
    assert_eq!(c.reasons, Reasons::STALE_SENSORS);
    assert_eq!((c.yaw_rate, c.surge_speed), (0.0, 0.0));
    assert_eq!((c.seq, c.sensor_seq, c.vessel_id), (1, 0, 1));
    for k in 1..=4 {
        let c = ap.tick(k * T, FrameInput::Bytes(&bytes(&open_water(k, 2.0))));
        assert_eq!(c.mode, Mode::Autonomous, "tick {k}");
        assert_eq!(c.reasons, Reasons::NONE);
        assert!(
            (c.yaw_rate - 0.0).abs() < 1e-6 && (c.surge_speed - 2.0).abs() < 1e-5,
            "{c:?}"
        );
        assert_eq!((c.seq, c.stamp_ns, c.sensor_seq), (k + 1, k * T, k));
        assert!(c.validate().is_ok());
    }
    let s = ap.status();
    assert_eq!((s.ticks, s.frames_ok, s.failsafe_ticks), (5, 4, 1));
    assert_eq!(s.mode, Mode::Autonomous);
}

#[test]
fn a_new_mission_restarts_the_policy_without_a_failsafe() {
    let p = small_policy(9);
    let frames: Vec<SensorFrame> = (1..=12)
        .map(|s| {
            let mut f = open_water(s, 1.0 + 0.05 * s as f32);
            f.own.r = 0.02 * (s % 5) as f32;
            f
        })
        .collect();
    let mut a = pilot(&p);
    for (k, f) in frames.iter().take(8).enumerate() {
        a.tick_frame(k as u64 * T, f);
    }
    // The next voyage restarts seq and stamp at 1 under mission 1, ordered by message.
    let mut next = frames[8];
    next.seq = 1;
    next.stamp_ns = 0;
    next.mission = 1;
    assert_eq!(a.set_mission(&mission(1, 2)), MissionOutcome::Started);
    assert_eq!(a.mission().map(|m| (m.mission, m.issue)), Some((1, 2)));
    let c = a.tick_frame(8 * T, &next);
    assert_eq!((c.mode, c.reasons), (Mode::Autonomous, Reasons::NONE));
    let mut b = Autopilot::from_policy(&p, config()).unwrap();
    assert_eq!(b.set_mission(&mission(1, 1)), MissionOutcome::Started);
    let fresh = b.tick_frame(0, &next);
    assert_eq!(
        (c.yaw_rate.to_bits(), c.surge_speed.to_bits()),
        (fresh.yaw_rate.to_bits(), fresh.surge_speed.to_bits()),
        "the new voyage starts from a zero state"
    );
    assert_eq!(a.network().hidden_state(), b.network().hidden_state());
    let s = a.status();
    assert_eq!(
        (s.frames_out_of_order, s.frames_missed, s.failsafe_ticks),
        (0, 0, 0)
    );
    assert_eq!((s.missions_accepted, s.missions_refused), (2, 0));
}

/// Issue 19, item 2, end to end: a frame replayed from another voyage, interleaved with
/// the live stream, used to read as a new mission, and with it every live frame after
/// it as fresh again (the policy reset each time). Now it is dropped and counted, the
/// policy runs on from its memory, and a frozen live source is still found stuck.
#[test]
fn replayed_frames_of_another_mission_do_not_reset_the_freshness_checks() {
    let p = small_policy(9);
    let live: Vec<SensorFrame> = (1..=10)
        .map(|s| {
            let mut f = open_water(s, 1.0 + 0.05 * s as f32);
            f.own.r = 0.02 * (s % 5) as f32;
            f
        })
        .collect();
    let mut replayed = open_water(500, 1.5);
    replayed.mission = 7;
    replayed.stamp_ns = 123 * T;

    // Reference: the live stream alone.
    let mut clean = pilot(&p);
    let want: Vec<Command> = live
        .iter()
        .map(|f| clean.tick_on_arrival(&bytes(f)))
        .collect();

    let mut ap = pilot(&p);
    let mut got = Vec::new();
    for f in &live {
        got.push(ap.tick_on_arrival(&bytes(f)));
        let c = ap.tick_on_arrival(&bytes(&replayed));
        assert_eq!(c.sensor_seq, f.seq, "the replayed frame is not run");
    }
    let s = ap.status();
    assert_eq!(s.frames_foreign_mission, 10);
    assert_eq!((s.frames_ok, s.failsafe_ticks, s.stuck_events), (10, 0, 0));
    assert_eq!(
        ap.mission().map(|m| m.mission),
        Some(0),
        "no frame changes it"
    );
    // The live commands are those of the live stream alone: the policy kept its memory.
    let demands = |cs: &[Command]| -> Vec<(u32, u32)> {
        cs.iter()
            .map(|c| (c.yaw_rate.to_bits(), c.surge_speed.to_bits()))
            .collect()
    };
    assert_eq!(demands(&got), demands(&want));
    assert_eq!(ap.network().hidden_state(), clean.network().hidden_state());

    // The live source freezes; the replayed frame keeps arriving in between: stuck.
    let frozen = bytes(&live[9]);
    let mut last = Command::default();
    for _ in 0..3 {
        ap.tick_on_arrival(&frozen);
        last = ap.tick_on_arrival(&bytes(&replayed));
    }
    assert_eq!(last.mode, Mode::Failsafe);
    assert!(
        last.reasons.contains(Reasons::SEQ_STUCK),
        "{:?}",
        last.reasons
    );
    assert_eq!(ap.status().stuck_events, 1);

    // And on the deadline schedule: a restarted live stream is still backwards.
    let mut ap = pilot(&p);
    for (k, f) in live.iter().enumerate() {
        ap.tick(2 * k as u64 * T, FrameInput::Bytes(&bytes(f)));
        ap.tick((2 * k as u64 + 1) * T, FrameInput::Bytes(&bytes(&replayed)));
    }
    let c = ap.tick(20 * T, FrameInput::Bytes(&bytes(&live[0])));
    assert!(
        c.reasons.contains(Reasons::SEQ_BACKWARDS),
        "{:?}",
        c.reasons
    );
}

#[test]
fn before_the_first_mission_the_vessel_is_held_stopped_and_says_why() {
    let mut ap = Autopilot::from_policy(&constant_policy(0.0, 0.6), config()).unwrap();
    assert!(ap.mission().is_none());
    let want = Reasons::NO_MISSION.with(Reasons::STALE_SENSORS);
    assert_eq!(ap.last_command().reasons, want);
    for k in 0..4 {
        let b = bytes(&open_water(k, 2.0));
        let input = if k == 0 {
            FrameInput::Nothing
        } else {
            FrameInput::Bytes(&b)
        };
        let c = ap.tick(k * T, input);
        assert_eq!((c.mode, c.reasons), (Mode::Failsafe, want), "tick {k}");
        assert_eq!((c.yaw_rate, c.surge_speed, c.sensor_seq), (0.0, 0.0, 0));
        assert!(c.validate().is_ok());
    }
    let s = ap.status();
    assert_eq!((s.frames_ok, s.frames_foreign_mission), (0, 3));
    assert_eq!((s.failsafe_ticks, s.stale_events), (4, 0));
    // The frame schedule neither: its frames give no clock before a mission.
    let c = ap.tick_on_arrival(&bytes(&open_water(4, 2.0)));
    assert_eq!(
        (c.mode, c.reasons, c.stamp_ns),
        (Mode::Failsafe, want, 4 * T)
    );
    // A mission arrives: its first frame goes autonomous at once, from a zero state.
    let mut m = vec![0u8; Mission::WIRE_LEN];
    mission(0, 1).encode(&mut m).unwrap();
    assert_eq!(ap.mission_bytes(&m), MissionOutcome::Started);
    let c = ap.tick(5 * T, FrameInput::Bytes(&bytes(&open_water(5, 2.0))));
    assert_eq!(
        (c.mode, c.reasons, c.sensor_seq),
        (Mode::Autonomous, Reasons::NONE, 5)
    );
    assert!((c.surge_speed - 2.0).abs() < 1e-5);
}

#[test]
fn mission_messages_are_judged_by_their_issue() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 1, 4);
    let enc = |m: &Mission| {
        let mut b = vec![0u8; Mission::WIRE_LEN];
        m.encode(&mut b).unwrap();
        b
    };
    let hidden = ap.network().hidden_state().to_vec();
    // The active mission re-sent: nothing changes, the policy keeps its memory.
    assert_eq!(
        ap.mission_bytes(&enc(&mission(0, 1))),
        MissionOutcome::Unchanged
    );
    assert_eq!(ap.network().hidden_state(), &hidden[..]);
    // The same voyage under a higher issue with a route: amended, no reset.
    let mut amended = mission(0, 3);
    amended.route_len = 1;
    amended.route[0] = Waypoint { x: 10.0, y: 200.0 };
    assert_eq!(ap.mission_bytes(&enc(&amended)), MissionOutcome::Amended);
    assert_eq!(ap.mission().map(|m| m.waypoints().len()), Some(1));
    let c = ap.tick(4 * T, FrameInput::Bytes(&bytes(&open_water(5, 2.0))));
    assert_eq!(c.mode, Mode::Autonomous);
    // Older than the active issue: refused and counted, whatever its number.
    for old in [mission(0, 2), mission(5, 1), mission(9, 0)] {
        assert_eq!(
            ap.mission_bytes(&enc(&old)),
            MissionOutcome::Refused(MissionRefusal::OlderIssue {
                issue: old.issue,
                active: 3
            })
        );
    }
    // The active issue with other orders: refused.
    assert_eq!(
        ap.set_mission(&mission(4, 3)),
        MissionOutcome::Refused(MissionRefusal::ConflictingIssue { issue: 3 })
    );
    // Another vessel's, a corrupted one, an invalid one: refused.
    let other = Mission {
        vessel_id: 2,
        ..mission(4, 9)
    };
    assert_eq!(
        ap.mission_bytes(&enc(&other)),
        MissionOutcome::Refused(MissionRefusal::OtherVessel { vessel_id: 2 })
    );
    let mut bad = enc(&mission(4, 9));
    bad[40] ^= 1;
    assert!(matches!(
        ap.mission_bytes(&bad),
        MissionOutcome::Refused(MissionRefusal::Wire(WireError::CrcMismatch { .. }))
    ));
    assert!(matches!(
        ap.mission_bytes(&bytes(&open_water(6, 2.0))),
        MissionOutcome::Refused(MissionRefusal::Wire(WireError::TrailingBytes { .. }))
    ));
    let mut nan = mission(4, 9);
    nan.goal_x = f32::NAN;
    assert_eq!(
        ap.set_mission(&nan),
        MissionOutcome::Refused(MissionRefusal::Wire(WireError::NonFinite("goal_x")))
    );
    assert_eq!(ap.mission().map(|m| (m.mission, m.issue)), Some((0, 3)));
    let s = ap.status();
    assert_eq!((s.missions_accepted, s.missions_refused), (3, 8));
    // None of it touched the voyage.
    let c = ap.tick(5 * T, FrameInput::Bytes(&bytes(&open_water(6, 2.0))));
    assert_eq!((c.mode, c.sensor_seq), (Mode::Autonomous, 6));
    assert_eq!(ap.status().failsafe_ticks, 0);
}

#[test]
fn wire_failures_are_told_apart_and_counted() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 1, 4);
    let good = bytes(&open_water(5, 2.0));
    // CRC: one flipped bit in the body.
    let mut crc = good.clone();
    crc[100] ^= 0x10;
    let c = ap.tick(4 * T, FrameInput::Bytes(&crc));
    assert_eq!(c.mode, Mode::Autonomous, "one bad frame is held over");
    // Malformed: truncated, and another vessel's frame.
    ap.tick(5 * T, FrameInput::Bytes(&good[..good.len() - 1]));
    let mut other = open_water(5, 2.0);
    other.vessel_id = 2;
    ap.tick(6 * T, FrameInput::Bytes(&bytes(&other)));
    let s = ap.status();
    assert_eq!((s.frames_crc, s.frames_malformed), (1, 2));
    // Invalid: a NaN field with a correct CRC latches at once.
    let mut nan = open_water(5, 2.0);
    nan.own.u = f32::NAN;
    let mut b = vec![0u8; SensorFrame::WIRE_LEN];
    nan.encode_unvalidated(&mut b).unwrap();
    let c = ap.tick(7 * T, FrameInput::Bytes(&b));
    assert_eq!(c.mode, Mode::Failsafe);
    assert!(c.reasons.contains(Reasons::INVALID_FRAME) && c.reasons.contains(Reasons::CRC_FAILURE));
    assert_eq!(ap.status().frames_invalid, 1);
    // The same through the in-process path.
    let c = ap.tick_frame(8 * T, &nan);
    assert!(c.reasons.contains(Reasons::INVALID_FRAME));
    assert_eq!(ap.status().frames_invalid, 2);
    let c = ap.tick_frame(9 * T, &other);
    assert_eq!(c.mode, Mode::Failsafe);
    assert_eq!(ap.status().frames_malformed, 3);
}

#[test]
fn no_new_frame_holds_the_last_command_until_stale() {
    let mut ap = straight_pilot();
    let last = feed_open(&mut ap, 0, 1, 4);
    for k in 4..=6 {
        let c = ap.tick(k * T, FrameInput::Nothing);
        assert_eq!(
            (c.yaw_rate, c.surge_speed, c.mode),
            (last.yaw_rate, last.surge_speed, last.mode)
        );
        assert_eq!(c.sensor_seq, 4);
        assert_eq!(c.stamp_ns, k * T);
    }
    let c = ap.tick(7 * T, FrameInput::Nothing);
    assert_eq!(c.mode, Mode::Failsafe);
    assert_eq!(c.reasons, Reasons::STALE_SENSORS);
    assert_eq!(ap.status().stale_events, 1);
}

#[test]
fn recovery_restarts_the_policy_from_a_zero_state() {
    // A recurrent policy whose output depends on its history.
    let p = small_policy(21);
    let frames: Vec<SensorFrame> = (1..=40)
        .map(|s| {
            let mut f = open_water(s, 1.0 + 0.02 * s as f32);
            f.own.r = 0.01 * (s % 7) as f32;
            f
        })
        .collect();
    let mut a = pilot(&p);
    for (k, f) in frames.iter().take(20).enumerate() {
        a.tick_frame(k as u64 * T, f);
    }
    // A fault, then recovery on frames 21..=24: the release tick runs on frame 24.
    let mut bad = frames[20];
    bad.goal_x = f32::INFINITY;
    a.tick_frame(20 * T, &bad);
    let mut released = Command::default();
    for (k, f) in frames[20..24].iter().enumerate() {
        released = a.tick_frame((21 + k) as u64 * T, f);
    }
    assert_eq!(released.mode, Mode::Autonomous);
    // A fresh autopilot started on the same frame gives the same command.
    let mut b = pilot(&p);
    let fresh = b.tick_frame(0, &frames[23]);
    assert_eq!(fresh.mode, Mode::Autonomous);
    assert_eq!(
        (released.yaw_rate.to_bits(), released.surge_speed.to_bits()),
        (fresh.yaw_rate.to_bits(), fresh.surge_speed.to_bits())
    );
    assert_eq!(a.network().hidden_state(), b.network().hidden_state());
}

#[test]
fn the_shield_acts_inside_the_tick() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 1, 4);
    let c = ap.tick_frame(4 * T, &head_on(5, 2.0, 60.0, 2.0));
    assert_eq!(c.mode, Mode::ShieldOverride);
    assert!(c.reasons.contains(Reasons::SHIELD_VESSEL));
    assert!(c.yaw_rate < 0.0);
    let c = ap.tick_frame(5 * T, &quay_ahead(6, 2.0, 15.0));
    assert_eq!(c.mode, Mode::ShieldOverride);
    assert!(c.reasons.contains(Reasons::SHIELD_LAND));
    let c = ap.tick_frame(6 * T, &boxed_in(7, 2.5, 4.0, false));
    assert!(c.reasons.contains(Reasons::SHIELD_NO_SAFE));
    assert_eq!(c.surge_speed, 0.0);
    // A held tick keeps the override (and counts it).
    let h = ap.tick(7 * T, FrameInput::Nothing);
    assert_eq!((h.mode, h.reasons), (c.mode, c.reasons));
    // The tracker still holds the head-on vessel it lost sight of: the shield keeps clear
    // of its coasting track.
    let c = ap.tick_frame(8 * T, &open_water(8, 2.0));
    assert_eq!(c.mode, Mode::ShieldOverride);
    assert!(c.reasons.contains(Reasons::SHIELD_VESSEL));
    // A new mission starts from an empty track table: open water is open.
    let mut next = open_water(9, 2.0);
    next.mission = 1;
    assert_eq!(ap.set_mission(&mission(1, 2)), MissionOutcome::Started);
    assert!(
        ap.tracks().iter().all(|t| !t.valid),
        "emptied at the change"
    );
    let c = ap.tick_frame(9 * T, &next);
    assert_eq!(c.mode, Mode::Autonomous);
    assert_eq!(ap.status().shield_overrides, 5);
    assert!(ap.last_shield_decision().is_some());
    // Disabled, the same head-on passes through.
    let cfg = AutopilotConfig {
        shield_enabled: false,
        ..config()
    };
    let mut raw = pilot_with(&constant_policy(0.0, 0.6), cfg);
    for k in 0..4 {
        raw.tick_frame(k * T, &open_water(k + 1, 2.0));
    }
    let c = raw.tick_frame(4 * T, &head_on(5, 2.0, 60.0, 2.0));
    assert_eq!(c.mode, Mode::Autonomous);
}

#[test]
fn non_finite_policy_output_is_a_failsafe_and_recovers() {
    let mut ap = pilot(&trigger_policy());
    let c = feed_open(&mut ap, 0, 1, 4);
    assert_eq!(c.mode, Mode::Autonomous);
    assert!((c.surge_speed - 2.0).abs() < 1e-5);
    let c = ap.tick_frame(4 * T, &clutter(5));
    assert_eq!(c.mode, Mode::Failsafe);
    assert_eq!(c.reasons, Reasons::POLICY_NON_FINITE);
    assert!(c.yaw_rate.is_finite() && c.surge_speed.is_finite());
    assert_eq!(ap.status().policy_non_finite, 1);
    assert!(
        ap.network().hidden_state().iter().all(|&h| h == 0.0),
        "poisoned state reset"
    );
    let c = feed_open(&mut ap, 5, 6, 4);
    assert_eq!(c.mode, Mode::Autonomous);
}

#[test]
fn sequence_faults_through_the_tick() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 10, 4);
    let c = ap.tick(4 * T, FrameInput::Bytes(&bytes(&open_water(3, 2.0))));
    assert_eq!(c.reasons, Reasons::SEQ_BACKWARDS);
    let c = feed_open(&mut ap, 5, 4, 4);
    assert_eq!(c.mode, Mode::Autonomous, "the restarted source recovers");
    let same = bytes(&open_water(7, 2.0)); // the last fresh frame, repeated
    let mut last = Command::default();
    for k in 9..12 {
        last = ap.tick(k * T, FrameInput::Bytes(&same));
    }
    assert_eq!(last.reasons, Reasons::SEQ_STUCK);
    let s = ap.status();
    assert_eq!((s.stuck_events, s.frames_out_of_order), (1, 4));
}

#[test]
fn record_a_equals_record_b_equals_replay_of_a() {
    let p = small_policy(5);
    let script: Vec<Option<Vec<u8>>> = (0..400u64)
        .map(|k| match k % 23 {
            5 | 6 => None,
            9 => {
                let mut b = bytes(&head_on(k, 2.0, 60.0, 2.0));
                b[50] ^= 1;
                Some(b)
            }
            11..=14 => Some(bytes(&head_on(k, 2.0, 80.0 - k as f32 % 23.0, 2.0))),
            17 => Some(bytes(&quay_ahead(k, 2.0, 15.0))),
            20 => {
                let mut nan = open_water(k, 1.5);
                nan.own.v = f32::NAN;
                let mut b = vec![0u8; SensorFrame::WIRE_LEN];
                nan.encode_unvalidated(&mut b).unwrap();
                Some(b)
            }
            _ => Some(bytes(&open_water(k, 1.5))),
        })
        .collect();
    let run = |ap: &mut Autopilot| -> Vec<Command> {
        script
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let input = b.as_deref().map_or(FrameInput::Nothing, FrameInput::Bytes);
                ap.tick(k as u64 * T, input)
            })
            .collect()
    };
    let mut a = pilot(&p);
    let rec_a = run(&mut a);
    let mut b = pilot(&p);
    let rec_b = run(&mut b);
    let bits = |r: &[Command]| -> Vec<(u32, u32, u8, u32, u64)> {
        r.iter()
            .map(|c| {
                (
                    c.yaw_rate.to_bits(),
                    c.surge_speed.to_bits(),
                    c.mode as u8,
                    c.reasons.0,
                    c.sensor_seq,
                )
            })
            .collect()
    };
    assert_eq!(bits(&rec_a), bits(&rec_b));
    assert_eq!(a.status(), b.status());
    // Replay: the commands of A encoded and decoded, and A's inputs re-run.
    let mut replay = pilot(&p);
    let rec_r = run(&mut replay);
    assert_eq!(bits(&rec_a), bits(&rec_r));
    let mut buf = vec![0u8; Command::WIRE_LEN];
    for c in &rec_a {
        c.encode(&mut buf).unwrap();
        assert_eq!(Command::decode(&buf).unwrap(), *c);
    }
    let modes: Vec<Mode> = rec_a.iter().map(|c| c.mode).collect();
    assert!(modes.contains(&Mode::Autonomous) && modes.contains(&Mode::Failsafe));
}

#[test]
fn status_round_trips_the_wire_and_records_timing() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 1, 6);
    ap.record_timing(1234, false);
    ap.record_timing(999, true);
    let s = ap.status();
    assert_eq!((s.last_tick_ns, s.max_tick_ns, s.overruns), (999, 1234, 1));
    assert_eq!((s.seq, s.stamp_ns, s.vessel_id), (6, 5 * T, 1));
    let mut buf = vec![0u8; portpilot_protocol::Status::WIRE_LEN];
    s.encode(&mut buf).unwrap();
    assert_eq!(portpilot_protocol::Status::decode(&buf).unwrap(), s);
}

#[test]
fn every_command_is_finite_and_valid_under_random_inputs() {
    let p = small_policy(9);
    let mut ap = pilot(&p);
    let mut rng = common::Rng(77);
    for k in 0..3000u64 {
        let mut f = open_water(k + 1, rng.range(0.0, 3.0));
        f.own.r = rng.range(-0.5, 0.5);
        f.scan.width = rng.range(0.0, core::f32::consts::TAU);
        for p in f.plots.iter_mut().take((k % 7) as usize) {
            p.range_m = rng.range(0.0, 200.0);
            p.bearing = rng.range(0.0, 6.2);
            p.valid = true;
        }
        for (j, a) in f.ais.iter_mut().take((k % 3) as usize).enumerate() {
            a.mmsi = 1 + j as u32;
            a.x = rng.range(-150.0, 150.0);
            a.y = rng.range(-150.0, 150.0);
            a.cog = rng.range(-3.0, 3.0);
            a.sog = rng.range(0.0, 4.0);
            a.age_s = rng.range(0.0, 5.0);
            a.valid = true;
        }
        for r in f.radar.iter_mut() {
            if rng.unit() < 0.2 {
                *r = rng.range(0.0, 200.0);
            }
        }
        let c = match k % 50 {
            7 => ap.tick(k * T, FrameInput::Nothing),
            13 => ap.tick(k * T, FrameInput::Bytes(&[1, 2, 3])),
            _ => ap.tick_frame(k * T, &f),
        };
        assert!(c.validate().is_ok(), "tick {k}: {c:?}");
    }
}

/// Issue 19, item 1: one valid frame stamped `u64::MAX - 1` on the frame schedule used
/// to move the autopilot's clock to the end of its range, where the watchdog's ticks
/// saturated: the silence that followed never went stale and the last command was
/// repeated forever. The frame must be refused, and the silence must go stale within
/// the stale timeout, counted as a stale event.
#[test]
fn a_frame_stamped_near_u64_max_cannot_switch_off_the_stale_watchdog() {
    let mut ap = straight_pilot();
    for s in 1..=4 {
        let c = ap.tick_on_arrival(&bytes(&open_water(s, 2.0)));
        assert_eq!(c.mode, Mode::Autonomous, "frame {s}");
    }
    let mut bogus = open_water(5, 2.0);
    bogus.stamp_ns = u64::MAX - 1;
    let c = ap.tick_on_arrival(&bytes(&bogus));
    assert_eq!(
        c.mode,
        Mode::Failsafe,
        "an implausible stamp is refused: {c:?}"
    );
    assert!(c.reasons.contains(Reasons::INVALID_FRAME), "{c:?}");
    assert!(
        c.stamp_ns < 10 * T,
        "the frame did not move the clock: {c:?}"
    );
    // Silence: the watchdog ticks every tick period. Within the stale timeout (3 ticks
    // after the last good frame) the vessel is stale, and it stays so.
    let mut stale_at = None;
    for k in 1..=20u64 {
        let c = ap.tick_watchdog(T);
        assert_eq!(c.mode, Mode::Failsafe, "watchdog tick {k}: {c:?}");
        if stale_at.is_none() && c.reasons.contains(Reasons::STALE_SENSORS) {
            stale_at = Some(k);
        }
    }
    assert!(stale_at.is_some_and(|k| k <= 4), "stale at {stale_at:?}");
    let s = ap.status();
    assert_eq!((s.stale_events, s.frames_invalid), (1, 1), "{s:?}");
}

/// Issue 19, item 1, on the deadline schedule: a frame whose stamp runs far ahead of the
/// previous frame's, by more than the autopilot's clock has advanced, is refused.
#[test]
fn a_stamp_far_ahead_of_the_local_clock_is_refused_on_the_deadline_schedule() {
    let mut ap = straight_pilot();
    feed_open(&mut ap, 0, 1, 4);
    let mut ahead = open_water(5, 2.0);
    ahead.stamp_ns = 5 * T + 3_600_000_000_000;
    let c = ap.tick(4 * T, FrameInput::Bytes(&bytes(&ahead)));
    assert_eq!(c.mode, Mode::Failsafe, "{c:?}");
    assert!(c.reasons.contains(Reasons::INVALID_FRAME), "{c:?}");
    assert_eq!(ap.status().frames_invalid, 1);
    // The stream carries on: its next frame reads as backwards against the refused one
    // (which re-based the sequence, as a source whose clock stepped would need), and
    // the full recovery count after it releases the vessel.
    let mut c = Command::default();
    for k in 0..5 {
        c = ap.tick(
            (5 + k) * T,
            FrameInput::Bytes(&bytes(&open_water(6 + k, 2.0))),
        );
    }
    assert_eq!(c.mode, Mode::Autonomous, "{c:?}");
}
