//! Tests of the network: gradients of every tensor and of the initial state against
//! f64 central finite differences of the independent reference forward, forward
//! against the reference, step against forward, sharded against single-threaded,
//! initialisation, and policy-file round trips.

use super::gaussian;
use super::reference::{self, RefInput};
use super::*;
use portpilot_protocol::policy::{Architecture, Expect, Policy, PolicyError, Provenance};
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM, ObservationLayout, TICK_PERIOD_NS};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn arch(e: u32, h: u32, f1: u32, f2: u32) -> Architecture {
    Architecture::new(OBS_DIM as u32, e, h, [f1, f2], ACTION_DIM as u32)
}

fn full_arch() -> Architecture {
    arch(128, 128, 128, 128)
}

/// Weights uniform in `+-1.5 / sqrt(fan_in)`, vectors uniform in `+-0.5`: away from the
/// initialisation's special values (zero biases, tiny actor) so every path is exercised.
fn random_params(a: &Architecture, seed: u64) -> Params {
    let mut p = Params::zeros(a);
    let mut rng = Pcg64::seed_from_u64(seed);
    for id in TensorId::ALL {
        let shape = p.layout().shape(id).to_vec();
        let scale = if shape.len() == 2 {
            1.5 / (shape[1] as f32).sqrt()
        } else {
            0.5
        };
        for v in p.tensor_mut(id) {
            *v = scale * rng.random_range(-1.0f32..1.0);
        }
    }
    p
}

/// A random minibatch with a reset in the middle of sequence 1 (if `T > 2`) and at the
/// first step of sequence 2 (if `B > 2`).
struct Problem {
    t: usize,
    b: usize,
    obs: Vec<f32>,
    first: Vec<bool>,
    h0: Vec<f32>,
    c0: Vec<f32>,
}

impl Problem {
    fn random(d: Dims, t: usize, b: usize, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut u = |n: usize, s: f32| -> Vec<f32> {
            (0..n).map(|_| s * rng.random_range(-1.0f32..1.0)).collect()
        };
        let obs = u(t * b * d.i0, 1.0);
        let h0 = u(b * d.h, 0.8);
        let c0 = u(b * d.h, 1.5);
        let mut first = vec![false; t * b];
        if t > 2 && b > 1 {
            first[2 * b + 1] = true;
        }
        if b > 2 {
            first[2] = true;
        }
        Self {
            t,
            b,
            obs,
            first,
            h0,
            c0,
        }
    }

    fn seqs(&self) -> Sequences<'_> {
        Sequences {
            t: self.t,
            b: self.b,
            obs: &self.obs,
            first: &self.first,
            h0: &self.h0,
            c0: &self.c0,
        }
    }

    fn ref_input(&self) -> RefInput {
        let f = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        RefInput {
            t: self.t,
            b: self.b,
            obs: f(&self.obs),
            first: self.first.clone(),
            h0: f(&self.h0),
            c0: f(&self.c0),
        }
    }
}

fn to_f64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

/// The random scalar loss `L = sum w_m . mean + sum w_v . value + w_s . log_std`.
struct Loss {
    w_m: Vec<f32>,
    w_v: Vec<f32>,
    w_s: Vec<f32>,
}

impl Loss {
    fn random(d: Dims, n: usize, seed: u64) -> Self {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut u =
            |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
        Self {
            w_m: u(n * d.a),
            w_v: u(n),
            w_s: u(d.a),
        }
    }

    fn reference(&self, layout: &Layout, p: &[f64], input: &RefInput) -> f64 {
        let out = reference::forward(layout, p, input);
        let dot = |w: &[f32], x: &[f64]| -> f64 {
            w.iter().zip(x).map(|(&w, &x)| f64::from(w) * x).sum()
        };
        dot(&self.w_m, &out.mean)
            + dot(&self.w_v, &out.value)
            + dot(&self.w_s, &p[layout.range(TensorId::ActorLogStd)])
    }
}

