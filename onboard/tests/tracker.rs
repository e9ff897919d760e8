//! The tracker against known motion: confirmation by M of N scans, identification by
//! AIS, fusion of both, coasting and deletion, clutter and floods of it, bad contacts,
//! mission changes, and its determinism.

use portpilot_onboard::tracker::{TRACKER_CAPACITY, Tracker, TrackerConfig};
use portpilot_protocol::frame::relative_bearing_cw;
use portpilot_protocol::messages::{
    AisReport, MAX_PLOTS, MAX_TRACKS, OwnState, RadarPlot, RadarScan, SensorFrame, Track,
};
use portpilot_protocol::{TICK_PERIOD_NS, TICK_PERIOD_S};

const TAU: f32 = core::f32::consts::TAU;

/// A SplitMix64 generator with uniform and normal draws.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        (-2.0 * u1.ln()).sqrt() * (TAU * self.unit()).cos()
    }
}

fn tracker() -> Tracker {
    Tracker::new(TrackerConfig::default()).unwrap()
}

/// The own ship at rest at the origin heading north, at tick `k`.
fn frame(k: u64) -> SensorFrame {
    SensorFrame {
        vessel_id: 1,
        seq: k + 1,
        stamp_ns: k * TICK_PERIOD_NS,
        mission: 1,
        own: OwnState {
            psi: core::f32::consts::FRAC_PI_2,
            ..OwnState::default()
        },
        ..SensorFrame::default()
    }
}

/// Antenna sweep of tick `k` with a turn every `ticks_per_turn` ticks.
fn scan(k: u64, ticks_per_turn: u64) -> RadarScan {
    let w = TAU / ticks_per_turn as f32;
    RadarScan {
        start: (k % ticks_per_turn) as f32 * w,
        width: w,
    }
}

/// A plot of a point at world `(x, y)` seen from `f`'s own ship, with errors.
fn plot_of(f: &SensorFrame, (x, y): (f32, f32), rng: &mut Rng, sr: f32, sb: f32) -> RadarPlot {
    let (dx, dy) = (x - f.own.x, y - f.own.y);
    RadarPlot {
        range_m: (dx.hypot(dy) + sr * rng.normal()).max(0.0),
        bearing: (relative_bearing_cw(dx, dy, f.own.psi) + sb * rng.normal()).rem_euclid(TAU),
        valid: true,
    }
}

/// Appends a plot to the first free slot; false when full.
fn push(f: &mut SensorFrame, p: RadarPlot) -> bool {
    match f.plots.iter_mut().find(|q| !q.valid) {
        Some(slot) => {
            *slot = p;
            true
        }
        None => false,
    }
}

fn tracks(t: &Tracker) -> [Track; MAX_TRACKS] {
    let mut out = [Track::default(); MAX_TRACKS];
    t.tracks(&mut out);
    out
}

fn valid(t: &Tracker) -> Vec<Track> {
    tracks(t).into_iter().filter(|t| t.valid).collect()
}

/// A target starting at `p0` moving at `v`, at tick `k`.
fn at(p0: (f32, f32), v: (f32, f32), k: u64) -> (f32, f32) {
    let t = k as f32 * TICK_PERIOD_S;
    (p0.0 + v.0 * t, p0.1 + v.1 * t)
}

