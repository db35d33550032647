//! Model updating from flight records (`pipeline::update`, `beco update --records`), on
//! records of a vehicle that is not the nominal one (no inverse crime): flights of the
//! perturbed Ranger (`common::perturbed_ranger_text`: payload spring −15 %, adapter
//! +8 %, first engine branch −10 %, ζ 2 %), identified and updated with the shipped
//! nominal spec, checked against the perturbed spec's parameters and true torques.

use crate::common::{self, SyntheticFlight};
use beco::model::{LoadOptions, Model};
use beco::pipeline::identify::{IdentificationOptions, Identifier, ModelChecker};
use beco::pipeline::update::{FlightUpdate, Updater, Vary};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::{relative_band_error, relative_dynamic_error};
use beco::update::UpdateOptions;
use std::path::Path;
use std::process::Command;

/// The true change of a spring of the perturbed vehicle, as `ln(true/nominal)`.
fn true_theta(name: &str) -> f64 {
    match name {
        "k 44-45" => 0.85f64.ln(),
        "k 43-44" => 1.08f64.ln(),
        "k 41-46" => 0.90f64.ln(),
        _ => 0.0,
    }
}

/// Four flights (seeds 1–4) of the perturbed vehicle at `snr_db`, written into `dir`,
/// identified with the nominal spec and the nominal model updated from them (what the
/// spec's [uncertainty] lists: five springs and per-mode damping).
fn four_flights_updated(
    nominal: &Model,
    dir: &Path,
    snr_db: f64,
) -> (Vec<SyntheticFlight>, FlightUpdate) {
    four_flights_of_updated(&common::perturbed_ranger(), nominal, dir, snr_db)
}

/// Four flights (seeds 1–4) of `truth` at `snr_db`, and `nominal` updated from them as
/// `beco update --records` does.
fn four_flights_of_updated(
    truth: &Model,
    nominal: &Model,
    dir: &Path,
    snr_db: f64,
) -> (Vec<SyntheticFlight>, FlightUpdate) {
    let flights: Vec<_> = (1..=4)
        .map(|seed| common::synthetic_flight(truth, dir, seed, snr_db))
        .collect();
    let records: Vec<_> = flights
        .iter()
        .map(|f| (f.path.clone(), f.record.clone()))
        .collect();
    let updater = Updater::new(nominal, &Vary::default(), UpdateOptions::default()).unwrap();
    let update = updater
        .update_from_records(&records, RecoveryOptions::default())
        .unwrap();
    (flights, update)
}

/// The band of the dynamic part of the torque: from the lowest frequency the shock
/// spectra look at to the recovery's upper edge.
const DYNAMIC_BAND_HZ: (f64, f64) = (5.0, 200.0);

/// Torque errors against the truth, flight by flight, with each of `models`: the
/// whole-record band-L2 error and that of the dynamic part
/// ([`relative_dynamic_error`]: the step taken out as the ramp between its end values).
fn torque_errors(models: &[&Model], flights: &[SyntheticFlight]) -> Vec<Vec<(f64, f64)>> {
    let options = RecoveryOptions::default();
    models
        .iter()
        .map(|model| {
            let recoverer = Recoverer::new(model, options.clone()).unwrap();
            flights
                .iter()
                .map(|f| {
                    let r = recoverer.recover(&f.record).unwrap();
                    let (torque, truth) = (&r.torque, &f.truth_torque);
                    (
                        relative_band_error(torque, truth, options.band_hz, r.dt_s),
                        relative_dynamic_error(
                            torque,
                            truth,
                            &f.truth_ramp,
                            DYNAMIC_BAND_HZ,
                            r.dt_s,
                        ),
                    )
                })
                .collect()
        })
        .collect()
}

/// The criterion on the dynamic part: with the updated model the error within
/// twice the true model's, flight by flight (a factor 2, no further tolerance), and the
/// nominal model's at least 2.5 times the updated one's (the update matters).
fn assert_dynamic_within_twice_the_truth(errors: &[Vec<(f64, f64)>], snr_db: f64) {
    for (flight, ((nominal, updated), truth)) in
        errors[0].iter().zip(&errors[1]).zip(&errors[2]).enumerate()
    {
        let (nominal, updated, truth) = (nominal.1, updated.1, truth.1);
        eprintln!(
            "{snr_db} dB flight {}: dynamic torque error nominal {nominal:.3}, updated {updated:.3}, true {truth:.3} ({:.2}× true)",
            flight + 1,
            updated / truth
        );
        assert!(
            updated <= 2.0 * truth,
            "flight {}: {updated} against {truth}",
            flight + 1
        );
        assert!(
            nominal >= 2.5 * updated,
            "flight {}: {nominal} against {updated}",
            flight + 1
        );
    }
}

