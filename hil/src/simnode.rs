//! The simulator as a zenoh node: each tick it publishes every active USV's
//! `SensorFrame` on `portpilot/<vessel>/sensors` and applies the latest `Command`
//! received on `portpilot/<vessel>/cmd`.
//!
//! # Missions
//!
//! The node is the SIL's mission authority. At the start of every episode it puts each
//! vessel's [`Mission`] (a number unique in the run, the next issue of that vessel, the
//! USV's goal, no waypoints) on `portpilot/<vessel>/mission`, before the episode's first
//! frame and through the same session, link and priority as the frames, so an autopilot
//! judges the mission before the frames of its voyage. A queryable on
//! `portpilot/*/mission` answers with each vessel's active mission, so an autopilot that
//! joins late asks for its orders rather than dropping frames until the next episode.
//!
//! # Clocks
//!
//! * **Lockstep**: each tick waits until every live vessel has answered each frame
//!   delivered to it (an autopilot on the frame schedule ticks once per arrival, so an
//!   answer is a command with a higher command `seq`), or until `timeout`. Frames for
//!   one vessel are delivered one at a time and each answer awaited before the next, so
//!   nothing is coalesced and the run is deterministic: the same seeds give the same
//!   episodes, the same commands and the same metrics as an in-process run.
//! * **Real time**: ticks on absolute wall-clock deadlines of `period`; the command
//!   applied is the latest received; a vessel that sent nothing keeps its last command
//!   (its own failsafe decides when that is no longer safe). Sensor-to-command round
//!   trips are measured here (publication of frame `seq` to arrival of the first command
//!   answering it).
//!
//! # Episodes
//!
//! The episodes are those of [`EvalPlan`]: world `env`'s episodes `0..quota`, worlds in
//! order, seeded as the batched evaluator seeds them, so the metrics equal
//! `portpilot-trainer eval` with the same pilot.
//!
//! Vessel `i` of a world is the autopilot `--vessel i`. Commands whose key and body
//! disagree on the vessel, that fail to decode, or that arrive from a partitioned vessel
//! are counted and never applied.

use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, Mission, SensorFrame, Status, WireMessage};
use portpilot_sim::map::Map;
use portpilot_sim::metrics::{Summary, Tally, UsvEpisode};
use portpilot_sim::plan::EvalPlan;
use portpilot_sim::scenario::Scenario;
use portpilot_sim::stage::Stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{World, WorldConfig};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::faults::{FaultPlan, Injected, Injector};

/// What the node simulates.
#[derive(Clone)]
pub enum WorldSource {
    /// A curriculum or evaluation stage on its builtin map.
    Stage(&'static Stage, Arc<Map>),
    /// A user scenario.
    Scenario(Arc<Scenario>),
}

impl WorldSource {
    /// USVs per world.
    pub fn usvs(&self) -> usize {
        match self {
            Self::Stage(s, _) => s.usvs,
            Self::Scenario(s) => s.usvs.len(),
        }
    }

    /// A world seeded with `seed`.
    pub fn world(&self, cfg: &WorldConfig, seed: u64) -> World {
        match self {
            Self::Stage(s, map) => World::new(s, Arc::clone(map), cfg.clone(), seed),
            Self::Scenario(sc) => World::from_scenario(Arc::clone(sc), cfg.clone(), seed),
        }
    }

    /// The map the worlds are on.
    pub fn map(&self) -> Arc<Map> {
        match self {
            Self::Stage(_, m) => Arc::clone(m),
            Self::Scenario(sc) => Arc::clone(&sc.map),
        }
    }
}

/// How ticks are paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// Wait for every live vessel's answer, at most `timeout` per delivery round.
    Lockstep {
        /// Longest wait for answers.
        timeout: Duration,
    },
    /// Wall-clock ticks of `period`.
    Realtime {
        /// Tick period.
        period: Duration,
    },
}

/// Everything a SIL run of the node is configured with.
#[derive(Clone)]
pub struct NodeConfig {
    /// What to simulate.
    pub source: WorldSource,
    /// USV-episodes to run (rounded up as [`EvalPlan`] does).
    pub episodes: usize,
    /// Evaluation seed.
    pub seed: u64,
    /// World settings.
    pub world: WorldConfig,
    /// Tick pacing.
    pub clock: Clock,
    /// Faults to inject.
    pub faults: FaultPlan,
    /// Stop after this many ticks even if episodes remain (soak and latency runs).
    pub max_ticks: Option<u64>,
}

