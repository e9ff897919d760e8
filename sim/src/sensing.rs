//! Sensing: fills a USV's `protocol::SensorFrame` from the world — own state, goal,
//! radar sectors with occlusion, the K nearest vessel tracks in line of sight, and
//! boundary distances — with optional noise.
//!
//! Radar model: sector `i` reads the nearest return within its 10 degree wedge. Land,
//! quays and static obstacle polygons are found by a ray cast along the sector's centre
//! bearing (the map's grid ray caster); circular objects (buoys, hulls) are found by their
//! angular extent, so a buoy between two sector centres is still seen, at the distance of
//! its near edge. Whatever is nearer in a sector hides what is behind it (occlusion),
//! because a sector keeps only its minimum. A vessel is tracked when it is inside radar
//! range and no land or quay lies on the line of sight to it.

use crate::map::Layers;
use crate::world::World;
use portpilot_protocol::messages::{
    BOUNDARY_MAX_RANGE_M, MAX_TRACKS, OwnState, RADAR_MAX_RANGE_M, RADAR_SECTOR_WIDTH,
    RADAR_SECTORS, SensorFrame, Track,
};
use rand_distr::{Distribution, Normal};

/// Marks the sectors covered by a circle at `(dx, dy)` (world-aligned offset from the
/// sensor) of radius `r`, seen from heading `psi`, with its near-edge range.
#[inline]
fn mark_circle(radar: &mut [f32; RADAR_SECTORS], dx: f64, dy: f64, r: f64, psi: f64) {
    let d = crate::world::dist(dx, dy);
    let range = (d - r).max(0.0);
    if range >= f64::from(RADAR_MAX_RANGE_M) {
        return;
    }
    // Bearing clockwise from the bow.
    let bearing = (psi - f64::from(portpilot_protocol::frame::fast_atan2(dy as f32, dx as f32)))
        .rem_euclid(core::f64::consts::TAU);
    let q = r / d.max(1e-9);
    // Angular half-width asin(r / d); its series is exact to 1e-5 for small targets.
    let half = if q >= 1.0 {
        core::f64::consts::PI
    } else if q < 0.2 {
        q * (1.0 + q * q * (1.0 / 6.0 + q * q * 0.075))
    } else {
        q.asin()
    };
    let w = f64::from(RADAR_SECTOR_WIDTH);
    // Sector k covers [k w - w/2, k w + w/2).
    let lo = ((bearing - half) / w + 0.5).floor() as i64;
    let hi = ((bearing + half) / w + 0.5).floor() as i64;
    let n = RADAR_SECTORS as i64;
    for k in lo..=hi.min(lo + n - 1) {
        let idx = k.rem_euclid(n) as usize;
        if let Some(slot) = radar.get_mut(idx) {
            *slot = slot.min(range as f32);
        }
    }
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
        let [radar_std, pos_std, vel_std] = self.stage.sensor_noise;
        frame.vessel_id = i as u32;
        frame.seq = u.seq;
        frame.stamp_ns = (self.time * 1e9) as u64;
        frame.mission = self.episode_index as u32;
        frame.own = OwnState {
            x: s.x as f32,
            y: s.y as f32,
            psi: s.psi as f32,
            u: s.u as f32,
            v: s.v as f32,
            r: s.r as f32,
        };
        frame.goal_x = u.goal.0 as f32;
        frame.goal_y = u.goal.1 as f32;

        // Radar: map geometry along sector centres, then circles by angular extent.
        let (sp, cp) = s.psi.sin_cos();
        for (slot, &(ux, uy)) in frame.radar.iter_mut().zip(self.sector_dirs.iter()) {
            let (dx, dy) = (cp * ux - sp * uy, sp * ux + cp * uy);
            let d = self
                .map
                .raycast(s.x, s.y, dx, dy, f64::from(RADAR_MAX_RANGE_M), Layers::ALL);
            *slot = d as f32;
        }
        let range = f64::from(RADAR_MAX_RANGE_M);
        let radar = &mut frame.radar;
        self.map.obstacle_circles_near(s.x, s.y, range, |c| {
            mark_circle(radar, c.x - s.x, c.y - s.y, c.radius, s.psi);
        });
        for b in &self.buoys {
            mark_circle(radar, b.x - s.x, b.y - s.y, b.r, s.psi);
        }

        // Tracks: vessels in range and in line of sight, nearest first.
        let mut best = [(f64::INFINITY, usize::MAX); MAX_TRACKS];
        for v in 0..self.n_hulls() {
            if v == i {
                continue;
            }
            let Some(h) = self.hull(v) else { continue };
            let (dx, dy) = (h.x - s.x, h.y - s.y);
            let d = crate::world::dist(dx, dy);
            mark_circle(radar, dx, dy, h.r, s.psi);
            if d > range || d < 1e-6 {
                continue;
            }
            // Land and quays hide a vessel; buoys and moored craft do not.
            let los = self
                .map
                .raycast(s.x, s.y, dx / d, dy / d, d, Layers::BOUNDARY);
            if los < d - h.r {
                continue;
            }
            // Insert into the sorted K-best list.
            if let Some(pos) = best.iter().position(|&(bd, _)| d < bd) {
                best.copy_within(pos..MAX_TRACKS - 1, pos + 1);
                if let Some(slot) = best.get_mut(pos) {
                    *slot = (d, v);
                }
            }
        }
        let (ovx, ovy) = s.velocity_world();
        let (cx, cy) = self.disturbance.current();
        let (ovx, ovy) = (ovx + cx, ovy + cy);
        for (slot, &(_, v)) in frame.tracks.iter_mut().zip(best.iter()) {
            *slot = match self.hull(v) {
                Some(h) => Track {
                    dx: (h.x - s.x) as f32,
                    dy: (h.y - s.y) as f32,
                    dvx: (h.vx - ovx) as f32,
                    dvy: (h.vy - ovy) as f32,
                    age_s: 0.0,
                    valid: true,
                },
                None => Track::default(),
            };
        }

        // Boundary distances: navigable-water edge only.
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

        // Noise, clipped back into the documented ranges.
        if radar_std > 0.0
            && let Ok(n) = Normal::new(0.0, radar_std)
        {
            for slot in frame.radar.iter_mut() {
                if *slot < RADAR_MAX_RANGE_M {
                    let noisy = f64::from(*slot) + n.sample(&mut self.sense_rng);
                    *slot = (noisy as f32).clamp(0.0, RADAR_MAX_RANGE_M);
                }
            }
        }
        if pos_std > 0.0
            && vel_std > 0.0
            && let (Ok(np), Ok(nv)) = (Normal::new(0.0, pos_std), Normal::new(0.0, vel_std))
        {
            for t in frame.tracks.iter_mut().filter(|t| t.valid) {
                t.dx += np.sample(&mut self.sense_rng) as f32;
                t.dy += np.sample(&mut self.sense_rng) as f32;
                t.dvx += nv.sample(&mut self.sense_rng) as f32;
                t.dvy += nv.sample(&mut self.sense_rng) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_marks_the_sectors_it_spans() {
        let mut r = [RADAR_MAX_RANGE_M; RADAR_SECTORS];
        // Heading north; a 2 m radius buoy 50 m due east: starboard beam, sector 9.
        mark_circle(&mut r, 50.0, 0.0, 2.0, core::f64::consts::FRAC_PI_2);
        assert_eq!(r[9], 48.0);
        assert!(
            r.iter()
                .enumerate()
                .all(|(k, &v)| k == 9 || v == RADAR_MAX_RANGE_M)
        );
        // A wide object close by spans several sectors.
        let mut r = [RADAR_MAX_RANGE_M; RADAR_SECTORS];
        mark_circle(&mut r, 0.0, 10.0, 5.0, core::f64::consts::FRAC_PI_2);
        assert_eq!((r[0], r[1], r[35]), (5.0, 5.0, 5.0));
        assert_eq!(r[18], RADAR_MAX_RANGE_M);
        // Nearer returns win (occlusion).
        mark_circle(&mut r, 0.0, 100.0, 1.0, core::f64::consts::FRAC_PI_2);
        assert_eq!(r[0], 5.0);
    }
}
