//! Reading MCAP records: `beco.Sample` and `beco.Block` JSON channels, channel metadata
//! (`unit`), the `flight` metadata record, attachments.
//!
//! **Memory is bounded by a chunk, not by the file.** The file is read through a
//! [`std::fs::File`], never whole into memory and never memory-mapped:
//!
//! - *Indexed reading*, where the file has a summary with chunk indexes: the summary
//!   (schemas, channels, chunk, metadata and attachment indexes) is read from the end of
//!   the file, then each chunk is read on its own (seek, read that chunk's bytes,
//!   decompress, check its CRC, decode), in file order.
//! - *Linear reading*, where it has none (or the summary cannot be read, as in a truncated
//!   file): mcap's sans-I/O linear reader pulls the file record by record; a chunk is read
//!   whole, decompressed and checked before any of its messages is used.
//!
//! Either way a chunk's messages are used only once the whole chunk has been decoded and
//! its CRC checked, so a damaged chunk contributes nothing half-read. A file that ends
//! early (truncated) keeps every complete chunk and record before the end, and the record
//! is marked partial. Messages may come in any order: each channel is sorted by log time
//! (a note says so). Decoded samples take 16 bytes each (time and value).

use super::mcap_bounds::{self, parse_record, SummarySection};
use super::{
    format_time_ns, json, AttachmentInfo, Channel, FlightError, FlightMetadata, FlightRecord,
    MetadataRecord, OtherChannel, Problem, ProblemKind, RecordFormat, BLOCK_SCHEMA,
    FLIGHT_METADATA_NAME, SAMPLE_SCHEMA,
};
use mcap::records::{op, ChunkHeader, ChunkIndex, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::borrow::Cow;
use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Name of the attachment that holds the model spec a result was produced with.
pub const SPEC_ATTACHMENT_NAME: &str = "spec.toml";

/// The most a chunk may claim to inflate to, per compressed byte (guards against a damaged
/// header asking for an absurd allocation).
const MAX_INFLATION: u64 = 4096;

/// How a linear read ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadEnd {
    /// The file ended with its footer and end magic.
    Complete,
    /// The file ended inside a record: every complete record before was visited.
    Truncated { bytes_read: u64 },
    /// Every record was visited, but the summary section fails its CRC (the data section,
    /// whose records were used, is not concerned).
    BadSummaryCrc { saved: u32, calculated: u32 },
}

/// Receives the records of a file in file order, chunks flattened (a chunk's records are
/// visited after the whole chunk decoded and passed its CRC check).
pub trait RecordVisitor {
    fn record(&mut self, record: &Record<'_>) -> Result<(), FlightError>;

    /// How to name channel `id` in a message about a damaged chunk.
    fn channel_name(&self, id: u16) -> String {
        format!("id {id}")
    }
}

/// Reads `path` linearly, streaming, and visits every record. Checks the data-section,
/// summary-section and chunk CRCs; message indexes are visited like any other record.
pub fn for_each_record(
    path: &Path,
    visitor: &mut dyn RecordVisitor,
) -> Result<ReadEnd, FlightError> {
    let mut file = File::open(path).map_err(|e| FlightError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| FlightError::io(path, e))?.len();
    let options = LinearReaderOptions::default()
        .with_emit_chunks(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_record_length_limit(usize::try_from(file_len).unwrap_or(usize::MAX));
    let mut reader = LinearReader::new_with_options(options);
    let mut bytes_read = 0u64;
    let mut chunk_number = 0usize;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let need = need.min(usize::try_from(file_len).unwrap_or(usize::MAX).max(1));
                let got = file
                    .read(reader.insert(need))
                    .map_err(|e| FlightError::io(path, e))?;
                reader.notify_read(got);
                bytes_read += got as u64;
            }
            Ok(LinearReadEvent::Record { opcode, data }) if opcode == op::CHUNK => {
                chunk_number += 1;
                visit_chunk(path, chunk_number, data, visitor)?;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let record = parse_record(opcode, data).map_err(|e| {
                    FlightError::malformed(
                        path,
                        format!("record (opcode {opcode:#04x}) before byte {bytes_read}"),
                        e,
                    )
                })?;
                visitor.record(&record)?;
            }
            Err(McapError::UnexpectedEof) => return Ok(ReadEnd::Truncated { bytes_read }),
            // The length limit is the file's length: a record longer than the whole
            // file runs past its end (a file cut inside its first large chunk).
            Err(McapError::RecordTooLarge { .. }) => return Ok(ReadEnd::Truncated { bytes_read }),
            Err(McapError::BadSummaryCrc { saved, calculated }) => {
                return Ok(ReadEnd::BadSummaryCrc { saved, calculated })
            }
            Err(McapError::BadMagic) if bytes_read <= 8 => {
                return Err(FlightError::malformed(
                    path,
                    "start",
                    "not an MCAP file (bad magic)",
                ))
            }
            Err(e) => {
                return Err(FlightError::malformed(
                    path,
                    format!("before byte {bytes_read}"),
                    e,
                ))
            }
        }
    }
    Ok(ReadEnd::Complete)
}