/// A received command, raw and decoded.
#[derive(Clone)]
pub struct Received {
    /// The command.
    pub cmd: Command,
    /// Its wire bytes.
    pub bytes: Vec<u8>,
    /// Arrival.
    pub at: Instant,
}

/// Per-vessel inbound state, shared with zenoh's callbacks.
#[derive(Default)]
struct Inbound {
    /// Latest command per vessel.
    latest: BTreeMap<u32, Received>,
    /// Every command since the last drain (for the recording), in arrival order.
    log: Vec<(u32, Received)>,
    /// Latest status per vessel.
    status: BTreeMap<u32, (Status, Vec<u8>)>,
    /// Statuses since the last drain (for the recording).
    status_log: Vec<(u32, Vec<u8>)>,
    /// Vessels whose liveliness token is present.
    alive: std::collections::BTreeSet<u32>,
    /// Commands refused: undecodable, or key and body vessel disagree.
    refused: u64,
    /// Round trips: (vessel, frame seq) -> publication instant, and the samples.
    sent: BTreeMap<u32, (u64, Instant)>,
    latencies_ns: Vec<u64>,
    /// The active mission of each vessel, as sent (the queryable's answers).
    missions: BTreeMap<u32, Vec<u8>>,
}

struct Shared {
    inbound: Mutex<Inbound>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inbound> {
        self.inbound.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Something that wants to see the run (the MCAP recorder).
pub trait Observer {
    /// A frame delivered to `vessel` at sim time `t_ns` (after fault injection).
    fn sensor(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]);
    /// A command received from `vessel`, stamped with the sim time of the tick it arrived in.
    fn command(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]);
    /// A status received from `vessel`.
    fn status(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]);
    /// A mission sent to `vessel` at sim time `t_ns` (before that tick's frames).
    fn mission(&mut self, vessel: u32, t_ns: u64, bytes: &[u8]);
    /// The world after a tick.
    fn world(&mut self, t_ns: u64, world: &World);
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Episode metrics, as `portpilot-trainer eval` reports them.
    pub summary: Summary,
    /// Every USV-episode, sorted by (world, episode).
    pub episodes: Vec<UsvEpisode>,
    /// Ticks run.
    pub ticks: u64,
    /// Faults injected.
    pub injected: Injected,
    /// Commands refused (undecodable or mismatched vessel).
    pub refused_commands: u64,
    /// Delivery rounds that timed out waiting for a vessel (lockstep).
    pub lockstep_timeouts: u64,
    /// Realtime ticks that started after the following deadline.
    pub missed_ticks: u64,
    /// Sensor-to-command round trips, ns (real time).
    pub latencies_ns: Vec<u64>,
    /// Sensor frames published (after fault injection).
    pub frames_published: u64,
    /// The latest status of each vessel.
    pub statuses: BTreeMap<u32, Status>,
    /// Commands whose values were not finite (never applied).
    pub non_finite_commands: u64,
    /// Missions sent (one per vessel per episode).
    pub missions_sent: u64,
}

/// The simulator node on an open zenoh session.
pub struct SimNode {
    session: zenoh::Session,
    shared: Arc<Shared>,
    publishers: Vec<zenoh::pubsub::Publisher<'static>>,
    mission_publishers: Vec<zenoh::pubsub::Publisher<'static>>,
    token: zenoh::liveliness::LivelinessToken,
    subs: Vec<zenoh::pubsub::Subscriber<()>>,
    queryable: zenoh::query::Queryable<()>,
}

fn zerr(what: &str) -> impl FnOnce(zenoh::Error) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{what}: {e}")
}

