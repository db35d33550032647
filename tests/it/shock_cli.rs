//! `beco srs`, run as the built binary: CSV, JSON and plot outputs, and clear errors
//! (exit 2 for usage, 3 for data, no panic) on bad input.

use crate::common;
use std::path::Path;
use std::process::{Command, Output};

fn beco(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_beco"))
        .args(args)
        .output()
        .expect("run beco")
}

/// A 10 ms unit half-sine and a unit step, 1 ms more of record, at 10 kHz.
fn record(dir: &Path) -> String {
    let mut text = String::from("time_s,halfsine,step\n");
    for k in 0..=110 {
        let t = k as f64 * 1e-4;
        let half = if k <= 100 {
            (std::f64::consts::PI * t / 0.01).sin()
        } else {
            0.0
        };
        text.push_str(&format!("{t},{half},1\n"));
    }
    let path = dir.join("record.csv");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn assert_fails(output: &Output, code: i32, needle: &str) {
    let message = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(code), "stderr: {message}");
    assert!(!message.contains("panicked"), "{message}");
    assert!(message.contains(needle), "`{needle}` not in: {message}");
}

#[test]
fn csv_gives_one_maximax_column_per_signal() {
    let dir = common::scratch("shock-cli", "csv");
    let file = record(&dir);
    let out = beco(&[
        "srs", &file, "--freqs", "81,100", "--q", "1e6", "--format", "csv",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "frequency_hz,halfsine,step");
    assert_eq!(lines.len(), 3);
    let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    // Undamped half-sine at f·T = 0.81: 1.7685; a step: 2.
    assert!((row[1] - 1.7685).abs() < 1e-3, "{row:?}");
    assert!((row[2] - 2.0).abs() < 1e-3, "{row:?}");
}

#[test]
fn json_has_primary_and_residual_and_the_plot_is_written() {
    let dir = common::scratch("shock-cli", "json");
    let file = record(&dir);
    let plot = dir.join("srs.svg").display().to_string();
    let out = beco(&[
        "srs", &file, "--fmin", "20", "--fmax", "2000", "--octave", "6", "--type", "pvel",
        "--format", "json", "--plot", &plot,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["type"], "pvel");
    // 2 kHz at 10 kHz is 5 points per cycle: upsampled by 2 for 10.
    assert_eq!(value["upsampling"], 2);
    let count = value["frequency_hz"].as_array().unwrap().len();
    assert_eq!(count, 41); // log2(100)·6 = 39.9 steps, then 2000 Hz itself
    let signal = &value["signals"][0];
    assert_eq!(signal["name"], "halfsine");
    for key in ["maximax", "positive", "negative"] {
        assert_eq!(signal[key].as_array().unwrap().len(), count);
        assert_eq!(signal["primary"][key].as_array().unwrap().len(), count);
        assert_eq!(signal["residual"][key].as_array().unwrap().len(), count);
    }
    assert!(std::fs::read_to_string(&plot).unwrap().contains("<svg"));
}

#[test]
fn bad_options_are_usage_errors() {
    let dir = common::scratch("shock-cli", "usage");
    let file = record(&dir);
    assert_fails(&beco(&["srs", &file, "--q", "0.3"]), 2, "Q = 0.3");
    assert_fails(
        &beco(&["srs", &file, "--fmax", "3000", "--no-upsample"]),
        2,
        "points per cycle",
    );
    assert_fails(&beco(&["srs", &file, "--freqs", "10,abc"]), 2, "`abc`");
    assert_fails(
        &beco(&["srs", &file, "--fmin", "100", "--fmax", "10"]),
        2,
        "frequency range",
    );
    let plot = dir.join("srs.jpg").display().to_string();
    assert_fails(&beco(&["srs", &file, "--plot", &plot]), 2, ".svg or .png");
}

#[test]
fn bad_records_are_data_errors() {
    let dir = common::scratch("shock-cli", "data");
    let missing = dir.join("missing.csv").display().to_string();
    assert_fails(&beco(&["srs", &missing]), 3, "missing.csv");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "time_s,a\n0,1\n0.001,x\n").unwrap();
    assert_fails(&beco(&["srs", &bad.display().to_string()]), 3, "line 3");
}

#[test]
fn a_flight_record_gives_the_srs_of_the_joint_angular_acceleration() {
    let root = env!("CARGO_MANIFEST_DIR");
    let record = format!("{root}/flight_data/ranger_vi.mcap");
    let spec = format!("{root}/specs/ranger_final.toml");
    let out = beco(&[
        "srs", &record, "--spec", &spec, "--fmin", "5", "--fmax", "200", "--format", "json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let signal = &value["signals"][0];
    assert_eq!(signal["name"], "theta43_ddot_rad_s2");
    // 4 kHz records.
    assert!((value["dt_s"].as_f64().unwrap() - 2.5e-4).abs() < 1e-9);
    let maximax: Vec<f64> = signal["maximax"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(
        maximax.len(),
        value["frequency_hz"].as_array().unwrap().len()
    );
    assert!(maximax.iter().all(|v| v.is_finite() && *v > 0.0));
    // The joint by id gives the same spectrum as by its name.
    let by_id = beco(&[
        "srs", &record, "--spec", &spec, "--joint", "43", "--fmin", "5", "--fmax", "200",
        "--format", "json",
    ]);
    let by_id: serde_json::Value = serde_json::from_slice(&by_id.stdout).unwrap();
    assert_eq!(by_id["signals"][0]["maximax"], signal["maximax"]);
}

#[test]
fn a_flight_record_needs_a_spec_and_a_known_joint() {
    let root = env!("CARGO_MANIFEST_DIR");
    let record = format!("{root}/flight_data/ranger_vi.mcap");
    let spec = format!("{root}/specs/ranger_final.toml");
    assert_fails(&beco(&["srs", &record]), 2, "--spec");
    assert_fails(
        &beco(&["srs", &record, "--spec", &spec, "--joint", "nowhere"]),
        2,
        "nowhere",
    );
}
