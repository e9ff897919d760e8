//! End-to-end checks of the figure pipeline: PNG files parsed chunk by chunk with an
//! independent CRC, zlib streams inflated by Python's `zlib`, SVG parsed by Python's
//! `xml.etree`, and one demo of each chart written to a temporary directory.

use super::*;
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Instant;

/// Runs `python3 -c script` with `input` on stdin; `None` if python3 is absent, which
/// fails the test when `PORTPILOT_REQUIRE_PYTHON` (or `PORTPILOT_REQUIRE_INTEROP`) is
/// set and otherwise writes a `SKIPPED` line straight to the test binary's stderr (past
/// libtest's output capture, so `cargo test` shows it).
fn python(script: &str, input: &[u8]) -> Option<Vec<u8>> {
    let mut child = match Command::new("python3")
        .arg("-c")
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => {
            let forced = ["PORTPILOT_REQUIRE_PYTHON", "PORTPILOT_REQUIRE_INTEROP"]
                .iter()
                .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty() && x != "0"));
            assert!(!forced, "python3 is required for the cross-check: {e}");
            let test = std::thread::current()
                .name()
                .unwrap_or("figure test")
                .to_string();
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED the Python cross-check of {test}: python3 not available ({e}) \
                 (set PORTPILOT_REQUIRE_PYTHON=1 to make this a failure)"
            );
            return None;
        }
    };
    let mut stdin = child.stdin.take().expect("stdin piped");
    let data = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&data));
    let out = child.wait_with_output().expect("python3 ran");
    writer
        .join()
        .expect("writer thread")
        .expect("stdin written");
    assert!(
        out.status.success(),
        "python3 failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(out.stdout)
}

const INFLATE: &str =
    "import sys, zlib; sys.stdout.buffer.write(zlib.decompress(sys.stdin.buffer.read()))";

/// CRC-32 computed bit by bit, independent of the table-driven one under test.
fn crc32_bitwise(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = 0u32.wrapping_sub(crc & 1);
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}

/// Reverses the PNG scanline filters (3 bytes per pixel).
fn unfilter(raw: &[u8], width: usize, height: usize) -> Vec<u8> {
    let stride = 3 * width;
    assert_eq!(raw.len(), (stride + 1) * height, "scanline bytes");
    let mut out = vec![0u8; stride * height];
    for y in 0..height {
        let kind = raw[y * (stride + 1)];
        let src = &raw[y * (stride + 1) + 1..(y + 1) * (stride + 1)];
        for i in 0..stride {
            let a = if i >= 3 { out[y * stride + i - 3] } else { 0 };
            let b = if y > 0 { out[(y - 1) * stride + i] } else { 0 };
            let c = if i >= 3 && y > 0 {
                out[(y - 1) * stride + i - 3]
            } else {
                0
            };
            let pred = match kind {
                0 => 0,
                1 => a,
                2 => b,
                3 => ((u16::from(a) + u16::from(b)) / 2) as u8,
                4 => {
                    let p = i16::from(a) + i16::from(b) - i16::from(c);
                    let (pa, pb, pc) = (
                        (p - i16::from(a)).abs(),
                        (p - i16::from(b)).abs(),
                        (p - i16::from(c)).abs(),
                    );
                    if pa <= pb && pa <= pc {
                        a
                    } else if pb <= pc {
                        b
                    } else {
                        c
                    }
                }
                k => panic!("filter type {k}"),
            };
            out[y * stride + i] = src[i].wrapping_add(pred);
        }
    }
    out
}

struct Chunk {
    kind: [u8; 4],
    data: Vec<u8>,
}

