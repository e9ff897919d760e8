//! Learning and resumption at the trainer's boundary: a small stage is learned far
//! above what the untrained policy reaches on held-out episodes, and a run killed
//! mid-way and resumed ends with the same counters and the same policy — with one shared
//! network and with individual policies (one network per USV slot).

use portpilot_protocol::policy::{Expect, Policy};
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::config::{Curriculum, PolicySharing, TrainConfig};
use portpilot_trainer::eval::{Source, evaluate, evaluate_artefact};
use portpilot_trainer::train::{Run, RunOptions, SLOTS_MANIFEST, slot_policy_name};
use std::path::PathBuf;

fn small(total_steps: u64) -> TrainConfig {
    TrainConfig {
        total_steps,
        buffer_size: 8192,
        batch_size: 1024,
        epochs: 4,
        hidden: 32,
        encoder: 32,
        fc: [32, 32],
        learning_rate: 1e-3,
        curriculum: Curriculum::Fixed,
        fixed_stage: "1a".into(),
        checkpoint_every: 2,
        ..TrainConfig::default()
    }
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(out: &std::path::Path, resume: bool, max: Option<u64>) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        resume,
        command: "test".into(),
        max_updates_this_sitting: max,
        verbose: false,
    }
}

fn success_on_held_out(policy: &Policy) -> f64 {
    let st = portpilot_sim::stage::by_name("1a").unwrap();
    let (s, _) = evaluate(
        policy,
        &Source::Stage(st),
        64,
        99,
        2,
        &WorldConfig::default(),
    )
    .unwrap();
    assert_eq!(s.episodes, 64);
    s.success_rate
}

#[test]
fn stage_1a_is_learned_far_above_the_untrained_policy() {
    let out = out_dir("learn");
    let untrained = Run::new(small(0), opts(&out, false, None)).unwrap();
    let before = success_on_held_out(&untrained.policy());
    let mut run = Run::new(small(160_000), opts(&out, false, None)).unwrap();
    let summary = run.run().unwrap();
    assert!(summary.steps >= 160_000);
    let bytes = std::fs::read(out.join("policy.safetensors")).unwrap();
    let policy = Policy::from_bytes(&bytes, &Expect::default()).unwrap();
    let after = success_on_held_out(&policy);
    assert!(
        after >= 0.75 && after >= before + 0.4,
        "held-out success {before:.2} untrained -> {after:.2} trained"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// The policy files a finished run in `out` wrote (one, or one per slot).
fn policies_in(out: &std::path::Path, slots: usize) -> Vec<Policy> {
    let names: Vec<String> = if slots == 0 {
        vec!["policy.safetensors".into()]
    } else {
        (0..slots).map(slot_policy_name).collect()
    };
    names
        .iter()
        .map(|n| {
            let b = std::fs::read(out.join(n)).unwrap();
            Policy::from_bytes(&b, &Expect::default()).unwrap()
        })
        .collect()
}

/// Runs `cfg` straight through, and killed after 3 updates (checkpoint at 2, the newest
/// checkpoint torn as a kill mid-write would) then resumed: same counters, same weights.
fn resumes_to_the_same_run(cfg: &TrainConfig, name: &str, slots: usize) {
    let straight = out_dir(&format!("straight-{name}"));
    let a = Run::new(cfg.clone(), opts(&straight, false, None))
        .unwrap()
        .run()
        .unwrap();
    let killed = out_dir(&format!("killed-{name}"));
    Run::new(cfg.clone(), opts(&killed, false, Some(3)))
        .unwrap()
        .run()
        .unwrap();
    let newest = portpilot_trainer::checkpoint::list(&killed.join("checkpoints"))[0].clone();
    let b = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &b[..b.len() / 3]).unwrap();
    let b = Run::new(cfg.clone(), opts(&killed, true, None))
        .unwrap()
        .run()
        .unwrap();
    assert_eq!(
        (a.steps, a.updates, a.episodes),
        (b.steps, b.updates, b.episodes)
    );
    let (pa, pb) = (policies_in(&straight, slots), policies_in(&killed, slots));
    for (k, (pa, pb)) in pa.iter().zip(&pb).enumerate() {
        assert_eq!(
            pa.tensors, pb.tensors,
            "network {k}: resumed weights differ from the uninterrupted run"
        );
    }
    let _ = std::fs::remove_dir_all(&straight);
    let _ = std::fs::remove_dir_all(&killed);
}

#[test]
fn a_killed_run_resumes_to_the_same_counters_and_policy() {
    resumes_to_the_same_run(&small(6 * 8192), "shared", 0);
}

/// Individual policies on stage 2a (two USVs per world): two networks.
fn individual(total_steps: u64) -> TrainConfig {
    TrainConfig {
        policy_sharing: PolicySharing::Individual,
        fixed_stage: "2a".into(),
        ..small(total_steps)
    }
}

#[test]
fn a_killed_individual_policy_run_resumes_every_network() {
    resumes_to_the_same_run(&individual(4 * 8192), "individual", 2);
}

#[test]
fn individual_policies_train_one_network_per_slot_and_evaluate_slot_by_slot() {
    let out = out_dir("individual");
    let cfg = individual(2 * 8192);
    assert_eq!(cfg.networks(), 2);
    let untrained = Run::new(cfg.clone(), opts(&out, false, None)).unwrap();
    let init: Vec<Vec<f32>> = untrained
        .networks()
        .iter()
        .map(|p| p.as_slice().to_vec())
        .collect();
    let mut run = Run::new(cfg, opts(&out, false, None)).unwrap();
    let s = run.run().unwrap();
    let nets = run.networks();
    assert_eq!(nets.len(), 2);
    assert_ne!(
        nets[0].as_slice(),
        nets[1].as_slice(),
        "the slots' networks differ"
    );
    for (k, p) in nets.iter().enumerate() {
        assert_ne!(
            p.as_slice(),
            init[k].as_slice(),
            "network {k} was never updated"
        );
    }
    // One file per slot, a manifest, no shared policy file.
    assert_eq!(s.slot_policies.len(), 2);
    assert!(s.policy.ends_with(SLOTS_MANIFEST));
    assert!(!out.join("policy.safetensors").exists());
    let files = policies_in(&out, 2);
    for (f, p) in files.iter().zip(run.policies()) {
        assert_eq!(f.tensors, p.tensors);
    }
    // The manifest evaluates slot by slot on the shared held-out episodes.
    let st = portpilot_sim::stage::by_name("2a").unwrap();
    let (summary, _) = evaluate_artefact(
        &out.join(SLOTS_MANIFEST),
        &Source::Stage(st),
        8,
        99,
        2,
        &WorldConfig::default(),
    )
    .unwrap();
    assert_eq!(summary.episodes, 8);
    let _ = std::fs::remove_dir_all(&out);
}