/// Decodes a chunk record (`body` without opcode and length) and visits its records, once
/// the whole chunk has been decompressed, parsed and its CRC checked. An error names the
/// chunk, its log times and the channels of the messages it held.
fn visit_chunk(
    path: &Path,
    chunk_number: usize,
    body: &[u8],
    visitor: &mut dyn RecordVisitor,
) -> Result<(), FlightError> {
    let place = |visitor: &dyn RecordVisitor, header: Option<&ChunkHeader>, channels: &[u16]| {
        let mut place = format!("chunk {chunk_number}");
        if let Some(h) = header {
            place += &format!(
                " (log time {} to {})",
                format_time_ns(h.message_start_time as i64),
                format_time_ns(h.message_end_time as i64)
            );
        }
        if !channels.is_empty() {
            let names: Vec<String> = channels
                .iter()
                .map(|&id| visitor.channel_name(id))
                .collect();
            place += &format!(", channel {}", names.join(", "));
        }
        place
    };
    let (header, data) = match parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => unreachable!("parse_record(op::CHUNK) returns a chunk"),
        Err(e) => return Err(FlightError::malformed(path, place(visitor, None, &[]), e)),
    };
    if header.uncompressed_size > header.compressed_size.saturating_mul(MAX_INFLATION) + (1 << 20) {
        let problem = format!(
            "damaged header: {} bytes claimed to inflate to {}",
            header.compressed_size, header.uncompressed_size
        );
        return Err(FlightError::malformed(
            path,
            place(visitor, Some(&header), &[]),
            problem,
        ));
    }
    let records = decompress(&header, &data).map_err(|problem| {
        FlightError::malformed(path, place(visitor, Some(&header), &[]), problem)
    })?;
    let (channels, parsed) = check_records(&records);
    let computed = crc32fast::hash(&records);
    let problem = if header.uncompressed_crc != 0 && computed != header.uncompressed_crc {
        Some(format!(
            "bad CRC: the chunk records {:08X}, its content gives {computed:08X} (the chunk is damaged)",
            header.uncompressed_crc
        ))
    } else {
        parsed.err()
    };
    if let Some(problem) = problem {
        return Err(FlightError::malformed(
            path,
            place(visitor, Some(&header), &channels),
            problem,
        ));
    }
    for record in chunk_records(&records) {
        visitor.record(&record.map_err(|e| FlightError::malformed(path, "chunk", e))?)?;
    }
    Ok(())
}

/// The records packed in a chunk's decompressed content, borrowed from it.
fn chunk_records(mut rest: &[u8]) -> impl Iterator<Item = Result<Record<'_>, String>> {
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        if rest.len() < 9 {
            rest = &[];
            return Some(Err("the chunk ends in the middle of a record".to_string()));
        }
        let opcode = rest[0];
        let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
        let Some(end) = usize::try_from(len)
            .ok()
            .and_then(|l| l.checked_add(9))
            .filter(|&e| e <= rest.len())
        else {
            rest = &[];
            return Some(Err(format!("a record of {len} bytes overruns the chunk")));
        };
        let (body, after) = (&rest[9..end], &rest[end..]);
        rest = after;
        if opcode == op::MESSAGE {
            return Some(message_record(body));
        }
        Some(parse_record(opcode, body))
    })
}