/// Splits a PNG file into chunks, checking the signature and every CRC.
fn parse_png(file: &[u8]) -> Vec<Chunk> {
    assert_eq!(&file[..8], &png::SIGNATURE, "signature");
    let mut chunks = Vec::new();
    let mut pos = 8;
    while pos < file.len() {
        let len = u32::from_be_bytes(file[pos..pos + 4].try_into().expect("4 bytes")) as usize;
        let kind: [u8; 4] = file[pos + 4..pos + 8].try_into().expect("4 bytes");
        let data = file[pos + 8..pos + 8 + len].to_vec();
        let crc = u32::from_be_bytes(
            file[pos + 8 + len..pos + 12 + len]
                .try_into()
                .expect("4 bytes"),
        );
        assert_eq!(
            crc,
            crc32_bitwise(&file[pos + 4..pos + 8 + len]),
            "CRC of {}",
            String::from_utf8_lossy(&kind)
        );
        chunks.push(Chunk { kind, data });
        pos += 12 + len;
    }
    assert_eq!(pos, file.len(), "no trailing bytes");
    chunks
}

/// Deterministic bytes for tests (xorshift64*).
fn random_bytes(n: usize, mut seed: u64) -> Vec<u8> {
    (0..n)
        .map(|_| {
            seed ^= seed >> 12;
            seed ^= seed << 25;
            seed ^= seed >> 27;
            (seed.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 56) as u8
        })
        .collect()
}

fn demo_line() -> LineChart {
    let methods = ["PPO-LSTM (ours)", "PPO-MLP", "SAC", "DDPG"];
    let mut chart = LineChart::new("Success rate during training")
        .size(1200, 800)
        .x_label("agent steps")
        .y_label("success rate")
        .y_range(0.0, 1.0);
    for (m, name) in methods.iter().enumerate() {
        let rate = [1.6, 1.1, 0.9, 0.7][m];
        let top = [0.96, 0.83, 0.74, 0.61][m];
        let noise = random_bytes(101, 7 + m as u64);
        let pts: Vec<(f64, f64)> = (0..=100)
            .map(|i| {
                let x = i as f64 * 50_000.0;
                let t = x / 1e6;
                let y = top / (1.0 + (-(t - 1.6 / rate) * 2.2 * rate).exp());
                let y = y + (f64::from(noise[i]) / 255.0 - 0.5) * 0.04;
                (x, if m == 2 && i == 40 { f64::NAN } else { y })
            })
            .collect();
        let std: Vec<f64> = pts.iter().map(|&(x, _)| 0.03 + 0.05 * (x / 5e6)).collect();
        chart = chart.series(Series::new(*name, pts).with_std(&std));
    }
    chart
        .marker(600_000.0, "stage 1b")
        .marker(1_500_000.0, "stage 2a")
        .marker(1_700_000.0, "stage 2b")
        .marker(3_200_000.0, "stage 3")
}

fn demo_bar() -> BarChart {
    BarChart::new("Ablations on the held-out evaluation set")
        .size(1200, 800)
        .y_label("rate")
        .categories([
            "success",
            "collision",
            "timeout",
            "COLREG violations",
            "shield interventions per episode",
        ])
        .group(
            BarGroup::new("full model", vec![0.93, 0.03, 0.04, 0.08, 0.21])
                .with_errors(vec![0.02, 0.01, 0.01, 0.02, 0.03]),
        )
        .group(
            BarGroup::new("no shield", vec![0.86, 0.11, 0.03, 0.15, f64::NAN])
                .with_errors(vec![0.03, 0.02, 0.01, 0.03, 0.0]),
        )
        .group(
            BarGroup::new("no curriculum", vec![0.71, 0.09, 0.20, 0.12, 0.34])
                .with_errors(vec![0.05, 0.02, 0.04, 0.03, 0.05]),
        )
        .group(
            BarGroup::new("no LSTM", vec![0.79, 0.12, 0.09, 0.18, 0.29])
                .with_errors(vec![0.04, 0.03, 0.02, 0.03, 0.04]),
        )
        .y_range(0.0, 1.0)
        .show_values(true, Some(2))
}

