//! The sensor models against what they promise — hull shadowing, detection falling with
//! range, AIS classes, intervals and losses — and the tracker's quality on the stage
//! presets held to bounds.
//!
//! The bounds come from the requirements a small-craft collision-avoidance picture has
//! to meet (IMO MSC.192(79) scaled to a 200 m USV radar: the motion of a new track known
//! within a minute, here within 15 s; range errors of a few metres): a track good
//! enough for a 20 m ship domain is within a few metres and a few tenths of a metre per
//! second of the truth, arrives within a handful of antenna turns, and false or lost
//! tracks are rare.

use portpilot_protocol::SensorFrame;
use portpilot_sim::map;
use portpilot_sim::scenario::from_toml_str;
use portpilot_sim::sensor_quality::evaluate;
use portpilot_sim::stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{World, WorldConfig};
use std::sync::Arc;

/// Own ship at the origin heading north, stopped; targets due north in line ahead.
fn line_ahead(sensors: &str, targets: &str) -> World {
    let src = format!(
        r#"
name = "line-ahead"
max_ticks = 2000
{sensors}
[map]
name = "open basin"
origin = {{ lat_deg = 51.95, lon_deg = 4.05 }}
[map.bounds]
points = [[-500, -500], [500, -500], [500, 500], [-500, 500]]
[[usv]]
start = [0.0, 0.0]
heading_deg = 0.0
goal = [0.0, -400.0]
{targets}
"#
    );
    let sc = Arc::new(from_toml_str(&src).unwrap());
    World::from_scenario(sc, WorldConfig::default(), 3)
}

const STOP: [Demand; 1] = [Demand {
    yaw_rate: 0.0,
    surge: 0.0,
}];

#[test]
fn a_nearer_hull_hides_the_one_behind_it_from_the_radar_but_not_from_ais() {
    let sensors = r#"
[sensors.radar]
sweep_period_s = 0.5
range_sigma_m = 0.0
bearing_sigma_deg = 0.0
pd_max = 1.0
range_half_pd_m = 1e9
clutter_per_sweep = 0.0
hull_shadowing = true
[sensors.ais]
loss_probability = 0.0
"#;
    let targets = r#"
[[target]]
start = [0.0, 40.0]
speed = 0.1
course_deg = 0.0
ais = "none"
[[target]]
start = [0.0, 90.0]
speed = 0.1
course_deg = 0.0
"#;
    let mut w = line_ahead(sensors, targets);
    let mut f = SensorFrame::default();
    let mut ais_far = 0;
    for _ in 0..60 {
        w.step(&STOP);
        w.sense(0, &mut f);
        let plots: Vec<_> = f.plots.iter().filter(|p| p.valid).collect();
        assert_eq!(plots.len(), 1, "{plots:?}");
        assert!((plots[0].range_m - 40.0).abs() < 4.0, "{plots:?}");
        // The near one carries no transponder; the hidden one is heard on AIS.
        for a in f.ais.iter().filter(|a| a.valid) {
            assert!(a.y > 80.0, "{a:?}");
            ais_far += 1;
        }
    }
    assert!(ais_far >= 2, "class A every 10 s over 30 s: {ais_far}");
    // Without shadowing the far one is plotted too.
    let open = sensors.replace("hull_shadowing = true", "hull_shadowing = false");
    let mut w = line_ahead(&open, targets);
    w.step(&STOP);
    w.sense(0, &mut f);
    assert_eq!(f.plots.iter().filter(|p| p.valid).count(), 2);
}

