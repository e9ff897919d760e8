//! A closed-loop harbour transit for `bench`: the own vessel follows the commands the
//! autopilot gives it (first-order response of surge and yaw rate) along a 160 m wide
//! channel, meeting a stream of scripted vessels — head-on, crossing from either side,
//! overtaken — so that the tick sees what it sees in port: radar plots of a 2.5 s sweep
//! with range and bearing errors and misses, AIS reports of two vessels in three, clutter
//! close aboard, tracks appearing and leaving, returns from hulls and quays, the boundary
//! close on one side, and the shield engaging when the policy lets a target close in.
//! With `flood`, every frame's plot list is filled up with clutter: the tracker's worst
//! case.
//!
//! The channel is endless, the coordinates are not: whenever the own vessel is more than
//! [`RECENTRE_M`] from the origin along the channel, the whole scene (own vessel and
//! every target) shifts back by that much. The goal, radar and quays are relative, so
//! they are unchanged; the tracker, which holds world positions, sees every vessel jump
//! and builds its tracks afresh (a few ticks in every 8 000 or so), and positions stay
//! inside the frames' accepted envelope however long the bench runs.

use portpilot_protocol::messages::{
    AisReport, BOUNDARY_DIRS, BOUNDARY_MAX_RANGE_M, MAX_PLOTS, OwnState, RADAR_MAX_RANGE_M,
    RADAR_SECTORS, RadarPlot, RadarScan, SensorFrame, radar_sector_of,
};
use portpilot_protocol::{Command, TICK_PERIOD_S};

/// Half the channel's width, m (quays at y = +-80).
const HALF_WIDTH: f32 = 80.0;
/// Scripted vessels alive at once.
const TARGETS: usize = 10;
/// Distance along the channel after which the scene shifts back, m: far inside the
/// frames' position envelope (`MAX_ABS_POSITION_M`, 100 km) with the goal 600 m ahead.
const RECENTRE_M: f32 = 8192.0;

/// Antenna turn per tick, rad (a 2.5 s sweep at 0.5 s ticks).
const SWEEP_PER_TICK: f32 = std::f32::consts::TAU / 5.0;

#[derive(Clone, Copy, Default)]
struct Target {
    x: f32,
    y: f32,
    vx: f32,
    vy: f32,
    /// Seconds to its next AIS report; negative: it carries no transponder.
    ais_in_s: f32,
    mmsi: u32,
}

/// A small, seeded generator (SplitMix64), so a bench run is reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
    }
}

/// The transit scene.
pub struct Scene {
    own: OwnState,
    targets: [Target; TARGETS],
    rng: Rng,
    seq: u64,
    stamp_ns: u64,
    /// Antenna bearing, rad clockwise from the bow.
    phase: f32,
    next_mmsi: u32,
    flood: bool,
}

impl Scene {
    /// A scene from a seed; `flood` fills every frame's plots up with clutter.
    pub fn new(seed: u64, flood: bool) -> Self {
        let mut s = Self {
            own: OwnState {
                x: 0.0,
                y: -20.0,
                psi: 0.0,
                u: 1.5,
                v: 0.0,
                r: 0.0,
            },
            targets: [Target::default(); TARGETS],
            rng: Rng(seed),
            seq: 0,
            stamp_ns: 0,
            phase: 0.0,
            next_mmsi: 244_000_001,
            flood,
        };
        for i in 0..TARGETS {
            s.targets[i] = s.spawn();
        }
        s
    }

    /// A new scripted vessel somewhere ahead of the own vessel.
    fn spawn(&mut self) -> Target {
        let mut t = self.spawn_motion();
        self.next_mmsi += 1;
        t.mmsi = self.next_mmsi;
        t.ais_in_s = if self.next_mmsi.is_multiple_of(3) {
            -1.0
        } else {
            self.rng.uniform(0.0, 10.0)
        };
        t
    }

