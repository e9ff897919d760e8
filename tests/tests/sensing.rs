//! What reaches the policy and the shield of another vessel is what the sensors measured,
//! never the simulator's truth: the frame path from the simulator to the observation,
//! checked three ways.
//!
//! 1. Blind sensors (a radar that detects nothing, no AIS transponder anywhere) leave
//!    the tracks empty however close the other vessels come: there is no other path.
//! 2. The onboard autopilot, fed only the frames' wire bytes, holds exactly the tracks
//!    the training path built its observations from, tick by tick and bit for bit.
//! 3. The contacts in the frames carry the sensor models' errors: no plot or report, and
//!    no track, equals the truth.

use portpilot_onboard::autopilot::{Autopilot, AutopilotConfig};
use portpilot_protocol::frame::body_to_world;
use portpilot_protocol::observation::{TRACK_FEATURES, TRACKS_OFFSET};
use portpilot_protocol::{ActionSpec, MAX_TRACKS, OBS_DIM, SensorFrame, WireMessage};
use portpilot_sim::batch::Batch;
use portpilot_sim::map;
use portpilot_sim::sensors::{AisClass, SensorModel};
use portpilot_sim::stage;
use portpilot_sim::world::{World, WorldConfig};
use portpilot_trainer::net::ParamArena;
use std::sync::Arc;

/// Normalised actions that steer every USV of the batch along its route at cruise speed.
fn goal_actions(b: &Batch, spec: &ActionSpec, out: &mut [f32]) {
    for (a, (f, r)) in b.frames.iter().zip(&b.routes).enumerate() {
        let o = &f.own;
        let aim = r.active_point();
        let err = portpilot_protocol::frame::wrap_pi((aim.y - o.y).atan2(aim.x - o.x) - o.psi);
        let act = spec.from_demands((0.8 * err).clamp(-0.35, 0.35), 2.0);
        out[2 * a] = act[0];
        out[2 * a + 1] = act[1];
    }
}

fn batch(sensors: Option<SensorModel>, envs: usize, seed: u64) -> Batch {
    let st = stage::by_name("3").unwrap();
    let m = Arc::new(map::builtin(&st.map).unwrap());
    let cfg = WorldConfig {
        sensors,
        ..WorldConfig::default()
    };
    Batch::new(st, m, &cfg, ActionSpec::default(), envs, 1, seed)
}

#[test]
fn blind_sensors_leave_no_tracks_however_close_the_vessels_come() {
    let mut blind = SensorModel::full();
    blind.radar.pd_max = 0.0;
    blind.radar.clutter_per_sweep = 0.0;
    blind.target_classes = [0.0, 0.0, 1.0];
    blind.usv_class = AisClass::None;
    let mut b = batch(Some(blind), 4, 3);
    let spec = ActionSpec::default();
    let mut actions = vec![0.0; b.n_agents() * 2];
    let mut closest = f32::INFINITY;
    let mut land_seen = false;
    for _ in 0..600 {
        goal_actions(&b, &spec, &mut actions);
        b.step(&actions);
        for (a, f) in b.frames.iter().enumerate() {
            if f.seq == 0 {
                continue;
            }
            assert!(f.plots.iter().all(|p| !p.valid) && f.ais.iter().all(|r| !r.valid));
            assert!(b.tracks[a].iter().all(|t| !t.valid), "{:?}", b.tracks[a]);
            let o = &b.obs[a * OBS_DIM..(a + 1) * OBS_DIM];
            assert!(
                o[TRACKS_OFFSET..TRACKS_OFFSET + TRACK_FEATURES * MAX_TRACKS]
                    .iter()
                    .all(|&v| v == 0.0),
                "track features of a blind USV are not zero"
            );
            land_seen |= f.radar.iter().any(|&r| r < 200.0);
        }
        // Truth: how close did two vessels get while the trackers saw nothing?
        b.for_each_world(|w| {
            for u in w.usvs.iter().filter(|u| u.active) {
                for t in w.targets.iter().filter(|t| t.active) {
                    closest = closest.min((t.x - u.state.x).hypot(t.y - u.state.y) as f32);
                }
            }
        });
    }
    assert!(
        closest < 50.0,
        "the check needs vessels in view: closest {closest} m"
    );
    assert!(land_seen, "the range picture still shows land");
}

