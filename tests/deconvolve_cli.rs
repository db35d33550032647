//! `beco deconvolve` on a shipped synthetic record, against the record's own truth.

use std::process::Command;

fn beco(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn recovers_the_torque_of_a_synthetic_flight() {
    let out = std::env::temp_dir().join(format!("beco-deconvolve-{}.csv", std::process::id()));
    let output = beco(&[
        "deconvolve",
        "flight_data/ranger_vi.mcap",
        "--spec",
        "specs/ranger_final.toml",
        "--format",
        "json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["criterion"], "gcv");
    let text = std::fs::read_to_string(&out).unwrap();
    let torque: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    let record = beco::flight::read_record(
        std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/flight_data/ranger_vi.mcap"
        )),
        &beco::flight::ReadOptions::default(),
    )
    .unwrap();
    let truth = &record.channel("/truth/torque").unwrap().values;
    // Compare the settled torque after the thrust decay (0.7–1.2 s), where the band
    // limit does not matter: the recovered level is the truth's within 10 %.
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (a, b) = (mean(&torque[2800..4800]), mean(&truth[2800..4800]));
    assert!(
        (a - b).abs() < 0.1 * b.abs(),
        "recovered {a} against truth {b}"
    );
}

#[test]
fn bad_lambda_and_band_are_usage_errors() {
    for args in [["--lambda", "often"], ["--band", "300:100"]] {
        let output = beco(&[
            "deconvolve",
            "flight_data/ranger_vi.mcap",
            "--spec",
            "specs/ranger_final.toml",
            args[0],
            args[1],
        ]);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
}
