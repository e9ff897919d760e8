//! Timing of the network kernels at the training sizes (run with
//! `cargo test -p portpilot-trainer --release -- --ignored --nocapture`).
//!
//! Figures: forward + backward of a minibatch of B = 64 sequences x T = 16 steps with
//! E = H = F1 = F2 = 128, single-threaded and split across 2 threads; one rollout step
//! for B = 64 slots (and B = 1 for comparison with the onboard step).

use portpilot_protocol::policy::Architecture;
use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_trainer::net::{
    Cache, Params, Sequences, ShardedNet, StepWorkspace, backward, forward,
};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn inputs(t: usize, b: usize, i0: usize, h: usize) -> (Vec<f32>, Vec<bool>, Vec<f32>, Vec<f32>) {
    let obs = (0..t * b * i0)
        .map(|k| ((k * 7919) % 2003) as f32 / 1001.5 - 1.0)
        .collect();
    let mut first = vec![false; t * b];
    for (k, f) in first.iter_mut().enumerate() {
        *f = k % 37 == 5;
    }
    let h0 = (0..b * h)
        .map(|k| ((k * 31) % 17) as f32 / 17.0 - 0.5)
        .collect();
    let c0 = (0..b * h)
        .map(|k| ((k * 13) % 23) as f32 / 23.0 - 0.5)
        .collect();
    (obs, first, h0, c0)
}

#[test]
#[ignore = "benchmark: run in release with --ignored --nocapture"]
fn bench_forward_backward_and_step() {
    let arch = Architecture::new(OBS_DIM as u32, 128, 128, [128, 128], ACTION_DIM as u32);
    let p = Params::init(&arch, 1);
    let d = p.dims();
    let (t, b) = (16, 64);
    let n = t * b;
    let (obs, first, h0, c0) = inputs(t, b, d.i0, d.h);
    let seq = Sequences {
        t,
        b,
        obs: &obs,
        first: &first,
        h0: &h0,
        c0: &c0,
    };
    let d_mean: Vec<f32> = (0..n * d.a).map(|k| (k % 5) as f32 * 0.1 - 0.2).collect();
    let d_value: Vec<f32> = (0..n).map(|k| (k % 3) as f32 * 0.1 - 0.1).collect();
    let d_log_std = vec![0.01f32; d.a];
    let (ff, bf) = (d.forward_flops(n), d.backward_flops(n));
    let reps = 40;
    println!(
        "minibatch B = {b} x T = {t} (N = {n} rows), I0 = {}, E = H = F = 128",
        d.i0
    );
    println!(
        "  matmul work: forward {:.3} GFLOP, backward {:.3} GFLOP",
        ff / 1e9,
        bf / 1e9
    );

    // Single-threaded.
    let mut cache = Cache::new(d);
    let mut g = p.zeros_like();
    let (mut tf, mut tb) = (Vec::new(), Vec::new());
    for rep in 0..reps + 5 {
        let t0 = Instant::now();
        forward(&p, &seq, &mut cache);
        let t1 = Instant::now();
        backward(&p, &mut cache, &d_mean, &d_value, &d_log_std, &mut g);
        let t2 = Instant::now();
        if rep >= 5 {
            tf.push((t1 - t0).as_secs_f64());
            tb.push((t2 - t1).as_secs_f64());
        }
    }
    let (mf, mb) = (median(tf), median(tb));
    println!(
        "  1 thread : forward {:6.2} ms ({:5.1} GFLOP/s), backward {:6.2} ms ({:5.1} GFLOP/s), total {:6.2} ms ({:5.1} GFLOP/s)",
        mf * 1e3,
        ff / mf / 1e9,
        mb * 1e3,
        bf / mb / 1e9,
        (mf + mb) * 1e3,
        (ff + bf) / (mf + mb) / 1e9
    );

    // Two threads, sequences split.
    let mut net = ShardedNet::new(&p, 2);
    let (mut tf, mut tb) = (Vec::new(), Vec::new());
    for rep in 0..reps + 5 {
        let t0 = Instant::now();
        net.forward(&p, &seq);
        let t1 = Instant::now();
        net.backward(&p, &d_mean, &d_value, &d_log_std, &mut g);
        let t2 = Instant::now();
        if rep >= 5 {
            tf.push((t1 - t0).as_secs_f64());
            tb.push((t2 - t1).as_secs_f64());
        }
    }
    let (sf, sb) = (median(tf), median(tb));
    println!(
        "  2 threads: forward {:6.2} ms ({:5.1} GFLOP/s), backward {:6.2} ms ({:5.1} GFLOP/s), total {:6.2} ms ({:5.1} GFLOP/s), speed-up {:.2}x",
        sf * 1e3,
        ff / sf / 1e9,
        sb * 1e3,
        bf / sb / 1e9,
        (sf + sb) * 1e3,
        (ff + bf) / (sf + sb) / 1e9,
        (mf + mb) / (sf + sb)
    );

    // Rollout steps.
    for b in [64usize, 8, 1] {
        let (obs, _, mut h, mut c) = inputs(1, b, d.i0, d.h);
        let mut ws = StepWorkspace::new(d, b);
        let mut ts = Vec::new();
        for rep in 0..2100 {
            let t0 = Instant::now();
            let (m, _) = ws.step(&p, &obs, &mut h, &mut c);
            std::hint::black_box(m);
            if rep >= 100 {
                ts.push(t0.elapsed().as_secs_f64());
            }
        }
        let ms = median(ts);
        let f = d.forward_flops(b);
        println!(
            "  step B = {b:2}: {:7.1} us ({:5.1} GFLOP/s, {:.2} us per slot)",
            ms * 1e6,
            f / ms / 1e9,
            ms * 1e6 / b as f64
        );
    }
}