#[test]
fn the_autopilot_fed_wire_bytes_holds_the_tracks_training_observed() {
    let mut b = batch(None, 2, 11);
    let spec = ActionSpec::default();
    // Any policy: only the tracker's state is compared.
    let arch = portpilot_trainer::config::TrainConfig::default().architecture();
    let policy = ParamArena::init(&arch, 1).to_policy(
        portpilot_protocol::TICK_PERIOD_NS,
        portpilot_protocol::ObservationLayout::CURRENT,
        spec,
        portpilot_protocol::policy::Provenance {
            command: "test".into(),
            seed: 1,
            steps: 0,
            git_rev: "unknown".into(),
        },
    );
    let mut aps: Vec<Autopilot> = (0..b.n_agents())
        .map(|a| {
            let cfg = AutopilotConfig {
                vessel_id: (a % b.usvs_per_env) as u32,
                shield_enabled: false,
                ..AutopilotConfig::default()
            };
            Autopilot::from_policy(&policy, cfg).unwrap()
        })
        .collect();
    let mut wire = vec![0u8; SensorFrame::WIRE_LEN];
    let mut actions = vec![0.0; b.n_agents() * 2];
    let mut compared = 0;
    let mut with_tracks = 0;
    for _ in 0..1500 {
        for (a, ap) in aps.iter_mut().enumerate() {
            let f = &b.frames[a];
            if f.seq == 0 {
                continue;
            }
            // A new episode's orders before its first frame, as the simulator node gives.
            if ap.mission().is_none_or(|m| m.mission != f.mission) {
                let issue = ap.mission().map_or(1, |m| m.issue + 1);
                ap.set_mission(&b.routes[a].mission(f.vessel_id, issue, f.mission));
            }
            f.encode(&mut wire).unwrap();
            ap.tick_on_arrival(&wire);
            // The same route, on the same leg, as the simulator's.
            assert_eq!(
                ap.route(),
                Some(&b.routes[a]),
                "slot {a}: route and active leg"
            );
            let bits = |t: &[portpilot_protocol::Track; MAX_TRACKS]| {
                t.iter()
                    .flat_map(|t| {
                        [
                            t.dx,
                            t.dy,
                            t.dvx,
                            t.dvy,
                            t.age_s,
                            t.pos_sigma_m,
                            t.vel_sigma_m_s,
                        ]
                        .map(f32::to_bits)
                    })
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(ap.tracks()), bits(&b.tracks[a]), "agent {a}");
            compared += 1;
            with_tracks += usize::from(b.tracks[a].iter().any(|t| t.valid));
        }
        goal_actions(&b, &spec, &mut actions);
        b.step(&actions);
    }
    assert!(
        compared > 4000 && with_tracks > 500,
        "{compared} {with_tracks}"
    );
}

#[test]
fn contacts_and_tracks_carry_sensor_errors_not_truth() {
    let st = stage::by_name("3").unwrap();
    let m = Arc::new(map::builtin(&st.map).unwrap());
    let mut w = World::new(st, m, WorldConfig::default(), 5);
    let mut p = vec![portpilot_sim::perception::Perception::new(); w.usvs.len()];
    let mut frame = SensorFrame::default();
    let mut obs = [0.0f32; OBS_DIM];
    let (mut range_err, mut n_plots) = (0.0f64, 0u32);
    let (mut ais_err, mut n_ais) = (0.0f64, 0u32);
    let (mut vel_err, mut n_tracks, mut exact) = (0.0f64, 0u32, 0u32);
    for _ in 0..800 {
        for i in 0..w.usvs.len() {
            if !w.usvs[i].active {
                continue;
            }
            p[i].perceive(&mut w, i, &mut frame, &mut obs);
            let own = w.usvs[i].state;
            // Every true vessel: position, velocity over ground.
            let mut truth = Vec::new();
            for (v, u) in w.usvs.iter().enumerate() {
                if v != i && u.active {
                    let (vx, vy) = u.state.velocity_world();
                    truth.push((u.state.x, u.state.y, vx, vy));
                }
            }
            for t in w.targets.iter().filter(|t| t.active) {
                let (vx, vy) = t.velocity();
                truth.push((t.x, t.y, vx, vy));
            }
            let nearest = |x: f64, y: f64| {
                truth
                    .iter()
                    .map(|&(tx, ty, vx, vy)| ((tx - x).hypot(ty - y), vx, vy))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
            };
            for pl in frame.plots.iter().filter(|p| p.valid) {
                let a = f64::from(frame.own.psi) - f64::from(pl.bearing);
                let (x, y) = (
                    own.x + f64::from(pl.range_m) * a.cos(),
                    own.y + f64::from(pl.range_m) * a.sin(),
                );
                if let Some((d, ..)) = nearest(x, y).filter(|n| n.0 < 10.0) {
                    range_err += d * d;
                    n_plots += 1;
                }
            }
            for r in frame.ais.iter().filter(|r| r.valid) {
                if let Some((d, ..)) =
                    nearest(f64::from(r.x), f64::from(r.y)).filter(|n| n.0 < 30.0)
                {
                    ais_err += d * d;
                    n_ais += 1;
                }
            }
            let (ovx, ovy) = body_to_world(frame.own.u, frame.own.v, frame.own.psi);
            for t in p[i].tracks.iter().filter(|t| t.valid) {
                let (x, y) = (own.x + f64::from(t.dx), own.y + f64::from(t.dy));
                if let Some((d, vx, vy)) = nearest(x, y).filter(|n| n.0 < 15.0) {
                    let e = (f64::from(t.dvx + ovx) - vx).hypot(f64::from(t.dvy + ovy) - vy);
                    vel_err += e * e;
                    n_tracks += 1;
                    exact += u32::from(d < 1e-3 && e < 1e-3);
                }
            }
        }
        let demands: Vec<_> = w
            .usvs
            .iter()
            .map(|u| portpilot_sim::render::goal_seeking(u, 2.0))
            .collect();
        w.step(&demands);
    }
    let rms = |s: f64, n: u32| (s / f64::from(n.max(1))).sqrt();
    assert!(
        n_plots > 150 && n_ais > 20 && n_tracks > 500,
        "{n_plots} {n_ais} {n_tracks}"
    );
    // Plot errors: range 1.5 m and 1 deg of bearing at up to 200 m.
    let (rp, ra, rv) = (
        rms(range_err, n_plots),
        rms(ais_err, n_ais),
        rms(vel_err, n_tracks),
    );
    assert!(rp > 0.8 && rp < 5.0, "plot error RMS {rp} m");
    // AIS: GNSS error of 4 m per axis and up to 2 s of latency.
    assert!(ra > 2.0 && ra < 15.0, "AIS position error RMS {ra} m");
    assert!(rv > 0.02 && rv < 1.0, "track velocity error RMS {rv} m/s");
    assert_eq!(exact, 0, "a track equal to the truth");
}
