//! Flight records: round trips (MCAP→MCAP, WAV→MCAP, CSV→MCAP, exact in samples and
//! times), records written by mcap's own writer (both schemas, uncompressed, lz4, with and
//! without a summary, out of order), the Ranger channel conversion against the
//! memorandum's formula, time-base handling, and every kind of bad record.

use beco::flight::{
    self, convert, csv, mcap_read, FlightMetadata, FlightRecord, McapWriter, ProblemKind,
    ReadOptions, SampleTimes,
};
use beco::model::{JointId, LoadOptions, Model};
use beco::FlightError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-flight-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ranger() -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/ranger_final.toml");
    Model::load(path, LoadOptions::default()).unwrap()
}

fn flight_metadata() -> FlightMetadata {
    FlightMetadata {
        vehicle: Some("Ranger VII".into()),
        flight: Some("Atlas 250D".into()),
        event: Some("BECO".into()),
        event_time_ns: Some(1_500_000_000),
        extra: BTreeMap::new(),
    }
}

/// Values that stress a decimal round trip.
fn awkward(n: usize, phase: f64) -> Vec<f64> {
    (0..n)
        .map(|i| ((i as f64 * 0.37 + phase).sin() * 1e-3) / 3.0 + 1e-17 * i as f64)
        .collect()
}

const RATE_HZ: f64 = 10_000.0;
const T0_NS: i64 = 1_000_000_000;

/// A two-channel record (ch12, ch11) written by beco's writer.
fn write_pair(path: &Path, n: usize) -> (Vec<f64>, Vec<f64>) {
    let (a12, a11) = (awkward(n, 0.0), awkward(n, 1.0));
    let mut writer = McapWriter::create(path, Some("name = \"x\"\n"), &flight_metadata()).unwrap();
    for (topic, values) in [("/accel/ch12", &a12), ("/accel/ch11", &a11)] {
        let id = writer.add_channel(topic, "g").unwrap();
        let times = SampleTimes::Uniform {
            t0_ns: T0_NS,
            sample_rate_hz: RATE_HZ,
        };
        writer.write_samples(id, times, values).unwrap();
    }
    writer.finish().unwrap();
    (a12, a11)
}

fn read(path: &Path) -> FlightRecord {
    flight::read_record(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn kinds(record: &FlightRecord) -> Vec<ProblemKind> {
    record.problems.iter().map(|p| p.kind).collect()
}

/// Copies every channel of `record` to a new MCAP and reads it back.
fn copy_to_mcap(record: &FlightRecord, path: &Path) -> FlightRecord {
    let mut writer = McapWriter::create(path, None, &record.flight).unwrap();
    for channel in &record.channels {
        let topic = channel
            .topic
            .clone()
            .unwrap_or_else(|| format!("/accel/{}", channel.name));
        let id = writer
            .add_channel(&topic, channel.unit.as_deref().unwrap_or("g"))
            .unwrap();
        writer
            .write_samples(id, SampleTimes::Stamps(&channel.times_ns), &channel.values)
            .unwrap();
    }
    writer.finish().unwrap();
    read(path)
}

fn assert_same_samples(a: &FlightRecord, b: &FlightRecord) {
    assert_eq!(a.channels.len(), b.channels.len());
    for (x, y) in a.channels.iter().zip(&b.channels) {
        assert_eq!(x.times_ns, y.times_ns, "{} times", x.name);
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&x.values), bits(&y.values), "{} values", x.name);
    }
}