#[test]
fn a_radar_target_is_confirmed_on_its_fourth_scan_and_its_velocity_converges() {
    let mut t = tracker();
    let mut rng = Rng(1);
    let (p0, v) = ((-60.0, 120.0), (1.5, -0.5));
    let mut confirmed_at = None;
    for k in 0..240 {
        let mut f = frame(k);
        f.scan = scan(k, 5);
        let p = at(p0, v, k);
        let (dx, dy) = (p.0 - f.own.x, p.1 - f.own.y);
        if f.scan.covers(relative_bearing_cw(dx, dy, f.own.psi)) {
            let pl = plot_of(&f, p, &mut rng, 1.5, 1f32.to_radians());
            push(&mut f, pl);
        }
        t.update(&f);
        if confirmed_at.is_none() && !valid(&t).is_empty() {
            confirmed_at = Some(k);
        }
    }
    // Seen once per 2.5 s turn (90 % of the time): the fourth hit comes 7.5 s after the
    // first, or a turn later after one miss.
    let k = confirmed_at.expect("never confirmed");
    assert!((15..=25).contains(&k), "confirmed at tick {k}");
    let tr = valid(&t);
    assert_eq!(tr.len(), 1, "{tr:?}");
    let p = at(p0, v, 239);
    assert!(
        (tr[0].dx - p.0).abs() < 4.0 && (tr[0].dy - p.1).abs() < 4.0,
        "{tr:?}"
    );
    assert!(
        (tr[0].dvx - v.0).abs() < 0.25 && (tr[0].dvy - v.1).abs() < 0.25,
        "{tr:?}"
    );
    assert!(tr[0].pos_sigma_m > 0.3 && tr[0].pos_sigma_m < 3.0, "{tr:?}");
    assert!(tr[0].vel_sigma_m_s < 0.5 && tr[0].age_s <= 2.5, "{tr:?}");
}

#[test]
fn an_ais_report_confirms_at_once_and_plots_of_it_join_the_same_track() {
    let mut t = tracker();
    let mut rng = Rng(2);
    let (p0, v) = ((50.0, 150.0), (0.0, -2.0));
    for k in 0..60u64 {
        let mut f = frame(k);
        f.scan = RadarScan {
            start: 0.0,
            width: TAU,
        };
        let p = at(p0, v, k);
        if k % 20 == 0 {
            // A report of a fix 1 s old, with a few metres of GNSS error.
            let q = at(p0, v, k.saturating_sub(2));
            f.ais[0] = AisReport {
                mmsi: 244_000_001,
                x: q.0 + 3.0,
                y: q.1 - 2.0,
                cog: v.1.atan2(v.0),
                sog: v.0.hypot(v.1),
                age_s: if k >= 2 { 1.0 } else { 0.0 },
                class_b: false,
                valid: true,
            };
        }
        if k > 0 {
            let pl = plot_of(&f, p, &mut rng, 1.5, 1f32.to_radians());
            push(&mut f, pl);
        }
        t.update(&f);
        assert_eq!(valid(&t).len(), 1, "tick {k}: one target, one track");
    }
    let c = t.counters();
    assert_eq!((c.initiated, c.ais_reports), (1, 3), "{c:?}");
}

#[test]
fn a_radar_track_adopts_the_ais_identity_of_its_vessel() {
    let mut t = tracker();
    let mut rng = Rng(3);
    let (p0, v) = ((0.0, 100.0), (1.0, 0.0));
    for k in 0..40u64 {
        let mut f = frame(k);
        f.scan = RadarScan {
            start: 0.0,
            width: TAU,
        };
        let p = at(p0, v, k);
        let pl = plot_of(&f, p, &mut rng, 1.0, 0.5f32.to_radians());
        push(&mut f, pl);
        if k == 30 {
            f.ais[0] = AisReport {
                mmsi: 7,
                x: p.0 + 2.0,
                y: p.1 + 1.0,
                cog: 0.0,
                sog: 1.0,
                age_s: 0.0,
                class_b: true,
                valid: true,
            };
        }
        t.update(&f);
    }
    let mut views = Vec::new();
    t.for_each_track(|v| views.push(v));
    assert_eq!(views.len(), 1, "{views:?}");
    assert_eq!(views[0].mmsi, 7);
}

