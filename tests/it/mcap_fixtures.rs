//! MCAP conformance: every fixture of `$BECO_SHARED_DIR/mcap_conformance/` (default
//! `../shared/mcap_conformance/` beside the crate), read by `beco::flight::mcap_read`,
//! against its expected `.json`:
//!
//! 1. the streamed records (`for_each_record`, chunks flattened, message indexes left
//!    out), serialized as the upstream conformance runner does (fields sorted by name,
//!    integers as decimal strings, bytes as lists), equal the JSON's `records` in order;
//! 2. the decoded record (`read_mcap`, indexed where the file has a summary) lists the
//!    JSON's channels with their message counts, its metadata records and attachments.
//!
//! Without the fixtures the test says SKIPPED and passes on a developer's machine (they
//! are never copied into the project); with `CI` or `BECO_SHARED_DIR` set it fails.

use beco::flight::mcap_read::{for_each_record, read_mcap, ReadEnd, RecordVisitor};
use beco::FlightError;
use mcap::records::Record;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn fixtures(dir: &Path) -> Vec<(PathBuf, PathBuf)> {
    let mut pairs = Vec::new();
    let groups = std::fs::read_dir(dir).unwrap();
    for group in groups.flatten().filter(|e| e.path().is_dir()) {
        for file in std::fs::read_dir(group.path()).unwrap().flatten() {
            let mcap = file.path();
            if mcap.extension().is_some_and(|e| e == "mcap") {
                pairs.push((mcap.clone(), mcap.with_extension("json")));
            }
        }
    }
    pairs.sort();
    pairs
}

fn strings<T: ToString>(items: impl IntoIterator<Item = T>) -> Vec<String> {
    items.into_iter().map(|x| x.to_string()).collect()
}

fn map_u64(map: &BTreeMap<u16, u64>) -> BTreeMap<String, String> {
    map.iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// One record as the conformance JSON writes it.
fn as_json(record: &Record<'_>) -> Option<Value> {
    let (kind, fields) = match record {
        Record::Header(h) => (
            "Header",
            json!([["library", h.library], ["profile", h.profile]]),
        ),
        Record::Footer(f) => (
            "Footer",
            json!([
                ["summary_crc", f.summary_crc.to_string()],
                ["summary_offset_start", f.summary_offset_start.to_string()],
                ["summary_start", f.summary_start.to_string()]
            ]),
        ),
        Record::Schema { header, data } => (
            "Schema",
            json!([
                ["data", strings(data.iter())],
                ["encoding", header.encoding],
                ["id", header.id.to_string()],
                ["name", header.name]
            ]),
        ),
        Record::Channel(c) => (
            "Channel",
            json!([
                ["id", c.id.to_string()],
                ["message_encoding", c.message_encoding],
                ["metadata", c.metadata],
                ["schema_id", c.schema_id.to_string()],
                ["topic", c.topic]
            ]),
        ),
        Record::Message { header, data } => (
            "Message",
            json!([
                ["channel_id", header.channel_id.to_string()],
                ["data", strings(data.iter())],
                ["log_time", header.log_time.to_string()],
                ["publish_time", header.publish_time.to_string()],
                ["sequence", header.sequence.to_string()]
            ]),
        ),
        Record::ChunkIndex(i) => (
            "ChunkIndex",
            json!([
                ["chunk_length", i.chunk_length.to_string()],
                ["chunk_start_offset", i.chunk_start_offset.to_string()],
                ["compressed_size", i.compressed_size.to_string()],
                ["compression", i.compression],
                ["message_end_time", i.message_end_time.to_string()],
                ["message_index_length", i.message_index_length.to_string()],
                ["message_index_offsets", map_u64(&i.message_index_offsets)],
                ["message_start_time", i.message_start_time.to_string()],
                ["uncompressed_size", i.uncompressed_size.to_string()]
            ]),
        ),
        Record::Attachment { header, data, .. } => (
            "Attachment",
            json!([
                ["create_time", header.create_time.to_string()],
                ["data", strings(data.iter())],
                ["log_time", header.log_time.to_string()],
                ["media_type", header.media_type],
                ["name", header.name]
            ]),
        ),
        Record::AttachmentIndex(i) => (
            "AttachmentIndex",
            json!([
                ["create_time", i.create_time.to_string()],
                ["data_size", i.data_size.to_string()],
                ["length", i.length.to_string()],
                ["log_time", i.log_time.to_string()],
                ["media_type", i.media_type],
                ["name", i.name],
                ["offset", i.offset.to_string()]
            ]),
        ),
        Record::Statistics(s) => (
            "Statistics",
            json!([
                ["attachment_count", s.attachment_count.to_string()],
                ["channel_count", s.channel_count.to_string()],
                ["channel_message_counts", map_u64(&s.channel_message_counts)],
                ["chunk_count", s.chunk_count.to_string()],
                ["message_count", s.message_count.to_string()],
                ["message_end_time", s.message_end_time.to_string()],
                ["message_start_time", s.message_start_time.to_string()],
                ["metadata_count", s.metadata_count.to_string()],
                ["schema_count", s.schema_count.to_string()]
            ]),
        ),
        Record::Metadata(m) => (
            "Metadata",
            json!([["metadata", m.metadata], ["name", m.name]]),
        ),
        Record::MetadataIndex(i) => (
            "MetadataIndex",
            json!([
                ["length", i.length.to_string()],
                ["name", i.name],
                ["offset", i.offset.to_string()]
            ]),
        ),
        Record::SummaryOffset(s) => (
            "SummaryOffset",
            json!([
                ["group_length", s.group_length.to_string()],
                ["group_opcode", s.group_opcode.to_string()],
                ["group_start", s.group_start.to_string()]
            ]),
        ),
        Record::DataEnd(d) => (
            "DataEnd",
            json!([["data_section_crc", d.data_section_crc.to_string()]]),
        ),
        Record::MessageIndex(_) => return None,
        Record::Chunk { .. } => ("Chunk (not flattened)", json!([])),
        Record::Unknown { opcode, .. } => ("Unknown", json!([opcode])),
    };
    Some(json!({"type": kind, "fields": fields}))
}

struct Collect(Vec<Value>);

impl RecordVisitor for Collect {
    fn record(&mut self, record: &Record<'_>) -> Result<(), FlightError> {
        self.0.extend(as_json(record));
        Ok(())
    }
}

/// Field `name` of an expected record.
fn field<'a>(record: &'a Value, name: &str) -> &'a Value {
    record["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f[0] == name)
        .map(|f| &f[1])
        .unwrap_or_else(|| panic!("no field {name} in {record}"))
}