#[test]
fn mcap_to_mcap_round_trip_is_exact() {
    let d = dir("mcap-rt");
    let (a12, a11) = write_pair(&d.join("a.mcap"), 2000);
    let record = read(&d.join("a.mcap"));
    assert_eq!(record.read_mode, "indexed");
    assert_eq!(record.flight, flight_metadata());
    assert_eq!(record.spec_text.as_deref(), Some("name = \"x\"\n"));
    assert!(record.problems.is_empty(), "{:?}", record.problems);
    let ch12 = record.channel("/accel/ch12").unwrap();
    assert_eq!(ch12.values, a12);
    assert_eq!(record.channel("/accel/ch11").unwrap().values, a11);
    assert_eq!(ch12.unit.as_deref(), Some("g"));
    assert_eq!(ch12.times_ns[1] - ch12.times_ns[0], 100_000);
    assert_eq!(ch12.sample_rate_hz(), Some(RATE_HZ));
    let copy = copy_to_mcap(&record, &d.join("b.mcap"));
    assert_same_samples(&record, &copy);
    assert_eq!(copy.flight, record.flight);
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "no temporary file left: {names:?}");
}

#[test]
fn wav_to_mcap_round_trip_is_exact() {
    let d = dir("wav-rt");
    let path = d.join("tape.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 8000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    let (a12, a11) = (awkward(500, 0.0), awkward(500, 2.0));
    for i in 0..500 {
        w.write_sample(a12[i] as f32).unwrap();
        w.write_sample(a11[i] as f32).unwrap();
    }
    w.finalize().unwrap();
    let options = ReadOptions {
        channel_names: vec!["ch12".into(), "ch11".into()],
        full_scale_g: None,
        start_time_ns: 2 * T0_NS,
        ..ReadOptions::default()
    };
    let record = flight::read_record(&path, &options).unwrap();
    assert!(record.problems.is_empty(), "{:?}", record.problems);
    let ch11 = record.channel("ch11").unwrap();
    assert_eq!(ch11.values[7], f64::from(a11[7] as f32));
    assert_eq!(ch11.times_ns[3], 2 * T0_NS + 375_000);
    let copy = copy_to_mcap(&record, &d.join("tape.mcap"));
    assert_same_samples(&record, &copy);
}

#[test]
fn integer_wav_is_scaled_by_full_scale_and_rails_are_saturation() {
    let d = dir("wav-int");
    let path = d.join("tape16.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 1000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    for code in [0i16, 16384, -32768, 100, i16::MAX, 5] {
        w.write_sample(code).unwrap();
    }
    w.finalize().unwrap();
    let mut options = ReadOptions {
        channel_names: vec!["ch12".into()],
        full_scale_g: None,
        start_time_ns: 0,
        ..ReadOptions::default()
    };
    let error = flight::read_record(&path, &options)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("tape16.wav") && error.contains("full scale"),
        "{error}"
    );
    options.full_scale_g = Some(8.0);
    let record = flight::read_record(&path, &options).unwrap();
    assert_eq!(record.channels[0].values[..3], [0.0, 4.0, -8.0]);
    assert_eq!(kinds(&record), [ProblemKind::Saturated]);
    assert_eq!(record.problems[0].time_ns, Some(2_000_000));
    assert!(record.problems[0].message.contains("2 sample(s)"));
    let copy = copy_to_mcap(&record, &d.join("tape16.mcap"));
    assert_same_samples(&record, &copy);
}

#[test]
fn csv_to_mcap_round_trip_is_exact() {
    let d = dir("csv-rt");
    let path = d.join("flight.csv");
    let text = "time_s,ch12,ch11\n0.000000000,0.1,-3e-5\n0.000100001,0.30000000000000004,1.7976931348623157e308\n0.0002,-0,5e-324\n";
    std::fs::write(&path, text).unwrap();
    let record = read(&path);
    assert_eq!(
        record.channel("ch12").unwrap().times_ns,
        [0, 100_001, 200_000]
    );
    assert_eq!(record.channel("ch11").unwrap().values[2], 5e-324);
    let copy = copy_to_mcap(&record, &d.join("flight.mcap"));
    assert_same_samples(&record, &copy);
    let table = csv::record_table(&record).unwrap();
    csv::write_csv(&d.join("again.csv"), &table).unwrap();
    assert_same_samples(&record, &read(&d.join("again.csv")));
}

