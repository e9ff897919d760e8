//! Ignored micro-benchmarks of the tick with a hidden-128 policy (encoder 128, fc
//! 128/128, the trainer's default), 100 000 ticks each. Run in release:
//! `cargo test -p portpilot-onboard --release --test bench -- --ignored --nocapture`.
//!
//! Each timed loop also times, right before every measured call, a fixed
//! [`baseline`] of pure register arithmetic (no memory traffic, no branches that
//! depend on data) of about the same duration. Its distribution is the machine's own
//! noise — interrupts, preemption by other processes, hypervisor steal — in the same
//! run: a tail the baseline shares is the machine's, a tail only the measured code has
//! is the code's. Every figure is also printed as one JSON line (`{"bench": ...}`).
//!
//! Percentiles are nearest-rank over all samples after a warm-up (no sample is
//! discarded or clipped); `max` is the single worst sample.

mod common;

use common::{Rng, pilot, random_obs, random_policy};
use portpilot_onboard::autopilot::FrameInput;
use portpilot_onboard::lstm::Network;
use portpilot_onboard::shield::{Shield, ShieldConfig};
use portpilot_protocol::messages::{OwnState, SensorFrame};
use portpilot_protocol::{Mode, RADAR_MAX_RANGE_M, RADAR_SECTORS, TICK_PERIOD_NS, WireMessage};
use std::hint::black_box;
use std::time::Instant;

/// The benchmarks take turns: run in parallel on two cores they would time each other.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

const TICKS: usize = 100_000;
const WARMUP: usize = 5_000;

/// Iterations of [`baseline`]: ~8.7 us on the reference machine (four cycles of
/// multiply-add latency per iteration at ~3.7 GHz), the order of a network step or tick.
const BASELINE_ITERS: u32 = 8_000;