    fn spawn_motion(&mut self) -> Target {
        let ahead = self.own.x + self.rng.uniform(60.0, 400.0);
        match self.rng.next() % 4 {
            // Head-on, in the opposite lane or close to ours.
            0 => Target {
                x: ahead,
                y: self.rng.uniform(-40.0, 40.0),
                vx: -self.rng.uniform(1.0, 3.0),
                vy: 0.0,
                ..Target::default()
            },
            // Crossing from starboard (south) or port (north).
            1 | 2 => {
                let side = if self.rng.next().is_multiple_of(2) {
                    -1.0
                } else {
                    1.0
                };
                Target {
                    x: ahead,
                    y: side * HALF_WIDTH * 0.9,
                    vx: self.rng.uniform(-0.5, 0.5),
                    vy: -side * self.rng.uniform(0.8, 2.0),
                    ..Target::default()
                }
            }
            // Slower vessel being overtaken.
            _ => Target {
                x: self.own.x + self.rng.uniform(20.0, 120.0),
                y: self.own.y + self.rng.uniform(-10.0, 10.0),
                vx: self.rng.uniform(0.3, 0.9),
                vy: 0.0,
                ..Target::default()
            },
        }
    }

    /// A standard normal draw (Box-Muller).
    fn gauss(&mut self) -> f32 {
        let u1 = self.rng.uniform(1e-6, 1.0);
        let u2 = self.rng.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }

