//! The baselines at the trainer's boundary: the MLP's backward against finite
//! differences of an independent f64 forward, the squashed-Gaussian head's backward, the
//! replay ring's wraparound, seeded determinism, SAC, DDPG and plain PPO each learning
//! stage 1a far above a random policy on held-out episodes (the evaluation every method
//! shares, `eval::evaluate_pilot`), their outputs written and loaded back as pilots, and
//! the no-allocation contract of the MLP kernels and of whole SAC and DDPG gradient steps.
//!
//! Counting allocations needs a global allocator, which is `unsafe` to implement; counts
//! are per thread, so other tests running concurrently do not disturb them.
#![allow(unsafe_code)]

use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_sim::metrics::Summary;
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::baselines::ddpg::{self, DdpgConfig, Noise};
use portpilot_trainer::baselines::mlp::{Activation, Init, Mlp};
use portpilot_trainer::baselines::ppo_mlp::{self, PpoMlpConfig};
use portpilot_trainer::baselines::replay::{Minibatch, Replay};
use portpilot_trainer::baselines::runner::{self, BaselineConfig};
use portpilot_trainer::baselines::sac::{self, SacConfig, squashed_backward, squashed_sample};
use portpilot_trainer::baselines::{MetricsRow, RandomPilot, to_csv};
use portpilot_trainer::eval::{Pilot, Source, evaluate_pilot, load_pilot};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Instant;

/// The larger of two errors, and NaN if either is: `f64::max` drops a NaN, so a NaN
/// result would read as an error of 0 and pass the check.
fn worse(worst: f64, err: f64) -> f64 {
    if err.is_nan() || err > worst {
        err
    } else {
        worst
    }
}

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.with(Cell::get);
    f();
    ALLOCS.with(Cell::get) - before
}

/// The forward of an MLP written independently, in f64, from its documented layout.
fn reference_forward(sizes: &[usize], act: Activation, p: &[f64], x: &[f64]) -> Vec<f64> {
    let mut cur = x.to_vec();
    let mut off = 0;
    let layers = sizes.len() - 1;
    for l in 0..layers {
        let (k, m) = (sizes[l], sizes[l + 1]);
        let w = &p[off..off + m * k];
        let b = &p[off + m * k..off + m * k + m];
        off += m * k + m;
        let mut next = vec![0.0; m];
        for (o, nv) in next.iter_mut().enumerate() {
            let z: f64 = b[o] + (0..k).map(|i| w[o * k + i] * cur[i]).sum::<f64>();
            *nv = if l + 1 == layers {
                z
            } else {
                match act {
                    Activation::Relu => z.max(0.0),
                    Activation::Tanh => z.tanh(),
                }
            };
        }
        cur = next;
    }
    cur
}

/// `L = sum_{r, o} c[r, o] y[r, o]` of the reference over every row.
fn reference_loss(sizes: &[usize], act: Activation, p: &[f64], x: &[f64], c: &[f64]) -> f64 {
    let (i0, out) = (sizes[0], sizes[sizes.len() - 1]);
    let rows = x.len() / i0;
    (0..rows)
        .map(|r| {
            let y = reference_forward(sizes, act, p, &x[r * i0..(r + 1) * i0]);
            y.iter()
                .zip(&c[r * out..(r + 1) * out])
                .map(|(a, b)| a * b)
                .sum::<f64>()
        })
        .sum()
}

