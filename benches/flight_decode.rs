//! Decoding throughput of MCAP flight records (samples/s): both schemas (`beco.Sample`,
//! one sample per message; `beco.Block`, 1000 samples per message), uncompressed and zstd
//! chunks, two channels at 10 kHz.
//!
//! The record lasts `BECO_BENCH_SECONDS` seconds (default 10, so the whole bench stays
//! short); the target is a 10-minute, 2-channel, 10 kHz record (12·10⁶ samples) decoded in
//! a few seconds: run with `BECO_BENCH_SECONDS=600` to measure that size directly.
//! Measured so (2 cores shared with other builds, load average 2 to 4): 1.6 s for
//! `beco.Block` uncompressed, 2.0 s zstd, 1.7 s lz4; 3.3 s for `beco.Sample`
//! uncompressed, 4.6 s zstd (one JSON message per sample).

#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::flight::{self, ReadOptions};
use criterion::{measurement::Measurement, Criterion, Throughput};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

const RATE_HZ: u64 = 10_000;
const BLOCK_LEN: usize = 1000;

fn seconds() -> u64 {
    std::env::var("BECO_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10)
}

fn accel_g(i: u64, channel: u64) -> f64 {
    (i as f64 * 0.0123 + channel as f64).sin() * 0.37
}

/// Writes a two-channel record with mcap's writer in the given schema and compression.
fn write_record(path: &Path, block: bool, compression: Option<mcap::Compression>, samples: u64) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let options = mcap::WriteOptions::new().compression(compression);
    let mut writer = options.create(file).unwrap();
    let schema_name = if block { "beco.Block" } else { "beco.Sample" };
    let schema = writer.add_schema(schema_name, "jsonschema", b"{}").unwrap();
    let metadata = BTreeMap::from([("unit".to_string(), "g".to_string())]);
    let ids: Vec<u16> = ["/accel/ch12", "/accel/ch11"]
        .iter()
        .map(|topic| {
            writer
                .add_channel(schema, topic, "json", &metadata)
                .unwrap()
        })
        .collect();
    let dt_ns = 1_000_000_000 / RATE_HZ;
    let step = if block { BLOCK_LEN as u64 } else { 1 };
    for start in (0..samples).step_by(step as usize) {
        for (k, &id) in ids.iter().enumerate() {
            let data = if block {
                let values: Vec<f64> = (start..start + step)
                    .map(|i| accel_g(i, k as u64))
                    .collect();
                serde_json::json!({"start_time_ns": start * dt_ns, "sample_rate_hz": RATE_HZ, "values": values}).to_string()
            } else {
                serde_json::json!({"value": accel_g(start, k as u64)}).to_string()
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: 0,
                log_time: start * dt_ns,
                publish_time: start * dt_ns,
            };
            writer
                .write_to_known_channel(&header, data.as_bytes())
                .unwrap();
        }
    }
    writer.finish().unwrap();
}

fn bench_decode<M: Measurement>(c: &mut Criterion<M>) {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("beco-bench-flight-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let samples_per_channel = seconds() * RATE_HZ;
    let mut group = c.benchmark_group("flight_decode");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    group.throughput(Throughput::Elements(2 * samples_per_channel));
    let variants = [
        ("sample_uncompressed", false, None),
        ("sample_zstd", false, Some(mcap::Compression::Zstd)),
        ("block_uncompressed", true, None),
        ("block_zstd", true, Some(mcap::Compression::Zstd)),
        ("block_lz4", true, Some(mcap::Compression::Lz4)),
    ];
    for (name, block, compression) in variants {
        let path = dir.join(format!("{name}.mcap"));
        write_record(&path, block, compression, samples_per_channel);
        group.bench_function(name, |b| {
            b.iter(|| {
                let record = flight::read_record(&path, &ReadOptions::default()).unwrap();
                assert_eq!(record.channels[0].len() as u64, samples_per_channel);
                record
            })
        });
    }
    group.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

cpu_clock::main_with_clock!(bench_decode);