/// A fixed amount of pure arithmetic: eight independent multiply-add chains in
/// registers, `iters` rounds. Its duration varies only with the machine's state.
#[inline(never)]
fn baseline(iters: u32) -> f32 {
    let m = black_box(0.999_999_9f32);
    let mut acc: [f32; 8] = black_box([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
    for _ in 0..black_box(iters) {
        for a in acc.iter_mut() {
            *a = a.mul_add(m, 1e-7);
        }
    }
    acc.iter().sum()
}

/// Times one [`baseline`] call, ns.
fn time_baseline(sink: &mut f32) -> u64 {
    let t0 = Instant::now();
    *sink += baseline(BASELINE_ITERS);
    t0.elapsed().as_nanos() as u64
}

/// Nearest-rank percentiles of a sample, us.
#[derive(Debug, Clone, Copy)]
struct Stats {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    n: usize,
}

fn stats(mut ns: Vec<u64>) -> Stats {
    ns.sort_unstable();
    let at = |q: f64| ns[((ns.len() as f64 - 1.0) * q).round() as usize] as f64 / 1e3;
    Stats {
        p50: at(0.5),
        p99: at(0.99),
        p999: at(0.999),
        max: *ns.last().unwrap() as f64 / 1e3,
        n: ns.len(),
    }
}

/// Prints the statistics of `ns` as a line for people and a JSON line for tools.
fn report(name: &str, key: &str, ns: Vec<u64>) -> Stats {
    let r = stats(ns);
    println!(
        "{name}: p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us ({} samples)",
        r.p50, r.p99, r.p999, r.max, r.n
    );
    println!(
        "{{\"bench\": \"{key}\", \"n\": {}, \"p50_us\": {:.3}, \"p99_us\": {:.3}, \"p999_us\": {:.3}, \"max_us\": {:.3}, \"p999_over_p50\": {:.2}}}",
        r.n,
        r.p50,
        r.p99,
        r.p999,
        r.max,
        r.p999 / r.p50
    );
    r
}

/// Reports the baseline timed alongside `key` and how the two tails compare.
fn report_baseline(key: &str, measured: Stats, base: Vec<u64>) {
    let b = report(
        "  baseline (fixed register arithmetic, same loop)",
        &format!("{key}.baseline"),
        base,
    );
    println!(
        "{{\"bench\": \"{key}.vs_baseline\", \"p50_ratio\": {:.2}, \"p99_ratio\": {:.2}, \"p999_ratio\": {:.2}, \"tail_p999_over_p50\": {:.2}, \"baseline_tail_p999_over_p50\": {:.2}}}",
        measured.p50 / b.p50,
        measured.p99 / b.p99,
        measured.p999 / b.p999,
        measured.p999 / measured.p50,
        b.p999 / b.p50
    );
}

/// Frame `k` of a looping 240-tick port transit: own ship north at 2 m/s toward a quay
/// 420 m ahead; a target coming the other way 5 m to port; a crossing target from
/// starboard; two distant tracks; radar returns of the quay and the hulls; light noise.
fn transit_frame(k: usize, rng: &mut Rng) -> SensorFrame {
    let t = (k % 240) as f32 * 0.5;
    let y = 2.0 * t;
    let mut f = SensorFrame {
        vessel_id: 1,
        seq: k as u64 + 1,
        stamp_ns: (k as u64 + 1) * TICK_PERIOD_NS,
        own: OwnState {
            x: rng.range(-0.2, 0.2),
            y,
            psi: core::f32::consts::FRAC_PI_2 + rng.range(-0.02, 0.02),
            u: 2.0 + rng.range(-0.05, 0.05),
            v: rng.range(-0.05, 0.05),
            r: rng.range(-0.01, 0.01),
        },
        goal_x: 0.0,
        goal_y: 400.0,
        ..SensorFrame::default()
    };
    let targets = [
        (-5.0, 200.0 - 1.5 * t, 0.0, -1.5),
        (120.0 - 2.0 * t, 110.0, -2.0, 0.0),
        (-150.0, 60.0 + 0.5 * t, 0.0, 0.5),
        (180.0, 300.0, 0.0, 0.0),
    ];
    let mut n = 0;
    for (tx, ty, vx, vy) in targets {
        let (dx, dy) = (tx - f.own.x, ty - y);
        if dx.hypot(dy) < RADAR_MAX_RANGE_M {
            common::add_vessel(&mut f, n, (tx, ty), (vx, vy));
            n += 1;
            let bearing = (dx.atan2(dy)).rem_euclid(core::f32::consts::TAU);
            let s = portpilot_protocol::messages::radar_sector_of(bearing);
            f.radar[s] = f.radar[s].min(dx.hypot(dy) - 1.0);
        }
    }
    let quay = 420.0 - y;
    for (i, r) in f.radar.iter_mut().enumerate() {
        let c = (i as f32 * core::f32::consts::TAU / RADAR_SECTORS as f32).cos();
        if c > 0.05 {
            *r = r.min((quay / c).min(RADAR_MAX_RANGE_M));
        }
    }
    f.boundary[0] = quay.min(100.0);
    f
}

#[test]
#[ignore]
fn bench_tick_hidden_128() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let p = random_policy(128, 128, [128, 128], 1);
    let mut ap = pilot(&p);
    let mut rng = Rng(3);
    let frames: Vec<Vec<u8>> = (0..2400)
        .map(|k| {
            let f = transit_frame(k, &mut rng);
            let mut b = vec![0u8; SensorFrame::WIRE_LEN];
            f.encode(&mut b).unwrap();
            b
        })
        .collect();
    let mut times = Vec::with_capacity(TICKS);
    let mut base = Vec::with_capacity(TICKS);
    let mut sink = 0.0f32;
    let mut override_times = Vec::new();
    let mut overrides = 0usize;
    let mut no_safe = 0usize;
    let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
    for k in 0..TICKS + WARMUP {
        // Re-stamp the sequence so the stream is always fresh (outside the timing).
        let mut f = SensorFrame::decode(&frames[k % frames.len()]).unwrap();
        f.seq = k as u64 + 1;
        f.stamp_ns = f.seq * TICK_PERIOD_NS;
        f.encode(&mut wire).unwrap();
        let now = k as u64 * TICK_PERIOD_NS;
        let tb = time_baseline(&mut sink);
        let t0 = Instant::now();
        let c = ap.tick(now, FrameInput::Bytes(&wire));
        let dt = t0.elapsed().as_nanos() as u64;
        ap.record_timing(dt, false);
        if k >= WARMUP {
            times.push(dt);
            base.push(tb);
            if c.mode == Mode::ShieldOverride {
                overrides += 1;
                no_safe += usize::from(
                    c.reasons
                        .contains(portpilot_protocol::Reasons::SHIELD_NO_SAFE),
                );
                override_times.push(dt);
            }
        }
    }
    let r = report(
        "tick (decode+failsafe+observe+LSTM-128+shield)",
        "tick",
        times,
    );
    report_baseline("tick", r, base);
    report(
        "  of which shield-override ticks",
        "tick.shield_override",
        override_times,
    );
    println!(
        "  shield overrides in {:.1} % of ticks ({:.1} % with no safe candidate); status max_tick_ns {}",
        100.0 * overrides as f64 / TICKS as f64,
        100.0 * no_safe as f64 / TICKS as f64,
        ap.status().max_tick_ns
    );
    assert!(sink.is_finite());
    assert!(r.p50 < 1000.0, "p50 above 1 ms: not a release build?");
}

#[test]
#[ignore]
fn bench_network_step_hidden_128() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let p = random_policy(128, 128, [128, 128], 1);
    let mut net = Network::new(&p).unwrap();
    let mut rng = Rng(7);
    let obs: Vec<_> = (0..64).map(|_| random_obs(&mut rng)).collect();
    let mut times = Vec::with_capacity(TICKS);
    let mut base = Vec::with_capacity(TICKS);
    let mut sink = 0.0f32;
    for k in 0..TICKS + WARMUP {
        let o = &obs[k % obs.len()];
        let tb = time_baseline(&mut sink);
        let t0 = Instant::now();
        let (m, v) = net.step(o);
        let dt = t0.elapsed().as_nanos() as u64;
        sink += m[0] + v;
        if k >= WARMUP {
            times.push(dt);
            base.push(tb);
        }
    }
    let r = report("network step alone (E=H=F1=F2=128)", "network_step", times);
    report_baseline("network_step", r, base);

    // The memory floor: one pass over as many bytes as the network's f32 weights
    // (704 KB), summed with the step's own access pattern (64-float rows, eight
    // 8-wide accumulators), no multiplications.
    let weights: usize =
        128 * 98 + 128 + 4 * 128 * (128 + 128 + 1) + 2 * (128 * 128 + 128) + 3 * 128 + 3;
    let stream_buf = vec![[1e-3f32; 64]; weights.div_ceil(64)];
    let mut times = Vec::with_capacity(TICKS);
    for k in 0..TICKS + WARMUP {
        let t0 = Instant::now();
        let s = stream(black_box(&stream_buf));
        let dt = t0.elapsed().as_nanos() as u64;
        sink += s;
        if k >= WARMUP {
            times.push(dt);
        }
    }
    let s = report(
        &format!("  memory floor: one pass over {} KB", stream_buf.len() / 4),
        "weight_stream",
        times,
    );
    println!(
        "{{\"bench\": \"network_step.vs_weight_stream\", \"p50_ratio\": {:.2}}}",
        r.p50 / s.p50
    );

    // Cold cache: a 4 MB buffer (twice the L2 of both cores together) is written and
    // read between steps, outside the timing, so every step fetches its weights from
    // L3 or memory — the situation of a real 0.5 s tick period, where other work runs
    // between ticks. Fewer samples: the eviction dominates the run time.
    let mut evict = vec![0u64; 4 << 17];
    let cold_ticks = TICKS / 5;
    let mut times = Vec::with_capacity(cold_ticks);
    for k in 0..cold_ticks + WARMUP / 5 {
        for (i, e) in evict.iter_mut().enumerate() {
            *e = e.wrapping_add(i as u64);
        }
        black_box(&evict);
        let o = &obs[k % obs.len()];
        let t0 = Instant::now();
        let (m, v) = net.step(o);
        let dt = t0.elapsed().as_nanos() as u64;
        sink += m[0] + v;
        if k >= WARMUP / 5 {
            times.push(dt);
        }
    }
    report(
        "  network step with a cold cache (L2 evicted before each step)",
        "network_step.cold_cache",
        times,
    );
    assert!(sink.is_finite());
}

