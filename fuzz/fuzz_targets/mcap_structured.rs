//! Well-formed MCAP files with fuzzed content: the fuzz input chooses the layout (summary
//! or not, compression, chunk size), the schema of each channel (`beco.Sample`,
//! `beco.Block`, schemaless, another) and every message's log time and JSON payload, so
//! that the decoder behind the record structure is reached on every run.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::collections::BTreeMap;

/// Reads little pieces of the fuzz input, with zeros once it runs out.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn byte(&mut self) -> u8 {
        match self.0.split_first() {
            Some((&b, rest)) => {
                self.0 = rest;
                b
            }
            None => 0,
        }
    }

    fn u64(&mut self) -> u64 {
        (0..8).fold(0, |v, _| (v << 8) | u64::from(self.byte()))
    }

    /// Up to 255 bytes as text (lossy).
    fn text(&mut self) -> String {
        let n = usize::from(self.byte()).min(self.0.len());
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        String::from_utf8_lossy(head).into_owned()
    }
}

fn write(input: &mut Bytes<'_>) -> Option<Vec<u8>> {
    let layout = input.byte();
    let compression = match layout % 3 {
        0 => None,
        1 => Some(mcap::Compression::Zstd),
        _ => Some(mcap::Compression::Lz4),
    };
    let summary = layout & 4 != 0;
    let mut out = std::io::Cursor::new(Vec::new());
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .emit_summary_records(summary)
        .emit_summary_offsets(summary)
        .emit_chunk_indexes(summary)
        .emit_statistics(summary)
        .emit_message_indexes(summary)
        .chunk_size(Some(64 + 64 * u64::from(input.byte() % 16)))
        .create(&mut out)
        .ok()?;
    let mut channels = Vec::new();
    for k in 0..1 + input.byte() % 3 {
        let schema = match input.byte() % 4 {
            0 => Some(writer.add_schema("beco.Sample", "jsonschema", b"{}").ok()?),
            1 => Some(writer.add_schema("beco.Block", "jsonschema", b"{}").ok()?),
            2 => None,
            _ => Some(writer.add_schema("other", "protobuf", b"").ok()?),
        };
        let topic = ["/accel/ch12", "/accel/ch11", "/other"][usize::from(k)];
        let metadata = BTreeMap::from([("unit".to_string(), "g".to_string())]);
        let id = writer
            .add_channel(schema.unwrap_or(0), topic, "json", &metadata)
            .ok()?;
        channels.push(id);
    }
    let messages = usize::from(input.byte());
    let mut time = input.u64() >> 1;
    for sequence in 0..messages {
        let channel = channels[usize::from(input.byte()) % channels.len()];
        time = time.wrapping_add(u64::from(input.byte()) * 250_000);
        let payload = match input.byte() % 3 {
            0 => format!("{{\"value\": {}}}", input.text()),
            1 => format!(
                "{{\"start_time_ns\": {}, \"sample_rate_hz\": {}, \"values\": [{}]}}",
                time,
                input.text(),
                input.text()
            ),
            _ => input.text(),
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: sequence as u32,
            log_time: time,
            publish_time: time,
        };
        writer
            .write_to_known_channel(&header, payload.as_bytes())
            .ok()?;
    }
    writer.finish().ok()?;
    drop(writer);
    Some(out.into_inner())
}

fuzz_target!(|data: &[u8]| {
    let Some(bytes) = write(&mut Bytes(data)) else {
        return;
    };
    let path = beco_fuzz::scratch(&bytes, "mcap");
    if let Ok(record) = beco::flight::read_record(&path, &Default::default()) {
        beco_fuzz::check_record(&record);
    }
});
