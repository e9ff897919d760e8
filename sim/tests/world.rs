//! World-level tests at the simulator's boundary: spawning on every stage, scripted
//! encounters are real conflicts, determinism (one and two threads), sensing against
//! the world, termination.

use portpilot_onboard::colreg::{Encounter, cpa};
use portpilot_protocol::messages::{MAX_TRACKS, RADAR_MAX_RANGE_M};
use portpilot_protocol::{ActionSpec, OBS_DIM, SensorFrame};
use portpilot_sim::batch::Batch;
use portpilot_sim::map;
use portpilot_sim::perception::Perception;
use portpilot_sim::render::goal_seeking;
use portpilot_sim::stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{Outcome, World, WorldConfig};
use std::sync::Arc;

fn world(stage_name: &str, seed: u64) -> World {
    let st = stage::by_name(stage_name).unwrap();
    let m = Arc::new(map::builtin(&st.map).unwrap());
    World::new(st, m, WorldConfig::default(), seed)
}

#[test]
fn every_stage_spawns_every_vessel_in_clear_water_without_overlaps() {
    for st in stage::all() {
        let m = Arc::new(map::builtin(&st.map).unwrap());
        let mut w = World::new(st, Arc::clone(&m), WorldConfig::default(), 1);
        let mut targets_spawned = 0;
        for seed in 0..40 {
            w.reset(seed);
            // A generated-harbour stage draws its harbour at reset.
            let m = Arc::clone(&w.map);
            assert_eq!(w.usvs.len(), st.usvs, "stage {} seed {seed}", st.name);
            targets_spawned += w.targets.len();
            let mut pts: Vec<(f64, f64)> = w.usvs.iter().map(|u| (u.state.x, u.state.y)).collect();
            pts.extend(w.targets.iter().map(|t| (t.x, t.y)));
            for (a, p) in pts.iter().enumerate() {
                assert!(
                    m.is_navigable(p.0, p.1),
                    "stage {} seed {seed}: vessel {a} on land",
                    st.name
                );
                assert!(
                    m.clearance(p.0, p.1, 3.0) >= 3.0,
                    "stage {} seed {seed}: vessel {a} too close to land",
                    st.name
                );
                for q in pts.iter().skip(a + 1) {
                    let d = (p.0 - q.0).hypot(p.1 - q.1);
                    assert!(
                        d >= 39.0,
                        "stage {} seed {seed}: vessels {d:.1} m apart",
                        st.name
                    );
                }
            }
            for u in &w.usvs {
                assert!(m.is_navigable(u.goal.0, u.goal.1));
                assert!(
                    u.dist0 > 100.0,
                    "stage {}: route only {:.0} m",
                    st.name,
                    u.dist0
                );
            }
            for b in &w.buoys {
                assert!(m.is_navigable(b.x, b.y));
            }
        }
        // Scripted traffic is placed nearly always.
        let wanted = st.targets * 40;
        assert!(
            targets_spawned as f64 >= 0.9 * wanted as f64,
            "stage {}: {targets_spawned} of {wanted} targets placed",
            st.name
        );
    }
}

#[test]
fn every_scripted_encounter_is_a_real_conflict() {
    let cfg = WorldConfig::default();
    let mut counts = [0usize; 7];
    for name in ["1b", "2a", "2b", "3"] {
        let mut w = world(name, 0);
        for seed in 0..150 {
            w.reset(seed);
            for t in &w.targets {
                let (kind, k) = t.scripted.unwrap();
                counts[kind.index()] += 1;
                let u = &w.usvs[k];
                // Had the USV kept the course of its route's first leg at cruise speed:
                let aim = u.route.active_point();
                let theta = (f64::from(aim.y) - u.start.1).atan2(f64::from(aim.x) - u.start.0);
                let (uvx, uvy) = (
                    cfg.cruise_speed * theta.cos(),
                    cfg.cruise_speed * theta.sin(),
                );
                let (tvx, tvy) = t.velocity();
                let c = cpa(
                    (t.x - u.start.0) as f32,
                    (t.y - u.start.1) as f32,
                    (tvx - uvx) as f32,
                    (tvy - uvy) as f32,
                );
                assert!(
                    c.tcpa_s > 0.0,
                    "stage {name} seed {seed} {kind:?}: CPA in the past"
                );
                // Position of the target relative to the USV at the CPA, in the USV's frame.
                let (rx, ry) = (
                    (t.x - u.start.0) + (tvx - uvx) * f64::from(c.tcpa_s),
                    (t.y - u.start.1) + (tvy - uvy) * f64::from(c.tcpa_s),
                );
                let (bx, by) =
                    portpilot_protocol::frame::world_to_body(rx as f32, ry as f32, theta as f32);
                let n = cfg.domain.normalized_distance(bx, by);
                assert!(
                    n < 1.0,
                    "stage {name} seed {seed} {kind:?}: CPA outside the domain (n = {n:.2})"
                );
                // Target speeds comparable to the USV's.
                assert!((0.5..=3.0).contains(&t.speed), "{kind:?} speed {}", t.speed);
            }
        }
    }
    for kind in [
        Encounter::HeadOn,
        Encounter::CrossingGiveWay,
        Encounter::CrossingStandOn,
        Encounter::Overtaking,
        Encounter::Parallel,
        Encounter::OvertakenBy,
    ] {
        assert!(
            counts[kind.index()] >= 20,
            "{kind:?}: only {} scripted",
            counts[kind.index()]
        );
    }
}

