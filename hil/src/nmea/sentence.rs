//! One NMEA 0183 line -> one typed [`Sentence`]: character check, optional NMEA 4 tag
//! block, `*hh` checksum, talker-agnostic address, and the fields of HDT, THS, ROT, RMC,
//! VDM/VDO, the radar's target sentences TTM and TLL, and the voyage plan's WPL and RTE.
//! Invariant: every failure is a [`Rejection`] naming its cause; no panics, no allocation
//! (fields are borrowed from the line).

/// Longest waypoint or route identifier accepted (WPL, RTE), bytes; a longer one is an
/// unparsable field. Chart plotters name waypoints with a few characters (`001`,
/// `FAIRWY3`); 16 leave room and keep the bridge's waypoint table fixed-size.
pub const MAX_IDENT_LEN: usize = 16;

/// Why a line was dropped (each maps to one [`NmeaCounters`](super::NmeaCounters) field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// A byte outside printable ASCII, or a malformed address field.
    BadCharacter,
    /// No `*hh` checksum although checksums are required.
    MissingChecksum,
    /// The checksum did not match, or was not two hex digits ending the line.
    BadChecksum,
    /// The NMEA 4 tag block was malformed or failed its own checksum.
    BadTagBlock,
    /// A well-formed sentence of a type this module does not use.
    UnknownSentence,
    /// A field that does not parse or is out of range, or too few fields.
    UnparsableField,
    /// The sentence's own status says its data is not valid.
    NotValid,
}

/// THS mode indicator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThsMode {
    /// `A`: autonomous (a measured heading).
    Autonomous,
    /// `E`: estimated (dead reckoning).
    Estimated,
    /// `S`: simulator.
    Simulator,
}

/// UTC time of day from RMC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcTime {
    /// Hour, 0..=23.
    pub hour: u8,
    /// Minute, 0..=59.
    pub minute: u8,
    /// Seconds with fraction, `[0, 61)` (60 for a leap second).
    pub second: f64,
}

/// UTC date from RMC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtcDate {
    /// Full year (two-digit years 80..99 are 1980..1999, 00..79 are 2000..2079).
    pub year: u16,
    /// Month, 1..=12.
    pub month: u8,
    /// Day, 1..=31.
    pub day: u8,
}

/// A valid RMC (recommended minimum GNSS data). Sentences with status `V` or mode `N`
/// are rejected as [`Rejection::NotValid`] before this is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time of the fix, if present.
    pub time: Option<UtcTime>,
    /// Latitude, degrees north (negative south).
    pub lat_deg: f64,
    /// Longitude, degrees east (negative west).
    pub lon_deg: f64,
    /// Speed over ground, knots, if present.
    pub sog_kn: Option<f64>,
    /// Course over ground, degrees true (clockwise from north), if present.
    pub cog_deg: Option<f64>,
    /// UTC date of the fix, if present.
    pub date: Option<UtcDate>,
    /// Mode indicator (NMEA 2.3+): `A`, `D`, `E`, `F`, `R`, `S`, ... if present.
    pub mode: Option<u8>,
}

/// One AIS radio fragment (`!--VDM` from other stations, `!--VDO` own ship).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VdmFragment<'a> {
    /// `true` for VDO (the own ship's transponder), `false` for VDM.
    pub own: bool,
    /// Total fragments of the message, 1..=9.
    pub count: u8,
    /// This fragment's number, 1..=count.
    pub number: u8,
    /// Sequential message id 0..=9 linking the fragments of a multi-fragment message.
    pub seq_id: Option<u8>,
    /// Radio channel (`A`, `B`, `1`, `2`), if given.
    pub channel: Option<u8>,
    /// Armoured 6-bit payload characters.
    pub payload: &'a [u8],
    /// Fill bits appended to the payload to reach a multiple of 6, 0..=5.
    pub fill_bits: u8,
}

/// One RTE sentence: a part of a route's ordered list of waypoint identifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rte<'a> {
    /// Sentences the route is sent in, 1..=99.
    pub total: u8,
    /// This sentence's number, 1..=`total`.
    pub number: u8,
    /// `w`: the working route (the one being navigated); `c`: a complete route.
    pub working: bool,
    /// The route identifier (may be empty), at most [`MAX_IDENT_LEN`] bytes.
    pub route_id: &'a [u8],
    /// This sentence's waypoint identifiers as sent, comma-separated: at least one, each
    /// 1..=[`MAX_IDENT_LEN`] bytes. Iterate them with [`Rte::waypoints`].
    pub waypoint_list: &'a [u8],
}

