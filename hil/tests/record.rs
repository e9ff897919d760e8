//! MCAP recording of real simulator runs: channels, schemas, counts and byte-identical
//! raw payloads after a round trip; Foxglove JSON messages with their required fields;
//! recovery of files cut short at many offsets and of a recorder that never finished;
//! and the independent PyPI `mcap` reader (`read_mcap.py`), when it is installed.

use portpilot_hil::record::{
    LogLevel, RecordOptions, RecordSummary, Recorder, Recording, RecordingInfo, WIRE_ENCODING,
    WIRE_SCHEMA_ENCODING, read_recording, read_recording_all, read_recording_from, world_snapshots,
};
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, Mission, Mode, Reasons, SensorFrame, Status, WireMessage};
use portpilot_sim::map::{self, Circle};
use portpilot_sim::render::goal_seeking;
use portpilot_sim::stage;
use portpilot_sim::vessel::Demand;
use portpilot_sim::world::{World, WorldConfig};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// One raw message as sent: (topic, log time, wire bytes).
type Sent = (String, u64, Vec<u8>);

fn tmp(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}.mcap", std::process::id()))
}

/// What a recorded run sent, for comparison with what is read back.
struct Run {
    sent: Vec<Sent>,
    /// Location fixes expected per topic.
    fixes: BTreeMap<String, u64>,
    /// Sensor frames deliberately corrupted (recorded raw, no radar scan).
    corrupted: BTreeMap<u32, u64>,
    summary: Option<RecordSummary>,
    ticks: u32,
}

/// The command mode scripted for vessel 0 at a tick: a shield override, a failsafe and
/// the returns to autonomous, so the log has transitions to show.
fn scripted_mode(vessel: usize, tick: u32) -> (Mode, Reasons) {
    match (vessel, tick) {
        (0, 10..=14) => (Mode::ShieldOverride, Reasons::SHIELD_VESSEL),
        (0, 15..=16) => (
            Mode::ShieldOverride,
            Reasons::SHIELD_VESSEL.with(Reasons::SHIELD_LAND),
        ),
        (0, 30..=33) => (Mode::Failsafe, Reasons::STALE_SENSORS),
        _ => (Mode::Autonomous, Reasons::NONE),
    }
}

