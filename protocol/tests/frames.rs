//! Structured random frames at the wire boundary: a million frames that are structurally
//! valid (right length, kind, schema and CRC) with random field values, and a million
//! single-field mutations of random valid frames, each with the verdict the decoder must
//! give, and every verdict counted.
//!
//! Random bytes almost never reach the field checks (about one case in 600 has the right
//! length, and that one then fails its CRC), so these generators build every case
//! through `SensorFrame`'s own encoder and reseal it. They know no field by name or
//! offset: the layout is learnt from the decoder itself. The body is walked in 4-byte
//! words, the unit of every field in the layout of `wire.rs` (`u32` and `f32` alike),
//! and each word is probed: a NaN written into it is refused as `NonFinite(name)` for a
//! float field, and the accepted interval of a float field is found by bisection on the
//! float line; an integer word's accepted values are found by trying them. So the tests
//! keep working when the frame's fields change.

use std::collections::BTreeMap;
use std::io::Write;

use portpilot_protocol::SensorFrame;
use portpilot_protocol::crc32c::crc32c;
use portpilot_protocol::wire::{HEADER_LEN, TRAILER_LEN, WireError, WireMessage};

/// Cases of each generator (CI runs both in a few seconds).
const CASES: u64 = 1_000_000;

/// SplitMix64: small, seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What one body word is, as the decoder tells it.
#[derive(Debug, Clone)]
enum Word {
    /// A float field named `name`, accepted on `[lo, hi]` (both finite).
    Float {
        name: &'static str,
        lo: f32,
        hi: f32,
    },
    /// An integer field that refuses some values (as `OutOfRange(name)`); `ok` are the
    /// values below 256 it accepts (it is taken to refuse every larger one).
    Enum { name: &'static str, ok: Vec<u32> },
    /// An integer field that accepts every value.
    Any,
}

/// A valid frame's bytes, the body's words and their kinds.
struct Layout {
    template: Vec<u8>,
    words: Vec<(usize, Word)>,
}

fn reseal(b: &mut [u8]) {
    let n = b.len() - TRAILER_LEN;
    let crc = crc32c(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
}

fn word_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn set_word(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

fn decode(b: &[u8]) -> Result<SensorFrame, WireError> {
    SensorFrame::decode(b)
}

/// `b` with word `at` set to `v`, resealed, decoded.
fn probe(b: &[u8], at: usize, v: u32) -> Result<SensorFrame, WireError> {
    let mut c = b.to_vec();
    set_word(&mut c, at, v);
    reseal(&mut c);
    decode(&c)
}

/// Maps an f32 to an integer that orders like the floats (negatives below positives).
fn ordered(x: f32) -> i64 {
    let b = i64::from(x.to_bits());
    if b & 0x8000_0000 != 0 {
        -(b & 0x7FFF_FFFF)
    } else {
        b
    }
}

fn unordered(k: i64) -> f32 {
    if k < 0 {
        f32::from_bits(((-k) as u32) | 0x8000_0000)
    } else {
        f32::from_bits(k as u32)
    }
}

/// The last accepted float from `start` (accepted) towards `+inf` (`up`) or `-inf`.
fn boundary(b: &[u8], at: usize, start: f32, up: bool) -> f32 {
    let accepts = |k: i64| probe(b, at, unordered(k).to_bits()).is_ok();
    let (inner, outer) = if up {
        (ordered(start), ordered(f32::MAX))
    } else {
        (ordered(start), ordered(f32::MIN))
    };
    if accepts(outer) {
        return unordered(outer);
    }
    // Invariant: `good` accepted, `bad` refused; the accepted set is an interval.
    let (mut good, mut bad) = (inner, outer);
    while (bad - good).abs() > 1 {
        let mid = good + (bad - good) / 2;
        if accepts(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    unordered(good)
}

fn learn_layout() -> Layout {
    let mut f = SensorFrame::default();
    f.set_header_fields(3, 42, 21_000_000_000);
    let mut template = vec![0u8; SensorFrame::WIRE_LEN];
    f.encode(&mut template).expect("the default frame is valid");
    let body = HEADER_LEN..SensorFrame::WIRE_LEN - TRAILER_LEN;
    assert_eq!(body.len() % 4, 0, "the body is a sequence of 4-byte words");
    let mut words = Vec::new();
    for at in body.step_by(4) {
        let kind = match probe(&template, at, f32::NAN.to_bits()) {
            Err(WireError::NonFinite(name)) => {
                let v = f32::from_bits(word_at(&template, at));
                Word::Float {
                    name,
                    lo: boundary(&template, at, v, false),
                    hi: boundary(&template, at, v, true),
                }
            }
            Err(WireError::OutOfRange(name)) => Word::Enum {
                name,
                ok: (0..256)
                    .filter(|&v| probe(&template, at, v).is_ok())
                    .collect(),
            },
            Ok(_) => Word::Any,
            Err(e) => panic!("word at {at}: unexpected {e:?}"),
        };
        words.push((at, kind));
    }
    Layout { template, words }
}

/// A value for a float field: a valid one (in range, or exactly on a bound) or, when
/// `broken`, one just past a bound, NaN, an infinity, or random bits.
fn float_value(r: &mut Rng, lo: f32, hi: f32, broken: bool) -> f32 {
    if !broken {
        return match r.below(10) {
            0 => lo,
            1 => hi,
            _ => {
                ((f64::from(lo) + r.unit() * (f64::from(hi) - f64::from(lo))) as f32).clamp(lo, hi)
            }
        };
    }
    match r.below(8) {
        0 | 1 => unordered(ordered(hi) + 1 + r.below(1000) as i64),
        2 | 3 => unordered(ordered(lo) - 1 - r.below(1000) as i64),
        4 => f32::NAN,
        5 => f32::INFINITY,
        6 => f32::NEG_INFINITY,
        _ => f32::from_bits(r.next() as u32),
    }
}

/// A value for an integer word: an accepted one, or (when `broken`) random bits.
fn int_value(r: &mut Rng, w: &Word, broken: bool) -> u32 {
    match w {
        Word::Enum { ok, .. } if !broken => ok[r.below(ok.len() as u64) as usize],
        _ => r.next() as u32,
    }
}

/// The verdict word `at` with value `v` deserves on its own: `None` if accepted.
fn expected(w: &Word, v: u32) -> Option<WireError> {
    match *w {
        Word::Float { name, lo, hi } => {
            let x = f32::from_bits(v);
            if !x.is_finite() {
                Some(WireError::NonFinite(name))
            } else if x < lo || x > hi {
                Some(WireError::OutOfRange(name))
            } else {
                None
            }
        }
        Word::Enum { name, ref ok } => (!ok.contains(&v)).then_some(WireError::OutOfRange(name)),
        Word::Any => None,
    }
}

fn label(v: &Result<SensorFrame, WireError>) -> String {
    match v {
        Ok(_) => "accepted".into(),
        Err(WireError::NonFinite(n)) => format!("NonFinite({n})"),
        Err(WireError::OutOfRange(n)) => format!("OutOfRange({n})"),
        Err(e) => format!("{e:?}"),
    }
}

/// Writes the verdict table straight to stderr (past libtest's capture).
fn report(what: &str, counts: &BTreeMap<String, u64>) {
    let mut s = format!("{what}: {} cases\n", counts.values().sum::<u64>());
    for (k, n) in counts {
        s.push_str(&format!("  {n:>9}  {k}\n"));
    }
    let _ = std::io::stderr().write_all(s.as_bytes());
}

/// Fills `b`'s body with random values of each word's kind, each word broken with
/// probability `p_break`, and a random header.
fn random_frame(r: &mut Rng, layout: &Layout, b: &mut [u8], p_break: f64) {
    let mut f = SensorFrame::default();
    f.set_header_fields(r.next() as u32, r.next(), r.next());
    f.encode(b).expect("encodes");
    for (at, w) in &layout.words {
        let broken = r.unit() < p_break;
        let v = match *w {
            Word::Float { lo, hi, .. } => float_value(r, lo, hi, broken).to_bits(),
            _ => int_value(r, w, broken),
        };
        set_word(b, *at, v);
    }
    reseal(b);
}

/// Issue 19, item 6 (generator 1): frames of the right length and CRC with random field
/// values. A frame is accepted exactly when every field is in its range, and a refusal
/// names one of the fields that is not (finiteness told apart from range); an accepted
/// frame re-encodes to the same bytes.
#[test]
fn structurally_valid_frames_with_random_fields_get_the_verdict_their_fields_deserve() {
    let layout = learn_layout();
    let mut r = Rng(6);
    let mut b = vec![0u8; SensorFrame::WIRE_LEN];
    let mut again = vec![0u8; SensorFrame::WIRE_LEN];
    let mut counts = BTreeMap::new();
    for case in 0..CASES {
        // From no broken field to a dozen: the decoder's first refusal then lands on
        // every field in turn, and a share of the frames is entirely valid.
        let p_break = [0.0, 0.002, 0.005, 0.01, 0.03, 0.1][r.below(6) as usize];
        random_frame(&mut r, &layout, &mut b, p_break);
        let bad: Vec<WireError> = layout
            .words
            .iter()
            .filter_map(|(at, w)| expected(w, word_at(&b, *at)))
            .collect();
        let got = decode(&b);
        match &got {
            Ok(f) => {
                assert!(bad.is_empty(), "case {case}: accepted with {bad:?}");
                f.encode(&mut again).expect("re-encodes");
                assert_eq!(again, b, "case {case}: round trip");
            }
            Err(e) => assert!(bad.contains(e), "case {case}: {e:?} not among {bad:?}"),
        }
        *counts.entry(label(&got)).or_insert(0u64) += 1;
    }
    report("random-field frames", &counts);
    // The generator reaches every field check, and acceptance, many times over.
    assert!(counts["accepted"] >= CASES / 20, "{counts:?}");
    for (_, w) in &layout.words {
        if let Word::Float { name, .. } = w {
            for k in [format!("NonFinite({name})"), format!("OutOfRange({name})")] {
                assert!(counts.get(&k).is_some_and(|&n| n >= 100), "{k}: {counts:?}");
            }
        }
    }
}

/// Issue 19, item 6 (generator 2): random valid frames mutated one field at a time. The
/// decoder's verdict is exactly that field's: accepted with the new value (which
/// decodes and re-encodes unchanged), or `NonFinite` / `OutOfRange` naming it.
#[test]
fn valid_frames_mutated_field_by_field_get_that_fields_verdict() {
    let layout = learn_layout();
    let mut r = Rng(66);
    let mut base = vec![0u8; SensorFrame::WIRE_LEN];
    let mut again = vec![0u8; SensorFrame::WIRE_LEN];
    let mut counts = BTreeMap::new();
    let mut case = 0u64;
    while case < CASES {
        random_frame(&mut r, &layout, &mut base, 0.0);
        assert!(decode(&base).is_ok(), "a valid frame is accepted");
        for (at, w) in &layout.words {
            let broken = r.below(2) == 0;
            let v = match *w {
                Word::Float { lo, hi, .. } => float_value(&mut r, lo, hi, broken).to_bits(),
                _ => int_value(&mut r, w, broken),
            };
            let mut m = base.clone();
            set_word(&mut m, *at, v);
            reseal(&mut m);
            let got = decode(&m);
            let want = expected(w, v);
            match (&got, want) {
                (Ok(f), None) => {
                    f.encode(&mut again).expect("re-encodes");
                    assert_eq!(again, m, "case {case}: round trip");
                }
                (Err(e), Some(w)) => assert_eq!(*e, w, "case {case}: word at {at}"),
                (g, w) => panic!("case {case}: word at {at} = {v:#x}: got {g:?}, want {w:?}"),
            }
            *counts.entry(label(&got)).or_insert(0u64) += 1;
            case += 1;
        }
    }
    report("single-field mutations", &counts);
    assert!(counts["accepted"] >= CASES / 3, "{counts:?}");
    for (_, w) in &layout.words {
        if let Word::Float { name, .. } = w {
            for k in [format!("NonFinite({name})"), format!("OutOfRange({name})")] {
                assert!(counts.get(&k).is_some_and(|&n| n >= 100), "{k}: {counts:?}");
            }
        }
    }
}

/// The learnt layout agrees with the decoder on a hand-checked frame: every float field
/// accepts its own bounds and refuses the next float past them.
#[test]
fn the_learnt_layout_holds_at_every_bound() {
    let layout = learn_layout();
    assert!(
        layout
            .words
            .iter()
            .any(|(_, w)| matches!(w, Word::Float { .. })),
        "no float field found"
    );
    for (at, w) in &layout.words {
        if let Word::Float { name, lo, hi } = *w {
            assert!(lo.is_finite() && hi.is_finite() && lo <= hi, "{name}");
            for (v, ok) in [
                (lo, true),
                (hi, true),
                (unordered(ordered(lo) - 1), false),
                (unordered(ordered(hi) + 1), false),
            ] {
                let got = probe(&layout.template, *at, v.to_bits());
                assert_eq!(got.is_ok(), ok, "{name} = {v}: {got:?}");
            }
        }
    }
}