/// The sum of every value of `rows`, eight 8-wide accumulators (the weight stream
/// without the arithmetic).
#[inline(never)]
fn stream(rows: &[[f32; 64]]) -> f32 {
    let mut acc = [0.0f32; 64];
    for row in rows {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
    acc.iter().sum()
}

#[test]
#[ignore]
fn bench_shield_worst_case() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Every tick is a no-safe search over all candidates (boxed in, one target close).
    let mut sh = Shield::new(ShieldConfig::default()).unwrap();
    let mut rng = Rng(5);
    let mut times = Vec::with_capacity(TICKS);
    for k in 0..TICKS + WARMUP {
        let f = common::boxed_in(1, 2.5, 4.0 + rng.range(0.0, 0.5), true);
        let mut tracks = common::no_tracks();
        tracks[0] = common::track(3.0, 20.0, 0.0, -3.0);
        let t0 = Instant::now();
        let d = sh.check(&f, &tracks, 0.0, 2.0);
        let dt = t0.elapsed().as_nanos() as u64;
        assert!(d.overridden);
        if k >= WARMUP {
            times.push(dt);
        }
    }
    report("shield, no-safe search every tick", "shield_no_safe", times);
}

#[test]
#[ignore]
fn bench_shield_head_on_override() {
    // Every tick overrides a straight course into a head-on target at 40..70 m.
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut sh = Shield::new(ShieldConfig::default()).unwrap();
    let mut rng = Rng(9);
    let mut times = Vec::with_capacity(TICKS);
    for k in 0..TICKS + WARMUP {
        let (range, speed) = (rng.range(40.0, 70.0), rng.range(1.5, 2.5));
        let f = common::head_on(1, 2.0, range, speed);
        let tracks = common::head_on_tracks(2.0, range, speed);
        let t0 = Instant::now();
        let d = sh.check(&f, &tracks, 0.0, 2.0);
        let dt = t0.elapsed().as_nanos() as u64;
        assert!(d.overridden);
        if k >= WARMUP {
            times.push(dt);
        }
    }
    report(
        "shield, head-on override every tick",
        "shield_head_on",
        times,
    );
}