impl<'a> Rte<'a> {
    /// This sentence's waypoint identifiers, in route order.
    pub fn waypoints(&self) -> impl Iterator<Item = &'a [u8]> + use<'a> {
        self.waypoint_list.split(is_comma)
    }
}

/// A parsed sentence of a type the bridge uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence<'a> {
    /// HDT: true heading, degrees clockwise from north.
    Hdt {
        /// Heading, degrees true, `[0, 360)`.
        heading_deg: f64,
    },
    /// THS: true heading and status (mode `M` and `V` are rejected as not valid).
    Ths {
        /// Heading, degrees true, `[0, 360)`.
        heading_deg: f64,
        /// Mode indicator.
        mode: ThsMode,
    },
    /// ROT: rate of turn, degrees per minute, positive = bow turns to starboard.
    Rot {
        /// Rate of turn, degrees per minute (`-` = to port).
        rate_deg_min: f64,
    },
    /// RMC: a valid GNSS fix.
    Rmc(Rmc),
    /// VDM/VDO: one AIS fragment.
    Vdm(VdmFragment<'a>),
    /// TTM: a radar (ARPA) target's range and bearing from the own ship. Lost targets
    /// (status `L`) are rejected as [`Rejection::NotValid`].
    Ttm {
        /// Target number, 0..=999.
        target: u16,
        /// Distance from the own ship, m (converted from the sentence's unit).
        distance_m: f64,
        /// Bearing from the own ship, degrees, `[0, 360)`.
        bearing_deg: f64,
        /// The bearing is relative to the bow (`R`), not true (`T`).
        relative: bool,
    },
    /// TLL: a radar (ARPA) target's latitude and longitude. Lost targets (status `L`)
    /// are rejected as [`Rejection::NotValid`].
    Tll {
        /// Target number, 0..=999.
        target: u16,
        /// Latitude, degrees north.
        lat_deg: f64,
        /// Longitude, degrees east.
        lon_deg: f64,
    },
    /// WPL: a named waypoint's latitude and longitude.
    Wpl {
        /// The waypoint identifier, 1..=[`MAX_IDENT_LEN`] bytes.
        id: &'a [u8],
        /// Latitude, degrees north.
        lat_deg: f64,
        /// Longitude, degrees east.
        lon_deg: f64,
    },
    /// RTE: one sentence of a route (waypoint identifiers in order).
    Rte(Rte<'a>),
}

/// XOR of every byte: the NMEA checksum of the bytes between the start delimiter and `*`.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0u8, |acc, &b| acc ^ b)
}

/// An uppercase hex digit's value. NMEA 0183 writes checksums as `0-9`, `A-F`; lowercase
/// is refused so that every single-bit error in a sentence (the checksum included) is
/// detected: `A`..`F` and `a`..`f` differ in one bit.
fn hex_value(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Splits `body*hh` into `body` and checks the checksum: `Ok(body)` without the `*hh`.
fn verify_checksum(data: &[u8], require: bool) -> Result<&[u8], Rejection> {
    match data.iter().rposition(|&b| b == b'*') {
        None if require => Err(Rejection::MissingChecksum),
        None => Ok(data),
        Some(star) => {
            let (body, tail) = data.split_at(star);
            match tail {
                [_, h, l] => match (hex_value(*h), hex_value(*l)) {
                    (Some(h), Some(l)) if (h << 4 | l) == checksum(body) => Ok(body),
                    _ => Err(Rejection::BadChecksum),
                },
                _ => Err(Rejection::BadChecksum),
            }
        }
    }
}

/// Checks a tag block `\content*hh\` (the content's checksum is required) and returns the
/// rest of the line after it.
fn strip_tag_block(line: &[u8]) -> Result<&[u8], Rejection> {
    let Some(inner) = line.strip_prefix(b"\\") else {
        return Ok(line);
    };
    let Some(close) = inner.iter().position(|&b| b == b'\\') else {
        return Err(Rejection::BadTagBlock);
    };
    let (tag, rest) = inner.split_at(close);
    let rest = rest.get(1..).unwrap_or_default();
    match verify_checksum(tag, true) {
        Ok(_) => Ok(rest),
        Err(_) => Err(Rejection::BadTagBlock),
    }
}

/// Comma-separated fields of a sentence body (after the address field).
struct Fields<'a> {
    it: core::slice::Split<'a, u8, fn(&u8) -> bool>,
}

