//! The `portpilot-hil nmea` process end to end: a TCP source serves a recorded NMEA
//! stream, the bridge publishes `SensorFrame`s for the vessel over zenoh, and a
//! `Command` published on the vessel's command topic comes back on the TCP connection
//! as checksummed HTC and setpoint sentences.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::process::{Command as Process, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use portpilot_onboard::node::NetConfig;
use portpilot_protocol::keys::{self, Topic};
use portpilot_protocol::{Command, Mission, Mode, SensorFrame, WireMessage};
use zenoh::Wait;

const BIN: &str = env!("CARGO_BIN_EXE_portpilot-hil");

fn checksum_ok(line: &str) -> bool {
    let Some(body) = line.strip_prefix('$') else {
        return false;
    };
    let Some((payload, sum)) = body.split_once('*') else {
        return false;
    };
    let x = payload.bytes().fold(0u8, |a, b| a ^ b);
    u8::from_str_radix(sum.trim(), 16) == Ok(x)
}

#[test]
fn a_recorded_stream_becomes_frames_and_commands_become_htc_sentences() {
    let stream = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/sf_bay_stream.nmea"),
    )
    .unwrap();
    let tcp = TcpListener::bind("127.0.0.1:0").unwrap();
    let tcp_port = tcp.local_addr().unwrap().port();
    let sentences_back = Arc::new(Mutex::new(Vec::<String>::new()));
    let back = Arc::clone(&sentences_back);
    let server = std::thread::spawn(move || {
        let (mut s, _) = tcp.accept().unwrap();
        s.write_all(&stream).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(8))).unwrap();
        let mut r = BufReader::new(s);
        let mut line = String::new();
        while r.read_line(&mut line).is_ok_and(|n| n > 0) {
            back.lock().unwrap().push(line.trim_end().to_owned());
            line.clear();
        }
    });

    let (session, endpoint) =
        NetConfig::open_on_free_loopback_port(|ep| NetConfig::loopback_peer(Some(ep), vec![]))
            .unwrap();
    let frames = Arc::new(Mutex::new(Vec::<SensorFrame>::new()));
    let f2 = Arc::clone(&frames);
    let _sub = session
        .declare_subscriber(keys::key(0, Topic::Sensors))
        .callback(move |s| {
            f2.lock()
                .unwrap()
                .push(SensorFrame::decode(&s.payload().to_bytes()).unwrap());
        })
        .wait()
        .unwrap();
    let cmd_pub = session
        .declare_publisher(keys::key(0, Topic::Cmd))
        .wait()
        .unwrap();
    let child = Process::new(BIN)
        .args([
            "nmea",
            "--vessel",
            "0",
            "--input",
            &format!("tcp://127.0.0.1:{tcp_port}"),
        ])
        .args(["--origin-lat", "37.805", "--origin-lon", "-122.38"])
        .args([
            "--contact-range-m",
            "20000",
            "--rate-hz",
            "10",
            "--max-seconds",
            "4",
            "--connect",
            &endpoint,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while frames.lock().unwrap().len() < 3 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no frames from the bridge"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // A late autopilot asks the bridge for its mission: the orders of the frames.
    let replies = session
        .get(keys::key(0, Topic::Mission))
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    let reply = replies
        .recv()
        .expect("the bridge answers the mission query");
    let sample = reply.result().expect("a mission, not an error");
    let mission = Mission::decode(&sample.payload().to_bytes()).unwrap();
    let tagged = frames.lock().unwrap()[0].mission;
    assert_eq!((mission.vessel_id, mission.mission), (0, tagged));
    assert_eq!(mission.route_len, 0);
    let cmd = Command {
        vessel_id: 0,
        seq: 1,
        yaw_rate: -0.1,
        surge_speed: 1.5,
        mode: Mode::Autonomous,
        ..Command::default()
    };
    let mut b = vec![0u8; Command::WIRE_LEN];
    cmd.encode(&mut b).unwrap();
    // A few times: the bridge's subscription may still be propagating.
    for _ in 0..10 {
        cmd_pub.put(b.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(100));
        if sentences_back
            .lock()
            .unwrap()
            .iter()
            .any(|l| l.contains("HTC"))
        {
            break;
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    drop(session);
    server.join().unwrap();

    let fs = frames.lock().unwrap();
    let f = fs.last().unwrap();
    assert_eq!(f.vessel_id, 0);
    // Heading 90 deg true (east) is psi 0 in the world frame; SOG 5 kn east.
    assert!(f.own.psi.abs() < 0.05, "psi {}", f.own.psi);
    assert!((f.own.u - 5.0 * 0.514_444).abs() < 0.3, "u {}", f.own.u);
    let counts: Vec<usize> = fs
        .iter()
        .map(|f| f.ais.iter().filter(|a| a.valid).count())
        .collect();
    assert!(
        counts.iter().any(|&n| n > 0),
        "AIS reports reach the frames: {counts:?} {report}"
    );
    let back = sentences_back.lock().unwrap();
    let htc: Vec<_> = back.iter().filter(|l| l.contains("HTC")).collect();
    assert!(!htc.is_empty(), "no HTC sentence came back: {back:?}");
    assert!(htc.iter().all(|l| checksum_ok(l)), "{htc:?}");
    assert!(
        back.iter()
            .any(|l| l.starts_with("$PPPLC") && checksum_ok(l)),
        "{back:?}"
    );
    assert!(
        report["sentences_dropped"].as_u64().unwrap() > 0,
        "the stream has faults: {report}"
    );
    assert!(
        report["frames_published"].as_u64().unwrap() >= 3,
        "{report}"
    );
    assert!(report["commands_out"].as_u64().unwrap() >= 1, "{report}");
    assert!(
        report["missions_sent"].as_u64().unwrap() >= 2,
        "put and answered: {report}"
    );
}