/// A closed-loop port transit: the own ship answers the commands (first-order yaw rate
/// and surge, time constants 1 s), meets a head-on target and a crossing target and
/// approaches a quay; the scenario restarts every 240 ticks (the frame sequence runs on);
/// the frames are built from the resulting state.
struct ClosedLoop {
    x: f32,
    y: f32,
    psi: f32,
    u: f32,
    r: f32,
    t: f32,
}

impl ClosedLoop {
    fn new() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            psi: core::f32::consts::FRAC_PI_2,
            u: 2.0,
            r: 0.0,
            t: 0.0,
        }
    }

    fn frame(&self, seq: u64) -> SensorFrame {
        let mut f = SensorFrame {
            vessel_id: 1,
            seq,
            stamp_ns: seq * TICK_PERIOD_NS,
            own: OwnState {
                x: self.x,
                y: self.y,
                psi: portpilot_protocol::frame::wrap_pi(self.psi),
                u: self.u,
                v: 0.0,
                r: self.r,
            },
            goal_x: 0.0,
            goal_y: 400.0,
            ..SensorFrame::default()
        };
        let t = self.t;
        let targets = [
            (3.0, 160.0 - 1.5 * t, 0.0, -1.5),
            (140.0 - 2.0 * t, 120.0, -2.0, 0.0),
            (-150.0, 60.0 + 0.5 * t, 0.0, 0.5),
        ];
        let mut n = 0;
        for (tx, ty, tvx, tvy) in targets {
            let (dx, dy) = (tx - self.x, ty - self.y);
            let d = dx.hypot(dy);
            if d < RADAR_MAX_RANGE_M && d > 1.5 {
                common::add_vessel(&mut f, n, (tx, ty), (tvx, tvy));
                n += 1;
                let b = portpilot_protocol::frame::relative_bearing_cw(dx, dy, self.psi);
                let s = portpilot_protocol::messages::radar_sector_of(b);
                f.radar[s] = f.radar[s].min(d - 1.0);
            }
        }
        // The quay along y = 420 m.
        for (i, r) in f.radar.iter_mut().enumerate() {
            let b = i as f32 * core::f32::consts::TAU / RADAR_SECTORS as f32;
            let dir = self.psi - b;
            let dy = dir.sin();
            if dy > 0.05 {
                *r = r.min(((420.0 - self.y) / dy).clamp(0.0, RADAR_MAX_RANGE_M));
            }
        }
        f
    }

    fn advance(&mut self, yaw_rate: f32, surge: f32) {
        let dt = 0.5;
        let a = (-dt / 1.0f32).exp();
        self.r = yaw_rate + (self.r - yaw_rate) * a;
        self.u = surge + (self.u - surge) * a;
        self.psi += self.r * dt;
        self.x += self.u * self.psi.cos() * dt;
        self.y += self.u * self.psi.sin() * dt;
        self.t += dt;
        if self.t >= 120.0 {
            *self = Self::new();
        }
    }
}