fn of_type<'a>(records: &'a [Value], kind: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
    records.iter().filter(move |r| r["type"] == kind)
}

/// Checks the decoded record against what the expected records describe.
fn check_decoded(mcap: &Path, expected: &[Value]) {
    let record = read_mcap(mcap).unwrap_or_else(|e| panic!("{e}"));
    assert!(!record.partial, "{}", mcap.display());
    let mut channels: BTreeMap<String, (String, u64)> = BTreeMap::new();
    for channel in of_type(expected, "Channel") {
        let topic = field(channel, "topic").as_str().unwrap().to_string();
        channels.insert(
            field(channel, "id").as_str().unwrap().to_string(),
            (topic, 0),
        );
    }
    for message in of_type(expected, "Message") {
        channels
            .get_mut(field(message, "channel_id").as_str().unwrap())
            .unwrap()
            .1 += 1;
    }
    let decoded: Vec<(String, u64)> = record
        .other_channels
        .iter()
        .map(|c| (c.topic.clone(), c.message_count))
        .collect();
    let wanted: Vec<(String, u64)> = channels.into_values().collect();
    assert_eq!(
        decoded,
        wanted,
        "{}: channels and message counts",
        mcap.display()
    );
    assert!(
        record.channels.is_empty(),
        "no fixture holds beco JSON channels"
    );
    let metadata: Vec<(String, Value)> = of_type(expected, "Metadata")
        .map(|m| {
            (
                field(m, "name").as_str().unwrap().to_string(),
                field(m, "metadata").clone(),
            )
        })
        .collect();
    let decoded: Vec<(String, Value)> = record
        .metadata
        .iter()
        .map(|m| (m.name.clone(), json!(m.metadata)))
        .collect();
    assert_eq!(decoded, metadata, "{}: metadata", mcap.display());
    let attachments: Vec<(String, String, u64, u64, u64)> = of_type(expected, "Attachment")
        .map(|a| {
            let number = |name| field(a, name).as_str().unwrap().parse::<u64>().unwrap();
            (
                field(a, "name").as_str().unwrap().to_string(),
                field(a, "media_type").as_str().unwrap().to_string(),
                number("log_time"),
                number("create_time"),
                field(a, "data").as_array().unwrap().len() as u64,
            )
        })
        .collect();
    let decoded: Vec<(String, String, u64, u64, u64)> = record
        .attachments
        .iter()
        .map(|a| {
            (
                a.name.clone(),
                a.media_type.clone(),
                a.log_time_ns,
                a.create_time_ns,
                a.size_bytes,
            )
        })
        .collect();
    assert_eq!(decoded, attachments, "{}: attachments", mcap.display());
    let indexed = of_type(expected, "ChunkIndex").next().is_some();
    assert_eq!(
        record.read_mode,
        if indexed { "indexed" } else { "linear" },
        "{}",
        mcap.display()
    );
}

#[test]
fn conformance_fixtures() {
    let Some(dir) = crate::common::shared_file("mcap_conformance") else {
        return;
    };
    let pairs = fixtures(&dir);
    assert!(!pairs.is_empty(), "no fixtures in {}", dir.display());
    for (mcap, expected_path) in &pairs {
        let expected: Value =
            serde_json::from_str(&std::fs::read_to_string(expected_path).unwrap()).unwrap();
        let expected = expected["records"].as_array().unwrap();
        let mut collect = Collect(Vec::new());
        let end = for_each_record(mcap, &mut collect).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(end, ReadEnd::Complete, "{}", mcap.display());
        assert_eq!(
            collect.0.len(),
            expected.len(),
            "{}: record count",
            mcap.display()
        );
        for (i, (got, want)) in collect.0.iter().zip(expected).enumerate() {
            assert_eq!(got, want, "{}: record {i}", mcap.display());
        }
        check_decoded(mcap, expected);
    }
    eprintln!("mcap_conformance: {} fixtures checked", pairs.len());
    assert!(
        pairs.len() >= 16,
        "expected the 16 fixtures of PROVENANCE.md, found {}",
        pairs.len()
    );
}
