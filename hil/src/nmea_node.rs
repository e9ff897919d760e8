//! `portpilot-hil nmea`: the hardware-in-the-loop bridge process. It reads an NMEA 0183
//! stream (a TCP source such as a multiplexer or AIS receiver, or a device or recorded
//! file), keeps the vessel's own state and its AIS targets in an [`NmeaBridge`],
//! publishes a `SensorFrame` on `portpilot/<vessel>/sensors` at a fixed rate whenever
//! the own state is complete, and turns every `Command` received on
//! `portpilot/<vessel>/cmd` into `$--HTC` + `$PPPLC` sentences written back to the TCP
//! source (or to standard output for a device or file input).
//!
//! The bridge is the vessel's mission authority: at start it puts the mission to the
//! configured goal ([`NmeaBridge::mission`]) on `portpilot/<vessel>/mission`, before the
//! first frame, and answers queries on that key with it, so an autopilot started after
//! the bridge asks for its orders. A route the vessel's chart plotter sends (WPL + RTE)
//! that the bridge accepts is a new mission: it is put on the key before the first frame
//! that carries its number, and answers the queries from then on.
//!
//! A serial device must be configured before it is opened here (e.g.
//! `stty -F /dev/ttyUSB0 38400 raw`): the bridge reads bytes and nothing else.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use anyhow::Context;
use portpilot_onboard::node::NetConfig;
use portpilot_protocol::geo::GeoOrigin;
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, Mission, SensorFrame, WireMessage};
use zenoh::Wait;

use crate::nmea::{AutopilotConfig, NmeaBridge, NmeaConfig, encode_command};

/// The bridge's settings.
#[derive(Debug, Clone)]
pub struct NmeaNodeConfig {
    /// The vessel.
    pub vessel: u32,
    /// `tcp://HOST:PORT`, or a path (device or recorded stream).
    pub input: String,
    /// Geodetic origin of the local frame.
    pub origin: GeoOrigin,
    /// The goal, local metres (the autopilot steers towards it).
    pub goal: (f32, f32),
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Stop after this long (default: at the end of a file input, or on a signal).
    pub max_seconds: Option<f64>,
    /// AIS reports farther than this are left out of the frames, m.
    pub contact_range_m: f32,
}

/// What the bridge did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NmeaNodeReport {
    /// Bytes read from the input.
    pub bytes_in: u64,
    /// Sentences accepted.
    pub sentences_ok: u64,
    /// Sentences dropped (every rejection cause).
    pub sentences_dropped: u64,
    /// Missions put (one at start, one per accepted route) and query answers given.
    pub missions_sent: u64,
    /// Frames published.
    pub frames_published: u64,
    /// Ticks without a complete own state (no frame published).
    pub frames_withheld: u64,
    /// Commands received and written out as autopilot sentences.
    pub commands_out: u64,
}

fn reader(mut src: impl Read + Send + 'static, eof: Arc<AtomicBool>) -> Receiver<Vec<u8>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 4096];
        loop {
            match src.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if tx.send(buf[..n].to_vec()).is_err() {
                        break;
                    }
                }
            }
        }
        eof.store(true, Ordering::Relaxed);
    });
    rx
}

