//! Universal files (UFF dataset 58/58b) against an independent oracle: the fixtures in
//! `tests/fixtures/uff/` were written by pyuff, and `pyuff_read.json` holds what pyuff
//! reads from them (both made by `tests/fixtures/uff/pyuff_oracle.py make`). beco must
//! read the same values. The other direction (pyuff reading what beco writes) runs in
//! `.ci/run`'s Python stage with the same script's `check`.

use beco::flight::uff::{self, Abscissa, Ordinate};
use beco::flight::{read_record, ReadOptions};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/uff")
        .join(name)
}

fn oracle() -> Value {
    let text = std::fs::read_to_string(fixture("pyuff_read.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn floats(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

#[test]
fn beco_reads_what_pyuff_wrote_as_pyuff_reads_it() {
    let oracle = oracle();
    let files = oracle["files"].as_object().unwrap();
    assert_eq!(files.len(), 5);
    for (name, expected) in files {
        let file = uff::read_uff(&fixture(name)).unwrap();
        let expected = expected.as_array().unwrap();
        assert_eq!(file.functions.len(), expected.len(), "{name}");
        for ((function, encoding), want) in file.functions.iter().zip(expected) {
            let binary = want["binary"].as_i64().unwrap() == 1;
            assert_eq!(*encoding == uff::Encoding::Binary, binary, "{name}");
            assert_eq!(function.id_lines[0], want["id1"].as_str().unwrap());
            assert_eq!(
                i64::from(function.function_type),
                want["func_type"].as_i64().unwrap()
            );
            assert_eq!(function.response.node, want["rsp_node"].as_i64().unwrap());
            assert_eq!(
                i64::from(function.response.direction),
                want["rsp_dir"].as_i64().unwrap()
            );
            assert_eq!(
                function.ordinate_axis.units,
                want["units"].as_str().unwrap(),
                "{name}"
            );
            let single = want["ord_data_type"].as_i64().unwrap() == 2;
            assert_eq!(function.precision == uff::Precision::Single, single);
            let Ordinate::Real(values) = &function.ordinate else {
                panic!("{name}: real data");
            };
            // The same decimal text (ASCII) or the same bytes (58b) read as the same
            // double: equal to the last bit.
            assert_eq!(
                values,
                &floats(&want["data"]),
                "{name}: {}",
                function.id_lines[0]
            );
            let x: Vec<f64> = (0..function.len())
                .map(|i| function.abscissa_at(i))
                .collect();
            for (a, b) in x.iter().zip(floats(&want["x"])) {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "{name}: x {a} vs {b}"
                );
            }
            let even = matches!(function.abscissa, Abscissa::Even { .. });
            assert_eq!(even, name.starts_with("time"), "{name}");
        }
    }
}

#[test]
fn pyuff_time_histories_are_flight_records_and_spectra_are_spectra() {
    let record = read_record(&fixture("time_binary.uff"), &ReadOptions::default()).unwrap();
    let names: Vec<&str> = record.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["ch12", "ch11"]);
    assert_eq!(record.flight.flight.as_deref(), Some("Ranger VI"));
    let ch12 = &record.channels[0];
    assert_eq!(ch12.unit.as_deref(), Some("g"));
    assert_eq!(ch12.times_ns[256], 64_000_000);
    assert!((ch12.sample_rate_hz().unwrap() - 4000.0).abs() < 1e-9);
    // Renamed in file order, as a manifest's `channels` or `--channels` do.
    let renamed = read_record(
        &fixture("time_ascii.uff"),
        &ReadOptions {
            dataset_names: vec!["a12".into(), "a11".into()],
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(renamed.channels[1].name, "a11");
    // A spectrum file is no time history: its functions are listed as skipped.
    let spectra_as_record =
        read_record(&fixture("spectrum_ascii.uff"), &ReadOptions::default()).unwrap();
    assert!(spectra_as_record.channels.is_empty());
    assert_eq!(spectra_as_record.problems.len(), 2);
    let spectra = uff::read_spectra(&fixture("spectrum_binary.uff")).unwrap();
    assert_eq!(spectra.len(), 2);
    assert_eq!(spectra[1].name, "srs_ranger_vii");
    assert!((spectra[0].frequency_hz[12] - 10.0).abs() < 1e-12);
    assert_eq!(spectra[0].unit.as_deref(), Some("rad/s^2"));
}

fn beco(args: &[&str]) -> (i32, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_beco"))
        .args(args)
        .output()
        .unwrap();
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn replay_converts_a_pyuff_record_and_writes_universal_files() {
    let dir = std::env::temp_dir().join(format!("beco-uff-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/ranger_final.toml");
    let spec = spec.to_str().unwrap();
    let record = fixture("time_ascii.uff");
    let (csv, out_ascii, out_binary) = (
        dir.join("theta.csv"),
        dir.join("theta.uff"),
        dir.join("theta_b.uff"),
    );
    for (out, extra) in [
        (&csv, None),
        (&out_ascii, None),
        (&out_binary, Some("--binary-uff")),
    ] {
        let mut args = vec!["replay", record.to_str().unwrap(), "--spec", spec];
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(extra);
        let (code, stderr) = beco(&args);
        assert_eq!(code, 0, "{stderr}");
    }
    let table = beco::response::TimeHistory::load(&csv).unwrap();
    for (path, tolerance) in [(&out_ascii, 5e-13), (&out_binary, 0.0)] {
        let file = uff::read_uff(path).unwrap();
        let (function, _) = &file.functions[0];
        assert_eq!(function.name(), table.names[0]);
        assert_eq!(function.response.node, 43);
        let Ordinate::Real(values) = &function.ordinate else {
            panic!()
        };
        for (a, b) in values.iter().zip(&table.columns[0]) {
            assert!((a - b).abs() <= tolerance * b.abs(), "{a} vs {b}");
        }
    }
    // θ̈43 = (g/d)(a12 + (3.5/4.4) a11) of the pyuff record, sample 10.
    let oracle = oracle();
    let set = &oracle["files"]["time_ascii.uff"];
    let (a12, a11) = (floats(&set[0]["data"])[10], floats(&set[1]["data"])[10]);
    let expected = 386.0 / 60.5 * (a12 + 3.5 / 4.4 * a11);
    assert!((table.columns[0][10] - expected).abs() < 1e-6 * expected.abs().max(1.0));
    let _ = std::fs::remove_dir_all(&dir);
}