#[test]
fn flights_of_a_perturbed_vehicle_update_the_nominal_model_towards_it() {
    let dir = common::scratch("update-records", "library");
    let (nominal, truth) = (common::nominal_ranger(), common::perturbed_ranger());
    let (flights, result) = four_flights_updated(&nominal, &dir, 30.0);
    let update = &result.update;
    assert!(update.converged, "{:?}", update.warnings);
    // The merged 79–80 Hz pair is left out (the records do not separate the two
    // model modes), and said so.
    assert!(
        result.left_out.iter().any(|w| w.contains("not separated")),
        "{:?}",
        result.left_out
    );
    assert!(result
        .targets
        .iter()
        .all(|t| t.elastic_mode != 5 && t.elastic_mode != 6));
    // The springs (the damping, a common factor and each measured mode's own on top,
    // is checked mode by mode below).
    for p in update
        .parameters
        .iter()
        .filter(|p| !p.parameter.is_damping())
    {
        let (theta, truth_theta) = (p.theta, true_theta(&p.name));
        let sigma = p.posterior_sigma_pct / 100.0;
        eprintln!(
            "{:<16} {:+7.2} % ± {:5.2} % (truth {:+6.1} %)",
            p.name,
            p.change_pct,
            p.posterior_sigma_pct,
            100.0 * truth_theta.exp_m1()
        );
        if p.seen {
            assert!(
                (theta - truth_theta).abs() <= 2.0 * sigma,
                "{}: θ {theta:.4} against the truth {truth_theta:.4}, 2σ = {:.4}",
                p.name,
                2.0 * sigma
            );
        }
        // Every perturbed parameter moves towards its true value, the ones the data
        // pin (σ well below the change) most of the way.
        if truth_theta != 0.0 {
            assert!(theta * truth_theta > 0.0, "{p:?}");
            if sigma < 0.5 * truth_theta.abs() {
                assert!(
                    (theta - truth_theta).abs() < 0.5 * truth_theta.abs(),
                    "{p:?}"
                );
            }
        }
    }
    for name in [
        "k 44-45",
        "k 41-46",
        "zeta (all modes)",
        "zeta mode 1",
        "zeta mode 4",
    ] {
        let p = update.parameters.iter().find(|p| p.name == name).unwrap();
        assert!(p.seen, "{p:?}");
    }
    // Frequencies matched within 0.5 %, damping within 20 %, of the truth's.
    let true_modes = beco::modal::solve(&truth).unwrap();
    let updated_modes = beco::modal::solve(&update.model).unwrap();
    for t in &result.targets {
        let r = true_modes.rigid_count + t.elastic_mode - 1;
        let after = updated_modes.frequency_hz[r];
        assert!(
            (after / true_modes.frequency_hz[r] - 1.0).abs() < 0.005,
            "mode {}: {after} Hz against the true {}",
            t.elastic_mode,
            true_modes.frequency_hz[r]
        );
    }
    // Damping within 20 % in every mode up to 200 Hz, the ones no record damps (the
    // merged pair left out, 147 and 175 Hz) by the common factor.
    for e in 1..=10 {
        let zeta = update.model.damping().zeta(e);
        assert!((zeta / 0.02 - 1.0).abs() < 0.2, "mode {e}: ζ {zeta}");
    }

    // The torque recovered with the updated model against the truth, beside the nominal
    // and the true models: relative L2 in the recovery's band, mean over the flights.
    let errors = torque_errors(&[&nominal, &update.model, &truth], &flights);
    let mean = |k: usize| errors[k].iter().map(|e| e.0).sum::<f64>() / flights.len() as f64;
    let whole = [mean(0), mean(1), mean(2)];
    eprintln!(
        "torque error (band-L2, mean of 4 flights at 30 dB): nominal {:.4}, updated {:.4}, true {:.4}",
        whole[0], whole[1], whole[2]
    );
    assert!(whole[1] < 0.5 * whole[0], "{whole:?}");
    assert!(whole[1] < 2.0 * whole[2], "{whole:?}");
    assert_dynamic_within_twice_the_truth(&errors, 30.0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn at_40_db_the_updated_model_recovers_the_dynamic_torque_within_twice_the_true_error() {
    let dir = common::scratch("update-records", "forty");
    let nominal = common::nominal_ranger();
    let (flights, result) = four_flights_updated(&nominal, &dir, 40.0);
    let truth = common::perturbed_ranger();
    let errors = torque_errors(&[&nominal, &result.update.model, &truth], &flights);
    assert_dynamic_within_twice_the_truth(&errors, 40.0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn beco_update_records_writes_the_updated_spec() {
    let dir = common::scratch("update-records", "cli");
    let truth = common::perturbed_ranger();
    let paths: Vec<String> = (5..=6)
        .map(|seed| {
            let flight = common::synthetic_flight(&truth, &dir, seed, 30.0);
            flight.path.display().to_string()
        })
        .collect();
    let out = dir.join("updated.toml");
    let mut args = vec![
        "update",
        "specs/ranger_final.toml",
        "--vary",
        "44-45,43-44,41-46",
        "--damping",
        "uniform",
        "--format",
        "json",
        "--out",
        out.to_str().unwrap(),
        "--records",
    ];
    args.extend(paths.iter().map(String::as_str));
    let run = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(&args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("modes identified"), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let names: Vec<&str> = json["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["k 44-45", "k 43-44", "k 41-46", "zeta (all modes)"]);
    let payload = &json["parameters"][0];
    assert!(payload["change_pct"].as_f64().unwrap() < -5.0, "{payload}");
    // The written spec loads, names both records with their SHA-256, and its
    // [reference] holds the identified modes.
    let text = std::fs::read_to_string(&out).unwrap();
    for path in &paths {
        let sha = beco::io::sha256_hex(&std::fs::read(path).unwrap());
        assert!(text.contains(&sha), "{path} not recorded");
    }
    let updated = Model::load(&out, LoadOptions::default()).unwrap();
    assert_eq!(updated.posterior().unwrap().parameters.len(), 4);
    assert!((updated.damping().default_zeta / 0.02 - 1.0).abs() < 0.2);
    // --modes and --records are one or the other.
    let both = Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "update",
            "specs/ranger_final.toml",
            "--modes",
            "docs/examples/perturbed_modes.csv",
            "--records",
            &paths[0],
        ])
        .output()
        .unwrap();
    assert_eq!(both.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

/// Mean over the flights of summary.json's torque error against the truth.
fn mean_torque_error(summary: &serde_json::Value) -> f64 {
    let flights = summary["flights"].as_array().unwrap();
    flights
        .iter()
        .map(|f| f["truth"]["torque_relative_error"].as_f64().unwrap())
        .sum::<f64>()
        / flights.len() as f64
}

#[test]
fn qualify_update_model_runs_the_chain_with_the_model_the_flights_show() {
    let dir = common::scratch("update-records", "qualify");
    let truth = common::perturbed_ranger();
    let records: Vec<String> = (1..=4)
        .map(|seed| {
            let flight = common::synthetic_flight(&truth, &dir, seed, 30.0);
            flight.path.display().to_string()
        })
        .collect();
    let qualify = |out: &str, update: bool| {
        let out = dir.join(out);
        let mut args: Vec<String> = vec!["qualify".into()];
        args.extend(records.iter().cloned());
        args.extend([
            "--out".into(),
            out.display().to_string(),
            "--plots".into(),
            "none".into(),
        ]);
        if update {
            args.push("--update-model".into());
        }
        let run = Command::new(env!("CARGO_BIN_EXE_beco"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(&args)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        (out, summary, report)
    };
    let (_, nominal_summary, nominal_report) = qualify("nominal", false);
    assert!(nominal_summary["model_against_flight"].is_null());
    assert!(!nominal_report.contains("## Model against flight"));
    let (out, summary, report) = qualify("updated", true);
    // The section: identified against model modes, the parameters with their σ.
    let section: String = report
        .lines()
        .skip_while(|l| !l.starts_with("## Model against flight"))
        .take_while(|l| !l.starts_with("## Specification"))
        .collect::<Vec<_>>()
        .join("\n");
    assert!(section.contains("| 1 | 11.9"), "{section}");
    assert!(section.contains("| k 44-45 |"), "{section}");
    assert!(section.contains("not separated"), "{section}");
    // summary.json: the same numbers.
    let m = &summary["model_against_flight"];
    assert_eq!(m["flights"], 4);
    let payload = m["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "k 44-45")
        .unwrap();
    assert!(payload["change_pct"].as_f64().unwrap() < -5.0, "{payload}");
    assert!(payload["posterior_sigma_pct"].as_f64().unwrap() < 25.0);
    let first = m["matches"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["elastic_mode_before"] == 1)
        .unwrap();
    let (measured, after) = (
        first["measured_hz"].as_f64().unwrap(),
        first["after_hz"].as_f64().unwrap(),
    );
    assert!((after / measured - 1.0).abs() < 0.005, "{first}");
    // The updated spec is written and loads with its posterior.
    let updated = Model::load(out.join("updated_spec.toml"), LoadOptions::default()).unwrap();
    assert!(updated.posterior().is_some());
    // And the chain used it: the torques come closer to the truth.
    let (before, after) = (
        mean_torque_error(&nominal_summary),
        mean_torque_error(&summary),
    );
    eprintln!("qualify torque error against the truth: nominal {before:.4}, updated {after:.4}");
    assert!(after < 0.6 * before, "{before} → {after}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn flights_identified_with_another_model_are_refused_with_both_frequencies() {
    let dir = common::scratch("update-records", "other-model");
    let (nominal, truth) = (common::nominal_ranger(), common::perturbed_ranger());
    let flight = common::synthetic_flight(&truth, &dir, 1, 30.0);
    let identified = Identifier::new(
        &truth,
        RecoveryOptions::default(),
        IdentificationOptions::default(),
    )
    .unwrap()
    .identify(&flight.record)
    .unwrap();
    let vary = Vary::from_lists(Some("44-45"), None);
    let updater = Updater::new(&nominal, &vary, UpdateOptions::default()).unwrap();
    let error = updater
        .update_from_flights(vec![identified.clone()])
        .unwrap_err();
    assert!(error.is_usage(), "{error}");
    let first_elastic_hz = |m: &Model| {
        let modes = beco::modal::solve(m).unwrap();
        modes.frequency_hz[modes.rigid_count]
    };
    let message = error.to_string();
    for hz in [first_elastic_hz(&truth), first_elastic_hz(&nominal)] {
        assert!(message.contains(&format!("{hz:.4} Hz")), "{message}");
    }
    assert!(
        message.contains("identified with another model"),
        "{message}"
    );
    // The model it was identified with takes it.
    let own = Updater::new(&truth, &vary, UpdateOptions::default()).unwrap();
    assert!(own.update_from_flights(vec![identified]).is_ok());
}

/// Another vehicle than the one the module's other tests fly (written here from the
/// shipped spec): adapter base spring 5-43 −12 %, second engine branch 41-47 +8 %,
/// payload spring −8 %, ζ 0.025.
fn vehicle_c() -> Model {
    let mut text = std::fs::read_to_string(common::spec_path("ranger_final.toml")).unwrap();
    for (from, to) in [
        (
            "{ between = [5, 43], k = 0.6690e9 }",
            "{ between = [5, 43], k = 0.58872e9 }",
        ),
        (
            "{ between = [41, 47], k = 0.9001e9 }",
            "{ between = [41, 47], k = 0.972108e9 }",
        ),
        (
            "{ between = [44, 45], k = 0.9520e8 }",
            "{ between = [44, 45], k = 0.87584e8 }",
        ),
        ("default_zeta = 0.01", "default_zeta = 0.025"),
    ] {
        assert!(text.contains(from), "the shipped spec has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    Model::from_spec_str(&text, "vehicle_c.toml", LoadOptions::default()).unwrap()
}

/// The nominal model's recovered torque rings after the forcing, so the window it
/// detects starts late (up to 90 ms on these flights) where the 110 Hz mode is
/// strongest: identified with the nominal model alone, only two of the four 30 dB
/// flights of this vehicle show that mode, both with their damping high (0.0335 and
/// 0.0316, truth 0.025: a mode near the noise is seen where the noise raises it), the
/// update took ζ7 = 0.0323 ± 0.0027 (+29 %), and the updated model then warned on the
/// two other flights, which show 0.020 and 0.022 in its windows. The update's second
/// pass identifies the flights again in the windows the first update's model detects.
#[test]
fn a_mode_near_the_noise_is_pooled_from_the_windows_of_the_updated_model() {
    let dir = common::scratch("update-records", "vehicle-c");
    let (nominal, truth) = (common::nominal_ranger(), vehicle_c());
    let (flights, result) = four_flights_of_updated(&truth, &nominal, &dir, 30.0);
    let true_modes = beco::modal::solve(&truth).unwrap();
    for pooled in &result.pooled {
        let Some(e) = pooled.elastic_index else {
            continue;
        };
        let f_true = true_modes.frequency_hz[true_modes.rigid_count + e - 1];
        let (f, zeta) = (pooled.frequency.value, pooled.damping.value);
        eprintln!(
            "mode {e}: {f:.3} Hz against {f_true:.3}, ζ {zeta:.4} ± {:.4}, {} flights",
            pooled.damping.std,
            pooled.records.len()
        );
        assert!((f / f_true - 1.0).abs() < 0.005, "mode {e}: {f} Hz");
        assert!((zeta / 0.025 - 1.0).abs() < 0.2, "mode {e}: ζ {zeta}");
    }
    let seventh = result.pooled.iter().find(|p| p.elastic_index == Some(7));
    assert_eq!(
        seventh.map(|p| p.records.len()),
        Some(4),
        "{:#?}",
        result.pooled
    );
    let options = RecoveryOptions::default();
    let model = &result.update.model;
    let recoverer = Recoverer::new(model, options.clone()).unwrap();
    let checker =
        ModelChecker::new(model, &options.input, IdentificationOptions::default()).unwrap();
    for (k, f) in flights.iter().enumerate() {
        let recovery = recoverer.recover(&f.record).unwrap();
        let check = checker.check_summary(&f.record, &recovery).unwrap();
        assert!(
            check.warnings.is_empty(),
            "flight {}: {:?}",
            k + 1,
            check.warnings
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Vehicle C's payload spring shows only in the 79–80 Hz pair, which no record
/// separates: identified with the spec's model, one pole at 79.45–79.51 Hz, ζ
/// 0.0266–0.0274 (the two modes 0.75 Hz apart, their half-power bandwidths 4 Hz). Left
/// out, the update took the payload −10.2 ± 7.7 % (truth −8 %) and the 40 dB torque's
/// dynamic error was 19 % against the true model's 9 % (2.2×). Matched by the model's
/// merged pole (the one pole fitted to the model's decay of the pair, its amplitudes
/// from the recovered forcing), the payload spring is pinned to within its 2σ of the
/// truth, and the torque comes within twice the true model's (mean over the flights).
#[test]
fn the_unseparated_pair_pins_the_payload_spring_through_the_models_merged_pole() {
    let dir = common::scratch("update-records", "vehicle-c-merged");
    let (nominal, truth) = (common::nominal_ranger(), vehicle_c());
    let (flights, result) = four_flights_of_updated(&truth, &nominal, &dir, 40.0);
    let update = &result.update;
    assert_eq!(update.merged.len(), 4, "{:#?}", update.merged);
    for m in &update.merged {
        assert_eq!(
            m.elastic_modes
                .iter()
                .copied()
                .collect::<std::collections::BTreeSet<_>>(),
            [5, 6].into()
        );
        assert!(
            (m.after_hz - m.measured_hz).abs() < 3.0 * m.measured_std_hz.hypot(0.04),
            "{m:?}"
        );
    }
    let payload = update
        .parameters
        .iter()
        .find(|p| p.name == "k 44-45")
        .unwrap();
    let (theta, truth_theta) = (payload.theta, 0.92f64.ln());
    let sigma = payload.posterior_sigma_pct / 100.0;
    eprintln!(
        "payload {:+.2} % ± {:.2} % (truth −8 %)",
        payload.change_pct, payload.posterior_sigma_pct
    );
    assert!((theta - truth_theta).abs() <= 2.0 * sigma, "{payload:?}");
    assert!(payload.posterior_sigma_pct < 3.0, "{payload:?}");
    for p in update.parameters.iter().filter(|p| p.seen) {
        let truth_theta = match p.name.as_str() {
            "k 5-43" => 0.88f64.ln(),
            "k 41-47" => 1.08f64.ln(),
            "k 44-45" => 0.92f64.ln(),
            name if name.starts_with("zeta") => 2.5f64.ln(),
            _ => 0.0,
        };
        if p.parameter.is_damping() {
            assert!((p.after / 0.025 - 1.0).abs() < 0.1, "{p:?}");
        } else {
            let sigma = p.posterior_sigma_pct / 100.0;
            assert!((p.theta - truth_theta).abs() <= 2.0 * sigma, "{p:?}");
        }
    }
    let errors = torque_errors(&[&nominal, &update.model, &truth], &flights);
    let mean = |k: usize| errors[k].iter().map(|e| e.1).sum::<f64>() / flights.len() as f64;
    let (updated, true_model) = (mean(1), mean(2));
    eprintln!("40 dB dynamic torque error: updated {updated:.3}, true {true_model:.3}");
    assert!(
        updated <= 2.0 * true_model,
        "{updated} against {true_model}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
