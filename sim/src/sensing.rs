//! Sensing: fills a USV's `protocol::SensorFrame` from the world through the sensor
//! models of [`crate::sensors`] — own navigation state and goal, the radar's scan, plots
//! and range picture, the AIS reports received this tick, and the boundary distances.
//!
//! Architecture invariant: the own ship's navigation data (position, heading, velocity
//! over ground, yaw rate: what its GNSS compass and log measure) is the only true state
//! copied into a frame. Everything about other vessels comes from a sensor model with its
//! errors, misses and delays; the onboard tracker turns it into tracks.

use crate::map::Layers;
use crate::sensors::{CELL_WIDTH, PICTURE_CELLS, gauss, noisy_plot, poisson};
use crate::vessel::wrap_tau;
use crate::world::World;
use core::f64::consts::TAU;
use portpilot_protocol::messages::{
    AisReport, BOUNDARY_MAX_RANGE_M, MAX_AIS_REPORTS, MAX_PLOTS, OwnState, RADAR_MAX_RANGE_M,
    RADAR_SECTOR_WIDTH, RADAR_SECTORS, RadarPlot, SensorFrame,
};
use rand::RngExt;

/// A point target the radar may see this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Candidate {
    /// A hull (a vessel): the one kind of return the plot extractor reports; buoys and
    /// obstacles are on the chart and appear only in the range picture.
    hull: bool,
    /// Offset from the own ship, world axes, m.
    dx: f64,
    dy: f64,
    /// Centre distance, m.
    d: f64,
    /// Radius, m.
    r: f64,
    /// Bearing clockwise from the bow, rad.
    bearing: f64,
    /// Angular half-width seen from the own ship, rad.
    half: f64,
}

/// Counts of what the sensors could not fit into a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SenseCounters {
    /// Plots beyond [`MAX_PLOTS`] in one frame (the farthest are left out).
    pub plots_dropped: u64,
    /// AIS reports beyond [`MAX_AIS_REPORTS`] in one frame (the latest are left out).
    pub ais_dropped: u64,
}

/// `asin(q)` for a target's angular half-width; its series is exact to 1e-5 for small
/// targets.
#[inline]
fn half_width(r: f64, d: f64) -> f64 {
    let q = r / d.max(1e-9);
    if q >= 1.0 {
        core::f64::consts::PI
    } else if q < 0.2 {
        q * (1.0 + q * q * (1.0 / 6.0 + q * q * 0.075))
    } else {
        q.asin()
    }
}

/// Inserts a plot into the frame's nearest-first list; returns whether one fell off.
fn push_plot(plots: &mut [RadarPlot; MAX_PLOTS], n: &mut usize, p: RadarPlot) -> bool {
    let pos = plots
        .iter()
        .take(*n)
        .position(|q| p.range_m < q.range_m)
        .unwrap_or(*n);
    if pos >= MAX_PLOTS {
        return true;
    }
    let dropped = *n == MAX_PLOTS;
    let end = (*n).min(MAX_PLOTS - 1);
    plots.copy_within(pos..end, pos + 1);
    if let Some(slot) = plots.get_mut(pos) {
        *slot = p;
    }
    *n = (*n + 1).min(MAX_PLOTS);
    dropped
}

impl World {
    /// Fills `frame` with USV `i`'s sensing this tick (stamped with the episode clock).
    pub fn sense(&mut self, i: usize, frame: &mut SensorFrame) {
        let Some(u) = self.usvs.get_mut(i) else {
            return;
        };
        u.seq += 1;
        let u = *u;
        let s = &u.state;
        frame.vessel_id = i as u32;
        frame.seq = u.seq;
        frame.stamp_ns = (self.time * 1e9) as u64;
        frame.mission = self.episode_index as u32;
        let (ovx, ovy) = s.velocity_world();
        let (cx, cy) = self.disturbance.current();
        let (gu, gv) = portpilot_protocol::frame::world_to_body(
            (ovx + cx) as f32,
            (ovy + cy) as f32,
            s.psi as f32,
        );
        frame.own = OwnState {
            x: s.x as f32,
            y: s.y as f32,
            psi: s.psi as f32,
            u: gu,
            v: gv,
            r: s.r as f32,
        };
        frame.goal_x = u.goal.0 as f32;
        frame.goal_y = u.goal.1 as f32;
        self.sense_radar(i, frame);
        self.sense_ais(i, frame);

        // Boundary distances: navigable-water edge only (the chart's depth contour).
        let (sp, cp) = s.psi.sin_cos();
        for (slot, &(ux, uy)) in frame.boundary.iter_mut().zip(self.boundary_dirs.iter()) {
            let (dx, dy) = (cp * ux - sp * uy, sp * ux + cp * uy);
            let d = self.map.raycast(
                s.x,
                s.y,
                dx,
                dy,
                f64::from(BOUNDARY_MAX_RANGE_M),
                Layers::BOUNDARY,
            );
            *slot = d as f32;
        }
    }