fn demo_heatmap() -> Heatmap {
    Heatmap::new("Success rate per method and curriculum stage")
        .size(1200, 800)
        .rows([
            "PPO-LSTM (ours)",
            "PPO-MLP",
            "SAC",
            "DDPG",
            "velocity obstacles",
            "APF",
        ])
        .cols([
            "1a: open water",
            "1b: buoys",
            "2a: one target",
            "2b: crossing & overtaking",
            "3: busy port",
        ])
        .values(vec![
            vec![0.99, 0.98, 0.95, 0.91, 0.87],
            vec![0.98, 0.94, 0.86, 0.77, 0.62],
            vec![0.97, 0.90, 0.81, 0.70, 0.55],
            vec![0.95, 0.85, 0.72, 0.58, 0.41],
            vec![1.0, 0.97, 0.88, 0.74, f64::NAN],
            vec![1.0, 0.92, 0.69, 0.52, 0.33],
        ])
        .range(0.0, 1.0)
        .axis_labels("curriculum stage", "controller")
        .colorbar_label("success rate")
}

fn demo_map() -> MapPlot {
    let water = vec![
        (0.0, 0.0),
        (1200.0, 0.0),
        (1200.0, 300.0),
        (800.0, 380.0),
        (800.0, 700.0),
        (500.0, 700.0),
        (450.0, 380.0),
        (0.0, 320.0),
    ];
    let pier = vec![
        (950.0, 330.0),
        (1200.0, 330.0),
        (1200.0, 700.0),
        (950.0, 700.0),
    ];
    let quay = vec![(0.0, 360.0), (420.0, 410.0), (460.0, 700.0), (0.0, 700.0)];
    let own1: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let t = f64::from(i) / 60.0;
            (
                80.0 + 560.0 * t + 60.0 * (t * 3.1).sin(),
                120.0 + 480.0 * t * t,
            )
        })
        .collect();
    let own2: Vec<(f64, f64)> = (0..=60)
        .map(|i| {
            let t = f64::from(i) / 60.0;
            (
                1120.0 - 900.0 * t,
                230.0 - 120.0 * t + 50.0 * (t * 6.0).sin(),
            )
        })
        .collect();
    let base: Vec<(f64, f64)> = (0..=30)
        .map(|i| {
            let t = f64::from(i) / 30.0;
            (80.0 + 560.0 * t, 120.0 + 480.0 * t * t)
        })
        .collect();
    let mut m = MapPlot::new("Trajectories in the busy-port scenario")
        .size(1200, 800)
        .background(map::LAND)
        .area(MapArea::water("navigable water", water))
        .area(MapArea::land("land", pier))
        .area(MapArea::land("land", quay))
        .view((-20.0, -20.0), (1220.0, 720.0))
        .path("USV 1 (PPO-LSTM)", PathKind::Own, own1.clone())
        .path("USV 2 (PPO-LSTM)", PathKind::Own, own2.clone())
        .path(
            "target A plan",
            PathKind::Planned,
            vec![(600.0, 20.0), (640.0, 300.0), (660.0, 690.0)],
        )
        .path(
            "target B plan",
            PathKind::Planned,
            vec![(1180.0, 60.0), (700.0, 150.0), (20.0, 180.0)],
        )
        .path("USV 1 without traffic", PathKind::Baseline, base);
    for (x, y) in [
        (300.0, 260.0),
        (520.0, 290.0),
        (760.0, 300.0),
        (560.0, 470.0),
        (730.0, 470.0),
    ] {
        m = m.buoy((x, y), 4.0);
    }
    let c = palette();
    m.marker(MarkerKind::Start, own1[0], Some(c[0]), "")
        .marker(MarkerKind::Goal, own1[60], Some(c[0]), "")
        .marker(MarkerKind::Start, own2[0], Some(c[1]), "")
        .marker(MarkerKind::Goal, own2[60], Some(c[1]), "")
}