/// Runs `ticks` decision ticks of a builtin stage and records them. With `crash_after`
/// the recorder is leaked after that tick, unflushed, as a killed process leaves it.
fn record_run(
    path: &Path,
    stage_name: &str,
    ticks: u32,
    opts: RecordOptions,
    crash_after: Option<u32>,
) -> Run {
    let st = stage::by_name(stage_name).expect("builtin stage");
    let map = Arc::new(map::builtin(&st.map).expect("builtin map"));
    let cfg = WorldConfig::default();
    let mut w = World::new(st, Arc::clone(&map), cfg.clone(), 7);
    let vessels: Vec<u32> = (0..w.usvs.len() as u32).collect();
    let targets: Vec<u32> = (0..w.targets.len() as u32).collect();
    let buoys: Vec<Circle> = w
        .buoys
        .iter()
        .map(|b| Circle {
            x: b.x,
            y: b.y,
            radius: b.r,
        })
        .collect();
    let run_meta = [("stage", stage_name), ("seed", "7")];
    let mut info = RecordingInfo::new(&map, &vessels);
    info.targets = &targets;
    info.buoys = &buoys;
    info.domain = cfg.domain;
    info.run = &run_meta;
    let mut rec = Recorder::create_with(path, &info, opts).expect("create recording");

    let mut run = Run {
        sent: Vec::new(),
        fixes: BTreeMap::new(),
        corrupted: BTreeMap::new(),
        summary: None,
        ticks: 0,
    };
    let mut frame = SensorFrame::default();
    let mut buf = [0u8; 1024];
    let mut snaps = Vec::new();
    let mut demands = vec![
        Demand {
            yaw_rate: 0.0,
            surge: 0.0
        };
        w.usvs.len()
    ];
    let mut t = 0;
    // Each vessel's orders before its first frame, as the simulator node gives them.
    for (i, u) in w.usvs.iter().enumerate() {
        let v = i as u32;
        let m = u.route.mission(v, 1, 1);
        let n = m.encode(&mut buf).expect("encode mission");
        rec.record_mission(v, 0, &buf[..n]).expect("record mission");
        run.sent
            .push((keys::key(v, Topic::Mission), 0, buf[..n].to_vec()));
    }
    for tick in 0..ticks {
        t = u64::from(tick) * 500_000_000;
        for (i, demand) in demands.iter_mut().enumerate() {
            if !w.usvs[i].active {
                continue;
            }
            let v = i as u32;
            w.sense(i, &mut frame);
            let n = frame.encode(&mut buf).expect("encode frame");
            if tick == 5 && i == 0 {
                // A frame corrupted in flight: recorded as received.
                buf[40] ^= 0x10;
                *run.corrupted.entry(v).or_default() += 1;
            }
            rec.record_sensor(v, t, &buf[..n]).expect("record sensor");
            run.sent
                .push((keys::key(v, Topic::Sensors), t, buf[..n].to_vec()));

            let d = goal_seeking(&w.usvs[i], cfg.cruise_speed);
            *demand = d;
            let (mode, reasons) = scripted_mode(i, tick);
            let cmd = Command {
                vessel_id: v,
                seq: u64::from(tick) + 1,
                stamp_ns: t + 1_000_000,
                sensor_seq: frame.seq,
                yaw_rate: d.yaw_rate as f32,
                surge_speed: d.surge as f32,
                mode,
                reasons,
            };
            let n = cmd.encode(&mut buf).expect("encode command");
            rec.record_command(v, t, &buf[..n]).expect("record command");
            run.sent
                .push((keys::key(v, Topic::Cmd), t, buf[..n].to_vec()));

            if tick % 2 == 0 {
                let status = Status {
                    vessel_id: v,
                    seq: u64::from(tick / 2) + 1,
                    stamp_ns: t + 2_000_000,
                    mode,
                    ticks: u64::from(tick) + 1,
                    frames_ok: u64::from(tick) + 1,
                    last_tick_ns: 12_000,
                    max_tick_ns: 30_000,
                    ..Status::default()
                };
                let n = status.encode(&mut buf).expect("encode status");
                rec.record_status(v, t, &buf[..n]).expect("record status");
                run.sent
                    .push((keys::key(v, Topic::Status), t, buf[..n].to_vec()));
            }
        }
        world_snapshots(&w, &mut snaps);
        for s in &snaps {
            let topic = match s.kind {
                portpilot_hil::record::VesselKind::Usv => format!("/vessel_{}/fix", s.id),
                portpilot_hil::record::VesselKind::Target => format!("/target_{}/fix", s.id),
            };
            *run.fixes.entry(topic).or_default() += 1;
        }
        rec.record_scene(t, &snaps).expect("record scene");
        run.ticks = tick + 1;
        if crash_after == Some(tick) {
            std::mem::forget(rec);
            return run;
        }
        w.step(&demands);
        if w.episode_over() {
            break;
        }
    }
    rec.record_event(t, LogLevel::Info, "harness", "run \"ended\"")
        .expect("record event");
    run.summary = Some(rec.finish().expect("finish"));
    run
}

fn small_chunks() -> RecordOptions {
    RecordOptions {
        chunk_bytes: 16 * 1024,
        ..RecordOptions::default()
    }
}

fn wire(rec: &Recording) -> Vec<Sent> {
    rec.wire_messages()
        .map(|(t, l, b)| (t.to_string(), l, b.to_vec()))
        .collect()
}

fn expected_schema(topic: &str) -> (&'static str, &'static str, &'static str) {
    // (schema name, schema encoding, message encoding)
    if topic.ends_with("/sensors") {
        ("portpilot.SensorFrame", WIRE_SCHEMA_ENCODING, WIRE_ENCODING)
    } else if topic.ends_with("/cmd") {
        ("portpilot.Command", WIRE_SCHEMA_ENCODING, WIRE_ENCODING)
    } else if topic.ends_with("/status") {
        ("portpilot.Status", WIRE_SCHEMA_ENCODING, WIRE_ENCODING)
    } else if topic.ends_with("/mission") {
        ("portpilot.Mission", WIRE_SCHEMA_ENCODING, WIRE_ENCODING)
    } else if topic.starts_with("/scene/") {
        ("foxglove.SceneUpdate", "jsonschema", "json")
    } else if topic == "/tf" {
        ("foxglove.FrameTransform", "jsonschema", "json")
    } else if topic.ends_with("/fix") {
        ("foxglove.LocationFix", "jsonschema", "json")
    } else if topic.ends_with("/radar") {
        ("foxglove.LaserScan", "jsonschema", "json")
    } else if topic == "/log" {
        ("foxglove.Log", "jsonschema", "json")
    } else {
        panic!("unexpected topic {topic}")
    }
}

