//! GAE against a reference loop and hand-computed values; PPO loss terms against
//! hand-computed values on a tiny batch; loss gradients against finite differences.

use super::*;

fn rollout_1agent(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    valid: &[bool],
    last: f32,
) -> Rollout {
    let t = rewards.len();
    let mut r = Rollout::new(t, 1, 1, 1);
    r.rewards.copy_from_slice(rewards);
    r.values.copy_from_slice(values);
    r.dones.copy_from_slice(dones);
    r.valid.copy_from_slice(valid);
    r.last_value[0] = last;
    r
}

#[test]
fn gae_matches_hand_computed_values() {
    // Three steps, no termination, bootstrap 1.0; gamma 0.5, lambda 0.5.
    let mut r = rollout_1agent(
        &[1.0, 0.0, 2.0],
        &[0.5, 0.25, 1.0],
        &[false; 3],
        &[true; 3],
        1.0,
    );
    compute_gae(&mut r, 0.5, 0.5);
    // deltas: d2 = 2 + 0.5*1 - 1 = 1.5; d1 = 0 + 0.5*1 - 0.25 = 0.25; d0 = 1 + 0.5*0.25 - 0.5 = 0.625
    // A2 = 1.5; A1 = 0.25 + 0.25*1.5 = 0.625; A0 = 0.625 + 0.25*0.625 = 0.78125
    let want = [0.78125, 0.625, 1.5];
    for (g, w) in r.adv.iter().zip(want) {
        assert!((g - w).abs() < 1e-6, "{:?}", r.adv);
    }
    assert!((r.returns[0] - (0.78125 + 0.5)).abs() < 1e-6);
}

#[test]
fn gae_stops_at_done_and_skips_invalid_steps() {
    // done at step 1, then two invalid steps, then a new episode at step 4.
    let mut r = rollout_1agent(
        &[1.0, -1.0, 9.0, 9.0, 0.5],
        &[0.2, 0.3, 7.0, 7.0, 0.4],
        &[false, true, false, false, false],
        &[true, true, false, false, true],
        2.0,
    );
    compute_gae(&mut r, 0.9, 0.8);
    let d4 = 0.5 + 0.9 * 2.0 - 0.4;
    assert!((r.adv[4] - d4).abs() < 1e-6);
    assert_eq!((r.adv[2], r.adv[3]), (0.0, 0.0));
    let d1 = -1.0 - 0.3; // terminal: no bootstrap
    assert!((r.adv[1] - d1).abs() < 1e-6);
    let d0 = 1.0 + 0.9 * 0.3 - 0.2;
    assert!((r.adv[0] - (d0 + 0.9 * 0.8 * d1)).abs() < 1e-6);
}

/// The textbook loop over one agent with no invalid steps.
fn reference_gae(rew: &[f32], val: &[f32], done: &[bool], last: f32, g: f32, l: f32) -> Vec<f32> {
    let t = rew.len();
    let mut adv = vec![0.0; t];
    let mut gae = 0.0;
    for k in (0..t).rev() {
        let (next_v, next_nt) = if k + 1 == t {
            (last, 1.0 - f32::from(u8::from(done[k])))
        } else {
            (val[k + 1], 1.0 - f32::from(u8::from(done[k])))
        };
        let delta = rew[k] + g * next_v * next_nt - val[k];
        gae = delta + g * l * next_nt * gae;
        adv[k] = gae;
    }
    adv
}

#[test]
fn gae_equals_the_reference_loop_on_random_rollouts() {
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    for _ in 0..50 {
        let t = 64;
        let rew: Vec<f32> = (0..t).map(|_| rnd() - 0.5).collect();
        let val: Vec<f32> = (0..t).map(|_| rnd()).collect();
        let done: Vec<bool> = (0..t).map(|_| rnd() < 0.05).collect();
        let last = rnd();
        let mut r = rollout_1agent(&rew, &val, &done, &vec![true; t], last);
        compute_gae(&mut r, 0.99, 0.95);
        let want = reference_gae(&rew, &val, &done, last, 0.99, 0.95);
        for (g, w) in r.adv.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5);
        }
    }
}

fn cfg() -> LossConfig {
    LossConfig {
        clip: 0.2,
        clip_value_loss: true,
        vf_coef: 0.5,
        ent_coef: 0.01,
        norm_adv: false,
        imitation_coef: 0.0,
    }
}

