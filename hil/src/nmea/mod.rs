//! NMEA 0183 bridge between real vessel I/O and the workspace's messages: sentences in
//! (heading, rate of turn, GNSS fix, AIS, the plotter's waypoints and route),
//! [`SensorFrame`](portpilot_protocol::SensorFrame) fields and the
//! [`Mission`](portpilot_protocol::Mission) out; [`Command`](portpilot_protocol::Command)s
//! in, autopilot sentences out.
//! Invariant: malformed input is counted (one [`NmeaCounters`] field per cause) and dropped;
//! nothing in this module panics on any byte sequence.
//!
//! # Pipeline
//!
//! ```text
//! bytes --framing::LineFramer--> lines --sentence::parse_line--> Sentence
//!   Sentence::{Hdt, Ths, Rot, Rmc} -------------------------------> own-ship state
//!   Sentence::Vdm --ais::FragmentAssembler--> payload --ais::decode_payload--> AisMessage
//!       VDM (other ships) -> target table + AIS reports;  VDO (own ship) -> own-ship fallback fix
//!   Sentence::{Ttm, Tll} -----------------------------------------> radar plots
//!   Sentence::Wpl -------------------------------------------------> waypoint table
//!   Sentence::Rte --route::RouteAssembler--> route --(WPL table, origin)--> Mission
//! NmeaBridge::fill_frame(now) -> SensorFrame (own state, contacts, radar/boundary = no return)
//! Command --autopilot::encode_command--> "$INHTC,..." (+ "$PPPLC,..." proprietary)
//! ```
//!
//! # Sentences understood (talker-agnostic: `$GPRMC`, `$GNRMC`, `$HEHDT`, `!ABVDM`, ...)
//!
//! | id  | fields used | validity |
//! |-----|-------------|----------|
//! | HDT | heading, degrees true | empty heading = not valid |
//! | THS | heading, degrees true; mode | `A` autonomous, `E` estimated, `S` simulator accepted; `M` manual, `V` not valid rejected |
//! | ROT | rate of turn, degrees/minute, `-` = bow turns to port | status `A`; `V` = not valid |
//! | RMC | UTC time, status, lat/lon, SOG (knots), COG (degrees true), date, mode | status `A` and mode not `N` |
//! | VDM / VDO | AIS radio payload, multi-fragment | message types 1, 2, 3 (class A) and 18 (class B) decoded |
//! | TTM | target number, distance, bearing (true `T` or relative `R`), distance unit (`K`, `N`, `S`), status | status `L` (lost) = not valid |
//! | TLL | target number, latitude, longitude, status | status `L` (lost) = not valid |
//! | WPL | latitude, longitude, waypoint identifier: stored in the waypoint table (64 identifiers, a new one evicts the oldest) | identifier 1..=16 bytes |
//! | RTE | sentence count and number, `c`/`w`, route identifier, waypoint identifiers: assembled in order; the complete route over known WPLs becomes the mission (last waypoint = goal, at most 16 before it) | see [`route`] |
//!
//! Any other well-formed sentence is counted as `unknown_sentence`; decoded AIS messages of
//! other types as `ais_unsupported_type` (neither is an error of the stream, both are
//! dropped). Well-formed sentences whose own status flags say "invalid" are counted as
//! `not_valid` and change nothing.
//!
//! # Conventions
//!
//! NMEA headings and courses are degrees **clockwise from true north**; the workspace's
//! heading `psi` is radians **counter-clockwise from east** (`psi = pi/2 - deg.to_radians()`,
//! via [`portpilot_protocol::frame`]). NMEA rate of turn is degrees per minute with positive
//! = turning to starboard (heading increasing); the workspace's yaw rate is rad/s positive
//! counter-clockwise, so `r = -rot_deg_min.to_radians() / 60`. Positions go through the
//! map's [`GeoOrigin`](portpilot_protocol::geo::GeoOrigin) to local metres (x east, y north).
//! Speeds in knots are converted with 1 kn = 1852 m / 3600 s.
//!
//! The framing, parsing and AIS layers are public so a recorder or a test can use them on
//! their own; [`NmeaBridge`] composes them.

pub mod ais;
pub mod autopilot;
pub mod bridge;
pub mod framing;
pub mod route;
pub mod sentence;

pub use ais::{AisMessage, AisPosition};
pub use autopilot::{AutopilotConfig, EncodeError, encode_command, encode_htc, encode_setpoint};
pub use bridge::{AisTarget, FrameStatus, NmeaBridge, NmeaConfig};
pub use framing::LineFramer;
pub use route::{MAX_ROUTE_WAYPOINTS, MAX_STORED_WAYPOINTS, RouteError};
pub use sentence::{Rejection, Rte, Sentence, parse_line};

/// Metres per second in one knot (1852 m per hour).
pub const KNOT_M_S: f64 = 1852.0 / 3600.0;