#[test]
fn png_chunks_crcs_and_scanlines_check_out() {
    // A flat-colour chart must stay small; the line chart (noisy curves under
    // translucent bands) is checked for validity only.
    for (name, scene, limit) in [
        ("bar", demo_bar().scene(), Some(60_000)),
        ("heatmap", demo_heatmap().scene(), Some(60_000)),
        ("line", demo_line().scene(), None),
    ] {
        let pix = scene.render();
        let file = png::encode_rgb(pix.width, pix.height, &pix.data);
        if let Some(limit) = limit {
            assert!(
                file.len() < limit,
                "{name}: 1200x800 chart is {} bytes",
                file.len()
            );
        }
        let chunks = parse_png(&file);
        assert_eq!(&chunks[0].kind, b"IHDR", "{name}");
        let ihdr = &chunks[0].data;
        assert_eq!(ihdr.len(), 13);
        assert_eq!(u32::from_be_bytes(ihdr[0..4].try_into().expect("4")), 1200);
        assert_eq!(u32::from_be_bytes(ihdr[4..8].try_into().expect("4")), 800);
        assert_eq!(&ihdr[8..], &[8, 2, 0, 0, 0], "8-bit RGB, no interlace");
        let last = chunks.last().expect("chunks");
        assert_eq!(&last.kind, b"IEND");
        assert!(last.data.is_empty());
        let idat: Vec<u8> = chunks
            .iter()
            .filter(|c| &c.kind == b"IDAT")
            .flat_map(|c| c.data.clone())
            .collect();
        assert!(!idat.is_empty());
        assert_eq!(scene.to_png(), file, "{name}: deterministic");
        let Some(raw) = python(INFLATE, &idat) else {
            return;
        };
        assert_eq!(
            unfilter(&raw, 1200, 800),
            pix.data,
            "{name}: decoded pixels equal the raster"
        );
    }
}

#[test]
fn deflate_round_trips_through_python_zlib() {
    let mut text = Vec::new();
    for i in 0..3000 {
        text.extend_from_slice(
            format!(
                "step {i}: success {:.3} collision {:.3}\n",
                (i as f64).sin().abs(),
                0.01
            )
            .as_bytes(),
        );
    }
    let block = random_bytes(40_000, 3);
    let mut far_repeat = block.clone();
    far_repeat.extend_from_slice(&block);
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty", Vec::new()),
        ("one byte", vec![42]),
        ("two bytes", vec![1, 2]),
        ("random", random_bytes(200_000, 1)),
        ("random beyond one stored block", random_bytes(70_000, 2)),
        ("long zero run", vec![0u8; 1_000_000]),
        ("long rgb run", [10u8, 200, 30].repeat(300_000)),
        ("text", text),
        ("repeat beyond the window", far_repeat),
    ];
    for (name, data) in &cases {
        let z = deflate::zlib_compress(data);
        assert_eq!(
            u16::from_be_bytes([z[0], z[1]]) % 31,
            0,
            "{name}: header check"
        );
        match python(INFLATE, &z) {
            Some(back) => assert_eq!(&back, data, "{name}"),
            None => return,
        }
        if name.starts_with("long") {
            assert!(
                z.len() < data.len() / 200,
                "{name}: {} -> {}",
                data.len(),
                z.len()
            );
        }
        if name.starts_with("random") {
            assert!(
                z.len() < data.len() + data.len() / 100 + 64,
                "{name}: {} -> {}",
                data.len(),
                z.len()
            );
        }
    }
}

/// Checks that start and end tags balance (comments, declarations, self-closing tags).
fn tags_balance(svg: &str) -> bool {
    let mut stack: Vec<String> = Vec::new();
    let mut rest = svg;
    while let Some(start) = rest.find('<') {
        let Some(end) = rest[start..].find('>') else {
            return false;
        };
        let tag = &rest[start + 1..start + end];
        rest = &rest[start + end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            if stack.pop().as_deref() != Some(name.trim()) {
                return false;
            }
        } else if !tag.ends_with('/') {
            stack.push(tag.split_whitespace().next().unwrap_or("").to_string());
        }
    }
    stack.is_empty()
}