/// An MCAP written by mcap's own writer, in the given layout, with JSON as another
/// writer (Python's json) would produce it.
fn foreign_mcap(
    path: &Path,
    compression: Option<mcap::Compression>,
    summary: bool,
    messages: &[(&str, u64, String)],
) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let options = mcap::WriteOptions::new()
        .compression(compression)
        .emit_summary_records(summary)
        .emit_summary_offsets(summary)
        .emit_chunk_indexes(summary)
        .emit_statistics(summary)
        .emit_message_indexes(summary)
        .chunk_size(Some(256));
    let mut writer = options.create(file).unwrap();
    let sample = writer
        .add_schema("beco.Sample", "jsonschema", b"{}")
        .unwrap();
    let block = writer
        .add_schema("beco.Block", "jsonschema", b"{}")
        .unwrap();
    let mut ids = BTreeMap::new();
    for (topic, log_time, data) in messages {
        let schema = if data.contains("values") {
            block
        } else {
            sample
        };
        let id = *ids.entry(topic.to_string()).or_insert_with(|| {
            let metadata = if topic.ends_with("ch12") {
                BTreeMap::from([("unit".to_string(), "g".to_string())])
            } else {
                BTreeMap::new()
            };
            writer
                .add_channel(schema, topic, "json", &metadata)
                .unwrap()
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: 0,
            log_time: *log_time,
            publish_time: *log_time,
        };
        writer
            .write_to_known_channel(&header, data.as_bytes())
            .unwrap();
    }
    writer.finish().unwrap();
}

#[test]
fn reads_other_writers_both_schemas_all_layouts() {
    let d = dir("foreign");
    let mut messages: Vec<(&str, u64, String)> = Vec::new();
    for k in 0..20u64 {
        messages.push(("/accel/ch12", 1000 + k * 10, format!("{{\"value\": {k}}}")));
    }
    messages.swap(3, 9); // out of log-time order in the file
    for block in 0..4u64 {
        let values: Vec<String> = (0..5).map(|i| format!("{}.5", block * 5 + i)).collect();
        let start = 1000 + block * 50;
        let data = format!(
            "{{\"start_time_ns\": {start}, \"sample_rate_hz\": 1e8, \"values\": [{}]}}",
            values.join(", ")
        );
        messages.push(("/accel/ch11", start, data));
    }
    let layouts = [
        (None, true, "indexed"),
        (None, false, "linear"),
        (Some(mcap::Compression::Lz4), true, "indexed"),
        (Some(mcap::Compression::Zstd), false, "linear"),
    ];
    for (i, (compression, summary, mode)) in layouts.into_iter().enumerate() {
        let path = d.join(format!("foreign{i}.mcap"));
        foreign_mcap(&path, compression, summary, &messages);
        let record = read(&path);
        assert_eq!(record.read_mode, mode);
        let ch12 = record.channel("/accel/ch12").unwrap();
        assert_eq!(
            ch12.values,
            (0..20).map(f64::from).collect::<Vec<_>>(),
            "sorted by log time"
        );
        assert_eq!(
            ch12.times_ns,
            (0..20).map(|k| 1000 + k * 10).collect::<Vec<i64>>()
        );
        let ch11 = record.channel("/accel/ch11").unwrap();
        assert_eq!(ch11.unit, None, "no metadata: unit unknown");
        assert_eq!(ch11.schema, "beco.Block");
        assert_eq!(
            ch11.values,
            (0..20).map(|v| v as f64 + 0.5).collect::<Vec<_>>()
        );
        assert_eq!(
            ch11.times_ns,
            (0..20).map(|k| 1000 + k * 10).collect::<Vec<i64>>()
        );
        assert_eq!(
            kinds(&record),
            [ProblemKind::Reordered],
            "{:?}",
            record.problems
        );
    }
}

