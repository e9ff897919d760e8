//! The shipped policy (`policies/default.safetensors`, trained by the README's default
//! command) loads with every check on, and navigates on a fixed set of held-out
//! episodes as its committed evaluation says.

use portpilot_protocol::policy::{Expect, Policy};
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::eval::{Source, evaluate};

fn shipped() -> Policy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/default.safetensors"
    );
    let bytes = std::fs::read(path).expect("policies/default.safetensors is committed");
    Policy::from_bytes(&bytes, &Expect::default())
        .expect("the shipped policy passes every load check")
}

#[test]
fn shipped_policy_is_the_default_architecture_with_provenance() {
    let p = shipped();
    assert_eq!(
        p.arch,
        portpilot_trainer::config::TrainConfig::default().architecture()
    );
    assert!(p.provenance.steps >= 5_000_000, "{:?}", p.provenance);
    assert!(p.provenance.command.contains("train"));
}

#[test]
fn shipped_policy_navigates_every_stage() {
    let p = shipped();
    for (stage, episodes, min_success, max_collision) in [
        ("1", 64, 0.9, 0.06),
        ("2", 64, 0.8, 0.15),
        ("3", 64, 0.8, 0.15),
        // Generated harbours no training run has seen.
        ("harbours", 64, 0.85, 0.1),
    ] {
        let st = portpilot_sim::stage::by_name(stage).unwrap();
        let (s, _) = evaluate(
            &p,
            &Source::Stage(st),
            episodes,
            2026,
            2,
            &WorldConfig::default(),
        )
        .unwrap();
        assert!(s.episodes >= episodes as u64);
        assert!(
            s.success_rate >= min_success && s.collision_rate <= max_collision,
            "stage {stage}: success {:.3}, collision {:.3}",
            s.success_rate,
            s.collision_rate
        );
    }
}

#[test]
fn shipped_policy_follows_its_route_through_hand_drawn_harbours() {
    // Harbours no run has trained in, where the straight line to the goal crosses land:
    // the route leads through the entrance, between the piers, round the bends.
    let p = shipped();
    for name in ["dogleg_entrance", "pier_basins", "bend_channel"] {
        let path = format!(
            "{}/../sim/scenarios/harbours/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let sc = portpilot_sim::scenario::from_file(std::path::Path::new(&path)).unwrap();
        let (s, _) = evaluate(
            &p,
            &Source::Scenario(std::sync::Arc::new(sc)),
            8,
            2026,
            2,
            &WorldConfig::default(),
        )
        .unwrap();
        assert!(
            s.success_rate >= 0.85 && s.groundings == 0 && s.leg_progress >= Some(0.9),
            "{name}: success {:.3}, groundings {}, legs {:?}",
            s.success_rate,
            s.groundings,
            s.leg_progress
        );
    }
}