#[test]
fn detection_falls_with_range_as_the_model_says() {
    // Full error model, one target at 60 m and one at 190 m (apart in bearing).
    let targets = r#"
[[target]]
start = [0.0, 60.0]
speed = 0.01
course_deg = 90.0
[[target]]
start = [-150.0, 117.0]
speed = 0.01
course_deg = 90.0
"#;
    let mut w = line_ahead(r#"sensors = "full""#, targets);
    let model = w.sensors;
    let mut f = SensorFrame::default();
    let (mut looks, mut near_hits, mut far_hits) = ([0u32; 2], 0u32, 0u32);
    for _ in 0..1500 {
        w.step(&STOP);
        w.sense(0, &mut f);
        for (k, t) in w.targets.iter().enumerate() {
            let (dx, dy) = (t.x - w.usvs[0].state.x, t.y - w.usvs[0].state.y);
            let b = portpilot_protocol::frame::relative_bearing_cw(dx as f32, dy as f32, f.own.psi);
            if f.scan.covers(b) {
                looks[k] += 1;
            }
        }
        for p in f.plots.iter().filter(|p| p.valid) {
            if (p.range_m - 60.0).abs() < 8.0 {
                near_hits += 1;
            } else if (p.range_m - 190.0).abs() < 8.0 {
                far_hits += 1;
            }
        }
    }
    let rate = |h: u32, l: u32| f64::from(h) / f64::from(l.max(1));
    let (near, far) = (rate(near_hits, looks[0]), rate(far_hits, looks[1]));
    let (pn, pf) = (model.pd(60.0, 1.0), model.pd(190.0, 1.0));
    assert!(looks[0] > 250 && looks[1] > 250, "{looks:?}");
    assert!((near - pn).abs() < 0.05, "near {near} vs model {pn}");
    assert!((far - pf).abs() < 0.08, "far {far} vs model {pf}");
    assert!(far < near);
}

#[test]
fn ais_classes_report_at_their_intervals_and_lose_reports_as_configured() {
    let sensors = r#"
[sensors.ais]
loss_probability = 0.25
"#;
    let targets = r#"
[[target]]
start = [100.0, 0.0]
speed = 0.2
course_deg = 0.0
ais = "a"
[[target]]
start = [-100.0, 0.0]
speed = 0.2
course_deg = 0.0
ais = "b"
[[target]]
start = [0.0, 100.0]
speed = 0.2
course_deg = 90.0
ais = "none"
"#;
    let mut w = line_ahead(sensors, targets);
    let mut f = SensorFrame::default();
    let mut heard = [0u32; 3];
    let ticks = 1800; // 900 s
    for _ in 0..ticks {
        w.step(&STOP);
        w.sense(0, &mut f);
        for a in f.ais.iter().filter(|a| a.valid) {
            let k = if a.x > 50.0 {
                0
            } else if a.x < -50.0 {
                1
            } else {
                2
            };
            heard[k] += 1;
            assert!(a.age_s >= 0.3 && a.age_s <= 2.0, "{a:?}");
        }
    }
    // Sent: class A 90 reports, class B 30; three quarters of them heard.
    assert!((55..=80).contains(&heard[0]), "class A heard {}", heard[0]);
    assert!((15..=29).contains(&heard[1]), "class B heard {}", heard[1]);
    assert_eq!(heard[2], 0, "no transponder, no report");
}

#[test]
fn the_tracker_meets_its_bounds_on_the_clean_and_full_presets() {
    let one_b = stage::by_name("1b").unwrap();
    let q1 = evaluate(
        one_b,
        Arc::new(map::builtin(&one_b.map).unwrap()),
        None,
        8,
        21,
    );
    let three = stage::by_name("3").unwrap();
    let q3 = evaluate(
        three,
        Arc::new(map::builtin(&three.map).unwrap()),
        None,
        6,
        21,
    );
    println!("{q1:?}\n{q3:?}");
    // Stage 1 (clean): every target on AIS, every plot seen, half-metre errors.
    assert!(q1.matched > 1000, "{q1:?}");
    assert!(
        q1.position_rmse_m < 1.0 && q1.velocity_rmse_m_s < 0.2,
        "{q1:?}"
    );
    assert!(
        q1.confirm_p90_s <= 12.0 && q1.never_confirmed == 0,
        "{q1:?}"
    );
    assert!(q1.false_track_rate < 0.01 && q1.coverage > 0.9, "{q1:?}");
    // Stage 3 (full): detection falling with range, shadowing, clutter, mixed AIS.
    assert!(q3.matched > 5000, "{q3:?}");
    assert!(
        q3.position_rmse_m < 3.0 && q3.velocity_rmse_m_s < 0.4,
        "{q3:?}"
    );
    assert!(
        q3.confirm_median_s <= 8.0 && q3.confirm_p90_s <= 15.0,
        "{q3:?}"
    );
    assert!(q3.false_track_rate < 0.04, "{q3:?}");
    assert!(
        q3.lost_per_100_track_min < 5.0 && q3.coverage > 0.85,
        "{q3:?}"
    );
    assert_eq!((q1.contacts_rejected, q3.contacts_rejected), (0, 0));
}