#[test]
fn a_sim_run_round_trips_channels_schemas_counts_and_bytes() {
    let path = tmp("round-trip");
    let run = record_run(&path, "2b", 120, small_chunks(), None);
    let summary = run.summary.as_ref().expect("finished");
    let rec = read_recording_all(&path).expect("read back");
    assert!(rec.is_complete(), "{:?}", rec.end);
    assert_eq!(rec.orphans, 0);
    assert!(summary.chunks > 3, "several chunks: {}", summary.chunks);
    assert_eq!(summary.bytes, std::fs::metadata(&path).expect("stat").len());

    // Channel list: 6 per USV, 1 per target, 5 shared; every one with its schema.
    let (usvs, targets) = (2u32, 4u32);
    let mut want: Vec<String> = Vec::new();
    for v in 0..usvs {
        for t in [Topic::Sensors, Topic::Cmd, Topic::Status, Topic::Mission] {
            want.push(keys::key(v, t));
        }
        want.push(format!("/vessel_{v}/radar"));
        want.push(format!("/vessel_{v}/fix"));
    }
    for j in 0..targets {
        want.push(format!("/target_{j}/fix"));
    }
    for t in [
        "/scene/map",
        "/scene/vessels",
        "/scene/tracks",
        "/tf",
        "/log",
    ] {
        want.push(t.to_string());
    }
    let mut got: Vec<String> = rec.channels.iter().map(|c| c.topic.clone()).collect();
    want.sort();
    got.sort();
    assert_eq!(got, want);
    for c in &rec.channels {
        let (name, senc, menc) = expected_schema(&c.topic);
        assert_eq!(c.schema_name, name, "{}", c.topic);
        assert_eq!(c.schema_encoding, senc, "{}", c.topic);
        assert_eq!(c.message_encoding, menc, "{}", c.topic);
        if c.is_wire() {
            let text = std::str::from_utf8(&c.schema_data).expect("layout text");
            let hash = match name {
                "portpilot.SensorFrame" => SensorFrame::SCHEMA_HASH,
                "portpilot.Command" => Command::SCHEMA_HASH,
                "portpilot.Mission" => Mission::SCHEMA_HASH,
                _ => Status::SCHEMA_HASH,
            };
            assert!(
                text.contains(&format!("schema_hash: 0x{hash:08x}")),
                "{text}"
            );
            assert!(
                text.contains(&format!(
                    "wire_version: {}",
                    portpilot_protocol::wire::VERSION
                )),
                "{text}"
            );
            assert_eq!(c.metadata["schema_hash"], format!("0x{hash:08x}"));
        } else {
            let schema: Value = serde_json::from_slice(&c.schema_data).expect("JSON schema");
            assert_eq!(schema["title"], name);
        }
    }

    // Counts: the writer's, the reader's and the run's agree.
    for (topic, n) in &summary.channels {
        assert_eq!(rec.count(topic), *n, "{topic}");
    }
    assert_eq!(summary.messages, rec.total());
    for v in 0..usvs {
        let sent = |t: Topic| run.sent.iter().filter(|m| m.0 == keys::key(v, t)).count() as u64;
        assert_eq!(
            rec.count(&keys::key(v, Topic::Sensors)),
            sent(Topic::Sensors)
        );
        assert_eq!(rec.count(&keys::key(v, Topic::Cmd)), sent(Topic::Cmd));
        assert_eq!(rec.count(&keys::key(v, Topic::Status)), sent(Topic::Status));
        assert_eq!(
            rec.count(&keys::key(v, Topic::Mission)),
            sent(Topic::Mission)
        );
        assert_eq!(sent(Topic::Mission), 1);
        let bad = run.corrupted.get(&v).copied().unwrap_or(0);
        assert_eq!(
            rec.count(&format!("/vessel_{v}/radar")),
            sent(Topic::Sensors) - bad
        );
    }
    for (topic, n) in &run.fixes {
        assert_eq!(rec.count(topic), *n, "{topic}");
    }
    let tf: u64 = run.fixes.values().sum();
    assert_eq!(rec.count("/tf"), tf);
    assert_eq!(rec.count("/scene/tracks"), u64::from(run.ticks).div_ceil(4));

    // Raw payloads: byte-identical, in order, with their log times.
    assert_eq!(wire(&rec), run.sent);
    // Publish time of a raw message is its wire header's stamp.
    for m in &rec.messages {
        if rec.channels[m.channel].is_wire() {
            let h = portpilot_protocol::wire::peek_header(&m.data).expect("header");
            assert_eq!(m.publish_time, h.stamp_ns);
        }
    }
    let meta = rec.metadata("portpilot.run").expect("run metadata");
    assert_eq!(meta["stage"], "2b");
    let map_name = map::builtin("singapore").expect("map").name().to_string();
    assert_eq!(meta["map"], map_name);
    assert_eq!(meta["vessels"], "0,1");

    // The raw-only reader keeps the same wire messages and counts everything.
    let raw = read_recording(&path).expect("read raw");
    assert_eq!(wire(&raw), run.sent);
    assert_eq!(raw.total(), rec.total());
    assert!(
        raw.messages
            .iter()
            .all(|m| raw.channels[m.channel].is_wire())
    );
    let _ = std::fs::remove_file(&path);
}

