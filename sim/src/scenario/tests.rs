//! Tests of scenario files: the shipped examples load, a valid scenario reads back as
//! written, and a table of broken scenarios is each rejected with the expected message.

use super::*;

/// A valid scenario on a self-contained inline map: a 600 m square basin with a mole
/// north of the origin and a buoy to the south. Broken cases below are edits of it.
fn base() -> String {
    [HEAD, MAP_BLOCK, VESSELS].concat()
}

const HEAD: &str = r#"name = "basin test"
max_ticks = 600
disturbance = "moderate_waves"

"#;

const MAP_BLOCK: &str = r#"[map]
name = "basin"
origin = { lat_deg = 51.9, lon_deg = 4.1 }
[map.bounds]
points = [[-300, -300], [300, -300], [300, 300], [-300, 300]]
[[map.land]]
name = "mole"
points = [[-50, 0], [50, 0], [50, 20], [-50, 20]]
[[map.obstacles]]
name = "south buoy"
kind = "buoy"
circle = { x = 0, y = -150, radius = 1.0 }
"#;

const VESSELS: &str = r#"
[[usv]]
start = [0, -250]
heading_deg = 0
goal = [150, 200]

[[target]]
start = [200, -100]
speed = 1.5
course_deg = 270
behaviour = "colreg"
length_m = 4

[[target]]
start = [-200, 100]
speed = 1.0
waypoints = [[-100, 100], [100, 100]]
"#;

/// The example scenario files shipped in `sim/scenarios/`.
const EXAMPLES: [&str; 3] = [
    "la_head_on.toml",
    "singapore_crossing.toml",
    "rotterdam_overtake.toml",
];

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios")
}

#[test]
fn base_scenario_reads_back_as_written() {
    let s = from_toml_str(&base()).unwrap();
    assert_eq!(s.name, "basin test");
    assert_eq!(s.map.name(), "basin");
    assert_eq!(s.max_ticks, 600);
    assert_eq!(s.disturbance, DisturbanceConfig::moderate_waves());

    assert_eq!(s.usvs.len(), 1);
    let u = &s.usvs[0];
    assert_eq!(u.start, (0.0, -250.0));
    assert_eq!(u.goal, (150.0, 200.0));
    // Compass north is world +y.
    assert!((u.heading - core::f64::consts::FRAC_PI_2).abs() < 1e-12);

    assert_eq!(s.targets.len(), 2);
    let t = &s.targets[0];
    assert_eq!(t.start, (200.0, -100.0));
    assert_eq!(t.speed, 1.5);
    // Compass west is world pi.
    assert!((t.course.abs() - core::f64::consts::PI).abs() < 1e-12);
    assert_eq!(t.behaviour, Behaviour::Colreg);
    assert_eq!(t.radius, 2.0);
    assert!(t.waypoints.is_empty());

    // Defaults, and a course taken from the first waypoint (due east).
    let t = &s.targets[1];
    assert_eq!(t.behaviour, Behaviour::KeepCourse);
    assert_eq!(t.radius, 0.5 * DEFAULT_TARGET_LENGTH_M);
    assert_eq!(t.waypoints, vec![(-100.0, 100.0), (100.0, 100.0)]);
    assert!(t.course.abs() < 1e-12);
}

#[test]
fn defaults_when_optional_keys_are_absent() {
    let src = base()
        .replace("max_ticks = 600\n", "")
        .replace("disturbance = \"moderate_waves\"\n", "")
        .replace("heading_deg = 0\n", "");
    let s = from_toml_str(&src).unwrap();
    assert_eq!(s.max_ticks, DEFAULT_MAX_TICKS);
    assert_eq!(s.disturbance, DisturbanceConfig::calm());
    // Without a heading the USV points at its goal.
    let u = &s.usvs[0];
    let to_goal = (u.goal.1 - u.start.1).atan2(u.goal.0 - u.start.0);
    assert!((u.heading - to_goal).abs() < 1e-12);
}

