//! Deterministic evaluation of a policy: the mean action, on a stage or a scenario, over
//! a fixed, held-out set of episodes, summarised as the metrics JSON.
//!
//! The episode set is `n_envs` worlds x `quota` episodes each, seeded from the
//! evaluation seed's own stream (`SALT_EVAL`), which training never draws from. Every
//! world runs exactly its quota, so the set does not favour short episodes.

use crate::net::{ParamArena, StepWorkspace, reset_state};
use portpilot_protocol::policy::Policy;
use portpilot_protocol::{ACTION_DIM, OBS_DIM};
use portpilot_sim::batch::{Batch, episode_seed};
use portpilot_sim::metrics::{Summary, Tally, UsvEpisode};
use portpilot_sim::scenario::Scenario;
use portpilot_sim::stage::Stage;
use portpilot_sim::world::WorldConfig;
use std::sync::Arc;

/// Salt of the evaluation seed stream.
pub const SALT_EVAL: u64 = 0xE7A1_0000_0000_0001;
/// Salt of the training seed stream.
pub const SALT_TRAIN: u64 = 0x7EA1_0000_0000_0002;

/// What to evaluate on.
#[derive(Clone)]
pub enum Source {
    /// A curriculum or evaluation stage.
    Stage(&'static Stage),
    /// A user scenario.
    Scenario(Arc<Scenario>),
}

impl Source {
    fn usvs(&self) -> usize {
        match self {
            Self::Stage(s) => s.usvs,
            Self::Scenario(s) => s.usvs.len(),
        }
    }
}

/// Evaluates `policy` on `episodes` USV-episodes (rounded up to whole world episodes).
pub fn evaluate(
    policy: &Policy,
    src: &Source,
    episodes: usize,
    seed: u64,
    threads: usize,
    cfg: &WorldConfig,
) -> anyhow::Result<(Summary, Vec<UsvEpisode>)> {
    let params = ParamArena::from_policy(policy)?;
    let usvs = src.usvs().max(1);
    let world_episodes = episodes.div_ceil(usvs).max(1);
    let n_envs = world_episodes.min(32);
    let quota = world_episodes.div_ceil(n_envs) as u64;
    let base = episode_seed(seed ^ SALT_EVAL, 0, 0);
    let mut batch = match src {
        Source::Stage(st) => {
            let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
            Batch::new(st, map, cfg, policy.action, n_envs, threads, base)
        }
        Source::Scenario(sc) => {
            Batch::from_scenario(Arc::clone(sc), cfg, policy.action, n_envs, threads, base)
        }
    };
    let n = batch.n_agents();
    let d = params.dims();
    let mut ws = StepWorkspace::new(d, n);
    let (mut h, mut c) = (vec![0.0f32; n * d.h], vec![0.0f32; n * d.h]);
    let mut actions = vec![0.0f32; n * ACTION_DIM];
    let mut kept = Vec::with_capacity(n_envs * quota as usize * usvs);
    let mut finished = Vec::new();
    let mut done_envs = vec![false; n_envs];
    while !done_envs.iter().all(|&x| x) {
        reset_state(&batch.first, &mut h, &mut c);
        let (mean, _) = ws.step(&params, &batch.obs[..n * OBS_DIM], &mut h, &mut c);
        actions.copy_from_slice(mean);
        batch.step(&actions);
        batch.drain_finished(&mut finished);
        for e in finished.drain(..) {
            if e.episode < quota {
                kept.push(e);
                if e.episode + 1 == quota {
                    // The last USV of the world's last episode closes the world.
                    let count = kept
                        .iter()
                        .filter(|k| k.env == e.env && k.episode + 1 == quota)
                        .count();
                    if count == usvs
                        && let Some(flag) = done_envs.get_mut(e.env)
                    {
                        *flag = true;
                    }
                }
            }
        }
    }
    kept.sort_by_key(|e| (e.env, e.episode));
    let mut tally = Tally::default();
    for e in &kept {
        tally.add(e);
    }
    Ok((tally.summary(), kept))
}
