//! The main job end to end on the shipped synthetic flights, against their truth.

use crate::common;
use beco::model::{JointId, LoadOptions, Model};
use beco::pipeline::qualify::{self, DerivationOptions, FlightChain};
use beco::pipeline::RecoveryOptions;
use beco::shock::{SrsOptions, SrsPlan, SrsSettings};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn chain() -> FlightChain {
    chain_with(SrsSettings::default())
}

/// The chain with its spectra taken with `spectrum`.
fn chain_with(spectrum: SrsSettings) -> FlightChain {
    let load =
        |name: &str| Model::load(root().join("specs").join(name), LoadOptions::default()).unwrap();
    FlightChain::new(
        &load("ranger_final.toml"),
        &load("surveyor_final.toml"),
        RecoveryOptions::default(),
        "gimbal_block",
        "field_joint",
        spectrum,
    )
    .unwrap()
}

/// The shipped records through `chain`.
fn shipped_flights(chain: &FlightChain) -> Vec<qualify::FlightAnalysis> {
    let paths = beco::pipeline::batch::record_files(&[root().join("flight_data")], None)
        .unwrap()
        .files;
    chain
        .analyze_all(&paths, &|_, _| {})
        .into_iter()
        .map(Result::unwrap)
        .collect()
}

/// Issue #6: the test spec from recovered torques lies within 1.5 dB of the one from
/// the true torques at every spec frequency; the transient's SRS, recomputed by an
/// independent plan, lies inside the tolerance band of the spec line.
#[test]
fn spec_from_recovered_torques_matches_spec_from_true_torques() {
    let chain = chain();
    let flights = shipped_flights(&chain);
    assert_eq!(flights.len(), 4);
    let q = qualify::derive(
        chain.records.spectrum(),
        &flights,
        &DerivationOptions::default(),
    )
    .unwrap();
    let frequency_hz = &q.frequency_hz;
    let truth = q
        .truth
        .as_ref()
        .expect("the shipped records carry their truth");
    for (k, f) in frequency_hz.iter().enumerate() {
        for (what, db) in [
            ("envelope + margin", truth.level_difference_db[k]),
            ("straight-line spec", truth.line_difference_db[k]),
        ] {
            assert!(
                db.abs() <= 1.5,
                "{what} at {f:.1} Hz differs by {db:+.2} dB"
            );
        }
    }
    let plan = SrsPlan::new(frequency_hz, q.transient.dt_s, &SrsOptions::default()).unwrap();
    let srs = plan
        .run(&q.transient.accel)
        .unwrap()
        .absacc
        .overall
        .maximax();
    for ((f, s), spec) in frequency_hz
        .iter()
        .zip(&srs)
        .zip(q.specification.line_levels())
    {
        let db = 20.0 * (s / spec).log10();
        assert!(
            (-1.5..=3.0).contains(&db),
            "transient SRS at {f:.1} Hz is {db:+.2} dB of the spec"
        );
    }
}

