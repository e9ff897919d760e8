//! `run`: the autopilot process.
//!
//! Deadline schedule (deployment): three threads, and only fixed-size buffers cross
//! between them:
//!
//! ```text
//!  zenoh runtime ──callback──► Inbox (latest frame, [u8; N] under a mutex)
//!                                   │ copy out
//!                              tick thread: Autopilot::tick → encode Command / Status
//!                                   │ try_send([u8; M])   (bounded, preallocated)
//!  zenoh publishers ◄── I/O thread ◄┘
//! ```
//!
//! The tick thread never allocates, never blocks on the network and never waits for the
//! I/O thread: a full outgoing queue drops the message and counts it. Zenoh allocates on
//! its own threads (the callback copies into the inbox; the I/O thread builds payloads).
//! Tick `k` starts at `t0 + k * period` (absolute deadlines, so jitter does not
//! accumulate); a tick that starts after the next deadline is an overrun and the missed
//! deadlines are skipped, not bunched.
//!
//! Frame schedule (lockstep SIL, sensor-driven vessels): the frame *is* the clock, so
//! the tick runs where the frame arrives, in zenoh's receive callback, on the sensor's
//! clock ([`Autopilot::tick_on_arrival`]), and the command is published from there: the
//! shortest path from frame to command, with no thread hand-over on the way. A
//! watchdog thread ticks with nothing once `watchdog` passes without a frame (armed at
//! the first frame; `--watchdog-ms 0` turns it off for lockstep runs, where a vessel
//! must not advance its own clock while the simulator waits). The autopilot's tick
//! allocates nothing on either schedule; only zenoh's own receive and publish code does.
//!
//! Missions come on the vessel's mission key, from the mission authority's puts and,
//! once at start, as the answer to a query on that key (so an autopilot that starts
//! after its mission was issued asks for it). On the frame schedule a mission is judged
//! in zenoh's callback, in arrival order with the frames of the same link; on the
//! deadline schedule the callback queues it (a few fixed-size slots) and the tick thread
//! judges every queued mission, in order, before the tick's frame.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use crate::timing::Histogram;

use anyhow::Context;
use portpilot_onboard::autopilot::{Autopilot, FrameInput};
use portpilot_onboard::stop::Stop;
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, Mission, SensorFrame, Status, WireMessage};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::{RunArgs, Schedule, autopilot_config, load, share_weights};

/// Inbox capacity: one byte more than a frame, so an oversized message still fails to
/// decode (as trailing bytes) instead of being cut to a valid-looking frame.
const RX_CAP: usize = SensorFrame::WIRE_LEN + 1;

/// Outgoing buffer size: the larger of a Command and a Status.
const OUT_CAP: usize = if Command::WIRE_LEN > Status::WIRE_LEN {
    Command::WIRE_LEN
} else {
    Status::WIRE_LEN
};

/// Outgoing queue depth (messages): a few ticks' worth.
const OUT_DEPTH: usize = 64;

struct Slot {
    buf: [u8; RX_CAP],
    len: usize,
    fresh: bool,
}

/// The latest received frame, handed from zenoh's callback to the tick thread.
pub struct Inbox {
    slot: Mutex<Slot>,
    received: AtomicU64,
    overwritten: AtomicU64,
}

impl Inbox {
    fn new() -> Self {
        Self {
            slot: Mutex::new(Slot {
                buf: [0; RX_CAP],
                len: 0,
                fresh: false,
            }),
            received: AtomicU64::new(0),
            overwritten: AtomicU64::new(0),
        }
    }

    /// Stores a message as the latest (zenoh's thread).
    fn put(&self, bytes: &[u8]) {
        let n = bytes.len().min(RX_CAP);
        let mut s = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        s.buf[..n].copy_from_slice(&bytes[..n]);
        s.len = n;
        if s.fresh {
            self.overwritten.fetch_add(1, Ordering::Relaxed);
        }
        s.fresh = true;
        self.received.fetch_add(1, Ordering::Relaxed);
    }

    /// Copies out the latest message if one arrived since the last take; its length.
    fn take(&self, out: &mut [u8; RX_CAP]) -> Option<usize> {
        let mut s = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        Self::take_locked(&mut s, out)
    }

    fn take_locked(s: &mut Slot, out: &mut [u8; RX_CAP]) -> Option<usize> {
        if !s.fresh {
            return None;
        }
        s.fresh = false;
        out[..s.len].copy_from_slice(&s.buf[..s.len]);
        Some(s.len)
    }
}

