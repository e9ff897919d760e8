//! Recurrent PPO: the rollout buffer, GAE, and the clipped-surrogate update over
//! minibatches of whole sequences.
//!
//! Follows the known implementation details of recurrent PPO (CleanRL's
//! `ppo_atari_lstm.py`): zero initial state, reset by the episode-start mask every step,
//! the rollout's LSTM state stored at the start of every sequence, minibatches of whole
//! sequences with the state rebuilt in the update, GAE(gamma, lambda), per-minibatch
//! advantage normalisation, clipped surrogate, clipped value loss, entropy bonus.
//!
//! Shapes: `T` = steps per agent in a rollout, `N` = agent slots, `L` = sequence length,
//! `C = T / L` sequences per agent, `S = C * N` sequences, `A` = action dim, `H` = hidden.
//! Rollout arrays are time-major `[T, N, ...]`; sequence `s = c * N + n` covers steps
//! `c L .. (c + 1) L` of agent `n`.

use crate::adam::{Adam, clip_grad_norm};
use crate::net::{Grads, Params, Sequences, ShardedNet, gaussian};
use portpilot_protocol::{ACTION_DIM, OBS_DIM};

/// Everything one rollout collected.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    /// Steps per agent `T` (a multiple of `L`).
    pub t: usize,
    /// Agent slots `N`.
    pub n: usize,
    /// Sequence length `L`.
    pub l: usize,
    /// Hidden size `H`.
    pub h: usize,
    /// `[T, N, I0]` observation before each action.
    pub obs: Vec<f32>,
    /// `[T, N]` the observation starts an episode.
    pub first: Vec<bool>,
    /// `[T, N, A]` sampled (unclipped) actions.
    pub actions: Vec<f32>,
    /// `[T, N]` log-probability of the action under the rollout policy.
    pub logp: Vec<f32>,
    /// `[T, N]` value estimate.
    pub values: Vec<f32>,
    /// `[T, N]` reward of the transition.
    pub rewards: Vec<f32>,
    /// `[T, N]` the agent's episode ended with this transition.
    pub dones: Vec<bool>,
    /// `[T, N]` the transition is real (the agent was under way).
    pub valid: Vec<bool>,
    /// `[C, N, H]` LSTM hidden state at the start of each sequence.
    pub h0: Vec<f32>,
    /// `[C, N, H]` LSTM cell state at the start of each sequence.
    pub c0: Vec<f32>,
    /// `[N]` value of the observation after the last step (bootstrap).
    pub last_value: Vec<f32>,
    /// `[T, N, A]` the teacher's action for the observation (see
    /// [`LossConfig::imitation_coef`]).
    pub teacher: Vec<f32>,
    /// `[T, N]` the step carries a teacher label.
    pub teacher_valid: Vec<bool>,
    /// `[T, N]` GAE advantages.
    pub adv: Vec<f32>,
    /// `[T, N]` returns (advantage + value).
    pub returns: Vec<f32>,
}

impl Rollout {
    /// An empty buffer for `t` steps of `n` agents (sequence length `l`, hidden `h`).
    pub fn new(t: usize, n: usize, l: usize, h: usize) -> Self {
        let tn = t * n;
        Self {
            t,
            n,
            l,
            h,
            obs: vec![0.0; tn * OBS_DIM],
            first: vec![false; tn],
            actions: vec![0.0; tn * ACTION_DIM],
            logp: vec![0.0; tn],
            values: vec![0.0; tn],
            rewards: vec![0.0; tn],
            dones: vec![false; tn],
            valid: vec![false; tn],
            h0: vec![0.0; (t / l.max(1)) * n * h],
            c0: vec![0.0; (t / l.max(1)) * n * h],
            last_value: vec![0.0; n],
            teacher: vec![0.0; tn * ACTION_DIM],
            teacher_valid: vec![false; tn],
            adv: vec![0.0; tn],
            returns: vec![0.0; tn],
        }
    }

    /// Sequences in the buffer `S`.
    pub fn sequences(&self) -> usize {
        (self.t / self.l) * self.n
    }

    /// Valid transitions.
    pub fn valid_steps(&self) -> usize {
        self.valid.iter().filter(|&&v| v).count()
    }
}