fn run_episode_trace(name: &str, seed: u64) -> Vec<u64> {
    let mut w = world(name, seed);
    let mut trace = Vec::new();
    let mut demands = vec![
        Demand {
            yaw_rate: 0.0,
            surge: 0.0
        };
        w.usvs.len()
    ];
    let mut frame = SensorFrame::default();
    let mut obs = [0.0; OBS_DIM];
    let mut perception = vec![Perception::new(); w.usvs.len()];
    while !w.episode_over() {
        for (d, u) in demands.iter_mut().zip(&w.usvs) {
            *d = goal_seeking(u, 2.0);
        }
        w.step(&demands);
        for (i, p) in perception.iter_mut().enumerate() {
            if w.usvs[i].active {
                p.perceive(&mut w, i, &mut frame, &mut obs);
                trace.extend(obs.iter().map(|v| u64::from(v.to_bits())));
            }
            trace.push(w.rewards[i].to_bits());
            trace.push(w.usvs[i].state.x.to_bits());
        }
    }
    trace
}

#[test]
fn same_seed_gives_bit_identical_episodes() {
    for name in ["1b", "3"] {
        let a = run_episode_trace(name, 7);
        let b = run_episode_trace(name, 7);
        assert!(a.len() > 1000);
        assert!(a == b, "stage {name}: same seed diverged");
        let c = run_episode_trace(name, 8);
        assert!(
            a != c,
            "stage {name}: different seeds gave the same episode"
        );
    }
}

#[test]
fn batch_results_do_not_depend_on_the_thread_count() {
    let st = stage::by_name("2b").unwrap();
    let m = Arc::new(map::builtin(&st.map).unwrap());
    let cfg = WorldConfig::default();
    let mut runs = Vec::new();
    for threads in [1, 2] {
        let mut b = Batch::new(
            st,
            Arc::clone(&m),
            &cfg,
            ActionSpec::default(),
            6,
            threads,
            42,
        );
        let n = b.n_agents();
        let mut trace: Vec<u32> = b.obs.iter().map(|v| v.to_bits()).collect();
        let mut finished = Vec::new();
        for k in 0..1100u32 {
            let actions: Vec<f32> = (0..n * 2)
                .map(|i| (((i as u32 * 7919 + k * 104_729) % 2000) as f32 / 1000.0) - 1.0)
                .collect();
            b.step(&actions);
            trace.extend(b.obs.iter().map(|v| v.to_bits()));
            trace.extend(b.rewards.iter().map(|v| v.to_bits()));
            trace.extend(b.done.iter().map(|&d| u32::from(d)));
        }
        b.drain_finished(&mut finished);
        runs.push((trace, finished.len()));
    }
    assert!(runs[0].1 > 0, "episodes finished");
    assert!(runs[0] == runs[1], "1 and 2 threads differ");
}

#[test]
fn goal_seeking_reaches_open_water_goals() {
    // With no traffic, steering straight at the goal arrives: routes are sailable and
    // the dynamics, controller and termination work together.
    let mut w = world("1a", 0);
    let mut ok = 0;
    for seed in 0..30 {
        w.reset(seed);
        while !w.episode_over() {
            let d = [goal_seeking(&w.usvs[0], 2.0)];
            w.step(&d);
        }
        if w.usvs[0].outcome == Outcome::Success {
            ok += 1;
            let u = &w.usvs[0];
            // About route length / cruise speed, plus a turn.
            assert!(
                f64::from(u.ticks) * 0.5 < u.dist0 / 2.0 * 1.6 + 60.0,
                "{} ticks for {:.0} m",
                u.ticks,
                u.dist0
            );
        }
    }
    assert!(ok >= 25, "goal seeking succeeded {ok}/30 in open water");
}