impl SimNode {
    /// Declares the node's publishers (for `vessels` vessels), subscribers and
    /// liveliness token on `session`.
    pub fn new(session: zenoh::Session, vessels: usize) -> anyhow::Result<Self> {
        let shared = Arc::new(Shared {
            inbound: Mutex::new(Inbound::default()),
            changed: Condvar::new(),
        });
        let mut publishers = Vec::with_capacity(vessels);
        let mut mission_publishers = Vec::with_capacity(vessels);
        for v in 0..vessels as u32 {
            publishers.push(
                session
                    .declare_publisher(keys::key(v, Topic::Sensors))
                    .congestion_control(CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("declaring a sensor publisher"))?,
            );
            // As the frames': a mission is never dropped, nor overtaken by a frame.
            mission_publishers.push(
                session
                    .declare_publisher(keys::key(v, Topic::Mission))
                    .congestion_control(CongestionControl::Block)
                    .express(true)
                    .wait()
                    .map_err(zerr("declaring a mission publisher"))?,
            );
        }
        let sh = Arc::clone(&shared);
        let queryable = session
            .declare_queryable(keys::key_all(Topic::Mission))
            .callback(move |query| {
                let answers: Vec<(String, Vec<u8>)> = {
                    let g = sh.lock();
                    g.missions
                        .iter()
                        .map(|(&v, b)| (keys::key(v, Topic::Mission), b.clone()))
                        .collect()
                };
                for (key, bytes) in answers {
                    let asked = zenoh::key_expr::KeyExpr::try_from(key.as_str())
                        .is_ok_and(|k| query.key_expr().intersects(&k));
                    if asked && let Err(e) = query.reply(key.as_str(), bytes).wait() {
                        eprintln!("portpilot-hil: cannot answer a mission query: {e}");
                    }
                }
            })
            .wait()
            .map_err(zerr("declaring the mission queryable"))?;
        let sh = Arc::clone(&shared);
        let cmd_sub = session
            .declare_subscriber(keys::key_all(Topic::Cmd))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes().into_owned();
                let key = keys::parse(sample.key_expr().as_str());
                let mut g = sh.lock();
                match (key, Command::decode(&bytes)) {
                    (Some((v, Topic::Cmd)), Ok(cmd)) if cmd.vessel_id == v => {
                        let r = Received {
                            cmd,
                            bytes,
                            at: Instant::now(),
                        };
                        if let Some(&(seq, t)) = g.sent.get(&v)
                            && cmd.sensor_seq == seq
                        {
                            let ns = r.at.duration_since(t).as_nanos() as u64;
                            g.latencies_ns.push(ns);
                            g.sent.remove(&v);
                        }
                        g.log.push((v, r.clone()));
                        g.latest.insert(v, r);
                    }
                    _ => g.refused += 1,
                }
                drop(g);
                sh.changed.notify_all();
            })
            .wait()
            .map_err(zerr("subscribing to commands"))?;
        let sh = Arc::clone(&shared);
        let status_sub = session
            .declare_subscriber(keys::key_all(Topic::Status))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes().into_owned();
                let key = keys::parse(sample.key_expr().as_str());
                if let (Some((v, Topic::Status)), Ok(st)) = (key, Status::decode(&bytes))
                    && st.vessel_id == v
                {
                    let mut g = sh.lock();
                    g.status_log.push((v, bytes.clone()));
                    g.status.insert(v, (st, bytes));
                }
            })
            .wait()
            .map_err(zerr("subscribing to statuses"))?;
        let sh = Arc::clone(&shared);
        let alive_sub = session
            .liveliness()
            .declare_subscriber(keys::key_all(Topic::Alive))
            .history(true)
            .callback(move |sample| {
                if let Some((v, Topic::Alive)) = keys::parse(sample.key_expr().as_str()) {
                    let mut g = sh.lock();
                    match sample.kind() {
                        zenoh::sample::SampleKind::Put => g.alive.insert(v),
                        zenoh::sample::SampleKind::Delete => g.alive.remove(&v),
                    };
                    drop(g);
                    sh.changed.notify_all();
                }
            })
            .wait()
            .map_err(zerr("subscribing to liveliness"))?;
        let token = session
            .liveliness()
            .declare_token(keys::SIM_ALIVE)
            .wait()
            .map_err(zerr("declaring the simulator's liveliness token"))?;
        Ok(Self {
            session,
            shared,
            publishers,
            mission_publishers,
            token,
            subs: vec![cmd_sub, status_sub, alive_sub],
            queryable,
        })
    }

    /// Vessels alive now.
    pub fn alive(&self) -> Vec<u32> {
        self.shared.lock().alive.iter().copied().collect()
    }

    /// Waits until every one of `vessels` is alive, at most `timeout`.
    pub fn wait_alive(&self, vessels: &[u32], timeout: Duration) -> anyhow::Result<()> {
        let deadline = Instant::now() + timeout;
        let mut g = self.shared.lock();
        loop {
            if vessels.iter().all(|v| g.alive.contains(v)) {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                let missing: Vec<_> = vessels.iter().filter(|v| !g.alive.contains(v)).collect();
                anyhow::bail!("autopilots {missing:?} did not come alive within {timeout:?}");
            }
            g = self
                .shared
                .changed
                .wait_timeout(g, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    fn publish(&self, vessel: u32, bytes: &[u8]) -> anyhow::Result<()> {
        let p = self
            .publishers
            .get(vessel as usize)
            .ok_or_else(|| anyhow::anyhow!("no publisher for vessel {vessel}"))?;
        p.put(bytes.to_vec())
            .wait()
            .map_err(zerr("publishing a sensor frame"))
    }

    /// Puts `mission` on its vessel's mission key and makes it the vessel's answer to
    /// mission queries.
    fn send_mission(&self, mission: &Mission) -> anyhow::Result<Vec<u8>> {
        let v = mission.vessel_id;
        let mut bytes = vec![0u8; Mission::WIRE_LEN];
        mission.encode(&mut bytes)?;
        self.shared.lock().missions.insert(v, bytes.clone());
        let p = self
            .mission_publishers
            .get(v as usize)
            .ok_or_else(|| anyhow::anyhow!("no mission publisher for vessel {v}"))?;
        p.put(bytes.clone())
            .wait()
            .map_err(zerr("publishing a mission"))?;
        Ok(bytes)
    }

    /// Runs the configured episodes and reports.
    pub fn run(
        &self,
        cfg: &NodeConfig,
        mut observer: Option<&mut dyn Observer>,
    ) -> anyhow::Result<RunReport> {
        let usvs = cfg.source.usvs();
        anyhow::ensure!(
            usvs <= self.publishers.len(),
            "the node was declared for {} vessels, the worlds have {usvs}",
            self.publishers.len()
        );
        let plan = EvalPlan::new(usvs, cfg.episodes, cfg.seed);
        let mut inj = Injector::new(cfg.faults.clone(), usvs);
        let mut frame = SensorFrame::default();
        let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
        let mut deliveries: Vec<Vec<Vec<u8>>> = vec![Vec::new(); usvs];
        let mut demands = vec![
            Demand {
                yaw_rate: 0.0,
                surge: 0.0
            };
            usvs
        ];
        let mut kept = Vec::new();
        let mut results = Vec::new();
        let mut tick: u64 = 0;
        let mut t_ns: u64 = 0;
        let (mut timeouts, mut missed, mut non_finite) = (0u64, 0u64, 0u64);
        let mut published = 0u64;
        // Issue numbers per vessel: one more for every mission sent.
        let mut issues = vec![0u64; usvs];
        let mut missions_sent = 0u64;
        let tick_ns = (portpilot_protocol::TICK_PERIOD_S as f64 * 1e9) as u64;
        let t0 = Instant::now();
        'worlds: for env in 0..plan.n_envs {
            let seed0 = plan.seed(env, 0);
            let mut world = cfg.source.world(&cfg.world, seed0);
            world.reset(seed0);
            for k in 0..plan.quota {
                if k > 0 {
                    world.reset(plan.seed(env, k));
                }
                demands.fill(Demand {
                    yaw_rate: 0.0,
                    surge: 0.0,
                });
                if cfg.max_ticks.is_some_and(|m| tick >= m) {
                    break 'worlds;
                }
                // The episode's orders, before its first frame. One mission per world
                // episode of the run: the vessel's autopilot outlives the worlds, so the
                // number must not repeat.
                let number = mission_number(env, plan.quota, k);
                for (i, issue) in issues.iter_mut().enumerate() {
                    let Some(u) = world.usvs.get(i) else {
                        continue;
                    };
                    *issue += 1;
                    let m = u.route.mission(i as u32, *issue, number);
                    let m = Mission {
                        stamp_ns: t_ns,
                        ..m
                    };
                    let bytes = self.send_mission(&m)?;
                    missions_sent += 1;
                    if let Some(o) = observer.as_deref_mut() {
                        o.mission(i as u32, t_ns, &bytes);
                    }
                }
                while !world.episode_over() {
                    if cfg.max_ticks.is_some_and(|m| tick >= m) {
                        break 'worlds;
                    }
                    if let Clock::Realtime { period } = cfg.clock {
                        let deadline = t0 + period * tick as u32;
                        let now = Instant::now();
                        if now < deadline {
                            std::thread::sleep(deadline - now);
                        } else if now > deadline + period {
                            missed += 1;
                        }
                    }
                    // Sense and inject.
                    for (i, out) in deliveries.iter_mut().enumerate() {
                        out.clear();
                        if !world.usvs.get(i).is_some_and(|u| u.active) {
                            continue;
                        }
                        world.sense(i, &mut frame);
                        frame.mission = number;
                        frame.encode(&mut wire)?;
                        inj.deliver(i as u32, tick, &wire, out);
                    }
                    // Deliver, round by round.
                    let rounds = deliveries.iter().map(Vec::len).max().unwrap_or(0);
                    for round in 0..rounds {
                        let mut want = Vec::with_capacity(usvs);
                        {
                            let g = self.shared.lock();
                            for (i, d) in deliveries.iter().enumerate() {
                                if d.get(round).is_some() {
                                    let v = i as u32;
                                    let seq = g.latest.get(&v).map_or(0, |r| r.cmd.seq);
                                    want.push((v, seq + 1));
                                }
                            }
                        }
                        for &(v, _) in &want {
                            let b = &deliveries[v as usize][round];
                            // The round trip is timed from this vessel's own publication.
                            if let Ok(h) = portpilot_protocol::wire::peek_header(b) {
                                self.shared.lock().sent.insert(v, (h.seq, Instant::now()));
                            }
                            self.publish(v, b)?;
                            published += 1;
                            if let Some(o) = observer.as_deref_mut() {
                                o.sensor(v, t_ns, b);
                            }
                        }
                        if let Clock::Lockstep { timeout } = cfg.clock
                            && !self.await_answers(&want, timeout)
                        {
                            timeouts += 1;
                        }
                    }
                    // Apply the latest commands.
                    {
                        let mut g = self.shared.lock();
                        let log = std::mem::take(&mut g.log);
                        let status_log = std::mem::take(&mut g.status_log);
                        for (i, d) in demands.iter_mut().enumerate() {
                            let v = i as u32;
                            let Some(r) = g.latest.get(&v) else {
                                continue;
                            };
                            if inj.partitioned(v, tick) {
                                continue;
                            }
                            let c = r.cmd;
                            if c.yaw_rate.is_finite() && c.surge_speed.is_finite() {
                                *d = Demand {
                                    yaw_rate: f64::from(c.yaw_rate),
                                    surge: f64::from(c.surge_speed),
                                };
                            } else {
                                non_finite += 1;
                            }
                        }
                        drop(g);
                        for (v, r) in &log {
                            if inj.partitioned(*v, tick) {
                                inj.note_ignored_command();
                            }
                            if let Some(o) = observer.as_deref_mut() {
                                o.command(*v, t_ns, &r.bytes);
                            }
                        }
                        if let Some(o) = observer.as_deref_mut() {
                            for (v, b) in &status_log {
                                o.status(*v, t_ns, b);
                            }
                        }
                    }
                    world.step(&demands);
                    tick += 1;
                    t_ns += tick_ns;
                    if let Some(o) = observer.as_deref_mut() {
                        o.world(t_ns, &world);
                    }
                }
                if world.episode_over() {
                    let from = results.len();
                    world.episode_results(&mut results);
                    for e in results.iter_mut().skip(from) {
                        e.env = env;
                        e.episode = k;
                    }
                    kept.append(&mut results);
                }
            }
        }
        kept.sort_by_key(|e| (e.env, e.episode));
        let mut tally = Tally::default();
        for e in &kept {
            tally.add(e);
        }
        let g = self.shared.lock();
        Ok(RunReport {
            summary: tally.summary(),
            episodes: kept,
            ticks: tick,
            injected: inj.counts(),
            refused_commands: g.refused,
            lockstep_timeouts: timeouts,
            missed_ticks: missed,
            latencies_ns: g.latencies_ns.clone(),
            frames_published: published,
            statuses: g.status.iter().map(|(&v, (s, _))| (v, *s)).collect(),
            non_finite_commands: non_finite,
            missions_sent,
        })
    }

    /// Waits until each `(vessel, seq)` has a command with at least that `seq`, for the
    /// vessels still alive; `false` on timeout.
    fn await_answers(&self, want: &[(u32, u64)], timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        let mut g = self.shared.lock();
        loop {
            let done = want.iter().all(|&(v, seq)| {
                !g.alive.contains(&v) || g.latest.get(&v).is_some_and(|r| r.cmd.seq >= seq)
            });
            if done {
                return true;
            }
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            g = self
                .shared
                .changed
                .wait_timeout(g, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// Undeclares everything and closes the session.
    pub fn close(self) -> anyhow::Result<()> {
        drop(self.queryable);
        drop(self.mission_publishers);
        drop(self.subs);
        drop(self.token);
        drop(self.publishers);
        self.session
            .close()
            .wait()
            .map_err(zerr("closing the simulator's session"))
    }
}

/// The mission number of world `env`'s episode `k` in a run of `quota` episodes per
/// world: unique in the run, from 1.
fn mission_number(env: usize, quota: u64, k: u64) -> u32 {
    (env as u64 * quota + k + 1) as u32
}