/// GAE(gamma, lambda) over the rollout, per agent, honouring terminations and invalid
/// (masked) steps: an episode's return stops at its `done`; an invalid step carries
/// nothing; the last step of an agent still under way bootstraps from `last_value`.
pub fn compute_gae(r: &mut Rollout, gamma: f32, lambda: f32) {
    let (t, n) = (r.t, r.n);
    for a in 0..n {
        let mut last_gae = 0.0f32;
        let mut next_value = r.last_value[a];
        let mut next_valid = true;
        for k in (0..t).rev() {
            let i = k * n + a;
            if !r.valid[i] {
                r.adv[i] = 0.0;
                r.returns[i] = 0.0;
                last_gae = 0.0;
                next_valid = false;
                next_value = 0.0;
                continue;
            }
            // A valid step followed by an invalid one is always a done step.
            let nonterminal = if r.dones[i] || !next_valid { 0.0 } else { 1.0 };
            let delta = r.rewards[i] + gamma * next_value * nonterminal - r.values[i];
            last_gae = delta + gamma * lambda * nonterminal * last_gae;
            r.adv[i] = last_gae;
            r.returns[i] = last_gae + r.values[i];
            next_value = r.values[i];
            next_valid = true;
        }
    }
}

/// PPO loss settings of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossConfig {
    /// Clip epsilon.
    pub clip: f32,
    /// Clip the value loss too.
    pub clip_value_loss: bool,
    /// Value-loss coefficient.
    pub vf_coef: f32,
    /// Entropy coefficient.
    pub ent_coef: f32,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Weight `beta` of the imitation term `beta * 0.5 * |mean - a_teacher|^2`, averaged
    /// over the minibatch's valid steps that carry a teacher label. 0: off.
    pub imitation_coef: f32,
}

/// Loss terms and diagnostics of a minibatch (means over its valid steps).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossStats {
    /// Clipped-surrogate policy loss.
    pub pg_loss: f32,
    /// Value loss (0.5 x squared error, clipped).
    pub v_loss: f32,
    /// Policy entropy per step.
    pub entropy: f32,
    /// Approximate KL divergence old -> new, `E[(r - 1) - log r]`.
    pub approx_kl: f32,
    /// Fraction of steps whose ratio was clipped.
    pub clipfrac: f32,
    /// Imitation term `0.5 * |mean - a_teacher|^2` per labelled step (before its weight).
    pub imitation: f32,
    /// Valid steps in the minibatch.
    pub n: usize,
}

impl LossStats {
    /// Adds a minibatch's terms (for an average over minibatches).
    pub fn accumulate(&mut self, o: &LossStats) {
        self.pg_loss += o.pg_loss;
        self.v_loss += o.v_loss;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clipfrac += o.clipfrac;
        self.imitation += o.imitation;
        self.n += o.n;
    }

    /// Divides the accumulated terms (not the step count) by `k` minibatches.
    pub fn average(&mut self, k: f32) {
        self.pg_loss /= k;
        self.v_loss /= k;
        self.entropy /= k;
        self.approx_kl /= k;
        self.clipfrac /= k;
        self.imitation /= k;
    }
}

/// One minibatch's per-step data, time-major `[L, B, ...]`.
#[derive(Debug, Clone, Copy)]
pub struct MinibatchData<'a> {
    /// `[L, B, A]` actions.
    pub actions: &'a [f32],
    /// `[L, B]` rollout log-probabilities.
    pub logp_old: &'a [f32],
    /// `[L, B]` advantages.
    pub adv: &'a [f32],
    /// `[L, B]` returns.
    pub returns: &'a [f32],
    /// `[L, B]` rollout values.
    pub values_old: &'a [f32],
    /// `[L, B]` valid mask.
    pub valid: &'a [bool],
    /// `[L, B, A]` teacher actions (read only when [`LossConfig::imitation_coef`] > 0).
    pub teacher: &'a [f32],
    /// `[L, B]` the step carries a teacher label.
    pub teacher_valid: &'a [bool],
}

