//! [`Command`] -> autopilot sentences. Invariant: every sentence written carries a correct
//! checksum and ends in CR LF; an invalid command writes nothing.
//!
//! # Chosen sentence: HTC (heading/track control command)
//!
//! IEC 61162-1 / NMEA 0183 v3+ `$--HTC` is the command an external system sends to a
//! heading/track controller; `$--HTD` has the same fields plus status and is the
//! controller's *report* back, so HTC is the one to send. It is the only standard
//! autopilot sentence with both a heading-to-steer and a commanded rate of turn; `APB`
//! (heading-to-steer to a waypoint) has no rate and assumes waypoint steering. Fields
//! written (empty = null field, "not commanded"):
//!
//! ```text
//! $INHTC,V,,,H,T,,,,ROT,HTS,,,T*hh
//!        1 2 3 4 5 6 7 8 9  10 ...13
//! 1  override            V   (manual override not in use: the autopilot steers)
//! 2  rudder angle        -   3 rudder direction  -
//! 4  steering mode       H   (heading control, external command)
//! 5  turn mode           T   (turn-rate controlled; N when no rate is commanded)
//! 6  rudder limit        -   7 off-heading limit -   8 radius of turn -
//! 9  rate of turn        |yaw_rate| in deg/min, one decimal (null when |r| < 0.01 deg/s)
//! 10 heading-to-steer    degrees true, [0, 360), one decimal
//! 11 off-track limit     -   12 commanded track  -
//! 13 heading reference   T   (true)
//! ```
//!
//! Heading-to-steer turns the workspace's rate demand into a heading demand:
//! `psi_hts = psi + clamp(yaw_rate * lookahead_s, +-max_offset_deg)`, then
//! `hts_deg = (90 deg - psi_hts) mod 360` (`psi` rad CCW from east -> degrees clockwise
//! from true north). A starboard turn (negative yaw rate) therefore *increases* the
//! compass heading-to-steer, as a helmsman expects. The lookahead (default 2 s, four
//! ticks) keeps the setpoint ahead of the vessel between commands so a turn does not
//! stall when a sentence is late, and bounds how far an autopilot that keeps its last
//! setpoint can turn after commands stop (2 s x 0.35 rad/s = 40 deg at the default
//! limits). The rate field is unsigned: the turn direction is the sign of the offset.
//!
//! HTC carries no speed. The surge demand goes in a proprietary companion sentence (the
//! manufacturer mnemonic `PPL` is this project's, not an NMEA-registered code):
//!
//! ```text
//! $PPPLC,<yaw_rate rad/s, CCW +, 4 decimals>,<surge m/s, 3 decimals>,<mode A|S|F>,<command seq>*hh
//! ```
//!
//! where the mode is `A` autonomous, `S` shield override, `F` failsafe. A vessel computer
//! that speaks it gets the exact `Command`; a plain autopilot ignores it.

use core::fmt::Write as _;

use portpilot_protocol::frame::{compass_deg_from_heading, wrap_pi};
use portpilot_protocol::messages::{Command, FieldError, Mode};

use super::sentence::checksum;

/// Autopilot-sentence parameters (meaning, unit, default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotConfig {
    /// Talker id of the HTC sentence, two uppercase ASCII letters. Default `IN`
    /// (integrated navigation).
    pub talker: [u8; 2],
    /// Time the demanded yaw rate is projected ahead to form the heading-to-steer, s.
    /// Default 2.0.
    pub lookahead_s: f32,
    /// Largest heading-to-steer offset from the current heading, degrees. Default 90.
    pub max_offset_deg: f32,
    /// Also write the proprietary `$PPPLC` setpoint sentence (surge demand). Default `true`.
    pub setpoint_sentence: bool,
}

impl Default for AutopilotConfig {
    fn default() -> Self {
        Self {
            talker: *b"IN",
            lookahead_s: 2.0,
            max_offset_deg: 90.0,
            setpoint_sentence: true,
        }
    }
}

/// Why a command was not encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The command failed `Command::validate`.
    InvalidCommand(FieldError),
    /// The current heading is NaN or infinite.
    NonFiniteHeading,
    /// The configured talker is not two uppercase ASCII letters.
    BadTalker,
    /// The configured lookahead or offset limit is negative or not finite.
    BadConfig,
}

