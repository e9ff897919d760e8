//! Deterministic evaluation of a controller on a stage or a scenario, over a fixed,
//! held-out set of episodes, summarised as the metrics JSON.
//!
//! Any controller that implements [`Pilot`] is evaluated by [`evaluate_pilot`] on exactly
//! the same episodes and metrics: the learned policy ([`LstmPilot`], the mean action,
//! through [`evaluate`]) and the classical baselines of [`crate::classical`].
//!
//! The episode set is `portpilot_sim::plan::EvalPlan`'s: `n_envs` worlds x `quota`
//! episodes each, seeded from the evaluation seed's own stream (`SALT_EVAL`), which
//! training never draws from. Every world runs exactly its quota, so the set does not
//! favour short episodes; the SIL simulator node runs the same plan.

use crate::net::{ParamArena, StepWorkspace};
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_protocol::policy::Policy;
use portpilot_protocol::{ACTION_DIM, ActionSpec, OBS_DIM, SensorFrame, WireMessage};
use portpilot_sim::batch::Batch;
use portpilot_sim::metrics::{Summary, Tally, UsvEpisode};
use portpilot_sim::plan::EvalPlan;
use portpilot_sim::scenario::Scenario;
use portpilot_sim::stage::Stage;
use portpilot_sim::world::WorldConfig;
use std::sync::Arc;

pub use portpilot_sim::plan::SALT_EVAL;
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

/// What a [`Pilot`] sees at one decision tick, for every agent slot of the batch at once.
///
/// Slot `a` is world `a / usvs_per_env`, USV `a % usvs_per_env` (see `portpilot_sim::batch`).
/// A slot whose USV is not under way holds zero observations and a default frame; its
/// action is ignored.
#[derive(Clone, Copy)]
pub struct PilotInput<'a> {
    /// Policy observations built by `portpilot_protocol::observe`, `[agents, OBS_DIM]`.
    pub obs: &'a [f32],
    /// The sensor frames the observations were built from, `[agents]`.
    pub frames: &'a [SensorFrame],
}

/// A controller that drives every USV of an evaluation batch, one tick at a time.
///
/// Per tick, [`evaluate_pilot`] first calls [`Pilot::reset`] for every slot that starts a
/// new episode, then [`Pilot::act`] once for the whole batch (so a network can run one
/// batched step), then steps the simulator with the actions.
pub trait Pilot {
    /// The scaling of the normalised actions this pilot writes.
    fn action_spec(&self) -> ActionSpec;
    /// Forgets everything about slot `agent`: its next input starts a new episode.
    fn reset(&mut self, agent: usize);
    /// Writes the normalised action `[yaw-rate, surge]` of every slot into `actions`
    /// (`[agents, ACTION_DIM]`, each component in `[-1, 1]`).
    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]);
    /// Whether `act` writes physical demands (yaw rate rad/s, surge m/s) instead of
    /// normalised actions. Default `false`.
    fn physical(&self) -> bool {
        false
    }
}

/// The onboard autopilot as a [`Pilot`]: one in-process [`Autopilot`] per slot, fed its
/// frame as wire bytes through [`Autopilot::tick_on_arrival`] (the schedule of a SIL
/// autopilot), shield and failsafe included, its `Command` applied as the vessel's
/// demands. The reference the SIL runs are compared with: same episodes, same bytes,
/// same commands.
pub struct OnboardPilot {
    aps: Vec<Autopilot>,
    spec: ActionSpec,
    wire: Vec<u8>,
}

impl OnboardPilot {
    /// `agents` autopilots for worlds of `usvs` USVs (slot `a` is vessel `a % usvs`),
    /// from the policy file's bytes, with the shield on or off.
    pub fn new(
        policy_bytes: &[u8],
        agents: usize,
        usvs: usize,
        shield: bool,
    ) -> anyhow::Result<Self> {
        let mut aps = Vec::with_capacity(agents);
        for a in 0..agents {
            let cfg = AutopilotConfig {
                vessel_id: (a % usvs.max(1)) as u32,
                shield_enabled: shield,
                ..AutopilotConfig::default()
            };
            aps.push(
                Autopilot::new(policy_bytes, cfg).map_err(|e| {
                    anyhow::anyhow!("the onboard autopilot refused the policy: {e}")
                })?,
            );
        }
        let spec = aps
            .first()
            .map_or(ActionSpec::default(), |ap| ap.network().action_spec());
        Ok(Self {
            aps,
            spec,
            wire: vec![0; SensorFrame::WIRE_LEN],
        })
    }
}

impl Pilot for OnboardPilot {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, _agent: usize) {
        // A new episode is a new mission in the frame: the autopilot restarts itself.
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        for (a, ap) in self.aps.iter_mut().enumerate() {
            let f = &input.frames[a];
            let (yaw, surge) = if f.seq == 0 || f.encode(&mut self.wire).is_err() {
                // Not under way (or a frame the wire format refuses): stop.
                (0.0, 0.0)
            } else {
                let c = ap.tick_on_arrival(&self.wire);
                (c.yaw_rate, c.surge_speed)
            };
            actions[a * ACTION_DIM] = yaw;
            actions[a * ACTION_DIM + 1] = surge;
        }
    }

    fn physical(&self) -> bool {
        true
    }
}