#[test]
fn loss_terms_against_hand_computed_values() {
    // Two steps, one action dim of 2; log_std 0 (std 1).
    let log_std = [0.0f32, 0.0];
    let mean = [0.0f32, 0.0, 1.0, 1.0];
    let actions = [0.0f32, 0.0, 1.0, 1.0];
    // log N(0; 0, 1) per dim = -ln sqrt(2 pi); both steps have logp = -2 ln sqrt(2 pi).
    let lp = -2.0 * gaussian::LN_SQRT_2PI;
    // Old log-probs make ratio_0 = e^{0.1} (inside the clip), ratio_1 = e^{0.5} (outside).
    let logp_old = [lp - 0.1, lp - 0.5];
    let adv = [1.0f32, 2.0];
    let returns = [1.0f32, 0.0];
    let values_old = [0.5f32, 0.0];
    let value = [0.6f32, 0.5];
    let valid = [true, true];
    let mb = MinibatchData {
        actions: &actions,
        logp_old: &logp_old,
        adv: &adv,
        returns: &returns,
        values_old: &values_old,
        valid: &valid,
        teacher: &[],
        teacher_valid: &[],
    };
    let (mut dm, mut dv, mut dls) = ([0.0; 4], [0.0; 2], [0.0; 2]);
    let st = ppo_loss(
        &cfg(),
        &mb,
        &mean,
        &value,
        &log_std,
        &mut dm,
        &mut dv,
        &mut dls,
    );
    let r0 = 0.1f32.exp();
    // pg: step 0 unclipped: -1 * r0; step 1: ratio e^0.5 > 1.2 with A > 0 -> -2 * 1.2.
    let want_pg = (-r0 - 2.0 * 1.2) / 2.0;
    assert!(
        (st.pg_loss - want_pg).abs() < 1e-5,
        "{} vs {want_pg}",
        st.pg_loss
    );
    // v: step 0: unclipped (0.6-1)^2 = 0.16, clipped: v_old + 0.1 = 0.6 -> same: 0.5*0.16
    //    step 1: unclipped 0.25, clipped: 0 + 0.2 = 0.2 -> 0.04; max = 0.25 -> 0.125
    let want_v = (0.5 * 0.16 + 0.125) / 2.0;
    assert!(
        (st.v_loss - want_v).abs() < 1e-6,
        "{} vs {want_v}",
        st.v_loss
    );
    assert!((st.entropy - 2.0 * (0.5 + gaussian::LN_SQRT_2PI)).abs() < 1e-6);
    assert!((st.clipfrac - 0.5).abs() < 1e-6);
    let want_kl = ((r0 - 1.0 - 0.1) + (0.5f32.exp() - 1.0 - 0.5)) / 2.0;
    assert!((st.approx_kl - want_kl).abs() < 1e-6);
    // Clipped step carries no policy gradient: d_mean of step 1 is zero (a = mean anyway).
    assert_eq!(&dm[2..], &[0.0, 0.0]);
    // Value gradients: vf_coef * err / n.
    assert!((dv[0] - 0.5 * -0.4 / 2.0).abs() < 1e-6);
    assert!((dv[1] - 0.5 * 0.5 / 2.0).abs() < 1e-6);
}

