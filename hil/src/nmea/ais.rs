//! AIS over NMEA: multi-fragment assembly of VDM/VDO sentences, 6-bit de-armouring, and
//! decoding of the position reports the bridge uses — message types 1, 2, 3 (class A) and
//! 18 (class B) — after ITU-R M.1371. Invariant: bounded memory (a fixed number of
//! pending messages, each with a bounded payload), every failure typed, no panics.
//!
//! Field layout (bit offsets, MSB first):
//!
//! | field        | types 1/2/3 | type 18 | unit, "not available" |
//! |--------------|-------------|---------|-----------------------|
//! | type         | 0..6        | 0..6    | |
//! | repeat       | 6..8        | 6..8    | |
//! | MMSI         | 8..38       | 8..38   | |
//! | nav status   | 38..42      | —       | 15 = not defined |
//! | ROT (AIS)    | 42..50      | —       | signed, -128 = not available |
//! | SOG          | 50..60      | 46..56  | 0.1 kn, 1023 n/a (1022 = 102.2 kn or more) |
//! | accuracy     | 60          | 56      | |
//! | longitude    | 61..89      | 57..85  | signed, 1/10000 min, 181 deg n/a |
//! | latitude     | 89..116     | 85..112 | signed, 1/10000 min, 91 deg n/a |
//! | COG          | 116..128    | 112..124| 0.1 deg, 3600 n/a |
//! | true heading | 128..137    | 124..133| deg, 511 n/a |
//! | UTC second   | 137..143    | 133..139| 60..63 n/a |
//! | RAIM         | 148         | 147     | |
//!
//! Values outside their range (latitude beyond 90 deg, COG above 3600, heading above
//! 359) are treated as not available, like the sentinels.

use super::sentence::VdmFragment;

/// Largest assembled payload, armoured characters (AIS messages are at most 5 slots,
/// 1008 bits = 168 characters; the bound leaves room for nonstandard senders).
pub const MAX_PAYLOAD_CHARS: usize = 256;

/// Multi-fragment messages that may be pending at once (10 sequential ids x VDM/VDO,
/// rounded up); a new message evicts the oldest pending one beyond this.
pub const MAX_PENDING: usize = 24;

/// The 6-bit value of an armoured payload character (`'0'..='W'` and `` '`'..='w' ``).
pub fn dearmor(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'W' => Some(c - b'0'),
        b'`'..=b'w' => Some(c - b'0' - 8),
        _ => None,
    }
}

/// Why an AIS payload could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AisError {
    /// A character outside the armouring alphabet.
    BadCharacter,
    /// Fill bits larger than the payload, or the payload longer than [`MAX_PAYLOAD_CHARS`].
    BadLength,
    /// Fewer bits than the message type's fields need.
    TooShort,
}

/// The payload's bits, MSB first, as 6-bit values.
struct Bits<'a> {
    sixbits: &'a [u8],
    len: usize,
}

impl Bits<'_> {
    /// Unsigned field of `n <= 32` bits at bit `start`; `None` past the end.
    fn u(&self, start: usize, n: usize) -> Option<u32> {
        if start + n > self.len || n > 32 {
            return None;
        }
        let mut v: u64 = 0;
        for i in start..start + n {
            let six = *self.sixbits.get(i / 6)?;
            let bit = (six >> (5 - i % 6)) & 1;
            v = (v << 1) | u64::from(bit);
        }
        Some(v as u32)
    }
    /// Two's-complement signed field of `n` bits.
    fn i(&self, start: usize, n: usize) -> Option<i32> {
        let u = self.u(start, n)?;
        let shift = 32 - n as u32;
        Some(((u << shift) as i32) >> shift)
    }
}