#[test]
fn ranger_conversion_is_the_memorandum_formula() {
    let model = ranger();
    let mut record = FlightRecord::clone(&read_csv_text(
        "time_s,ch12,ch11\n0,1,0\n0.001,0,1\n0.002,0.5,-2\n",
    ));
    let series = flight::joint_accelerations(&record, &model).unwrap();
    assert_eq!(series.len(), 1);
    let s = &series[0];
    assert_eq!(
        (s.joint, s.column_name().as_str(), s.topic().as_str()),
        (
            JointId::new(43),
            "theta43_ddot_rad_s2",
            "/derived/theta43_ddot"
        )
    );
    let g_over_d = 386.0 / 60.5;
    let formula = |a12: f64, a11: f64| g_over_d * (a12 + 3.5 / 4.4 * a11);
    for (i, (a12, a11)) in [(1.0, 0.0), (0.0, 1.0), (0.5, -2.0)]
        .into_iter()
        .enumerate()
    {
        let rel = (s.accel_rad_s2[i] - formula(a12, a11)).abs() / formula(a12, a11).abs();
        assert!(
            rel < 1e-6,
            "sample {i}: {} vs {}",
            s.accel_rad_s2[i],
            formula(a12, a11)
        );
    }
    assert!(
        (s.accel_rad_s2[0] - 6.4).abs() / 6.4 < 0.005,
        "≈ 6.4 per g of ch12: {}",
        s.accel_rad_s2[0]
    );
    assert!(
        (s.accel_rad_s2[1] - 5.1).abs() / 5.1 < 0.006,
        "≈ 5.1 per g of ch11: {}",
        s.accel_rad_s2[1]
    );
    record.channels.pop();
    let error = flight::joint_accelerations(&record, &model).unwrap_err();
    assert!(matches!(error, FlightError::MissingChannel { .. }));
    let text = error.to_string();
    assert!(
        text.contains("mem.csv") && text.contains("ch11") && text.contains("/accel/ch11"),
        "{text}"
    );
}

fn read_csv_text(text: &str) -> FlightRecord {
    let d = dir(&format!(
        "csv-{:x}",
        text.len() * 31 + text.bytes().map(usize::from).sum::<usize>()
    ));
    let path = d.join("mem.csv");
    std::fs::write(&path, text).unwrap();
    read(&path)
}

#[test]
fn spec_without_sensors_says_so() {
    let model = ranger();
    let record = read_csv_text("time_s,ch12\n0,1\n0.001,2\n");
    let error = convert::joint_acceleration(&record, &model, JointId::new(41))
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("ranger_final.toml") && error.contains("joint 41"),
        "{error}"
    );
    let model = model.with_sensors(Vec::new()).unwrap();
    let error = flight::joint_accelerations(&record, &model)
        .unwrap_err()
        .to_string();
    assert!(error.contains("declares no [[sensors]]"), "{error}");
}

/// ch12 on one clock, ch11 on another, offset by 37 µs: the linear signal is interpolated
/// exactly onto ch12's time stamps within the overlap.
#[test]
fn offset_clocks_are_interpolated_and_other_rates_refused() {
    let mut text = String::from("time_s,ch12\n");
    let mut text11 = String::from("time_s,ch11\n");
    for i in 0..100 {
        text += &format!("{:.9},{}\n", i as f64 * 1e-3, 1.0);
        let t = i as f64 * 1e-3 + 37e-6;
        text11 += &format!("{t:.9},{}\n", 2.0 * t);
    }
    let mut record = read_csv_text(&text);
    let other = read_csv_text(&text11);
    record.channels.push(other.channels[0].clone());
    let series = flight::joint_accelerations(&record, &ranger()).unwrap();
    let s = &series[0];
    assert!(s.resampled);
    assert_eq!(
        s.times_ns[0], 1_000_000,
        "first ch12 time inside the overlap"
    );
    assert_eq!(s.times_ns.len(), 99);
    let g_over_d = 386.0 / 60.5;
    for (t, v) in s.times_ns.iter().zip(&s.accel_rad_s2) {
        let expected = g_over_d * (1.0 + 0.7954545 * 2.0 * (*t as f64 / 1e9));
        assert!((v - expected).abs() < 1e-9, "{t}: {v} vs {expected}");
    }
    let mut half_rate = record.clone();
    let ch11 = &mut half_rate.channels[1];
    ch11.times_ns = ch11.times_ns.iter().map(|t| 2 * t).collect();
    let error = flight::joint_accelerations(&half_rate, &ranger())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("ch11") && error.contains("500.000 Hz") && error.contains("anti-alias"),
        "{error}"
    );
}