#[test]
fn driving_at_a_head_on_target_collides_and_the_reward_says_so() {
    // Stage 1b cycles encounter types; the first episode is head-on (index 1 -> crossing?)
    let mut w = world("1b", 3);
    let mut collided = 0;
    let mut rewards_at_collision = Vec::new();
    for seed in 0..60 {
        w.reset(seed);
        while !w.episode_over() {
            // Cruise on the initial route course: the scripted conflict plays out.
            let u = &w.usvs[0];
            let theta = (u.goal.1 - u.start.1).atan2(u.goal.0 - u.start.0);
            let err = portpilot_sim::traffic::wrap_pi(theta - u.state.psi);
            w.step(&[Demand {
                yaw_rate: (0.8 * err).clamp(-0.35, 0.35),
                surge: 2.0,
            }]);
        }
        if w.usvs[0].outcome == Outcome::VesselCollision {
            collided += 1;
            rewards_at_collision.push(w.rewards[0]);
        }
    }
    // The miss distance at the scripted conflict is within +-0.3 of the domain's half
    // width, i.e. up to ~2.4 m: a good share of blind runs hit the target.
    assert!(collided >= 5, "only {collided}/60 blind runs collided");
    assert!(
        rewards_at_collision.iter().all(|&r| r < -0.9),
        "{rewards_at_collision:?}"
    );
}

#[test]
fn sensing_sees_targets_as_tracks_and_radar_returns() {
    // Pooled over four worlds: how many ticks a track spends off every vessel depends on
    // when targets happen to leave the world (their tracks coast on until deleted).
    let (mut tracks_seen, mut tracks_matched) = (0usize, 0usize);
    for seed in 11..15 {
        let (seen, matched) = sense_stage_3(seed);
        tracks_seen += seen;
        tracks_matched += matched;
    }
    // Confirmed tracks lie on real vessels. The rest are a target's track coasting after
    // it left the world, or a false track from clutter: together a few percent of
    // track-ticks (96 % match pooled over these worlds, 94-100 % in each).
    assert!(
        tracks_matched * 100 >= tracks_seen * 93,
        "{tracks_matched} of {tracks_seen} tracks match a vessel"
    );
}

/// Runs goal-seeking USVs through a stage-3 world for 300 ticks, checking every frame and
/// track; returns (track-ticks seen, track-ticks lying on a vessel).
fn sense_stage_3(seed: u64) -> (usize, usize) {
    let mut w = world("3", seed);
    let mut frame = SensorFrame::default();
    let mut obs = [0.0; OBS_DIM];
    let mut perception = vec![Perception::new(); w.usvs.len()];
    let (mut tracks_seen, mut tracks_matched, mut plots_seen) = (0usize, 0usize, 0usize);
    let mut seen_land = false;
    for _ in 0..300 {
        let demands: Vec<Demand> = w.usvs.iter().map(|u| goal_seeking(u, 2.0)).collect();
        w.step(&demands);
        for (i, p) in perception.iter_mut().enumerate() {
            if !w.usvs[i].active {
                continue;
            }
            p.perceive(&mut w, i, &mut frame, &mut obs);
            frame_is_valid(&frame);
            let u = w.usvs[i];
            plots_seen += frame.plots.iter().filter(|p| p.valid).count();
            // Plots lie in the swept sector, give or take their bearing error (1 deg).
            let margin = 5f32.to_radians();
            let wide = portpilot_protocol::RadarScan {
                start: (frame.scan.start - margin).rem_euclid(core::f32::consts::TAU),
                width: frame.scan.width + 2.0 * margin,
            };
            assert!(
                frame
                    .plots
                    .iter()
                    .filter(|p| p.valid)
                    .all(|p| wide.covers(p.bearing)),
                "a plot outside the swept sector"
            );
            let tracks = p.tracks;
            for t in tracks.iter().filter(|t| t.valid) {
                tracks_seen += 1;
                let d = t.dx.hypot(t.dy);
                assert!(d <= RADAR_MAX_RANGE_M);
                assert!(t.pos_sigma_m > 0.0 && t.vel_sigma_m_s > 0.0, "{t:?}");
                // The track points at some vessel, within its estimation error: one under
                // way, or one whose voyage just ended where it lies (its track coasts
                // until the tracker deletes it).
                let hit = w
                    .targets
                    .iter()
                    .map(|v| (v.x, v.y))
                    .chain(w.usvs.iter().map(|o| (o.state.x, o.state.y)))
                    .any(|(x, y)| {
                        ((x - u.state.x) as f32 - t.dx).hypot((y - u.state.y) as f32 - t.dy) < 15.0
                    });
                tracks_matched += usize::from(hit);
            }
            // Tracks sorted nearest first.
            let ds: Vec<f32> = tracks
                .iter()
                .filter(|t| t.valid)
                .map(|t| t.dx.hypot(t.dy))
                .collect();
            assert!(ds.windows(2).all(|p| p[0] <= p[1]), "{ds:?}");
            assert!(ds.len() <= MAX_TRACKS);
            if frame.radar.iter().any(|&r| r < RADAR_MAX_RANGE_M) {
                seen_land = true;
            }
        }
    }
    assert!(seen_land && plots_seen > 100 && tracks_seen > 100);
    (tracks_seen, tracks_matched)
}

