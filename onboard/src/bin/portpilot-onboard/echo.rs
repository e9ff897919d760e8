//! `echo`: the bare link check. Answers every frame on `portpilot/<vessel>/sensors` with
//! a stop command (`Failsafe` mode, zero demands) carrying the frame's `seq`, straight
//! from zenoh's callback: no autopilot, no threads of its own. Run in place of `run`, it
//! measures what the network and zenoh alone cost a sensor-to-command round trip, so a
//! SIL latency figure can be read against it.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use portpilot_onboard::stop::Stop;
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::wire::peek_header;
use portpilot_protocol::{Command, Mode, Reasons, WireMessage};
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use crate::RunArgs;

/// Answers frames until SIGINT/SIGTERM; prints `{"vessel", "echoed", "errors"}`.
pub fn echo(args: &RunArgs) -> anyhow::Result<()> {
    let stop = Stop::on_signals().context("cannot install the signal handlers")?;
    let session = args.net()?.open()?;
    let v = args.vessel;
    let publisher = session
        .declare_publisher(keys::key(v, Topic::Cmd))
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the command publisher: {e}"))?;
    let echoed = Arc::new(AtomicU64::new(0));
    let errors = Arc::new(AtomicU64::new(0));
    let (n, e) = (Arc::clone(&echoed), Arc::clone(&errors));
    let mut seq = 0u64;
    let sub = session
        .declare_subscriber(keys::key(v, Topic::Sensors))
        .callback_mut(move |sample| {
            let Ok(h) = peek_header(&sample.payload().to_bytes()) else {
                e.fetch_add(1, Ordering::Relaxed);
                return;
            };
            seq += 1;
            let cmd = Command {
                vessel_id: v,
                seq,
                stamp_ns: h.stamp_ns,
                sensor_seq: h.seq,
                yaw_rate: 0.0,
                surge_speed: 0.0,
                mode: Mode::Failsafe,
                reasons: Reasons::NONE,
            };
            let mut buf = [0u8; Command::WIRE_LEN];
            if cmd.encode(&mut buf).is_err() || publisher.put(&buf[..]).wait().is_err() {
                e.fetch_add(1, Ordering::Relaxed);
            } else {
                n.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot subscribe to the sensors: {e}"))?;
    let token = session
        .liveliness()
        .declare_token(keys::key(v, Topic::Alive))
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the liveliness token: {e}"))?;
    stop.wait();
    drop(token);
    drop(sub);
    session
        .close()
        .wait()
        .map_err(|e| anyhow::anyhow!("closing the session: {e}"))?;
    println!(
        "{}",
        serde_json::json!({
            "vessel": v,
            "echoed": echoed.load(Ordering::Relaxed),
            "errors": errors.load(Ordering::Relaxed),
        })
    );
    Ok(())
}