#[test]
fn svg_is_well_formed_escaped_and_complete() {
    let mut chart = demo_line();
    chart
        .series
        .push(Series::new("a<b & c>d", vec![(0.0, 0.5), (1e6, 0.6)]));
    let scene = chart.scene();
    let svg = scene.to_svg();
    assert!(tags_balance(&svg));
    assert!(svg.contains("a&lt;b &amp; c&gt;d"));
    assert!(!svg.contains("a<b"));
    for label in [
        "PPO-LSTM (ours)",
        "DDPG",
        "stage 2a",
        "agent steps",
        "success rate",
        "Success rate during training",
        "5M",
    ] {
        assert!(svg.contains(&format!(">{label}</text>")), "{label}");
    }
    // Every primitive becomes one element (a polyline one per finite run).
    let n_text = scene
        .items
        .iter()
        .filter(|i| matches!(i, Item::Text(_)))
        .count();
    assert_eq!(svg.matches("<text ").count(), n_text);
    for (svg, what) in [
        (svg, "line"),
        (demo_bar().scene().to_svg(), "bar"),
        (demo_map().scene().to_svg(), "map"),
    ] {
        let parsed = python(
            "import sys, xml.etree.ElementTree as E; r = E.fromstring(sys.stdin.buffer.read()); \
             print(r.tag, len(list(r.iter())))",
            svg.as_bytes(),
        );
        if let Some(out) = parsed {
            let out = String::from_utf8(out).expect("utf-8");
            assert!(
                out.starts_with("{http://www.w3.org/2000/svg}svg"),
                "{what}: {out}"
            );
        }
    }
}

#[test]
fn svg_and_raster_draw_the_same_rect() {
    let mut s = Scene::new(30, 20);
    s.rect(4.0, 3.0, 10.0, 6.0, Some(Color::hex(0x0072b2)), None);
    assert!(
        s.to_svg()
            .contains("<rect x=\"4\" y=\"3\" width=\"10\" height=\"6\" fill=\"#0072b2\"/>")
    );
    let pm = s.render();
    assert_eq!(pm.pixel(4, 3), Some([0x00, 0x72, 0xb2]));
    assert_eq!(pm.pixel(13, 8), Some([0x00, 0x72, 0xb2]));
    assert_eq!(pm.pixel(14, 8), Some([255, 255, 255]));
    let big = s.scaled(2.0);
    assert_eq!((big.width, big.height), (60, 40));
    assert_eq!(big.render().pixel(27, 17), Some([0x00, 0x72, 0xb2]));
}

#[test]
fn demo_figures_are_written() {
    let dir = std::env::temp_dir().join("portpilot_figure_demo");
    std::fs::create_dir_all(&dir).expect("temp dir");
    type Build = Box<dyn Fn() -> Scene>;
    let charts: Vec<(&str, Build)> = vec![
        ("line", Box::new(|| demo_line().scene())),
        ("bar", Box::new(|| demo_bar().scene())),
        ("heatmap", Box::new(|| demo_heatmap().scene())),
        ("map", Box::new(|| demo_map().scene())),
    ];
    for (name, build) in charts {
        let t0 = Instant::now();
        let scene = build();
        let t1 = Instant::now();
        let pix = scene.render();
        let t2 = Instant::now();
        let file = png::encode_rgb(pix.width, pix.height, &pix.data);
        let t3 = Instant::now();
        let svg = scene.to_svg();
        std::fs::write(dir.join(format!("{name}.png")), &file).expect("png written");
        std::fs::write(dir.join(format!("{name}.svg")), &svg).expect("svg written");
        println!(
            "{name}: {}x{} png {} B, svg {} B; layout {:.1} ms, raster {:.1} ms, png {:.1} ms",
            pix.width,
            pix.height,
            file.len(),
            svg.len(),
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            (t3 - t2).as_secs_f64() * 1e3
        );
    }
    println!("demo figures in {}", dir.display());
}