fn time_ns(v: &Value) -> u64 {
    let sec = v["sec"].as_u64().expect("sec");
    let nsec = v["nsec"].as_u64().expect("nsec");
    assert!(nsec < 1_000_000_000);
    sec * 1_000_000_000 + nsec
}

fn check_pose(p: &Value) {
    for k in ["x", "y", "z"] {
        assert!(p["position"][k].is_number(), "{p}");
    }
    let q = &p["orientation"];
    let n: f64 = ["x", "y", "z", "w"]
        .iter()
        .map(|k| q[k].as_f64().expect("quaternion component").powi(2))
        .sum();
    assert!((n - 1.0).abs() < 1e-4, "{p}");
}

fn check_color(c: &Value) {
    for k in ["r", "g", "b", "a"] {
        let x = c[k].as_f64().expect("colour component");
        assert!((0.0..=1.0).contains(&x), "{c}");
    }
}

fn check_entity(e: &Value, log_time: u64) {
    assert_eq!(time_ns(&e["timestamp"]), log_time);
    assert!(e["frame_id"].is_string() && e["id"].is_string(), "{e}");
    assert!(e["lifetime"]["sec"].is_i64() && e["frame_locked"].is_boolean());
    assert!(e["metadata"].is_array());
    for k in [
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ] {
        assert!(e[k].is_array(), "{k} missing in {e}");
    }
    for l in e["lines"].as_array().into_iter().flatten() {
        assert!(matches!(l["type"].as_u64(), Some(0..=2)));
        check_pose(&l["pose"]);
        check_color(&l["color"]);
        assert!(l["thickness"].is_number() && l["scale_invariant"].is_boolean());
        assert!(l["colors"].is_array() && l["indices"].is_array());
        let pts = l["points"].as_array().expect("points");
        assert!(pts.len() >= 2);
        assert!(
            pts.iter()
                .all(|p| p["x"].is_number() && p["y"].is_number() && p["z"].is_number())
        );
    }
    for t in e["triangles"].as_array().into_iter().flatten() {
        check_pose(&t["pose"]);
        check_color(&t["color"]);
        let n = t["points"].as_array().expect("points").len() as u64;
        let idx = t["indices"].as_array().expect("indices");
        assert!(!idx.is_empty() && idx.len() % 3 == 0);
        assert!(idx.iter().all(|i| i.as_u64().is_some_and(|i| i < n)));
    }
    for c in e["cubes"].as_array().into_iter().flatten() {
        check_pose(&c["pose"]);
        check_color(&c["color"]);
        assert!(c["size"]["x"].is_number());
    }
    for c in e["cylinders"].as_array().into_iter().flatten() {
        check_pose(&c["pose"]);
        assert!(c["bottom_scale"].is_number() && c["top_scale"].is_number());
    }
    for t in e["texts"].as_array().into_iter().flatten() {
        check_pose(&t["pose"]);
        assert!(t["text"].is_string() && t["billboard"].is_boolean() && t["font_size"].is_number());
    }
}

