//! The episode plan of an evaluation: how many worlds, how many episodes each, and the
//! seed of every episode — defined once so that every evaluator (the trainer's batched
//! `eval`, the SIL simulator node, the in-process autopilot reference) runs exactly the
//! same episodes for the same seed.
//!
//! `episodes` USV-episodes become `ceil(episodes / usvs)` world episodes, spread over
//! `n_envs = min(world_episodes, 32)` worlds with `quota = ceil(world_episodes / n_envs)`
//! episodes each; episode `k` of world `env` is seeded
//! [`episode_seed`]`(base, env, k)` with `base = episode_seed(seed ^ SALT_EVAL, 0, 0)`,
//! a stream training never draws from.

use crate::batch::episode_seed;

/// Salt of the evaluation seed stream.
pub const SALT_EVAL: u64 = 0xE7A1_0000_0000_0001;

/// Most worlds an evaluation runs side by side.
pub const MAX_EVAL_WORLDS: usize = 32;

/// Worlds, per-world quota and seeds of an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalPlan {
    /// USVs per world.
    pub usvs: usize,
    /// Worlds.
    pub n_envs: usize,
    /// Episodes kept per world.
    pub quota: u64,
    /// Base seed of the episode seeds.
    pub base_seed: u64,
}

impl EvalPlan {
    /// The plan for `episodes` USV-episodes of worlds with `usvs` USVs under `seed`.
    pub fn new(usvs: usize, episodes: usize, seed: u64) -> Self {
        let usvs = usvs.max(1);
        let world_episodes = episodes.div_ceil(usvs).max(1);
        let n_envs = world_episodes.min(MAX_EVAL_WORLDS);
        Self {
            usvs,
            n_envs,
            quota: world_episodes.div_ceil(n_envs) as u64,
            base_seed: episode_seed(seed ^ SALT_EVAL, 0, 0),
        }
    }

    /// Seed of episode `k` of world `env`.
    pub fn seed(&self, env: usize, k: u64) -> u64 {
        episode_seed(self.base_seed, env as u64, k)
    }

    /// USV-episodes the plan runs.
    pub fn usv_episodes(&self) -> usize {
        self.n_envs * self.quota as usize * self.usvs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_round_up_to_whole_world_episodes() {
        let p = EvalPlan::new(4, 10, 7);
        assert_eq!((p.n_envs, p.quota, p.usv_episodes()), (3, 1, 12));
        let p = EvalPlan::new(1, 512, 7);
        assert_eq!((p.n_envs, p.quota, p.usv_episodes()), (32, 16, 512));
        assert_ne!(p.seed(0, 0), p.seed(1, 0));
        assert_ne!(p.seed(0, 0), p.seed(0, 1));
    }
}
