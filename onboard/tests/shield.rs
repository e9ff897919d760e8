//! The shield on textbook geometries: head-on, crossing, quay, open water, a vessel
//! followed at a distance, no safe candidate; plus its determinism and the effect of a
//! track's uncertainty.

mod common;

use common::{boxed_in, head_on, head_on_tracks, no_tracks, open_water, quay_ahead, track};
use portpilot_onboard::shield::{Shield, ShieldConfig};
use portpilot_protocol::Reasons;

fn shield() -> Shield {
    Shield::new(ShieldConfig::default()).unwrap()
}

/// Straight ahead at 2 m/s: what an unaware policy would command.
const STRAIGHT: (f32, f32) = (0.0, 2.0);

#[test]
fn head_on_at_60_m_closing_at_4_m_s_turns_to_starboard() {
    let mut sh = shield();
    let f = head_on(1, 2.0, 60.0, 2.0);
    let d = sh.check(&f, &head_on_tracks(2.0, 60.0, 2.0), STRAIGHT.0, STRAIGHT.1);
    assert!(d.overridden, "{d:?}");
    assert!(d.reasons.contains(Reasons::SHIELD_VESSEL), "{d:?}");
    assert!(
        !d.reasons.contains(Reasons::SHIELD_LAND),
        "the hull's radar return is the track"
    );
    assert!(!d.reasons.contains(Reasons::SHIELD_NO_SAFE), "{d:?}");
    assert!(
        d.yaw_rate < 0.0,
        "Rule 14: alter course to starboard, got {d:?}"
    );
    assert!(d.chosen.is_safe() && !d.policy.is_safe());
    assert!(d.policy.vessel < 1.0);
}

#[test]
fn crossing_from_starboard_gives_way_without_turning_to_port() {
    let mut sh = shield();
    // Own north at 2 m/s; target 70 m away on the starboard bow (045), heading west at
    // 2 m/s: the two reach the same point at the same time (Rule 15 give-way).
    let f = open_water(1, 2.0);
    let d = 70.0 * core::f32::consts::FRAC_1_SQRT_2;
    let mut tr = no_tracks();
    tr[0] = track(d, d, -2.0, -2.0);
    let dec = sh.check(&f, &tr, STRAIGHT.0, STRAIGHT.1);
    assert!(
        dec.overridden && dec.reasons.contains(Reasons::SHIELD_VESSEL),
        "{dec:?}"
    );
    assert!(!dec.reasons.contains(Reasons::SHIELD_NO_SAFE), "{dec:?}");
    assert!(
        dec.yaw_rate <= 0.0,
        "no port alteration for a give-way vessel: {dec:?}"
    );
    assert!(dec.yaw_rate < 0.0 || dec.surge < STRAIGHT.1, "{dec:?}");
}

#[test]
fn quay_dead_ahead_at_15_m_is_overridden() {
    let mut sh = shield();
    let f = quay_ahead(1, 2.0, 15.0);
    let d = sh.check(&f, &no_tracks(), STRAIGHT.0, STRAIGHT.1);
    assert!(d.overridden, "{d:?}");
    assert!(d.reasons.contains(Reasons::SHIELD_LAND), "{d:?}");
    assert!(!d.reasons.contains(Reasons::SHIELD_VESSEL), "{d:?}");
    assert!(!d.reasons.contains(Reasons::SHIELD_NO_SAFE), "{d:?}");
    assert!(d.chosen.is_safe());
    assert!(
        d.yaw_rate <= 0.0 && (d.yaw_rate < 0.0 || d.surge < STRAIGHT.1),
        "{d:?}"
    );
}

#[test]
fn open_water_passes_the_policy_command_unchanged() {
    let mut sh = shield();
    for (yaw, surge) in [STRAIGHT, (0.35, 2.5), (-0.2, 1.0), (0.0, 0.0)] {
        let d = sh.check(&open_water(1, 2.0), &no_tracks(), yaw, surge);
        assert!(!d.overridden, "{d:?}");
        assert_eq!((d.yaw_rate, d.surge), (yaw, surge));
        assert_eq!(d.reasons, Reasons::NONE);
        assert!(d.policy.is_safe());
    }
    // A quay 100 m ahead is beyond what 20 s at 2 m/s can reach.
    let d = sh.check(
        &quay_ahead(1, 2.0, 100.0),
        &no_tracks(),
        STRAIGHT.0,
        STRAIGHT.1,
    );
    assert!(!d.overridden, "{d:?}");
}