#[test]
fn foxglove_messages_are_json_with_their_required_fields() {
    let path = tmp("foxglove");
    let _run = record_run(&path, "2b", 80, RecordOptions::default(), None);
    let rec = read_recording_all(&path).expect("read back");
    let origin = map::builtin("singapore").expect("map").origin();
    let mut levels = Vec::new();
    let mut land_triangles = 0;
    let mut domains = 0;
    let mut routes = 0;
    for m in &rec.messages {
        let c = &rec.channels[m.channel];
        if c.is_wire() {
            continue;
        }
        let v: Value = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{}: {e}: {}", c.topic, String::from_utf8_lossy(&m.data)));
        match c.schema_name.as_str() {
            "foxglove.SceneUpdate" => {
                assert!(v["deletions"].is_array());
                let ents = v["entities"].as_array().expect("entities");
                assert!(!ents.is_empty());
                for e in ents {
                    check_entity(e, m.log_time);
                    if c.topic == "/scene/map" {
                        land_triangles += e["triangles"].as_array().map_or(0, Vec::len);
                    }
                    if c.topic == "/scene/vessels" && e["frame_locked"] == true {
                        domains += e["lines"].as_array().map_or(0, Vec::len);
                    }
                    // A USV's track carries its route ahead, which ends at its goal.
                    if c.topic == "/scene/tracks"
                        && e["id"]
                            .as_str()
                            .is_some_and(|id| id.starts_with("track/vessel_"))
                        && let (Some(lines), Some(goal)) = (
                            e["lines"].as_array(),
                            e["spheres"][0]["pose"]["position"].as_object(),
                        )
                        && let Some(end) = lines
                            .last()
                            .and_then(|l| l["points"].as_array())
                            .and_then(|p| p.last())
                    {
                        let d = (end["x"].as_f64().unwrap() - goal["x"].as_f64().unwrap())
                            .hypot(end["y"].as_f64().unwrap() - goal["y"].as_f64().unwrap());
                        assert!(d < 0.1, "the route ends {d} m from the goal");
                        routes += 1;
                    }
                }
            }
            "foxglove.FrameTransform" => {
                assert_eq!(time_ns(&v["timestamp"]), m.log_time);
                assert_eq!(v["parent_frame_id"], "world");
                let child = v["child_frame_id"].as_str().expect("child");
                assert!(child.starts_with("vessel_") || child.starts_with("target_"));
                check_pose(&serde_json::json!({
                    "position": v["translation"], "orientation": v["rotation"]
                }));
            }
            "foxglove.LocationFix" => {
                assert_eq!(time_ns(&v["timestamp"]), m.log_time);
                assert!(v["frame_id"].is_string());
                let lat = v["latitude"].as_f64().expect("lat");
                let lon = v["longitude"].as_f64().expect("lon");
                assert!((lat - origin.lat_deg).abs() < 0.1 && (lon - origin.lon_deg).abs() < 0.1);
                assert!(v["altitude"].is_number());
                assert_eq!(v["position_covariance"].as_array().map(Vec::len), Some(9));
                assert!(v["position_covariance_type"].is_u64());
            }
            "foxglove.LaserScan" => {
                assert_eq!(time_ns(&v["timestamp"]), m.log_time);
                assert!(
                    v["frame_id"]
                        .as_str()
                        .expect("frame")
                        .starts_with("vessel_")
                );
                check_pose(&v["pose"]);
                assert!(v["start_angle"].is_number() && v["end_angle"].is_number());
                let ranges = v["ranges"].as_array().expect("ranges");
                assert_eq!(ranges.len(), portpilot_protocol::RADAR_SECTORS);
                assert!(
                    ranges
                        .iter()
                        .all(|r| r.as_f64().is_some_and(|r| (0.0..=200.0).contains(&r)))
                );
                assert_eq!(
                    v["intensities"].as_array().map(Vec::len),
                    Some(ranges.len())
                );
            }
            "foxglove.Log" => {
                assert_eq!(time_ns(&v["timestamp"]), m.log_time);
                let level = v["level"].as_u64().expect("level");
                assert!((1..=5).contains(&level));
                assert!(v["message"].is_string() && v["name"].is_string());
                assert!(v["file"].is_string() && v["line"].is_u64());
                levels.push((level, v["message"].as_str().unwrap_or("").to_string()));
            }
            other => panic!("unexpected schema {other}"),
        }
    }
    assert!(land_triangles > 0, "land is filled");
    assert!(domains >= 2, "each USV has its ship-domain outline");
    assert!(
        routes >= 2,
        "each USV track draws its route ahead ({routes})"
    );
    // Shield override (warning), its change of reasons, failsafe (error), returns to
    // autonomous (info), and the harness's own event.
    let msgs: Vec<&str> = levels.iter().map(|(_, s)| s.as_str()).collect();
    assert_eq!(
        levels.iter().filter(|(l, _)| *l == 3).count(),
        2,
        "{msgs:?}"
    );
    assert_eq!(
        levels.iter().filter(|(l, _)| *l == 4).count(),
        1,
        "{msgs:?}"
    );
    assert!(
        msgs.iter()
            .any(|s| s.contains("shield override: shield_vessel")),
        "{msgs:?}"
    );
    assert!(
        msgs.iter().any(|s| s.contains("failsafe: stale_sensors")),
        "{msgs:?}"
    );
    assert_eq!(
        msgs.iter()
            .filter(|s| s.contains("back to autonomous"))
            .count(),
        2
    );
    assert!(msgs.contains(&"run \"ended\""), "{msgs:?}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_file_cut_anywhere_yields_a_prefix_that_grows_with_the_cut() {
    let path = tmp("truncate");
    let opts = small_chunks();
    let chunk = opts.chunk_bytes;
    let run = record_run(&path, "2b", 120, opts, None);
    let bytes = std::fs::read(&path).expect("read file");
    let full = read_recording_from(&bytes[..], true).expect("full");
    assert!(full.is_complete());
    let largest = full
        .messages
        .iter()
        .map(|m| m.data.len())
        .max()
        .unwrap_or(0);

    // The first chunk holds only the schemas and channels.
    let definitions: usize = full
        .channels
        .iter()
        .map(|c| c.schema_data.len() + 256)
        .sum();
    let step = 1024;
    let mut cuts: Vec<usize> = (0..bytes.len()).step_by(step).collect();
    cuts.extend([1, 7, 8, 9, bytes.len() - 1, bytes.len()]);
    cuts.sort_unstable();
    cuts.dedup();
    let (mut last_count, mut last_growth) = (0u64, 0usize);
    let mut allowance = definitions;
    let mut partial = 0;
    for &cut in &cuts {
        let rec = read_recording_from(&bytes[..cut], true)
            .unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let raw = wire(&rec);
        assert!(raw.len() <= run.sent.len());
        assert_eq!(raw[..], run.sent[..raw.len()], "cut at {cut}: not a prefix");
        let n = rec.total();
        assert!(n >= last_count, "cut at {cut}: {n} < {last_count}");
        if n > last_count {
            // Never more than about one chunk of the file without recoverable messages.
            assert!(
                cut - last_growth <= allowance + chunk + largest + 8 * 1024 + step,
                "cut at {cut}: {} bytes since the last recovered chunk",
                cut - last_growth
            );
            last_growth = cut;
            allowance = 0;
        }
        last_count = n;
        if cut < bytes.len() {
            assert!(!rec.is_complete(), "cut at {cut} read as complete");
            if n > 0 && n < full.total() {
                partial += 1;
            }
        } else {
            assert!(rec.is_complete());
            assert_eq!(n, full.total());
        }
    }
    assert!(partial > 20, "only {partial} cuts recovered a partial run");
    // Not MCAP at all is an error, not an empty recording.
    assert!(read_recording_from(&b"PPLT not an mcap file"[..], true).is_err());
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_recorder_that_never_finishes_leaves_its_complete_chunks() {
    let path = tmp("crash");
    let opts = small_chunks();
    let chunk = opts.chunk_bytes as u64;
    let run = record_run(&path, "2b", 200, opts, Some(60));
    assert!(run.summary.is_none());
    let rec = read_recording(&path).expect("read crashed file");
    assert!(!rec.is_complete());
    let raw = wire(&rec);
    assert!(!raw.is_empty());
    assert_eq!(raw[..], run.sent[..raw.len()]);
    // What is lost fits in the chunk in progress.
    let lost: u64 = run.sent[raw.len()..].iter().map(|m| m.2.len() as u64).sum();
    assert!(lost <= chunk, "lost {lost} raw bytes");
    let _ = std::fs::remove_file(&path);
}

/// Whether the environment forces the interoperability check `var` on
/// (`PORTPILOT_REQUIRE_INTEROP` forces every one).
fn required(var: &str) -> bool {
    [var, "PORTPILOT_REQUIRE_INTEROP"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty() && x != "0"))
}

/// An interoperability check that cannot run: a failure when `var` forces it on, else a
/// `SKIPPED` line written straight to the test binary's stderr (past libtest's output
/// capture, so `cargo test` shows it).
fn cannot_run(test: &str, var: &str, why: &str) {
    assert!(
        !required(var),
        "{test}: {why}, and {var} requires this check"
    );
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: {why} (set {var}=1 to make this a failure)"
    );
}