/// Tolerance of the gradient check, per element: `|analytic - numeric| <= ABS + REL *
/// |numeric|`. The analytic gradient is f32 arithmetic (sums of O(100) products of O(1)
/// terms: ~1e-6 relative rounding); the numeric one is f64 central differences with
/// step 1e-6 (truncation ~1e-12, cancellation ~1e-10), so the tolerance is all f32.
const GRAD_ABS_TOL: f64 = 1e-5;
const GRAD_REL_TOL: f64 = 1e-3;

/// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
/// result would read as an error of 0 and pass the check.
fn worse(worst: f64, err: f64) -> f64 {
    if err.is_nan() || err > worst {
        err
    } else {
        worst
    }
}

/// Worst `|a - r| / (ABS + REL |r|)` over the elements (pass iff <= 1), with the
/// worst element's index, and the largest absolute error.
fn grad_error(analytic: &[f32], numeric: &[f64]) -> (f64, usize, f64) {
    let mut worst = (0.0, 0, 0.0);
    for (k, (&a, &r)) in analytic.iter().zip(numeric).enumerate() {
        let err = (f64::from(a) - r).abs();
        let ratio = err / (GRAD_ABS_TOL + GRAD_REL_TOL * r.abs());
        if ratio.is_nan() || ratio > worst.0 {
            worst.0 = ratio;
            worst.1 = k;
        }
        worst.2 = worse(worst.2, err);
    }
    worst
}

/// Central differences of `f` at `x` for each coordinate.
fn numeric_grad(x: &[f64], mut f: impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    const STEP: f64 = 1e-6;
    let mut x = x.to_vec();
    (0..x.len())
        .map(|k| {
            let x0 = x[k];
            x[k] = x0 + STEP;
            let up = f(&x);
            x[k] = x0 - STEP;
            let down = f(&x);
            x[k] = x0;
            (up - down) / (2.0 * STEP)
        })
        .collect()
}

/// Analytic gradients of the loss: `(grads, d_h0, d_c0)`.
fn analytic(p: &Params, prob: &Problem, loss: &Loss) -> (Grads, Vec<f32>, Vec<f32>) {
    let mut cache = Cache::new(p.dims());
    forward(p, &prob.seqs(), &mut cache);
    let mut g = p.zeros_like();
    let sg = backward(p, &mut cache, &loss.w_m, &loss.w_v, &loss.w_s, &mut g);
    let (dh, dc) = (sg.d_h0.to_vec(), sg.d_c0.to_vec());
    (g, dh, dc)
}

/// Checks every tensor and `h0`, `c0`; returns `(name, worst ratio, worst abs error)`.
fn gradient_check(
    p: &Params,
    prob: &Problem,
    loss: &Loss,
    g: &Grads,
    dh: &[f32],
    dc: &[f32],
) -> Vec<(String, f64, f64)> {
    let layout = p.layout();
    let p64 = to_f64(p.as_slice());
    let input = prob.ref_input();
    let mut report = Vec::new();
    for id in TensorId::ALL {
        if !layout.has(id) {
            continue;
        }
        let r = layout.range(id);
        let numeric = numeric_grad(&p64[r.clone()], |x| {
            let mut q = p64.clone();
            q[r.clone()].copy_from_slice(x);
            loss.reference(layout, &q, &input)
        });
        let (ratio, _, abs) = grad_error(g.tensor(id), &numeric);
        report.push((id.name().to_string(), ratio, abs));
    }
    let h0 = input.h0.clone();
    let num_h0 = numeric_grad(&h0, |x| {
        let mut inp = prob.ref_input();
        inp.h0 = x.to_vec();
        loss.reference(layout, &p64, &inp)
    });
    let (ratio, _, abs) = grad_error(dh, &num_h0);
    report.push(("h0".to_string(), ratio, abs));
    let num_c0 = numeric_grad(&input.c0, |x| {
        let mut inp = prob.ref_input();
        inp.c0 = x.to_vec();
        loss.reference(layout, &p64, &inp)
    });
    let (ratio, _, abs) = grad_error(dc, &num_c0);
    report.push(("c0".to_string(), ratio, abs));
    report
}

