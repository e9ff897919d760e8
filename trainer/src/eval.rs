//! Deterministic evaluation of a controller on a stage or a scenario, over a fixed,
//! held-out set of episodes, summarised as the metrics JSON.
//!
//! Any controller that implements [`Pilot`] is evaluated by [`evaluate_pilot`] on exactly
//! the same episodes and metrics: the learned policy ([`LstmPilot`], the mean action,
//! through [`evaluate`]), the individual-policy ablation ([`IndividualPilot`]), the
//! feed-forward baselines (plain PPO, SAC, DDPG:
//! [`crate::baselines::TrainedActor`]) and the classical baselines of
//! [`crate::classical`]. [`Artefact`] / [`load_pilot`] turn any trained method's file
//! into its pilot.
//!
//! The episode set is `portpilot_sim::plan::EvalPlan`'s: `n_envs` worlds x `quota`
//! episodes each, seeded from the evaluation seed's own stream (`SALT_EVAL`), which
//! training never draws from. Every world runs exactly its quota, so the set does not
//! favour short episodes; the SIL simulator node runs the same plan.

use crate::baselines::{ActorFile, TrainedActor};
use crate::config::PolicySharing;
use crate::net::{ParamArena, StepWorkspace};
use crate::sharing::{PartitionedStep, SlotPartition};
use crate::train::{SLOTS_FORMAT, SlotsManifest};
use anyhow::Context;
use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_protocol::policy::{Expect, Policy};
use portpilot_protocol::{
    ACTION_DIM, ActionSpec, MAX_TRACKS, Mission, OBS_DIM, RouteFollower, SensorFrame, Track,
    WireMessage,
};
use portpilot_sim::batch::Batch;
use portpilot_sim::metrics::{Summary, Tally, UsvEpisode};
use portpilot_sim::plan::EvalPlan;
use portpilot_sim::scenario::Scenario;
use portpilot_sim::stage::Stage;
use portpilot_sim::world::WorldConfig;
use std::path::Path;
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
    /// USVs per world.
    pub fn usvs(&self) -> usize {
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
    /// The onboard tracker's tracks the observations were built from, `[agents]`.
    pub tracks: &'a [[Track; MAX_TRACKS]],
    /// The routes (and active legs) the observations were built from, `[agents]`.
    pub routes: &'a [RouteFollower],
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

impl<P: Pilot + ?Sized> Pilot for Box<P> {
    fn action_spec(&self) -> ActionSpec {
        (**self).action_spec()
    }

    fn reset(&mut self, agent: usize) {
        (**self).reset(agent);
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        (**self).act(input, actions);
    }

    fn physical(&self) -> bool {
        (**self).physical()
    }
}

/// The onboard autopilot as a [`Pilot`]: one in-process [`Autopilot`] per slot, fed its
/// frame as wire bytes through [`Autopilot::tick_on_arrival`] (the schedule of a SIL
/// autopilot), shield and failsafe included, its `Command` applied as the vessel's
/// demands. The reference the SIL runs are compared with: same episodes, same bytes,
/// same commands.
///
/// It is each autopilot's mission authority too, as the simulator node is in SIL: at
/// each episode start (the first frame of a new episode) it hands the autopilot that
/// episode's [`Mission`] as wire bytes, with the USV's goal and the next issue number,
/// before the frame.
pub struct OnboardPilot {
    aps: Vec<Autopilot>,
    spec: ActionSpec,
    wire: Vec<u8>,
    mission_wire: Vec<u8>,
    /// Per slot: the mission number last given and its issue.
    missions: Vec<Option<(u32, u64)>>,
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
            missions: vec![None; aps.len()],
            aps,
            spec,
            wire: vec![0; SensorFrame::WIRE_LEN],
            mission_wire: vec![0; Mission::WIRE_LEN],
        })
    }
}