/// Length of a message record's fixed fields: channel id, sequence, log and publish time.
const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

/// A message record read directly (the hot path: one per sample for `beco.Sample`).
fn message_record(body: &[u8]) -> Result<Record<'_>, String> {
    if body.len() < MESSAGE_HEADER_LEN {
        return Err(format!(
            "a message record of {} bytes (at least {MESSAGE_HEADER_LEN})",
            body.len()
        ));
    }
    let u64_at = |at: usize| u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes"));
    let header = mcap::records::MessageHeader {
        channel_id: u16::from_le_bytes([body[0], body[1]]),
        sequence: u32::from_le_bytes(body[2..6].try_into().expect("4 bytes")),
        log_time: u64_at(6),
        publish_time: u64_at(14),
    };
    Ok(Record::Message {
        header,
        data: Cow::Borrowed(&body[MESSAGE_HEADER_LEN..]),
    })
}

/// The channel ids of a chunk's messages, and whether all its records parse.
fn check_records(records: &[u8]) -> (Vec<u16>, Result<(), String>) {
    let mut channels: Vec<u16> = Vec::new();
    for record in chunk_records(records) {
        match record {
            Ok(Record::Message { header, .. }) => {
                if !channels.contains(&header.channel_id) {
                    channels.push(header.channel_id);
                }
            }
            Ok(_) => {}
            Err(problem) => return (channels, Err(problem)),
        }
    }
    (channels, Ok(()))
}

/// The records of a chunk, decompressed into at most `uncompressed_size` bytes (checked
/// against the compressed size before).
fn decompress<'a>(header: &ChunkHeader, data: &'a [u8]) -> Result<Cow<'a, [u8]>, String> {
    let expected = usize::try_from(header.uncompressed_size).map_err(|e| e.to_string())?;
    let bytes = match header.compression.as_str() {
        "" => Cow::Borrowed(data),
        "zstd" => {
            Cow::Owned(zstd::bulk::decompress(data, expected).map_err(|e| format!("zstd: {e}"))?)
        }
        "lz4" => {
            let mut decoder = lz4::Decoder::new(data).map_err(|e| format!("lz4: {e}"))?;
            let mut bytes = Vec::with_capacity(expected);
            std::io::copy(&mut (&mut decoder).take(expected as u64 + 1), &mut bytes)
                .map_err(|e| format!("lz4: {e}"))?;
            Cow::Owned(bytes)
        }
        other => {
            return Err(format!(
                "unknown compression `{other}` (zstd, lz4 or none are read)"
            ))
        }
    };
    if bytes.len() != expected {
        return Err(format!(
            "{} compression gives {} bytes, the chunk header says {expected}",
            header.compression,
            bytes.len()
        ));
    }
    Ok(bytes)
}

/// What the decoder knows of a channel id.
#[derive(Debug, Clone, Copy)]
enum Slot {
    /// Samples go to `FlightRecord::channels[index]`; `kind` is the schema, or `None` while
    /// a schemaless JSON channel waits for its first message to tell.
    Samples {
        index: usize,
        kind: Option<&'static str>,
    },
    /// Counted in `FlightRecord::other_channels[index]`.
    Other { index: usize },
}

/// Builds a [`FlightRecord`] from MCAP records.
struct Decoder {
    path: std::path::PathBuf,
    schemas: HashMap<u16, (String, String)>,
    /// By channel id (a direct index: no hash per message).
    slots: Vec<Option<Slot>>,
    /// Per sample channel: the messages came out of log-time order; the first bad message.
    reordered: Vec<bool>,
    bad_message: Vec<Option<(i64, String, usize)>>,
    record: FlightRecord,
}