fn assert_gradients_match(a: &Architecture, seed: u64) {
    let p = random_params(a, seed);
    let d = p.dims();
    let (t, b) = (5, 3);
    let prob = Problem::random(d, t, b, seed + 1);
    let loss = Loss::random(d, t * b, seed + 2);
    let (g, dh, dc) = analytic(&p, &prob, &loss);
    let report = gradient_check(&p, &prob, &loss, &g, &dh, &dc);
    for (name, ratio, abs) in &report {
        println!("{name:>18}: worst err/tol {ratio:.3}, max abs err {abs:.2e}");
    }
    for (name, ratio, abs) in &report {
        assert!(
            *ratio <= 1.0,
            "gradient of {name} off: err/tol {ratio}, abs {abs}"
        );
    }
    // The reset at step 0 of sequence 2 cuts it off from its initial state entirely.
    assert!(dh[2 * d.h..3 * d.h].iter().all(|&x| x == 0.0));
    assert!(dc[2 * d.h..3 * d.h].iter().all(|&x| x == 0.0));
}

#[test]
fn gradients_of_every_tensor_and_the_initial_state_match_finite_differences() {
    assert_gradients_match(&arch(5, 4, 3, 3), 11);
}

#[test]
fn gradients_match_finite_differences_without_encoder() {
    assert_gradients_match(&arch(0, 4, 3, 3), 23);
}

#[test]
fn gradient_check_catches_a_wrong_gradient() {
    let a = arch(5, 4, 3, 3);
    let p = random_params(&a, 5);
    let d = p.dims();
    let prob = Problem::random(d, 5, 3, 6);
    let loss = Loss::random(d, 15, 7);
    let (mut g, dh, dc) = analytic(&p, &prob, &loss);
    // The largest forget-gate weight gradient 2 % off must be caught.
    let forget = d.h * d.h..2 * d.h * d.h;
    let w = g.tensor_mut(TensorId::LstmWeightHh);
    let k = forget
        .max_by(|&a, &b| w[a].abs().total_cmp(&w[b].abs()))
        .unwrap_or(0);
    w[k] *= 1.02;
    let report = gradient_check(&p, &prob, &loss, &g, &dh, &dc);
    let hh = report.iter().find(|r| r.0 == "lstm.weight_hh");
    assert!(hh.is_some_and(|r| r.1 > 1.0), "{report:?}");
}

#[test]
fn backward_accumulates_into_the_gradient_arena() {
    let p = random_params(&arch(5, 4, 3, 3), 3);
    let d = p.dims();
    let prob = Problem::random(d, 4, 2, 4);
    let loss = Loss::random(d, 8, 5);
    let mut cache = Cache::new(d);
    forward(&p, &prob.seqs(), &mut cache);
    let mut g1 = p.zeros_like();
    backward(&p, &mut cache, &loss.w_m, &loss.w_v, &loss.w_s, &mut g1);
    let mut g2 = g1.clone();
    backward(&p, &mut cache, &loss.w_m, &loss.w_v, &loss.w_s, &mut g2);
    for (a, b) in g1.as_slice().iter().zip(g2.as_slice()) {
        assert!((2.0 * a - b).abs() <= 1e-6 * a.abs().max(1.0));
    }
}