fn frame_is_valid(f: &SensorFrame) {
    f.validate()
        .unwrap_or_else(|e| panic!("simulator produced an invalid frame: {e:?}"));
}

const BASIN: &str = r#"
name = "sensing-fixture"
max_ticks = 50
[map]
name = "test basin"
origin = { lat_deg = 51.95, lon_deg = 4.05 }
[map.bounds]
points = [[-300, -300], [300, -300], [300, 300], [-300, 300]]
[[map.land]]
name = "quay east"
points = [[40, -20], [80, -20], [80, 20], [40, 20]]
[[map.land]]
name = "wall south"
points = [[-300, -300], [300, -300], [300, -150], [-300, -150]]
[[usv]]
start = [0.0, 0.0]
heading_deg = 0.0
goal = [0.0, 250.0]
[[target]]
start = [0.0, 50.0]
speed = 1.0
course_deg = 180.0
[[target]]
start = [120.0, 0.0]
speed = 1.0
course_deg = 0.0
"#;

/// [`BASIN`] seen by the ideal radar: a full turn every tick, no errors.
fn basin_perfect() -> String {
    BASIN.replacen("max_ticks = 50", "max_ticks = 50\nsensors = \"perfect\"", 1)
}

#[test]
fn radar_tracks_and_boundary_against_known_geometry() {
    let sc = Arc::new(portpilot_sim::scenario::from_toml_str(&basin_perfect()).unwrap());
    let mut w = World::from_scenario(sc, WorldConfig::default(), 1);
    let mut f = SensorFrame::default();
    let mut o = [0.0; OBS_DIM];
    let mut p = Perception::new();
    p.perceive(&mut w, 0, &mut f, &mut o);
    // Own ship heading north at the origin.
    assert!((f.own.psi - core::f32::consts::FRAC_PI_2).abs() < 1e-6);
    // A full turn in the first frame; the target 50 m dead ahead is its one plot (the
    // one 120 m east is hidden behind the quay: land hides what lies behind it).
    assert!(f.scan.width >= core::f32::consts::TAU - 1e-6);
    let plots: Vec<_> = f.plots.iter().filter(|p| p.valid).collect();
    assert_eq!(plots.len(), 1, "{plots:?}");
    assert!((plots[0].range_m - 50.0).abs() < 1e-3, "{plots:?}");
    assert!(
        plots[0].bearing < 1e-4 || plots[0].bearing > core::f32::consts::TAU - 1e-4,
        "{plots:?}"
    );
    // An AIS report, if one is due, is the truth (the ideal preset has no AIS errors).
    for a in f.ais.iter().filter(|a| a.valid) {
        assert!(
            a.x.abs() < 1e-3 && (a.y - 50.0).abs() < 1e-3 && a.age_s == 0.0,
            "{a:?}"
        );
    }
    // Radar sector 0 at the hull's near edge (radius 1 m).
    assert!(
        (f.radar[0] - 49.0).abs() < 1e-3,
        "radar ahead {}",
        f.radar[0]
    );
    // Quay face 40 m to starboard: sector 9 (090 relative) and boundary ray 2.
    // (The picture's 5 deg cells: the nearest cell centre is 2.5 deg off the normal.)
    assert!(
        (f.radar[9] - 40.0 / 2.5f32.to_radians().cos()).abs() < 1e-3,
        "radar starboard {}",
        f.radar[9]
    );
    assert!(
        (f.boundary[2] - 40.0).abs() < 1e-3,
        "boundary starboard {}",
        f.boundary[2]
    );
    // Southern wall 150 m astern: radar sees it, the 100 m boundary ray does not.
    assert!(
        (f.radar[18] - 150.0 / 2.5f32.to_radians().cos()).abs() < 1e-2,
        "radar astern {}",
        f.radar[18]
    );
    assert_eq!(f.boundary[4], 100.0);
    // Port side open to the 300 m map edge: beyond radar range.
    assert_eq!(f.radar[27], RADAR_MAX_RANGE_M);
    assert!(o.iter().all(|v| v.is_finite()));
    // The own ship stopped: three plots confirm the head-on track, and its velocity
    // converges on the target's 1 m/s southwards.
    let stop = [Demand {
        yaw_rate: 0.0,
        surge: 0.0,
    }];
    for _ in 0..20 {
        w.step(&stop);
        p.perceive(&mut w, 0, &mut f, &mut o);
    }
    let t = p.tracks[0];
    let (tx, ty) = (
        w.targets[0].x - w.usvs[0].state.x,
        w.targets[0].y - w.usvs[0].state.y,
    );
    assert!(t.valid && t.age_s == 0.0, "{:?}", p.tracks);
    // The target behind the quay is known, if at all, from its AIS reports only: never
    // refreshed by the radar.
    assert!(
        p.tracks[1..].iter().all(|t| !t.valid || t.age_s > 0.0),
        "{:?}",
        p.tracks
    );
    assert!(
        (t.dx - tx as f32).abs() < 1.0 && (t.dy - ty as f32).abs() < 1.0,
        "{t:?} vs ({tx}, {ty})"
    );
    let (ovx, ovy) = portpilot_protocol::frame::body_to_world(f.own.u, f.own.v, f.own.psi);
    assert!(
        (t.dvx + ovx).abs() < 0.2 && (t.dvy + ovy + 1.0).abs() < 0.2,
        "{t:?}, own ({ovx}, {ovy})"
    );
}

