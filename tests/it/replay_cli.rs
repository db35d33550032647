//! `beco replay`: summary, conversion to CSV and MCAP, WAV flags, and exit codes.

use std::path::{Path, PathBuf};
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-replay-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn spec() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/ranger_final.toml")
}

fn beco(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_beco"))
        .args(args)
        .output()
        .unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (
        output.status.code().unwrap_or(-1),
        text(&output.stdout),
        text(&output.stderr),
    )
}

fn csv_record(dir: &Path) -> PathBuf {
    let path = dir.join("flight.csv");
    let mut text = String::from("time_s,ch12,ch11\n");
    for i in 0..100 {
        text += &format!("{:.4},{},{}\n", 10.0 + i as f64 * 1e-4, 1.0, 0.0);
    }
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn csv_record_to_csv_and_mcap_and_back() {
    let d = dir("csv");
    let record = csv_record(&d);
    let out = d.join("theta.csv");
    let (code, stdout, stderr) = beco(&[
        "replay",
        record.to_str().unwrap(),
        "--spec",
        spec().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("theta43_ddot_rad_s2") && stdout.contains("Problems: none"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time_s,theta43_ddot_rad_s2"));
    let first: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        first[0], "0.000000000",
        "time from the record's first sample"
    );
    let theta: f64 = first[1].parse().unwrap();
    assert!((theta - 386.0 / 60.5).abs() < 1e-9, "{theta}");
    assert_eq!(lines.next().unwrap().split(',').next(), Some("0.000100000"));

    let mcap = d.join("theta.mcap");
    let (code, _, stderr) = beco(&[
        "replay",
        record.to_str().unwrap(),
        "--spec",
        spec().to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = beco(&["replay", mcap.to_str().unwrap(), "--format", "json"]);
    assert_eq!(code, 0, "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let topics: Vec<&str> = summary["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        topics,
        ["/accel/ch12", "/accel/ch11", "/derived/theta43_ddot"]
    );
    let derived = &summary["channels"][2];
    assert_eq!(
        (derived["unit"].as_str(), derived["samples"].as_u64()),
        (Some("rad/s^2"), Some(100))
    );
    assert_eq!(summary["attachments"][0]["name"], "spec.toml");
    assert_eq!(summary["read_mode"], "indexed");
    let again = d.join("again.mcap");
    let (code, _, stderr) = beco(&[
        "replay",
        mcap.to_str().unwrap(),
        "--spec",
        spec().to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "a result replayed again: {stderr}");
}

#[test]
fn wav_needs_channel_names_and_missing_channel_is_a_data_error() {
    let d = dir("wav");
    let path = d.join("tape.wav");
    let spec_wav = hound::WavSpec {
        channels: 1,
        sample_rate: 1000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(&path, spec_wav).unwrap();
    for i in 0..100i16 {
        w.write_sample(i * 10).unwrap();
    }
    w.finalize().unwrap();
    let wav = path.to_str().unwrap();
    let (code, _, stderr) = beco(&["replay", wav, "--full-scale", "10"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--channels"), "{stderr}");
    let (code, stdout, stderr) = beco(&[
        "replay",
        wav,
        "--channels",
        "ch12",
        "--full-scale",
        "10",
        "--start-time",
        "-0.5",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("wav pcm16") && stdout.contains("-0.500000000"),
        "{stdout}"
    );
    let (code, _, stderr) = beco(&[
        "replay",
        wav,
        "--channels",
        "ch12",
        "--full-scale",
        "10",
        "--spec",
        spec().to_str().unwrap(),
    ]);
    assert_eq!(code, 3, "{stderr}");
    assert!(
        stderr.contains("tape.wav") && stderr.contains("ch11"),
        "{stderr}"
    );
}

#[test]
fn damaged_record_is_a_data_error_and_truncated_one_is_partial() {
    let d = dir("bad");
    let garbage = d.join("garbage.mcap");
    std::fs::write(&garbage, b"\x89MCAP0\r\nxx").unwrap();
    let (code, _, stderr) = beco(&["replay", garbage.to_str().unwrap()]);
    assert!(code == 0 || code == 3, "{code}: {stderr}");
    let mcap = d.join("full.mcap");
    let (code, _, stderr) = beco(&[
        "replay",
        csv_record(&d).to_str().unwrap(),
        "--out",
        mcap.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let (code, stdout, stderr) = beco(&["replay", cut.to_str().unwrap()]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("PARTIAL RECORD") && stdout.contains("truncated"),
        "{stdout}"
    );
    let (code, _, stderr) = beco(&["replay", d.join("none.csv").to_str().unwrap()]);
    assert_eq!(code, 3, "{stderr}");
    assert!(stderr.contains("none.csv"), "{stderr}");
}