#[test]
fn inline_disturbance_table() {
    let src = base().replace("disturbance = \"moderate_waves\"\n", "")
        + "\n[disturbance]\nwind_speed = 5.0\nwind_direction = 1.5\nwave_hs = 0.3\n";
    let s = from_toml_str(&src).unwrap();
    assert_eq!(
        s.disturbance,
        DisturbanceConfig {
            wind_speed: 5.0,
            wind_direction: 1.5,
            wave_hs: 0.3,
            ..DisturbanceConfig::calm()
        }
    );
}

#[test]
fn every_preset_name_is_a_preset() {
    for name in DISTURBANCE_PRESETS {
        assert!(DisturbanceConfig::preset(name).is_some(), "{name}");
        let src = base().replace("\"moderate_waves\"", &format!("{name:?}"));
        assert_eq!(
            from_toml_str(&src).unwrap().disturbance,
            DisturbanceConfig::preset(name).unwrap()
        );
    }
}

#[test]
fn compass_conversion_matches_the_protocol() {
    for deg in [
        0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 269.0, 359.0, -30.0, 720.0,
    ] {
        let ours = heading_from_compass_deg(deg);
        let theirs = portpilot_protocol::frame::heading_from_compass_deg(deg as f32) as f64;
        let diff = wrap_pi(ours - theirs).abs();
        assert!(diff < 1e-5, "{deg}: {ours} vs {theirs}");
        assert!(ours > -core::f64::consts::PI && ours <= core::f64::consts::PI);
    }
}

#[test]
fn shipped_examples_load() {
    for file in EXAMPLES {
        let path = scenarios_dir().join(file);
        let s = from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!s.usvs.is_empty(), "{file}");
        assert!(!s.targets.is_empty(), "{file}");
    }
}

/// The examples are meant to be flown straight: every USV's start-goal line and every
/// target's waypoint legs run in open water, so the encounters, not the map, are what
/// each one exercises.
#[test]
fn shipped_examples_have_open_straight_tracks() {
    use crate::map::Layers;
    for file in EXAMPLES {
        let s = from_file(&scenarios_dir().join(file)).unwrap();
        let mut legs = Vec::new();
        for (i, u) in s.usvs.iter().enumerate() {
            legs.push((format!("usv[{i}]"), u.start, u.goal));
        }
        for (i, t) in s.targets.iter().enumerate() {
            let mut from = t.start;
            for &w in &t.waypoints {
                legs.push((format!("target[{i}]"), from, w));
                from = w;
            }
        }
        for (who, a, b) in legs {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = dx.hypot(dy);
            let free = s.map.raycast(a.0, a.1, dx, dy, len, Layers::ALL);
            assert!(
                free >= len,
                "{file}: {who} {a:?} -> {b:?} blocked after {free:.1} m"
            );
        }
    }
}

#[test]
fn positions_are_checked_on_builtin_maps() {
    let src = std::fs::read_to_string(scenarios_dir().join("singapore_crossing.toml")).unwrap();
    for (from, to, want) in [
        (
            "start = [-350.0, 10.0]",
            "start = [-500.0, -200.0]",
            "usv[0].start (line {L}): (-500.0, -200.0) is not in navigable water of map `singapore`",
        ),
        (
            "goal = [-600.0, 70.0]",
            "goal = [50.0, 3000.0]",
            "usv[1].goal (line {L}): (50.0, 3000.0) is not in navigable water of map `singapore`",
        ),
        (
            "[0.0, 250.0]",
            "[-200.0, 250.0]",
            "target[0].waypoints[1] (line {L}): (-200.0, 250.0) is not in navigable water of map `singapore`",
        ),
    ] {
        assert!(src.contains(from), "{from}");
        let edited = src.replacen(from, to, 1);
        let want = want.replace("{L}", &line_of(&edited, to).to_string());
        let e = from_toml_str(&edited).unwrap_err();
        assert!(e.to_string().contains(&want), "got {e}\nwant {want}");
    }
}

