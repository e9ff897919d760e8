//! The single-step network against an independent f64 forward, its state handling, its
//! acceptance of any architecture, and the golden-vector self-test.

mod common;

use common::{Reference, Rng, random_obs, random_policy, small_policy};
use portpilot_onboard::lstm::Network;
use portpilot_onboard::policy::{self, GOLDEN_STEPS, golden_observation, self_test};

/// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
/// result would read as an error of 0 and pass the check.
fn worse(worst: f64, err: f64) -> f64 {
    if err.is_nan() || err > worst {
        err
    } else {
        worst
    }
}

fn max_diff_over(p: &portpilot_protocol::policy::Policy, steps: usize, seed: u64) -> f64 {
    let mut net = Network::new(p).unwrap();
    let mut reference = Reference::new(p);
    let mut rng = Rng(seed);
    let mut worst = 0.0f64;
    for s in 0..steps {
        if s % 97 == 96 {
            net.reset();
            reference.reset();
        }
        let obs = random_obs(&mut rng);
        let (mean, value) = net.step(&obs);
        let (rm, rv) = reference.step(&obs);
        for (a, b) in mean.iter().zip(&rm) {
            worst = worse(worst, (f64::from(*a) - b).abs());
        }
        worst = worse(worst, (f64::from(value) - rv).abs());
        for (a, b) in net.hidden_state().iter().zip(&reference.h) {
            worst = worse(worst, (f64::from(*a) - b).abs());
        }
        for (a, b) in net.cell_state().iter().zip(&reference.c) {
            worst = worse(worst, (f64::from(*a) - b).abs());
        }
    }
    worst
}

#[test]
fn matches_the_f64_reference_for_many_architectures() {
    // With and without encoder; widths below, at and above a panel, none dividing it.
    let archs: [(u32, u32, [u32; 2]); 7] = [
        (0, 1, [1, 1]),
        (0, 4, [5, 3]),
        (12, 8, [10, 6]),
        (64, 16, [64, 64]),
        (0, 37, [65, 17]),
        (100, 50, [70, 129]),
        (128, 128, [128, 128]),
    ];
    for (k, (e, h, fc)) in archs.into_iter().enumerate() {
        let p = random_policy(e, h, fc, 11 + k as u64);
        let d = max_diff_over(&p, 600, 5 + k as u64);
        assert!(d <= 1e-5, "arch e={e} h={h} fc={fc:?}: max abs diff {d:e}");
    }
}

#[test]
fn hidden_128_stays_within_parity_budget_over_thousands_of_steps() {
    let p = random_policy(128, 128, [128, 128], 3);
    let d = max_diff_over(&p, 3000, 99);
    println!("hidden 128: max abs diff vs f64 over 3000 steps {d:e}");
    assert!(d <= 1e-5, "max abs diff {d:e}");
}

#[test]
fn reset_restores_the_episode_start() {
    let p = small_policy(1);
    let mut net = Network::new(&p).unwrap();
    let obs = golden_observation(3);
    let first = net.step(&obs);
    let second = net.step(&obs);
    assert_ne!(first, second, "the state must carry information");
    net.reset();
    assert!(net.hidden_state().iter().all(|&v| v == 0.0));
    assert!(net.cell_state().iter().all(|&v| v == 0.0));
    assert_eq!(net.step(&obs), first);
    assert_eq!(net.hidden_state().len(), 8);
    assert_eq!(net.cell_state().len(), 8);
}

#[test]
fn self_test_passes_reproduces_and_leaves_the_network_reset() {
    let p = random_policy(128, 128, [128, 128], 8);
    let (mut net, report) = policy::from_policy(&p).unwrap();
    assert!(net.hidden_state().iter().all(|&v| v == 0.0));
    let (m0, v0) = net.step(&golden_observation(0));
    assert_eq!(m0, report.first_mean);
    assert_eq!(v0, report.first_value);
    let again = self_test(&mut net).unwrap();
    assert_eq!(again, report);
    // Golden observations are bounded and every eighth is saturated.
    for s in 0..GOLDEN_STEPS {
        let o = golden_observation(s);
        let lim = if s % 8 == 7 { 2.0 } else { 1.0 };
        assert!(o.iter().all(|v| v.abs() <= lim), "step {s}");
    }
    assert_eq!(golden_observation(5), golden_observation(5));
    assert_ne!(golden_observation(5), golden_observation(6));
}

#[test]
fn self_test_reports_overflowing_weights() {
    // Finite but huge head weights: the mean overflows to infinity.
    let mut p = small_policy(2);
    for (name, v) in &mut p.tensors {
        match *name {
            "actor.mean.weight" => v.iter_mut().for_each(|w| *w = 3.0e38),
            "fc2.bias" => v.iter_mut().for_each(|b| *b = 10.0),
            _ => {}
        }
    }
    let err = policy::from_policy(&p).unwrap_err();
    assert!(
        matches!(
            err,
            policy::LoadError::SelfTest(policy::SelfTestError::NonFiniteOutput { .. })
        ),
        "{err:?}"
    );
}

#[test]
fn a_memoryless_network_forgets_between_steps_and_survives_its_file() {
    let mut p = random_policy(128, 128, [128, 128], 21);
    p.arch = p.arch.clone().memoryless();
    assert!(
        p.arch
            .layers
            .iter()
            .any(|l| l.contains("state reset every step"))
    );
    // Through the file: the flag is kept.
    let back = portpilot_protocol::policy::Policy::from_bytes(
        &p.to_bytes().unwrap(),
        &portpilot_protocol::policy::Expect::default(),
    )
    .unwrap();
    assert!(!back.arch.memory);
    let mut net = Network::new(&back).unwrap();
    let mut fresh = Network::new(&back).unwrap();
    let mut rng = Rng(8);
    let mut differs_from_memory = false;
    let mut with_memory = Network::new(&random_policy(128, 128, [128, 128], 21)).unwrap();
    for _ in 0..50 {
        let obs = random_obs(&mut rng);
        let a = net.step(&obs);
        fresh.reset();
        let b = fresh.step(&obs);
        assert_eq!(a.0.map(f32::to_bits), b.0.map(f32::to_bits));
        assert_eq!(a.1.to_bits(), b.1.to_bits());
        let c = with_memory.step(&obs);
        differs_from_memory |= c.0 != a.0;
    }
    assert!(
        differs_from_memory,
        "the same weights with memory act otherwise"
    );
}