/// A replay buffer of `n` synthetic transitions (deterministic, varied values).
fn synthetic_replay(n: usize) -> portpilot_trainer::baselines::replay::Replay {
    let mut r = portpilot_trainer::baselines::replay::Replay::new(n, OBS_DIM, ACTION_DIM);
    let mut obs = vec![0.0f32; OBS_DIM];
    let mut next = vec![0.0f32; OBS_DIM];
    let mut act = vec![0.0f32; ACTION_DIM];
    for k in 0..n {
        for (j, o) in obs.iter_mut().enumerate() {
            *o = ((k * 7919 + j * 104_729) % 2003) as f32 / 1001.5 - 1.0;
        }
        for (j, o) in next.iter_mut().enumerate() {
            *o = ((k * 6151 + j * 3571) % 1999) as f32 / 999.5 - 1.0;
        }
        for (j, a) in act.iter_mut().enumerate() {
            *a = ((k * 31 + j * 17) % 41) as f32 / 20.5 - 1.0;
        }
        let rew = ((k * 13) % 7) as f32 * 0.01 - 0.03;
        r.push(&obs, &act, rew, &next, k % 97 == 0);
    }
    r
}

/// Median wall time of `reps` calls of `step` after `warm` unmeasured ones.
fn median_time(warm: usize, reps: usize, mut step: impl FnMut()) -> f64 {
    let mut ts = Vec::with_capacity(reps);
    for rep in 0..warm + reps {
        let t0 = Instant::now();
        step();
        if rep >= warm {
            ts.push(t0.elapsed().as_secs_f64());
        }
    }
    median(ts)
}

#[test]
#[ignore = "benchmark: run in release with --ignored --nocapture"]
fn bench_off_policy_gradient_steps() {
    use portpilot_trainer::baselines::ddpg::{Ddpg, DdpgConfig};
    use portpilot_trainer::baselines::sac::{Sac, SacConfig};
    let replay = synthetic_replay(20_000);
    println!(
        "off-policy gradient step, batch 256, hidden 3 x 128, O = {OBS_DIM}, A = {ACTION_DIM}"
    );
    for threads in [1usize, 2] {
        let mut sac = Sac::new(&SacConfig {
            threads,
            ..SacConfig::default()
        })
        .expect("default SAC");
        let ts = median_time(20, 300, || {
            std::hint::black_box(sac.gradient_step(&replay));
        });
        let mut ddpg = Ddpg::new(&DdpgConfig {
            threads,
            ..DdpgConfig::default()
        })
        .expect("default DDPG");
        let td = median_time(20, 300, || {
            std::hint::black_box(ddpg.gradient_step(&replay));
        });
        println!(
            "  threads = {threads}: SAC {:6.3} ms, DDPG {:6.3} ms per gradient step",
            ts * 1e3,
            td * 1e3
        );
    }
}
