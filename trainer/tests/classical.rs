//! The classical velocity-obstacle controller, evaluated through the same `Pilot` path
//! and metrics as the learned policy: it reaches its goals on stages 1b and 2b with far
//! fewer collisions than a straight-to-goal controller, it is deterministic, and in a
//! head-on it alters course to starboard.

use portpilot_onboard::colreg::Encounter;
use portpilot_protocol::messages::OwnState;
use portpilot_protocol::{ActionSpec, MAX_TRACKS, RouteFollower, SensorFrame, Track};
use portpilot_sim::metrics::Summary;
use portpilot_sim::world::WorldConfig;
use portpilot_trainer::classical::{GoalSeeker, VoParams, VoPilot};
use portpilot_trainer::eval::{Pilot, PilotInput, Source, evaluate_pilot};
use std::f32::consts::FRAC_PI_2;
use std::sync::Arc;

/// The direct route to a frame's goal from where its vessel is.
fn direct(f: &SensorFrame) -> RouteFollower {
    RouteFollower::direct(f.own.x, f.own.y, f.goal_x, f.goal_y)
}

fn run<P: Pilot>(
    make: impl FnOnce(usize) -> anyhow::Result<P>,
    src: &Source,
    episodes: usize,
    seed: u64,
    threads: usize,
) -> Summary {
    evaluate_pilot(make, src, episodes, seed, threads, &WorldConfig::default())
        .unwrap()
        .0
}

fn stage(name: &str) -> Source {
    Source::Stage(portpilot_sim::stage::by_name(name).unwrap())
}

fn vo(n: usize) -> anyhow::Result<VoPilot> {
    Ok(VoPilot::new(VoParams::default(), ActionSpec::default(), n))
}

fn straight(_: usize) -> anyhow::Result<GoalSeeker> {
    Ok(GoalSeeker::new(VoParams::default(), ActionSpec::default()))
}

#[test]
fn vo_reaches_goals_with_fewer_collisions_than_straight_to_goal() {
    for (name, min_success) in [("1b", 0.9), ("2b", 0.9)] {
        let src = stage(name);
        let v = run(vo, &src, 32, 11, 2);
        let s = run(straight, &src, 32, 11, 2);
        assert_eq!(v.episodes, s.episodes, "the same episode set");
        assert!(
            v.success_rate >= min_success,
            "stage {name}: vo success {:.3}",
            v.success_rate
        );
        assert!(
            v.collision_rate + 0.3 <= s.collision_rate,
            "stage {name}: vo collisions {:.3}, straight {:.3}",
            v.collision_rate,
            s.collision_rate
        );
        assert!(v.vessel_collisions < s.vessel_collisions, "stage {name}");
    }
}

#[test]
fn vo_evaluation_is_deterministic_whatever_the_thread_count() {
    let src = stage("3");
    let a = run(vo, &src, 8, 5, 2);
    let b = run(vo, &src, 8, 5, 2);
    let c = run(vo, &src, 8, 5, 1);
    let json = |s: &Summary| serde_json::to_string(s).unwrap();
    assert_eq!(json(&a), json(&b));
    assert_eq!(json(&a), json(&c));
}

/// The own ship at the origin heading north at 2 m/s, bound 600 m north.
fn northbound() -> SensorFrame {
    SensorFrame {
        own: OwnState {
            psi: FRAC_PI_2,
            u: 2.0,
            ..OwnState::default()
        },
        goal_x: 0.0,
        goal_y: 600.0,
        ..SensorFrame::default()
    }
}

/// A target at `(dx, dy)` from the own ship moving at `(vx, vy)` over ground, as the
/// northbound own ship tracks it.
fn track(dx: f32, dy: f32, vx: f32, vy: f32) -> Track {
    Track {
        dx,
        dy,
        dvx: vx,
        dvy: vy - 2.0,
        age_s: 0.0,
        pos_sigma_m: 1.0,
        vel_sigma_m_s: 0.1,
        id: 1,
        valid: true,
    }
}

/// Tracks with one target.
fn one(t: Track) -> [Track; MAX_TRACKS] {
    let mut tracks = [Track::default(); MAX_TRACKS];
    tracks[0] = t;
    tracks
}