#[test]
fn truncated_mcap_keeps_what_came_before() {
    let d = dir("truncated");
    let path = d.join("full.mcap");
    let (a12, a11) = write_pair(&path, 30_000);
    let bytes = std::fs::read(&path).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let record = read(&cut);
    assert!(record.partial);
    assert_eq!(record.read_mode, "linear");
    assert_eq!(record.problems[0].kind, ProblemKind::Truncated);
    let message = record.problems[0].to_string();
    assert!(
        message.contains("partial") && message.contains("kept"),
        "{message}"
    );
    assert_eq!(
        record.channel("/accel/ch12").unwrap().values,
        a12,
        "written first, complete"
    );
    let ch11 = record.channel("/accel/ch11").unwrap();
    assert!(!ch11.is_empty() && ch11.len() < a11.len(), "{}", ch11.len());
    assert_eq!(
        ch11.values,
        a11[..ch11.len()],
        "the kept samples are the first ones, unchanged"
    );
}

/// Every cut of a small file and every flipped byte: an answer or an error, never a panic.
#[test]
fn damaged_files_never_panic() {
    let d = dir("fuzz");
    let path = d.join("small.mcap");
    write_pair(&path, 40);
    let bytes = std::fs::read(&path).unwrap();
    let damaged = d.join("damaged.mcap");
    for cut in 0..bytes.len() {
        std::fs::write(&damaged, &bytes[..cut]).unwrap();
        let _ = flight::read_record(&damaged, &ReadOptions::default());
    }
    for i in 0..bytes.len() {
        let mut copy = bytes.clone();
        copy[i] ^= 0x5a;
        std::fs::write(&damaged, &copy).unwrap();
        let _ = flight::read_record(&damaged, &ReadOptions::default());
    }
    std::fs::write(&damaged, b"not an mcap file at all").unwrap();
    let error = flight::read_record(&damaged, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("damaged.mcap") && error.contains("not an MCAP file"),
        "{error}"
    );
}

/// An uncompressed chunked file from mcap's writer, with one digit of a message changed.
#[test]
fn bad_chunk_crc_names_chunk_channel_and_time() {
    let d = dir("crc");
    let path = d.join("crc.mcap");
    let messages: Vec<(&str, u64, String)> = (0..50u64)
        .map(|k| {
            (
                "/accel/ch12",
                5_000_000_000 + k,
                format!("{{\"value\": 0.{k:03}}}"),
            )
        })
        .collect();
    foreign_mcap(&path, None, true, &messages);
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes.windows(5).position(|w| w == b"0.007").unwrap();
    bytes[at + 4] = b'8';
    std::fs::write(&path, &bytes).unwrap();
    let error = flight::read_record(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("crc.mcap")
            && error.contains("CRC")
            && error.contains("/accel/ch12")
            && error.contains("5.0000000"),
        "{error}"
    );
    let mut linear = bytes.clone();
    let footer = linear.len() - 8 - 29; // drop the summary: footer offsets to zero
    linear[footer + 9..footer + 25].fill(0);
    std::fs::write(&path, &linear).unwrap();
    let error = flight::read_record(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("CRC") && error.contains("/accel/ch12"),
        "linear: {error}"
    );
}

