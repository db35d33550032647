//! The chain's check of the model against each record (`deconvolve`, `batch`,
//! `qualify`): records of a perturbed vehicle (no inverse crime) warn with numbers and
//! carry them in the summaries; records of the nominal vehicle do not warn.

use crate::common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// A folder with one record of the perturbed vehicle (`perturbed.mcap`) and one of the
/// nominal (`nominal.mcap`), both `beco synth` at 30 dB.
fn records(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-model-check-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let records = dir.join("records");
    std::fs::create_dir_all(&records).unwrap();
    let spec = dir.join("true.toml");
    std::fs::write(&spec, common::perturbed_ranger_text()).unwrap();
    for (file, spec) in [
        ("perturbed.mcap", spec.to_str().unwrap().to_string()),
        ("nominal.mcap", "specs/ranger_final.toml".to_string()),
    ] {
        let out = records.join(file);
        let output = common::beco(&[
            "synth",
            &spec,
            "--seed",
            "5",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(output.status.success(), "{}", stderr(&output));
    }
    dir
}

/// The checked mode of model mode `number` in a `model_check` summary.
fn checked(check: &Value, number: u64) -> &Value {
    check["modes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["elastic_index"] == number && m["status"] == "paired")
        .unwrap_or_else(|| panic!("mode {number} not paired: {check:#}"))
}

fn assert_perturbed(check: &Value) {
    let first = checked(check, 1);
    let delta = first["delta_frequency_pct"].as_f64().unwrap();
    // 11.93 Hz against the nominal 12.575: −5.1 %.
    assert!((delta + 5.1).abs() < 0.6, "{first:#}");
    assert!(
        first["damping_ratio"].as_f64().unwrap() > 0.015,
        "{first:#}"
    );
    let warnings: Vec<&str> = check["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("mode 1 of the model at 12.57 Hz: the record shows 11.")),
        "{warnings:#?}"
    );
    assert!(
        check["torque_after_forcing"]["ratio"].as_f64().unwrap() > 2.0,
        "{check:#}"
    );
}

fn assert_nominal(check: &Value) {
    assert!(
        check["warnings"].as_array().unwrap().is_empty(),
        "{check:#}"
    );
    let first = checked(check, 1);
    assert!(
        first["delta_frequency_pct"].as_f64().unwrap().abs() < 0.5,
        "{first:#}"
    );
}

#[test]
fn deconvolve_warns_of_a_model_that_is_not_the_vehicle_and_carries_the_numbers() {
    let dir = records("deconvolve");
    let record = |name: &str| dir.join("records").join(name);
    let run = |name: &str, extra: &[&str]| {
        let path = record(name);
        let mut args = vec![
            "deconvolve",
            path.to_str().unwrap(),
            "--spec",
            "specs/ranger_final.toml",
            "--format",
            "json",
        ];
        args.extend(extra);
        let output = common::beco(&args);
        assert!(output.status.success(), "{}", stderr(&output));
        let row: Value = serde_json::from_slice(&output.stdout).unwrap();
        (row, stderr(&output))
    };
    let (row, err) = run("perturbed.mcap", &[]);
    assert_perturbed(&row["model_check"]);
    assert!(
        err.contains("warning") && err.contains("model against record: mode 1 of the model"),
        "{err}"
    );
    let (row, err) = run("nominal.mcap", &[]);
    assert_nominal(&row["model_check"]);
    assert!(!err.contains("model against record"), "{err}");
    // Off on request.
    let (row, err) = run("perturbed.mcap", &["--no-model-check"]);
    assert!(row["model_check"].is_null());
    assert!(!err.contains("model against record"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn batch_rows_and_qualify_flights_carry_the_check() {
    let dir = records("chain");
    let inputs = dir.join("records");
    let out = dir.join("batch");
    let output = common::beco(&[
        "batch",
        inputs.to_str().unwrap(),
        "--spec",
        "specs/ranger_final.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let rows = summary(&out)["records"].as_array().unwrap().clone();
    let row = |key: &str| rows.iter().find(|r| r["record"] == key).unwrap().clone();
    let perturbed = row("perturbed.mcap");
    assert_perturbed(&perturbed["model_check"]);
    let notes: Vec<&str> = perturbed["notes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert!(
        notes
            .iter()
            .any(|n| n.contains("model against record: mode 1 of the model")),
        "{notes:#?}"
    );
    assert_nominal(&row("nominal.mcap")["model_check"]);
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(csv.contains("model against record"), "{csv}");

    let out = dir.join("qualify");
    let output = common::beco(&[
        "qualify",
        inputs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("model against record: mode 1 of the model"),
        "{}",
        stderr(&output)
    );
    let flights = summary(&out)["flights"].as_array().unwrap().clone();
    let flight = |file: &str| {
        flights
            .iter()
            .find(|f| f["record"].as_str().unwrap().ends_with(file))
            .unwrap_or_else(|| panic!("{file} not in {flights:#?}"))
            .clone()
    };
    assert_perturbed(&flight("perturbed.mcap")["model_check"]);
    assert_nominal(&flight("nominal.mcap")["model_check"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// A record of `spec` synthesized at `snr_db` with `seed` in `dir`, and the
/// `model_check` of its deconvolution with the nominal spec, with the run's stderr.
fn check_of(dir: &Path, spec: &str, snr_db: &str, seed: &str) -> (Value, String) {
    let path = dir.join(format!("{snr_db}_{seed}.mcap"));
    let path = path.to_str().unwrap();
    let synth = common::beco(&[
        "synth", spec, "--seed", seed, "--snr-db", snr_db, "--out", path,
    ]);
    assert!(synth.status.success(), "{}", stderr(&synth));
    nominal_check_of(path)
}

/// The `model_check` of the record at `path` deconvolved with the nominal spec, with
/// the run's stderr.
fn nominal_check_of(path: &str) -> (Value, String) {
    let output = common::beco(&[
        "deconvolve",
        path,
        "--spec",
        "specs/ranger_final.toml",
        "--format",
        "json",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let row: Value = serde_json::from_slice(&output.stdout).unwrap();
    (row["model_check"].clone(), stderr(&output))
}

fn assert_quiet(check: &Value, err: &str, case: &str) {
    assert!(
        check["warnings"].as_array().unwrap().is_empty(),
        "{case}: {check:#}"
    );
    let ratio = check["torque_after_forcing"]["ratio"].as_f64().unwrap();
    assert!(ratio < 1.6, "{case}: {check:#}");
    assert!(!err.contains("model against record"), "{case}: {err}");
}

/// Records of the nominal vehicle at other noise levels and seeds than the one above
/// (30 dB, seed 5), read with the nominal spec: no model-check warning. 40 dB seeds 1
/// and 3 warned before the torque check started one settling block into the window
/// (the ramp's last 6 ms in it made the torque "fluctuate" 2.0–2.2× its band).
#[test]
fn records_of_the_nominal_vehicle_at_other_noise_and_seeds_do_not_warn() {
    let dir = common::scratch("model-check-chain", "nominal-grid");
    for (snr_db, seed) in [
        ("40", "1"),
        ("40", "3"),
        ("40", "7"),
        ("30", "11"),
        ("30", "2"),
    ] {
        let (check, err) = check_of(&dir, "specs/ranger_final.toml", snr_db, seed);
        assert_nominal(&check);
        assert_quiet(&check, &err, &format!("{snr_db} dB seed {seed}"));
    }
}

/// At 20 dB the nominal vehicle's 171.3 and 177.6 Hz modes (6.3 Hz apart, half-power
/// bandwidths 3.4 and 3.6 Hz, a 0.94 s window) show as one pole: seeds 1, 3 and 8
/// warned that mode 10 "should show" (the deconvolved torque's noise put its predicted
/// amplitude at 4–9× the detectable), seeds 4 and 5 that mode 9's damping was off
/// (the one pole standing for both). Neighbours the window cannot be relied on to
/// separate are now unresolved, not missing. Seeds 15, 16 and 24 show neither mode and
/// warned that both "should show" (3–5×): a missing mode is now judged by the
/// significance it would have fitted beside the model's other modes, 0.9–2.4× the
/// threshold for these two at 20 dB (seeds 1, 3, 8, 15, 16, 24). Mode 1 is not always seen at 20 dB (seed 7): only
/// the warnings are checked.
#[test]
fn nominal_records_at_20_db_do_not_warn_of_modes_the_window_cannot_separate() {
    let dir = common::scratch("model-check-chain", "nominal-20db");
    for seed in ["1", "3", "4", "5", "8", "15", "16", "24"] {
        let (check, err) = check_of(&dir, "specs/ranger_final.toml", "20", seed);
        assert_quiet(&check, &err, &format!("20 dB seed {seed}"));
    }
}

/// Records of the perturbed vehicle at 20 dB still warn: the torque after the forcing
/// is within 2× its (larger) band there, but mode 4 is 0.9 % low at 13–19σ.
#[test]
fn perturbed_records_at_20_db_still_warn() {
    let dir = common::scratch("model-check-chain", "perturbed-20db");
    let spec = dir.join("true.toml");
    std::fs::write(&spec, common::perturbed_ranger_text()).unwrap();
    for seed in ["1", "2"] {
        let (check, err) = check_of(&dir, spec.to_str().unwrap(), "20", seed);
        let mode_4 = checked(&check, 4);
        let delta = mode_4["delta_frequency_pct"].as_f64().unwrap();
        // 66.946 Hz against the nominal 67.538: −0.88 %.
        assert!((delta + 0.88).abs() < 0.2, "seed {seed}: {mode_4:#}");
        assert!(
            err.contains(
                "model against record: mode 4 of the model at 67.54 Hz: the record shows 66."
            ),
            "seed {seed}: {err}"
        );
    }
}

/// A nominal record at a high sample rate does not warn. At 100 kHz the torque's 1σ
/// band is 14 in·lb (at 1 MHz 4 in·lb, against 64 at 4 kHz), and the forcing ramp's
/// last milliseconds, under the settling threshold but inside the window's first
/// settling block, were 40 in·lb of "fluctuation": 3.0× the band at 100 kHz, 9.4× at
/// 1 MHz, before the check started one settling block (a fixed 10 ms, whatever the
/// rate) into the window. Now 0.7× at 100 kHz (1.1× at 1 MHz).
#[test]
fn a_nominal_record_at_a_high_sample_rate_does_not_warn() {
    let dir = common::scratch("model-check-chain", "high-rate");
    let path = dir.join("100khz.mcap");
    let path = path.to_str().unwrap();
    let synth = common::beco(&[
        "synth",
        "specs/ranger_final.toml",
        "--rate",
        "1e5",
        "--out",
        path,
    ]);
    assert!(synth.status.success(), "{}", stderr(&synth));
    let (check, err) = nominal_check_of(path);
    let band = check["torque_after_forcing"]["std_in_lb"].as_f64().unwrap();
    assert!(band < 20.0, "{check:#}");
    assert_nominal(&check);
    assert_quiet(&check, &err, "100 kHz");
}

/// A record of the perturbed vehicle whose torque, recovered with the nominal spec,
/// fluctuates above the settling threshold almost to the record's end (30 dB, seed 10:
/// settled at 1.48 s) leaves too short a window to identify; the check cannot be made,
/// and its warning says why with the numbers: the torque settles only at the end, which
/// is what a model that does not explain the free response recovers.
#[test]
fn a_record_whose_recovered_torque_does_not_settle_is_warned_of() {
    let dir = common::scratch("model-check-chain", "unsettled");
    let spec = dir.join("true.toml");
    std::fs::write(&spec, common::perturbed_ranger_text()).unwrap();
    let (check, err) = check_of(&dir, spec.to_str().unwrap(), "30", "10");
    let error = check["error"]
        .as_str()
        .unwrap_or_else(|| panic!("{check:#}"));
    for said in [error, err.as_str()] {
        assert!(
            said.contains("the model could not be checked against the record")
                && said.contains("the recovered torque settles only at 1.4")
                && said.contains("the model may not explain the record's free response"),
            "{said}"
        );
    }
}