#[test]
fn lost_targets_coast_then_are_deleted_radar_sooner_than_ais() {
    let cfg = TrackerConfig::default();
    let mut t = tracker();
    for k in 0..20u64 {
        let mut f = frame(k);
        f.scan = RadarScan {
            start: 0.0,
            width: TAU,
        };
        push(
            &mut f,
            RadarPlot {
                range_m: 80.0,
                bearing: 1.0,
                valid: true,
            },
        );
        if k == 0 {
            f.ais[0] = AisReport {
                mmsi: 9,
                x: -100.0,
                y: 0.0,
                cog: 0.0,
                sog: 0.0,
                age_s: 0.0,
                class_b: false,
                valid: true,
            };
        }
        t.update(&f);
    }
    assert_eq!(valid(&t).len(), 2);
    // Silence: the radar track coasts (its age and uncertainty grow) and goes first.
    let mut radar_gone = None;
    let mut ais_gone = None;
    let mut last_sigma = 0.0;
    for k in 20..400u64 {
        let mut f = frame(k);
        f.scan = RadarScan::default();
        t.update(&f);
        let mut has = (false, false);
        t.for_each_track(|v| {
            if v.mmsi == 9 {
                has.1 = true;
            } else {
                has.0 = true;
                assert!(v.pos_sigma_m >= last_sigma);
                last_sigma = v.pos_sigma_m;
            }
        });
        if !has.0 && radar_gone.is_none() {
            radar_gone = Some(k);
        }
        if !has.1 && ais_gone.is_none() {
            ais_gone = Some(k);
        }
    }
    let ticks = |s: f64| (s / f64::from(TICK_PERIOD_S)).round() as u64;
    let (r, a) = (radar_gone.unwrap(), ais_gone.unwrap());
    assert!(
        r > 19 + ticks(cfg.coast_s) - 2 && r <= 19 + ticks(cfg.coast_s) + 1,
        "{r}"
    );
    assert!(a > r && a <= ticks(cfg.ais_coast_s) + 2, "{a}");
    assert!(t.is_empty());
}

#[test]
fn sea_clutter_rarely_becomes_a_track_and_never_hides_a_real_one() {
    let mut t = tracker();
    let mut rng = Rng(4);
    // A vessel circling the own ship at 120 m and 1.5 m/s.
    let w = 1.5 / 120.0;
    let pos = |k: u64| {
        let a = w * k as f32 * TICK_PERIOD_S;
        (120.0 * a.cos(), 120.0 * a.sin())
    };
    let (mut false_ticks, mut held) = (0, 0);
    let frames = 4000u64;
    for k in 0..frames {
        let mut f = frame(k);
        f.scan = scan(k, 5);
        let p = pos(k);
        if f.scan.covers(relative_bearing_cw(p.0, p.1, f.own.psi)) && rng.unit() < 0.9 {
            let pl = plot_of(&f, p, &mut rng, 1.5, 1f32.to_radians());
            push(&mut f, pl);
        }
        // About two clutter plots per turn, uniform over the ring from 5 to 40 m.
        if rng.unit() < 0.4 {
            let r = (25.0 + rng.unit() * (1600.0 - 25.0)).sqrt();
            let b = (f.scan.start + f.scan.width * rng.unit()).rem_euclid(TAU);
            push(
                &mut f,
                RadarPlot {
                    range_m: r,
                    bearing: b,
                    valid: true,
                },
            );
        }
        t.update(&f);
        let tr = valid(&t);
        let near = |x: &Track| (x.dx - p.0).hypot(x.dy - p.1) <= 15.0;
        false_ticks += tr.iter().filter(|x| !near(x)).count();
        held += usize::from(tr.iter().any(near));
    }
    // Under 2 % of ticks carry a false confirmed track (one false track, coasting its
    // 8 s, every few minutes); the vessel is held 97 % of the time (confirmation takes
    // four turns, and three misses in a row, at 90 % detection, lose it now and then).
    assert!(
        (false_ticks as f64) < 0.02 * frames as f64,
        "{false_ticks} false track-ticks in {frames}"
    );
    assert!(
        held as f64 >= 0.97 * frames as f64,
        "vessel held {held} of {frames} ticks"
    );
}