    /// The radar's scan, plots and range picture (see [`crate::sensors`]).
    fn sense_radar(&mut self, i: usize, frame: &mut SensorFrame) {
        let Some(s) = self.usvs.get(i).map(|u| u.state) else {
            return;
        };
        let model = self.sensors;
        let rm = model.radar;
        let range = f64::from(RADAR_MAX_RANGE_M);
        let Some(radar) = self.radars.get_mut(i) else {
            return;
        };
        let scan = radar.sweep(&model);
        frame.scan = scan;

        // Which azimuth cells the antenna swept, and their fresh land returns.
        let mut swept = [false; PICTURE_CELLS];
        for (c, ((cell, sw), &(ux, uy))) in radar
            .cells
            .iter_mut()
            .zip(swept.iter_mut())
            .zip(self.cell_dirs.iter())
            .enumerate()
        {
            let theta = (c as f64 + 0.5) * CELL_WIDTH;
            let bearing = wrap_tau(s.psi - theta);
            if !scan.covers(bearing as f32) {
                continue;
            }
            *sw = true;
            let d = self.map.raycast(s.x, s.y, ux, uy, range, Layers::ALL);
            *cell = if d < range && rm.range_sigma_m > 0.0 {
                (d + rm.range_sigma_m * gauss(&mut self.sense_rng)).clamp(0.0, range) as f32
            } else {
                d as f32
            };
        }

        // Point targets in range: other hulls, buoys, obstacle circles.
        self.candidates.clear();
        let cap = self.candidates.capacity();
        let push = |c: &mut Vec<Candidate>, dx: f64, dy: f64, r: f64, hull: bool| {
            let d = crate::world::dist(dx, dy);
            if d - r >= range || d < 1e-6 || c.len() >= cap {
                return;
            }
            let bearing = wrap_tau(s.psi - dy.atan2(dx));
            c.push(Candidate {
                hull,
                dx,
                dy,
                d,
                r,
                bearing,
                half: half_width(r, d),
            });
        };
        for v in 0..self.n_hulls() {
            if v == i {
                continue;
            }
            if let Some(h) = self.hull(v) {
                push(&mut self.candidates, h.x - s.x, h.y - s.y, h.r, true);
            }
        }
        for b in &self.buoys {
            push(&mut self.candidates, b.x - s.x, b.y - s.y, b.r, false);
        }
        let cands = &mut self.candidates;
        self.map.obstacle_circles_near(s.x, s.y, range, |c| {
            push(cands, c.x - s.x, c.y - s.y, c.radius, false);
        });

        // Detection of each swept candidate.
        let mut n_plots = 0usize;
        frame.plots = [RadarPlot::default(); MAX_PLOTS];
        for k in 0..self.candidates.len() {
            let Some(c) = self.candidates.get(k).copied() else {
                continue;
            };
            if !scan.covers(c.bearing as f32) {
                continue;
            }
            let los = self
                .map
                .raycast(s.x, s.y, c.dx / c.d, c.dy / c.d, c.d, Layers::BOUNDARY);
            if los < c.d - c.r {
                continue; // behind land or a quay
            }
            if rm.hull_shadowing
                && self.candidates.iter().enumerate().any(|(j, o)| {
                    j != k && o.d + o.r < c.d && {
                        let db = wrap_tau(o.bearing - c.bearing + core::f64::consts::PI)
                            - core::f64::consts::PI;
                        db.abs() < o.half
                    }
                })
            {
                continue; // in the shadow of a nearer hull or buoy
            }
            if self.sense_rng.random::<f64>() >= model.pd(c.d, c.r) {
                continue; // missed
            }
            let plot = noisy_plot(&rm, c.d, c.bearing, &mut self.sense_rng);
            if c.hull && push_plot(&mut frame.plots, &mut n_plots, plot) {
                self.sense_counters.plots_dropped += 1;
            }
            // The near edge in the picture, over the swept cells of its extent.
            let near = (f64::from(plot.range_m) - c.r).clamp(0.0, range) as f32;
            let theta = c.dy.atan2(c.dx);
            let lo = ((theta - c.half) / CELL_WIDTH).floor() as i64;
            let hi = ((theta + c.half) / CELL_WIDTH).floor() as i64;
            let n = PICTURE_CELLS as i64;
            if let Some(radar) = self.radars.get_mut(i) {
                for cell in lo..=hi.min(lo + n - 1) {
                    let idx = cell.rem_euclid(n) as usize;
                    if swept.get(idx).copied().unwrap_or(false)
                        && let Some(v) = radar.cells.get_mut(idx)
                    {
                        *v = v.min(near);
                    }
                }
            }
        }

        // Clutter: false plots close to the own ship, in the swept sector.
        let turn = f64::from(scan.width) / TAU;
        let n_clutter = poisson(rm.clutter_per_sweep * turn, &mut self.sense_rng);
        for _ in 0..n_clutter {
            let b = wrap_tau(
                f64::from(scan.start) + self.sense_rng.random::<f64>() * f64::from(scan.width),
            );
            // Uniform over the area of the annulus between 5 m and `clutter_range_m`.
            let q: f64 = self.sense_rng.random();
            let (r0, r1) = (5.0f64.min(rm.clutter_range_m), rm.clutter_range_m);
            let r = (r0 * r0 + q * (r1 * r1 - r0 * r0)).sqrt();
            let plot = RadarPlot {
                range_m: r as f32,
                bearing: if b >= TAU { 0.0 } else { b as f32 },
                valid: true,
            };
            if push_plot(&mut frame.plots, &mut n_plots, plot) {
                self.sense_counters.plots_dropped += 1;
            }
        }

        // Body sectors from the stabilised picture: the nearest of the two cells whose
        // centres lie in each 10 degree sector.
        let Some(radar) = self.radars.get(i) else {
            return;
        };
        let n = PICTURE_CELLS as i64;
        let sector = f64::from(RADAR_SECTOR_WIDTH);
        for (k, slot) in frame.radar.iter_mut().enumerate() {
            let alpha = s.psi - k as f64 * sector;
            let c0 = ((alpha - 0.5 * sector) / CELL_WIDTH - 0.5).ceil() as i64;
            let a = radar.cells.get(c0.rem_euclid(n) as usize).copied();
            let b = radar.cells.get((c0 + 1).rem_euclid(n) as usize).copied();
            *slot = a
                .unwrap_or(RADAR_MAX_RANGE_M)
                .min(b.unwrap_or(RADAR_MAX_RANGE_M))
                .clamp(0.0, RADAR_MAX_RANGE_M);
        }
        let _ = RADAR_SECTORS;
    }

