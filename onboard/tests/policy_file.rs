//! Every policy-file corruption is refused through `Autopilot::new`, each with its own
//! error; corruptions that would otherwise pass the checksum are built with an
//! independent writer (`common::RawPolicy`) and sealed with a fresh SHA-256.

mod common;

use common::{RawPolicy, config, order, small_policy, small_policy_bytes};
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_onboard::policy::{LoadError, SelfTestError, load_with_report};
use portpilot_protocol::policy::PolicyError;

fn open(bytes: &[u8]) -> Result<Autopilot, LoadError> {
    Autopilot::new(bytes, config())
}

fn policy_err(bytes: &[u8]) -> PolicyError {
    match open(bytes) {
        Err(LoadError::Policy(e)) => e,
        other => panic!("expected a policy error, got {:?}", other.map(|_| ())),
    }
}

/// A sealed hand-built file of the small policy after `edit`.
fn sealed(edit: impl FnOnce(&mut RawPolicy)) -> Vec<u8> {
    let p = small_policy(3);
    let mut raw = RawPolicy::of(&p);
    edit(&mut raw);
    raw.seal(&order(&p));
    raw.to_bytes()
}

#[test]
fn a_valid_file_loads_and_the_independent_writer_agrees() {
    let bytes = small_policy_bytes(3);
    let ap = open(&bytes).unwrap();
    let (_, report) = load_with_report(&bytes, config().tick_period_ns).unwrap();
    assert_eq!(ap.golden_report(), report);
    // The hand-built file of the same policy loads to the same network.
    let hand = sealed(|_| {});
    let ap2 = open(&hand).unwrap();
    assert_eq!(ap2.golden_report(), report);
}

#[test]
fn truncated_files_are_refused() {
    let bytes = small_policy_bytes(3);
    for n in (0..bytes.len())
        .step_by(31)
        .chain([bytes.len() - 1, 7, 8, 9])
    {
        let e = policy_err(&bytes[..n]);
        assert!(matches!(e, PolicyError::Header(_)), "length {n}: {e:?}");
    }
}

#[test]
fn bit_flips_are_refused() {
    let bytes = small_policy_bytes(3);
    let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut checksum = 0;
    for bit in (0..bytes.len() * 8).step_by(17) {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let e = policy_err(&b);
        if bit / 8 >= header_end {
            assert_eq!(e, PolicyError::ChecksumMismatch, "data bit {bit}");
            checksum += 1;
        }
    }
    assert!(checksum > 100, "{checksum} data flips checked");
}

#[test]
fn a_wrong_shape_is_refused() {
    // weight_hh stored as [H, 4H] instead of [4H, H]: same bytes, wrong shape.
    let b = sealed(|r| r.tensor_mut("lstm.weight_hh").shape = vec![8, 32]);
    match policy_err(&b) {
        PolicyError::WrongShape {
            tensor,
            expected,
            got,
        } => {
            assert_eq!(tensor, "lstm.weight_hh");
            assert_eq!(&expected.dims[..2], &[32, 8]);
            assert_eq!(&got.dims[..2], &[8, 32]);
        }
        e => panic!("{e:?}"),
    }
    // A tensor of another size than the architecture says.
    let b = sealed(|r| {
        let t = r.tensor_mut("fc1.bias");
        t.data.pop();
        t.shape = vec![t.data.len()];
    });
    assert!(matches!(
        policy_err(&b),
        PolicyError::WrongShape {
            tensor: "fc1.bias",
            ..
        }
    ));
}

#[test]
fn a_nan_or_infinite_weight_is_refused_even_with_a_valid_checksum() {
    let b = sealed(|r| r.tensor_mut("fc2.weight").data[5] = f32::NAN);
    assert_eq!(
        policy_err(&b),
        PolicyError::NonFinite {
            tensor: "fc2.weight",
            index: 5
        }
    );
    let b = sealed(|r| r.tensor_mut("lstm.bias").data[0] = f32::NEG_INFINITY);
    assert_eq!(
        policy_err(&b),
        PolicyError::NonFinite {
            tensor: "lstm.bias",
            index: 0
        }
    );
}

#[test]
fn a_missing_tensor_is_refused() {
    let b = sealed(|r| r.tensors.retain(|t| t.name != "critic.bias"));
    assert_eq!(policy_err(&b), PolicyError::MissingTensor("critic.bias"));
    let b = sealed(|r| r.tensors.retain(|t| t.name != "encoder.weight"));
    assert_eq!(policy_err(&b), PolicyError::MissingTensor("encoder.weight"));
}

#[test]
fn an_unexpected_tensor_is_refused() {
    let b = sealed(|r| {
        r.tensors.push(common::RawTensor {
            name: "extra".into(),
            shape: vec![1],
            data: vec![1.0],
        })
    });
    assert_eq!(policy_err(&b), PolicyError::UnexpectedTensors(1));
}

