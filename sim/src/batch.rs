//! The vectorised batch API for training: many worlds x many USVs stepped together,
//! normalised actions in, observations / rewards / episode flags out through
//! preallocated buffers, automatic reset, seeded and deterministic whatever the thread
//! count, able to use every core.
//!
//! Agent slot `a = env * usvs_per_env + usv`. After [`Batch::step`]:
//! * `valid[a]`: the slot's USV was under way at the start of the step, so
//!   `(obs_before, action, reward, done)` is a real transition; invalid slots (a USV
//!   that finished while its world's other USVs are still under way) must be masked.
//! * `done[a]`: the slot's USV terminated in this step (its return ends here).
//! * `first[a]`: `obs[a]` is the first observation of a new episode (reset recurrent
//!   state before using it).
//!
//! Every agent slot runs its own [`Perception`] (the onboard autopilot's tracker) on its
//! frames: the observation is `observe(frame, route, tracks)`, as it is onboard, and
//! `tracks[a]` and `routes[a]` hold what it read.
//!
//! Architecture invariant: a step allocates nothing (buffers are sized at construction;
//! workers are spawned once and synchronised by a spin-then-sleep gate), and the results depend only
//! on the seed, never on the number of threads.

use crate::map::Map;
use crate::metrics::UsvEpisode;
use crate::perception::Perception;
use crate::scenario::Scenario;
use crate::stage::Stage;
use crate::vessel::Demand;
use crate::world::{World, WorldConfig};
use portpilot_protocol::{
    ACTION_DIM, ActionSpec, MAX_TRACKS, OBS_DIM, RouteFollower, SensorFrame, Track,
};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// The shield that judges `r_risk`: the onboard autopilot's, with its defaults.
fn shield() -> portpilot_onboard::shield::Shield {
    match portpilot_onboard::shield::Shield::new(Default::default()) {
        Ok(s) => s,
        // The defaults are checked by the onboard crate's tests; failing here is a
        // build defect, reported loudly.
        Err(e) => panic!("the default shield configuration is invalid: {e}"),
    }
}

