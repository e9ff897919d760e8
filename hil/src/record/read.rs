//! Reading a recording back: channels, schemas, metadata and messages in log-time order,
//! from complete files and from files cut short by a crash.
//!
//! The file is read linearly, record by record (no use of the summary or the indexes,
//! which a crashed recorder never wrote). Each chunk is loaded whole and its CRC checked
//! before any of its records is used, so the messages of a damaged file are exactly
//! those of its complete, intact chunks up to the first damage; reading stops there and
//! says why in [`Recording::end`]. Only a file that is not MCAP at all is an error.

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use super::WIRE_ENCODING;

/// Largest record or chunk accepted, bytes: far above the recorder's chunks, low enough
/// that a corrupted length cannot make the reader allocate without bound.
const RECORD_LIMIT: usize = 256 * 1024 * 1024;

/// Why a file could not be read as a recording at all.
#[derive(Debug)]
pub enum ReadError {
    /// Opening or reading the file failed.
    Io(std::io::Error),
    /// The file does not start with the MCAP magic.
    NotMcap,
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "reading the recording failed: {e}"),
            Self::NotMcap => write!(f, "not an MCAP file (bad magic)"),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::NotMcap => None,
        }
    }
}

impl From<std::io::Error> for ReadError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// A channel with its schema and its message count in the readable part of the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding (`"portpilot-wire"` or `"json"`).
    pub message_encoding: String,
    /// Schema name (`""` when the channel has none).
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Schema data (layout text or JSON schema).
    pub schema_data: Vec<u8>,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
    /// Messages read on this channel (kept or not).
    pub count: u64,
}

impl ChannelInfo {
    /// Whether the channel carries raw protocol wire messages.
    pub fn is_wire(&self) -> bool {
        self.message_encoding == WIRE_ENCODING
    }
}

/// One message read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Index of its channel in [`Recording::channels`].
    pub channel: usize,
    /// Log time (simulation time), ns.
    pub log_time: u64,
    /// Publish time (for raw messages the wire header's source stamp), ns.
    pub publish_time: u64,
    /// Per-channel sequence number.
    pub sequence: u32,
    /// The message bytes, exactly as recorded.
    pub data: Vec<u8>,
}

/// How the readable part of a file ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordingEnd {
    /// The file is complete: data end, summary, footer and end magic all read, every CRC
    /// valid.
    Complete,
    /// Reading stopped early: the file was cut short (a crash) or damaged.
    Truncated {
        /// What stopped the reader (the MCAP library's error).
        reason: String,
        /// Whether the data section was read to its end record (only the summary or
        /// footer is missing or damaged, no message is lost).
        data_complete: bool,
    },
}

/// A recording read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recording {
    /// Every channel seen, in file order.
    pub channels: Vec<ChannelInfo>,
    /// The kept messages, in log-time order (file order among equal times).
    pub messages: Vec<RecordedMessage>,
    /// Metadata records: `(name, key/value pairs)`.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Messages on channels the file never defined (none in a recorder's file).
    pub orphans: u64,
    /// How reading ended.
    pub end: RecordingEnd,
}

impl Recording {
    /// Whether the whole file was read.
    pub fn is_complete(&self) -> bool {
        self.end == RecordingEnd::Complete
    }

    /// The channel of a topic.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// Messages read on `topic` (0 if there is no such channel).
    pub fn count(&self, topic: &str) -> u64 {
        self.channel(topic).map_or(0, |c| c.count)
    }

    /// Messages read, over every channel.
    pub fn total(&self) -> u64 {
        self.channels.iter().map(|c| c.count).sum()
    }

    /// The topic of a kept message.
    pub fn topic(&self, m: &RecordedMessage) -> &str {
        self.channels
            .get(m.channel)
            .map_or("", |c| c.topic.as_str())
    }