impl Pilot for OnboardPilot {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, _agent: usize) {
        // The episode's mission is given with its first frame (see `act`).
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        for (a, ap) in self.aps.iter_mut().enumerate() {
            let f = &input.frames[a];
            let given = self.missions[a];
            if f.seq != 0 && given.is_none_or(|(number, _)| number != f.mission) {
                // A new episode: its orders, before its first frame.
                let issue = given.map_or(1, |(_, issue)| issue + 1);
                let route = input.routes.get(a).copied().unwrap_or_default();
                let m = Mission {
                    stamp_ns: f.stamp_ns,
                    ..route.mission(f.vessel_id, issue, f.mission)
                };
                if m.encode(&mut self.mission_wire).is_ok() {
                    ap.mission_bytes(&self.mission_wire);
                }
                self.missions[a] = Some((f.mission, issue));
            }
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

/// Zeroes slot `agent`'s recurrent state (`h`, `c`: `[agents, hd]`).
fn zero_state(h: &mut [f32], c: &mut [f32], agent: usize, hd: usize) {
    for s in [h, c] {
        if let Some(x) = s.get_mut(agent * hd..(agent + 1) * hd) {
            x.fill(0.0);
        }
    }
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
        zero_state(&mut self.h, &mut self.c, agent, self.params.dims().h);
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        let n = self.agents;
        if !self.params.layout().arch().memory {
            self.h.fill(0.0);
            self.c.fill(0.0);
        }
        let (mean, _) = self.ws.step(
            &self.params,
            &input.obs[..n * OBS_DIM],
            &mut self.h,
            &mut self.c,
        );
        actions[..n * ACTION_DIM].copy_from_slice(mean);
    }
}

/// The individual-policy ablation as a [`Pilot`]: network `i` drives USV `i` of every
/// world (`i mod networks` in worlds with more USVs than networks), the mean action, one
/// recurrent state per slot zeroed at each episode start.
pub struct IndividualPilot {
    nets: Vec<ParamArena>,
    spec: ActionSpec,
    step: PartitionedStep,
    /// Hidden state, `[agents, H]`.
    h: Vec<f32>,
    /// Cell state, `[agents, H]`.
    c: Vec<f32>,
    agents: usize,
}

impl IndividualPilot {
    /// The slots' networks (`policies[i]` for USV `i`) for `agents` slots of worlds with
    /// `usvs` USVs, every recurrent state zero.
    pub fn new(policies: &[Policy], agents: usize, usvs: usize) -> anyhow::Result<Self> {
        let first = policies.first().context("no slot policy")?;
        anyhow::ensure!(
            policies
                .iter()
                .all(|p| p.arch == first.arch && p.action == first.action),
            "the slot policies differ in architecture or action scaling"
        );
        let nets = policies
            .iter()
            .map(ParamArena::from_policy)
            .collect::<Result<Vec<_>, _>>()?;
        let d = nets[0].dims();
        let usvs = usvs.max(1);
        let part = SlotPartition::new(PolicySharing::Individual, nets.len(), agents / usvs, usvs);
        anyhow::ensure!(
            part.agents() == agents,
            "{agents} slots are not whole worlds of {usvs} USVs"
        );
        Ok(Self {
            step: PartitionedStep::new(d, part),
            h: vec![0.0; agents * d.h],
            c: vec![0.0; agents * d.h],
            spec: first.action,
            nets,
            agents,
        })
    }
}

impl Pilot for IndividualPilot {
    fn action_spec(&self) -> ActionSpec {
        self.spec
    }

    fn reset(&mut self, agent: usize) {
        zero_state(&mut self.h, &mut self.c, agent, self.nets[0].dims().h);
    }

