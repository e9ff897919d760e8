//! Test support shared by the onboard integration tests: seeded random policies, an
//! independent f64 forward of the network, frame builders, and an independent writer of
//! policy files (safetensors container + SHA-256) for corruptions that keep a valid
//! checksum.
#![allow(dead_code)]
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas on purpose

use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig, MissionOutcome};
use portpilot_protocol::messages::{AisReport, OwnState, RadarPlot, RadarScan, SensorFrame, Track};
use portpilot_protocol::policy::{Architecture, Policy, Provenance};
use portpilot_protocol::{
    ACTION_DIM, ActionSpec, BOUNDARY_DIRS, MAX_TRACKS, Mission, OBS_DIM, ObservationLayout,
    RADAR_MAX_RANGE_M, RADAR_SECTORS, TICK_PERIOD_NS,
};

/// xorshift64*: a tiny deterministic generator.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
}

/// A policy with seeded uniform weights of scale `1 / sqrt(fan_in)` (like PyTorch's
/// default init, so activations are neither saturated nor vanishing).
pub fn random_policy(encoder: u32, hidden: u32, fc: [u32; 2], seed: u64) -> Policy {
    let arch = Architecture::new(OBS_DIM as u32, encoder, hidden, fc, ACTION_DIM as u32);
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let tensors = arch
        .tensor_specs()
        .into_iter()
        .map(|(name, shape)| {
            let n: usize = shape.iter().product();
            let fan_in = *shape.last().unwrap_or(&1) as f32;
            let scale = if shape.len() == 2 {
                1.5 / fan_in.sqrt()
            } else {
                0.3
            };
            let v = (0..n).map(|_| rng.range(-scale, scale)).collect();
            (name, v)
        })
        .collect();
    Policy {
        arch,
        tick_period_ns: TICK_PERIOD_NS,
        layout: ObservationLayout::CURRENT,
        action: ActionSpec::default(),
        provenance: Provenance {
            command: "onboard test".into(),
            seed,
            steps: 0,
            git_rev: "test".into(),
        },
        tensors,
    }
}

/// A small policy (hidden 8, encoder 12, fc 10/6): fast, and no width divides a panel.
pub fn small_policy(seed: u64) -> Policy {
    random_policy(12, 8, [10, 6], seed)
}

pub fn small_policy_bytes(seed: u64) -> Vec<u8> {
    small_policy(seed).to_bytes().unwrap()
}

/// An f64 forward of the network straight from the protocol's module doc.
pub struct Reference {
    p: Policy,
    pub h: Vec<f64>,
    pub c: Vec<f64>,
}

fn affine(w: &[f32], b: &[f32], x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..b.len())
        .map(|o| f64::from(b[o]) + (0..n).map(|k| f64::from(w[o * n + k]) * x[k]).sum::<f64>())
        .collect()
}