fn is_comma(b: &u8) -> bool {
    *b == b','
}

impl<'a> Fields<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self {
            it: data.split(is_comma as fn(&u8) -> bool),
        }
    }
    /// The next field; a missing field is an error.
    fn next(&mut self) -> Result<&'a [u8], Rejection> {
        self.it.next().ok_or(Rejection::UnparsableField)
    }
    /// The next field, or an empty slice when the sentence has no more fields.
    fn next_opt(&mut self) -> &'a [u8] {
        self.it.next().unwrap_or_default()
    }
}

/// A decimal number made only of digits, at most one `.`, and an optional leading sign
/// (no exponents, no `inf`/`nan`). `Ok(None)` for an empty field.
pub fn parse_decimal(f: &[u8]) -> Result<Option<f64>, Rejection> {
    if f.is_empty() {
        return Ok(None);
    }
    let digits = match f {
        [b'-' | b'+', rest @ ..] => rest,
        _ => f,
    };
    let dots = digits.iter().filter(|&&b| b == b'.').count();
    if digits.is_empty()
        || dots > 1
        || !digits.iter().any(u8::is_ascii_digit)
        || !digits.iter().all(|&b| b.is_ascii_digit() || b == b'.')
    {
        return Err(Rejection::UnparsableField);
    }
    let s = core::str::from_utf8(f).map_err(|_| Rejection::UnparsableField)?;
    s.parse::<f64>()
        .map(Some)
        .map_err(|_| Rejection::UnparsableField)
}

fn parse_uint(f: &[u8]) -> Result<u32, Rejection> {
    if f.is_empty() || f.len() > 9 || !f.iter().all(u8::is_ascii_digit) {
        return Err(Rejection::UnparsableField);
    }
    Ok(f.iter()
        .fold(0u32, |acc, &b| acc * 10 + u32::from(b - b'0')))
}

fn two_digits(f: &[u8]) -> Result<u8, Rejection> {
    match f {
        [a, b] if a.is_ascii_digit() && b.is_ascii_digit() => Ok((a - b'0') * 10 + (b - b'0')),
        _ => Err(Rejection::UnparsableField),
    }
}

fn heading_field(f: &[u8]) -> Result<Option<f64>, Rejection> {
    match parse_decimal(f)? {
        Some(h) if (0.0..=360.0).contains(&h) => Ok(Some(if h >= 360.0 { 0.0 } else { h })),
        Some(_) => Err(Rejection::UnparsableField),
        None => Ok(None),
    }
}

fn single_char(f: &[u8]) -> Result<Option<u8>, Rejection> {
    match f {
        [] => Ok(None),
        [c] => Ok(Some(*c)),
        _ => Err(Rejection::UnparsableField),
    }
}

/// `ddmm.mmmm` (latitude, `deg_digits = 2`) or `dddmm.mmmm` (longitude, 3) with its
/// hemisphere letter, to signed degrees.
fn parse_coordinate(
    f: &[u8],
    hemi: &[u8],
    deg_digits: usize,
    pos: u8,
    neg: u8,
) -> Result<f64, Rejection> {
    if f.len() < deg_digits + 2 || !f.iter().take(deg_digits).all(u8::is_ascii_digit) {
        return Err(Rejection::UnparsableField);
    }
    let (d, m) = f.split_at(deg_digits);
    let deg = f64::from(parse_uint(d)?);
    let min = parse_decimal(m)?.ok_or(Rejection::UnparsableField)?;
    if !(0.0..60.0).contains(&min) || m.first() == Some(&b'-') || m.first() == Some(&b'+') {
        return Err(Rejection::UnparsableField);
    }
    let v = deg + min / 60.0;
    let limit = if deg_digits == 2 { 90.0 } else { 180.0 };
    if v > limit {
        return Err(Rejection::UnparsableField);
    }
    match hemi {
        [c] if *c == pos => Ok(v),
        [c] if *c == neg => Ok(-v),
        _ => Err(Rejection::UnparsableField),
    }
}