#[test]
fn mlp_backward_matches_finite_differences_of_an_f64_reference() {
    let sizes = [7usize, 9, 8, 3];
    let rows = 5;
    for (act, init) in [
        (Activation::Relu, Init::FanInUniform),
        (Activation::Tanh, Init::XavierUniform),
    ] {
        let net = Mlp::new(&sizes, act, init, None, 42);
        assert_eq!(net.n_params(), 7 * 9 + 9 + 9 * 8 + 8 + 8 * 3 + 3);
        let mut rng = Pcg64::seed_from_u64(7);
        let x: Vec<f32> = (0..rows * 7)
            .map(|_| rng.random_range(-1.5f32..1.5))
            .collect();
        let c: Vec<f32> = (0..rows * 3)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let mut cache = net.cache(rows);
        let y = net.forward(&x, rows, &mut cache).to_vec();
        let p64: Vec<f64> = net.params().iter().map(|&v| f64::from(v)).collect();
        let x64: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
        let c64: Vec<f64> = c.iter().map(|&v| f64::from(v)).collect();
        for r in 0..rows {
            let yr = reference_forward(&sizes, act, &p64, &x64[r * 7..(r + 1) * 7]);
            for o in 0..3 {
                assert!((f64::from(y[r * 3 + o]) - yr[o]).abs() < 1e-5, "forward");
            }
        }
        let mut grads = vec![0.0f32; net.n_params()];
        let mut d_in = vec![0.0f32; rows * 7];
        net.backward(&mut cache, &c, Some(&mut grads), Some(&mut d_in));
        let h = 1e-6;
        let mut worst = 0.0f64;
        for k in 0..p64.len() {
            let (mut pp, mut pm) = (p64.clone(), p64.clone());
            pp[k] += h;
            pm[k] -= h;
            let fd = (reference_loss(&sizes, act, &pp, &x64, &c64)
                - reference_loss(&sizes, act, &pm, &x64, &c64))
                / (2.0 * h);
            let err = (f64::from(grads[k]) - fd).abs() / (1.0 + fd.abs());
            worst = worse(worst, err);
        }
        for k in 0..x64.len() {
            let (mut xp, mut xm) = (x64.clone(), x64.clone());
            xp[k] += h;
            xm[k] -= h;
            let fd = (reference_loss(&sizes, act, &p64, &xp, &c64)
                - reference_loss(&sizes, act, &p64, &xm, &c64))
                / (2.0 * h);
            let err = (f64::from(d_in[k]) - fd).abs() / (1.0 + fd.abs());
            worst = worse(worst, err);
        }
        assert!(worst < 1e-4, "{act:?}: worst gradient error {worst:.2e}");
        // Accumulation: a second backward adds the same gradient again.
        let once = grads.clone();
        net.backward(&mut cache, &c, Some(&mut grads), None);
        for (a, b) in grads.iter().zip(&once) {
            assert!((a - 2.0 * b).abs() <= 1e-5 * (1.0 + b.abs()));
        }
    }
}

#[test]
fn squashed_gaussian_backward_matches_finite_differences() {
    let a_dim = ACTION_DIM;
    let mut rng = Pcg64::seed_from_u64(3);
    for _ in 0..20 {
        let head: Vec<f32> = (0..2 * a_dim)
            .map(|_| rng.random_range(-1.2f32..1.2))
            .collect();
        let eps: Vec<f32> = (0..a_dim).map(|_| rng.random_range(-2.0f32..2.0)).collect();
        let c: Vec<f32> = (0..a_dim).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let d_logp = 0.37f32;
        // L = c . a + d_logp * logp, written independently in f64.
        let loss = |hd: &[f64]| {
            let (lo, hi) = (f64::from(sac::LOG_STD_MIN), f64::from(sac::LOG_STD_MAX));
            let mut l = 0.0;
            for j in 0..a_dim {
                let ls = lo + 0.5 * (hi - lo) * (hd[a_dim + j].tanh() + 1.0);
                let e = f64::from(eps[j]);
                let a = (hd[j] + ls.exp() * e).tanh();
                let lp = -0.5 * e * e
                    - ls
                    - (2.0 * std::f64::consts::PI).sqrt().ln()
                    - (1.0 - a * a + 1e-6).ln();
                l += f64::from(c[j]) * a + f64::from(d_logp) * lp;
            }
            l
        };
        let mut a = vec![0.0f32; a_dim];
        squashed_sample(&head, &eps, &mut a);
        let mut d_head = vec![0.0f32; 2 * a_dim];
        squashed_backward(&head, &eps, &a, &c, d_logp, &mut d_head);
        let h64: Vec<f64> = head.iter().map(|&v| f64::from(v)).collect();
        for k in 0..2 * a_dim {
            let h = 1e-6;
            let (mut hp, mut hm) = (h64.clone(), h64.clone());
            hp[k] += h;
            hm[k] -= h;
            let fd = (loss(&hp) - loss(&hm)) / (2.0 * h);
            let err = (f64::from(d_head[k]) - fd).abs();
            assert!(
                err < 1e-4 * (1.0 + fd.abs()),
                "k {k}: {} vs {fd}",
                d_head[k]
            );
        }
    }
}