fn sig(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

impl Reference {
    pub fn new(p: &Policy) -> Self {
        let h = p.arch.hidden as usize;
        Self {
            p: p.clone(),
            h: vec![0.0; h],
            c: vec![0.0; h],
        }
    }
    pub fn reset(&mut self) {
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.c.iter_mut().for_each(|v| *v = 0.0);
    }
    pub fn step(&mut self, obs: &[f32]) -> (Vec<f64>, f64) {
        let t = |n: &str| self.p.tensor(n).unwrap();
        let x: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
        let e = if self.p.arch.encoder_dim > 0 {
            affine(t("encoder.weight"), t("encoder.bias"), &x)
                .into_iter()
                .map(f64::tanh)
                .collect()
        } else {
            x
        };
        let hd = self.h.len();
        let zx = affine(t("lstm.weight_ih"), t("lstm.bias"), &e);
        let zero = vec![0.0f32; 4 * hd];
        let zh = affine(t("lstm.weight_hh"), &zero, &self.h);
        for j in 0..hd {
            let z = |g: usize| zx[g * hd + j] + zh[g * hd + j];
            let (i, f, g, o) = (sig(z(0)), sig(z(1)), z(2).tanh(), sig(z(3)));
            self.c[j] = f * self.c[j] + i * g;
            self.h[j] = o * self.c[j].tanh();
        }
        let y1: Vec<f64> = affine(t("fc1.weight"), t("fc1.bias"), &self.h)
            .into_iter()
            .map(f64::tanh)
            .collect();
        let y2: Vec<f64> = affine(t("fc2.weight"), t("fc2.bias"), &y1)
            .into_iter()
            .map(f64::tanh)
            .collect();
        let mean = affine(t("actor.mean.weight"), t("actor.mean.bias"), &y2);
        let value = affine(t("critic.weight"), t("critic.bias"), &y2)[0];
        (mean, value)
    }
}

/// A random observation in the range `observe` produces.
pub fn random_obs(rng: &mut Rng) -> [f32; OBS_DIM] {
    let mut o = [0.0f32; OBS_DIM];
    for v in o.iter_mut() {
        *v = rng.range(-1.5, 1.5);
    }
    o
}

/// Own ship at the origin heading north (psi = pi/2) at `speed` m/s in open water,
/// goal 400 m ahead.
pub fn open_water(seq: u64, speed: f32) -> SensorFrame {
    SensorFrame {
        vessel_id: 1,
        seq,
        stamp_ns: seq * TICK_PERIOD_NS,
        own: OwnState {
            x: 0.0,
            y: 0.0,
            psi: core::f32::consts::FRAC_PI_2,
            u: speed,
            v: 0.0,
            r: 0.0,
        },
        goal_x: 0.0,
        goal_y: 400.0,
        ..SensorFrame::default()
    }
}

/// A confirmed, fresh track with the given relative position and velocity (1 m and
/// 0.1 m/s standard deviations).
pub fn track(dx: f32, dy: f32, dvx: f32, dvy: f32) -> Track {
    Track {
        dx,
        dy,
        dvx,
        dvy,
        age_s: 0.0,
        pos_sigma_m: 1.0,
        vel_sigma_m_s: 0.1,
        id: 1,
        valid: true,
    }
}

/// Writes vessel `n`'s contacts into `f`: its AIS report (MMSI `244_000_100 + n`) and
/// its radar plot from the own ship, seen by a full sweep. `(x, y)`, `(vx, vy)`: world
/// position and velocity over ground.
pub fn add_vessel(f: &mut SensorFrame, n: usize, (x, y): (f32, f32), (vx, vy): (f32, f32)) {
    let (dx, dy) = (x - f.own.x, y - f.own.y);
    if let Some(a) = f.ais.get_mut(n) {
        *a = AisReport {
            mmsi: 244_000_100 + n as u32,
            x,
            y,
            cog: vy.atan2(vx),
            sog: vx.hypot(vy),
            age_s: 0.0,
            class_b: false,
            valid: true,
        };
    }
    f.scan = RadarScan {
        start: 0.0,
        width: core::f32::consts::TAU,
    };
    let range = dx.hypot(dy);
    if let Some(p) = f.plots.get_mut(n)
        && range < portpilot_protocol::RADAR_MAX_RANGE_M
    {
        *p = RadarPlot {
            range_m: range,
            bearing: portpilot_protocol::frame::relative_bearing_cw(dx, dy, f.own.psi),
            valid: true,
        };
    }
}

/// No tracks.
pub fn no_tracks() -> [Track; MAX_TRACKS] {
    [Track::default(); MAX_TRACKS]
}

/// [`open_water`] with a target dead ahead at `range` m on a reciprocal course at
/// `target_speed` m/s (closing at `speed + target_speed`): its AIS report and its radar
/// plot are in the frame, so the autopilot's tracker holds it from the first frame.
pub fn head_on(seq: u64, speed: f32, range: f32, target_speed: f32) -> SensorFrame {
    let mut f = open_water(seq, speed);
    f.ais[0] = AisReport {
        mmsi: 244_000_777,
        x: 0.0,
        y: range,
        cog: -core::f32::consts::FRAC_PI_2,
        sog: target_speed,
        age_s: 0.0,
        class_b: false,
        valid: true,
    };
    f.scan = RadarScan {
        start: 0.0,
        width: core::f32::consts::TAU,
    };
    f.plots[0] = RadarPlot {
        range_m: range,
        bearing: 0.0,
        valid: true,
    };
    // The radar sees the hull too (near edge ~1 m closer).
    f.radar[0] = range - 1.0;
    f
}

/// The track of [`head_on`]'s target, as the tracker reports it.
pub fn head_on_tracks(speed: f32, range: f32, target_speed: f32) -> [Track; MAX_TRACKS] {
    let mut t = no_tracks();
    t[0] = track(0.0, range, 0.0, -(speed + target_speed));
    t
}

/// [`open_water`] with a straight quay across the bow at `range` m: each radar sector
/// reads the distance to the wall along its centre bearing.
pub fn quay_ahead(seq: u64, speed: f32, range: f32) -> SensorFrame {
    let mut f = open_water(seq, speed);
    for (i, r) in f.radar.iter_mut().enumerate() {
        let b = i as f32 * core::f32::consts::TAU / RADAR_SECTORS as f32;
        let c = b.cos();
        *r = if c > 1e-3 {
            (range / c).min(RADAR_MAX_RANGE_M)
        } else {
            RADAR_MAX_RANGE_M
        };
    }
    f.boundary[0] = range.min(100.0);
    f
}

/// A frame boxed in on every side at `range` m by the navigable-water boundary (and by
/// radar returns too if `radar`): no manoeuvre keeps the land margin when `range` is
/// small.
pub fn boxed_in(seq: u64, speed: f32, range: f32, radar: bool) -> SensorFrame {
    let mut f = open_water(seq, speed);
    if radar {
        f.radar = [range; RADAR_SECTORS];
    }
    f.boundary = [range; BOUNDARY_DIRS];
    f
}

/// Radar clutter at 10 m in every sector (no boundary): what makes
/// [`trigger_policy`] overflow.
pub fn clutter(seq: u64) -> SensorFrame {
    let mut f = open_water(seq, 1.0);
    f.radar = [10.0; RADAR_SECTORS];
    f
}

/// [`open_water`] with every plot slot full of clutter scattered over the swept sector
/// (a different pattern each `seq`), and AIS reports with bad fields: the tracker's
/// worst case.
pub fn plot_flood(seq: u64) -> SensorFrame {
    let mut f = open_water(seq, 1.0);
    let mut rng = Rng(seq.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    f.scan = RadarScan {
        start: rng.range(0.0, 6.0),
        width: 1.3,
    };
    for p in f.plots.iter_mut() {
        *p = RadarPlot {
            range_m: rng.range(0.0, 200.0),
            bearing: (f.scan.start + rng.range(0.0, 1.3)).rem_euclid(core::f32::consts::TAU),
            valid: true,
        };
    }
    for (k, a) in f.ais.iter_mut().enumerate() {
        *a = AisReport {
            mmsi: 1 + k as u32,
            x: rng.range(-300.0, 300.0),
            y: rng.range(-300.0, 300.0),
            cog: rng.range(-3.0, 3.0),
            sog: if k % 2 == 0 { f32::NAN } else { 99.0 },
            age_s: rng.range(0.0, 5.0),
            class_b: false,
            valid: true,
        };
    }
    f
}

pub fn config() -> AutopilotConfig {
    AutopilotConfig {
        vessel_id: 1,
        ..AutopilotConfig::default()
    }
}

/// Mission `number` for vessel 1 under issue `issue`, straight to the frames' goal.
pub fn mission(number: u32, issue: u64) -> Mission {
    Mission::direct(1, issue, number, 0.0, 400.0)
}

/// An autopilot on [`config`] that has accepted mission 0 (the frames' default), as the
/// mission authority gives it before the first frame.
pub fn pilot(p: &Policy) -> Autopilot {
    pilot_with(p, config())
}

/// As [`pilot`], on `cfg`.
pub fn pilot_with(p: &Policy, cfg: AutopilotConfig) -> Autopilot {
    let mut ap = Autopilot::from_policy(p, cfg).unwrap();
    let m = Mission {
        vessel_id: cfg.vessel_id,
        ..mission(0, 1)
    };
    assert_eq!(ap.set_mission(&m), MissionOutcome::Started);
    ap
}

fn set(p: &mut Policy, name: &str, f: impl Fn(&mut [f32])) {
    let t = p.tensors.iter_mut().find(|(n, _)| *n == name).unwrap();
    f(&mut t.1);
}

/// A policy whose mean is the constant `[a0, a1]` (every weight zero, biases set):
/// a predictable pilot for pipeline tests.
pub fn constant_policy(a0: f32, a1: f32) -> Policy {
    let mut p = random_policy(0, 4, [4, 4], 1);
    for (_, v) in &mut p.tensors {
        v.iter_mut().for_each(|w| *w = 0.0);
    }
    set(&mut p, "actor.mean.bias", |b| b.copy_from_slice(&[a0, a1]));
    p
}

/// First radar input of the observation.
pub const RADAR0: usize = 9 + portpilot_protocol::observation::TRACK_FEATURES * MAX_TRACKS;

/// A finite policy that passes the golden self-test but whose yaw mean overflows to
/// infinity when the summed radar proximity exceeds ~25 (radar clutter all around, as
/// in [`clutter`]); otherwise it commands yaw 0 and surge 2 m/s. One LSTM unit forgets
/// at once (`f ~ 0`) and reads the clutter through its cell candidate; two saturating
/// layers turn it into an on/off signal `y2 in {0, 1}` that drives the mean through
/// weights of 3e38.
pub fn trigger_policy() -> Policy {
    let mut p = random_policy(0, 2, [2, 2], 1);
    for (_, v) in &mut p.tensors {
        v.iter_mut().for_each(|w| *w = 0.0);
    }
    let (h, i) = (2usize, OBS_DIM);
    set(&mut p, "lstm.bias", |b| {
        b[0] = 20.0; // i, unit 0
        b[h] = -20.0; // f
        b[2 * h] = -12.5; // g: 0.5 * (sum - 25)
        b[3 * h] = 20.0; // o
    });
    set(&mut p, "lstm.weight_ih", |w| {
        for k in RADAR0..RADAR0 + RADAR_SECTORS {
            w[2 * h * i + k] = 0.5;
        }
    });
    // y1 = tanh(10 h - 5) for both units; y2 = tanh(5 y1 + 5).
    set(&mut p, "fc1.weight", |w| {
        w[0] = 10.0;
        w[2] = 10.0;
    });
    set(&mut p, "fc1.bias", |b| b.copy_from_slice(&[-5.0, -5.0]));
    set(&mut p, "fc2.weight", |w| {
        w[0] = 5.0;
        w[3] = 5.0;
    });
    set(&mut p, "fc2.bias", |b| b.copy_from_slice(&[5.0, 5.0]));
    set(&mut p, "actor.mean.weight", |w| {
        w[0] = 3.0e38;
        w[1] = 3.0e38;
    });
    set(&mut p, "actor.mean.bias", |b| {
        b.copy_from_slice(&[0.0, 0.6])
    });
    p
}

// ---------------------------------------------------------------------------------------
// An independent policy-file writer: the safetensors container and the portpilot
// SHA-256 written from their specifications, so corrupt files can carry a valid checksum.

/// SHA-256 (FIPS 180-4).
pub fn sha256(data: &[u8]) -> [u8; 32] {
    const K: [u32; 64] = [
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2,
    ];
    let mut h: [u32; 8] = [
        0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab,
        0x5be0cd19,
    ];
    let mut msg = data.to_vec();
    let bit_len = (data.len() as u64) * 8;
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&bit_len.to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 64];
        for i in 0..16 {
            w[i] = u32::from_be_bytes(block[4 * i..4 * i + 4].try_into().unwrap());
        }
        for i in 16..64 {
            let s0 = w[i - 15].rotate_right(7) ^ w[i - 15].rotate_right(18) ^ (w[i - 15] >> 3);
            let s1 = w[i - 2].rotate_right(17) ^ w[i - 2].rotate_right(19) ^ (w[i - 2] >> 10);
            w[i] = w[i - 16]
                .wrapping_add(s0)
                .wrapping_add(w[i - 7])
                .wrapping_add(s1);
        }
        let [mut a, mut b, mut c, mut d, mut e, mut f, mut g, mut hh] = h;
        for i in 0..64 {
            let s1 = e.rotate_right(6) ^ e.rotate_right(11) ^ e.rotate_right(25);
            let ch = (e & f) ^ (!e & g);
            let t1 = hh
                .wrapping_add(s1)
                .wrapping_add(ch)
                .wrapping_add(K[i])
                .wrapping_add(w[i]);
            let s0 = a.rotate_right(2) ^ a.rotate_right(13) ^ a.rotate_right(22);
            let maj = (a & b) ^ (a & c) ^ (b & c);
            let t2 = s0.wrapping_add(maj);
            hh = g;
            g = f;
            f = e;
            e = d.wrapping_add(t1);
            d = c;
            c = b;
            b = a;
            a = t1.wrapping_add(t2);
        }
        for (x, y) in h.iter_mut().zip([a, b, c, d, e, f, g, hh]) {
            *x = x.wrapping_add(y);
        }
    }
    let mut out = [0u8; 32];
    for (o, x) in out.chunks_exact_mut(4).zip(h) {
        o.copy_from_slice(&x.to_be_bytes());
    }
    out
}