#[test]
fn every_file_in_the_scenarios_directory_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= EXAMPLES.len());
}

#[test]
fn io_error_names_the_path() {
    let path = scenarios_dir().join("no_such_scenario.toml");
    let e = from_file(&path).unwrap_err();
    assert!(matches!(e, ScenarioError::Io { .. }));
    assert!(e.to_string().contains("no_such_scenario.toml"), "{e}");
}

#[test]
fn line_and_column_count_characters() {
    let l = Lines::new("a = 1\nbé = 2\n");
    assert_eq!(l.line_col(0), (1, 1));
    assert_eq!(l.line_col(6), (2, 1));
    // 'é' is two bytes: the '=' at byte 10 is the 4th character of line 2, and byte 8,
    // inside the 'é', counts as the 'é' itself.
    assert_eq!(l.line_col(10), (2, 4));
    assert_eq!(l.line_col(8), (2, 2));
    assert_eq!(l.line_col(100), (3, 1));
}

/// A broken scenario: `BASE` with the first `from` replaced by `to`, and a fragment the
/// error message must contain. `{L}` in the fragment stands for the line on which `to`
/// begins in the edited text.
struct Broken {
    what: &'static str,
    from: &'static str,
    to: &'static str,
    expect: &'static str,
}

const BROKEN: &[Broken] = &[
    Broken {
        what: "TOML syntax error",
        from: "max_ticks = 600",
        to: "max_ticks 600",
        expect: "line {L}, column 11: ",
    },
    Broken {
        what: "unknown top-level key",
        from: "max_ticks = 600",
        to: "colour = \"red\"",
        expect: "line {L}, column 1: unknown field `colour`, expected one of `name`, `map`",
    },
    Broken {
        what: "misspelt target key",
        from: "speed = 1.5",
        to: "sped = 1.5",
        expect: "line {L}, column 1: unknown field `sped`, expected one of `start`, `speed`",
    },
    Broken {
        what: "unknown key inside the inline map",
        from: "kind = \"buoy\"",
        to: "colour = \"red\"",
        expect: "line {L}, column 1: unknown field `colour`",
    },
    Broken {
        what: "misspelt USV key",
        from: "goal = [150, 200]",
        to: "gaol = [150, 200]",
        expect: "line {L}, column 1: unknown field `gaol`",
    },
    Broken {
        what: "wrong type for the map",
        from: MAP_BLOCK,
        to: "map = 3\n",
        expect: "line {L}, column 7: invalid type: integer `3`, expected a built-in map name or an inline [map] table",
    },
    Broken {
        what: "point with three coordinates",
        from: "start = [0, -250]",
        to: "start = [0, -250, 1]",
        expect: "line {L}, column 9: expected a point [x, y], found 3 numbers",
    },
    Broken {
        what: "unknown map",
        from: MAP_BLOCK,
        to: "map = \"atlantis\"\n",
        expect: "map `atlantis` is not a built-in map (known: los_angeles, singapore, rotterdam)",
    },
    Broken {
        what: "unknown behaviour",
        from: "behaviour = \"colreg\"",
        to: "behaviour = \"zigzag\"",
        expect: "line {L}, column 13: unknown variant `zigzag`, expected one of `keep_course`, `colreg`, `erratic`",
    },
    Broken {
        what: "self-intersecting inline polygon",
        from: "points = [[-50, 0], [50, 0], [50, 20], [-50, 20]]",
        to: "points = [[-50, 0], [50, 20], [50, 0], [-50, 20]]",
        expect: "[map] (line 10): land[0] \"mole\": polygon is self-intersecting",
    },
    Broken {
        what: "inline obstacle on land",
        from: "circle = { x = 0, y = -150, radius = 1.0 }",
        to: "circle = { x = 0, y = 10, radius = 1.0 }",
        expect: "[map] (line 13): obstacles[0] \"south buoy\": overlaps land[0] \"mole\"",
    },
    Broken {
        what: "inline map with a bad origin",
        from: "lat_deg = 51.9",
        to: "lat_deg = 151.9",
        expect: "[map] (line {L}): origin (151.9, 4.1)",
    },
    Broken {
        what: "USV on land",
        from: "start = [0, -250]",
        to: "start = [0, 10]",
        expect: "usv[0].start (line {L}): (0.0, 10.0) is not in navigable water of map `basin`",
    },
    Broken {
        what: "USV outside the map",
        from: "start = [0, -250]",
        to: "start = [50, 3000]",
        expect: "usv[0].start (line {L}): (50.0, 3000.0) is not in navigable water of map `basin`",
    },
    Broken {
        what: "USV start against the mole",
        from: "start = [0, -250]",
        to: "start = [0, -2]",
        expect: "usv[0].start (line {L}): (0.0, -2.0) is only 2.0 m from land",
    },
    Broken {
        what: "goal inside the buoy",
        from: "goal = [150, 200]",
        to: "goal = [0, -150]",
        expect: "usv[0].goal (line {L}): (0.0, -150.0) is not in navigable water",
    },
    Broken {
        what: "goal next to the start",
        from: "goal = [150, 200]",
        to: "goal = [5, -245]",
        expect: "usv[0].goal (line {L}): 7.1 m from the start, at least 20 m needed",
    },
    Broken {
        what: "non-finite coordinate",
        from: "start = [0, -250]",
        to: "start = [nan, -250]",
        expect: "usv[0].start (line {L}): not a finite number",
    },
    Broken {
        what: "non-finite heading",
        from: "heading_deg = 0",
        to: "heading_deg = inf",
        expect: "usv[0].heading_deg (line {L}): not a finite number",
    },
    Broken {
        what: "no USV",
        from: "[[usv]]\nstart = [0, -250]\nheading_deg = 0\ngoal = [150, 200]",
        to: "",
        expect: "no [[usv]]",
    },
    Broken {
        what: "too many waypoints",
        from: "waypoints = [[-100, 100], [100, 100]]",
        to: "waypoints = [[-100, 100], [-90, 100], [-80, 100], [-70, 100], [-60, 100], [60, 100], [70, 100], [80, 100], [90, 100]]",
        expect: "target[1].waypoints (line {L}): 9 waypoints, at most 8",
    },
    Broken {
        what: "waypoint on land",
        from: "waypoints = [[-100, 100], [100, 100]]",
        to: "waypoints = [[-100, 100], [0, 10]]",
        expect: "target[1].waypoints[1] (line {L}): (0.0, 10.0) is not in navigable water of map `basin`",
    },
    Broken {
        what: "target without course or waypoints",
        from: "waypoints = [[-100, 100], [100, 100]]",
        to: "",
        expect: "target[1] (line 31): needs `course_deg` or at least one of `waypoints`",
    },
    Broken {
        what: "target too fast",
        from: "speed = 1.5",
        to: "speed = 6",
        expect: "target[0].speed (line {L}): 6 is not in (0, 5] m/s",
    },
    Broken {
        what: "target standing still",
        from: "speed = 1.5",
        to: "speed = 0",
        expect: "target[0].speed (line {L}): 0 is not in (0, 5] m/s",
    },
    Broken {
        what: "target of zero length",
        from: "length_m = 4",
        to: "length_m = 0",
        expect: "target[0].length_m (line {L}): 0 is not in (0, 100] m",
    },
    Broken {
        what: "target starting next to the USV",
        from: "start = [200, -100]",
        to: "start = [6, -243]",
        expect: "target[0].start (line {L}): 9.2 m from usv[0]'s start, at least 10 m needed",
    },
    Broken {
        what: "two targets starting together",
        from: "start = [-200, 100]",
        to: "start = [197, -100]",
        expect: "target[1].start (line {L}): 3.0 m from target[0]'s start, at least 10 m needed",
    },
    Broken {
        what: "zero max_ticks",
        from: "max_ticks = 600",
        to: "max_ticks = 0",
        expect: "max_ticks (line {L}): 0 is not in 1..=100000",
    },
    Broken {
        what: "huge max_ticks",
        from: "max_ticks = 600",
        to: "max_ticks = 100001",
        expect: "max_ticks (line {L}): 100001 is not in 1..=100000",
    },
    Broken {
        what: "empty name",
        from: "name = \"basin test\"",
        to: "name = \"  \"",
        expect: "name (line {L}): must not be empty",
    },
    Broken {
        what: "unknown disturbance preset",
        from: "disturbance = \"moderate_waves\"",
        to: "disturbance = \"typhoon\"",
        expect: "line {L}: disturbance `typhoon` is not a preset (known: calm, moderate_waves, wind_and_waves)",
    },
    Broken {
        what: "invalid inline disturbance",
        from: "disturbance = \"moderate_waves\"",
        to: "disturbance = { wave_hs = 0.3, wave_tp = -1 }",
        expect: "disturbance.wave_tp (line {L}): non-finite or out of range",
    },
    Broken {
        what: "unknown inline disturbance key",
        from: "disturbance = \"moderate_waves\"",
        to: "disturbance = { wave_height = 0.3 }",
        expect: "line {L}, column 17: unknown field `wave_height`",
    },
];