#[test]
fn replay_ring_wraps_around_and_samples_only_what_it_holds() {
    let (o, a) = (3, 2);
    let mut rb = Replay::new(5, o, a);
    assert!(rb.is_empty());
    for t in 0..12usize {
        let v = t as f32;
        rb.push(&[v; 3], &[v, -v], v, &[v + 0.5; 3], t.is_multiple_of(4));
    }
    assert_eq!((rb.len(), rb.capacity(), rb.pushed()), (5, 5, 12));
    for k in 0..5 {
        let (s, act, r, s2, term) = rb.get(k);
        let v = (7 + k) as f32;
        assert_eq!(
            (s, act, r, s2, term),
            (
                &[v; 3][..],
                &[v, -v][..],
                v,
                &[v + 0.5; 3][..],
                (7 + k) % 4 == 0
            )
        );
    }
    let mut mb = Minibatch::new(64, o, a);
    let mut rng = Pcg64::seed_from_u64(1);
    rb.sample(&mut rng, &mut mb);
    let mut seen = [false; 12];
    for r in 0..64 {
        let v = mb.rew[r];
        assert!(
            (7.0..12.0).contains(&v),
            "sampled an overwritten transition {v}"
        );
        assert_eq!(mb.obs[r * o], v);
        assert_eq!(mb.act[r * a + 1], -v);
        assert_eq!(mb.next_obs[r * o + 2], v + 0.5);
        assert_eq!(
            mb.terminal[r],
            if (v as usize).is_multiple_of(4) {
                1.0
            } else {
                0.0
            }
        );
        seen[v as usize] = true;
    }
    assert!(seen[7..12].iter().all(|&s| s), "64 draws cover all 5 slots");
    // Seeded: the same generator state draws the same minibatch.
    let mut mb2 = Minibatch::new(64, o, a);
    rb.sample(&mut Pcg64::seed_from_u64(1), &mut mb2);
    assert_eq!(mb.rew, mb2.rew);
}

/// A replay buffer of random transitions.
fn random_replay(n: usize) -> Replay {
    let mut rb = Replay::new(n, OBS_DIM, ACTION_DIM);
    let mut rng = Pcg64::seed_from_u64(2);
    let mut s = vec![0.0f32; OBS_DIM];
    let mut s2 = vec![0.0f32; OBS_DIM];
    for t in 0..n {
        s.iter_mut()
            .for_each(|v| *v = rng.random_range(-1.0f32..1.0));
        s2.iter_mut()
            .for_each(|v| *v = rng.random_range(-1.0f32..1.0));
        let a = [
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
        ];
        rb.push(
            &s,
            &a,
            rng.random_range(-0.01f32..0.01),
            &s2,
            t.is_multiple_of(50),
        );
    }
    rb
}

#[test]
fn mlp_kernels_and_gradient_steps_do_not_allocate_once_sized() {
    let net = Mlp::new(
        &[OBS_DIM, 128, 128, 128, 4],
        Activation::Relu,
        Init::FanInUniform,
        None,
        1,
    );
    let rows = 256;
    let x = vec![0.1f32; rows * OBS_DIM];
    let d_out = vec![0.01f32; rows * 4];
    let mut cache = net.cache(rows);
    let mut grads = vec![0.0f32; net.n_params()];
    let mut d_in = vec![0.0f32; rows * OBS_DIM];
    // One warm-up pass (first products of a thread may set up `faer`'s dispatch).
    net.forward(&x, rows, &mut cache);
    net.backward(&mut cache, &d_out, Some(&mut grads), Some(&mut d_in));
    let n = allocations_during(|| {
        for r in [rows, 16, rows] {
            net.forward(&x, r, &mut cache);
            net.backward(&mut cache, &d_out, Some(&mut grads), Some(&mut d_in));
        }
    });
    assert_eq!(n, 0, "MLP forward/backward allocated {n} times");

    let rb = random_replay(2_000);
    let mut s = sac::Sac::new(&SacConfig {
        policy_frequency: 2,
        ..SacConfig::default()
    })
    .unwrap();
    s.gradient_step(&rb);
    s.gradient_step(&rb);
    let n = allocations_during(|| {
        for _ in 0..5 {
            let st = s.gradient_step(&rb);
            assert!(st.critic_loss.is_finite());
        }
    });
    assert_eq!(n, 0, "SAC gradient steps allocated {n} times");
    let mut d = ddpg::Ddpg::new(&DdpgConfig::default()).unwrap();
    d.gradient_step(&rb);
    let n = allocations_during(|| {
        for _ in 0..5 {
            let st = d.gradient_step(&rb);
            assert!(st.critic_loss.is_finite() && st.actor_loss.is_some());
        }
    });
    assert_eq!(n, 0, "DDPG gradient steps allocated {n} times");
}