fn json_str(s: &str) -> String {
    let mut o = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if (c as u32) < 0x20 => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn f32_json(v: f32) -> String {
    // `{:?}` prints the shortest representation that reads back to the same f32.
    format!("{v:?}")
}

/// One tensor of a hand-built file: name, shape, values.
pub struct RawTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A hand-built policy file: metadata values and tensors, written without the
/// protocol's writer (and so without its validation).
pub struct RawPolicy {
    pub meta: Vec<(String, String)>,
    pub tensors: Vec<RawTensor>,
}

impl RawPolicy {
    /// The metadata and tensors a valid file of `p` holds.
    pub fn of(p: &Policy) -> Self {
        let a = &p.arch;
        let layers = a
            .layers
            .iter()
            .map(|l| json_str(l))
            .collect::<Vec<_>>()
            .join(",");
        let arch = format!(
            "{{\"obs_dim\":{},\"encoder_dim\":{},\"hidden\":{},\"fc\":[{},{}],\"action_dim\":{},\"layers\":[{}]}}",
            a.obs_dim, a.encoder_dim, a.hidden, a.fc[0], a.fc[1], a.action_dim, layers
        );
        let l = &p.layout;
        let layout = format!(
            "{{\"obs_dim\":{},\"radar_sectors\":{},\"max_tracks\":{},\"boundary_dirs\":{},\"norm_version\":{}}}",
            l.obs_dim, l.radar_sectors, l.max_tracks, l.boundary_dirs, l.norm_version
        );
        let s = &p.action;
        let action = format!(
            "{{\"yaw_rate_max\":{},\"surge_min\":{},\"surge_max\":{}}}",
            f32_json(s.yaw_rate_max),
            f32_json(s.surge_min),
            f32_json(s.surge_max)
        );
        let v = &p.provenance;
        let prov = format!(
            "{{\"command\":{},\"seed\":{},\"steps\":{},\"git_rev\":{}}}",
            json_str(&v.command),
            v.seed,
            v.steps,
            json_str(&v.git_rev)
        );
        let meta = vec![
            ("portpilot.format_version".to_string(), "1".to_string()),
            ("portpilot.architecture".to_string(), arch),
            (
                "portpilot.tick_period_ns".to_string(),
                p.tick_period_ns.to_string(),
            ),
            ("portpilot.observation_layout".to_string(), layout),
            ("portpilot.action_spec".to_string(), action),
            ("portpilot.provenance".to_string(), prov),
        ];
        let specs = a.tensor_specs();
        let tensors = p
            .tensors
            .iter()
            .map(|(name, data)| RawTensor {
                name: name.to_string(),
                shape: specs
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, s)| s.clone())
                    .unwrap(),
                data: data.clone(),
            })
            .collect();
        Self { meta, tensors }
    }

    pub fn tensor_mut(&mut self, name: &str) -> &mut RawTensor {
        self.tensors.iter_mut().find(|t| t.name == name).unwrap()
    }

    pub fn set_meta(&mut self, key: &str, value: String) {
        for (k, v) in &mut self.meta {
            if k == key {
                *v = value;
                return;
            }
        }
        self.meta.push((key.to_string(), value));
    }

    /// The SHA-256 the format defines: metadata (but the checksum) in key order, then
    /// tensors in the order `order` names them (the architecture's table order).
    pub fn digest(&self, order: &[&str]) -> String {
        let mut buf = Vec::new();
        let mut keys: Vec<&(String, String)> = self
            .meta
            .iter()
            .filter(|(k, _)| k != "portpilot.sha256")
            .collect();
        keys.sort_by(|a, b| a.0.cmp(&b.0));
        for (k, v) in keys {
            buf.extend_from_slice(k.as_bytes());
            buf.push(0);
            buf.extend_from_slice(v.as_bytes());
            buf.push(0);
        }
        for name in order {
            let Some(t) = self.tensors.iter().find(|t| t.name == *name) else {
                continue;
            };
            buf.extend_from_slice(t.name.as_bytes());
            buf.push(0);
            buf.extend_from_slice(&(t.shape.len() as u64).to_le_bytes());
            for &d in &t.shape {
                buf.extend_from_slice(&(d as u64).to_le_bytes());
            }
            for v in &t.data {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        sha256(&buf).iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Stores a fresh checksum over the current content, hashing tensors in `order`.
    pub fn seal(&mut self, order: &[&str]) {
        let d = self.digest(order);
        self.set_meta("portpilot.sha256", d);
    }

    /// The safetensors container: `u64` LE header length, JSON header (padded with
    /// spaces to a multiple of 8), then the tensors' data back to back.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut header = String::from("{\"__metadata__\":{");
        let meta: Vec<String> = self
            .meta
            .iter()
            .map(|(k, v)| format!("{}:{}", json_str(k), json_str(v)))
            .collect();
        header.push_str(&meta.join(","));
        header.push('}');
        let mut data = Vec::new();
        for t in &self.tensors {
            let start = data.len();
            for v in &t.data {
                data.extend_from_slice(&v.to_le_bytes());
            }
            let shape = t
                .shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(",");
            header.push_str(&format!(
                ",{}:{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
                json_str(&t.name),
                shape,
                start,
                data.len()
            ));
        }
        header.push('}');
        while header.len() % 8 != 0 {
            header.push(' ');
        }
        let mut out = (header.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&data);
        out
    }
}

/// The tensor names of a policy's architecture, in table order.
pub fn order(p: &Policy) -> Vec<&'static str> {
    p.arch.tensor_specs().into_iter().map(|(n, _)| n).collect()
}