#[test]
fn the_pypi_mcap_reader_validates_the_recording() {
    let have = std::process::Command::new("python3")
        .args(["-c", "import mcap"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        cannot_run(
            "the_pypi_mcap_reader_validates_the_recording",
            "PORTPILOT_REQUIRE_PYTHON_MCAP",
            "python3 with the PyPI `mcap` package is not installed (pip install mcap==1.*)",
        );
        return;
    }
    let path = tmp("python");
    let run = record_run(&path, "2b", 60, small_chunks(), None);
    let summary = run.summary.expect("finished");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&path)
        .output()
        .expect("run read_mcap.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "read_mcap.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&stdout).expect("JSON report");
    assert_eq!(v["errors"].as_array().map(Vec::len), Some(0), "{v}");
    assert_eq!(v["messages"].as_u64(), Some(summary.messages));
    let chans = v["channels"].as_array().expect("channels");
    assert_eq!(chans.len(), summary.channels.len());
    for c in chans {
        let topic = c["topic"].as_str().expect("topic");
        assert_eq!(c["count"].as_u64(), Some(summary.count(topic)), "{topic}");
        let (name, senc, menc) = expected_schema(topic);
        assert_eq!(c["schema_name"], name);
        assert_eq!(c["schema_encoding"], senc);
        assert_eq!(c["message_encoding"], menc);
    }
    assert!(
        v["metadata"]
            .as_array()
            .is_some_and(|m| m.iter().any(|n| n == "portpilot.run"))
    );
    let _ = std::fs::remove_file(&path);
}