#[test]
fn configs_read_from_toml_with_defaults_and_refuse_unknown_keys() {
    let s = SacConfig::from_toml(
        "total_steps = 1000\nlearning_starts = 100\nstages = [\"1a\"]\nhidden = [64, 64]\n",
    )
    .unwrap();
    assert_eq!(s.total_steps, 1000);
    assert_eq!(s.hidden, vec![64, 64]);
    assert_eq!((s.batch_size, s.tau, s.gamma), (256, 0.005, 0.99));
    assert!(SacConfig::from_toml("learning_rate = 1.0").is_err());
    let d = DdpgConfig::from_toml(
        "noise = { ornstein_uhlenbeck = { theta = 0.15, sigma = 0.2 } }\ncritic_lr = 3e-4\n",
    )
    .unwrap();
    assert_eq!(
        d.noise,
        Noise::OrnsteinUhlenbeck {
            theta: 0.15,
            sigma: 0.2
        }
    );
    assert_eq!((d.actor_lr, d.critic_lr), (1e-4, 3e-4));
    assert!(DdpgConfig::from_toml("alpha = 0.2").is_err());
}

#[test]
fn default_capacities_are_the_documented_parameter_counts() {
    let s = SacConfig::default().param_counts();
    assert_eq!((s.actor, s.critic, s.total), (47_748, 47_617, 142_982));
    let d = DdpgConfig::default().param_counts();
    assert_eq!((d.actor, d.critic, d.total), (47_490, 47_617, 95_107));
    let p = PpoMlpConfig::default().param_counts();
    assert_eq!(
        (p.trunk, p.actor_mean, p.critic, p.total),
        (47_232, 258, 129, 47_621)
    );
}

fn stage_1a() -> &'static portpilot_sim::stage::Stage {
    portpilot_sim::stage::by_name("1a").unwrap()
}

/// Held-out evaluation on stage 1a: 64 episodes of the evaluation seed stream, the
/// episodes every method is evaluated on.
fn held_out<P: Pilot>(pilot: P) -> Summary {
    let (s, _) = evaluate_pilot(
        |_| Ok(pilot),
        &Source::Stage(stage_1a()),
        64,
        99,
        2,
        &WorldConfig::default(),
    )
    .unwrap();
    assert_eq!(s.episodes, 64);
    s
}

fn sac_small(total_steps: u64, seed: u64) -> SacConfig {
    SacConfig {
        seed,
        total_steps,
        stages: vec!["1a".into()],
        n_envs: 16,
        buffer_size: 100_000,
        batch_size: 128,
        learning_starts: 2_000,
        hidden: vec![64, 64],
        init_alpha: 0.05,
        alpha_lr: 1e-3,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        log_every: 2_000,
        ..SacConfig::default()
    }
}

fn ddpg_small(total_steps: u64, seed: u64) -> DdpgConfig {
    DdpgConfig {
        seed,
        total_steps,
        stages: vec!["1a".into()],
        n_envs: 16,
        buffer_size: 100_000,
        batch_size: 128,
        learning_starts: 2_000,
        hidden: vec![64, 64],
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        noise: Noise::Gaussian { sigma: 0.2 },
        log_every: 2_000,
        ..DdpgConfig::default()
    }
}

fn ppo_small(total_steps: u64, seed: u64) -> PpoMlpConfig {
    PpoMlpConfig {
        seed,
        total_steps,
        stage: "1a".into(),
        buffer_size: 8192,
        batch_size: 1024,
        epochs: 4,
        hidden: vec![64, 64],
        learning_rate: 1e-3,
        ..PpoMlpConfig::default()
    }
}

fn out_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("portpilot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn print_rows(name: &str, rows: &[MetricsRow]) {
    eprintln!("{name}:\n{}", to_csv(rows));
}