/// The learned policy as a [`Pilot`]: one batched LSTM step per tick, the mean action,
/// a recurrent state per slot that is zeroed at each episode start.
pub struct LstmPilot {
    params: ParamArena,
    spec: ActionSpec,
    ws: StepWorkspace,
    /// Hidden state, `[agents, H]`.
    h: Vec<f32>,
    /// Cell state, `[agents, H]`.
    c: Vec<f32>,
    agents: usize,
}

impl LstmPilot {
    /// The policy's network for `agents` slots, every recurrent state zero.
    pub fn new(policy: &Policy, agents: usize) -> anyhow::Result<Self> {
        let params = ParamArena::from_policy(policy)?;
        let d = params.dims();
        Ok(Self {
            ws: StepWorkspace::new(d, agents),
            h: vec![0.0; agents * d.h],
            c: vec![0.0; agents * d.h],
            spec: policy.action,
            params,
            agents,
        })
    }
}

impl Pilot for LstmPilot {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, agent: usize) {
        let hd = self.params.dims().h;
        if let Some(h) = self.h.get_mut(agent * hd..(agent + 1) * hd) {
            h.fill(0.0);
        }
        if let Some(c) = self.c.get_mut(agent * hd..(agent + 1) * hd) {
            c.fill(0.0);
        }
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        let n = self.agents;
        let (mean, _) = self.ws.step(
            &self.params,
            &input.obs[..n * OBS_DIM],
            &mut self.h,
            &mut self.c,
        );
        actions[..n * ACTION_DIM].copy_from_slice(mean);
    }
}

/// Agent slots, worlds and per-world episode quota of an evaluation of `episodes`
/// USV-episodes on `src`: `(agents, n_envs, quota)`.
fn layout(src: &Source, episodes: usize) -> (usize, usize, u64) {
    let plan = EvalPlan::new(src.usvs(), episodes, 0);
    (plan.n_envs * src.usvs(), plan.n_envs, plan.quota)
}

/// Evaluates `policy` (its mean action) on `episodes` USV-episodes (rounded up to whole
/// world episodes): [`evaluate_pilot`] with an [`LstmPilot`].
pub fn evaluate(
    policy: &Policy,
    src: &Source,
    episodes: usize,
    seed: u64,
    threads: usize,
    cfg: &WorldConfig,
) -> anyhow::Result<(Summary, Vec<UsvEpisode>)> {
    evaluate_pilot(
        |agents| LstmPilot::new(policy, agents),
        src,
        episodes,
        seed,
        threads,
        cfg,
    )
}

/// Evaluates the pilot that `make(agents)` builds for the batch's `agents` slots on
/// `episodes` USV-episodes (rounded up to whole world episodes) of `src`, seeded by
/// `seed`'s evaluation stream: the same episodes, in the same order, for every pilot.
pub fn evaluate_pilot<P: Pilot>(
    make: impl FnOnce(usize) -> anyhow::Result<P>,
    src: &Source,
    episodes: usize,
    seed: u64,
    threads: usize,
    cfg: &WorldConfig,
) -> anyhow::Result<(Summary, Vec<UsvEpisode>)> {
    let usvs = src.usvs().max(1);
    let (agents, n_envs, quota) = layout(src, episodes);
    let mut pilot = make(agents)?;
    let spec = pilot.action_spec();
    let base = EvalPlan::new(usvs, episodes, seed).base_seed;
    let mut batch = match src {
        Source::Stage(st) => {
            let map = Arc::new(portpilot_sim::map::builtin(&st.map)?);
            Batch::new(st, map, cfg, spec, n_envs, threads, base)
        }
        Source::Scenario(sc) => {
            Batch::from_scenario(Arc::clone(sc), cfg, spec, n_envs, threads, base)
        }
    };
    let n = batch.n_agents();
    anyhow::ensure!(n == agents, "batch has {n} agent slots, expected {agents}");
    let mut actions = vec![0.0f32; n * ACTION_DIM];
    let mut kept = Vec::with_capacity(n_envs * quota as usize * usvs);
    let mut finished = Vec::new();
    let mut done_envs = vec![false; n_envs];
    while !done_envs.iter().all(|&x| x) {
        for (a, _) in batch.first.iter().enumerate().filter(|(_, f)| **f) {
            pilot.reset(a);
        }
        let input = PilotInput {
            obs: &batch.obs[..n * OBS_DIM],
            frames: &batch.frames[..n],
        };
        pilot.act(&input, &mut actions);
        if pilot.physical() {
            batch.step_demands(&actions);
        } else {
            batch.step(&actions);
        }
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