#[test]
fn a_flood_of_clutter_cannot_exhaust_the_table_or_displace_confirmed_tracks() {
    let mut t = tracker();
    let mut rng = Rng(5);
    // Three AIS vessels 100-150 m off, then every plot slot full of clutter every tick.
    let vessels = [(100.0f32, 40.0f32), (-80.0, 90.0), (0.0, -150.0)];
    for k in 0..3000u64 {
        let mut f = frame(k);
        f.scan = RadarScan {
            start: 0.0,
            width: TAU,
        };
        if k % 20 == 0 {
            for (n, &(x, y)) in vessels.iter().enumerate() {
                f.ais[n] = AisReport {
                    mmsi: 100 + n as u32,
                    x,
                    y,
                    cog: 0.0,
                    sog: 0.0,
                    age_s: 0.0,
                    class_b: false,
                    valid: true,
                };
            }
        }
        for _ in 0..MAX_PLOTS {
            let p = RadarPlot {
                range_m: rng.range(2.0, 200.0),
                bearing: rng.range(0.0, TAU - 1e-3),
                valid: true,
            };
            push(&mut f, p);
        }
        t.update(&f);
        assert!(t.len() <= TRACKER_CAPACITY);
        let mut ids = Vec::new();
        t.for_each_track(|v| {
            if v.mmsi >= 100 {
                ids.push(v.mmsi);
            }
        });
        ids.sort_unstable();
        assert_eq!(ids, [100, 101, 102], "tick {k}");
    }
    assert!(t.counters().plots > 0);
}

#[test]
fn bad_contacts_are_counted_and_dropped() {
    let mut t = tracker();
    let mut f = frame(0);
    f.scan = RadarScan {
        start: 0.0,
        width: TAU,
    };
    let bad_plots = [
        (f32::NAN, 1.0),
        (50.0, f32::INFINITY),
        (50.0, TAU),
        (50.0, -0.1),
        (200.5, 1.0),
        (-1.0, 1.0),
    ];
    for (k, &(r, b)) in bad_plots.iter().enumerate() {
        f.plots[k] = RadarPlot {
            range_m: r,
            bearing: b,
            valid: true,
        };
    }
    let good = AisReport {
        mmsi: 5,
        x: 10.0,
        y: 10.0,
        cog: 0.0,
        sog: 1.0,
        age_s: 1.0,
        class_b: false,
        valid: true,
    };
    let bad_ais = [
        AisReport { mmsi: 0, ..good },
        AisReport {
            x: f32::NAN,
            ..good
        },
        AisReport { sog: 40.0, ..good },
        AisReport { sog: -1.0, ..good },
        AisReport {
            age_s: 31.0,
            ..good
        },
        AisReport {
            age_s: -1.0,
            ..good
        },
        AisReport { y: 2.0e6, ..good },
        AisReport {
            cog: f32::INFINITY,
            ..good
        },
    ];
    f.ais = bad_ais;
    t.update(&f);
    let c = t.counters();
    assert_eq!(c.contacts_rejected, 14, "{c:?}");
    assert!(t.is_empty() && c.initiated == 0);
    // Invalid slots are not contacts at all.
    let mut g = frame(1);
    g.plots[0].range_m = f32::NAN;
    g.ais[0].x = f32::NAN;
    t.update(&g);
    assert_eq!(t.counters().contacts_rejected, 14);
}

#[test]
fn a_new_mission_or_a_gap_in_time_starts_from_an_empty_table() {
    let mut t = tracker();
    let mut f = frame(3);
    f.ais[0] = AisReport {
        mmsi: 5,
        x: 10.0,
        y: 60.0,
        sog: 1.0,
        valid: true,
        ..AisReport::default()
    };
    t.update(&f);
    assert_eq!(valid(&t).len(), 1);
    let mut g = frame(4);
    g.mission = 2;
    t.update(&g);
    assert!(t.is_empty(), "new mission");
    t.update(&f);
    // The clock going backwards, or a gap longer than max_gap_s.
    let mut g = frame(4);
    g.mission = 3;
    t.update(&g);
    assert!(t.is_empty(), "another mission");
    t.update(&f);
    assert_eq!(t.len(), 1);
    // Same mission, stamp 1 tick after 3: the clock went backwards.
    let back = frame(1);
    assert_eq!(back.mission, f.mission);
    t.update(&back);
    assert!(t.is_empty(), "clock went backwards");
    t.update(&f);
    assert_eq!(t.len(), 1);
    // A gap longer than max_gap_s.
    let mut late = frame(3 + 300);
    late.mission = f.mission;
    t.update(&late);
    assert!(t.is_empty(), "gap of 150 s");
}