#[test]
fn unknown_compression_is_named() {
    let d = dir("compression");
    let path = d.join("lz4.mcap");
    let messages: Vec<(&str, u64, String)> = (0..50u64)
        .map(|k| ("/accel/ch12", k, format!("{{\"value\": {k}}}")))
        .collect();
    foreign_mcap(&path, Some(mcap::Compression::Lz4), true, &messages);
    let mut bytes = std::fs::read(&path).unwrap();
    while let Some(at) = bytes.windows(3).position(|w| w == b"lz4") {
        bytes[at..at + 3].copy_from_slice(b"xz9");
    }
    std::fs::write(&path, &bytes).unwrap();
    let error = flight::read_record(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("lz4.mcap") && error.contains("chunk 1") && error.contains("xz9"),
        "{error}"
    );
}

fn sample_record(path: &Path, times_ns: &[i64], values: &[f64]) -> FlightRecord {
    let mut writer = McapWriter::create(path, None, &FlightMetadata::default()).unwrap();
    let id = writer.add_channel("/accel/ch12", "g").unwrap();
    writer
        .write_samples(id, SampleTimes::Stamps(times_ns), values)
        .unwrap();
    let id = writer.add_channel("/accel/ch11", "g").unwrap();
    writer
        .write_samples(id, SampleTimes::Stamps(times_ns), values)
        .unwrap();
    writer.finish().unwrap();
    read(path)
}

fn conversion_error(record: &FlightRecord) -> String {
    flight::joint_accelerations(record, &ranger())
        .unwrap_err()
        .to_string()
}

#[test]
fn gap_is_found_and_blocks_conversion() {
    let d = dir("gap");
    let mut times: Vec<i64> = (0..100).map(|i| i * 1000).collect();
    times.extend((150..200).map(|i| i * 1000));
    let values = vec![0.1; times.len()];
    let record = sample_record(&d.join("gap.mcap"), &times, &values);
    let gap = record
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::Gap)
        .unwrap();
    assert_eq!(
        (gap.channel.as_deref(), gap.time_ns),
        (Some("/accel/ch12"), Some(99_000))
    );
    let error = conversion_error(&record);
    assert!(
        error.contains("gap.mcap")
            && error.contains("/accel/ch12")
            && error.contains("0.000099000 s")
            && error.contains("gap"),
        "{error}"
    );
}

#[test]
fn duplicate_time_is_found_and_blocks_conversion() {
    let d = dir("dup");
    let times = [0, 1000, 2000, 2000, 3000, 4000];
    let record = sample_record(&d.join("dup.mcap"), &times, &[0.0, 0.1, 0.2, 0.3, 0.4, 0.5]);
    let p = record
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::DuplicateTime)
        .unwrap();
    assert_eq!(p.time_ns, Some(2000));
    assert!(conversion_error(&record).contains("duplicate time"));
}

#[test]
fn non_monotonic_csv_time_is_found_and_blocks_conversion() {
    let record = read_csv_text("time_s,ch12,ch11\n0,1,1\n0.002,1,1\n0.001,1,1\n0.003,1,1\n");
    let p = record
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::NonMonotonicTime)
        .unwrap();
    assert_eq!(
        (p.channel.as_deref(), p.time_ns),
        (Some("ch12"), Some(1_000_000))
    );
    let error = conversion_error(&record);
    assert!(
        error.contains("mem.csv") && error.contains("ch12") && error.contains("non-monotonic"),
        "{error}"
    );
}

#[test]
fn nan_samples_are_found_in_mcap_and_csv() {
    let d = dir("nan");
    let record = sample_record(
        &d.join("nan.mcap"),
        &[0, 10, 20, 30],
        &[0.0, f64::NAN, 0.2, 0.3],
    );
    let p = record
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::NonFinite)
        .unwrap();
    assert_eq!(
        (p.channel.as_deref(), p.time_ns),
        (Some("/accel/ch12"), Some(10))
    );
    assert!(conversion_error(&record).contains("non-finite"));
    let record = read_csv_text("time_s,ch12\n0,1\n0.001,NaN\n0.002,\n");
    assert!(
        record.problems[0].message.contains("2 NaN"),
        "{:?}",
        record.problems
    );
}

