//! The shield study as a test: across >= 1 000 seeded encounters of the curriculum
//! stages (per mode), driven by a random and an adversarial driver, the shielded USVs
//! let another vessel into their ship domain far less often than the unshielded ones,
//! and never command anything non-finite. Definitions are in
//! `portpilot_tests::shield_study`. The full table (per stage, driver and mode, twice the
//! episodes) comes from the ignored `full_shield_study_table`:
//! `cargo test -p portpilot-tests --test shield_study -- --ignored --nocapture`.

use portpilot_tests::shield_study::{self, Driver, StudyConfig};

/// Largest admitted ratio of the shielded to the unshielded own-domain entry rate.
/// Measured: ~0.02 overall and per driver (60 episodes per stage and driver).
const MAX_ENTRY_RATIO: f64 = 0.25;

#[test]
fn shield_cuts_domain_entries_across_a_thousand_encounters() {
    let report = shield_study::run(&StudyConfig::default());
    eprintln!("{}", report.table());
    let (raw, shielded) = report.totals(None);
    assert!(
        raw.encounters >= 1000,
        "{} unshielded encounters",
        raw.encounters
    );
    assert!(
        shielded.encounters >= 1000,
        "{} shielded encounters",
        shielded.encounters
    );
    assert_eq!(raw.non_finite, 0);
    assert_eq!(
        shielded.non_finite, 0,
        "the shield commanded a non-finite value"
    );
    for driver in [None, Some(Driver::Random), Some(Driver::Adversarial)] {
        let (raw, shielded) = report.totals(driver);
        assert!(raw.domain_entries > 0, "{driver:?}: nothing to cut");
        assert!(
            shielded.entry_rate() <= MAX_ENTRY_RATIO * raw.entry_rate(),
            "{driver:?}: shielded entry rate {:.4} vs unshielded {:.4}",
            shielded.entry_rate(),
            raw.entry_rate()
        );
        assert!(
            shielded.vessel_collisions * 10 <= raw.vessel_collisions,
            "{driver:?}: {} shielded vessel collisions vs {} unshielded",
            shielded.vessel_collisions,
            raw.vessel_collisions
        );
    }
}

#[test]
#[ignore = "the full study table; run with --ignored --nocapture"]
fn full_shield_study_table() {
    let cfg = StudyConfig {
        episodes: 120,
        ..StudyConfig::default()
    };
    println!("{}", shield_study::run(&cfg).table());
}