/// Counters of everything the bridge received and everything it dropped, one field per
/// rejection cause. Every dropped sentence increments exactly one rejection field.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NmeaCounters {
    /// Bytes fed to the framer.
    pub bytes_in: u64,
    /// Sentences that passed every check and were applied. An AIS fragment counts here
    /// when the assembler accepts it; if its message is later abandoned, that counts one
    /// `ais_fragment_error` as well. Likewise an RTE sentence counts here when the route
    /// assembler accepts it; the sentence that completes a refused route does not (it
    /// counts one `route_*` field), and an abandoned route counts one
    /// `route_sequence_error`.
    pub sentences_ok: u64,
    /// Bytes outside any sentence (before a `$`/`!`/`\` start delimiter); not a rejection.
    pub garbage_bytes: u64,
    /// Sentences longer than the configured maximum line length.
    pub overlong: u64,
    /// Sentences cut short: a new start delimiter arrived before the line ended, or a tag
    /// block was not followed by a sentence.
    pub truncated: u64,
    /// Sentences containing a byte outside printable ASCII or a malformed address field.
    pub bad_character: u64,
    /// Sentences without a `*hh` checksum (when checksums are required).
    pub missing_checksum: u64,
    /// Sentences whose checksum did not match or was not two hex digits at the line's end.
    pub bad_checksum: u64,
    /// Sentences whose NMEA 4 tag block (`\...*hh\`) was malformed or failed its checksum.
    pub bad_tag_block: u64,
    /// Well-formed sentences of a type the bridge does not use (proprietary included).
    pub unknown_sentence: u64,
    /// Sentences with a field that does not parse or is out of range (or too few fields).
    pub unparsable_field: u64,
    /// Well-formed sentences whose own status says the data is not valid.
    pub not_valid: u64,
    /// AIS fragment sequence errors: an orphan or out-of-order fragment, an inconsistent
    /// fragment count, or an incomplete message abandoned (superseded or timed out).
    pub ais_fragment_error: u64,
    /// AIS payloads with an invalid armouring character, bad fill bits, or too few bits
    /// for their message type.
    pub ais_payload_error: u64,
    /// Decoded AIS messages of a type the bridge does not use (not a rejection of the stream).
    pub ais_unsupported_type: u64,
    /// AIS position reports without a usable position (lat 91 / lon 181); not applied.
    pub ais_no_position: u64,
    /// AIS targets evicted from the full table to admit a new one (oldest report first).
    pub ais_targets_evicted: u64,
    /// AIS position reports without a speed over ground; not put into frames.
    pub ais_no_motion: u64,
    /// Contacts (AIS reports, radar targets) that did not fit into one frame.
    pub contacts_dropped: u64,
    /// WPL waypoints evicted from the full table (oldest received first) to store a new
    /// identifier; not a rejection.
    pub waypoints_evicted: u64,
    /// RTE sequence errors, one per fault: a sentence out of order, of another route
    /// (identifier, `c`/`w` mode or sentence count) than the one being assembled, or with
    /// no route pending (the pending route, if any, is dropped with it); or an unfinished
    /// route abandoned (superseded by a new sentence 1, or timed out).
    pub route_sequence_error: u64,
    /// Complete routes refused because they name a waypoint no WPL has given.
    pub route_unknown_waypoint: u64,
    /// Complete routes refused for naming more than
    /// [`MAX_ROUTE_WAYPOINTS`](route::MAX_ROUTE_WAYPOINTS) waypoints.
    pub route_too_long: u64,
    /// Complete routes refused because a waypoint lies outside the frames' envelope
    /// ([`MAX_ABS_POSITION_M`](portpilot_protocol::messages::MAX_ABS_POSITION_M) from the
    /// map origin, either axis).
    pub route_out_of_envelope: u64,
    /// Complete routes that became the mission (a new mission issued); not a rejection.
    pub routes_accepted: u64,
    /// Complete routes identical to the current mission's (re-sent): no new mission; not
    /// a rejection.
    pub routes_unchanged: u64,
}

impl NmeaCounters {
    /// Sentences (or AIS messages) dropped as malformed: the sum of every rejection field.
    /// `not_valid`, `unknown_sentence` and `ais_unsupported_type` are well-formed input and
    /// are not included; refused routes (the `route_*` fields) are.
    pub fn malformed(&self) -> u64 {
        self.overlong
            + self.truncated
            + self.bad_character
            + self.missing_checksum
            + self.bad_checksum
            + self.bad_tag_block
            + self.unparsable_field
            + self.ais_fragment_error
            + self.ais_payload_error
            + self.route_sequence_error
            + self.route_unknown_waypoint
            + self.route_too_long
            + self.route_out_of_envelope
    }

    /// Increments the field that counts `why`.
    pub fn count(&mut self, why: Rejection) {
        let field = match why {
            Rejection::BadCharacter => &mut self.bad_character,
            Rejection::MissingChecksum => &mut self.missing_checksum,
            Rejection::BadChecksum => &mut self.bad_checksum,
            Rejection::BadTagBlock => &mut self.bad_tag_block,
            Rejection::UnknownSentence => &mut self.unknown_sentence,
            Rejection::UnparsableField => &mut self.unparsable_field,
            Rejection::NotValid => &mut self.not_valid,
        };
        *field += 1;
    }
}
