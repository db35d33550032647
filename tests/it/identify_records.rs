//! Identification of flight records against the nominal model, on records of a vehicle
//! that is not the nominal one (no inverse crime): `beco synth` with the perturbed
//! Ranger spec (`common::perturbed_ranger_text`), identified with the shipped
//! `specs/ranger_final.toml`, checked against the perturbed spec's exact modes.

use crate::common;

use beco::flight::FlightRecord;
use beco::modal;
use beco::modal::pairing::{Disagreement, ModePair};
use beco::model::Model;
use beco::pipeline::identify::{
    pool, FlightIdentification, IdentificationOptions, Identifier, Window, WindowSource,
};
use beco::pipeline::RecoveryOptions;
use beco::signal::identify::IdentifiedMode;
use std::path::{Path, PathBuf};

/// A synthetic MCAP record of `model` (seeded, `snr_db`), written and read back.
fn record(model: &Model, dir: &Path, seed: u64, snr_db: f64) -> (PathBuf, FlightRecord) {
    let flight = common::synthetic_flight(model, dir, seed, snr_db);
    (flight.path, flight.record)
}

/// Elastic modes of `model` up to `fmax`: (frequency, damping ratio).
fn modes(model: &Model, fmax: f64) -> Vec<(f64, f64)> {
    let modes = modal::solve(model).unwrap();
    (modes.rigid_count..modes.len())
        .filter(|&r| modes.frequency_hz[r] <= fmax)
        .map(|r| {
            (
                modes.frequency_hz[r],
                model.damping().zeta(r - modes.rigid_count + 1),
            )
        })
        .collect()
}

fn identifier(window: Window) -> Identifier {
    Identifier::new(
        &common::nominal_ranger(),
        RecoveryOptions::default(),
        IdentificationOptions {
            window,
            ..IdentificationOptions::default()
        },
    )
    .unwrap()
}

/// The pair of model mode `number`, if the record shows it: (identified, pair).
fn paired(f: &FlightIdentification, number: usize) -> Option<(&IdentifiedMode, &ModePair)> {
    f.pairing
        .pairs
        .iter()
        .find(|p| f.predicted[p.model].elastic_index == number)
        .map(|p| (&f.identification.modes[p.identified], p))
}