/// The PPO loss of a minibatch given the network's outputs, and its gradients with
/// respect to the means `d_mean [L, B, A]`, values `d_value [L, B]` and `d_log_std [A]`.
#[allow(clippy::too_many_arguments)] // outputs and gradients, each its own buffer
pub fn ppo_loss(
    cfg: &LossConfig,
    mb: &MinibatchData<'_>,
    mean: &[f32],
    value: &[f32],
    log_std: &[f32],
    d_mean: &mut [f32],
    d_value: &mut [f32],
    d_log_std: &mut [f32],
) -> LossStats {
    let a_dim = log_std.len();
    d_mean.fill(0.0);
    d_value.fill(0.0);
    d_log_std.fill(0.0);
    let n = mb.valid.iter().filter(|&&v| v).count();
    if n == 0 {
        return LossStats::default();
    }
    let (mut mu, mut var) = (0.0f64, 0.0f64);
    if cfg.norm_adv {
        for (a, _) in mb.adv.iter().zip(mb.valid).filter(|(_, v)| **v) {
            mu += f64::from(*a);
        }
        mu /= n as f64;
        for (a, _) in mb.adv.iter().zip(mb.valid).filter(|(_, v)| **v) {
            var += (f64::from(*a) - mu).powi(2);
        }
        var /= n as f64;
    }
    let sd = (var.sqrt() + 1e-8) as f32;
    let inv_n = 1.0 / n as f32;
    let mut st = LossStats {
        n,
        ..LossStats::default()
    };
    let entropy = gaussian::entropy(log_std);
    for (k, &valid) in mb.valid.iter().enumerate() {
        if !valid {
            continue;
        }
        let act = &mb.actions[k * a_dim..(k + 1) * a_dim];
        let m = &mean[k * a_dim..(k + 1) * a_dim];
        let adv = if cfg.norm_adv {
            (mb.adv[k] - mu as f32) / sd
        } else {
            mb.adv[k]
        };
        let logp = gaussian::log_prob(act, m, log_std);
        let log_ratio = logp - mb.logp_old[k];
        let ratio = log_ratio.exp();
        let pg1 = -adv * ratio;
        let pg2 = -adv * ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip);
        st.pg_loss += pg1.max(pg2) * inv_n;
        st.approx_kl += ((ratio - 1.0) - log_ratio) * inv_n;
        if (ratio - 1.0).abs() > cfg.clip {
            st.clipfrac += inv_n;
        }
        // d pg / d logp: through the unclipped branch when it is the larger loss.
        let d_logp = if pg1 >= pg2 {
            -adv * ratio * inv_n
        } else {
            0.0
        };
        if d_logp != 0.0 {
            gaussian::log_prob_backward(
                act,
                m,
                log_std,
                d_logp,
                &mut d_mean[k * a_dim..(k + 1) * a_dim],
                d_log_std,
            );
        }
        // Value loss.
        let v = value[k];
        let ret = mb.returns[k];
        let e1 = v - ret;
        let (vl, dv) = if cfg.clip_value_loss {
            let dvc = (v - mb.values_old[k]).clamp(-cfg.clip, cfg.clip);
            let e2 = mb.values_old[k] + dvc - ret;
            if e1 * e1 >= e2 * e2 {
                (0.5 * e1 * e1, e1)
            } else {
                let inside = (v - mb.values_old[k]).abs() < cfg.clip;
                (0.5 * e2 * e2, if inside { e2 } else { 0.0 })
            }
        } else {
            (0.5 * e1 * e1, e1)
        };
        st.v_loss += vl * inv_n;
        d_value[k] = cfg.vf_coef * dv * inv_n;
    }
    if cfg.imitation_coef > 0.0 {
        imitation(cfg.imitation_coef, mb, mean, a_dim, d_mean, &mut st);
    }
    st.entropy = entropy;
    // - ent_coef * mean(entropy): entropy does not depend on the step.
    gaussian::entropy_backward(-cfg.ent_coef, d_log_std);
    st
}

/// Adds the imitation term's gradient `beta * (mean - a_teacher) / n_t` to `d_mean` over
/// the `n_t` valid labelled steps, and its mean (unweighted) to `st.imitation`.
fn imitation(
    beta: f32,
    mb: &MinibatchData<'_>,
    mean: &[f32],
    a_dim: usize,
    d_mean: &mut [f32],
    st: &mut LossStats,
) {
    let labelled = |k: usize| {
        mb.valid.get(k).copied().unwrap_or(false)
            && mb.teacher_valid.get(k).copied().unwrap_or(false)
    };
    let n_t = (0..mb.valid.len()).filter(|&k| labelled(k)).count();
    if n_t == 0 {
        return;
    }
    let inv = 1.0 / n_t as f32;
    let mut loss = 0.0f32;
    for k in (0..mb.valid.len()).filter(|&k| labelled(k)) {
        let span = k * a_dim..(k + 1) * a_dim;
        let (Some(m), Some(t), Some(d)) = (
            mean.get(span.clone()),
            mb.teacher.get(span.clone()),
            d_mean.get_mut(span),
        ) else {
            continue;
        };
        for ((m, t), d) in m.iter().zip(t).zip(d) {
            let e = m - t;
            loss += 0.5 * e * e * inv;
            *d += beta * e * inv;
        }
    }
    st.imitation = loss;
}