#[test]
fn tracks_are_the_nearest_inside_radar_range_relative_to_the_moving_own_ship() {
    let mut t = tracker();
    let mut f = frame(0);
    // Own ship northbound at 2 m/s (body u), targets stationary.
    f.own.u = 2.0;
    for n in 0..8usize {
        f.ais[n] = AisReport {
            mmsi: 10 + n as u32,
            x: 0.0,
            y: 30.0 * (8 - n) as f32,
            sog: 0.0,
            valid: true,
            ..AisReport::default()
        };
    }
    t.update(&f);
    let mut g = frame(1);
    g.own.u = 2.0;
    for n in 0..3usize {
        g.ais[n] = AisReport {
            mmsi: 30 + n as u32,
            x: 500.0 + n as f32,
            y: 0.0,
            sog: 0.0,
            valid: true,
            ..AisReport::default()
        };
    }
    t.update(&g);
    let tr = valid(&t);
    // 30..180 m: those at 210 and 240 m are beyond radar range, as are those at 500 m.
    assert_eq!(tr.len(), 6, "{tr:?}");
    assert!(tr.windows(2).all(|w| w[0].dy <= w[1].dy));
    assert!((tr[0].dy - 30.0).abs() < 0.5, "{:?}", tr[0]);
    // A stationary target closes at the own ship's speed.
    assert!(
        tr.iter()
            .all(|x| (x.dvy + 2.0).abs() < 0.05 && x.dvx.abs() < 0.05)
    );
    assert!(tr.iter().all(|x| x.id > 0));
}

#[test]
fn the_same_frames_give_the_same_tracks_bit_for_bit() {
    let run = || {
        let mut t = tracker();
        let mut rng = Rng(6);
        let mut out = Vec::new();
        for k in 0..500u64 {
            let mut f = frame(k);
            f.scan = scan(k, 5);
            for _ in 0..(k % 6) {
                let p = RadarPlot {
                    range_m: rng.range(0.0, 200.0),
                    bearing: (f.scan.start + f.scan.width * rng.unit()).rem_euclid(TAU),
                    valid: true,
                };
                push(&mut f, p);
            }
            t.update(&f);
            for tr in tracks(&t) {
                out.extend([tr.dx, tr.dy, tr.dvx, tr.dvy, tr.pos_sigma_m].map(f32::to_bits));
            }
        }
        out
    };
    assert_eq!(run(), run());
}

#[test]
fn configurations_are_checked_field_by_field() {
    let ok = TrackerConfig::default();
    assert!(Tracker::new(ok).is_ok());
    let cases: [(TrackerConfig, &str); 5] = [
        (
            TrackerConfig {
                accel_sigma: f64::NAN,
                ..ok
            },
            "accel_sigma",
        ),
        (TrackerConfig { gate: -1.0, ..ok }, "gate"),
        (
            TrackerConfig {
                confirm_hits: 5,
                confirm_window: 4,
                ..ok
            },
            "confirm_hits",
        ),
        (TrackerConfig { coast_s: 0.0, ..ok }, "coast_s"),
        (
            TrackerConfig {
                max_gap_s: f64::INFINITY,
                ..ok
            },
            "max_gap_s",
        ),
    ];
    for (cfg, field) in cases {
        let e = Tracker::new(cfg).unwrap_err();
        assert!(e.contains(field), "{field}: {e}");
    }
}