#[test]
fn scenario_episodes_replay_their_vessels_exactly() {
    let sc = Arc::new(portpilot_sim::scenario::from_toml_str(BASIN).unwrap());
    let mut w = World::from_scenario(Arc::clone(&sc), WorldConfig::default(), 5);
    for seed in [1, 2] {
        w.reset(seed);
        assert_eq!((w.usvs[0].state.x, w.usvs[0].state.y), (0.0, 0.0));
        assert_eq!((w.targets[0].x, w.targets[0].y), (0.0, 50.0));
        assert_eq!(w.stage.max_ticks, 50);
    }
    // Holding still against a head-on target 50 m away ends in a collision.
    while !w.episode_over() {
        w.step(&[Demand {
            yaw_rate: 0.0,
            surge: 2.0,
        }]);
    }
    assert_eq!(w.usvs[0].outcome, Outcome::VesselCollision);
    let mut eps = Vec::new();
    w.episode_results(&mut eps);
    assert_eq!(eps.len(), 1);
    assert!(eps[0].min_pass_m.unwrap() < 2.0);
    assert_eq!(eps[0].encounters[Encounter::HeadOn.index()], 1);
    assert_eq!(eps[0].compliant[Encounter::HeadOn.index()], 0);
    // The world knows the vessel hit (the target, vessel 1); a head-on collision is the
    // USV's fault, and it made no manoeuvre at all (Rule 8).
    assert_eq!(w.usvs[0].collided_with, Some(1));
    assert!(eps[0].at_fault, "{:?}", eps[0]);
    assert_eq!((eps[0].rule8_k, eps[0].rule8_n), (0, 1));
    assert_eq!(eps[0].rule17_n, 0);
}