#[test]
fn forward_matches_the_f64_reference() {
    for a in [arch(5, 4, 3, 3), arch(0, 6, 5, 4), full_arch()] {
        let p = random_params(&a, 31);
        let d = p.dims();
        let prob = Problem::random(d, 7, 4, 32);
        let mut cache = Cache::new(d);
        let out = forward(&p, &prob.seqs(), &mut cache);
        let r = reference::forward(p.layout(), &to_f64(p.as_slice()), &prob.ref_input());
        let pairs = [
            (out.mean, &r.mean),
            (out.value, &r.value),
            (out.h_last, &r.h_last),
            (out.c_last, &r.c_last),
        ];
        let mut worst = 0.0f64;
        for (x, y) in pairs {
            assert_eq!(x.len(), y.len());
            for (&x, &y) in x.iter().zip(y) {
                worst = worse(worst, (f64::from(x) - y).abs());
            }
        }
        println!("{:?}: max |f32 - f64| = {worst:.2e}", a.layers);
        assert!(worst <= 1e-5, "forward off the reference by {worst}");
    }
}

#[test]
fn step_equals_forward_with_one_time_step_exactly() {
    let p = random_params(&full_arch(), 41);
    let d = p.dims();
    let b = 6;
    let mut prob = Problem::random(d, 1, b, 42);
    prob.first.fill(false);
    let mut cache = Cache::new(d);
    let out = forward(&p, &prob.seqs(), &mut cache);
    let mut ws = StepWorkspace::new(d, b);
    let (mut h, mut c) = (prob.h0.clone(), prob.c0.clone());
    let (mean, value) = ws.step(&p, &prob.obs, &mut h, &mut c);
    assert_eq!(mean, out.mean);
    assert_eq!(value, out.value);
    assert_eq!(h, out.h_last);
    assert_eq!(c, out.c_last);
}

#[test]
fn step_by_step_equals_batched_forward_including_resets() {
    for a in [full_arch(), arch(0, 16, 8, 8)] {
        let p = random_params(&a, 51);
        let d = p.dims();
        let (t, b) = (12, 5);
        let mut prob = Problem::random(d, t, b, 52);
        prob.first[7 * b + 4] = true;
        prob.first[9 * b] = true;
        let mut cache = Cache::new(d);
        let out = forward(&p, &prob.seqs(), &mut cache);
        let mut ws = StepWorkspace::new(d, b);
        let (mut h, mut c) = (prob.h0.clone(), prob.c0.clone());
        let mut worst = 0.0f64;
        for s in 0..t {
            reset_state(&prob.first[s * b..(s + 1) * b], &mut h, &mut c);
            let (mean, value) = ws.step(
                &p,
                &prob.obs[s * b * d.i0..(s + 1) * b * d.i0],
                &mut h,
                &mut c,
            );
            let m_ref = &out.mean[s * b * d.a..(s + 1) * b * d.a];
            let v_ref = &out.value[s * b..(s + 1) * b];
            for (x, y) in mean.iter().zip(m_ref).chain(value.iter().zip(v_ref)) {
                worst = worse(worst, f64::from((x - y).abs()));
            }
        }
        for (x, y) in h.iter().zip(out.h_last).chain(c.iter().zip(out.c_last)) {
            worst = worse(worst, f64::from((x - y).abs()));
        }
        println!("{:?}: step vs batched max diff {worst:.2e}", a.layers);
        assert!(
            worst <= 1e-5,
            "step-by-step differs from batched by {worst}"
        );
    }
}

#[test]
fn resets_cut_the_sequence_off_from_its_past() {
    // Changing the observations before a reset changes nothing at or after it.
    let p = random_params(&arch(5, 4, 3, 3), 61);
    let d = p.dims();
    let prob = Problem::random(d, 5, 3, 62); // reset at t = 2 in sequence 1
    let mut cache = Cache::new(d);
    let before = forward(&p, &prob.seqs(), &mut cache).mean.to_vec();
    let mut other = Problem::random(d, 5, 3, 62);
    for s in 0..2 {
        let n = s * 3 + 1;
        other.obs[n * d.i0..(n + 1) * d.i0].fill(0.7);
    }
    other.h0[d.h..2 * d.h].fill(-0.3);
    let after = forward(&p, &other.seqs(), &mut cache).mean.to_vec();
    for s in 2..5 {
        let n = s * 3 + 1;
        assert_eq!(
            before[n * d.a..(n + 1) * d.a],
            after[n * d.a..(n + 1) * d.a]
        );
    }
    assert_ne!(before[d.a..2 * d.a], after[d.a..2 * d.a]);
}