    fn act(&mut self, input: &PilotInput<'_>, actions: &mut [f32]) {
        let n = self.agents;
        if self.nets.iter().any(|p| !p.layout().arch().memory) {
            self.h.fill(0.0);
            self.c.fill(0.0);
        }
        let (mean, _) = self.step.step(
            &self.nets,
            &input.obs[..n * OBS_DIM],
            &mut self.h,
            &mut self.c,
        );
        actions[..n * ACTION_DIM].copy_from_slice(mean);
    }
}

/// A trained method's file, loaded: what [`Artefact::pilot`] evaluates.
#[derive(Debug, Clone)]
pub enum Artefact {
    /// A policy file (the proposed method and its shared ablations): [`LstmPilot`].
    Policy(Policy),
    /// An individual-policy manifest's slot policies, in slot order: [`IndividualPilot`].
    Individual(Vec<Policy>),
    /// A feed-forward baseline's actor file (plain PPO, SAC, DDPG): [`TrainedActor`].
    Actor(Box<ActorFile>),
}

impl Artefact {
    /// Reads `path`, recognising its kind by content: an actor file (magic `PPMA`), an
    /// individual-policy manifest (JSON, [`SlotsManifest`]; its slot files are read from
    /// the manifest's directory), or else a policy file. Every file is fully validated.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        if ActorFile::sniff(&bytes) {
            let f = ActorFile::from_bytes(&bytes)
                .with_context(|| format!("loading actor {}", path.display()))?;
            return Ok(Self::Actor(Box::new(f)));
        }
        if bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') {
            let m: SlotsManifest = serde_json::from_slice(&bytes)
                .with_context(|| format!("{} is not a slot-policy manifest", path.display()))?;
            anyhow::ensure!(
                m.format == SLOTS_FORMAT,
                "{}: unknown manifest format `{}`",
                path.display(),
                m.format
            );
            anyhow::ensure!(!m.slots.is_empty(), "{}: no slot policies", path.display());
            let dir = path.parent().unwrap_or(Path::new("."));
            let policies = m
                .slots
                .iter()
                .map(|f| read_policy(&dir.join(f)))
                .collect::<anyhow::Result<Vec<_>>>()?;
            return Ok(Self::Individual(policies));
        }
        Ok(Self::Policy(
            Policy::from_bytes(&bytes, &Expect::default())
                .with_context(|| format!("loading policy {}", path.display()))?,
        ))
    }

    /// The pilot of this artefact for `agents` slots of worlds with `usvs` USVs.
    pub fn pilot(&self, agents: usize, usvs: usize) -> anyhow::Result<Box<dyn Pilot>> {
        Ok(match self {
            Self::Policy(p) => Box::new(LstmPilot::new(p, agents)?),
            Self::Individual(ps) => Box::new(IndividualPilot::new(ps, agents, usvs)?),
            Self::Actor(f) => Box::new(f.actor.clone()),
        })
    }

    /// The deterministic feed-forward actor, if this is one.
    pub fn actor(&self) -> Option<&TrainedActor> {
        match self {
            Self::Actor(f) => Some(&f.actor),
            _ => None,
        }
    }
}

fn read_policy(path: &Path) -> anyhow::Result<Policy> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Policy::from_bytes(&bytes, &Expect::default())
        .with_context(|| format!("loading policy {}", path.display()))
}

/// Loads any trained method's file ([`Artefact::load`]) as the pilot of `agents` slots of
/// worlds with `usvs` USVs: `evaluate_pilot(|n| load_pilot(path, n, src.usvs()), ..)`.
pub fn load_pilot(path: &Path, agents: usize, usvs: usize) -> anyhow::Result<Box<dyn Pilot>> {
    Artefact::load(path)?.pilot(agents, usvs)
}

/// Evaluates any trained method's file ([`Artefact::load`], read once) with
/// [`evaluate_pilot`]: the same episodes for every method.
pub fn evaluate_artefact(
    path: &Path,
    src: &Source,
    episodes: usize,
    seed: u64,
    threads: usize,
    cfg: &WorldConfig,
) -> anyhow::Result<(Summary, Vec<UsvEpisode>)> {
    let art = Artefact::load(path)?;
    let usvs = src.usvs();
    evaluate_pilot(|n| art.pilot(n, usvs), src, episodes, seed, threads, cfg)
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
            tracks: &batch.tracks[..n],
            routes: &batch.routes[..n],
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