/// Mission inbox slot size: one byte more than a mission, for the reason of [`RX_CAP`].
const MISSION_CAP: usize = Mission::WIRE_LEN + 1;

/// Missions queued between two ticks of the deadline schedule: more than a mission
/// authority sends in one tick period (a put, and the answer to the start-up query).
const MISSION_SLOTS: usize = 4;

struct MissionSlots {
    buf: [[u8; MISSION_CAP]; MISSION_SLOTS],
    len: [usize; MISSION_SLOTS],
    /// Index of the oldest queued mission.
    head: usize,
    queued: usize,
}

/// Missions received since the last tick (deadline schedule), oldest first. A full
/// queue drops its oldest entry: the newer orders supersede it.
pub struct MissionInbox {
    slots: Mutex<MissionSlots>,
    dropped: AtomicU64,
}

impl MissionInbox {
    fn new() -> Self {
        Self {
            slots: Mutex::new(MissionSlots {
                buf: [[0; MISSION_CAP]; MISSION_SLOTS],
                len: [0; MISSION_SLOTS],
                head: 0,
                queued: 0,
            }),
            dropped: AtomicU64::new(0),
        }
    }

    /// Queues a message (zenoh's thread).
    fn put(&self, bytes: &[u8]) {
        let n = bytes.len().min(MISSION_CAP);
        let mut s = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        if s.queued == MISSION_SLOTS {
            s.head = (s.head + 1) % MISSION_SLOTS;
            s.queued -= 1;
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        let i = (s.head + s.queued) % MISSION_SLOTS;
        s.buf[i][..n].copy_from_slice(&bytes[..n]);
        s.len[i] = n;
        s.queued += 1;
    }

    /// Hands every queued message to `ap`, oldest first (the tick thread).
    fn drain_into(&self, ap: &mut Autopilot) {
        let mut s = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        while s.queued > 0 {
            let i = s.head;
            let n = s.len[i];
            ap.mission_bytes(&s.buf[i][..n]);
            s.head = (s.head + 1) % MISSION_SLOTS;
            s.queued -= 1;
        }
    }
}

#[derive(Clone, Copy)]
enum OutTopic {
    Cmd,
    Status,
}

struct Out {
    topic: OutTopic,
    len: usize,
    buf: [u8; OUT_CAP],
}

/// What the tick thread reports at the end.
struct TickReport {
    status: Status,
    dropped_out: u64,
    encode_errors: u64,
    publish_errors: u64,
    /// [`TickLoop::compute`] and [`TickLoop::compute_and_send`] as summaries.
    compute_us: serde_json::Value,
    compute_and_send_us: serde_json::Value,
}

/// Where encoded messages go.
enum Sink {
    /// The bounded queue to the I/O thread (deadline schedule).
    Queue(SyncSender<Out>),
    /// Straight to the publishers, from the thread that ticked (frame schedule).
    Direct(Box<Direct>),
}

struct Direct {
    cmd: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    errors: u64,
}

struct Outbox {
    sink: Sink,
    dropped: u64,
    encode_errors: u64,
}

impl Outbox {
    fn send<M: WireMessage>(&mut self, topic: OutTopic, m: &M) {
        let mut msg = Out {
            topic,
            len: 0,
            buf: [0; OUT_CAP],
        };
        let Ok(n) = m.encode(&mut msg.buf) else {
            self.encode_errors += 1;
            return;
        };
        msg.len = n;
        match &mut self.sink {
            Sink::Queue(tx) => {
                if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(msg)
                {
                    self.dropped += 1;
                }
            }
            Sink::Direct(d) => {
                let p = match topic {
                    OutTopic::Cmd => &d.cmd,
                    OutTopic::Status => &d.status,
                };
                if let Err(e) = p.put(&msg.buf[..n]).wait() {
                    d.errors += 1;
                    if d.errors <= 5 {
                        eprintln!("portpilot-onboard: publish failed: {e}");
                    }
                }
            }
        }
    }