    /// The raw protocol messages as `(topic, log_time, wire bytes)`, in log-time order:
    /// what replay feeds to an autopilot.
    pub fn wire_messages(&self) -> impl Iterator<Item = (&str, u64, &[u8])> + '_ {
        self.messages.iter().filter_map(|m| {
            let c = self.channels.get(m.channel)?;
            c.is_wire()
                .then_some((c.topic.as_str(), m.log_time, m.data.as_slice()))
        })
    }

    /// The metadata record called `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m)
    }
}

/// Reads a recording, keeping the raw protocol messages (every channel is counted).
pub fn read_recording(path: impl AsRef<Path>) -> Result<Recording, ReadError> {
    let f = File::open(path)?;
    read_recording_from(BufReader::with_capacity(256 * 1024, f), false)
}

/// Reads a recording, keeping the messages of every channel (Foxglove JSON included).
pub fn read_recording_all(path: impl AsRef<Path>) -> Result<Recording, ReadError> {
    let f = File::open(path)?;
    read_recording_from(BufReader::with_capacity(256 * 1024, f), true)
}

/// Reads a recording from any byte source; `keep_all` keeps the JSON messages too.
pub fn read_recording_from(mut source: impl Read, keep_all: bool) -> Result<Recording, ReadError> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut by_id: BTreeMap<u16, usize> = BTreeMap::new();
    let mut rec = Recording {
        channels: Vec::new(),
        messages: Vec::new(),
        metadata: Vec::new(),
        orphans: 0,
        end: RecordingEnd::Complete,
    };
    let mut past_data_end = false;
    let mut read_any = false;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(mcap::McapError::BadMagic) if !past_data_end && !read_any => {
                return Err(ReadError::NotMcap);
            }
            Err(e) => {
                rec.end = RecordingEnd::Truncated {
                    reason: e.to_string(),
                    data_complete: past_data_end,
                };
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = loop {
                    match source.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(ReadError::Io(e)),
                    }
                };
                reader.notify_read(n);
            }
            LinearReadEvent::Record { data, opcode } => {
                read_any = true;
                if past_data_end {
                    // The summary repeats schemas and channels; nothing new is in it.
                    continue;
                }
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        rec.end = RecordingEnd::Truncated {
                            reason: e.to_string(),
                            data_complete: false,
                        };
                        break;
                    }
                };
                match record {
                    Record::Schema { header, data } => {
                        schemas
                            .insert(header.id, (header.name, header.encoding, data.into_owned()));
                    }
                    Record::Channel(c) => {
                        if by_id.contains_key(&c.id) {
                            continue;
                        }
                        let (name, encoding, sdata) =
                            schemas.get(&c.schema_id).cloned().unwrap_or_default();
                        by_id.insert(c.id, rec.channels.len());
                        rec.channels.push(ChannelInfo {
                            id: c.id,
                            topic: c.topic,
                            message_encoding: c.message_encoding,
                            schema_name: name,
                            schema_encoding: encoding,
                            schema_data: sdata,
                            metadata: c.metadata,
                            count: 0,
                        });
                    }
                    Record::Message { header, data } => {
                        let Some(&k) = by_id.get(&header.channel_id) else {
                            rec.orphans += 1;
                            continue;
                        };
                        let Some(ch) = rec.channels.get_mut(k) else {
                            continue;
                        };
                        ch.count += 1;
                        if keep_all || ch.is_wire() {
                            rec.messages.push(RecordedMessage {
                                channel: k,
                                log_time: header.log_time,
                                publish_time: header.publish_time,
                                sequence: header.sequence,
                                data: data.into_owned(),
                            });
                        }
                    }
                    Record::Metadata(m) => rec.metadata.push((m.name, m.metadata)),
                    Record::MessageIndex(_) => {}
                    Record::DataEnd(_) => past_data_end = true,
                    _ => {}
                }
            }
        }
    }
    rec.messages.sort_by_key(|m| m.log_time);
    Ok(rec)
}
