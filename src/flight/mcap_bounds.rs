//! Every length an MCAP record claims (strings, maps, arrays, byte fields) checked against
//! the bytes really there, before the record is handed to the `mcap` crate's parser; and
//! the summary section read with those checks.
//!
//! Why: the crate parses records with `binrw`, which reserves a string's claimed length
//! before reading it, so a 25-byte file whose header claims a 4 GiB string reserves 4 GiB
//! (and aborts under a memory limit). The crate's own summary reader parses the summary's
//! records the same way, so the summary is read here too: footer, section, CRC, records.
//! After these checks, no allocation made while parsing a record exceeds the record's
//! bytes, which are themselves bounded by the file's length.

use mcap::records::{op, AttachmentIndex, Channel, ChunkIndex, MetadataIndex, Record, Statistics};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};

/// One field of a record, in file order (MCAP specification, "Records").
#[derive(Debug, Clone, Copy)]
enum Field {
    /// A fixed-size integer of this many bytes.
    Fixed(usize),
    /// `uint32` length, then that many bytes (UTF-8).
    Str,
    /// `uint32` byte length, then key/value string pairs.
    StrMap,
    /// `uint32` byte length, then entries of this many bytes each.
    Entries(usize),
    /// `uint32` length, then that many bytes.
    Bytes32,
    /// `uint64` length, then that many bytes.
    Bytes64,
}

use Field::{Bytes32, Bytes64, Entries, Fixed, Str, StrMap};

/// The fields of an opcode's record, up to the last one with a length (later fixed fields
/// are checked by the parser, which fails on a short record without allocating; but the
/// attachment's CRC is listed: the crate slices up to it unchecked, and a record without
/// room for it panicked, found by the `mcap` fuzz target). `None`
/// for records the crate reads without variable fields, or does not know.
fn layout(opcode: u8) -> Option<&'static [Field]> {
    Some(match opcode {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str, Bytes32],
        op::CHANNEL => &[Fixed(2), Fixed(2), Str, Str, StrMap],
        op::CHUNK => &[Fixed(8), Fixed(8), Fixed(8), Fixed(4), Str, Bytes64],
        op::MESSAGE_INDEX => &[Fixed(2), Entries(16)],
        op::CHUNK_INDEX => &[
            Fixed(8),
            Fixed(8),
            Fixed(8),
            Fixed(8),
            Entries(10),
            Fixed(8),
            Str,
        ],
        op::ATTACHMENT => &[Fixed(8), Fixed(8), Str, Str, Bytes64, Fixed(4)],
        op::ATTACHMENT_INDEX => &[Fixed(8), Fixed(8), Fixed(8), Fixed(8), Fixed(8), Str, Str],
        op::STATISTICS => &[
            Fixed(8),
            Fixed(2),
            Fixed(4),
            Fixed(4),
            Fixed(4),
            Fixed(4),
            Fixed(8),
            Fixed(8),
            Entries(10),
        ],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(8), Fixed(8), Str],
        _ => return None,
    })
}

/// A reader of a record body that checks each claimed length against what is left.
struct Lengths<'a> {
    rest: &'a [u8],
    what: &'static str,
}