/// Minibatch gathering buffers and the network runner of the update; allocated once.
pub struct Updater {
    net: ShardedNet,
    grads: Grads,
    /// Sequences per minibatch `B`.
    pub mb_seqs: usize,
    obs: Vec<f32>,
    first: Vec<bool>,
    h0: Vec<f32>,
    c0: Vec<f32>,
    actions: Vec<f32>,
    logp: Vec<f32>,
    adv: Vec<f32>,
    returns: Vec<f32>,
    values: Vec<f32>,
    valid: Vec<bool>,
    teacher: Vec<f32>,
    teacher_valid: Vec<bool>,
    d_mean: Vec<f32>,
    d_value: Vec<f32>,
    d_log_std: Vec<f32>,
}

/// Diagnostics of a whole update (means over minibatches).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    /// Mean losses and diagnostics.
    pub loss: LossStats,
    /// Mean gradient norm before clipping.
    pub grad_norm: f32,
    /// Minibatches run.
    pub minibatches: usize,
    /// What went non-finite, if the update stopped on a non-finite loss or gradient
    /// (that minibatch's step was not applied, nor any after it).
    pub non_finite: Option<&'static str>,
}

impl Updater {
    /// An updater for minibatches of `mb_seqs` sequences of length `l`.
    pub fn new(params: &Params, threads: usize, mb_seqs: usize, l: usize) -> Self {
        let d = params.dims();
        let rows = mb_seqs * l;
        Self {
            net: ShardedNet::new(params, threads),
            grads: params.zeros_like(),
            mb_seqs,
            obs: vec![0.0; rows * d.i0],
            first: vec![false; rows],
            h0: vec![0.0; mb_seqs * d.h],
            c0: vec![0.0; mb_seqs * d.h],
            actions: vec![0.0; rows * d.a],
            logp: vec![0.0; rows],
            adv: vec![0.0; rows],
            returns: vec![0.0; rows],
            values: vec![0.0; rows],
            valid: vec![false; rows],
            teacher: vec![0.0; rows * d.a],
            teacher_valid: vec![false; rows],
            d_mean: vec![0.0; rows * d.a],
            d_value: vec![0.0; rows],
            d_log_std: vec![0.0; d.a],
        }
    }

    /// Copies sequences `ids` of the rollout into the minibatch buffers, time-major.
    fn gather(&mut self, r: &Rollout, ids: &[usize]) {
        let (l, n, hd) = (r.l, r.n, r.h);
        let b = ids.len();
        for (j, &s) in ids.iter().enumerate() {
            let (c, a) = (s / n, s % n);
            self.h0[j * hd..(j + 1) * hd]
                .copy_from_slice(&r.h0[(c * n + a) * hd..(c * n + a + 1) * hd]);
            self.c0[j * hd..(j + 1) * hd]
                .copy_from_slice(&r.c0[(c * n + a) * hd..(c * n + a + 1) * hd]);
            for k in 0..l {
                let src = (c * l + k) * n + a;
                let dst = k * b + j;
                self.obs[dst * OBS_DIM..(dst + 1) * OBS_DIM]
                    .copy_from_slice(&r.obs[src * OBS_DIM..(src + 1) * OBS_DIM]);
                self.actions[dst * ACTION_DIM..(dst + 1) * ACTION_DIM]
                    .copy_from_slice(&r.actions[src * ACTION_DIM..(src + 1) * ACTION_DIM]);
                self.teacher[dst * ACTION_DIM..(dst + 1) * ACTION_DIM]
                    .copy_from_slice(&r.teacher[src * ACTION_DIM..(src + 1) * ACTION_DIM]);
                self.teacher_valid[dst] = r.teacher_valid[src];
                self.first[dst] = r.first[src];
                self.logp[dst] = r.logp[src];
                self.adv[dst] = r.adv[src];
                self.returns[dst] = r.returns[src];
                self.values[dst] = r.values[src];
                self.valid[dst] = r.valid[src];
            }
        }
    }