#[test]
fn sharded_forward_backward_equals_single_threaded() {
    let p = random_params(&arch(16, 12, 8, 8), 71);
    let d = p.dims();
    for (t, b) in [(6, 7), (3, 1)] {
        let prob = Problem::random(d, t, b, 72);
        let loss = Loss::random(d, t * b, 73);
        let mut cache = Cache::new(d);
        let out = forward(&p, &prob.seqs(), &mut cache);
        let (mean, value) = (out.mean.to_vec(), out.value.to_vec());
        let (hl, cl) = (out.h_last.to_vec(), out.c_last.to_vec());
        let mut g = p.zeros_like();
        let sg = backward(&p, &mut cache, &loss.w_m, &loss.w_v, &loss.w_s, &mut g);
        let (dh, dc) = (sg.d_h0.to_vec(), sg.d_c0.to_vec());

        let mut net = ShardedNet::new(&p, 2);
        let close = |x: &[f32], y: &[f32], tol: f32| {
            assert_eq!(x.len(), y.len());
            for (a, b) in x.iter().zip(y) {
                assert!((a - b).abs() <= tol * (1.0 + b.abs()), "{a} vs {b}");
            }
        };
        for _round in 0..2 {
            let o = net.forward(&p, &prob.seqs());
            close(o.mean, &mean, 1e-6);
            close(o.value, &value, 1e-6);
            close(o.h_last, &hl, 1e-6);
            close(o.c_last, &cl, 1e-6);
            let mut g2 = p.zeros_like();
            let sg2 = net.backward(&p, &loss.w_m, &loss.w_v, &loss.w_s, &mut g2);
            close(sg2.d_h0, &dh, 1e-6);
            close(sg2.d_c0, &dc, 1e-6);
            close(g2.as_slice(), g.as_slice(), 1e-5);
        }
    }
}

#[test]
fn layout_is_the_policy_files_tensor_order() {
    for a in [full_arch(), arch(0, 8, 4, 4)] {
        let layout = Layout::new(&a);
        let mut offset = 0;
        for (name, shape) in a.tensor_specs() {
            let id = TensorId::from_name(name).expect("known tensor");
            let n: usize = shape.iter().product();
            assert_eq!(layout.range(id), offset..offset + n, "{name}");
            assert_eq!(layout.shape(id), shape.as_slice());
            offset += n;
        }
        assert_eq!(layout.len(), offset);
        let p = Params::zeros(&a);
        let v = p.views();
        assert_eq!(v.w_hh.len(), 4 * a.hidden as usize * a.hidden as usize);
        assert_eq!(v.w_enc.len(), (a.encoder_dim * a.obs_dim) as usize);
    }
}

fn gram_error(w: &[f32], rows: usize, cols: usize, gain: f32) -> f64 {
    // Rows orthonormal (W W^T) if rows <= cols, else columns (W^T W): take the vectors
    // that must be orthonormal as the rows of `v [k, n]`.
    let (k, n) = (rows.min(cols), rows.max(cols));
    let v: Vec<f64> = if rows <= cols {
        w.iter().map(|&x| f64::from(x)).collect()
    } else {
        (0..cols)
            .flat_map(|c| (0..rows).map(move |r| f64::from(w[r * cols + c])))
            .collect()
    };
    let g2 = f64::from(gain) * f64::from(gain);
    let mut worst = 0.0f64;
    for a in 0..k {
        for b in 0..k {
            let dot: f64 = (0..n).map(|j| v[a * n + j] * v[b * n + j]).sum();
            let want = if a == b { g2 } else { 0.0 };
            worst = worse(worst, (dot - want).abs() / g2);
        }
    }
    worst
}

