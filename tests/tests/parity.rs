//! Trainer/onboard parity: the trainer's batched LSTM forward and the onboard batch-1
//! reference give the same actions, values and recurrent states (max abs diff <= 1e-5)
//! over >= 10 000 steps of real simulator episodes, through a policy file written by
//! the trainer and read back by the onboard loader.

use portpilot_onboard::policy::load;
use portpilot_protocol::policy::{Expect, Policy};
use portpilot_protocol::{ACTION_DIM, OBS_DIM, SensorFrame, TICK_PERIOD_NS};
use portpilot_sim::map;
use portpilot_sim::perception::Perception;
use portpilot_sim::stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{World, WorldConfig};
use portpilot_trainer::net::ParamArena;
use portpilot_trainer::net::{Cache, Sequences, forward};
use std::sync::Arc;

const TOL: f32 = 1e-5;

fn shipped() -> Policy {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../policies/default.safetensors"
    );
    let bytes = std::fs::read(path).expect("policies/default.safetensors is committed");
    Policy::from_bytes(&bytes, &Expect::default()).unwrap()
}

/// One USV's observation sequence of a whole episode of `stage`, driven by the onboard
/// network's own actions, with the onboard outputs at every step.
struct Trace {
    obs: Vec<f32>,
    mean: Vec<f32>,
    value: Vec<f32>,
    h: Vec<f32>,
    c: Vec<f32>,
}

fn onboard_episode(bytes: &[u8], stage_name: &str, seed: u64) -> Trace {
    let st = stage::by_name(stage_name).unwrap();
    let m = Arc::new(map::builtin(&st.map).unwrap());
    let mut w = World::new(st, m, WorldConfig::default(), seed);
    let mut net = load(bytes, TICK_PERIOD_NS).unwrap();
    let spec = net.action_spec();
    let mut frame = SensorFrame::default();
    let mut perception = Perception::new();
    let mut o = [0.0f32; OBS_DIM];
    let mut t = Trace {
        obs: Vec::new(),
        mean: Vec::new(),
        value: Vec::new(),
        h: Vec::new(),
        c: Vec::new(),
    };
    // USV 0 is driven by the network; the others cruise straight for their goals.
    while w.usvs[0].active {
        perception.perceive(&mut w, 0, &mut frame, &mut o);
        let (mean, value) = net.step(&o);
        t.obs.extend_from_slice(&o);
        t.mean.extend_from_slice(&mean);
        t.value.push(value);
        t.h = net.hidden_state().to_vec();
        t.c = net.cell_state().to_vec();
        let (yaw, surge) = spec.to_demands(mean);
        let mut demands = vec![Demand {
            yaw_rate: f64::from(yaw),
            surge: f64::from(surge),
        }];
        for u in w.usvs.iter().skip(1) {
            demands.push(portpilot_sim::render::goal_seeking(u, 2.0));
        }
        w.step(&demands);
    }
    t
}

/// The larger of two errors, and NaN if either is: `f32::max` drops a NaN, so a NaN
/// output would read as a difference of 0 and pass the check.
fn worse(worst: f32, err: f32) -> f32 {
    if err.is_nan() || err > worst {
        err
    } else {
        worst
    }
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, worse)
}

#[test]
fn trainer_forward_equals_onboard_step_over_real_episodes() {
    let policy = shipped();
    // Written by the trainer's arena, read by the onboard loader.
    let params = ParamArena::from_policy(&policy).unwrap();
    let bytes = params
        .to_policy(
            TICK_PERIOD_NS,
            policy.layout,
            policy.action,
            policy.provenance.clone(),
        )
        .to_bytes()
        .unwrap();
    let d = params.dims();
    let mut steps = 0usize;
    let mut worst = [0.0f32; 4];
    for (k, stage_name) in [
        "1b", "2b", "3", "3", "2a", "1b", "3", "2b", "3", "3", "1a", "3", "2b", "3", "3", "1b",
        "3", "2b", "3", "3", "2a", "3", "3", "3", "3", "3", "3", "2b", "3", "3",
    ]
    .iter()
    .enumerate()
    {
        let tr = onboard_episode(&bytes, stage_name, 1000 + k as u64);
        let t = tr.value.len();
        steps += t;
        // The whole episode as one sequence (B = 1, reset at step 0).
        let mut first = vec![false; t];
        first[0] = true;
        let zeros = vec![0.0f32; d.h];
        let seq = Sequences {
            t,
            b: 1,
            obs: &tr.obs,
            first: &first,
            h0: &zeros,
            c0: &zeros,
        };
        let mut cache = Cache::new(d);
        let out = forward(&params, &seq, &mut cache);
        let diffs = [
            max_diff(out.mean, &tr.mean),
            max_diff(out.value, &tr.value),
            max_diff(out.h_last, &tr.h),
            max_diff(out.c_last, &tr.c),
        ];
        for (w, x) in worst.iter_mut().zip(diffs) {
            *w = worse(*w, x);
        }
        assert!(
            diffs.iter().all(|&x| x <= TOL),
            "stage {stage_name} episode {k} ({t} steps): mean {:.2e} value {:.2e} h {:.2e} c {:.2e}",
            diffs[0],
            diffs[1],
            diffs[2],
            diffs[3]
        );
        assert_eq!(tr.mean.len(), t * ACTION_DIM);
        if steps >= 10_000 && k >= 8 {
            break;
        }
    }
    assert!(steps >= 10_000, "only {steps} steps");
    eprintln!(
        "parity over {steps} steps: max |d mean| {:.2e}, |d value| {:.2e}, |d h| {:.2e}, |d c| {:.2e}",
        worst[0], worst[1], worst[2], worst[3]
    );
}

/// Issue 19, item 5: the comparison took its maximum with `f32::max`, which drops NaN,
/// so a NaN output read as a difference of 0 and passed. Any non-finite output fails it.
#[test]
fn a_non_finite_output_fails_the_parity_comparison() {
    let within = |a: &[f32], b: &[f32]| max_diff(a, b) <= TOL;
    assert!(within(&[0.5, -1.0], &[0.5, -1.0]));
    assert!(!within(&[f32::NAN, 1.0], &[0.0, 1.0]), "NaN first");
    assert!(
        !within(&[1.0, f32::NAN, 2.0], &[1.0, 0.0, 2.0]),
        "NaN inside"
    );
    assert!(
        !within(&[f32::INFINITY], &[f32::INFINITY]),
        "inf - inf is NaN"
    );
    assert!(!within(&[0.0], &[f32::NEG_INFINITY]));
}