#[test]
fn loss_gradients_match_finite_differences() {
    let l = 3;
    let b = 2;
    let rows = l * b;
    let mut s = 777u64;
    let mut rnd = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    };
    let actions: Vec<f32> = (0..rows * 2).map(|_| rnd() * 2.0).collect();
    let mean: Vec<f32> = (0..rows * 2).map(|_| rnd()).collect();
    let log_std = vec![-0.3f32, 0.2];
    let logp_old: Vec<f32> = (0..rows)
        .map(|k| {
            gaussian::log_prob(
                &actions[k * 2..k * 2 + 2],
                &mean[k * 2..k * 2 + 2],
                &log_std,
            ) + rnd() * 0.2
        })
        .collect();
    let adv: Vec<f32> = (0..rows).map(|_| rnd() * 3.0).collect();
    let returns: Vec<f32> = (0..rows).map(|_| rnd()).collect();
    let values_old: Vec<f32> = (0..rows).map(|_| rnd()).collect();
    let value: Vec<f32> = values_old.iter().map(|v| v + rnd() * 0.2).collect();
    let valid = vec![true, true, false, true, true, true];
    let mb = MinibatchData {
        actions: &actions,
        logp_old: &logp_old,
        adv: &adv,
        returns: &returns,
        values_old: &values_old,
        valid: &valid,
        teacher: &[],
        teacher_valid: &[],
    };
    let c = LossConfig {
        norm_adv: true,
        ..cfg()
    };
    let total = |m: &[f32], v: &[f32], ls: &[f32]| -> f64 {
        let (mut a, mut bb, mut d) = (vec![0.0; rows * 2], vec![0.0; rows], vec![0.0; 2]);
        let st = ppo_loss(&c, &mb, m, v, ls, &mut a, &mut bb, &mut d);
        f64::from(st.pg_loss) + f64::from(c.vf_coef) * f64::from(st.v_loss)
            - f64::from(c.ent_coef) * f64::from(st.entropy)
    };
    let (mut dm, mut dv, mut dls) = (vec![0.0; rows * 2], vec![0.0; rows], vec![0.0; 2]);
    ppo_loss(&c, &mb, &mean, &value, &log_std, &mut dm, &mut dv, &mut dls);
    let h = 1e-3f32;
    for k in 0..rows * 2 {
        let (mut p, mut m) = (mean.clone(), mean.clone());
        p[k] += h;
        m[k] -= h;
        let fd = (total(&p, &value, &log_std) - total(&m, &value, &log_std)) / (2.0 * f64::from(h));
        assert!(
            (fd - f64::from(dm[k])).abs() < 2e-3,
            "d_mean[{k}]: fd {fd} vs {}",
            dm[k]
        );
    }
    for k in 0..rows {
        let (mut p, mut m) = (value.clone(), value.clone());
        p[k] += h;
        m[k] -= h;
        let fd = (total(&mean, &p, &log_std) - total(&mean, &m, &log_std)) / (2.0 * f64::from(h));
        assert!(
            (fd - f64::from(dv[k])).abs() < 2e-3,
            "d_value[{k}]: fd {fd} vs {}",
            dv[k]
        );
    }
    for k in 0..2 {
        let (mut p, mut m) = (log_std.clone(), log_std.clone());
        p[k] += h;
        m[k] -= h;
        let fd = (total(&mean, &value, &p) - total(&mean, &value, &m)) / (2.0 * f64::from(h));
        assert!(
            (fd - f64::from(dls[k])).abs() < 2e-3,
            "d_log_std[{k}]: fd {fd} vs {}",
            dls[k]
        );
    }
}

#[test]
fn imitation_term_and_its_gradient_only_on_labelled_valid_steps() {
    // Three steps of a 2-d action: step 0 labelled, step 1 labelled but invalid, step 2
    // valid but unlabelled. Only step 0 counts: loss 0.5 |m - t|^2, gradient beta (m - t).
    let log_std = [0.0f32, 0.0];
    let mean = [0.5f32, -0.2, 0.3, 0.3, -0.1, 0.9];
    let actions = mean;
    let lp = -2.0 * gaussian::LN_SQRT_2PI;
    let logp_old = [lp; 3];
    let zeros = [0.0f32; 3];
    let teacher = [0.1f32, 0.4, -5.0, -5.0, 7.0, 7.0];
    let mb = MinibatchData {
        actions: &actions,
        logp_old: &logp_old,
        adv: &zeros,
        returns: &zeros,
        values_old: &zeros,
        valid: &[true, false, true],
        teacher: &teacher,
        teacher_valid: &[true, true, false],
    };
    let c = LossConfig {
        imitation_coef: 2.0,
        ent_coef: 0.0,
        ..cfg()
    };
    let (mut dm, mut dv, mut dls) = ([0.0; 6], [0.0; 3], [0.0; 2]);
    let st = ppo_loss(&c, &mb, &mean, &zeros, &log_std, &mut dm, &mut dv, &mut dls);
    let want = 0.5 * (0.4f32 * 0.4 + 0.6 * 0.6);
    assert!(
        (st.imitation - want).abs() < 1e-6,
        "{} vs {want}",
        st.imitation
    );
    // Zero advantages: the policy gradient is zero, so d_mean is the imitation's alone.
    assert!(
        (dm[0] - 2.0 * 0.4).abs() < 1e-6 && (dm[1] + 2.0 * 0.6).abs() < 1e-6,
        "{dm:?}"
    );
    assert_eq!(&dm[2..], &[0.0; 4]);
    // And it is the derivative of the weighted term: a finite difference agrees.
    let h = 1e-3f32;
    let mut p = mean;
    p[1] += h;
    let (mut a, mut b, mut d) = ([0.0; 6], [0.0; 3], [0.0; 2]);
    let up = ppo_loss(&c, &mb, &p, &zeros, &log_std, &mut a, &mut b, &mut d);
    let fd = 2.0 * (up.imitation - st.imitation) / h;
    assert!((fd - dm[1]).abs() < 5e-3, "fd {fd} vs {}", dm[1]);
    // Off: no term, no gradient.
    let off = LossConfig {
        imitation_coef: 0.0,
        ..c
    };
    let st0 = ppo_loss(
        &off, &mb, &mean, &zeros, &log_std, &mut dm, &mut dv, &mut dls,
    );
    assert_eq!(st0.imitation, 0.0);
    assert_eq!(dm, [0.0; 6]);
}