/// The heading-to-steer, radians CCW from east in `(-pi, pi]`: the current heading `psi`
/// plus the demanded yaw rate held for the lookahead, the offset clamped to
/// `max_offset_deg`.
pub fn heading_to_steer(psi: f32, yaw_rate: f32, cfg: &AutopilotConfig) -> f32 {
    let limit = cfg.max_offset_deg.to_radians();
    let offset = (yaw_rate * cfg.lookahead_s).clamp(-limit, limit);
    wrap_pi(psi + offset)
}

/// A compass angle in degrees rounded to one decimal and wrapped to `[0, 360)`.
fn compass_tenths(deg: f32) -> f32 {
    let d = (deg * 10.0).round() / 10.0;
    if d >= 360.0 { d - 360.0 } else { d.max(0.0) }
}

/// Appends `*hh\r\n` to the sentence that starts at byte `start` of `out` (its `$`).
fn finish(out: &mut String, start: usize) {
    let cs = checksum(out.as_bytes().get(start + 1..).unwrap_or_default());
    let _ = write!(out, "*{cs:02X}\r\n");
}

fn check(cmd: &Command, psi: f32, cfg: &AutopilotConfig) -> Result<(), EncodeError> {
    cmd.validate().map_err(EncodeError::InvalidCommand)?;
    if !psi.is_finite() {
        return Err(EncodeError::NonFiniteHeading);
    }
    if !cfg.talker.iter().all(u8::is_ascii_uppercase) {
        return Err(EncodeError::BadTalker);
    }
    let non_negative = |v: f32| v.is_finite() && v >= 0.0;
    if !(non_negative(cfg.lookahead_s) && non_negative(cfg.max_offset_deg)) {
        return Err(EncodeError::BadConfig);
    }
    Ok(())
}

/// Appends the HTC sentence for `cmd` at current heading `psi` (rad CCW from east).
pub fn encode_htc(
    cmd: &Command,
    psi: f32,
    cfg: &AutopilotConfig,
    out: &mut String,
) -> Result<(), EncodeError> {
    check(cmd, psi, cfg)?;
    let hts = compass_tenths(compass_deg_from_heading(heading_to_steer(
        psi,
        cmd.yaw_rate,
        cfg,
    )));
    let rot_deg_min = cmd.yaw_rate.abs().to_degrees() * 60.0;
    let start = out.len();
    let [t0, t1] = cfg.talker;
    let _ = write!(out, "${}{}HTC,V,,,H,", char::from(t0), char::from(t1));
    if rot_deg_min >= 0.6 {
        let _ = write!(out, "T,,,,{rot_deg_min:.1},");
    } else {
        out.push_str("N,,,,,");
    }
    let _ = write!(out, "{hts:.1},,,T");
    finish(out, start);
    Ok(())
}

/// Appends the proprietary `$PPPLC` setpoint sentence for `cmd` (module docs).
pub fn encode_setpoint(cmd: &Command, out: &mut String) -> Result<(), EncodeError> {
    cmd.validate().map_err(EncodeError::InvalidCommand)?;
    let mode = match cmd.mode {
        Mode::Autonomous => 'A',
        Mode::ShieldOverride => 'S',
        Mode::Failsafe => 'F',
    };
    let start = out.len();
    let _ = write!(
        out,
        "$PPPLC,{:.4},{:.3},{mode},{}",
        cmd.yaw_rate + 0.0,
        cmd.surge_speed + 0.0,
        cmd.seq
    );
    finish(out, start);
    Ok(())
}

/// Appends every sentence for `cmd`: HTC, then `$PPPLC` when enabled. On error nothing
/// is appended.
pub fn encode_command(
    cmd: &Command,
    psi: f32,
    cfg: &AutopilotConfig,
    out: &mut String,
) -> Result<(), EncodeError> {
    check(cmd, psi, cfg)?;
    encode_htc(cmd, psi, cfg, out)?;
    if cfg.setpoint_sentence {
        encode_setpoint(cmd, out)?;
    }
    Ok(())
}