#[test]
fn a_starboard_turn_in_a_head_on_encounter_complies_with_rule_14() {
    let src = BASIN
        .replace("start = [0.0, 50.0]", "start = [0.0, 180.0]")
        .replace("max_ticks = 50", "max_ticks = 400");
    let sc = Arc::new(portpilot_sim::scenario::from_toml_str(&src).unwrap());
    let mut w = World::from_scenario(sc, WorldConfig::default(), 1);
    let psi0 = w.usvs[0].state.psi;
    while !w.episode_over() {
        let u = &w.usvs[0];
        let t = &w.targets[0];
        let d = (t.x - u.state.x).hypot(t.y - u.state.y);
        // Alter 35 deg to starboard once the target is within 120 m and not yet past.
        let passed = t.y < u.state.y;
        let demand = if d < 120.0 && !passed {
            let err = portpilot_sim::traffic::wrap_pi(psi0 - 35f64.to_radians() - u.state.psi);
            Demand {
                yaw_rate: (0.8 * err).clamp(-0.35, 0.35),
                surge: 2.0,
            }
        } else {
            goal_seeking(u, 2.0)
        };
        w.step(&[demand]);
    }
    let mut eps = Vec::new();
    w.episode_results(&mut eps);
    let e = eps[0];
    assert_eq!(e.outcome, Outcome::Success);
    assert_eq!(e.encounters[Encounter::HeadOn.index()], 1, "{e:?}");
    assert_eq!(e.compliant[Encounter::HeadOn.index()], 1, "{e:?}");
    assert!(e.min_pass_m.unwrap() > 8.0, "{e:?}");
}

/// The reward of one tick of `demand` (yaw rate, surge) in the basin seen by the ideal
/// radar, with the target about 45 m dead ahead and closing (tracked: the own ship lay
/// stopped for the four turns that confirm it), under `reward`.
fn basin_reward(reward: portpilot_sim::reward::RewardConfig, demand: [f32; 2]) -> f32 {
    let sc = Arc::new(portpilot_sim::scenario::from_toml_str(&basin_perfect()).unwrap());
    let cfg = WorldConfig {
        reward,
        ..WorldConfig::default()
    };
    let mut b = Batch::from_scenario(sc, &cfg, ActionSpec::default(), 1, 1, 3);
    for _ in 0..4 {
        b.step_demands(&[0.0, 0.0]);
    }
    assert!(b.tracks[0][0].valid, "the head-on target is tracked");
    b.step_demands(&demand);
    b.rewards[0]
}

#[test]
fn the_risk_term_penalises_a_command_whose_predicted_track_meets_a_vessel() {
    use portpilot_sim::reward::{RewardConfig, RewardVariant};
    let off = RewardConfig {
        lambda_risk: 0.0,
        lambda_risk_land: 0.0,
        ..RewardConfig::default()
    };
    let on = RewardConfig {
        lambda_risk: 0.05,
        ..RewardConfig::default()
    };
    assert_eq!(
        basin_reward(off, [0.0, 2.0]),
        basin_reward(RewardConfig::default(), [0.0, 2.0]),
        "off by default"
    );
    // Standing on at speed into the head-on target: the shield's prediction meets it
    // well inside the horizon, so the term is (nearly) its full weight.
    let ahead = [0.0, 2.0];
    let risk = basin_reward(on, ahead) - basin_reward(off, ahead);
    assert!(
        risk < -0.5 * on.lambda_risk as f32 && risk >= -on.lambda_risk as f32 - 1e-6,
        "{risk}"
    );
    // Stopped and turning away, the prediction stays clear: nothing is charged.
    let away = [-0.35, 0.0];
    let calm = basin_reward(on, away) - basin_reward(off, away);
    assert!(calm > risk, "{calm} vs {risk}");
    // The distance-only ablation has no safety terms at all.
    let only = |r: RewardConfig| RewardConfig {
        variant: RewardVariant::DistanceOnly,
        ..r
    };
    assert_eq!(
        basin_reward(only(on), ahead),
        basin_reward(only(off), ahead)
    );
}

#[test]
fn a_vessel_inside_the_ship_domain_marks_the_episode() {
    // A USV that holds its course through the built-in head-on-and-crossing scenario
    // meets the crossing vessel, which keeps its course, inside its domain.
    let sc = portpilot_sim::scenario::builtin("mv2-head-on-and-starboard-crosser")
        .unwrap()
        .unwrap();
    let mut w = World::from_scenario(Arc::new(sc), WorldConfig::default(), 3);
    let hold = [Demand {
        yaw_rate: 0.0,
        surge: 2.0,
    }];
    for _ in 0..1000 {
        w.step(&hold);
        if w.episode_over() {
            break;
        }
    }
    let mut out = Vec::new();
    w.episode_results(&mut out);
    assert!(out[0].domain_violated, "{:?}", out[0]);
}