impl Decoder {
    fn new(path: &Path) -> Self {
        Decoder {
            path: path.to_path_buf(),
            schemas: HashMap::new(),
            slots: Vec::new(),
            reordered: Vec::new(),
            bad_message: Vec::new(),
            record: FlightRecord::new(path, RecordFormat::Mcap),
        }
    }

    fn add_channel(&mut self, channel: &mcap::records::Channel) {
        if self.slot(channel.id).is_some() {
            return; // repeated in the summary, or in another chunk
        }
        let schema = self.schemas.get(&channel.schema_id).cloned();
        let json = channel.message_encoding == "json";
        let kind = match schema.as_ref().map(|(name, _)| name.as_str()) {
            Some(SAMPLE_SCHEMA) => Some(Some(SAMPLE_SCHEMA)),
            Some(BLOCK_SCHEMA) => Some(Some(BLOCK_SCHEMA)),
            None if channel.schema_id == 0 => Some(None),
            _ => None,
        };
        let slot = match kind {
            Some(kind) if json => {
                let mut c = Channel::new(&channel.topic, kind.unwrap_or("json"));
                c.topic = Some(channel.topic.clone());
                c.unit = channel.metadata.get("unit").cloned();
                self.record.channels.push(c);
                self.reordered.push(false);
                self.bad_message.push(None);
                Slot::Samples {
                    index: self.record.channels.len() - 1,
                    kind,
                }
            }
            _ => {
                self.record.other_channels.push(OtherChannel {
                    topic: channel.topic.clone(),
                    schema: schema.map(|(name, _)| name),
                    message_encoding: channel.message_encoding.clone(),
                    metadata: channel.metadata.clone(),
                    message_count: 0,
                });
                Slot::Other {
                    index: self.record.other_channels.len() - 1,
                }
            }
        };
        self.set_slot(channel.id, slot);
    }

    fn slot(&self, channel_id: u16) -> Option<Slot> {
        self.slots.get(usize::from(channel_id)).copied().flatten()
    }

    fn set_slot(&mut self, channel_id: u16, slot: Slot) {
        let at = usize::from(channel_id);
        if self.slots.len() <= at {
            self.slots.resize(at + 1, None);
        }
        self.slots[at] = Some(slot);
    }

