//! The fixed little-endian wire format of [`SensorFrame`], [`Command`], [`Status`] and
//! [`Mission`].
//!
//! Architecture invariant: this is the only wire encoding in the workspace. Encoding
//! writes into the caller's buffer and decoding reads into a value on the caller's
//! stack: neither allocates, neither panics, and every rejection names its reason.
//!
//! # Layout
//!
//! Every message is `header | body | trailer`, all integers and floats little-endian:
//!
//! ```text
//!  0       4       5       6       8              12             16
//!  +-------+-------+-------+-------+--------------+--------------+
//!  | magic |version| kind  | rsvd  | schema hash  |  vessel id   |
//!  | "PPLT"|  u8   |  u8   | u16=0 |     u32      |     u32      |
//!  +-------+-------+-------+-------+--------------+--------------+
//!  16                              24                            32
//!  +-------------------------------+-----------------------------+
//!  |          sequence u64         |     source stamp ns u64     |
//!  +-------------------------------+-----------------------------+
//!  32                                                    32 + BODY
//!  +-------------------------------------------------------------+
//!  |                  body (per kind, see below)                 |
//!  +-------------------------------------------------------------+
//!  32 + BODY                                         36 + BODY
//!  +-----------------------------+
//!  | CRC-32C of bytes [0, 32+BODY)|
//!  +-----------------------------+
//! ```
//!
//! Bodies (`f32` unless marked):
//!
//! ```text
//! SensorFrame (kind 1), 828 bytes with S = 36, P = 32, A = 8, B = 8:
//!   mission:u32                        4
//!   own: x y psi u v r                 6 x 4
//!   goal: x y                          2 x 4
//!   radar[S]                           S x 4
//!   scan: start width                  2 x 4
//!   plots[P]: range bearing flags:u32 (bit 0 = valid; others 0)          P x 12
//!   ais[A]: mmsi:u32 x y cog sog age flags:u32 (bit 0 = valid,
//!           bit 1 = class B; others 0)                                 A x 28
//!   boundary[B]                        B x 4
//! Command (kind 2), 24 bytes:
//!   sensor_seq:u64 yaw_rate surge_speed mode:u8 pad:[u8;3]=0 reasons:u32
//! Status (kind 3), 160 bytes:
//!   mode:u8 pad:[u8;3]=0 last_tick_ns:u32 max_tick_ns:u32 pad:u32=0
//!   ticks overruns frames_ok frames_crc frames_malformed frames_invalid
//!   frames_out_of_order frames_missed stale_events stuck_events
//!   policy_non_finite shield_overrides failsafe_ticks
//!   contacts_rejected tracker_overflow missions_accepted
//!   missions_refused frames_foreign_mission                 18 x u64
//! Mission (kind 4), 144 bytes with W = 16 (the header's sequence number is the
//! mission's issue number):
//!   mission:u32 route_len:u32 (<= W)
//!   goal: x y                          2 x 4
//!   route[W]: x y (slots from route_len on all zero)        W x 8
//! ```
//!
//! The **schema hash** is FNV-1a over the body's field list and its array sizes, so a
//! peer built with different `S`, `P`, `A` or `B` is rejected before its fields are read.
//! Frames of version 1 (which carried tracks instead of contacts) are refused as
//! [`WireError::UnknownVersion`].
//!
//! # Decoding order
//!
//! Length (`ShortBuffer` / `TrailingBytes`; `UnknownVersion` instead when the header
//! names another version, whose messages have other lengths, and `SchemaMismatch` when
//! it names this kind with another schema: a peer whose layout of it differs) -> magic (`BadMagic`: not a
//! portpilot message at all) -> CRC (`CrcMismatch`: corrupted in flight) -> version -> kind -> schema ->
//! fields (`NonFinite` / `OutOfRange`). With the CRC checked before anything but the
//! magic, any single corrupted bit outside the magic is reported as a CRC mismatch.