/// One vessel's messages of one tick: (vessel, sensor frame bytes, command bytes).
type VesselTick = (u32, Vec<u8>, Vec<u8>);

/// Write throughput of a 12v12 run (the recorder alone; frames are generated first).
/// `cargo test --release -p portpilot-hil --test record -- --ignored --nocapture`
#[test]
#[ignore = "benchmark"]
fn throughput_of_a_12_vessel_run() {
    let st = stage::by_name("3-12v12").expect("stage");
    let map = Arc::new(map::builtin(&st.map).expect("map"));
    let cfg = WorldConfig::default();
    let mut w = World::new(st, Arc::clone(&map), cfg.clone(), 11);
    let ticks = 1200u32;
    let mut frames: Vec<Vec<VesselTick>> = Vec::new();
    let mut scenes = Vec::new();
    let (mut frame, mut buf) = (SensorFrame::default(), [0u8; 1024]);
    let mut demands = vec![
        Demand {
            yaw_rate: 0.0,
            surge: 0.0
        };
        w.usvs.len()
    ];
    for tick in 0..ticks {
        let mut per = Vec::new();
        for (i, demand) in demands.iter_mut().enumerate() {
            w.sense(i, &mut frame);
            let n = frame.encode(&mut buf).expect("encode");
            let sensor = buf[..n].to_vec();
            let d = goal_seeking(&w.usvs[i], cfg.cruise_speed);
            *demand = d;
            let cmd = Command {
                vessel_id: i as u32,
                seq: u64::from(tick) + 1,
                sensor_seq: frame.seq,
                yaw_rate: d.yaw_rate as f32,
                surge_speed: d.surge as f32,
                ..Command::default()
            };
            let n = cmd.encode(&mut buf).expect("encode");
            per.push((i as u32, sensor, buf[..n].to_vec()));
        }
        frames.push(per);
        let mut s = Vec::new();
        world_snapshots(&w, &mut s);
        scenes.push(s);
        w.step(&demands);
        if w.episode_over() {
            w.reset(u64::from(tick));
        }
    }
    let vessels: Vec<u32> = (0..w.usvs.len() as u32).collect();
    let targets: Vec<u32> = (0..w.targets.len() as u32).collect();
    let mut info = RecordingInfo::new(&map, &vessels);
    info.targets = &targets;
    let path = tmp("throughput");
    let status = Status::default()
        .encode(&mut buf)
        .map(|n| buf[..n].to_vec())
        .expect("status");
    let start = std::time::Instant::now();
    let mut rec = Recorder::create(&path, &info).expect("create");
    for (tick, (per, snaps)) in frames.iter().zip(&scenes).enumerate() {
        let t = tick as u64 * 500_000_000;
        for (v, s, c) in per {
            rec.record_sensor(*v, t, s).expect("sensor");
            rec.record_command(*v, t, c).expect("cmd");
            if tick % 2 == 0 {
                rec.record_status(*v, t, &status).expect("status");
            }
        }
        rec.record_scene(t, snaps).expect("scene");
    }
    let summary = rec.finish().expect("finish");
    let secs = start.elapsed().as_secs_f64();
    println!(
        "12v12, {ticks} ticks ({:.0} s simulated): {} messages, {:.1} MB, {} chunks in {:.3} s: \
         {:.0} messages/s, {:.1} MB/s, {:.0}x real time",
        f64::from(ticks) * 0.5,
        summary.messages,
        summary.bytes as f64 / 1e6,
        summary.chunks,
        secs,
        summary.messages as f64 / secs,
        summary.bytes as f64 / 1e6 / secs,
        f64::from(ticks) * 0.5 / secs
    );
    let start = std::time::Instant::now();
    let back = read_recording(&path).expect("read");
    println!(
        "read back (raw kept) in {:.3} s: {:.0} messages/s",
        start.elapsed().as_secs_f64(),
        back.total() as f64 / start.elapsed().as_secs_f64()
    );
    assert!(back.is_complete());
    let all = read_recording_all(&path).expect("read all");
    let mut bytes: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    for m in &all.messages {
        let topic = all.topic(m);
        let group = if let Some(rest) = topic.strip_prefix("portpilot/") {
            format!("portpilot/*/{}", rest.rsplit('/').next().unwrap_or(""))
        } else if topic.starts_with("/vessel_") || topic.starts_with("/target_") {
            format!("/*/{}", topic.rsplit('/').next().unwrap_or(""))
        } else {
            topic.to_string()
        };
        let e = bytes.entry(group).or_default();
        e.0 += 1;
        e.1 += m.data.len() as u64;
    }
    for (g, (n, b)) in &bytes {
        println!(
            "  {g:<22} {n:>7} messages {:>8.2} MB  {:>6} B/message",
            *b as f64 / 1e6,
            b / n
        );
    }
    let _ = std::fs::remove_file(&path);
}