fn parse_time(f: &[u8]) -> Result<Option<UtcTime>, Rejection> {
    if f.is_empty() {
        return Ok(None);
    }
    if f.len() < 6 {
        return Err(Rejection::UnparsableField);
    }
    let (hm, s) = f.split_at(4);
    let hour = two_digits(hm.get(..2).unwrap_or_default())?;
    let minute = two_digits(hm.get(2..).unwrap_or_default())?;
    let second = parse_decimal(s)?.ok_or(Rejection::UnparsableField)?;
    if hour > 23
        || minute > 59
        || !(0.0..61.0).contains(&second)
        || !s[..2.min(s.len())].iter().all(u8::is_ascii_digit)
    {
        return Err(Rejection::UnparsableField);
    }
    Ok(Some(UtcTime {
        hour,
        minute,
        second,
    }))
}

fn parse_date(f: &[u8]) -> Result<Option<UtcDate>, Rejection> {
    match f {
        [] => Ok(None),
        [d0, d1, m0, m1, y0, y1] => {
            let day = two_digits(&[*d0, *d1])?;
            let month = two_digits(&[*m0, *m1])?;
            let yy = u16::from(two_digits(&[*y0, *y1])?);
            if !(1..=31).contains(&day) || !(1..=12).contains(&month) {
                return Err(Rejection::UnparsableField);
            }
            let year = if yy >= 80 { 1900 + yy } else { 2000 + yy };
            Ok(Some(UtcDate { year, month, day }))
        }
        _ => Err(Rejection::UnparsableField),
    }
}

fn parse_hdt(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let h = heading_field(f.next()?)?;
    let t = f.next_opt();
    if !(t.is_empty() || t == b"T") {
        return Err(Rejection::UnparsableField);
    }
    match h {
        Some(heading_deg) => Ok(Sentence::Hdt { heading_deg }),
        None => Err(Rejection::NotValid),
    }
}

fn parse_ths(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let h = heading_field(f.next()?)?;
    let mode = match single_char(f.next()?)? {
        Some(b'A') => ThsMode::Autonomous,
        Some(b'E') => ThsMode::Estimated,
        Some(b'S') => ThsMode::Simulator,
        Some(b'M' | b'V') => return Err(Rejection::NotValid),
        _ => return Err(Rejection::UnparsableField),
    };
    match h {
        Some(heading_deg) => Ok(Sentence::Ths { heading_deg, mode }),
        None => Err(Rejection::NotValid),
    }
}

fn parse_rot(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let rate = parse_decimal(f.next()?)?;
    let status = single_char(f.next()?)?;
    if rate.is_some_and(|r| r.abs() > 9999.9) {
        return Err(Rejection::UnparsableField);
    }
    match (rate, status) {
        (Some(rate_deg_min), Some(b'A')) => Ok(Sentence::Rot { rate_deg_min }),
        (_, Some(b'V')) | (None, Some(b'A')) => Err(Rejection::NotValid),
        _ => Err(Rejection::UnparsableField),
    }
}

fn parse_rmc(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let time = parse_time(f.next()?)?;
    let status = single_char(f.next()?)?;
    let (lat, ns, lon, ew) = (f.next()?, f.next()?, f.next()?, f.next()?);
    let sog = parse_decimal(f.next()?)?;
    let cog = heading_field(f.next()?)?;
    let date = parse_date(f.next()?)?;
    let _magvar = parse_decimal(f.next_opt())?;
    let _magvar_dir = f.next_opt();
    let mode = single_char(f.next_opt())?;
    match status {
        Some(b'A') => {}
        Some(b'V') => return Err(Rejection::NotValid),
        _ => return Err(Rejection::UnparsableField),
    }
    if mode == Some(b'N') {
        return Err(Rejection::NotValid);
    }
    if sog.is_some_and(|s| !(0.0..=9999.9).contains(&s)) {
        return Err(Rejection::UnparsableField);
    }
    let lat_deg = parse_coordinate(lat, ns, 2, b'N', b'S')?;
    let lon_deg = parse_coordinate(lon, ew, 3, b'E', b'W')?;
    Ok(Sentence::Rmc(Rmc {
        time,
        lat_deg,
        lon_deg,
        sog_kn: sog,
        cog_deg: cog,
        date,
        mode,
    }))
}