use crate::crc32c::crc32c;
use crate::messages::{
    BOUNDARY_DIRS, Command, FieldError, MAX_AIS_REPORTS, MAX_PLOTS, MAX_WAYPOINTS, Mission, Mode,
    OwnState, RADAR_SECTORS, Reasons, SensorFrame, Status,
};

/// The four magic bytes that open every message.
pub const MAGIC: [u8; 4] = *b"PPLT";
/// The wire format version this build speaks.
pub const VERSION: u8 = 2;
/// Header length, bytes.
pub const HEADER_LEN: usize = 32;
/// Trailer (CRC-32C) length, bytes.
pub const TRAILER_LEN: usize = 4;

/// Message kinds, the header's `kind` byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// [`SensorFrame`].
    SensorFrame = 1,
    /// [`Command`].
    Command = 2,
    /// [`Status`].
    Status = 3,
    /// [`Mission`].
    Mission = 4,
}

impl Kind {
    /// The kind of a header byte, if it names one.
    pub fn from_u8(b: u8) -> Option<Self> {
        match b {
            1 => Some(Self::SensorFrame),
            2 => Some(Self::Command),
            3 => Some(Self::Status),
            4 => Some(Self::Mission),
            _ => None,
        }
    }
}

/// Why a buffer was not accepted as a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireError {
    /// The buffer is shorter than the message (`needed` bytes).
    ShortBuffer {
        /// Bytes the message needs.
        needed: usize,
        /// Bytes available.
        got: usize,
    },
    /// The buffer holds more bytes than one message of this kind.
    TrailingBytes {
        /// Bytes of one message.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// The first four bytes are not `"PPLT"`: not a portpilot message.
    BadMagic,
    /// The CRC-32C trailer does not match the content: corrupted in flight.
    CrcMismatch {
        /// CRC stored in the trailer.
        stored: u32,
        /// CRC computed over the received bytes.
        computed: u32,
    },
    /// A wire format version this build does not speak.
    UnknownVersion(u8),
    /// A valid message of another kind than the one asked for.
    WrongKind {
        /// Kind byte expected.
        expected: u8,
        /// Kind byte found.
        got: u8,
    },
    /// The sender's field list or array sizes differ from this build's.
    SchemaMismatch {
        /// This build's schema hash.
        expected: u32,
        /// The sender's schema hash.
        got: u32,
    },
    /// The named field is NaN or infinite.
    NonFinite(&'static str),
    /// The named field is outside its documented range (or a reserved field is set).
    OutOfRange(&'static str),
}

impl From<FieldError> for WireError {
    fn from(e: FieldError) -> Self {
        match e {
            FieldError::NonFinite(f) => Self::NonFinite(f),
            FieldError::OutOfRange(f) => Self::OutOfRange(f),
        }
    }
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::ShortBuffer { needed, got } => {
                write!(
                    f,
                    "buffer too short: message needs {needed} bytes, got {got}"
                )
            }
            Self::TrailingBytes { expected, got } => {
                write!(
                    f,
                    "trailing bytes: message is {expected} bytes, buffer has {got}"
                )
            }
            Self::BadMagic => write!(f, "bad magic: not a portpilot message"),
            Self::CrcMismatch { stored, computed } => {
                write!(
                    f,
                    "CRC mismatch: trailer {stored:#010x}, content {computed:#010x}"
                )
            }
            Self::UnknownVersion(v) => {
                write!(f, "unknown wire version {v} (this build speaks {VERSION})")
            }
            Self::WrongKind { expected, got } => {
                write!(f, "wrong message kind {got} (expected {expected})")
            }
            Self::SchemaMismatch { expected, got } => write!(
                f,
                "schema mismatch: sender {got:#010x}, this build {expected:#010x} (different sector/track counts?)"
            ),
            Self::NonFinite(field) => write!(f, "field `{field}` is not finite"),
            Self::OutOfRange(field) => write!(f, "field `{field}` is out of range"),
        }
    }
}