    /// Runs `epochs` passes of minibatch updates over the rollout in the order given by
    /// `shuffle(epoch, &mut order)`, at learning rate `lr`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        params: &mut Params,
        adam: &mut Adam,
        r: &Rollout,
        cfg: &LossConfig,
        epochs: usize,
        lr: f32,
        max_grad_norm: f32,
        shuffle: impl FnMut(&mut [usize]),
    ) -> UpdateStats {
        let all: Vec<usize> = (0..r.sequences()).collect();
        self.update_sequences(
            params,
            adam,
            r,
            &all,
            cfg,
            epochs,
            lr,
            max_grad_norm,
            shuffle,
        )
    }

    /// [`Updater::update`] over the rollout's sequences `ids` only (each `s = c N + n`,
    /// see the module's shape legend): the experience of the agent slots one network
    /// drives. Sequences not listed are never read.
    #[allow(clippy::too_many_arguments)]
    pub fn update_sequences(
        &mut self,
        params: &mut Params,
        adam: &mut Adam,
        r: &Rollout,
        ids: &[usize],
        cfg: &LossConfig,
        epochs: usize,
        lr: f32,
        max_grad_norm: f32,
        mut shuffle: impl FnMut(&mut [usize]),
    ) -> UpdateStats {
        let s = ids.len();
        let mut order: Vec<usize> = ids.to_vec();
        let mut stats = UpdateStats::default();
        let b = self.mb_seqs.min(s);
        if b == 0 {
            return stats;
        }
        let rows = b * r.l;
        for _ in 0..epochs {
            shuffle(&mut order);
            for ids in order.chunks(b).filter(|c| c.len() == b) {
                self.gather(r, ids);
                let seq = Sequences {
                    t: r.l,
                    b,
                    obs: &self.obs[..rows * OBS_DIM],
                    first: &self.first[..rows],
                    h0: &self.h0[..b * r.h],
                    c0: &self.c0[..b * r.h],
                };
                let out = self.net.forward(params, &seq);
                let mb = MinibatchData {
                    actions: &self.actions[..rows * ACTION_DIM],
                    logp_old: &self.logp[..rows],
                    adv: &self.adv[..rows],
                    returns: &self.returns[..rows],
                    values_old: &self.values[..rows],
                    valid: &self.valid[..rows],
                    teacher: &self.teacher[..rows * ACTION_DIM],
                    teacher_valid: &self.teacher_valid[..rows],
                };
                let log_std = params.tensor(crate::net::TensorId::ActorLogStd).to_vec();
                let ls = ppo_loss(
                    cfg,
                    &mb,
                    out.mean,
                    out.value,
                    &log_std,
                    &mut self.d_mean[..rows * ACTION_DIM],
                    &mut self.d_value[..rows],
                    &mut self.d_log_std,
                );
                if ls.n == 0 {
                    continue;
                }
                self.grads.fill_zero();
                self.net.backward(
                    params,
                    &self.d_mean[..rows * ACTION_DIM],
                    &self.d_value[..rows],
                    &self.d_log_std,
                    &mut self.grads,
                );
                let losses = [ls.pg_loss, ls.v_loss, ls.entropy, ls.imitation];
                if losses.iter().any(|x| !x.is_finite()) {
                    stats.non_finite = Some("loss");
                    break;
                }
                let norm = clip_grad_norm(self.grads.as_mut_slice(), max_grad_norm);
                if !norm.is_finite() {
                    // A non-finite gradient would poison every weight through Adam.
                    stats.non_finite = Some("gradient norm");
                    break;
                }
                adam.step(params.as_mut_slice(), self.grads.as_slice(), lr);
                stats.minibatches += 1;
                stats.grad_norm += norm;
                stats.loss.accumulate(&ls);
            }
            if stats.non_finite.is_some() {
                break;
            }
        }
        let k = stats.minibatches.max(1) as f32;
        stats.grad_norm /= k;
        stats.loss.average(k);
        stats
    }
}

#[cfg(test)]
mod tests;