#[test]
fn saturation_is_reported_with_the_conversion() {
    let d = dir("sat");
    let values = [0.1, 3.0, 3.0, 3.0, -1.0, 0.2, 0.0, 0.5];
    let times: Vec<i64> = (0..8).map(|i| i * 100).collect();
    let record = sample_record(&d.join("sat.mcap"), &times, &values);
    let p = record
        .problems
        .iter()
        .find(|p| p.kind == ProblemKind::Saturated)
        .unwrap();
    assert_eq!(p.time_ns, Some(100));
    assert!(
        flight::joint_accelerations(&record, &ranger()).is_ok(),
        "saturation is a warning"
    );
    let mut options = ReadOptions {
        full_scale_g: Some(0.4),
        ..ReadOptions::default()
    };
    options.channel_names.clear();
    let record = flight::read_record(&d.join("sat.mcap"), &options).unwrap();
    assert!(record
        .problems
        .iter()
        .any(|p| p.kind == ProblemKind::Saturated && p.message.contains("full scale 0.4")));
}

#[test]
fn truncated_wav_is_partial() {
    let d = dir("wav-cut");
    let path = d.join("cut.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 1000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    for i in 0..1000 {
        w.write_sample(i as f32).unwrap();
    }
    w.finalize().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 6]).unwrap();
    let options = ReadOptions {
        channel_names: vec!["ch12".into(), "ch11".into()],
        ..ReadOptions::default()
    };
    let record = flight::read_record(&path, &options).unwrap();
    assert!(record.partial);
    assert_eq!(record.channels[0].len(), 499);
    assert_eq!(record.problems[0].kind, ProblemKind::Truncated);
    let error = flight::read_record(
        &path,
        &ReadOptions {
            channel_names: vec!["ch12".into()],
            ..ReadOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        error.contains("cut.wav") && error.contains("2 channel(s)"),
        "{error}"
    );
}

#[test]
fn block_writer_round_trip() {
    let d = dir("block");
    let path = d.join("block.mcap");
    let values = awkward(1000, 0.5);
    let mut writer = McapWriter::create(&path, None, &FlightMetadata::default()).unwrap();
    let id = writer.add_block_channel("/accel/ch12", "g").unwrap();
    for (k, chunk) in values.chunks(250).enumerate() {
        writer
            .write_block(id, T0_NS + k as i64 * 25_000_000, RATE_HZ, chunk)
            .unwrap();
    }
    writer.finish().unwrap();
    let record = read(&path);
    let c = record.channel("/accel/ch12").unwrap();
    assert_eq!(c.values, values);
    assert_eq!(
        c.times_ns,
        (0..1000).map(|i| T0_NS + i * 100_000).collect::<Vec<_>>()
    );
    assert!(record.problems.is_empty(), "{:?}", record.problems);
    assert_eq!(mcap_read::SPEC_ATTACHMENT_NAME, "spec.toml");
}

