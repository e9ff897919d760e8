//! How well each USV's tracker follows the vessels around it, measured against the
//! simulator's truth: the figures `portpilot-sim sensors` prints. The USVs steer for
//! their goals (no avoidance), every USV runs the onboard tracker on its own frames
//! ([`crate::perception`]), and each tick the confirmed tracks it reports (the nearest
//! [`MAX_TRACKS`] within radar range, what the policy reads) are matched to the true
//! vessels.
//!
//! # Definitions
//!
//! * **In view**: another vessel (USV or target ship) under way within
//!   [`RADAR_MAX_RANGE_M`] of the own ship.
//! * **Match**: each tick, reported tracks and the vessels under way are paired greedily
//!   by smallest distance, one to one, up to [`MATCH_GATE_M`]. A vessel beyond the first
//!   `MAX_TRACKS` nearest in view is not counted as missing (the policy has no slot for
//!   it), and one just outside radar range may match a track just inside.
//! * **Position / velocity RMSE**: over matched pairs, of the track's relative position
//!   (and over-ground velocity) minus the truth, per axis pooled.
//! * **Time to confirm**: per (own ship, vessel) pair, from the first tick the vessel is
//!   in view to the first tick it is matched, in seconds; pairs never matched while in
//!   view count in `never_confirmed`.
//! * **False-track rate**: reported tracks matched to no vessel (nor to a departed one,
//!   below), as a fraction of all reported track-ticks.
//! * **Departed-vessel rate**: reported tracks matched to no vessel in view but within
//!   [`MATCH_GATE_M`] of where a vessel that left the world (a target ship at the map's
//!   edge, a USV at its goal) would now be, dead-reckoned from its last state: the
//!   tracker coasting a track of a vessel the simulation removed, as a fraction of all
//!   reported track-ticks.
//! * **Lost-track rate**: a vessel matched at one tick, still within 90 % of radar range
//!   and among the nearest `MAX_TRACKS` in view at the next, but unmatched there: one
//!   loss; per 100 matched track-minutes.
//! * **Coverage**: matched vessel-ticks over vessel-ticks in view (among the nearest
//!   `MAX_TRACKS`).

use crate::map::Map;
use crate::perception::Perception;
use crate::render::goal_seeking;
use crate::sensors::SensorModel;
use crate::stage::Stage;
use crate::world::{DT, World, WorldConfig};
use portpilot_protocol::frame::body_to_world;
use portpilot_protocol::{MAX_TRACKS, OBS_DIM, RADAR_MAX_RANGE_M, SensorFrame};
use serde::Serialize;
use std::sync::Arc;

/// Largest distance at which a track is taken for a vessel, m.
pub const MATCH_GATE_M: f64 = 20.0;

/// The tracker figures of one stage (see the module docs for the definitions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorQuality {
    /// Stage name.
    pub stage: String,
    /// Episodes run.
    pub episodes: usize,
    /// Own-ship ticks measured.
    pub usv_ticks: u64,
    /// Vessel-ticks in view (among the nearest `MAX_TRACKS`).
    pub in_view: u64,
    /// Matched vessel-ticks.
    pub matched: u64,
    /// Reported track-ticks.
    pub reported: u64,
    /// Position RMSE per axis, m.
    pub position_rmse_m: f64,
    /// Velocity RMSE per axis, m/s.
    pub velocity_rmse_m_s: f64,
    /// Median time from first in view to first matched, s.
    pub confirm_median_s: f64,
    /// 90th percentile of that time, s.
    pub confirm_p90_s: f64,
    /// (own ship, vessel) pairs in view at some tick.
    pub pairs: u64,
    /// Of those, never matched while in view.
    pub never_confirmed: u64,
    /// Unmatched reported track-ticks over reported track-ticks (departed vessels
    /// excluded).
    pub false_track_rate: f64,
    /// Reported track-ticks of vessels that left the world, over reported track-ticks.
    pub departed_track_rate: f64,
    /// Tracks lost while their vessel stayed in view, per 100 matched track-minutes.
    pub lost_per_100_track_min: f64,
    /// Matched over in view.
    pub coverage: f64,
    /// Contacts the trackers dropped as invalid (there should be none from the sim).
    pub contacts_rejected: u64,
    /// New tracks refused for a full table.
    pub overflow: u64,
}