impl<'a> Lengths<'a> {
    /// Takes `n` bytes, or says that the record has fewer left.
    fn take(&mut self, n: u64, field: &str) -> Result<&'a [u8], String> {
        match usize::try_from(n).ok().filter(|&n| n <= self.rest.len()) {
            Some(n) => {
                let (taken, rest) = self.rest.split_at(n);
                self.rest = rest;
                Ok(taken)
            }
            None => Err(format!(
                "{} record: {field} claims {n} bytes, only {} remain in the record",
                self.what,
                self.rest.len()
            )),
        }
    }

    /// A little-endian length of `bytes` bytes (4 or 8).
    fn length(&mut self, bytes: usize, field: &str) -> Result<u64, String> {
        if self.rest.len() < bytes {
            return Err(format!(
                "{} record ends inside the length of {field}",
                self.what
            ));
        }
        let mut raw = [0u8; 8];
        raw[..bytes].copy_from_slice(&self.rest[..bytes]);
        self.rest = &self.rest[bytes..];
        Ok(u64::from_le_bytes(raw))
    }

    fn string(&mut self, field: &str) -> Result<(), String> {
        let n = self.length(4, field)?;
        self.take(n, field).map(drop)
    }

    fn field(&mut self, field: Field) -> Result<(), String> {
        match field {
            Fixed(n) => self.take(n as u64, "a fixed field").map(drop),
            Str => self.string("a string"),
            Bytes32 | Bytes64 => {
                let n =
                    self.length(if matches!(field, Bytes32) { 4 } else { 8 }, "a byte field")?;
                self.take(n, "a byte field").map(drop)
            }
            Entries(size) => {
                let n = self.length(4, "an array")?;
                if n % size as u64 != 0 {
                    return Err(format!(
                        "{} record: an array of {n} bytes is not a whole number of {size}-byte entries",
                        self.what
                    ));
                }
                self.take(n, "an array").map(drop)
            }
            StrMap => {
                let n = self.length(4, "a map")?;
                let mut map = Lengths {
                    rest: self.take(n, "a map")?,
                    what: self.what,
                };
                while !map.rest.is_empty() {
                    map.string("a map key")?;
                    map.string("a map value")?;
                }
                Ok(())
            }
        }
    }
}

/// Checks every length that the record `body` of `opcode` claims against its bytes.
pub(super) fn check_lengths(opcode: u8, body: &[u8]) -> Result<(), String> {
    let Some(fields) = layout(opcode) else {
        return Ok(());
    };
    let mut lengths = Lengths {
        rest: body,
        what: record_name(opcode),
    };
    fields.iter().try_for_each(|&f| lengths.field(f))
}

/// Parses a record with the `mcap` crate once its lengths are checked; an error says
/// what is wrong (the crate's own says only "Record parse failed").
pub(super) fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_lengths(opcode, body)?;
    mcap::parse_record(opcode, body).map_err(|e| describe(opcode, &e))
}

/// An `mcap` error with its cause, naming the record.
fn describe(opcode: u8, error: &mcap::McapError) -> String {
    let mut text = format!("{} record: {error}", record_name(opcode));
    let mut source = std::error::Error::source(error);
    while let Some(cause) = source {
        text += &format!(": {cause}");
        source = cause.source();
    }
    text
}

/// Name of an opcode in messages.
fn record_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

/// The summary section of an MCAP file: what indexed reading needs.
#[derive(Debug, Default)]
pub(super) struct SummarySection {
    /// Schema id → (name, encoding).
    pub schemas: BTreeMap<u16, (String, String)>,
    pub channels: BTreeMap<u16, Channel>,
    pub chunk_indexes: Vec<ChunkIndex>,
    pub attachment_indexes: Vec<AttachmentIndex>,
    pub metadata_indexes: Vec<MetadataIndex>,
    pub statistics: Option<Statistics>,
}

/// Footer record (opcode, length, 20-byte body) and the closing magic.
const FOOTER_AND_MAGIC: usize = 1 + 8 + 20 + 8;