/// The spec figure states the Q the flights' spectra were taken with, not a fixed 10.
#[test]
fn the_spec_figure_states_the_q_of_the_spectra() {
    let mut spectrum = SrsSettings::default();
    spectrum.options.q = 20.0;
    let chain = chain_with(spectrum);
    let flights = shipped_flights(&chain);
    let q = qualify::derive(
        chain.records.spectrum(),
        &flights,
        &DerivationOptions::default(),
    )
    .unwrap();
    let out = common::scratch("qualify", "q20");
    let inputs = beco::pipeline::report::RunInputs {
        source_spec: root().join("specs/ranger_final.toml"),
        target_spec: root().join("specs/surveyor_final.toml"),
        options: Vec::new(),
        failures: Vec::new(),
        plots: beco::plot::PlotFormat::Svg,
    };
    beco::pipeline::report::write_run(&out, &flights, &q, &inputs, JointId::new(16)).unwrap();
    let figure = std::fs::read_to_string(out.join("spec.svg")).unwrap();
    assert!(
        figure.contains("rad/s² (Q = 20)"),
        "the label states Q = 20"
    );
    assert!(!figure.contains("Q = 10"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn qualify_writes_a_complete_output_folder() {
    let out = common::scratch("qualify", "full");
    let output = common::beco(&["qualify", "--out", out.to_str().unwrap()]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("[4/4]"), "progress on stderr: {stderr}");
    for file in [
        "summary.json",
        "report.md",
        "spec.csv",
        "spec.svg",
        "transient.csv",
        "transient.mcap",
        "transient.svg",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    for stem in ["ranger_vi", "ranger_vii", "ranger_viii", "ranger_ix"] {
        for ext in ["csv", "mcap", "svg", "fourier.csv"] {
            assert!(out.join("flights").join(format!("{stem}.{ext}")).is_file());
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["flights"].as_array().unwrap().len(), 4);
    assert_eq!(summary["transient"]["within_band"], true);
    assert!(summary["truth_comparison"]["worst_db"].as_f64().unwrap() <= 1.5);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for section in [
        "## Flights",
        "## Specification",
        "## Test transient",
        "## Check against the true torques",
    ] {
        assert!(report.contains(section), "report lacks {section}");
    }
    // The flight MCAP reads back with the derived channels, one sample per record sample.
    let record =
        beco::flight::read_record(&out.join("flights/ranger_vi.mcap"), &Default::default())
            .unwrap();
    let torque = record
        .channels
        .iter()
        .find(|c| c.name == "/derived/torque_41_in_lb")
        .unwrap();
    assert_eq!(torque.values.len(), 6000);
    assert!(record
        .channels
        .iter()
        .any(|c| c.name == "/target/theta16_ddot"));
}

/// PNG figures need no installed font (the font is embedded): with fontconfig pointed
/// at a configuration that lists none, `qualify` still draws every figure.
#[test]
fn qualify_draws_png_without_system_fonts_and_nothing_with_plots_none() {
    let config = common::scratch("qualify", "nofonts").join("fonts.conf");
    std::fs::write(
        &config,
        "<?xml version=\"1.0\"?>\n<fontconfig><dir>/nonexistent</dir></fontconfig>\n",
    )
    .unwrap();
    let out = common::scratch("qualify", "png");
    let output = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(root())
        .env("FONTCONFIG_FILE", &config)
        .args(["qualify", "--out", out.to_str().unwrap(), "--plots", "png"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let png = std::fs::read(out.join("flights/ranger_vi.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"), "a PNG");
    assert!(out.join("spec.png").is_file() && out.join("transient.png").is_file());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("(spec.png)"),
        "the report shows the figures"
    );

    let none = common::scratch("qualify", "noplots");
    let output = common::beco(&[
        "qualify",
        "--out",
        none.to_str().unwrap(),
        "--plots",
        "none",
    ]);
    assert!(output.status.success());
    let mut figures = Vec::new();
    for dir in [none.clone(), none.join("flights")] {
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".svg") || name.ends_with(".png") {
                figures.push(name);
            }
        }
    }
    assert!(
        figures.is_empty(),
        "no figure with --plots none: {figures:?}"
    );
    let report = std::fs::read_to_string(none.join("report.md")).unwrap();
    assert!(
        !report.contains("!["),
        "no image links in a headless report"
    );
    assert!(
        report.contains("](flights/ranger_vi.csv)"),
        "flights link to their CSV"
    );
    for dir in [&out, &none, &config.parent().unwrap().to_path_buf()] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_bad_record_is_listed_and_the_rest_is_used() {
    let dir = common::scratch("qualify", "partial");
    for stem in ["ranger_vi", "ranger_vii", "ranger_viii"] {
        std::fs::copy(
            root().join(format!("flight_data/{stem}.mcap")),
            dir.join(format!("{stem}.mcap")),
        )
        .unwrap();
    }
    let bytes = std::fs::read(root().join("flight_data/ranger_ix.mcap")).unwrap();
    std::fs::write(dir.join("ranger_ix.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.join("out");
    let output = common::beco(&[
        "qualify",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        output.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["flights"].as_array().unwrap().len(), 3);
    let failures = summary["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 1);
    assert!(failures[0]["record"]
        .as_str()
        .unwrap()
        .ends_with("ranger_ix.mcap"));
}

#[test]
fn usage_errors_exit_2() {
    let missing = common::beco(&["qualify", "no/such/folder"]);
    assert_ne!(missing.status.code(), Some(0));
    for args in [
        &["qualify", "--envelope", "median"][..],
        &["qualify", "--tolerance", "3:-1"][..],
        &["qualify", "--field-joint", "nowhere"][..],
    ] {
        let output = common::beco(args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
    }
    assert!(!Path::new("no/such/folder").exists());
}