#[test]
#[ignore]
fn bench_tick_closed_loop_hidden_128() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let p = random_policy(128, 128, [128, 128], 1);
    let mut ap = pilot(&p);
    let mut world = ClosedLoop::new();
    let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
    let mut times = Vec::with_capacity(TICKS);
    let mut base = Vec::with_capacity(TICKS);
    let mut sink = 0.0f32;
    let (mut overrides, mut no_safe, mut failsafe) = (0usize, 0usize, 0usize);
    for k in 0..TICKS + WARMUP {
        let f = world.frame(k as u64 + 1);
        f.encode(&mut wire).unwrap();
        let tb = time_baseline(&mut sink);
        let t0 = Instant::now();
        let c = ap.tick(k as u64 * TICK_PERIOD_NS, FrameInput::Bytes(&wire));
        let dt = t0.elapsed().as_nanos() as u64;
        world.advance(c.yaw_rate, c.surge_speed);
        if k >= WARMUP {
            times.push(dt);
            base.push(tb);
            overrides += usize::from(c.mode == Mode::ShieldOverride);
            failsafe += usize::from(c.mode == Mode::Failsafe);
            no_safe += usize::from(
                c.reasons
                    .contains(portpilot_protocol::Reasons::SHIELD_NO_SAFE),
            );
        }
    }
    let r = report(
        "tick, closed-loop transit (LSTM-128)",
        "tick_closed_loop",
        times,
    );
    report_baseline("tick_closed_loop", r, base);
    assert!(sink.is_finite());
    println!(
        "  overrides {:.1} % of ticks, no safe candidate {:.2} %, failsafe {:.2} %",
        100.0 * overrides as f64 / TICKS as f64,
        100.0 * no_safe as f64 / TICKS as f64,
        100.0 * failsafe as f64 / TICKS as f64
    );
}