/// Seed of episode `k` of world `env` under a base seed (SplitMix64 finaliser).
pub fn episode_seed(base: u64, env: u64, k: u64) -> u64 {
    let mut z =
        base ^ env.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A contiguous range of worlds stepped by one thread, with its slice of the buffers.
struct Chunk {
    worlds: Vec<World>,
    /// Index of the chunk's first world in the batch.
    env0: usize,
    /// Episodes started per world (for seeds).
    episodes: Vec<u64>,
    base_seed: u64,
    usvs: usize,
    spec: ActionSpec,
    actions: Vec<f32>,
    obs: Vec<f32>,
    rewards: Vec<f32>,
    valid: Vec<bool>,
    done: Vec<bool>,
    first: Vec<bool>,
    finished: Vec<UsvEpisode>,
    frame: SensorFrame,
    /// The frame each agent's latest observation was built from, `[agents]`.
    frames: Vec<SensorFrame>,
    /// Each agent's tracker, `[agents]`.
    perception: Vec<Perception>,
    /// The tracks each agent's latest observation was built from, `[agents]`.
    tracks: Vec<[Track; MAX_TRACKS]>,
    /// The route each agent's latest observation was built from, `[agents]`.
    routes: Vec<RouteFollower>,
    demands: Vec<Demand>,
    /// The onboard safety shield, as the judge of `r_risk` (see the reward module).
    shield: Box<portpilot_onboard::shield::Shield>,
    /// `r_risk` of each USV of the world being stepped.
    risk: Vec<f64>,
    /// Whether `actions` hold physical demands (yaw rate rad/s, surge m/s) this step
    /// rather than normalised actions.
    physical: bool,
}

impl Chunk {
    fn observe_world(&mut self, w: usize) {
        let usvs = self.usvs;
        let Some(world) = self.worlds.get_mut(w) else {
            return;
        };
        for i in 0..usvs {
            let a = w * usvs + i;
            let Some(dst) = self.obs.get_mut(a * OBS_DIM..(a + 1) * OBS_DIM) else {
                continue;
            };
            let (Some(p), Some(tracks), Some(route)) = (
                self.perception.get_mut(a),
                self.tracks.get_mut(a),
                self.routes.get_mut(a),
            ) else {
                continue;
            };
            if world.usvs.get(i).is_some_and(|u| u.active) {
                let mut o = [0.0f32; OBS_DIM];
                p.perceive(world, i, &mut self.frame, &mut o);
                *tracks = p.tracks;
                *route = p.route;
                dst.copy_from_slice(&o);
                if let Some(f) = self.frames.get_mut(a) {
                    *f = self.frame;
                }
            } else {
                dst.fill(0.0);
                p.clear();
                *tracks = [Track::default(); MAX_TRACKS];
                *route = RouteFollower::default();
                if let Some(f) = self.frames.get_mut(a) {
                    *f = SensorFrame::default();
                }
            }
        }
    }

    fn reset_all(&mut self) {
        for w in 0..self.worlds.len() {
            let seed = episode_seed(self.base_seed, (self.env0 + w) as u64, 0);
            if let Some(world) = self.worlds.get_mut(w) {
                world.reset(seed);
            }
            if let Some(e) = self.episodes.get_mut(w) {
                *e = 1;
            }
            self.observe_world(w);
        }
        self.first.fill(true);
        self.done.fill(false);
        self.valid.fill(false);
    }

    fn step(&mut self) {
        let usvs = self.usvs;
        self.first.fill(false);
        for w in 0..self.worlds.len() {
            let Some(world) = self.worlds.get_mut(w) else {
                continue;
            };
            for i in 0..usvs {
                let a = w * usvs + i;
                let act = match self.actions.get(a * ACTION_DIM..(a + 1) * ACTION_DIM) {
                    Some(&[a0, a1]) => [a0, a1],
                    _ => [0.0, -1.0],
                };
                let (yaw_rate, surge) = if self.physical {
                    (act[0], act[1])
                } else {
                    self.spec.to_demands(act)
                };
                if let Some(d) = self.demands.get_mut(i) {
                    *d = Demand {
                        yaw_rate: f64::from(yaw_rate),
                        surge: f64::from(surge),
                    };
                }
                let active = world.usvs.get(i).is_some_and(|u| u.active);
                if let Some(v) = self.valid.get_mut(a) {
                    *v = active;
                }
                let rc = &world.cfg.reward;
                let risk = match (self.frames.get(a), self.tracks.get(a)) {
                    (Some(f), Some(t))
                        if active
                            && (rc.lambda_risk > 0.0 || rc.lambda_risk_land > 0.0)
                            && rc.variant.has_safety() =>
                    {
                        let a = self.shield.assess(f, t, yaw_rate, surge);
                        let short = |m: f32| f64::from((1.0 - m).clamp(0.0, 1.0));
                        -rc.lambda_risk * short(a.vessel) - rc.lambda_risk_land * short(a.land)
                    }
                    _ => 0.0,
                };
                if let Some(r) = self.risk.get_mut(i) {
                    *r = risk;
                }
            }
            world.step(&self.demands);
            for i in 0..usvs {
                let a = w * usvs + i;
                if let Some(r) = self.rewards.get_mut(a) {
                    let base = world.rewards.get(i).copied().unwrap_or(0.0);
                    *r = match self.risk.get(i).copied() {
                        // Off, the reward is the world's to the bit.
                        Some(risk) if risk != 0.0 => (base + risk) as f32,
                        _ => base as f32,
                    };
                }
                if let Some(d) = self.done.get_mut(a) {
                    *d = world.just_done.get(i).copied().unwrap_or(false);
                }
            }
            if world.episode_over() {
                let k = self.episodes.get(w).copied().unwrap_or(0);
                let from = self.finished.len();
                world.episode_results(&mut self.finished);
                for e in self.finished.iter_mut().skip(from) {
                    e.env = self.env0 + w;
                    e.episode = k - 1;
                }
                world.reset(episode_seed(self.base_seed, (self.env0 + w) as u64, k));
                if let Some(e) = self.episodes.get_mut(w) {
                    *e = k + 1;
                }
                for i in 0..usvs {
                    if let Some(f) = self.first.get_mut(w * usvs + i) {
                        *f = true;
                    }
                }
            }
            self.observe_world(w);
        }
    }
}

/// What the workers are told at each start barrier.
struct Shared {
    chunks: Vec<Mutex<Chunk>>,
    gate: Gate,
    stop: AtomicBool,
}

/// Spins this long for the other side before sleeping: a step's work is a few hundred
/// microseconds, and waking a sleeping thread costs tens to hundreds of microseconds on a
/// virtual machine, so a short spin keeps both cores busy while stepping, and a sleeping
/// worker costs nothing while the trainer runs its update.
const SPIN: std::time::Duration = std::time::Duration::from_micros(300);

/// Start/finish signalling between the stepping thread and its workers: a generation
/// counter that starts a step, a counter of workers that finished it; each side spins for
/// [`SPIN`] and then blocks on the condition variable.
struct Gate {
    generation: AtomicU64,
    finished: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
}

impl Gate {
    fn new() -> Self {
        Self {
            generation: AtomicU64::new(0),
            finished: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
        }
    }

    /// Waits, spinning then sleeping, until `ready()`.
    fn wait_until(&self, ready: impl Fn() -> bool) {
        let t0 = std::time::Instant::now();
        while !ready() {
            if t0.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            let g = self.lock.lock().unwrap_or_else(|e| e.into_inner());
            if ready() {
                return;
            }
            // Timed, so a notification racing with this check only costs a millisecond.
            let _ = self
                .wake
                .wait_timeout(g, std::time::Duration::from_millis(1));
        }
    }

    /// Starts step `generation + 1` for every worker.
    fn start(&self) -> u64 {
        self.finished.store(0, Ordering::Release);
        let g = self.generation.fetch_add(1, Ordering::AcqRel) + 1;
        let _l = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.wake.notify_all();
        g
    }

    /// A worker reports its step done.
    fn finish(&self) {
        self.finished.fetch_add(1, Ordering::AcqRel);
        let _l = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.wake.notify_all();
    }
}

fn lock(m: &Mutex<Chunk>) -> MutexGuard<'_, Chunk> {
    // A worker that panicked poisons its chunk; the data are still consistent enough
    // to read, and the panic itself is reported when the worker is joined.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Many worlds of one stage, stepped together.
pub struct Batch {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// Worlds.
    pub n_envs: usize,
    /// USVs per world.
    pub usvs_per_env: usize,
    /// Observations, `[agents, OBS_DIM]`.
    pub obs: Vec<f32>,
    /// Rewards of the latest step, `[agents]`.
    pub rewards: Vec<f32>,
    /// Whether the slot's transition in the latest step is real, `[agents]`.
    pub valid: Vec<bool>,
    /// Whether the slot's USV terminated in the latest step, `[agents]`.
    pub done: Vec<bool>,
    /// Whether `obs` starts a new episode, `[agents]`.
    pub first: Vec<bool>,
    /// The sensor frame each observation was built from, `[agents]` (a slot whose USV is
    /// not under way holds `SensorFrame::default()`, as its observation holds zeros): the
    /// input of controllers that read sensing directly instead of the policy vector.
    pub frames: Vec<SensorFrame>,
    /// The tracks each observation was built from, `[agents]` (all invalid for a slot
    /// whose USV is not under way).
    pub tracks: Vec<[Track; MAX_TRACKS]>,
    /// The route (and its active leg) each observation was built from, `[agents]` (the
    /// default for a slot whose USV is not under way).
    pub routes: Vec<RouteFollower>,
    /// USV-episodes completed since the last [`Batch::drain_finished`].
    finished: Vec<UsvEpisode>,
}

impl Batch {
    /// `n_envs` worlds of `stage` on `map`, stepped by `threads` threads (>= 1), seeded
    /// from `seed`; every world is reset and observed.
    pub fn new(
        stage: &Stage,
        map: Arc<Map>,
        cfg: &WorldConfig,
        spec: ActionSpec,
        n_envs: usize,
        threads: usize,
        seed: u64,
    ) -> Self {
        Self::with_worlds(stage.usvs, spec, n_envs, threads, seed, |_, s| {
            World::new(stage, Arc::clone(&map), cfg.clone(), s)
        })
    }

    /// `n_envs` worlds of a scenario (every episode places its vessels exactly).
    pub fn from_scenario(
        sc: Arc<Scenario>,
        cfg: &WorldConfig,
        spec: ActionSpec,
        n_envs: usize,
        threads: usize,
        seed: u64,
    ) -> Self {
        let usvs = sc.usvs.len();
        Self::with_worlds(usvs, spec, n_envs, threads, seed, |_, s| {
            World::from_scenario(Arc::clone(&sc), cfg.clone(), s)
        })
    }

    /// `n_envs` worlds made by `make(env_index, seed)`, with `usvs` agent slots each; a
    /// world with fewer USVs leaves its extra slots permanently invalid (so worlds of
    /// different stages can share a batch).
    pub fn with_worlds(
        usvs: usize,
        spec: ActionSpec,
        n_envs: usize,
        threads: usize,
        seed: u64,
        mut make: impl FnMut(usize, u64) -> World,
    ) -> Self {
        let threads = threads.clamp(1, n_envs.max(1));
        let per = n_envs.div_ceil(threads);
        let mut chunks = Vec::with_capacity(threads);
        let mut env0 = 0;
        while env0 < n_envs {
            let n = per.min(n_envs - env0);
            let agents = n * usvs;
            let worlds = (0..n)
                .map(|w| make(env0 + w, episode_seed(seed, (env0 + w) as u64, 0)))
                .collect();
            chunks.push(Mutex::new(Chunk {
                worlds,
                env0,
                episodes: vec![1; n],
                base_seed: seed,
                usvs,
                spec,
                actions: vec![0.0; agents * ACTION_DIM],
                obs: vec![0.0; agents * OBS_DIM],
                rewards: vec![0.0; agents],
                valid: vec![false; agents],
                done: vec![false; agents],
                first: vec![true; agents],
                finished: Vec::with_capacity(agents * 4),
                frame: SensorFrame::default(),
                frames: vec![SensorFrame::default(); agents],
                perception: (0..agents).map(|_| Perception::new()).collect(),
                tracks: vec![[Track::default(); MAX_TRACKS]; agents],
                routes: vec![RouteFollower::default(); agents],
                physical: false,
                shield: Box::new(shield()),
                risk: vec![0.0; usvs],
                demands: vec![
                    Demand {
                        yaw_rate: 0.0,
                        surge: 0.0
                    };
                    usvs
                ],
            }));
            env0 += n;
        }
        let shared = Arc::new(Shared {
            gate: Gate::new(),
            stop: AtomicBool::new(false),
            chunks,
        });
        let workers = (1..shared.chunks.len())
            .map(|c| {
                let sh = Arc::clone(&shared);
                std::thread::spawn(move || {
                    let mut seen = 0u64;
                    loop {
                        sh.gate
                            .wait_until(|| sh.gate.generation.load(Ordering::Acquire) != seen);
                        seen = sh.gate.generation.load(Ordering::Acquire);
                        if sh.stop.load(Ordering::Acquire) {
                            break;
                        }
                        if let Some(m) = sh.chunks.get(c) {
                            lock(m).step();
                        }
                        sh.gate.finish();
                    }
                })
            })
            .collect();
        let agents = n_envs * usvs;
        let mut b = Self {
            shared,
            workers,
            n_envs,
            usvs_per_env: usvs,
            obs: vec![0.0; agents * OBS_DIM],
            rewards: vec![0.0; agents],
            valid: vec![false; agents],
            done: vec![false; agents],
            first: vec![true; agents],
            frames: vec![SensorFrame::default(); agents],
            tracks: vec![[Track::default(); MAX_TRACKS]; agents],
            routes: vec![RouteFollower::default(); agents],
            finished: Vec::with_capacity(agents * 8),
        };
        for m in &b.shared.chunks {
            lock(m).reset_all();
        }
        b.gather();
        b
    }

    /// Agent slots.
    pub fn n_agents(&self) -> usize {
        self.n_envs * self.usvs_per_env
    }

    fn gather(&mut self) {
        let mut a0 = 0;
        for m in &self.shared.chunks {
            let mut c = lock(m);
            let n = c.rewards.len();
            let range = a0..a0 + n;
            if let Some(d) = self.obs.get_mut(a0 * OBS_DIM..(a0 + n) * OBS_DIM) {
                d.copy_from_slice(&c.obs);
            }
            if let Some(d) = self.rewards.get_mut(range.clone()) {
                d.copy_from_slice(&c.rewards);
            }
            if let Some(d) = self.valid.get_mut(range.clone()) {
                d.copy_from_slice(&c.valid);
            }
            if let Some(d) = self.done.get_mut(range.clone()) {
                d.copy_from_slice(&c.done);
            }
            if let Some(d) = self.first.get_mut(range.clone()) {
                d.copy_from_slice(&c.first);
            }
            if let Some(d) = self.frames.get_mut(range.clone()) {
                d.copy_from_slice(&c.frames);
            }
            if let Some(d) = self.tracks.get_mut(range.clone()) {
                d.copy_from_slice(&c.tracks);
            }
            if let Some(d) = self.routes.get_mut(range) {
                d.copy_from_slice(&c.routes);
            }
            self.finished.append(&mut c.finished);
            a0 += n;
        }
    }

    /// Steps every world with normalised actions `[agents, ACTION_DIM]`.
    pub fn step(&mut self, actions: &[f32]) {
        self.step_with(actions, false);
    }

    /// Steps every world with physical demands `[agents, 2]` (yaw rate rad/s, surge
    /// m/s), applied as given: the input of controllers that command the vessel in its
    /// own units, as an onboard autopilot's `Command` does.
    pub fn step_demands(&mut self, demands: &[f32]) {
        self.step_with(demands, true);
    }

    fn step_with(&mut self, actions: &[f32], physical: bool) {
        let mut a0 = 0;
        for m in &self.shared.chunks {
            let mut c = lock(m);
            c.physical = physical;
            let n = c.rewards.len();
            if let Some(src) = actions.get(a0 * ACTION_DIM..(a0 + n) * ACTION_DIM) {
                c.actions.copy_from_slice(src);
            }
            a0 += n;
        }
        let workers = self.workers.len();
        if workers > 0 {
            self.shared.gate.start();
        }
        if let Some(m) = self.shared.chunks.first() {
            lock(m).step();
        }
        let gate = &self.shared.gate;
        gate.wait_until(|| gate.finished.load(Ordering::Acquire) >= workers);
        self.gather();
    }

    /// Restarts every world on a new base seed (episode seeds derive from it as at
    /// construction); drops unfinished episodes and the finished-episode queue.
    pub fn reseed(&mut self, seed: u64) {
        for m in &self.shared.chunks {
            let mut c = lock(m);
            c.base_seed = seed;
            c.finished.clear();
            c.reset_all();
        }
        self.finished.clear();
        self.gather();
    }

    /// Takes the USV-episodes completed so far.
    pub fn drain_finished(&mut self, out: &mut Vec<UsvEpisode>) {
        out.append(&mut self.finished);
    }

    /// Runs `f` on every world in order (rendering, inspection).
    pub fn for_each_world(&self, mut f: impl FnMut(&World)) {
        for m in &self.shared.chunks {
            let c = lock(m);
            for w in &c.worlds {
                f(w);
            }
        }
    }

    /// Every world's episode counter (`World::episode_index`, which scripted encounters
    /// cycle on), in world order. [`Batch::reseed`] keeps them, so a resumed trainer
    /// restores them with [`Batch::set_episode_indices`].
    pub fn episode_indices(&self) -> Vec<u64> {
        let mut v = Vec::new();
        self.for_each_world(|w| v.push(w.episode_index));
        v
    }

    /// Sets the worlds' episode counters, in world order (see [`Batch::episode_indices`]).
    pub fn set_episode_indices(&mut self, indices: &[u64]) {
        let mut k = 0;
        for m in &self.shared.chunks {
            let mut c = lock(m);
            for w in &mut c.worlds {
                if let Some(&e) = indices.get(k) {
                    w.episode_index = e;
                }
                k += 1;
            }
        }
    }
}

impl Drop for Batch {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if !self.workers.is_empty() {
            self.shared.gate.start();
        }
        for h in self.workers.drain(..) {
            let _ = h.join();
        }
    }
}