#[test]
fn degenerate_inputs_neither_panic_nor_break_the_svg() {
    let nan = f64::NAN;
    let scenes = vec![
        LineChart::new("tiny")
            .size(40, 30)
            .series(Series::new("a", vec![(0.0, 1.0), (1.0, 2.0)]))
            .scene(),
        LineChart::new("nan")
            .series(
                Series::new("a", vec![(nan, nan), (f64::INFINITY, 1.0)])
                    .with_band(vec![(nan, 1.0)]),
            )
            .marker(nan, "m")
            .x_range(nan, 3.0)
            .scene(),
        LineChart::new("huge")
            .series(Series::new("a", vec![(-1e308, 1e308), (1e308, -1e308)]))
            .scene(),
        LineChart::new("flat")
            .series(Series::new("a", vec![(5.0, 2.0), (5.0, 2.0)]))
            .scene(),
        BarChart::new("tiny")
            .size(30, 20)
            .categories(["a"])
            .group(BarGroup::new("g", vec![1.0]))
            .scene(),
        BarChart::new("nan")
            .categories(["a", "b"])
            .group(BarGroup::new("g", vec![nan]).with_errors(vec![nan]))
            .scene(),
        Heatmap::new("tiny")
            .size(20, 20)
            .values(vec![vec![1.0, 2.0]])
            .scene(),
        Heatmap::new("nan").values(vec![vec![nan], vec![]]).scene(),
        MapPlot::new("tiny")
            .size(30, 30)
            .path("p", PathKind::Own, vec![(0.0, 0.0), (1.0, 1.0)])
            .scene(),
        MapPlot::new("nan")
            .path("p", PathKind::Planned, vec![(nan, 0.0)])
            .buoy((nan, 1.0), nan)
            .scene(),
    ];
    for scene in scenes {
        let svg = scene.to_svg();
        assert!(tags_balance(&svg));
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
        let _ = scene.to_png();
    }
    let mut s = Scene::new(50, 20);
    s.text(Text::new(2.0, 15.0, "a\nb\u{0}c", 12.0));
    s.line(
        (0.0, 1.0),
        (50.0, 1.0),
        Stroke::dashed(Color::BLACK, 1.0, &[1e-12, 1e-12]),
    );
    let svg = s.to_svg();
    assert!(svg.contains(">abc</text>"));
    assert_eq!(font::text_width("a\nb", 12.0), font::text_width("ab", 12.0));
    let _ = s.to_png();
}

/// Issue 19, item 10: the figure tests' Python cross-checks skipped silently when
/// `python3` was absent. Run with no `python3` on the `PATH`, a cross-check fails when
/// `PORTPILOT_REQUIRE_PYTHON` is set and otherwise passes saying `SKIPPED`.
#[test]
fn the_python_cross_check_fails_when_required_and_says_when_it_skips() {
    let me = std::env::current_exe().expect("test binary");
    let run = |require: bool| {
        let mut c = Command::new(&me);
        c.args([
            "figure::tests::deflate_round_trips_through_python_zlib",
            "--exact",
            "--test-threads=1",
        ])
        .env("PATH", "/nonexistent")
        .env_remove("PORTPILOT_REQUIRE_PYTHON")
        .env_remove("PORTPILOT_REQUIRE_INTEROP");
        if require {
            c.env("PORTPILOT_REQUIRE_PYTHON", "1");
        }
        c.output().expect("run the test binary")
    };
    let free = run(false);
    let err = String::from_utf8_lossy(&free.stderr);
    assert!(free.status.success(), "{err}");
    assert!(err.contains("SKIPPED the Python cross-check of figure::tests::deflate_round_trips_through_python_zlib"), "{err}");
    assert!(!run(true).status.success());
}