impl std::error::Error for WireError {}

/// FNV-1a over bytes, continuing from `h`.
const fn fnv1a(mut h: u32, mut bytes: &[u8]) -> u32 {
    while let Some((&b, rest)) = bytes.split_first() {
        h ^= b as u32;
        h = h.wrapping_mul(0x0100_0193);
        bytes = rest;
    }
    h
}

/// Schema hash of a field description and the array sizes it depends on.
const fn schema_hash(desc: &str, mut sizes: &[usize]) -> u32 {
    let mut h = fnv1a(0x811C_9DC5, desc.as_bytes());
    while let Some((&n, rest)) = sizes.split_first() {
        h = fnv1a(h, &(n as u64).to_le_bytes());
        sizes = rest;
    }
    h
}

/// A bounded writer over the caller's buffer; never panics, records overflow.
pub struct Writer<'a> {
    rest: &'a mut [u8],
    overflow: bool,
}

impl<'a> Writer<'a> {
    fn new(buf: &'a mut [u8]) -> Self {
        Self {
            rest: buf,
            overflow: false,
        }
    }
    fn bytes<const N: usize>(&mut self, b: [u8; N]) {
        let rest = core::mem::take(&mut self.rest);
        match rest.split_first_chunk_mut::<N>() {
            Some((head, tail)) => {
                *head = b;
                self.rest = tail;
            }
            None => self.overflow = true,
        }
    }
    /// Writes a `u8`.
    pub fn u8(&mut self, v: u8) {
        self.bytes([v]);
    }
    /// Writes a little-endian `u32`.
    pub fn u32(&mut self, v: u32) {
        self.bytes(v.to_le_bytes());
    }
    /// Writes a little-endian `u64`.
    pub fn u64(&mut self, v: u64) {
        self.bytes(v.to_le_bytes());
    }
    /// Writes a little-endian `f32`.
    pub fn f32(&mut self, v: f32) {
        self.bytes(v.to_le_bytes());
    }
}

/// A bounded reader over a received buffer; never panics, records underflow.
pub struct Reader<'a> {
    rest: &'a [u8],
    underflow: bool,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Self {
            rest: buf,
            underflow: false,
        }
    }
    fn bytes<const N: usize>(&mut self) -> [u8; N] {
        match self.rest.split_first_chunk::<N>() {
            Some((head, tail)) => {
                self.rest = tail;
                *head
            }
            None => {
                self.underflow = true;
                [0; N]
            }
        }
    }
    /// Reads a `u8`.
    pub fn u8(&mut self) -> u8 {
        let [b] = self.bytes::<1>();
        b
    }
    /// Reads a little-endian `u32`.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.bytes())
    }
    /// Reads a little-endian `u64`.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.bytes())
    }
    /// Reads a little-endian `f32`.
    pub fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.bytes())
    }
}

/// The decoded header of any message (see the layout above).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Wire format version.
    pub version: u8,
    /// Kind byte (see [`Kind`]).
    pub kind: u8,
    /// Sender's schema hash.
    pub schema: u32,
    /// Vessel id.
    pub vessel_id: u32,
    /// Sequence number.
    pub seq: u64,
    /// Source timestamp, ns.
    pub stamp_ns: u64,
}

/// Reads the header of a buffer that starts with the magic, without checking the CRC;
/// for routing and recording. Use a type's `decode` to accept a message.
pub fn peek_header(buf: &[u8]) -> Result<Header, WireError> {
    if buf.len() < HEADER_LEN {
        return Err(WireError::ShortBuffer {
            needed: HEADER_LEN,
            got: buf.len(),
        });
    }
    let mut r = Reader::new(buf);
    if r.bytes::<4>() != MAGIC {
        return Err(WireError::BadMagic);
    }
    let version = r.u8();
    let kind = r.u8();
    let _reserved = r.bytes::<2>();
    Ok(Header {
        version,
        kind,
        schema: r.u32(),
        vessel_id: r.u32(),
        seq: r.u64(),
        stamp_ns: r.u64(),
    })
}