#[test]
fn sac_learns_stage_1a_far_above_a_random_policy() {
    let t0 = Instant::now();
    let random = held_out(RandomPilot::new(5)).success_rate;
    let run = sac::run(&sac_small(60_000, 1)).unwrap();
    print_rows("sac", &run.rows);
    let trained = held_out(run.actor);
    eprintln!(
        "sac: random {random:.3}, trained {:.3} (collision {:.3}), {:.1} s",
        trained.success_rate,
        trained.collision_rate,
        t0.elapsed().as_secs_f64()
    );
    assert!(
        trained.success_rate >= random + 0.5,
        "held-out success: random {random:.2}, SAC {:.2}",
        trained.success_rate
    );
}

#[test]
fn ddpg_learns_stage_1a_far_above_a_random_policy() {
    let t0 = Instant::now();
    let random = held_out(RandomPilot::new(6)).success_rate;
    let run = ddpg::run(&ddpg_small(60_000, 1)).unwrap();
    print_rows("ddpg", &run.rows);
    let trained = held_out(run.actor);
    eprintln!(
        "ddpg: random {random:.3}, trained {:.3} (collision {:.3}), {:.1} s",
        trained.success_rate,
        trained.collision_rate,
        t0.elapsed().as_secs_f64()
    );
    assert!(
        trained.success_rate >= random + 0.5,
        "held-out success: random {random:.2}, DDPG {:.2}",
        trained.success_rate
    );
}

/// Plain PPO through the study's entry point: trained into a directory, its actor file
/// loaded back as a pilot and evaluated on the held-out episodes.
#[test]
fn ppo_learns_stage_1a_far_above_a_random_policy() {
    let t0 = Instant::now();
    let random = held_out(RandomPilot::new(7)).success_rate;
    let out = out_dir("ppo-learn");
    let cfg = BaselineConfig::Ppo(ppo_small(PPO_STEPS, 1));
    let o = runner::train_to_dir(&cfg, &out, "test", &mut |_| {}).unwrap();
    print_rows("ppo", &o.rows);
    let done = runner::finished(&out).expect("a finished run");
    assert_eq!(
        (done.steps, &done.actor),
        (o.summary.steps, &o.summary.actor)
    );
    let csv = std::fs::read_to_string(out.join(runner::METRICS_FILE)).unwrap();
    assert_eq!(csv.lines().count(), o.rows.len() + 1);
    let pilot = load_pilot(&o.actor_path, 64, 1).unwrap();
    let trained = held_out(pilot);
    eprintln!(
        "ppo: random {random:.3}, trained {:.3} (collision {:.3}), {:.1} s",
        trained.success_rate,
        trained.collision_rate,
        t0.elapsed().as_secs_f64()
    );
    assert!(
        trained.success_rate >= random + 0.5,
        "held-out success: random {random:.2}, PPO {:.2}",
        trained.success_rate
    );
    // The file holds exactly the trained actor.
    assert_eq!(held_out(o.actor), trained);
    let _ = std::fs::remove_dir_all(&out);
}

/// Agent steps of plain PPO's learning test.
const PPO_STEPS: u64 = 160_000;

#[test]
fn same_seed_same_metrics_rows_and_actions() {
    let strip = |rows: &[MetricsRow]| {
        rows.iter()
            .map(MetricsRow::without_timing)
            .collect::<Vec<_>>()
    };
    let probe: Vec<f32> = {
        let mut rng = Pcg64::seed_from_u64(11);
        (0..4 * OBS_DIM)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect()
    };
    let actions = |actor: &mut portpilot_trainer::baselines::TrainedActor| {
        let mut out = vec![0.0f32; 4 * ACTION_DIM];
        actor.act(&probe, 4, &mut out);
        out
    };
    let mut cfg = sac_small(3_000, 9);
    cfg.learning_starts = 1_000;
    cfg.log_every = 500;
    let (mut a, mut b) = (sac::run(&cfg).unwrap(), sac::run(&cfg).unwrap());
    assert!(a.rows.len() >= 6 && a.rows.last().unwrap().grad_steps > 0);
    assert_eq!(strip(&a.rows), strip(&b.rows));
    assert_eq!(actions(&mut a.actor), actions(&mut b.actor));
    cfg.seed = 10;
    let c = sac::run(&cfg).unwrap();
    assert_ne!(strip(&a.rows), strip(&c.rows), "another seed, another run");

    let mut cfg = ddpg_small(3_000, 9);
    cfg.learning_starts = 1_000;
    cfg.log_every = 500;
    let (mut a, mut b) = (ddpg::run(&cfg).unwrap(), ddpg::run(&cfg).unwrap());
    assert_eq!(strip(&a.rows), strip(&b.rows));
    assert_eq!(actions(&mut a.actor), actions(&mut b.actor));

    let mut cfg = ppo_small(4_096, 9);
    cfg.buffer_size = 2_048;
    cfg.batch_size = 512;
    let (mut a, mut b) = (ppo_mlp::run(&cfg).unwrap(), ppo_mlp::run(&cfg).unwrap());
    assert_eq!(a.rows.len(), 2);
    assert_eq!(strip(&a.rows), strip(&b.rows));
    assert_eq!(actions(&mut a.actor), actions(&mut b.actor));
    cfg.seed = 10;
    let c = ppo_mlp::run(&cfg).unwrap();
    assert_ne!(strip(&a.rows), strip(&c.rows), "another seed, another run");
}

