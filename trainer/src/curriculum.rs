//! The curriculum scheduler: walks the simulator's stages (1a -> 1b -> 2a -> 2b -> 3),
//! advancing when the success rate over the last `window` episodes of the current stage
//! reaches the threshold, or when the stage's episode budget runs out.

use crate::config::TrainConfig;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Scheduler state (checkpointed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scheduler {
    /// Stage names in order.
    pub stages: Vec<String>,
    /// Index of the current stage.
    pub current: usize,
    /// Episodes finished in the current stage.
    pub episodes_in_stage: u64,
    /// Outcomes (success?) of the last `window` episodes of the current stage.
    pub recent: VecDeque<bool>,
    /// Collision outcomes of the same episodes.
    pub recent_collisions: VecDeque<bool>,
    /// Window size.
    pub window: usize,
    /// Success threshold.
    pub threshold: f64,
    /// Episode budget per stage (none for the last).
    pub budget: Vec<u64>,
}

/// Why a stage ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdvanceReason {
    /// The windowed success rate reached the threshold.
    Proficient,
    /// The stage's episode budget ran out.
    Budget,
}

impl Scheduler {
    /// The scheduler of a configuration.
    pub fn new(cfg: &TrainConfig) -> Self {
        let stages = cfg.stages();
        Self {
            stages,
            current: 0,
            episodes_in_stage: 0,
            recent: VecDeque::with_capacity(cfg.advance_window),
            recent_collisions: VecDeque::with_capacity(cfg.advance_window),
            window: cfg.advance_window,
            threshold: cfg.advance_success,
            budget: cfg.stage_episode_budget.to_vec(),
        }
    }

    /// The current stage's name.
    pub fn stage(&self) -> &str {
        self.stages.get(self.current).map_or("3", String::as_str)
    }

    /// Whether the current stage is the last.
    pub fn is_last(&self) -> bool {
        self.current + 1 >= self.stages.len()
    }

    /// Windowed success rate (over what the window holds).
    pub fn success_rate(&self) -> f64 {
        rate(&self.recent)
    }

    /// Windowed collision rate.
    pub fn collision_rate(&self) -> f64 {
        rate(&self.recent_collisions)
    }

    /// Records one finished episode.
    pub fn record(&mut self, success: bool, collision: bool) {
        self.episodes_in_stage += 1;
        if self.recent.len() == self.window {
            self.recent.pop_front();
            self.recent_collisions.pop_front();
        }
        self.recent.push_back(success);
        self.recent_collisions.push_back(collision);
    }

    /// Advances if the current stage is done; returns why it advanced.
    pub fn maybe_advance(&mut self) -> Option<AdvanceReason> {
        if self.is_last() {
            return None;
        }
        let reason = if self.recent.len() >= self.window && self.success_rate() >= self.threshold {
            Some(AdvanceReason::Proficient)
        } else if self
            .budget
            .get(self.current)
            .is_some_and(|&b| self.episodes_in_stage >= b)
        {
            Some(AdvanceReason::Budget)
        } else {
            None
        };
        if reason.is_some() {
            self.current += 1;
            self.episodes_in_stage = 0;
            self.recent.clear();
            self.recent_collisions.clear();
        }
        reason
    }
}

fn rate(q: &VecDeque<bool>) -> f64 {
    if q.is_empty() {
        0.0
    } else {
        q.iter().filter(|&&b| b).count() as f64 / q.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advances_on_proficiency_and_on_budget() {
        let cfg = TrainConfig {
            advance_window: 10,
            stage_episode_budget: [1000, 25, 1000, 1000, 1000],
            ..TrainConfig::default()
        };
        let mut s = Scheduler::new(&cfg);
        assert_eq!(s.stage(), "1a");
        // 9 successes: window not full yet.
        for _ in 0..9 {
            s.record(true, false);
        }
        assert_eq!(s.maybe_advance(), None);
        // 10th: 100 % over a full window.
        s.record(true, false);
        assert_eq!(s.maybe_advance(), Some(AdvanceReason::Proficient));
        assert_eq!(
            (s.stage(), s.episodes_in_stage, s.recent.len()),
            ("1b", 0, 0)
        );
        // Failing in 1b until its budget of 25 episodes runs out.
        for k in 0..25 {
            assert_eq!(s.maybe_advance(), None, "episode {k}");
            s.record(k % 2 == 0, k % 2 == 1);
        }
        assert!((s.success_rate() - 0.5).abs() < 0.11);
        assert_eq!(s.maybe_advance(), Some(AdvanceReason::Budget));
        assert_eq!(s.stage(), "1c");
        // 7 of 10 is below 80 %.
        for k in 0..10 {
            s.record(k < 7, false);
        }
        assert_eq!(s.maybe_advance(), None);
        s.current = 5;
        assert!(s.is_last());
        for _ in 0..100 {
            s.record(true, false);
        }
        assert_eq!(s.maybe_advance(), None, "the last stage never advances");
    }
}