    fn message(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Result<(), FlightError> {
        // MCAP times are u64; beco's are i64 ns (to 2262): a later time is refused, not
        // clamped (clamping made every later message a duplicate of i64::MAX).
        let log_time_ns = i64::try_from(log_time).map_err(|_| {
            FlightError::malformed(
                &self.path,
                format!("message on channel id {channel_id}"),
                format!(
                    "log time {log_time} ns is beyond the {} ns (the year 2262) that beco's \
                     time stamps hold; re-base the record's times",
                    i64::MAX
                ),
            )
        })?;
        let slot = self.slot(channel_id).ok_or_else(|| {
            let place = format!("message at log time {}", format_time_ns(log_time_ns));
            FlightError::malformed(
                &self.path,
                place,
                format!("unknown channel id {channel_id}"),
            )
        })?;
        let (index, kind) = match slot {
            Slot::Other { index } => {
                self.record.other_channels[index].message_count += 1;
                return Ok(());
            }
            Slot::Samples {
                index,
                kind: Some(kind),
            } => (index, kind),
            Slot::Samples { index, kind: None } => match json::guess_schema(data) {
                Some(kind) => {
                    self.set_slot(
                        channel_id,
                        Slot::Samples {
                            index,
                            kind: Some(kind),
                        },
                    );
                    self.record.channels[index].schema = kind.to_string();
                    (index, kind)
                }
                None => {
                    self.note_bad(
                        index,
                        log_time_ns,
                        "neither beco.Sample nor beco.Block JSON".into(),
                    );
                    return Ok(());
                }
            },
        };
        let decoded = if kind == SAMPLE_SCHEMA {
            json::sample_value(data).map(|v| self.push(index, log_time_ns, v))
        } else {
            self.push_block(index, data)
        };
        if let Err(problem) = decoded {
            self.note_bad(index, log_time_ns, problem);
        }
        Ok(())
    }

    fn push(&mut self, index: usize, time_ns: i64, value: f64) {
        let channel = &mut self.record.channels[index];
        if channel.times_ns.last().is_some_and(|&last| time_ns < last) {
            self.reordered[index] = true;
        }
        channel.times_ns.push(time_ns);
        channel.values.push(value);
    }

    /// Decodes a block straight into the channel: values in one pass over the message,
    /// times from its start and rate (non-decreasing within a block, so only its first
    /// time is compared with the channel's last).
    fn push_block(&mut self, index: usize, data: &[u8]) -> Result<(), String> {
        let channel = &mut self.record.channels[index];
        let before = channel.values.len();
        let block = json::block_into(data, &mut channel.values)?;
        let count = channel.values.len() - before;
        let span_ns = count as f64 * 1e9 / block.sample_rate_hz;
        if block.start_time_ns as f64 + span_ns >= i64::MAX as f64 {
            channel.values.truncate(before);
            return Err(format!(
                "a block of {count} samples at {} Hz from {} ns runs past the {} ns that \
                 beco's time stamps hold",
                block.sample_rate_hz,
                block.start_time_ns,
                i64::MAX
            ));
        }
        channel.declared_rate_hz = Some(block.sample_rate_hz);
        if count > 0
            && channel
                .times_ns
                .last()
                .is_some_and(|&last| block.start_time_ns < last)
        {
            self.reordered[index] = true;
        }
        json::extend_block_times_ns(
            &mut channel.times_ns,
            block.start_time_ns,
            block.sample_rate_hz,
            count,
        );
        Ok(())
    }

    fn note_bad(&mut self, index: usize, time_ns: i64, problem: String) {
        match &mut self.bad_message[index] {
            Some((_, _, count)) => *count += 1,
            none => *none = Some((time_ns, problem, 1)),
        }
    }

    fn attachment(&mut self, header: &mcap::records::AttachmentHeader, data: &[u8]) {
        self.record.attachments.push(AttachmentInfo {
            name: header.name.clone(),
            media_type: header.media_type.clone(),
            log_time_ns: header.log_time,
            create_time_ns: header.create_time,
            size_bytes: data.len() as u64,
        });
        if header.name == SPEC_ATTACHMENT_NAME {
            self.record.spec_text = std::str::from_utf8(data).ok().map(str::to_string);
        }
    }

    fn metadata(&mut self, metadata: &mcap::records::Metadata) {
        if metadata.name == FLIGHT_METADATA_NAME {
            self.record.flight = FlightMetadata::from_map(&metadata.metadata);
        }
        self.record.metadata.push(MetadataRecord {
            name: metadata.name.clone(),
            metadata: metadata.metadata.clone(),
        });
    }

    /// Sorts reordered channels by log time and turns notes into problems.
    fn finish(mut self) -> FlightRecord {
        for (index, channel) in self.record.channels.iter_mut().enumerate() {
            if self.reordered[index] {
                sort_by_time(channel);
                self.record.problems.push(Problem {
                    kind: ProblemKind::Reordered,
                    channel: Some(channel.name.clone()),
                    time_ns: None,
                    message: "messages were out of log-time order in the file; sorted by log time"
                        .into(),
                });
            }
            if let Some((time_ns, problem, count)) = self.bad_message[index].take() {
                self.record.problems.push(Problem {
                    kind: ProblemKind::Skipped,
                    channel: Some(channel.name.clone()),
                    time_ns: Some(time_ns),
                    message: format!("{count} message(s) could not be decoded and were skipped; the first: {problem}"),
                });
            }
        }
        for other in &self.record.other_channels {
            self.record.problems.push(Problem {
                kind: ProblemKind::Skipped,
                channel: Some(other.topic.clone()),
                time_ns: None,
                message: format!(
                    "not a beco sample channel (schema {}, encoding {}); {} message(s) not read",
                    other.schema.as_deref().unwrap_or("none"),
                    other.message_encoding,
                    other.message_count
                ),
            });
        }
        self.record
    }
}

/// Sorts a channel's samples by time, keeping the file order of equal times.
fn sort_by_time(channel: &mut Channel) {
    let mut order: Vec<usize> = (0..channel.times_ns.len()).collect();
    order.sort_by_key(|&i| channel.times_ns[i]);
    channel.times_ns = order.iter().map(|&i| channel.times_ns[i]).collect();
    channel.values = order.iter().map(|&i| channel.values[i]).collect();
}

impl RecordVisitor for Decoder {
    fn record(&mut self, record: &Record<'_>) -> Result<(), FlightError> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas
                    .entry(header.id)
                    .or_insert_with(|| (header.name.clone(), header.encoding.clone()));
            }
            Record::Channel(channel) => self.add_channel(channel),
            Record::Message { header, data } => {
                self.message(header.channel_id, header.log_time, data)?
            }
            Record::Attachment { header, data, .. } => self.attachment(header, data),
            Record::Metadata(metadata) => self.metadata(metadata),
            _ => {}
        }
        Ok(())
    }

    fn channel_name(&self, id: u16) -> String {
        match self.slot(id) {
            Some(Slot::Samples { index, .. }) => self.record.channels[index].name.clone(),
            Some(Slot::Other { index }) => self.record.other_channels[index].topic.clone(),
            None => format!("id {id}"),
        }
    }
}