#[test]
fn init_is_orthogonal_with_the_configured_gains() {
    for a in [full_arch(), arch(5, 4, 3, 3), arch(0, 16, 64, 8)] {
        let p = Params::init(&a, 7);
        let cfg = InitConfig::default();
        let gains = [
            (TensorId::EncoderWeight, cfg.hidden_gain),
            (TensorId::LstmWeightIh, cfg.lstm_gain),
            (TensorId::LstmWeightHh, cfg.lstm_gain),
            (TensorId::Fc1Weight, cfg.hidden_gain),
            (TensorId::Fc2Weight, cfg.hidden_gain),
            (TensorId::ActorMeanWeight, cfg.actor_gain),
            (TensorId::CriticWeight, cfg.critic_gain),
        ];
        for (id, gain) in gains {
            if !p.layout().has(id) {
                continue;
            }
            let s = p.layout().shape(id);
            let err = gram_error(p.tensor(id), s[0], s[1], gain);
            assert!(err < 1e-5, "{} not orthogonal: {err}", id.name());
        }
        let d = p.dims();
        let b = p.tensor(TensorId::LstmBias);
        assert!(b[..d.h].iter().all(|&x| x == 0.0));
        assert!(b[d.h..2 * d.h].iter().all(|&x| x == 1.0));
        assert!(b[2 * d.h..].iter().all(|&x| x == 0.0));
        for id in [
            TensorId::EncoderBias,
            TensorId::Fc1Bias,
            TensorId::Fc2Bias,
            TensorId::ActorMeanBias,
            TensorId::CriticBias,
        ] {
            assert!(p.tensor(id).iter().all(|&x| x == 0.0), "{}", id.name());
        }
        assert!(p.tensor(TensorId::ActorLogStd).iter().all(|&x| x == -0.5));
    }
}

#[test]
fn init_is_seeded_and_configurable() {
    let a = arch(8, 8, 8, 8);
    assert_eq!(Params::init(&a, 1), Params::init(&a, 1));
    assert_ne!(Params::init(&a, 1), Params::init(&a, 2));
    let cfg = InitConfig {
        log_std: -1.25,
        forget_bias: 0.0,
        ..InitConfig::default()
    };
    let p = Params::init_with(&a, &cfg, 1);
    assert!(p.tensor(TensorId::ActorLogStd).iter().all(|&x| x == -1.25));
    assert!(p.tensor(TensorId::LstmBias).iter().all(|&x| x == 0.0));
    // A wrong orientation would make the wide actor matrix's columns, not rows,
    // orthonormal; check the gain actually lands on the rows.
    let w = Params::init(&full_arch(), 3);
    let mu = w.tensor(TensorId::ActorMeanWeight);
    let row0: f32 = mu[..128].iter().map(|x| x * x).sum();
    assert!((row0.sqrt() - 0.01).abs() < 1e-6);
}

#[test]
fn policy_file_round_trip_preserves_the_arena_exactly() {
    for a in [full_arch(), arch(0, 8, 4, 4)] {
        let p = random_params(&a, 81);
        let prov = Provenance {
            command: "portpilot-trainer train".to_string(),
            seed: 81,
            steps: 12_345,
            git_rev: "unknown".to_string(),
        };
        let policy = p.to_policy(
            TICK_PERIOD_NS,
            ObservationLayout::CURRENT,
            ActionSpec::default(),
            prov,
        );
        let names: Vec<&str> = policy.tensors.iter().map(|t| t.0).collect();
        let spec_names: Vec<&str> = a.tensor_specs().iter().map(|t| t.0).collect();
        assert_eq!(names, spec_names);
        let bytes = policy.to_bytes().expect("valid policy");
        let back = Policy::from_bytes(&bytes, &Expect::default()).expect("readable");
        let q = Params::from_policy(&back).expect("consistent");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(p.as_slice()), bits(q.as_slice()));
        assert_eq!(p, q);
    }
}