/// Runs the bridge until the input ends, `max_seconds` pass, or `stop` is set.
pub fn run(
    cfg: &NmeaNodeConfig,
    net: &NetConfig,
    stop: &AtomicBool,
) -> anyhow::Result<NmeaNodeReport> {
    anyhow::ensure!(cfg.rate_hz > 0.0, "--rate-hz must be positive");
    let eof = Arc::new(AtomicBool::new(false));
    let (rx, writer): (Receiver<Vec<u8>>, Option<TcpStream>) = if let Some(addr) =
        cfg.input.strip_prefix("tcp://")
    {
        let s = TcpStream::connect(addr).with_context(|| format!("cannot connect to {addr}"))?;
        let w = s.try_clone()?;
        (reader(s, Arc::clone(&eof)), Some(w))
    } else {
        let f = std::fs::File::open(&cfg.input)
            .with_context(|| format!("cannot open {}", cfg.input))?;
        (reader(f, Arc::clone(&eof)), None)
    };
    let session = net.open()?;
    let publisher = session
        .declare_publisher(keys::key(cfg.vessel, Topic::Sensors))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the sensor publisher: {e}"))?;
    let bridge = Arc::new(Mutex::new(NmeaBridge::new(NmeaConfig {
        contact_range_m: cfg.contact_range_m,
        ..NmeaConfig::new(cfg.vessel, cfg.origin)
    })));
    bridge
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .set_goal(cfg.goal.0, cfg.goal.1);
    let out = Arc::new(Mutex::new((writer, 0u64)));
    let t0 = Instant::now();
    // The orders: put at start (and again when a route changes them, below), and the
    // answer to every query on the mission key.
    let mission_key = keys::key(cfg.vessel, Topic::Mission);
    let mut mission = vec![0u8; Mission::WIRE_LEN];
    bridge
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .mission(0)
        .encode(&mut mission)
        .context("the configured goal is not a valid mission")?;
    let answers = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let current = Arc::new(Mutex::new(mission.clone()));
    let (m2, k2, a2) = (
        Arc::clone(&current),
        mission_key.clone(),
        Arc::clone(&answers),
    );
    let queryable = session
        .declare_queryable(&mission_key)
        .callback(move |query| {
            let m = m2.lock().unwrap_or_else(PoisonError::into_inner).clone();
            if query.reply(k2.as_str(), m).wait().is_ok() {
                a2.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the mission queryable: {e}"))?;
    session
        .put(&mission_key, mission.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("publishing the mission: {e}"))?;
    let (b2, o2) = (Arc::clone(&bridge), Arc::clone(&out));
    let sub = session
        .declare_subscriber(keys::key(cfg.vessel, Topic::Cmd))
        .callback(move |sample| {
            let Ok(cmd) = Command::decode(&sample.payload().to_bytes()) else {
                return;
            };
            let now = t0.elapsed().as_nanos() as u64;
            let psi = b2
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .heading_psi(now);
            let Some(psi) = psi else {
                return;
            };
            let mut text = String::new();
            if encode_command(&cmd, psi, &AutopilotConfig::default(), &mut text).is_err() {
                return;
            }
            let mut o = o2.lock().unwrap_or_else(PoisonError::into_inner);
            let written = match &mut o.0 {
                Some(w) => w.write_all(text.as_bytes()).is_ok(),
                None => std::io::stdout().write_all(text.as_bytes()).is_ok(),
            };
            if written {
                o.1 += 1;
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("subscribing to commands: {e}"))?;
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let mut frame = SensorFrame::default();
    let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
    let mut report = NmeaNodeReport::default();
    let mut issue = bridge
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .mission(0)
        .issue;
    let mut routes_put = 0u64;
    let mut k: u32 = 0;
    loop {
        let deadline = t0 + period * k;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        k += 1;
        let now = t0.elapsed().as_nanos() as u64;
        let mut b = bridge.lock().unwrap_or_else(PoisonError::into_inner);
        let mut drained = false;
        while let Ok(bytes) = rx.try_recv() {
            b.push_bytes(now, &bytes);
            drained = true;
        }
        // A route accepted from the stream: the new orders go out before its frames.
        let m = b.mission(now);
        let st = b.fill_frame(now, &mut frame);
        drop(b);
        if m.issue != issue && m.encode(&mut mission).is_ok() {
            issue = m.issue;
            current
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .clone_from(&mission);
            session
                .put(&mission_key, mission.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow::anyhow!("publishing the mission: {e}"))?;
            routes_put += 1;
        }
        if st.own_complete() && frame.encode(&mut wire).is_ok() {
            publisher
                .put(wire.clone())
                .wait()
                .map_err(|e| anyhow::anyhow!("publishing a frame: {e}"))?;
            report.frames_published += 1;
        } else {
            report.frames_withheld += 1;
        }
        let input_done = eof.load(Ordering::Relaxed) && !drained;
        let timed_out = cfg
            .max_seconds
            .is_some_and(|m| t0.elapsed().as_secs_f64() >= m);
        if stop.load(Ordering::Relaxed) || timed_out || (input_done && cfg.max_seconds.is_none()) {
            break;
        }
    }
    let c = bridge
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .counters();
    report.bytes_in = c.bytes_in;
    report.sentences_ok = c.sentences_ok;
    report.sentences_dropped = c.malformed();
    report.commands_out = out.lock().unwrap_or_else(PoisonError::into_inner).1;
    report.missions_sent = 1 + routes_put + answers.load(Ordering::Relaxed);
    drop(queryable);
    drop(sub);
    session
        .close()
        .wait()
        .map_err(|e| anyhow::anyhow!("closing the session: {e}"))?;
    Ok(report)
}