#[test]
fn a_vessel_followed_at_its_speed_is_not_a_quay() {
    // Same course and speed 30 m ahead: its radar return must not read as land.
    let mut sh = shield();
    let mut f = open_water(1, 2.0);
    let mut tr = no_tracks();
    tr[0] = track(0.0, 30.0, 0.0, 0.0);
    f.radar[0] = 29.0;
    let d = sh.check(&f, &tr, STRAIGHT.0, STRAIGHT.1);
    assert!(!d.overridden, "{d:?}");
}

#[test]
fn a_target_passing_well_clear_is_left_alone() {
    let mut sh = shield();
    // Reciprocal course, 60 m to starboard: passes starboard-to-starboard far outside.
    let f = open_water(1, 2.0);
    let mut tr = no_tracks();
    tr[0] = track(60.0, 60.0, 0.0, -4.0);
    let d = sh.check(&f, &tr, STRAIGHT.0, STRAIGHT.1);
    assert!(!d.overridden, "{d:?}");
    assert!(d.policy.vessel > 1.0);
}

#[test]
fn boxed_in_has_no_safe_candidate_and_stops_turning_to_starboard() {
    let mut sh = shield();
    for radar in [true, false] {
        let f = boxed_in(1, 2.5, 4.0, radar);
        let d = sh.check(&f, &no_tracks(), 0.2, 2.5);
        assert!(d.overridden, "{d:?}");
        assert!(d.reasons.contains(Reasons::SHIELD_NO_SAFE), "{d:?}");
        assert!(d.reasons.contains(Reasons::SHIELD_LAND), "{d:?}");
        assert_eq!(d.surge, 0.0, "minimum risk: stop, {d:?}");
        assert!(d.yaw_rate < 0.0, "and turn to starboard, {d:?}");
        assert!(!d.chosen.is_safe());
        assert!(d.chosen.margin() > d.policy.margin());
    }
}

#[test]
fn an_uncertain_track_is_kept_farther_off() {
    let mut sh = shield();
    let f = open_water(1, 2.0);
    let mut tr = no_tracks();
    tr[0] = track(30.0, 40.0, 0.0, -2.0);
    let sharp = sh.assess(&f, &tr, 0.0, 2.0).vessel;
    tr[0].pos_sigma_m = 8.0;
    let vague = sh.assess(&f, &tr, 0.0, 2.0).vessel;
    assert!(vague < sharp, "sharp {sharp}, vague {vague}");
    tr[0].pos_sigma_m = 1.0;
    tr[0].vel_sigma_m_s = 1.0;
    let drifting = sh.assess(&f, &tr, 0.0, 2.0).vessel;
    assert!(
        drifting < sharp,
        "sharp {sharp}, uncertain velocity {drifting}"
    );
}

#[test]
fn decisions_are_deterministic() {
    let mut a = shield();
    let mut b = shield();
    for (f, t) in [
        (head_on(1, 2.0, 60.0, 2.0), head_on_tracks(2.0, 60.0, 2.0)),
        (quay_ahead(2, 2.0, 15.0), no_tracks()),
        (boxed_in(3, 2.5, 4.0, true), no_tracks()),
        (open_water(4, 1.0), no_tracks()),
    ] {
        let x = a.check(&f, &t, 0.05, 2.2);
        let y = b.check(&f, &t, 0.05, 2.2);
        let z = a.check(&f, &t, 0.05, 2.2);
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
        assert_eq!(format!("{x:?}"), format!("{z:?}"));
    }
}

#[test]
fn non_finite_demands_are_judged_as_a_stop() {
    let mut sh = shield();
    let d = sh.check(&open_water(1, 2.0), &no_tracks(), f32::NAN, 1.0);
    assert_eq!((d.yaw_rate, d.surge), (0.0, 0.0));
    assert!(d.yaw_rate.is_finite() && d.surge.is_finite());
}