#[test]
fn head_on_turns_to_starboard_even_when_port_is_geometrically_shorter() {
    // Dead ahead, and slightly to starboard (where a side-blind velocity obstacle would
    // pass it starboard to starboard by turning to port).
    for dx in [0.0, 3.0] {
        let f = northbound();
        let tracks = one(track(dx, 120.0, 0.0, -2.0));
        let mut pilot = VoPilot::new(VoParams::default(), ActionSpec::default(), 1);
        let d = pilot.decide(0, &f, &direct(&f), &tracks);
        assert_eq!(d.roles[0], Encounter::HeadOn, "dx {dx}");
        assert!(d.yaw_rate < 0.0, "dx {dx}: yaw rate {}", d.yaw_rate);
        assert!(
            d.course <= FRAC_PI_2 - 15f32.to_radians(),
            "dx {dx}: an apparent starboard alteration, course {} deg",
            d.course.to_degrees()
        );
    }
}

#[test]
fn give_way_crossing_passes_astern_and_stand_on_keeps_course() {
    // A target 100 m on the starboard bow crossing westwards: give way, to starboard or
    // slower, never by crossing ahead.
    let f = northbound();
    let tracks = one(track(100.0, 100.0, -2.0, 0.0));
    let mut pilot = VoPilot::new(VoParams::default(), ActionSpec::default(), 1);
    let d = pilot.decide(0, &f, &direct(&f), &tracks);
    assert_eq!(d.roles[0], Encounter::CrossingGiveWay);
    assert!(
        d.course < FRAC_PI_2 - 15f32.to_radians() || d.speed <= 1.2,
        "course {} deg, speed {}",
        d.course.to_degrees(),
        d.speed
    );
    // The mirror image, the target on the port bow crossing eastwards, 100 m off: the own
    // ship stands on (course and speed kept) while the give-way vessel has time to act.
    let f = northbound();
    let tracks = one(track(-100.0, 100.0, 2.0, 0.0));
    let mut pilot = VoPilot::new(VoParams::default(), ActionSpec::default(), 1);
    let d = pilot.decide(0, &f, &direct(&f), &tracks);
    assert_eq!(d.roles[0], Encounter::CrossingStandOn);
    assert!((d.course - FRAC_PI_2).abs() < 1e-3, "course {}", d.course);
    assert!((d.speed - 2.0).abs() < 1e-3, "speed {}", d.speed);
}

#[test]
fn head_on_scenario_is_passed_port_to_port() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../sim/scenarios/la_head_on.toml"
    );
    let sc = portpilot_sim::scenario::from_file(std::path::Path::new(path)).unwrap();
    let s = run(vo, &Source::Scenario(Arc::new(sc)), 2, 1, 1);
    assert_eq!(s.success_rate, 1.0, "{s:?}");
    assert_eq!(s.encounter_counts.get("head_on"), Some(&2), "{s:?}");
    assert_eq!(s.rule14_headon_starboard_rate, Some(1.0), "{s:?}");
}

#[test]
fn split_labelling_equals_one_slot_at_a_time_whatever_the_split() {
    // Five slots with different traffic over six ticks, slot 2 restarting at tick 3: the
    // split labeller must give the per-slot decisions, memory and resets included, for
    // every thread count.
    let frames: Vec<SensorFrame> = (0..5)
        .map(|k| SensorFrame {
            goal_x: 40.0 * k as f32,
            ..northbound()
        })
        .collect();
    let routes: Vec<RouteFollower> = frames.iter().map(direct).collect();
    let tracks: Vec<[Track; MAX_TRACKS]> = (0..5)
        .map(|k| {
            let k = k as f32;
            one(track(20.0 * (k - 2.0), 150.0 - 10.0 * k, -0.4 * k, -1.5))
        })
        .collect();
    let spec = ActionSpec::default();
    let mut reference = VoPilot::new(VoParams::default(), spec, 5);
    let mut want = Vec::new();
    for tick in 0..6 {
        for a in 0..5 {
            if tick == 3 && a == 2 {
                reference.reset(a);
            }
            let d = reference.decide(a, &frames[a], &routes[a], &tracks[a]);
            want.extend(spec.from_demands(d.yaw_rate, d.surge));
        }
    }
    for threads in [1, 2, 3, 8] {
        let mut vo = VoPilot::new(VoParams::default(), spec, 5);
        let mut got = Vec::new();
        for tick in 0..6 {
            let first: Vec<bool> = (0..5).map(|a| tick == 3 && a == 2).collect();
            let mut out = vec![f32::NAN; 5 * portpilot_protocol::ACTION_DIM];
            let mut clear = vec![false; 5];
            let input = PilotInput {
                obs: &[],
                frames: &frames,
                tracks: &tracks,
                routes: &routes,
            };
            vo.act_split(&input, &first, &mut out, &mut clear, threads);
            got.extend(out);
        }
        assert_eq!(got, want, "{threads} threads");
    }
}