/// A decoded class A (types 1, 2, 3) or class B (type 18) position report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AisPosition {
    /// Message type: 1, 2, 3 or 18.
    pub msg_type: u8,
    /// Repeat indicator, 0..=3.
    pub repeat: u8,
    /// The reporting station's MMSI.
    pub mmsi: u32,
    /// Navigation status 0..=14 (class A only; `None` for 15 "not defined" and class B).
    pub nav_status: Option<u8>,
    /// Speed over ground, knots (`None`: 1023, not available).
    pub sog_kn: Option<f64>,
    /// Position accuracy flag (`true`: better than 10 m).
    pub high_accuracy: bool,
    /// Longitude, degrees east (`None`: 181, not available).
    pub lon_deg: Option<f64>,
    /// Latitude, degrees north (`None`: 91, not available).
    pub lat_deg: Option<f64>,
    /// Course over ground, degrees true (`None`: 3600, not available).
    pub cog_deg: Option<f64>,
    /// True heading, degrees (`None`: 511, not available).
    pub heading_deg: Option<u16>,
    /// UTC second of the report (`None`: 60..=63, not available).
    pub utc_second: Option<u8>,
    /// RAIM flag.
    pub raim: bool,
}

/// A decoded AIS message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AisMessage {
    /// Types 1, 2, 3 or 18.
    Position(AisPosition),
    /// Any other type; only its header is decoded.
    Other {
        /// Message type, 0..=63.
        msg_type: u8,
        /// The sending station's MMSI (0 if the payload is shorter than the header).
        mmsi: u32,
    },
}

/// Offsets of the fields shared by types 1-3 and 18 (see the module table).
struct Layout {
    sog: usize,
    acc: usize,
    lon: usize,
    lat: usize,
    cog: usize,
    hdg: usize,
    sec: usize,
    raim: usize,
}

const CLASS_A: Layout = Layout {
    sog: 50,
    acc: 60,
    lon: 61,
    lat: 89,
    cog: 116,
    hdg: 128,
    sec: 137,
    raim: 148,
};
const CLASS_B: Layout = Layout {
    sog: 46,
    acc: 56,
    lon: 57,
    lat: 85,
    cog: 112,
    hdg: 124,
    sec: 133,
    raim: 147,
};

fn decode_position(b: &Bits<'_>, msg_type: u8) -> Option<AisPosition> {
    let l = if msg_type == 18 { &CLASS_B } else { &CLASS_A };
    let nav_status = if msg_type == 18 {
        None
    } else {
        Some(b.u(38, 4)? as u8).filter(|&s| s != 15)
    };
    let sog = b.u(l.sog, 10)?;
    let lon = b.i(l.lon, 28)?;
    let lat = b.i(l.lat, 27)?;
    let cog = b.u(l.cog, 12)?;
    let hdg = b.u(l.hdg, 9)?;
    let sec = b.u(l.sec, 6)?;
    let lon_deg = f64::from(lon) / 600_000.0;
    let lat_deg = f64::from(lat) / 600_000.0;
    Some(AisPosition {
        msg_type,
        repeat: b.u(6, 2)? as u8,
        mmsi: b.u(8, 30)?,
        nav_status,
        sog_kn: (sog != 1023).then(|| f64::from(sog) / 10.0),
        high_accuracy: b.u(l.acc, 1)? == 1,
        lon_deg: (lon_deg.abs() <= 180.0).then_some(lon_deg),
        lat_deg: (lat_deg.abs() <= 90.0).then_some(lat_deg),
        cog_deg: (cog < 3600).then(|| f64::from(cog) / 10.0),
        heading_deg: (hdg < 360).then_some(hdg as u16),
        utc_second: (sec < 60).then_some(sec as u8),
        raim: b.u(l.raim, 1)? == 1,
    })
}

/// Decodes an armoured payload with `fill_bits` padding bits at its end.
pub fn decode_payload(payload: &[u8], fill_bits: u8) -> Result<AisMessage, AisError> {
    if payload.len() > MAX_PAYLOAD_CHARS || fill_bits > 5 {
        return Err(AisError::BadLength);
    }
    let mut six = [0u8; MAX_PAYLOAD_CHARS];
    for (slot, &c) in six.iter_mut().zip(payload) {
        *slot = dearmor(c).ok_or(AisError::BadCharacter)?;
    }
    let len = (payload.len() * 6)
        .checked_sub(usize::from(fill_bits))
        .ok_or(AisError::BadLength)?;
    let bits = Bits {
        sixbits: six.get(..payload.len()).unwrap_or_default(),
        len,
    };
    let msg_type = bits.u(0, 6).ok_or(AisError::TooShort)? as u8;
    match msg_type {
        1..=3 | 18 => decode_position(&bits, msg_type)
            .map(AisMessage::Position)
            .ok_or(AisError::TooShort),
        _ => Ok(AisMessage::Other {
            msg_type,
            mmsi: bits.u(8, 30).unwrap_or(0),
        }),
    }
}