/// A message with a fixed wire layout.
pub trait WireMessage: Sized + Copy {
    /// The header's kind byte.
    const KIND: Kind;
    /// Body length, bytes.
    const BODY_LEN: usize;
    /// Whole message length, bytes.
    const WIRE_LEN: usize = HEADER_LEN + Self::BODY_LEN + TRAILER_LEN;
    /// Schema hash of the body layout.
    const SCHEMA_HASH: u32;

    /// `(vessel_id, seq, stamp_ns)` for the header.
    fn header_fields(&self) -> (u32, u64, u64);
    /// Writes the body.
    fn write_body(&self, w: &mut Writer<'_>);
    /// Reads the body into `self` (the header fields are already set).
    fn read_body(&mut self, r: &mut Reader<'_>) -> Result<(), WireError>;
    /// Sets the header fields.
    fn set_header_fields(&mut self, vessel_id: u32, seq: u64, stamp_ns: u64);
    /// Range and finiteness check of every field.
    fn validate_fields(&self) -> Result<(), FieldError>;
    /// An all-zero value to decode into.
    fn empty() -> Self;

    /// Validates and encodes into `buf`, returning the bytes written ([`Self::WIRE_LEN`]).
    fn encode(&self, buf: &mut [u8]) -> Result<usize, WireError> {
        self.validate_fields()?;
        self.encode_unvalidated(buf)
    }

    /// Encodes without the field check: for fault injection and malformed-input tests.
    fn encode_unvalidated(&self, buf: &mut [u8]) -> Result<usize, WireError> {
        let n = Self::WIRE_LEN;
        let Some(out) = buf.get_mut(..n) else {
            return Err(WireError::ShortBuffer {
                needed: n,
                got: buf.len(),
            });
        };
        let (vessel, seq, stamp) = self.header_fields();
        let mut w = Writer::new(out);
        w.bytes(MAGIC);
        w.u8(VERSION);
        w.u8(Self::KIND as u8);
        w.bytes([0u8; 2]);
        w.u32(Self::SCHEMA_HASH);
        w.u32(vessel);
        w.u64(seq);
        w.u64(stamp);
        self.write_body(&mut w);
        let overflow = w.overflow;
        let crc = crc32c(out.get(..n - TRAILER_LEN).unwrap_or(&[]));
        if let Some(t) = out.get_mut(n - TRAILER_LEN..) {
            t.copy_from_slice(&crc.to_le_bytes());
        }
        if overflow {
            // Unreachable when BODY_LEN matches write_body; reported rather than hidden.
            return Err(WireError::ShortBuffer {
                needed: n + 1,
                got: n,
            });
        }
        Ok(n)
    }

    /// Decodes and validates a message that fills `buf` exactly.
    fn decode(buf: &[u8]) -> Result<Self, WireError> {
        let mut out = Self::empty();
        out.decode_from(buf)?;
        Ok(out)
    }

    /// Decodes into `self`. On error `self` may be partly overwritten: callers keep their
    /// last good value elsewhere.
    fn decode_from(&mut self, buf: &[u8]) -> Result<(), WireError> {
        let n = Self::WIRE_LEN;
        if buf.len() != n
            && let Ok(h) = peek_header(buf)
        {
            // Another version's message, or this kind from a build with another layout,
            // has another length: say so, not "too short".
            if h.version != VERSION {
                return Err(WireError::UnknownVersion(h.version));
            }
            if h.kind == Self::KIND as u8 && h.schema != Self::SCHEMA_HASH {
                return Err(WireError::SchemaMismatch {
                    expected: Self::SCHEMA_HASH,
                    got: h.schema,
                });
            }
        }
        if buf.len() < n {
            return Err(WireError::ShortBuffer {
                needed: n,
                got: buf.len(),
            });
        }
        if buf.len() > n {
            return Err(WireError::TrailingBytes {
                expected: n,
                got: buf.len(),
            });
        }
        let (content, trailer) = buf.split_at(n - TRAILER_LEN);
        let h = peek_header(content)?;
        let mut tr = Reader::new(trailer);
        let stored = tr.u32();
        let computed = crc32c(content);
        if stored != computed {
            return Err(WireError::CrcMismatch { stored, computed });
        }
        if h.version != VERSION {
            return Err(WireError::UnknownVersion(h.version));
        }
        if h.kind != Self::KIND as u8 {
            return Err(WireError::WrongKind {
                expected: Self::KIND as u8,
                got: h.kind,
            });
        }
        if content.get(6..8) != Some(&[0u8, 0][..]) {
            return Err(WireError::OutOfRange("header.reserved"));
        }
        if h.schema != Self::SCHEMA_HASH {
            return Err(WireError::SchemaMismatch {
                expected: Self::SCHEMA_HASH,
                got: h.schema,
            });
        }
        self.set_header_fields(h.vessel_id, h.seq, h.stamp_ns);
        let mut r = Reader::new(content.get(HEADER_LEN..).unwrap_or(&[]));
        self.read_body(&mut r)?;
        if r.underflow || !r.rest.is_empty() {
            return Err(WireError::ShortBuffer {
                needed: n,
                got: buf.len(),
            });
        }
        self.validate_fields()?;
        Ok(())
    }
}

impl WireMessage for SensorFrame {
    const KIND: Kind = Kind::SensorFrame;
    const BODY_LEN: usize =
        4 * (1 + 6 + 2 + RADAR_SECTORS + 2 + BOUNDARY_DIRS) + 12 * MAX_PLOTS + 28 * MAX_AIS_REPORTS;
    const SCHEMA_HASH: u32 = schema_hash(
        "SensorFrame{mission:u32;own:x,y,psi,u,v,r:f32;goal:x,y:f32;radar:[f32;S];\
         scan:start,width:f32;plots:[{range,bearing:f32;flags:u32};P];\
         ais:[{mmsi:u32;x,y,cog,sog,age:f32;flags:u32};A];boundary:[f32;B]}",
        &[RADAR_SECTORS, MAX_PLOTS, MAX_AIS_REPORTS, BOUNDARY_DIRS],
    );

    fn header_fields(&self) -> (u32, u64, u64) {
        (self.vessel_id, self.seq, self.stamp_ns)
    }
    fn set_header_fields(&mut self, vessel_id: u32, seq: u64, stamp_ns: u64) {
        self.vessel_id = vessel_id;
        self.seq = seq;
        self.stamp_ns = stamp_ns;
    }
    fn write_body(&self, w: &mut Writer<'_>) {
        w.u32(self.mission);
        let o = &self.own;
        for v in [o.x, o.y, o.psi, o.u, o.v, o.r, self.goal_x, self.goal_y] {
            w.f32(v);
        }
        for &d in &self.radar {
            w.f32(d);
        }
        w.f32(self.scan.start);
        w.f32(self.scan.width);
        for p in &self.plots {
            w.f32(p.range_m);
            w.f32(p.bearing);
            w.u32(u32::from(p.valid));
        }
        for a in &self.ais {
            w.u32(a.mmsi);
            for v in [a.x, a.y, a.cog, a.sog, a.age_s] {
                w.f32(v);
            }
            w.u32(u32::from(a.valid) | (u32::from(a.class_b) << 1));
        }
        for &d in &self.boundary {
            w.f32(d);
        }
    }
    fn read_body(&mut self, r: &mut Reader<'_>) -> Result<(), WireError> {
        self.mission = r.u32();
        self.own = OwnState {
            x: r.f32(),
            y: r.f32(),
            psi: r.f32(),
            u: r.f32(),
            v: r.f32(),
            r: r.f32(),
        };
        self.goal_x = r.f32();
        self.goal_y = r.f32();
        for d in &mut self.radar {
            *d = r.f32();
        }
        self.scan.start = r.f32();
        self.scan.width = r.f32();
        for p in &mut self.plots {
            p.range_m = r.f32();
            p.bearing = r.f32();
            let flags = r.u32();
            if flags > 1 {
                return Err(WireError::OutOfRange("plot.flags"));
            }
            p.valid = flags == 1;
        }
        for a in &mut self.ais {
            a.mmsi = r.u32();
            a.x = r.f32();
            a.y = r.f32();
            a.cog = r.f32();
            a.sog = r.f32();
            a.age_s = r.f32();
            let flags = r.u32();
            if flags > 3 {
                return Err(WireError::OutOfRange("ais.flags"));
            }
            a.valid = flags & 1 == 1;
            a.class_b = flags & 2 == 2;
        }
        for d in &mut self.boundary {
            *d = r.f32();
        }
        Ok(())
    }
    fn validate_fields(&self) -> Result<(), FieldError> {
        self.validate()
    }
    fn empty() -> Self {
        Self::default()
    }
}

impl WireMessage for Command {
    const KIND: Kind = Kind::Command;
    const BODY_LEN: usize = 24;
    const SCHEMA_HASH: u32 = schema_hash(
        "Command{sensor_seq:u64;yaw_rate,surge_speed:f32;mode:u8;pad:[u8;3];reasons:u32}",
        &[],
    );

    fn header_fields(&self) -> (u32, u64, u64) {
        (self.vessel_id, self.seq, self.stamp_ns)
    }
    fn set_header_fields(&mut self, vessel_id: u32, seq: u64, stamp_ns: u64) {
        self.vessel_id = vessel_id;
        self.seq = seq;
        self.stamp_ns = stamp_ns;
    }
    fn write_body(&self, w: &mut Writer<'_>) {
        w.u64(self.sensor_seq);
        w.f32(self.yaw_rate);
        w.f32(self.surge_speed);
        w.u8(self.mode as u8);
        w.bytes([0u8; 3]);
        w.u32(self.reasons.0);
    }
    fn read_body(&mut self, r: &mut Reader<'_>) -> Result<(), WireError> {
        self.sensor_seq = r.u64();
        self.yaw_rate = r.f32();
        self.surge_speed = r.f32();
        self.mode = Mode::from_u8(r.u8()).ok_or(WireError::OutOfRange("mode"))?;
        if r.bytes::<3>() != [0; 3] {
            return Err(WireError::OutOfRange("pad"));
        }
        self.reasons = Reasons(r.u32());
        Ok(())
    }
    fn validate_fields(&self) -> Result<(), FieldError> {
        self.validate()
    }
    fn empty() -> Self {
        Self::default()
    }
}

impl WireMessage for Status {
    const KIND: Kind = Kind::Status;
    const BODY_LEN: usize = 16 + STATUS_COUNTERS * 8;
    const SCHEMA_HASH: u32 = schema_hash(
        "Status{mode:u8;pad:[u8;3];last_tick_ns,max_tick_ns,pad:u32;ticks,overruns,frames_ok,\
         frames_crc,frames_malformed,frames_invalid,frames_out_of_order,frames_missed,\
         stale_events,stuck_events,policy_non_finite,shield_overrides,failsafe_ticks,\
         contacts_rejected,tracker_overflow,missions_accepted,missions_refused,\
         frames_foreign_mission:u64}",
        &[],
    );

    fn header_fields(&self) -> (u32, u64, u64) {
        (self.vessel_id, self.seq, self.stamp_ns)
    }
    fn set_header_fields(&mut self, vessel_id: u32, seq: u64, stamp_ns: u64) {
        self.vessel_id = vessel_id;
        self.seq = seq;
        self.stamp_ns = stamp_ns;
    }
    fn write_body(&self, w: &mut Writer<'_>) {
        w.u8(self.mode as u8);
        w.bytes([0u8; 3]);
        w.u32(self.last_tick_ns);
        w.u32(self.max_tick_ns);
        w.u32(0);
        for c in self.counters() {
            w.u64(c);
        }
    }
    fn read_body(&mut self, r: &mut Reader<'_>) -> Result<(), WireError> {
        self.mode = Mode::from_u8(r.u8()).ok_or(WireError::OutOfRange("mode"))?;
        if r.bytes::<3>() != [0; 3] {
            return Err(WireError::OutOfRange("pad"));
        }
        self.last_tick_ns = r.u32();
        self.max_tick_ns = r.u32();
        if r.u32() != 0 {
            return Err(WireError::OutOfRange("pad"));
        }
        let mut c = [0u64; STATUS_COUNTERS];
        for v in &mut c {
            *v = r.u64();
        }
        self.set_counters(c);
        Ok(())
    }
    fn validate_fields(&self) -> Result<(), FieldError> {
        Ok(())
    }
    fn empty() -> Self {
        Self::default()
    }
}

/// Counters in a [`Status`] body.
const STATUS_COUNTERS: usize = 18;

impl Status {
    /// The counters in wire order.
    fn counters(&self) -> [u64; STATUS_COUNTERS] {
        [
            self.ticks,
            self.overruns,
            self.frames_ok,
            self.frames_crc,
            self.frames_malformed,
            self.frames_invalid,
            self.frames_out_of_order,
            self.frames_missed,
            self.stale_events,
            self.stuck_events,
            self.policy_non_finite,
            self.shield_overrides,
            self.failsafe_ticks,
            self.contacts_rejected,
            self.tracker_overflow,
            self.missions_accepted,
            self.missions_refused,
            self.frames_foreign_mission,
        ]
    }
    fn set_counters(&mut self, c: [u64; STATUS_COUNTERS]) {
        [
            self.ticks,
            self.overruns,
            self.frames_ok,
            self.frames_crc,
            self.frames_malformed,
            self.frames_invalid,
            self.frames_out_of_order,
            self.frames_missed,
            self.stale_events,
            self.stuck_events,
            self.policy_non_finite,
            self.shield_overrides,
            self.failsafe_ticks,
            self.contacts_rejected,
            self.tracker_overflow,
            self.missions_accepted,
            self.missions_refused,
            self.frames_foreign_mission,
        ] = c;
    }
}

impl WireMessage for Mission {
    const KIND: Kind = Kind::Mission;
    const BODY_LEN: usize = 4 * (1 + 1 + 2) + 8 * MAX_WAYPOINTS;
    const SCHEMA_HASH: u32 = schema_hash(
        "Mission{mission,route_len:u32;goal:x,y:f32;route:[{x,y:f32};W]}",
        &[MAX_WAYPOINTS],
    );

    fn header_fields(&self) -> (u32, u64, u64) {
        (self.vessel_id, self.issue, self.stamp_ns)
    }
    fn set_header_fields(&mut self, vessel_id: u32, seq: u64, stamp_ns: u64) {
        self.vessel_id = vessel_id;
        self.issue = seq;
        self.stamp_ns = stamp_ns;
    }
    fn write_body(&self, w: &mut Writer<'_>) {
        w.u32(self.mission);
        w.u32(self.route_len);
        w.f32(self.goal_x);
        w.f32(self.goal_y);
        for p in &self.route {
            w.f32(p.x);
            w.f32(p.y);
        }
    }
    fn read_body(&mut self, r: &mut Reader<'_>) -> Result<(), WireError> {
        self.mission = r.u32();
        self.route_len = r.u32();
        self.goal_x = r.f32();
        self.goal_y = r.f32();
        for p in &mut self.route {
            p.x = r.f32();
            p.y = r.f32();
        }
        Ok(())
    }
    fn validate_fields(&self) -> Result<(), FieldError> {
        self.validate()
    }
    fn empty() -> Self {
        Self::default()
    }
}
