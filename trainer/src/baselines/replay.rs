//! The replay buffer of the off-policy baselines: a fixed-capacity ring of transitions
//! `(s, a, r, s', terminal)` over flat `f32` storage, sampled uniformly with a seeded
//! generator.
//!
//! Architecture invariant: storage is allocated once at construction and never grows;
//! pushing past the capacity overwrites the oldest transition, and sampling writes into
//! a caller's preallocated [`Minibatch`].

use rand::{Rng, RngExt};

/// A fixed-capacity ring of transitions.
#[derive(Debug, Clone)]
pub struct Replay {
    /// Transitions held at most.
    capacity: usize,
    /// Observation width `O`.
    obs_dim: usize,
    /// Action width `A`.
    act_dim: usize,
    /// `s [capacity, O]`.
    obs: Vec<f32>,
    /// `a [capacity, A]`.
    act: Vec<f32>,
    /// `r [capacity]`.
    rew: Vec<f32>,
    /// `s' [capacity, O]`.
    next_obs: Vec<f32>,
    /// `1` where `s'` is terminal (no bootstrap), else `0`; `[capacity]`.
    terminal: Vec<f32>,
    /// Transitions held (`<= capacity`).
    len: usize,
    /// Slot the next push writes.
    head: usize,
    /// Transitions ever pushed.
    pushed: u64,
}

/// A sampled minibatch, row-major, in preallocated buffers.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    /// Rows.
    pub rows: usize,
    /// `s [rows, O]`.
    pub obs: Vec<f32>,
    /// `a [rows, A]`.
    pub act: Vec<f32>,
    /// `r [rows]`.
    pub rew: Vec<f32>,
    /// `s' [rows, O]`.
    pub next_obs: Vec<f32>,
    /// `1` for a terminal `s'`, `[rows]`.
    pub terminal: Vec<f32>,
}

impl Minibatch {
    /// Buffers for `rows` rows of `obs_dim`-wide observations and `act_dim`-wide actions.
    pub fn new(rows: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            rows,
            obs: vec![0.0; rows * obs_dim],
            act: vec![0.0; rows * act_dim],
            rew: vec![0.0; rows],
            next_obs: vec![0.0; rows * obs_dim],
            terminal: vec![0.0; rows],
        }
    }
}

impl Replay {
    /// An empty buffer of `capacity` transitions (all storage allocated here).
    ///
    /// # Panics
    ///
    /// If `capacity`, `obs_dim` or `act_dim` is zero.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(
            capacity > 0 && obs_dim > 0 && act_dim > 0,
            "replay dimensions must be positive"
        );
        Self {
            capacity,
            obs_dim,
            act_dim,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            rew: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminal: vec![0.0; capacity],
            len: 0,
            head: 0,
            pushed: 0,
        }
    }

    /// Transitions held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity, transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions ever pushed (including overwritten ones).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Stores one transition, overwriting the oldest when full.
    ///
    /// # Panics
    ///
    /// If a slice's length differs from the buffer's widths.
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], terminal: bool) {
        let (o, a, i) = (self.obs_dim, self.act_dim, self.head);
        self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.rew[i] = rew;
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
        self.terminal[i] = if terminal { 1.0 } else { 0.0 };
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
    }

    /// Transition `k` counted from the oldest held (`0 <= k < len`):
    /// `(s, a, r, s', terminal)`.
    ///
    /// # Panics
    ///
    /// If `k >= len`.
    pub fn get(&self, k: usize) -> (&[f32], &[f32], f32, &[f32], bool) {
        assert!(k < self.len, "replay index {k} out of {}", self.len);
        let oldest = if self.len < self.capacity {
            0
        } else {
            self.head
        };
        let i = (oldest + k) % self.capacity;
        let (o, a) = (self.obs_dim, self.act_dim);
        (
            &self.obs[i * o..(i + 1) * o],
            &self.act[i * a..(i + 1) * a],
            self.rew[i],
            &self.next_obs[i * o..(i + 1) * o],
            self.terminal[i] > 0.5,
        )
    }

    /// Fills `out` with `out.rows` transitions drawn uniformly with replacement.
    ///
    /// # Panics
    ///
    /// If the buffer is empty or `out` was sized for other widths.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut Minibatch) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (o, a) = (self.obs_dim, self.act_dim);
        for r in 0..out.rows {
            let i = rng.random_range(0..self.len);
            out.obs[r * o..(r + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            out.act[r * a..(r + 1) * a].copy_from_slice(&self.act[i * a..(i + 1) * a]);
            out.rew[r] = self.rew[i];
            out.next_obs[r * o..(r + 1) * o].copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            out.terminal[r] = self.terminal[i];
        }
    }
}

/// Everything a [`Replay`] holds, for a checkpoint: the filled slots of each array (all
/// of them once the ring is full) and the ring's counters.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayParts {
    /// Capacity, transitions.
    pub capacity: usize,
    /// Transitions held.
    pub len: usize,
    /// Next slot written.
    pub head: usize,
    /// Transitions ever pushed.
    pub pushed: u64,
    /// `[obs, act, rew, next_obs, terminal]`, each cut to the `len` filled slots.
    pub arrays: [Vec<f32>; 5],
}

impl Replay {
    /// The buffer's contents and counters.
    pub fn to_parts(&self) -> ReplayParts {
        let (n, o, a) = (self.len, self.obs_dim, self.act_dim);
        ReplayParts {
            capacity: self.capacity,
            len: self.len,
            head: self.head,
            pushed: self.pushed,
            arrays: [
                self.obs[..n * o].to_vec(),
                self.act[..n * a].to_vec(),
                self.rew[..n].to_vec(),
                self.next_obs[..n * o].to_vec(),
                self.terminal[..n].to_vec(),
            ],
        }
    }

    /// Restores `parts` into this buffer (of the same capacity and widths).
    ///
    /// # Errors
    ///
    /// A description of the mismatch, if the parts do not fit this buffer.
    pub fn restore(&mut self, parts: &ReplayParts) -> Result<(), &'static str> {
        let (n, o, a) = (parts.len, self.obs_dim, self.act_dim);
        let [obs, act, rew, next, term] = &parts.arrays;
        let fits = parts.capacity == self.capacity
            && n <= self.capacity
            && parts.head < self.capacity
            && (n == self.capacity || parts.head == n)
            && obs.len() == n * o
            && act.len() == n * a
            && rew.len() == n
            && next.len() == n * o
            && term.len() == n;
        if !fits {
            return Err("replay contents do not fit the configured buffer");
        }
        self.obs[..n * o].copy_from_slice(obs);
        self.act[..n * a].copy_from_slice(act);
        self.rew[..n].copy_from_slice(rew);
        self.next_obs[..n * o].copy_from_slice(next);
        self.terminal[..n].copy_from_slice(term);
        (self.len, self.head, self.pushed) = (n, parts.head, parts.pushed);
        Ok(())
    }
}