/// The summary section, when the file has one that can be read whole and passes its CRC
/// (when it has one); `None` otherwise, and the linear read then says what is wrong.
/// Reads at most the file's length.
pub(super) fn read_summary(file: &mut File, file_len: u64) -> Option<SummarySection> {
    let footer_start = file_len.checked_sub(FOOTER_AND_MAGIC as u64 + 8)? + 8;
    let mut footer = [0u8; FOOTER_AND_MAGIC];
    file.seek(SeekFrom::Start(footer_start)).ok()?;
    file.read_exact(&mut footer).ok()?;
    if footer[0] != op::FOOTER || &footer[29..] != mcap::MAGIC {
        return None;
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().expect("8 bytes"));
    let summary_crc = u32::from_le_bytes(footer[25..29].try_into().expect("4 bytes"));
    if summary_start < 8 || summary_start > footer_start {
        return None; // 0: no summary; anything else outside the file: unusable
    }
    let mut section = vec![0u8; usize::try_from(footer_start - summary_start).ok()?];
    file.seek(SeekFrom::Start(summary_start)).ok()?;
    file.read_exact(&mut section).ok()?;
    if summary_crc != 0 {
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&section);
        hasher.update(&footer[..25]);
        if hasher.finalize() != summary_crc {
            return None;
        }
    }
    let mut summary = SummarySection::default();
    let mut rest = section.as_slice();
    while !rest.is_empty() {
        let (opcode, body, after) = split_record(rest)?;
        rest = after;
        match parse_record(opcode, body).ok()? {
            Record::Schema { header, .. } => {
                summary
                    .schemas
                    .entry(header.id)
                    .or_insert((header.name, header.encoding));
            }
            Record::Channel(channel) => {
                summary.channels.entry(channel.id).or_insert(channel);
            }
            Record::ChunkIndex(index) => summary.chunk_indexes.push(index),
            Record::AttachmentIndex(index) => summary.attachment_indexes.push(index),
            Record::MetadataIndex(index) => summary.metadata_indexes.push(index),
            Record::Statistics(statistics) => summary.statistics = Some(statistics),
            _ => {}
        }
    }
    Some(summary)
}

/// The first record of `bytes` (opcode, body) and what follows it, if it is whole.
fn split_record(bytes: &[u8]) -> Option<(u8, &[u8], &[u8])> {
    let len = u64::from_le_bytes(bytes.get(1..9)?.try_into().ok()?);
    let end = usize::try_from(len).ok()?.checked_add(9)?;
    let body = bytes.get(9..end)?;
    Some((bytes[0], body, &bytes[end..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A header record body: two strings.
    fn header(profile_len: u32, profile: &[u8], library: &[u8]) -> Vec<u8> {
        let mut body = profile_len.to_le_bytes().to_vec();
        body.extend_from_slice(profile);
        body.extend_from_slice(&(library.len() as u32).to_le_bytes());
        body.extend_from_slice(library);
        body
    }

    #[test]
    fn a_string_longer_than_its_record_is_refused_before_parsing() {
        let body = header(u32::MAX, b"", b"");
        let error = parse_record(op::HEADER, &body).unwrap_err();
        assert!(error.contains("claims 4294967295 bytes"), "{error}");
        let good = header(3, b"abc", b"lib");
        assert!(matches!(
            parse_record(op::HEADER, &good),
            Ok(Record::Header(h)) if h.profile == "abc" && h.library == "lib"
        ));
    }

    #[test]
    fn map_entries_and_arrays_are_checked_inside_their_byte_length() {
        // Metadata: name "m", a map of 12 bytes whose key claims 1000 bytes.
        let mut body = header(1, b"m", b"").split_off(0);
        body.truncate(5);
        body.extend_from_slice(&12u32.to_le_bytes());
        body.extend_from_slice(&1000u32.to_le_bytes());
        body.extend_from_slice(&[0u8; 8]);
        let error = parse_record(op::METADATA, &body).unwrap_err();
        assert!(error.contains("a map key claims 1000 bytes"), "{error}");
        // Statistics whose channel counts are 7 bytes long (entries are 10).
        let mut stats = vec![0u8; 8 + 2 + 4 * 4 + 16];
        stats.extend_from_slice(&7u32.to_le_bytes());
        stats.extend_from_slice(&[0u8; 7]);
        let error = parse_record(op::STATISTICS, &stats).unwrap_err();
        assert!(
            error.contains("not a whole number of 10-byte entries"),
            "{error}"
        );
    }

    #[test]
    fn parse_errors_carry_their_cause() {
        // A header whose profile is not UTF-8.
        let error = parse_record(op::HEADER, &header(1, &[0xff], b"")).unwrap_err();
        assert!(error.starts_with("header record: "), "{error}");
        assert!(
            error.len() > "header record: Record parse failed".len(),
            "{error}"
        );
    }
}