/// Runs `episodes` episodes of `stage` from `seed` (episode `k` from `seed + k`) with
/// `sensors` (the stage's preset when `None`) and measures the trackers.
pub fn evaluate(
    stage: &Stage,
    map: Arc<Map>,
    sensors: Option<SensorModel>,
    episodes: usize,
    seed: u64,
) -> SensorQuality {
    let cfg = WorldConfig {
        sensors,
        ..WorldConfig::default()
    };
    let mut acc = Acc::default();
    let mut frame = SensorFrame::default();
    let mut obs = [0.0f32; OBS_DIM];
    let mut rejected = 0;
    let mut overflow = 0;
    for k in 0..episodes {
        let mut w = World::new(
            stage,
            Arc::clone(&map),
            cfg.clone(),
            seed.wrapping_add(k as u64),
        );
        let n = w.usvs.len();
        let nv = w.n_vessels();
        let mut per = vec![Perception::new(); n];
        // Per (own, vessel): first tick in view, whether confirmed, matched last tick.
        let mut first_view = vec![None::<u32>; n * nv];
        let mut confirmed = vec![false; n * nv];
        let mut was_matched = vec![false; n * nv];
        // Vessels that left: (vessel, x, y, vx, vy, time left).
        let mut departed: Vec<(usize, f64, f64, f64, f64, f64)> = Vec::new();
        let mut alive = vec![true; nv];
        while !w.episode_over() {
            for i in 0..n {
                if !w.usvs.get(i).is_some_and(|u| u.active) {
                    continue;
                }
                let Some(p) = per.get_mut(i) else { continue };
                p.perceive(&mut w, i, &mut frame, &mut obs);
                let base = i * nv;
                let m = match_tick(&w, i, &frame, p, &departed);
                acc.usv_ticks += 1;
                acc.reported += m.reported;
                acc.departed += m.departed;
                acc.false_tracks += m.reported - m.matched.len() as u64 - m.departed;
                for &(v, near, ex, ev) in &m.in_view {
                    let idx = base + v;
                    acc.in_view += 1;
                    if first_view[idx].is_none() {
                        first_view[idx] = Some(w.tick);
                        acc.pairs += 1;
                    }
                    let hit = m.matched.iter().any(|&(mv, _, _)| mv == v);
                    if hit {
                        acc.matched += 1;
                        if !confirmed[idx] {
                            confirmed[idx] = true;
                            let t0 = first_view[idx].unwrap_or(w.tick);
                            acc.confirm.push(f64::from(w.tick - t0) * DT);
                        }
                    } else if was_matched[idx] && near {
                        acc.lost += 1;
                    }
                    was_matched[idx] = hit;
                    let _ = (ex, ev);
                }
                for &(_, ep, ev) in &m.matched {
                    acc.pos_se += ep;
                    acc.vel_se += ev;
                    acc.n_se += 1;
                }
                // Vessels out of view lose their "matched" flag.
                for v in 0..nv {
                    if !m.in_view.iter().any(|&(x, ..)| x == v) {
                        was_matched[base + v] = false;
                    }
                }
            }
            // Remember the vessels that are about to leave, as they last were.
            let last: Vec<_> = (0..nv).map(|v| kinematics(&w, v)).collect();
            let demands: Vec<_> = w.usvs.iter().map(|u| goal_seeking(u, 2.0)).collect();
            w.step(&demands);
            for (v, (was, before)) in alive.iter_mut().zip(&last).enumerate() {
                let now = kinematics(&w, v).is_some();
                if *was
                    && !now
                    && let Some((x, y, vx, vy)) = *before
                {
                    departed.push((v, x, y, vx, vy, w.time));
                }
                *was = now;
            }
        }
        for (idx, f) in first_view.iter().enumerate() {
            if f.is_some() && !confirmed.get(idx).copied().unwrap_or(false) {
                acc.never += 1;
            }
        }
        for p in &per {
            rejected += p.tracker().counters().contacts_rejected;
            overflow += p.tracker().counters().overflow;
        }
    }
    acc.confirm.sort_by(f64::total_cmp);
    let q = |f: f64| {
        if acc.confirm.is_empty() {
            f64::NAN
        } else {
            let i = ((acc.confirm.len() - 1) as f64 * f).round() as usize;
            acc.confirm.get(i).copied().unwrap_or(f64::NAN)
        }
    };
    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let track_min = acc.matched as f64 * DT / 60.0;
    SensorQuality {
        stage: stage.name.clone(),
        episodes,
        usv_ticks: acc.usv_ticks,
        in_view: acc.in_view,
        matched: acc.matched,
        reported: acc.reported,
        position_rmse_m: ratio(acc.pos_se, 2.0 * acc.n_se as f64).sqrt(),
        velocity_rmse_m_s: ratio(acc.vel_se, 2.0 * acc.n_se as f64).sqrt(),
        confirm_median_s: q(0.5),
        confirm_p90_s: q(0.9),
        pairs: acc.pairs,
        never_confirmed: acc.never,
        false_track_rate: ratio(acc.false_tracks as f64, acc.reported as f64),
        departed_track_rate: ratio(acc.departed as f64, acc.reported as f64),
        lost_per_100_track_min: ratio(100.0 * acc.lost as f64, track_min),
        coverage: ratio(acc.matched as f64, acc.in_view as f64),
        contacts_rejected: rejected,
        overflow,
    }
}

#[derive(Default)]
struct Acc {
    usv_ticks: u64,
    in_view: u64,
    matched: u64,
    reported: u64,
    false_tracks: u64,
    pos_se: f64,
    vel_se: f64,
    n_se: u64,
    confirm: Vec<f64>,
    departed: u64,
    pairs: u64,
    never: u64,
    lost: u64,
}

