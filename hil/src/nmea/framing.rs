//! Line framing of an NMEA 0183 byte stream: finds sentences between start delimiters
//! (`$`, `!`, or a `\` tag block) and CR/LF terminators, whatever the read boundaries.
//! Invariant: the framer is a byte-at-a-time state machine, so splitting the same stream
//! into reads at any offsets yields the same lines and the same counts.
//!
//! Rules, each counted in [`NmeaCounters`]:
//! * bytes before a start delimiter are `garbage_bytes` (a CR LF pair between sentences is
//!   not garbage);
//! * a start delimiter inside an unfinished sentence ends it as `truncated` and starts the
//!   next one (a lost terminator, a receiver restart);
//! * a sentence longer than the limit is dropped at its terminator as `overlong`, and its
//!   bytes are never buffered beyond the limit;
//! * a tag block must be followed directly by `$` or `!` (else `bad_tag_block`) and by a
//!   sentence before the terminator (else `truncated`).

use super::NmeaCounters;

/// Default maximum sentence length in bytes, from the start delimiter to the end of the
/// checksum, terminator excluded: the NMEA 0183 limit of 82 characters (which counts CR
/// LF), applied without the terminator so a device that stretches it slightly still passes.
pub const DEFAULT_MAX_LINE_LEN: usize = 82;

/// Maximum length of an NMEA 4 tag block (`\...\`) in bytes.
pub const MAX_TAG_BLOCK_LEN: usize = 128;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Between sentences.
    Idle,
    /// Inside a tag block (after its opening `\`).
    Tag,
    /// After a tag block's closing `\`, waiting for `$`/`!`.
    AfterTag,
    /// Inside a sentence; the index of its start delimiter in the buffer.
    Sentence(usize),
}

/// Splits a byte stream into lines (an optional tag block plus one sentence, without the
/// terminator). Holds at most `max_len + MAX_TAG_BLOCK_LEN` bytes; never grows beyond.
#[derive(Debug, Clone)]
pub struct LineFramer {
    buf: Vec<u8>,
    max_len: usize,
    state: State,
    overflow: bool,
}

impl LineFramer {
    /// A framer that drops sentences longer than `max_len` bytes (see
    /// [`DEFAULT_MAX_LINE_LEN`]); `max_len` is at least 8.
    pub fn new(max_len: usize) -> Self {
        let max_len = max_len.max(8);
        Self {
            buf: Vec::with_capacity(max_len + MAX_TAG_BLOCK_LEN),
            max_len,
            state: State::Idle,
            overflow: false,
        }
    }

    fn restart(&mut self, first: u8, state: State) {
        self.buf.clear();
        self.buf.push(first);
        self.state = state;
        self.overflow = false;
    }

    fn reset(&mut self) {
        self.buf.clear();
        self.state = State::Idle;
        self.overflow = false;
    }

    fn append(&mut self, b: u8) {
        let limit = match self.state {
            State::Sentence(start) => start + self.max_len,
            _ => MAX_TAG_BLOCK_LEN,
        };
        if self.buf.len() < limit {
            self.buf.push(b);
        } else {
            self.overflow = true;
        }
    }

    /// Counts the end of an unfinished line interrupted by a new start delimiter.
    fn interrupted(&self, c: &mut NmeaCounters) {
        if self.overflow {
            c.overlong += 1;
        } else {
            c.truncated += 1;
        }
    }

    /// Feeds one byte; returns a complete line when `b` terminates one. The line holds
    /// the optional tag block and the sentence from its `$`/`!` to the end, without CR/LF.
    pub fn push_byte(&mut self, b: u8, c: &mut NmeaCounters) -> Option<&[u8]> {
        c.bytes_in += 1;
        match (self.state, b) {
            (State::Idle, b'\r' | b'\n') => None,
            (State::Tag | State::AfterTag, b'\r' | b'\n') => {
                self.interrupted(c);
                self.reset();
                None
            }
            (State::Sentence(_), b'\r' | b'\n') => {
                let overflow = self.overflow;
                self.state = State::Idle;
                self.overflow = false;
                if overflow {
                    c.overlong += 1;
                    self.buf.clear();
                    None
                } else {
                    // The buffer is cleared when the next line starts.
                    Some(&self.buf)
                }
            }
            (State::Idle, b'$' | b'!') => {
                self.restart(b, State::Sentence(0));
                None
            }
            (State::Idle, b'\\') => {
                self.restart(b, State::Tag);
                None
            }
            (State::Idle, _) => {
                c.garbage_bytes += 1;
                self.buf.clear();
                None
            }
            (State::Tag, b'\\') => {
                self.append(b);
                self.state = State::AfterTag;
                None
            }
            (State::Tag | State::Sentence(_), b'$' | b'!') => {
                self.interrupted(c);
                self.restart(b, State::Sentence(0));
                None
            }
            (State::AfterTag, b'$' | b'!') => {
                if self.overflow {
                    c.overlong += 1;
                    self.reset();
                    c.garbage_bytes += 1;
                    return None;
                }
                let start = self.buf.len();
                self.state = State::Sentence(start);
                self.append(b);
                None
            }
            (State::AfterTag, b'\\') => {
                c.bad_tag_block += 1;
                self.restart(b, State::Tag);
                None
            }
            (State::AfterTag, _) => {
                c.bad_tag_block += 1;
                c.garbage_bytes += 1;
                self.reset();
                None
            }
            (State::Tag | State::Sentence(_), _) => {
                self.append(b);
                None
            }
        }
    }

    /// Whether a partial line is buffered (waiting for more bytes).
    pub fn has_partial(&self) -> bool {
        self.state != State::Idle
    }
}

impl Default for LineFramer {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_LINE_LEN)
    }
}