    fn publish_errors(&self) -> u64 {
        match self.sink {
            Sink::Queue(_) => 0,
            Sink::Direct(ref d) => d.errors,
        }
    }
}

struct TickLoop {
    ap: Autopilot,
    inbox: Arc<Inbox>,
    missions: Arc<MissionInbox>,
    out: Outbox,
    stop: Stop,
    period: Duration,
    status_every: u64,
    max_ticks: Option<u64>,
    rx: [u8; RX_CAP],
    /// Each tick's computation (decode, failsafe, network, shield).
    compute: Histogram,
    /// Each tick's computation and the hand-over of its messages (the publication on
    /// the frame schedule, the queue on the deadline schedule).
    compute_and_send: Histogram,
}

impl TickLoop {
    /// Sends a tick's command (and status, when due); `start` is when the tick began.
    fn emit(&mut self, cmd: &Command, start: Instant, overrun: bool) {
        let compute = start.elapsed();
        self.ap.record_timing(compute.as_nanos() as u64, overrun);
        self.compute.record(compute);
        self.out.send(OutTopic::Cmd, cmd);
        // Vessel i reports at the ticks k with k + i a multiple of the interval, so a
        // fleet's statuses are spread over the ticks rather than sent all at once.
        let ticks = self.ap.status().ticks + u64::from(self.ap.config().vessel_id);
        if self.status_every > 0 && ticks.is_multiple_of(self.status_every) {
            let st = self.ap.status();
            self.out.send(OutTopic::Status, &st);
        }
        self.compute_and_send.record(start.elapsed());
    }

    /// The end-of-run figures (the I/O thread's publish errors are added by its owner).
    fn report(&self) -> TickReport {
        TickReport {
            status: self.ap.status(),
            dropped_out: self.out.dropped,
            encode_errors: self.out.encode_errors,
            publish_errors: self.out.publish_errors(),
            compute_us: self.compute.summary(),
            compute_and_send_us: self.compute_and_send.summary(),
        }
    }

    /// Whether the loop is over: a stop was requested or the tick limit reached (which
    /// requests the stop, so that every sleeper of the process wakes).
    fn done(&self) -> bool {
        if self.stop.requested() {
            return true;
        }
        let limit = self.max_ticks.is_some_and(|m| self.ap.status().ticks >= m);
        if limit {
            self.stop.request();
        }
        limit
    }

    fn deadline(&mut self) {
        let t0 = Instant::now();
        let mut k: u32 = 0;
        while !self.done() {
            let deadline = t0 + self.period * k;
            let now = Instant::now();
            if deadline > now {
                // Until the deadline, or sooner if a stop is requested.
                self.stop.sleep(deadline - now);
                continue;
            }
            let start = Instant::now();
            self.missions.drain_into(&mut self.ap);
            let n = self.inbox.take(&mut self.rx);
            let now_ns = (start - t0).as_nanos() as u64;
            let input = match n {
                Some(n) => FrameInput::Bytes(&self.rx[..n]),
                None => FrameInput::Nothing,
            };
            let cmd = self.ap.tick(now_ns, input);
            // Overrun: this tick began after the next deadline had already passed.
            let overrun = start >= deadline + self.period;
            self.emit(&cmd, start, overrun);
            k += 1;
            // Skip deadlines already missed rather than running them back to back.
            let after = Instant::now();
            while t0 + self.period * (k + 1) <= after {
                k += 1;
            }
        }
    }
}

/// The frame schedule's state, shared by zenoh's callback and the watchdog thread.
struct FrameDriver {
    tl: TickLoop,
    last_tick: Instant,
    /// The watchdog arms at the first frame: before it the vessel is in its start-up
    /// minimum-risk state and there is no stream to go stale.
    armed: bool,
    received: u64,
}

impl FrameDriver {
    fn on_frame(&mut self, bytes: &[u8]) {
        self.received += 1;
        if self.tl.done() {
            return;
        }
        let start = Instant::now();
        self.armed = true;
        let cmd = self.tl.ap.tick_on_arrival(bytes);
        self.last_tick = start;
        self.tl.emit(&cmd, start, false);
        // Reaching the tick limit wakes the watchdog thread, which ends the run.
        let _ = self.tl.done();
    }

    /// Judges a mission message (zenoh's callback: in order with the link's frames).
    fn on_mission(&mut self, bytes: &[u8]) {
        self.tl.ap.mission_bytes(bytes);
    }