    /// The AIS reports of this tick that USV `i` receives.
    fn sense_ais(&mut self, i: usize, frame: &mut SensorFrame) {
        frame.ais = [AisReport::default(); MAX_AIS_REPORTS];
        let loss = self.sensors.ais.loss_probability;
        let mut n = 0usize;
        for k in 0..self.broadcast.len() {
            let Some(&(v, report)) = self.broadcast.get(k) else {
                continue;
            };
            if v == i {
                continue;
            }
            if loss > 0.0 && self.sense_rng.random::<f64>() < loss {
                continue;
            }
            match frame.ais.get_mut(n) {
                Some(slot) => {
                    *slot = report;
                    n += 1;
                }
                None => self.sense_counters.ais_dropped += 1,
            }
        }
    }

    /// Advances every transponder one tick and collects the reports sent in it (called
    /// by the world after each change of state).
    pub(crate) fn ais_tick(&mut self) {
        self.broadcast.clear();
        let model = self.sensors.ais;
        let time = self.time;
        let (cx, cy) = self.disturbance.current();
        let n_usv = self.usvs.len();
        for v in 0..self.transponders.len() {
            let kin = if v < n_usv {
                self.usvs.get(v).filter(|u| u.active).map(|u| {
                    let (vx, vy) = u.state.velocity_world();
                    ((u.state.x, u.state.y), (vx + cx, vy + cy), u.state.r)
                })
            } else {
                self.targets
                    .get(v - n_usv)
                    .filter(|t| t.active)
                    .map(|t| ((t.x, t.y), t.velocity(), t.turn_rate))
            };
            let (Some((pos, vel, rate)), Some(tx)) = (kin, self.transponders.get_mut(v)) else {
                continue;
            };
            if let Some(r) = tx.tick(&model, time, pos, vel, rate, &mut self.sense_rng)
                && self.broadcast.len() < self.broadcast.capacity()
            {
                self.broadcast.push((v, r));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plot(r: f32) -> RadarPlot {
        RadarPlot {
            range_m: r,
            bearing: 0.5,
            valid: true,
        }
    }

    #[test]
    fn plots_are_kept_nearest_first_and_the_farthest_fall_off() {
        let mut plots = [RadarPlot::default(); MAX_PLOTS];
        let mut n = 0;
        for k in 0..MAX_PLOTS {
            assert!(!push_plot(&mut plots, &mut n, plot(100.0 - k as f32)));
        }
        assert_eq!(n, MAX_PLOTS);
        assert!(plots.windows(2).all(|w| w[0].range_m <= w[1].range_m));
        // A nearer one pushes the farthest out; a farther one is dropped itself.
        assert!(push_plot(&mut plots, &mut n, plot(1.0)));
        assert_eq!(plots[0].range_m, 1.0);
        assert_eq!(plots[MAX_PLOTS - 1].range_m, 99.0);
        assert!(push_plot(&mut plots, &mut n, plot(150.0)));
        assert_eq!(plots[MAX_PLOTS - 1].range_m, 99.0);
    }

    #[test]
    fn half_width_matches_asin() {
        for q in [0.01, 0.1, 0.19, 0.3, 0.9] {
            assert!((half_width(q, 1.0) - f64::asin(q)).abs() < 1e-5);
        }
        assert_eq!(half_width(2.0, 1.0), core::f64::consts::PI);
    }
}