#[test]
fn a_tick_mismatch_is_refused_both_ways() {
    let mut p = small_policy(3);
    p.tick_period_ns = 100_000_000;
    let e = policy_err(&p.to_bytes().unwrap());
    assert_eq!(
        e,
        PolicyError::TickMismatch {
            file_ns: 100_000_000,
            expected_ns: 500_000_000
        }
    );
    let cfg = AutopilotConfig {
        tick_period_ns: 100_000_000,
        ..config()
    };
    let e = Autopilot::new(&small_policy_bytes(3), cfg).err().unwrap();
    assert!(
        matches!(e, LoadError::Policy(PolicyError::TickMismatch { .. })),
        "{e:?}"
    );
    // The same through the in-memory constructor.
    let e = Autopilot::from_policy(&small_policy(3), cfg).err().unwrap();
    assert!(matches!(
        e,
        LoadError::Policy(PolicyError::TickMismatch { .. })
    ));
    assert!(e.to_string().contains("tick period mismatch"), "{e}");
}

#[test]
fn a_layout_mismatch_is_refused() {
    let mut p = small_policy(3);
    p.layout.max_tracks = 4;
    let e = policy_err(&p.to_bytes().unwrap());
    assert!(matches!(e, PolicyError::LayoutMismatch { .. }), "{e:?}");
    let mut p = small_policy(3);
    p.layout.norm_version += 1;
    let e = Autopilot::from_policy(&p, config()).err().unwrap();
    assert!(matches!(
        e,
        LoadError::Policy(PolicyError::LayoutMismatch { .. })
    ));
}

#[test]
fn an_edited_file_without_a_fresh_checksum_is_refused() {
    let p = small_policy(3);
    let mut raw = RawPolicy::of(&p);
    raw.seal(&order(&p));
    raw.set_meta(
        "portpilot.provenance",
        "{\"command\":\"forged\",\"seed\":1,\"steps\":1,\"git_rev\":\"x\"}".into(),
    );
    assert_eq!(policy_err(&raw.to_bytes()), PolicyError::ChecksumMismatch);
}

#[test]
fn bad_metadata_and_architecture_are_refused() {
    let b = sealed(|r| r.set_meta("portpilot.format_version", "2".into()));
    assert_eq!(policy_err(&b), PolicyError::UnsupportedFormat(2));
    let b = sealed(|r| r.meta.retain(|(k, _)| k != "portpilot.action_spec"));
    assert_eq!(
        policy_err(&b),
        PolicyError::MissingMetadata("portpilot.action_spec")
    );
    let b = sealed(|r| {
        r.set_meta(
            "portpilot.action_spec",
            "{\"yaw_rate_max\":-1,\"surge_min\":0,\"surge_max\":2.5}".into(),
        )
    });
    assert_eq!(policy_err(&b), PolicyError::BadActionSpec);
    // An action dimension this build does not have.
    let mut p = small_policy(3);
    p.arch = portpilot_protocol::policy::Architecture::new(98, 12, 8, [10, 6], 3);
    let mut raw = RawPolicy::of(&small_policy(3));
    let arch_json = format!(
        "{{\"obs_dim\":98,\"encoder_dim\":12,\"hidden\":8,\"fc\":[10,6],\"action_dim\":3,\"layers\":[{}]}}",
        p.arch
            .layers
            .iter()
            .map(|l| format!("\"{l}\""))
            .collect::<Vec<_>>()
            .join(",")
    );
    raw.set_meta("portpilot.architecture", arch_json);
    raw.seal(&order(&p));
    assert!(matches!(
        policy_err(&raw.to_bytes()),
        PolicyError::BadArchitecture(_)
    ));
}

#[test]
fn an_observation_dimension_other_than_this_builds_is_refused() {
    // A consistent file for 97 inputs (layout claims this build's): the network refuses.
    let mut p = small_policy(3);
    p.arch = portpilot_protocol::policy::Architecture::new(97, 12, 8, [10, 6], 2);
    for (name, v) in &mut p.tensors {
        if *name == "encoder.weight" {
            v.truncate(12 * 97);
        }
    }
    let e = open(&p.to_bytes().unwrap()).err().unwrap();
    assert_eq!(
        e,
        LoadError::ObsDim {
            file: 97,
            build: portpilot_protocol::OBS_DIM as u32
        }
    );
}

#[test]
fn a_policy_that_fails_its_self_test_is_refused() {
    // Finite weights whose mean overflows: y2 saturates at +1 (fc2 bias 10), and six
    // terms of 3e38 exceed f32::MAX.
    let b = sealed(|r| {
        r.tensor_mut("fc2.bias")
            .data
            .iter_mut()
            .for_each(|b| *b = 10.0);
        r.tensor_mut("actor.mean.weight")
            .data
            .iter_mut()
            .for_each(|w| *w = 3.0e38);
    });
    let e = open(&b).err().unwrap();
    assert!(
        matches!(
            e,
            LoadError::SelfTest(SelfTestError::NonFiniteOutput { step: 0 })
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("self-test"), "{e}");
}

#[test]
fn a_bad_configuration_is_refused() {
    let bytes = small_policy_bytes(3);
    let mut cfg = config();
    cfg.failsafe.recovery_frames = 0;
    assert!(matches!(
        Autopilot::new(&bytes, cfg),
        Err(LoadError::Config(_))
    ));
    let mut cfg = config();
    cfg.shield.horizon_s = f32::NAN;
    assert!(matches!(
        Autopilot::new(&bytes, cfg),
        Err(LoadError::Config(_))
    ));
    let mut p = small_policy(3);
    p.action.yaw_rate_max = 50.0;
    let e = Autopilot::new(&p.to_bytes().unwrap(), config())
        .err()
        .unwrap();
    assert!(matches!(e, LoadError::Config(_)), "{e:?}");
}