fn parse_vdm(mut f: Fields<'_>, own: bool) -> Result<Sentence<'_>, Rejection> {
    let count = parse_uint(f.next()?)?;
    let number = parse_uint(f.next()?)?;
    let seq = f.next()?;
    let channel = single_char(f.next()?)?;
    let payload = f.next()?;
    let fill = parse_uint(f.next()?)?;
    if !(1..=9).contains(&count) || !(1..=count).contains(&number) || fill > 5 {
        return Err(Rejection::UnparsableField);
    }
    let seq_id = match seq {
        [] => None,
        [d] if d.is_ascii_digit() => Some(d - b'0'),
        _ => return Err(Rejection::UnparsableField),
    };
    if payload.is_empty() {
        return Err(Rejection::UnparsableField);
    }
    Ok(Sentence::Vdm(VdmFragment {
        own,
        count: count as u8,
        number: number as u8,
        seq_id,
        channel,
        payload,
        fill_bits: fill as u8,
    }))
}

/// The target-status field of TTM and TLL: `T` tracking, `Q` acquiring, `L` lost (not
/// valid); empty is taken as tracking.
fn target_status(f: &[u8]) -> Result<(), Rejection> {
    match single_char(f)? {
        None | Some(b'T' | b'Q') => Ok(()),
        Some(b'L') => Err(Rejection::NotValid),
        Some(_) => Err(Rejection::UnparsableField),
    }
}

fn target_number(f: &[u8]) -> Result<u16, Rejection> {
    let n = parse_uint(f)?;
    u16::try_from(n)
        .ok()
        .filter(|&n| n <= 999)
        .ok_or(Rejection::UnparsableField)
}

/// `$--TTM,nn,dist,brg,T|R,spd,crs,T|R,dcpa,tcpa,K|N|S,name,status,ref,time,acq`.
fn parse_ttm(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let target = target_number(f.next()?)?;
    let dist = parse_decimal(f.next()?)?;
    let bearing = heading_field(f.next()?)?;
    let relative = match single_char(f.next()?)? {
        Some(b'T') => false,
        Some(b'R') => true,
        _ => return Err(Rejection::UnparsableField),
    };
    let _speed = parse_decimal(f.next()?)?;
    let _course = heading_field(f.next()?)?;
    let _course_ref = single_char(f.next()?)?;
    let _dcpa = parse_decimal(f.next()?)?;
    let _tcpa = parse_decimal(f.next()?)?;
    let unit = match single_char(f.next()?)? {
        Some(b'K') => 1000.0,
        Some(b'N') => 1852.0,
        Some(b'S') => 1609.344,
        _ => return Err(Rejection::UnparsableField),
    };
    let _name = f.next_opt();
    target_status(f.next_opt())?;
    match (dist, bearing) {
        (Some(d), Some(bearing_deg)) if (0.0..=1000.0).contains(&d) => Ok(Sentence::Ttm {
            target,
            distance_m: d * unit,
            bearing_deg,
            relative,
        }),
        (Some(_), Some(_)) => Err(Rejection::UnparsableField),
        _ => Err(Rejection::NotValid),
    }
}

/// `$--TLL,nn,lat,N|S,lon,E|W,name,time,status,ref`.
fn parse_tll(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let target = target_number(f.next()?)?;
    let (lat, ns, lon, ew) = (f.next()?, f.next()?, f.next()?, f.next()?);
    let _name = f.next_opt();
    let _time = parse_time(f.next_opt())?;
    target_status(f.next_opt())?;
    Ok(Sentence::Tll {
        target,
        lat_deg: parse_coordinate(lat, ns, 2, b'N', b'S')?,
        lon_deg: parse_coordinate(lon, ew, 3, b'E', b'W')?,
    })
}

/// A waypoint or route identifier: at most [`MAX_IDENT_LEN`] bytes, empty only if
/// `allow_empty`.
fn ident(f: &[u8], allow_empty: bool) -> Result<&[u8], Rejection> {
    if f.len() > MAX_IDENT_LEN || (f.is_empty() && !allow_empty) {
        return Err(Rejection::UnparsableField);
    }
    Ok(f)
}

/// `$--WPL,lat,N|S,lon,E|W,id`.
fn parse_wpl(mut f: Fields<'_>) -> Result<Sentence<'_>, Rejection> {
    let (lat, ns, lon, ew) = (f.next()?, f.next()?, f.next()?, f.next()?);
    let id = ident(f.next()?, false)?;
    Ok(Sentence::Wpl {
        id,
        lat_deg: parse_coordinate(lat, ns, 2, b'N', b'S')?,
        lon_deg: parse_coordinate(lon, ew, 3, b'E', b'W')?,
    })
}

/// `$--RTE,total,number,c|w,route id,wpt id,...,wpt id` (the fields after the address).
fn parse_rte(fields: &[u8]) -> Result<Sentence<'_>, Rejection> {
    let mut it = fields.splitn(5, is_comma);
    let mut next = || it.next().ok_or(Rejection::UnparsableField);
    let (total, number, mode, route_id) = (next()?, next()?, next()?, next()?);
    let waypoint_list = next()?;
    let total = parse_uint(total)?;
    let number = parse_uint(number)?;
    if !(1..=99).contains(&total) || !(1..=total).contains(&number) {
        return Err(Rejection::UnparsableField);
    }
    let working = match mode {
        b"c" | b"C" => false,
        b"w" | b"W" => true,
        _ => return Err(Rejection::UnparsableField),
    };
    let route_id = ident(route_id, true)?;
    for w in waypoint_list.split(is_comma) {
        ident(w, false)?;
    }
    Ok(Sentence::Rte(Rte {
        total: total as u8,
        number: number as u8,
        working,
        route_id,
        waypoint_list,
    }))
}

/// Parses one framed line (optional tag block, then `$...` or `!...`, no terminator).
///
/// Checks, in order: printable ASCII only ([`Rejection::BadCharacter`]); the tag block
/// ([`Rejection::BadTagBlock`]); the checksum ([`Rejection::MissingChecksum`] only when
/// `require_checksum`, [`Rejection::BadChecksum`]); the address (`$` + 2-letter talker +
/// 3-letter id, or `$P...` proprietary, which is unknown); the fields.
pub fn parse_line(line: &[u8], require_checksum: bool) -> Result<Sentence<'_>, Rejection> {
    if !line.iter().all(|&b| (0x20..0x7f).contains(&b)) {
        return Err(Rejection::BadCharacter);
    }
    let sentence = strip_tag_block(line)?;
    let (start, data) = match sentence.split_first() {
        Some((&s @ (b'$' | b'!'), rest)) => (s, rest),
        _ => return Err(Rejection::BadCharacter),
    };
    let body = verify_checksum(data, require_checksum)?;
    let (address, fields) = match body.iter().position(|&b| b == b',') {
        Some(i) => (&body[..i], &body[i + 1..]),
        None => (body, &body[body.len()..]),
    };
    if address.is_empty()
        || !address
            .iter()
            .all(|&b| b.is_ascii_uppercase() || b.is_ascii_digit())
    {
        return Err(Rejection::BadCharacter);
    }
    if address.first() == Some(&b'P') || address.len() != 5 {
        return Err(Rejection::UnknownSentence);
    }
    let id = &address[2..];
    let f = Fields::new(fields);
    match (start, id) {
        (b'$', b"HDT") => parse_hdt(f),
        (b'$', b"THS") => parse_ths(f),
        (b'$', b"ROT") => parse_rot(f),
        (b'$', b"RMC") => parse_rmc(f),
        (b'$', b"TTM") => parse_ttm(f),
        (b'$', b"TLL") => parse_tll(f),
        (b'$', b"WPL") => parse_wpl(f),
        (b'$', b"RTE") => parse_rte(fields),
        (b'!', b"VDM") => parse_vdm(f, false),
        (b'!', b"VDO") => parse_vdm(f, true),
        _ => Err(Rejection::UnknownSentence),
    }
}
