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
