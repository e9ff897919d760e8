//! Learning and resumption at the trainer's boundary: a small stage is learned far
//! above what the untrained policy reaches on held-out episodes, and a run killed
//! mid-way and resumed ends with the same counters and the same policy.

use portpilot_protocol::policy::{Expect, Policy};
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::config::{Curriculum, TrainConfig};
use portpilot_trainer::eval::{Source, evaluate};
use portpilot_trainer::train::{Run, RunOptions};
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

#[test]
fn a_killed_run_resumes_to_the_same_counters_and_policy() {
    let cfg = small(6 * 8192);
    let straight = out_dir("straight");
    let a = Run::new(cfg.clone(), opts(&straight, false, None))
        .unwrap()
        .run()
        .unwrap();
    // Stop after 3 updates (checkpoint at 2), as if killed; resume to the end.
    let killed = out_dir("killed");
    Run::new(cfg.clone(), opts(&killed, false, Some(3)))
        .unwrap()
        .run()
        .unwrap();
    // The final checkpoint of the interrupted sitting is torn, as a kill mid-write would.
    let newest = portpilot_trainer::checkpoint::list(&killed.join("checkpoints"))[0].clone();
    let b = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &b[..b.len() / 3]).unwrap();
    let b = Run::new(cfg, opts(&killed, true, None))
        .unwrap()
        .run()
        .unwrap();
    assert_eq!(
        (a.steps, a.updates, a.episodes),
        (b.steps, b.updates, b.episodes)
    );
    let pa = std::fs::read(straight.join("policy.safetensors")).unwrap();
    let pb = std::fs::read(killed.join("policy.safetensors")).unwrap();
    let (pa, pb) = (
        Policy::from_bytes(&pa, &Expect::default()).unwrap(),
        Policy::from_bytes(&pb, &Expect::default()).unwrap(),
    );
    assert_eq!(
        pa.tensors, pb.tensors,
        "resumed weights differ from the uninterrupted run"
    );
    let _ = std::fs::remove_dir_all(&straight);
    let _ = std::fs::remove_dir_all(&killed);
}