/// One tick's matching for USV `i`.
struct TickMatch {
    /// `(vessel, near, _, _)` for every vessel in view among the nearest `MAX_TRACKS`;
    /// `near`: within 90 % of radar range.
    in_view: Vec<(usize, bool, f64, f64)>,
    /// `(vessel, squared position error, squared velocity error)` per matched track.
    matched: Vec<(usize, f64, f64)>,
    /// Reported tracks.
    reported: u64,
    /// Unmatched reported tracks that follow a departed vessel.
    departed: u64,
}

/// Position and over-ground velocity of vessel `v` (USVs then targets), if under way.
fn kinematics(w: &World, v: usize) -> Option<(f64, f64, f64, f64)> {
    let n_usv = w.usvs.len();
    if v < n_usv {
        let u = w.usvs.get(v).filter(|u| u.active)?;
        let (vx, vy) = u.state.velocity_world();
        let (cx, cy) = w.disturbance.current();
        Some((u.state.x, u.state.y, vx + cx, vy + cy))
    } else {
        let t = w.targets.get(v - n_usv).filter(|t| t.active)?;
        let (vx, vy) = t.velocity();
        Some((t.x, t.y, vx, vy))
    }
}

fn match_tick(
    w: &World,
    i: usize,
    frame: &SensorFrame,
    p: &Perception,
    departed: &[(usize, f64, f64, f64, f64, f64)],
) -> TickMatch {
    let Some(own) = w.usvs.get(i) else {
        return TickMatch {
            in_view: Vec::new(),
            matched: Vec::new(),
            reported: 0,
            departed: 0,
        };
    };
    let (ox, oy) = (own.state.x, own.state.y);
    let o = &frame.own;
    let (ovx, ovy) = body_to_world(o.u, o.v, o.psi);
    let range = f64::from(RADAR_MAX_RANGE_M);
    // Vessels in view, nearest first: (vessel, distance, dx, dy, dvx, dvy).
    let mut view: Vec<(usize, f64, f64, f64, f64, f64)> = Vec::new();
    let (cx, cy) = w.disturbance.current();
    for (v, u) in w.usvs.iter().enumerate() {
        if v == i || !u.active {
            continue;
        }
        let (vx, vy) = u.state.velocity_world();
        let (dx, dy) = (u.state.x - ox, u.state.y - oy);
        view.push((v, dx.hypot(dy), dx, dy, vx + cx, vy + cy));
    }
    let n_usv = w.usvs.len();
    for (j, t) in w.targets.iter().enumerate() {
        if !t.active {
            continue;
        }
        let (vx, vy) = t.velocity();
        let (dx, dy) = (t.x - ox, t.y - oy);
        view.push((n_usv + j, dx.hypot(dy), dx, dy, vx, vy));
    }
    // Every vessel under way is a candidate for a track (a track at 199 m of a vessel at
    // 201 m is not false); only the nearest MAX_TRACKS in range count as "in view".
    view.sort_by(|a, b| a.1.total_cmp(&b.1));
    let n_view = view
        .iter()
        .take(MAX_TRACKS)
        .take_while(|v| v.1 <= range)
        .count();
    let tracks: Vec<_> = p.tracks.iter().filter(|t| t.valid).collect();
    // Greedy nearest pairs.
    let mut pairs = Vec::new();
    for (ti, t) in tracks.iter().enumerate() {
        for (vi, v) in view.iter().enumerate() {
            let d = (f64::from(t.dx) - v.2).hypot(f64::from(t.dy) - v.3);
            if d <= MATCH_GATE_M {
                pairs.push((d, ti, vi));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut t_used = vec![false; tracks.len()];
    let mut v_used = vec![false; view.len()];
    let mut matched = Vec::new();
    for (_, ti, vi) in pairs {
        if t_used[ti] || v_used[vi] {
            continue;
        }
        t_used[ti] = true;
        v_used[vi] = true;
        let (t, v) = (tracks[ti], view[vi]);
        let ep = (f64::from(t.dx) - v.2).powi(2) + (f64::from(t.dy) - v.3).powi(2);
        let (tvx, tvy) = (f64::from(t.dvx + ovx), f64::from(t.dvy + ovy));
        let ev = (tvx - v.4).powi(2) + (tvy - v.5).powi(2);
        matched.push((v.0, ep, ev));
    }
    // Unmatched tracks near where a departed vessel would now be.
    let mut n_departed = 0;
    for (ti, t) in tracks.iter().enumerate() {
        if t_used[ti] {
            continue;
        }
        let (x, y) = (ox + f64::from(t.dx), oy + f64::from(t.dy));
        let ghost = departed.iter().any(|&(v, dx0, dy0, vx, vy, t0)| {
            v != i && {
                let dt = w.time - t0;
                (dx0 + vx * dt - x).hypot(dy0 + vy * dt - y) <= MATCH_GATE_M
            }
        });
        n_departed += u64::from(ghost);
    }
    // Matches of vessels beyond the view count for the errors, not for coverage.
    TickMatch {
        departed: n_departed,
        in_view: view
            .iter()
            .take(n_view)
            .map(|v| (v.0, v.1 <= 0.9 * range, v.2, v.3))
            .collect(),
        matched,
        reported: tracks.len() as u64,
    }
}