/// Throughput at the default (matched) capacity: run with
/// `cargo test --release -p portpilot-trainer --test baselines -- --ignored --nocapture`.
#[test]
#[ignore = "measurement, not a check"]
fn throughput_at_matched_capacity() {
    let ppo = PpoMlpConfig {
        total_steps: 3 * 40_960,
        ..PpoMlpConfig::default()
    };
    let rows = ppo_mlp::run(&ppo).unwrap().rows;
    print_rows("ppo (stage 3, the paper's table)", &rows);
    let last = rows.last().unwrap();
    eprintln!(
        "ppo: {} steps in {:.1} s ({:.0} steps/s): collection {:.1} s, updates {:.1} s",
        last.steps,
        last.env_seconds + last.update_seconds,
        last.steps as f64 / (last.env_seconds + last.update_seconds),
        last.env_seconds,
        last.update_seconds
    );
    for algo in ["sac", "ddpg"] {
        let rows = if algo == "sac" {
            let cfg = SacConfig {
                total_steps: 30_000,
                stages: vec!["1a".into()],
                learning_starts: 5_000,
                log_every: 5_000,
                buffer_size: 100_000,
                ..SacConfig::default()
            };
            sac::run(&cfg).unwrap().rows
        } else {
            let cfg = DdpgConfig {
                total_steps: 30_000,
                stages: vec!["1a".into()],
                learning_starts: 5_000,
                log_every: 5_000,
                buffer_size: 100_000,
                ..DdpgConfig::default()
            };
            ddpg::run(&cfg).unwrap().rows
        };
        print_rows(algo, &rows);
        let last = rows.last().unwrap();
        eprintln!(
            "{algo}: {} steps, {} gradient steps; env {:.1} s ({:.0} steps/s), updates {:.1} s ({:.1} grad steps/s)",
            last.steps,
            last.grad_steps,
            last.env_seconds,
            last.steps as f64 / last.env_seconds,
            last.update_seconds,
            last.grad_steps as f64 / last.update_seconds
        );
    }
}

/// Issue 19, item 3: every baseline setting is checked before a run starts, and the
/// refusal names the field, the value and the accepted range.
#[test]
fn bad_baseline_settings_are_refused_with_field_and_range() {
    let sac = |t: &str| SacConfig::from_toml(t).unwrap_err().to_string();
    let ddpg = |t: &str| DdpgConfig::from_toml(t).unwrap_err().to_string();
    let ppo = |t: &str| PpoMlpConfig::from_toml(t).unwrap_err().to_string();
    let cases: [(String, &str); 15] = [
        (
            sac("tau = -0.5"),
            "`tau` = -0.5 is outside its accepted range (0, 1]",
        ),
        (sac("actor_lr = nan"), "`actor_lr` = NaN"),
        (sac("target_entropy = inf"), "`target_entropy` = inf"),
        (sac("hidden = []"), "`hidden` = []"),
        (
            sac("hidden = [64, 5000]"),
            "`hidden[1]` = 5000 is outside its accepted range [1, 4096]",
        ),
        (
            sac("buffer_size = 100\nbatch_size = 256"),
            "`buffer_size` = 100",
        ),
        (sac("stages = [\"9z\"]"), "`stages[0]` = `9z`"),
        (sac("[reward]\nsuccess = -1.0"), "`reward.success` = -1"),
        (
            ddpg("noise = { gaussian = { sigma = -1.0 } }"),
            "`noise.sigma` = -1",
        ),
        (ddpg("last_layer_scale = 0.0"), "`last_layer_scale` = 0"),
        (ddpg("gradient_steps = 0"), "`gradient_steps` = 0"),
        (
            ddpg("total_steps = 1000"),
            "`learning_starts` = 10000 is outside its accepted range [0, 1000]",
        ),
        (
            ppo("max_grad_norm = -0.5"),
            "`max_grad_norm` = -0.5 is outside its accepted range (0, 1000000]",
        ),
        (ppo("ent_coef = nan"), "`ent_coef` = NaN"),
        (ppo("hidden = [128, 0]"), "`hidden[1]` = 0"),
    ];
    for (got, want) in cases {
        assert!(got.contains(want), "{got:?} should say {want:?}");
    }
    for t in ["", "tau = 1.0", "hidden = [4096]"] {
        assert!(SacConfig::from_toml(t).is_ok(), "{t:?}");
    }
}