    /// Advances one tick under the last command and returns the next frame.
    pub fn step(&mut self, cmd: &Command) -> SensorFrame {
        let dt = TICK_PERIOD_S;
        let o = &mut self.own;
        // First-order actuator response, time constants ~2 s (surge) and ~1 s (yaw).
        o.u += (cmd.surge_speed - o.u) * (dt / 2.0);
        o.r += (cmd.yaw_rate - o.r) * (dt / 1.0);
        o.psi = (o.psi + o.r * dt + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
            - std::f32::consts::PI;
        let (s, c) = o.psi.sin_cos();
        o.x += o.u * c * dt;
        o.y = (o.y + o.u * s * dt).clamp(-HALF_WIDTH + 2.0, HALF_WIDTH - 2.0);
        if o.x.abs() > RECENTRE_M {
            // A power of two: the shift is exact in f32 at these magnitudes.
            let shift = RECENTRE_M.copysign(o.x);
            o.x -= shift;
            for t in &mut self.targets {
                t.x -= shift;
            }
        }
        for i in 0..TARGETS {
            let t = &mut self.targets[i];
            t.x += t.vx * dt;
            t.y += t.vy * dt;
            let gone = t.x < self.own.x - 150.0 || t.y.abs() > HALF_WIDTH;
            if gone {
                self.targets[i] = self.spawn();
            }
        }
        self.seq += 1;
        self.stamp_ns += (dt * 1e9) as u64;
        self.frame()
    }

    /// The radar's plots of this tick's sector and the AIS reports due, into `f`.
    fn contacts(&mut self, f: &mut SensorFrame) {
        let o = self.own;
        let scan = RadarScan {
            start: self.phase,
            width: SWEEP_PER_TICK,
        };
        self.phase = (self.phase + SWEEP_PER_TICK).rem_euclid(std::f32::consts::TAU);
        f.scan = scan;
        let mut n = 0;
        let mut ais = 0;
        for i in 0..TARGETS {
            let t = self.targets[i];
            let (dx, dy) = (t.x - o.x, t.y - o.y);
            let d = dx.hypot(dy);
            let bearing = (o.psi - dy.atan2(dx)).rem_euclid(std::f32::consts::TAU);
            if d < RADAR_MAX_RANGE_M - 5.0
                && scan.covers(bearing)
                && self.rng.uniform(0.0, 1.0) < 0.9
            {
                let range = (d + 1.5 * self.gauss()).clamp(0.0, RADAR_MAX_RANGE_M);
                let b = (bearing + 0.0175 * self.gauss()).rem_euclid(std::f32::consts::TAU);
                if let Some(p) = f.plots.get_mut(n) {
                    *p = RadarPlot {
                        range_m: range,
                        bearing: if b < std::f32::consts::TAU { b } else { 0.0 },
                        valid: true,
                    };
                    n += 1;
                }
            }
            let tg = &mut self.targets[i];
            if tg.ais_in_s >= 0.0 {
                tg.ais_in_s -= TICK_PERIOD_S;
                if tg.ais_in_s < 0.0 {
                    tg.ais_in_s += 10.0;
                    let (ex, ey) = (3.0 * self.gauss(), 3.0 * self.gauss());
                    if let Some(r) = f.ais.get_mut(ais) {
                        *r = AisReport {
                            mmsi: t.mmsi,
                            x: t.x - 0.5 * t.vx + ex,
                            y: t.y - 0.5 * t.vy + ey,
                            cog: t.vy.atan2(t.vx),
                            sog: t.vx.hypot(t.vy),
                            age_s: 0.5,
                            class_b: false,
                            valid: true,
                        };
                        ais += 1;
                    }
                }
            }
        }
        let clutter = if self.flood {
            MAX_PLOTS - n
        } else {
            usize::from(self.rng.uniform(0.0, 1.0) < 0.4)
        };
        for _ in 0..clutter {
            let range = 3.0 + 37.0 * self.rng.uniform(0.0, 1.0).powi(2);
            let b = (scan.start + scan.width * self.rng.uniform(0.0, 1.0))
                .rem_euclid(std::f32::consts::TAU);
            if let Some(p) = f.plots.get_mut(n) {
                *p = RadarPlot {
                    range_m: range,
                    bearing: if b < std::f32::consts::TAU { b } else { 0.0 },
                    valid: true,
                };
                n += 1;
            }
        }
    }

    fn frame(&mut self) -> SensorFrame {
        let o = self.own;
        let mut f = SensorFrame {
            vessel_id: 0,
            seq: self.seq,
            stamp_ns: self.stamp_ns,
            mission: 0,
            own: o,
            goal_x: o.x + 600.0,
            goal_y: 0.0,
            ..SensorFrame::default()
        };
        self.contacts(&mut f);
        // Hull returns in the range picture.
        for t in &self.targets {
            let d = (t.x - o.x).hypot(t.y - o.y);
            if d < RADAR_MAX_RANGE_M {
                let bearing_ccw = (t.y - o.y).atan2(t.x - o.x) - o.psi;
                let k = radar_sector_of((-bearing_ccw).rem_euclid(std::f32::consts::TAU));
                if let Some(r) = f.radar.get_mut(k) {
                    *r = r.min(d);
                }
            }
        }
        // Quays: distance along each boundary ray to y = +-HALF_WIDTH.
        for (j, b) in f.boundary.iter_mut().enumerate() {
            let ang = o.psi - j as f32 * std::f32::consts::TAU / BOUNDARY_DIRS as f32;
            let dy = ang.sin();
            let d = if dy > 1e-3 {
                (HALF_WIDTH - o.y) / dy
            } else if dy < -1e-3 {
                (-HALF_WIDTH - o.y) / dy
            } else {
                f32::MAX
            };
            *b = d.clamp(0.0, BOUNDARY_MAX_RANGE_M);
        }
        for (k, r) in f.radar.iter_mut().enumerate() {
            let ang = o.psi - k as f32 * std::f32::consts::TAU / RADAR_SECTORS as f32;
            let dy = ang.sin();
            if dy.abs() > 1e-3 {
                let wall = if dy > 0.0 { HALF_WIDTH } else { -HALF_WIDTH };
                *r = r.min(((wall - o.y) / dy).clamp(0.0, RADAR_MAX_RANGE_M));
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use portpilot_protocol::Mode;

    /// Issue 19, item 11: `bench --ticks 200000` stopped with "field `goal_x` is out of
    /// range": the transit drifted past the frames' position envelope after about
    /// 110 000 ticks. However long the scene runs, under a steady cruise or under
    /// changing commands, every frame it makes is valid.
    #[test]
    fn the_bench_scene_stays_valid_however_long_it_runs() {
        for seed in [1, 7] {
            let mut scene = Scene::new(seed, false);
            let mut cmd = Command {
                surge_speed: 2.5,
                mode: Mode::Autonomous,
                ..Command::default()
            };
            let mut max_x = 0.0f32;
            for k in 0..300_000u64 {
                // Mostly straight ahead, with a slow weave.
                cmd.yaw_rate = if k % 400 < 40 { 0.05 } else { 0.0 };
                let f = scene.step(&cmd);
                if let Err(e) = f.validate() {
                    panic!("seed {seed}, tick {k}: {e:?} in {f:?}");
                }
                max_x = max_x.max(f.own.x.abs());
            }
            assert!(max_x <= RECENTRE_M + 10.0, "{max_x}");
        }
    }
}