/// The result of feeding one fragment to the assembler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Assembly {
    /// The fragment was stored; more are expected.
    Pending,
    /// A complete message was decoded (`own`: it came from VDO).
    Complete {
        /// `true` for VDO (own ship).
        own: bool,
        /// The decoded message.
        message: AisMessage,
    },
}

/// Why a fragment or a pending message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FragmentError {
    /// A fragment sequence error (see `NmeaCounters::ais_fragment_error`).
    Sequence,
    /// The assembled payload could not be decoded.
    Payload(AisError),
}

#[derive(Debug, Clone)]
struct Pending {
    own: bool,
    seq_id: Option<u8>,
    count: u8,
    next: u8,
    started_ns: u64,
    payload: Vec<u8>,
}

/// Reassembles multi-fragment AIS messages keyed by (VDM/VDO, sequential message id).
#[derive(Debug, Clone)]
pub struct FragmentAssembler {
    pending: Vec<Pending>,
    timeout_ns: u64,
}

impl FragmentAssembler {
    /// An assembler that abandons a message whose fragments span more than `timeout_ns`.
    pub fn new(timeout_ns: u64) -> Self {
        Self {
            pending: Vec::with_capacity(MAX_PENDING),
            timeout_ns,
        }
    }

    /// Drops pending messages older than the timeout; returns how many were abandoned.
    pub fn expire(&mut self, now_ns: u64) -> u64 {
        let before = self.pending.len();
        let t = self.timeout_ns;
        self.pending
            .retain(|p| now_ns.saturating_sub(p.started_ns) <= t);
        (before - self.pending.len()) as u64
    }

    /// Messages waiting for more fragments.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Feeds one fragment received at `now_ns`. `Ok` results and every error concern
    /// this fragment; `abandoned` is incremented for each older pending message dropped
    /// on the way (expired, superseded or evicted).
    pub fn push(
        &mut self,
        now_ns: u64,
        f: &VdmFragment<'_>,
        abandoned: &mut u64,
    ) -> Result<Assembly, FragmentError> {
        *abandoned += self.expire(now_ns);
        if f.count == 1 {
            return decode_payload(f.payload, f.fill_bits)
                .map(|message| Assembly::Complete {
                    own: f.own,
                    message,
                })
                .map_err(FragmentError::Payload);
        }
        let slot = self
            .pending
            .iter()
            .position(|p| p.own == f.own && p.seq_id == f.seq_id);
        if f.number == 1 {
            if let Some(i) = slot {
                self.pending.swap_remove(i);
                *abandoned += 1;
            }
            if self.pending.len() >= MAX_PENDING
                && let Some(oldest) = self
                    .pending
                    .iter()
                    .enumerate()
                    .min_by_key(|(_, p)| p.started_ns)
                    .map(|(i, _)| i)
            {
                self.pending.swap_remove(oldest);
                *abandoned += 1;
            }
            if f.payload.len() > MAX_PAYLOAD_CHARS {
                return Err(FragmentError::Payload(AisError::BadLength));
            }
            self.pending.push(Pending {
                own: f.own,
                seq_id: f.seq_id,
                count: f.count,
                next: 2,
                started_ns: now_ns,
                payload: f.payload.to_vec(),
            });
            return Ok(Assembly::Pending);
        }
        let Some(i) = slot else {
            return Err(FragmentError::Sequence);
        };
        let p = self.pending.get_mut(i).ok_or(FragmentError::Sequence)?;
        if p.count != f.count || p.next != f.number {
            self.pending.swap_remove(i);
            return Err(FragmentError::Sequence);
        }
        if p.payload.len() + f.payload.len() > MAX_PAYLOAD_CHARS {
            self.pending.swap_remove(i);
            return Err(FragmentError::Payload(AisError::BadLength));
        }
        p.payload.extend_from_slice(f.payload);
        p.next += 1;
        if f.number < f.count {
            return Ok(Assembly::Pending);
        }
        let p = self.pending.swap_remove(i);
        decode_payload(&p.payload, f.fill_bits)
            .map(|message| Assembly::Complete {
                own: p.own,
                message,
            })
            .map_err(FragmentError::Payload)
    }
}