    /// Ticks with nothing if the watchdog has expired; how long until it next may.
    fn on_watchdog(&mut self, watchdog: Option<Duration>) -> Duration {
        let since = self.last_tick.elapsed();
        let Some(watchdog) = watchdog else {
            return Duration::MAX;
        };
        if !self.armed || self.tl.done() {
            return watchdog;
        }
        if since < watchdog {
            return watchdog - since;
        }
        let start = Instant::now();
        let cmd = self.tl.ap.tick_watchdog(since.as_nanos() as u64);
        self.last_tick = start;
        self.tl.emit(&cmd, start, false);
        watchdog
    }
}

fn alive(session: &zenoh::Session, v: u32) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(keys::key(v, Topic::Alive))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the liveliness token: {e}"))
}

/// Subscribes `handle` to vessel `v`'s mission key, then asks the mission authority
/// for the active mission (its answer goes to `handle` too; no answer if it has none or
/// is not up yet: its next put will come).
fn subscribe_missions<F>(
    session: &zenoh::Session,
    v: u32,
    handle: F,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>>
where
    F: Fn(&[u8]) + Send + Sync + Clone + 'static,
{
    let key = keys::key(v, Topic::Mission);
    let h = handle.clone();
    let sub = session
        .declare_subscriber(&key)
        .callback(move |sample| h(&sample.payload().to_bytes()))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe to the missions: {e}"))?;
    session
        .get(&key)
        .callback(move |reply| {
            if let Ok(sample) = reply.result() {
                handle(&sample.payload().to_bytes());
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot ask for the active mission: {e}"))?;
    Ok(sub)
}

fn lock(d: &Mutex<FrameDriver>) -> std::sync::MutexGuard<'_, FrameDriver> {
    d.lock().unwrap_or_else(PoisonError::into_inner)
}

fn io_loop(
    rx: Receiver<Out>,
    cmd: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
) -> u64 {
    let mut errors = 0u64;
    for m in rx {
        let bytes = m.buf[..m.len].to_vec();
        let r = match m.topic {
            OutTopic::Cmd => cmd.put(bytes).wait(),
            OutTopic::Status => status.put(bytes).wait(),
        };
        if let Err(e) = r {
            errors += 1;
            if errors <= 5 {
                eprintln!("portpilot-onboard: publish failed: {e}");
            }
        }
    }
    errors
}

/// Runs the autopilot until SIGINT/SIGTERM (or `--max-ticks`).
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.tick_ms > 0, "--tick-ms must be positive");
    let config = autopilot_config(args.vessel, args.tick_ms, !args.no_shield);
    let mut ap = load(&args.policy, config)?;
    share_weights(&mut ap, args.share_weights.as_deref());
    let stop = Stop::on_signals().context("cannot install the signal handlers")?;

    let session = args.net()?.open()?;
    let v = args.vessel;
    let cmd_pub = session
        .declare_publisher(keys::key(v, Topic::Cmd))
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the command publisher: {e}"))?;
    let status_pub = session
        .declare_publisher(keys::key(v, Topic::Status))
        .congestion_control(CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the status publisher: {e}"))?;
    let period = Duration::from_millis(args.tick_ms);
    let schedule = args.schedule;
    // `None`: off (lockstep: time advances with the frames alone).
    let watchdog = match args.watchdog_ms {
        None => Some(period),
        Some(0) => None,
        Some(ms) => Some(Duration::from_millis(ms)),
    };
    let inbox = Arc::new(Inbox::new());
    let missions = Arc::new(MissionInbox::new());
    let tick_loop = |sink| TickLoop {
        ap,
        inbox: Arc::clone(&inbox),
        missions: Arc::clone(&missions),
        out: Outbox {
            sink,
            dropped: 0,
            encode_errors: 0,
        },
        stop: stop.clone(),
        period,
        status_every: args.status_every,
        max_ticks: args.max_ticks,
        rx: [0; RX_CAP],
        compute: Histogram::new(),
        compute_and_send: Histogram::new(),
    };
    eprintln!(
        "portpilot-onboard: vessel {v}: {} schedule, tick {} ms, shield {}",
        match schedule {
            Schedule::Deadline => "deadline",
            Schedule::Frame => "frame",
        },
        args.tick_ms,
        if args.no_shield { "off" } else { "on" }
    );
    // Subscribing comes last but one, so no frame meets a half-built autopilot; the
    // token, last, tells the simulator this vessel is ready.
    let (sub, token, report, received) = match schedule {
        Schedule::Deadline => {
            let sink = Arc::clone(&missions);
            let on_mission = move |bytes: &[u8]| sink.put(bytes);
            let mission_sub = subscribe_missions(&session, v, on_mission)?;
            let sink = Arc::clone(&inbox);
            let sub = session
                .declare_subscriber(keys::key(v, Topic::Sensors))
                .callback(move |sample| sink.put(&sample.payload().to_bytes()))
                .wait()
                .map_err(|e| anyhow::anyhow!("cannot subscribe to the sensors: {e}"))?;
            let token = alive(&session, v)?;
            let (tx, rx) = sync_channel::<Out>(OUT_DEPTH);
            let io = thread::Builder::new()
                .name("zenoh-io".into())
                .spawn(move || io_loop(rx, cmd_pub, status_pub))
                .context("cannot start the I/O thread")?;
            let mut tl = tick_loop(Sink::Queue(tx));
            let _keep = mission_sub;
            let ticker = thread::Builder::new()
                .name("tick".into())
                .spawn(move || {
                    tl.deadline();
                    tl.report()
                })
                .context("cannot start the tick thread")?;
            let mut report = ticker
                .join()
                .map_err(|_| anyhow::anyhow!("the tick thread panicked"))?;
            // The tick thread's sender is gone: the I/O thread drains the queue and ends.
            report.publish_errors = io
                .join()
                .map_err(|_| anyhow::anyhow!("the I/O thread panicked"))?;
            (sub, token, report, inbox.received.load(Ordering::Relaxed))
        }
        Schedule::Frame => {
            let driver = Arc::new(Mutex::new(FrameDriver {
                tl: tick_loop(Sink::Direct(Box::new(Direct {
                    cmd: cmd_pub,
                    status: status_pub,
                    errors: 0,
                }))),
                last_tick: Instant::now(),
                armed: false,
                received: 0,
            }));
            let d = Arc::clone(&driver);
            let mission_sub =
                subscribe_missions(&session, v, move |bytes: &[u8]| lock(&d).on_mission(bytes))?;
            let d = Arc::clone(&driver);
            let sub = session
                .declare_subscriber(keys::key(v, Topic::Sensors))
                .callback(move |sample| lock(&d).on_frame(&sample.payload().to_bytes()))
                .wait()
                .map_err(|e| anyhow::anyhow!("cannot subscribe to the sensors: {e}"))?;
            let token = alive(&session, v)?;
            // This thread is the watchdog: it sleeps until the watchdog could next
            // expire, or until a stop (a signal, or the tick limit reached in the
            // callback), and wakes for nothing else.
            loop {
                let next = {
                    let mut g = lock(&driver);
                    if g.tl.done() {
                        break;
                    }
                    g.on_watchdog(watchdog)
                };
                stop.sleep(next);
            }
            drop(mission_sub);
            let g = lock(&driver);
            (sub, token, g.tl.report(), g.received)
        }
    };
    drop(token);
    drop(sub);
    session
        .close()
        .wait()
        .map_err(|e| anyhow::anyhow!("closing the session: {e}"))?;
    let s = report.status;
    let out = serde_json::json!({
        "vessel": v,
        "ticks": s.ticks,
        "overruns": s.overruns,
        "max_tick_ns": s.max_tick_ns,
        "frames_received": received,
        "frames_overwritten": inbox.overwritten.load(Ordering::Relaxed),
        "frames_ok": s.frames_ok,
        "frames_crc": s.frames_crc,
        "frames_malformed": s.frames_malformed,
        "frames_invalid": s.frames_invalid,
        "frames_out_of_order": s.frames_out_of_order,
        "frames_missed": s.frames_missed,
        "stale_events": s.stale_events,
        "stuck_events": s.stuck_events,
        "policy_non_finite": s.policy_non_finite,
        "shield_overrides": s.shield_overrides,
        "failsafe_ticks": s.failsafe_ticks,
        "missions_accepted": s.missions_accepted,
        "missions_refused": s.missions_refused,
        "missions_dropped": missions.dropped.load(Ordering::Relaxed),
        "frames_foreign_mission": s.frames_foreign_mission,
        "outgoing_dropped": report.dropped_out,
        "encode_errors": report.encode_errors,
        "publish_errors": report.publish_errors,
        "tick_compute_us": report.compute_us,
        "tick_compute_and_send_us": report.compute_and_send_us,
    });
    println!("{out}");
    eprintln!(
        "portpilot-onboard: vessel {v}: stopped after {} ticks",
        s.ticks
    );
    Ok(())
}