/// Reads an MCAP record: indexed where the file has a summary with chunk indexes, linear
/// otherwise. Sample channels are `beco.Sample` and `beco.Block` JSON (schemaless JSON
/// channels are recognized by their first message); other channels are listed, not read.
pub fn read_mcap(path: &Path) -> Result<FlightRecord, FlightError> {
    let mut file = File::open(path).map_err(|e| FlightError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| FlightError::io(path, e))?.len();
    let summary = match mcap_bounds::read_summary(&mut file, file_len) {
        Some(summary) if !summary.chunk_indexes.is_empty() => summary,
        _ => return read_linear(path),
    };
    match read_indexed(path, &mut file, &summary, file_len) {
        Ok(record) => Ok(record),
        // A summary that points astray (or a damaged chunk): the linear read either
        // succeeds without it, with a note, or fails with its own, more exact, message.
        Err(indexed_error) => {
            let mut record = read_linear(path)?;
            record.problems.push(Problem {
                kind: ProblemKind::Skipped,
                channel: None,
                time_ns: None,
                message: format!(
                    "the summary could not be used ({indexed_error}); the file was read linearly"
                ),
            });
            Ok(record)
        }
    }
}

fn read_linear(path: &Path) -> Result<FlightRecord, FlightError> {
    let mut decoder = Decoder::new(path);
    let end = for_each_record(path, &mut decoder)?;
    let mut record = decoder.finish();
    match end {
        ReadEnd::Complete => {}
        ReadEnd::Truncated { bytes_read } => {
            record.partial = true;
            record.problems.insert(0, truncation_problem(&record, bytes_read));
        }
        ReadEnd::BadSummaryCrc { saved, calculated } => record.problems.push(Problem {
            kind: ProblemKind::Skipped,
            channel: None,
            time_ns: None,
            message: format!(
                "the summary section fails its CRC (recorded {saved:08X}, computed {calculated:08X}); \
                 it was not used, the data section was read linearly"
            ),
        }),
    }
    Ok(record)
}

fn truncation_problem(record: &FlightRecord, bytes_read: u64) -> Problem {
    let last = record.end_ns();
    let kept = match last {
        Some(t) => format!("the data up to {} are kept", format_time_ns(t)),
        None => "no complete sample came before the end".to_string(),
    };
    Problem {
        kind: ProblemKind::Truncated,
        channel: None,
        time_ns: last,
        message: format!(
            "the file ends inside a record after {bytes_read} bytes; {kept} (partial record)"
        ),
    }
}