#[test]
fn perturbed_flights_show_the_true_modes_and_disagree_with_the_nominal_model() {
    let dir = common::scratch("identify", "library");
    let truth = modes(&common::perturbed_ranger(), 200.0);
    let nominal_modes = modes(&common::nominal_ranger(), 200.0);
    let identifier = identifier(Window::Detected);
    let flights: Vec<FlightIdentification> = (1..=4)
        .map(|seed| {
            let (_, record) = record(&common::perturbed_ranger(), &dir, seed, 30.0);
            identifier.identify(&record).unwrap()
        })
        .collect();
    for f in &flights {
        // The window starts after the thrust decay (0.5 s + at most 0.14 s).
        let WindowSource::Detected { onset_s, settled_s } = f.window else {
            panic!("{:?}", f.window)
        };
        assert!((onset_s - 0.5).abs() < 0.02, "{:?}", f.window);
        assert!((0.56..0.9).contains(&settled_s), "{:?}", f.window);
        assert_eq!(f.window_s.0, settled_s);
        // The isolated true modes 11.9, 34.5, 55.3, 66.9 Hz, each paired with the
        // nominal mode of its number: within 0.5 % of the truth, and within 4σ of the
        // true damping (one 0.8 s window at 30 dB gives the weak first mode a σ_ζ of
        // 10-20 %; the pooled value is checked below).
        for (number, &(f_true, zeta)) in truth.iter().enumerate().take(4) {
            let (found, pair) = paired(f, number + 1).unwrap_or_else(|| {
                panic!(
                    "{}: model mode {} unpaired: {:#?}",
                    f.record,
                    number + 1,
                    f.pairing
                )
            });
            assert!(
                (found.frequency_hz / f_true - 1.0).abs() < 0.005,
                "{}: {found:?} for {f_true}",
                f.record
            );
            assert!(
                (found.damping_ratio - zeta).abs() < 4.0 * found.damping_ratio_std,
                "{}: {found:?} for ζ {zeta}",
                f.record
            );
            let expected = 100.0 * (found.frequency_hz / nominal_modes[number].0 - 1.0);
            assert!((pair.delta_frequency_pct - expected).abs() < 1e-9);
        }
        // The first mode is 5 % below the nominal and every damping ratio twice the
        // nominal: the disagreements are reported, with their numbers.
        assert!(
            f.warnings
                .iter()
                .any(|w| w.contains("mode 1 of the model at 12.57 Hz: the record shows 11.")),
            "{:#?}",
            f.warnings
        );
        assert!(
            f.warnings
                .iter()
                .any(|w| w.contains("mode 4 at 66.9") && w.contains("damping ratio is 0.02")),
            "{:#?}",
            f.warnings
        );
        // And the recovered torque is not constant after the forcing, as it would be
        // with a model that explains the record.
        assert!(
            f.torque_after_forcing.ratio > 2.0,
            "{:?}",
            f.torque_after_forcing
        );
    }
    // Pooled over the four flights: frequencies within 0.5 %, damping within 20 %.
    let pooled = pool(&flights);
    for (number, &(f_true, zeta)) in truth.iter().enumerate().take(4) {
        let m = pooled
            .iter()
            .find(|m| m.elastic_index == Some(number + 1))
            .unwrap_or_else(|| panic!("mode {} not pooled", number + 1));
        assert_eq!(m.records.len(), 4, "{m:?}");
        assert!(
            (m.frequency.value / f_true - 1.0).abs() < 0.005,
            "{m:?} for {f_true}"
        );
        assert!(
            (m.damping.value / zeta - 1.0).abs() < 0.2,
            "{m:?} for ζ {zeta}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_model_that_made_the_record_agrees_with_it() {
    // The check must not cry wolf: on records of the nominal vehicle itself the
    // frequencies and damping ratios agree, and the torque settles to its band.
    let dir = common::scratch("identify", "agree");
    let identifier = identifier(Window::Detected);
    for seed in 11..=13 {
        let (_, record) = record(&common::nominal_ranger(), &dir, seed, 30.0);
        let f = identifier.identify(&record).unwrap();
        assert!(f.pairing.pairs.len() >= 4, "{:#?}", f.pairing);
        let about_pairs: Vec<&Disagreement> = f
            .disagreements
            .iter()
            .filter(|d| d.elastic_index.is_some() && d.identified_frequency_hz.is_some())
            .collect();
        assert!(about_pairs.is_empty(), "seed {seed}: {about_pairs:#?}");
        assert!(
            f.torque_after_forcing.ratio < 2.0,
            "seed {seed}: {:?}",
            f.torque_after_forcing
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn predicted_amplitudes_match_what_a_record_of_that_model_shows() {
    // On a record of the model itself the predicted amplitude (the recovered torque
    // through the modes) is the identified one within the recovery's error: the
    // strong modes 2 and 4 within 15 %.
    let dir = common::scratch("identify", "amplitude");
    let identifier = identifier(Window::Detected);
    let (_, record) = record(&common::nominal_ranger(), &dir, 21, 40.0);
    let f = identifier.identify(&record).unwrap();
    for number in [2, 4] {
        let (found, pair) = paired(&f, number).unwrap();
        let predicted = f.predicted[pair.model].amplitudes[0];
        assert!(
            (found.amplitudes[0].amplitude / predicted - 1.0).abs() < 0.15,
            "mode {number}: identified {:?} against predicted {predicted}",
            found.amplitudes[0]
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_given_window_is_used_and_one_outside_the_record_refused() {
    let dir = common::scratch("identify", "window");
    let (_, record) = record(&common::perturbed_ranger(), &dir, 4, 30.0);
    let f = identifier(Window::Given {
        start_s: 0.8,
        end_s: 1.4,
    })
    .identify(&record)
    .unwrap();
    assert_eq!(f.window, WindowSource::Given);
    assert!(
        (f.window_s.0 - 0.8).abs() < 1e-3 && (f.window_s.1 - 1.4).abs() < 1e-3,
        "{:?}",
        f.window_s
    );
    assert!(identifier(Window::Given {
        start_s: 5.0,
        end_s: 6.0
    })
    .identify(&record)
    .is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn cli_identifies_flights_of_a_perturbed_vehicle_per_flight_and_pooled() {
    let dir = common::scratch("identify", "cli");
    let spec = dir.join("true.toml");
    std::fs::write(&spec, common::perturbed_ranger_text()).unwrap();
    let mut records = Vec::new();
    for seed in [31, 32] {
        let out = dir.join(format!("flight_{seed}.mcap"));
        let output = common::beco(&[
            "synth",
            spec.to_str().unwrap(),
            "--seed",
            &seed.to_string(),
            "--flight",
            &format!("flight {seed}"),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        records.push(out.to_str().unwrap().to_string());
    }
    let plot = dir.join("id.svg");
    let mut args = vec!["identify"];
    args.extend(records.iter().map(String::as_str));
    args.extend([
        "--spec",
        "specs/ranger_final.toml",
        "--format",
        "json",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    let output = common::beco(&args);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("warning") && stderr.contains("mode 1 of the model"),
        "{stderr}"
    );
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(json["records"].as_array().unwrap().len(), 2);
    let truth = modes(&common::perturbed_ranger(), 200.0);
    let pooled = json["pooled"].as_array().unwrap();
    for (number, &(f, _)) in truth.iter().enumerate().take(4) {
        let m = pooled
            .iter()
            .find(|m| m["elastic_index"] == number + 1)
            .unwrap_or_else(|| panic!("mode {} not pooled: {pooled:#?}", number + 1));
        let value = m["frequency"]["value"].as_f64().unwrap();
        assert!((value / f - 1.0).abs() < 0.005, "{value} against {f}");
        assert_eq!(m["records"].as_array().unwrap().len(), 2);
    }
    for seed in [31, 32] {
        let drawn = dir.join(format!("id_flight_{seed}.svg"));
        let svg = std::fs::read_to_string(&drawn).unwrap();
        assert!(svg.contains("stabilization diagram"));
    }
    // The table and the CSV say the same.
    let mut table_args = vec![
        "identify",
        records[0].as_str(),
        "--spec",
        "specs/ranger_final.toml",
    ];
    let table = common::beco(&table_args);
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.contains("Δf %") && !text.contains("pooled over"),
        "{text}"
    );
    table_args.extend(["--format", "csv"]);
    let csv = common::beco(&table_args);
    let csv = String::from_utf8_lossy(&csv.stdout);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    assert_eq!(header[..3], ["record", "status", "elastic_mode"]);
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.split(',').count() == header.len()),
        "{csv}"
    );
    assert!(
        csv.lines().any(|l| l.starts_with("flight 31,paired,1,")),
        "{csv}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn cli_bad_window_is_a_usage_error_and_a_missing_record_a_data_error() {
    for window in ["0.9", "1.0:0.5", "a:b", "-1:2"] {
        let output = common::beco(&[
            "identify",
            "flight_data/ranger_vi.mcap",
            "--spec",
            "specs/ranger_final.toml",
            &format!("--window={window}"),
        ]);
        assert_eq!(output.status.code(), Some(2), "--window {window}");
        assert!(String::from_utf8_lossy(&output.stderr).contains("--window"));
    }
    let output = common::beco(&[
        "identify",
        "no/such.mcap",
        "--spec",
        "specs/ranger_final.toml",
    ]);
    assert_eq!(output.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&output.stderr).contains("no/such.mcap"));
}