/// Issue 19, item 10: the PyPI check skipped silently when Python was missing, and no
/// variable forced it on. Run on its own with no `python3` on the `PATH`: it fails when
/// `PORTPILOT_REQUIRE_PYTHON_MCAP` is set, and otherwise passes saying `SKIPPED`.
#[test]
fn the_pypi_check_fails_when_required_and_says_when_it_skips() {
    let me = std::env::current_exe().expect("test binary");
    let run = |require: Option<&str>| {
        let mut c = std::process::Command::new(&me);
        c.args([
            "the_pypi_mcap_reader_validates_the_recording",
            "--exact",
            "--test-threads=1",
        ])
        .env("PATH", "/nonexistent")
        .env_remove("PORTPILOT_REQUIRE_PYTHON_MCAP")
        .env_remove("PORTPILOT_REQUIRE_INTEROP");
        if let Some(v) = require {
            c.env(v, "1");
        }
        c.output().expect("run the test binary")
    };
    let free = run(None);
    let err = String::from_utf8_lossy(&free.stderr);
    assert!(free.status.success(), "{err}");
    assert!(
        err.contains("SKIPPED the_pypi_mcap_reader_validates_the_recording"),
        "{err}"
    );
    for var in ["PORTPILOT_REQUIRE_PYTHON_MCAP", "PORTPILOT_REQUIRE_INTEROP"] {
        let forced = run(Some(var));
        assert!(
            !forced.status.success(),
            "{var}: {}",
            String::from_utf8_lossy(&forced.stdout)
        );
    }
}