#[test]
fn from_policy_refuses_a_tensor_of_the_wrong_size() {
    let p = random_params(&arch(4, 4, 4, 4), 1);
    let mut policy = p.to_policy(
        TICK_PERIOD_NS,
        ObservationLayout::CURRENT,
        ActionSpec::default(),
        Provenance::default(),
    );
    policy.tensors[3].1.pop();
    assert!(matches!(
        Params::from_policy(&policy),
        Err(PolicyError::WrongShape { .. })
    ));
}

#[test]
fn gaussian_log_prob_and_entropy_match_closed_forms_and_gradients() {
    let a = [0.3f32, -1.2];
    let mean = [0.1f32, -0.4];
    let log_std = [-0.5f32, 0.2];
    // Closed form in f64.
    let mut want = 0.0f64;
    for j in 0..2 {
        let s = f64::from(log_std[j]).exp();
        let z = (f64::from(a[j]) - f64::from(mean[j])) / s;
        want += -0.5 * z * z - s.ln() - (2.0 * std::f64::consts::PI).sqrt().ln();
    }
    assert!((f64::from(gaussian::log_prob(&a, &mean, &log_std)) - want).abs() < 1e-6);
    let ent_want: f64 = log_std
        .iter()
        .map(|&l| 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + f64::from(l))
        .sum();
    assert!((f64::from(gaussian::entropy(&log_std)) - ent_want).abs() < 1e-6);

    // Gradients against central differences (f32 function, step 1e-2: the function is
    // smooth and O(1), truncation ~1e-5).
    let (mut dm, mut dl) = ([0.0f32; 2], [0.0f32; 2]);
    gaussian::log_prob_backward(&a, &mean, &log_std, 2.0, &mut dm, &mut dl);
    let h = 1e-2f32;
    for j in 0..2 {
        let (mut up, mut down) = (mean, mean);
        up[j] += h;
        down[j] -= h;
        let num = 2.0
            * (gaussian::log_prob(&a, &up, &log_std) - gaussian::log_prob(&a, &down, &log_std))
            / (2.0 * h);
        assert!((num - dm[j]).abs() < 1e-3, "d mean {j}: {num} vs {}", dm[j]);
        let (mut up, mut down) = (log_std, log_std);
        up[j] += h;
        down[j] -= h;
        let num = 2.0 * (gaussian::log_prob(&a, &mean, &up) - gaussian::log_prob(&a, &mean, &down))
            / (2.0 * h);
        assert!(
            (num - dl[j]).abs() < 1e-3,
            "d log_std {j}: {num} vs {}",
            dl[j]
        );
    }
    let mut de = [0.5f32; 2];
    gaussian::entropy_backward(-0.25, &mut de);
    assert_eq!(de, [0.25, 0.25]);
}

#[test]
fn gaussian_samples_have_the_policys_moments() {
    let mut rng = Pcg64::seed_from_u64(9);
    let (mean, log_std) = ([0.5f32, -1.0], [-0.5f32, 0.3]);
    let n = 40_000;
    let (mut s1, mut s2) = ([0.0f64; 2], [0.0f64; 2]);
    let mut out = [0.0f32; 2];
    for _ in 0..n {
        gaussian::sample(&mean, &log_std, &mut rng, &mut out);
        for j in 0..2 {
            s1[j] += f64::from(out[j]);
            s2[j] += f64::from(out[j]).powi(2);
        }
    }
    for j in 0..2 {
        let m = s1[j] / n as f64;
        let sd = (s2[j] / n as f64 - m * m).sqrt();
        let want_sd = f64::from(log_std[j]).exp();
        // 5 standard errors.
        assert!((m - f64::from(mean[j])).abs() < 5.0 * want_sd / (n as f64).sqrt());
        assert!((sd / want_sd - 1.0).abs() < 5.0 / (2.0 * n as f64).sqrt());
    }
}