/// A summary whose chunk index points astray: the file is read linearly instead.
#[test]
fn broken_chunk_index_falls_back_to_linear_reading() {
    let d = dir("index");
    let path = d.join("index.mcap");
    let messages: Vec<(&str, u64, String)> = (0..50u64)
        .map(|k| ("/accel/ch12", k, format!("{{\"value\": {k}}}")))
        .collect();
    foreign_mcap(&path, None, true, &messages);
    let mut bytes = std::fs::read(&path).unwrap();
    let footer = bytes.len() - 8 - 29;
    let summary_start =
        u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    let mut at = summary_start;
    while bytes[at] != 0x08 {
        at += 9 + u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    bytes[at + 9 + 16] ^= 0x01; // chunk_start_offset
    std::fs::write(&path, &bytes).unwrap();
    let record = read(&path);
    assert_eq!(record.read_mode, "linear");
    assert_eq!(
        record.channel("/accel/ch12").unwrap().values,
        (0..50).map(f64::from).collect::<Vec<_>>()
    );
}

/// Damaged WAV and CSV files: an answer or an error, never a panic.
#[test]
fn damaged_wav_and_csv_never_panic() {
    let d = dir("fuzz-wav");
    let path = d.join("small.wav");
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 1000,
        bits_per_sample: 24,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    for i in 0..40 {
        w.write_sample(i * 1000).unwrap();
    }
    w.finalize().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let damaged = d.join("damaged.wav");
    let options = ReadOptions {
        channel_names: vec!["ch12".into(), "ch11".into()],
        full_scale_g: Some(5.0),
        start_time_ns: 0,
        ..ReadOptions::default()
    };
    for i in 0..bytes.len() {
        for (cut, flip) in [(i, None), (bytes.len(), Some(i))] {
            let mut copy = bytes[..cut].to_vec();
            if let Some(at) = flip {
                copy[at] ^= 0xa5;
            }
            std::fs::write(&damaged, &copy).unwrap();
            let _ = flight::read_record(&damaged, &options);
        }
    }
    let csv_path = d.join("damaged.csv");
    for text in [
        "",
        "time_s\n",
        "x,y\n1,2\n",
        "time_s,a\n1\n",
        "time_s,a\nq,1\n",
        "time_s,a\n1,w\n",
        "time_s,a\n1e999,1\n",
        "time_s,a\n99999999999999999999,1\n",
    ] {
        std::fs::write(&csv_path, text).unwrap();
        let _ = flight::read_record(&csv_path, &ReadOptions::default());
    }
}

/// A writer dropped before `finish` (a failed run) leaves neither the target nor its
/// temporary file; an existing target is left as it was.
#[test]
fn unfinished_writer_leaves_target_untouched() {
    let d = dir("unfinished");
    let path = d.join("result.mcap");
    std::fs::write(&path, b"old").unwrap();
    let mut writer = McapWriter::create(&path, None, &FlightMetadata::default()).unwrap();
    let id = writer
        .add_channel("/derived/theta43_ddot", "rad/s^2")
        .unwrap();
    writer
        .write_samples(id, SampleTimes::Stamps(&[1, 2]), &[0.5, 0.25])
        .unwrap();
    let error = writer
        .write_samples(id, SampleTimes::Stamps(&[-5]), &[1.0])
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("result.mcap") && error.contains("negative"),
        "{error}"
    );
    drop(writer);
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "temporary file removed"
    );
}

#[test]
fn records_from_arrays_are_checked_like_files() {
    use beco::flight::{Channel, FlightMetadata, FlightRecord, RecordFormat};
    let channel = |name: &str, values: Vec<f64>| {
        let mut c = Channel::new(name, "array");
        c.times_ns = (0..values.len() as i64).map(|i| i * 250_000).collect();
        c.values = values;
        c
    };
    let mut values: Vec<f64> = (0..100).map(|i| (i as f64 * 0.1).sin()).collect();
    let clean = FlightRecord::from_channels(
        "<array>",
        FlightMetadata::default(),
        vec![channel("ch12", values.clone())],
        None,
    );
    assert_eq!(clean.format, RecordFormat::Memory);
    assert!(clean.problems.is_empty(), "{:?}", clean.problems);
    assert_eq!(
        clean.channel("ch12").unwrap().sample_rate_hz(),
        Some(4000.0)
    );
    values[40] = f64::NAN;
    let damaged = FlightRecord::from_channels(
        "<array>",
        FlightMetadata::default(),
        vec![channel("ch12", values)],
        None,
    );
    let problem = damaged.problems.first().expect("the NaN is reported");
    assert_eq!(problem.channel.as_deref(), Some("ch12"));
    assert_eq!(problem.time_ns, Some(40 * 250_000));
}