/// Issue 19, item 9: SAC and DDPG runs had no checkpoints, so a killed run started
/// over. Run in sittings of one segment each, with the newest checkpoint torn once (as
/// a kill during its write would leave it), each resumes to the uninterrupted run: the
/// same metrics rows (timing aside) and the same actor, bit for bit.
#[test]
fn sac_and_ddpg_runs_stopped_and_torn_resume_to_the_uninterrupted_run() {
    // Four segments of 1 500 agent steps; SAC moves from 1a to 1b on the way. Its one
    // world sails 1 500 ticks a segment, so its first episode ends by stage 1a's
    // 900-tick timeout at the latest, whatever the untrained actor does.
    let (total, every, batch, starts) = (6_000u64, 1_500u64, 64usize, 500u64);
    let sac = SacConfig {
        total_steps: total,
        checkpoint_every: every,
        stages: vec!["1a".into(), "1b".into()],
        advance_window: 1,
        advance_success: 0.0,
        n_envs: 1,
        buffer_size: 4_000,
        batch_size: batch,
        learning_starts: starts,
        hidden: vec![16, 16],
        log_every: 1_000,
        ..SacConfig::default()
    };
    let ddpg = DdpgConfig {
        total_steps: total,
        checkpoint_every: every,
        stages: vec!["1a".into()],
        n_envs: 4,
        buffer_size: 2_000,
        batch_size: batch,
        learning_starts: starts,
        hidden: vec![16, 16],
        noise: Noise::OrnsteinUhlenbeck {
            theta: 0.15,
            sigma: 0.2,
        },
        log_every: 1_000,
        ..DdpgConfig::default()
    };
    for (name, cfg) in [
        ("sac", BaselineConfig::Sac(sac)),
        ("ddpg", BaselineConfig::Ddpg(ddpg)),
    ] {
        let straight = out_dir(&format!("{name}-straight"));
        let a = runner::train_to_dir(&cfg, &straight, "test", &mut |_| {}).unwrap();
        let killed = out_dir(&format!("{name}-sittings"));
        let mut sittings = 0;
        let b = loop {
            sittings += 1;
            assert!(sittings < 20, "{name}: no end");
            let r = runner::train_to_dir_with(
                &cfg,
                &killed,
                "test",
                sittings > 1,
                Some(1),
                &mut |_| {},
            )
            .unwrap();
            if let Some(o) = r {
                break o;
            }
            if sittings == 2 {
                let ck = killed.join(runner::CHECKPOINT_DIR);
                let newest = portpilot_trainer::baselines::resume::list(&ck)[0].clone();
                let bytes = std::fs::read(&newest).unwrap();
                std::fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
            }
        };
        assert!(sittings >= 4, "{name}: {sittings} sittings");
        if name == "sac" {
            assert_eq!(
                a.rows.last().map(|r| r.stage),
                Some(1),
                "resumed into stage 1b"
            );
        }
        let strip = |rows: &[portpilot_trainer::baselines::MetricsRow]| -> Vec<_> {
            rows.iter().map(|r| r.without_timing()).collect()
        };
        assert_eq!(strip(&a.rows), strip(&b.rows), "{name}: metrics rows");
        let (pa, pb) = (a.actor.net().params(), b.actor.net().params());
        assert!(
            pa.iter()
                .map(|x| x.to_bits())
                .eq(pb.iter().map(|x| x.to_bits())),
            "{name}: resumed actor differs from the uninterrupted run"
        );
        let _ = std::fs::remove_dir_all(&straight);
        let _ = std::fs::remove_dir_all(&killed);
    }
}