/// 1-based line on which `needle` first begins in `src`.
fn line_of(src: &str, needle: &str) -> usize {
    let at = src.find(needle).unwrap_or(0);
    src[..at].matches('\n').count() + 1
}

#[test]
fn broken_scenarios_are_rejected_with_their_line_and_field() {
    let mut failures = Vec::new();
    for case in BROKEN {
        let base = base();
        assert!(
            base.contains(case.from),
            "{}: `from` not in the base",
            case.what
        );
        let src = base.replacen(case.from, case.to, 1);
        let expect = case
            .expect
            .replace("{L}", &line_of(&src, case.to).to_string());
        match from_toml_str(&src) {
            Ok(_) => failures.push(format!("{}: accepted", case.what)),
            Err(e) if !e.to_string().contains(&expect) => {
                failures.push(format!("{}:\n  got  {e}\n  want {expect}", case.what));
            }
            Err(_) => {}
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn missing_key_names_the_table_line() {
    let src = base().replace("goal = [150, 200]\n", "");
    let e = from_toml_str(&src).unwrap_err();
    let want = format!(
        "line {}, column 1: missing field `goal`",
        line_of(&src, "[[usv]]")
    );
    assert!(e.to_string().contains(&want), "{e}");
}

#[test]
fn too_many_vessels() {
    let mut src = base();
    for k in 0..crate::MAX_VESSELS {
        let x = -280.0 + 14.0 * (k % 40) as f64;
        let y = -280.0 + 14.0 * (k / 40) as f64;
        src += &format!("\n[[target]]\nstart = [{x}, {y}]\nspeed = 1\ncourse_deg = 0\n");
    }
    let e = from_toml_str(&src).unwrap_err();
    let ScenarioError::TooManyVessels { count, max } = e else {
        panic!("{e}")
    };
    assert_eq!((count, max), (crate::MAX_VESSELS + 3, crate::MAX_VESSELS));
}

/// Issue 19, item 4: inline bounds of +-1e7 m made the grid allocate about 1e11 cells
/// and abort the process. The map is refused with the element and the accepted range;
/// a map inside the frames' envelope but too large for the grid is refused too.
#[test]
fn an_oversized_inline_map_is_refused_instead_of_aborting() {
    let huge = base().replace(
        "points = [[-300, -300], [300, -300], [300, 300], [-300, 300]]",
        "points = [[-1e7, -1e7], [1e7, -1e7], [1e7, 1e7], [-1e7, 1e7]]",
    );
    let e = from_toml_str(&huge).unwrap_err().to_string();
    assert!(
        e.contains("bounds: coordinate or size -10000000 m is outside the accepted range [-100000, 100000] m"),
        "{e}"
    );
    let wide = base().replace(
        "points = [[-300, -300], [300, -300], [300, 300], [-300, 300]]",
        "points = [[-99000, -99000], [99000, -99000], [99000, 99000], [-99000, 99000]]",
    );
    let e = from_toml_str(&wide).unwrap_err().to_string();
    assert!(
        e.contains("grid cells, more than the 2097152 accepted"),
        "{e}"
    );
    let row = base().replace(
        "circle = { x = 0, y = -150, radius = 1.0 }",
        "row = { from = [-100, -150], to = [100, -150], count = 4000000000, radius = 0.01 }",
    );
    let e = from_toml_str(&row).unwrap_err().to_string();
    assert!(
        e.contains("count 4000000000 is outside the accepted range [1, 10000]"),
        "{e}"
    );
}

#[test]
fn multi_vessel_suite_holds_real_simultaneous_conflicts_from_different_sectors() {
    use crate::scenario::{MULTI_VESSEL_SUITE, builtin};
    // The files on disk are the built-in ones.
    for (name, src) in MULTI_VESSEL_SUITE {
        let file = scenarios_dir()
            .join("multi")
            .join(format!("{}.toml", name.replace('-', "_")));
        assert_eq!(std::fs::read_to_string(&file).unwrap(), src, "{name}");
    }
    assert!(builtin("no-such-scenario").is_none());
    let (mut twos, mut threes) = (0, 0);
    for (name, _) in MULTI_VESSEL_SUITE {
        let s = builtin(name).unwrap().unwrap();
        assert_eq!(s.usvs.len(), 1, "{name}");
        let u = &s.usvs[0];
        // The USV's straight run at its 2 m/s cruise.
        let course = (u.goal.1 - u.start.1).atan2(u.goal.0 - u.start.0);
        let (ux, uy) = (2.0 * course.cos(), 2.0 * course.sin());
        let mut bearings = Vec::new();
        for (k, t) in s.targets.iter().enumerate() {
            let (tx, ty) = (t.speed * t.course.cos(), t.speed * t.course.sin());
            let (dx, dy) = (t.start.0 - u.start.0, t.start.1 - u.start.1);
            let (rvx, rvy) = (tx - ux, ty - uy);
            let tcpa = -(dx * rvx + dy * rvy) / (rvx * rvx + rvy * rvy);
            let dcpa = (dx + rvx * tcpa).hypot(dy + rvy * tcpa);
            assert!(dcpa < 10.0, "{name} target {k}: DCPA {dcpa:.1} m");
            assert!(
                (100.0..=150.0).contains(&tcpa),
                "{name} target {k}: TCPA {tcpa:.0} s"
            );
            // Relative bearing (clockwise from the bow) a minute before the conflict.
            let t60 = tcpa - 60.0;
            let (px, py) = (dx + rvx * t60, dy + rvy * t60);
            let b = (course - py.atan2(px)).rem_euclid(std::f64::consts::TAU);
            bearings.push((b.to_degrees(), tcpa));
        }
        // Simultaneous: every closest approach within 30 s of the others; and each target
        // from its own sector: relative bearings at least 30 deg apart.
        for (i, a) in bearings.iter().enumerate() {
            for b in bearings.iter().skip(i + 1) {
                assert!((a.1 - b.1).abs() <= 30.0, "{name}: {bearings:?}");
                let d = (a.0 - b.0).abs();
                assert!(d.min(360.0 - d) >= 30.0, "{name}: {bearings:?}");
            }
        }
        match s.targets.len() {
            2 => twos += 1,
            3 => threes += 1,
            n => panic!("{name}: {n} targets"),
        }
    }
    assert!(twos >= 3 && threes >= 3);
}