/// Reserves room for each `beco.Sample` channel's samples, from the summary's message
/// counts (one sample per message), so that a long record is not copied as it grows;
/// never more than the file could hold (a count is a claim: at least 4 bytes of file per
/// message, even compressed), so that a damaged count cannot ask for gigabytes.
fn reserve_from_statistics(decoder: &mut Decoder, summary: &SummarySection, file_len: u64) {
    let Some(stats) = &summary.statistics else {
        return;
    };
    let most = usize::try_from(file_len / 4).unwrap_or(usize::MAX);
    for (id, &count) in &stats.channel_message_counts {
        if let Some(Slot::Samples {
            index,
            kind: Some(SAMPLE_SCHEMA),
        }) = decoder.slot(*id)
        {
            let channel = &mut decoder.record.channels[index];
            let count = usize::try_from(count).unwrap_or(0).min(most);
            channel.times_ns.reserve_exact(count);
            channel.values.reserve_exact(count);
        }
    }
}

/// Reads `length` bytes at `offset` (a record the summary points to).
fn read_at(path: &Path, file: &mut File, offset: u64, length: u64) -> Result<Vec<u8>, FlightError> {
    let file_len = file.metadata().map_err(|e| FlightError::io(path, e))?.len();
    if offset.checked_add(length).is_none_or(|end| end > file_len) || length < 9 {
        let problem = format!(
            "summary points to {length} bytes at byte {offset}, beyond the file's {file_len}"
        );
        return Err(FlightError::malformed(path, "summary", problem));
    }
    // Read into spare capacity: no zeroing of a buffer the read overwrites.
    let mut buffer = Vec::with_capacity(length as usize);
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| file.by_ref().take(length).read_to_end(&mut buffer))
        .map_err(|e| FlightError::io(path, e))?;
    if buffer.len() as u64 != length {
        let error = std::io::Error::from(std::io::ErrorKind::UnexpectedEof);
        return Err(FlightError::io(path, error));
    }
    Ok(buffer)
}

/// Parses a record read whole (opcode, length, body), checking its opcode.
fn parse_whole<'a>(
    path: &Path,
    bytes: &'a [u8],
    opcode: u8,
    place: &str,
) -> Result<Record<'a>, FlightError> {
    if bytes[0] != opcode {
        let problem = format!("expected opcode {opcode:#04x}, found {:#04x}", bytes[0]);
        return Err(FlightError::malformed(path, place, problem));
    }
    parse_record(opcode, &bytes[9..]).map_err(|e| FlightError::malformed(path, place, e))
}

fn read_indexed(
    path: &Path,
    file: &mut File,
    summary: &SummarySection,
    file_len: u64,
) -> Result<FlightRecord, FlightError> {
    let mut decoder = Decoder::new(path);
    decoder.record.read_mode = "indexed";
    decoder.schemas.extend(summary.schemas.clone());
    for channel in summary.channels.values() {
        decoder.add_channel(channel);
    }
    reserve_from_statistics(&mut decoder, summary, file_len);
    for index in &summary.metadata_indexes {
        let bytes = read_at(path, file, index.offset, index.length)?;
        decoder.record(&parse_whole(path, &bytes, op::METADATA, "metadata index")?)?;
    }
    for index in &summary.attachment_indexes {
        if index.name == SPEC_ATTACHMENT_NAME {
            let bytes = read_at(path, file, index.offset, index.length)?;
            decoder.record(&parse_whole(
                path,
                &bytes,
                op::ATTACHMENT,
                "attachment index",
            )?)?;
        } else {
            decoder.record.attachments.push(AttachmentInfo {
                name: index.name.clone(),
                media_type: index.media_type.clone(),
                log_time_ns: index.log_time,
                create_time_ns: index.create_time,
                size_bytes: index.data_size,
            });
        }
    }
    let mut chunks: Vec<&ChunkIndex> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    for (number, index) in chunks.into_iter().enumerate() {
        let bytes = read_at(path, file, index.chunk_start_offset, index.chunk_length)?;
        if bytes[0] != op::CHUNK {
            let place = format!("chunk index {}", number + 1);
            return Err(FlightError::malformed(
                path,
                place,
                "does not point to a chunk",
            ));
        }
        visit_chunk(path, number + 1, &bytes[9..], &mut decoder)?;
    }
    Ok(decoder.finish())
}
