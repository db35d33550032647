//! The per-record chain is bounded (#13's D1 and D2): records whose end fit used to
//! overflow and loop for ever, and a long record whose bias was recomputed per sample,
//! now complete well within a generous time budget. Each runs on a thread; a test fails
//! if its record is not recovered within the budget (no speed is asserted beyond that).
//!
//! The records are made by a model other than the one that interprets them where the
//! case allows (other damping), as a real flight would be.

use crate::common;

use beco::flight::{read_record, ReadOptions};
use beco::model::{LoadOptions, Model};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::synth::{synthesize, write_csv, SynthOptions};
use std::sync::mpsc;
use std::time::Duration;

/// The Ranger final model with another default damping ratio.
fn ranger_with_zeta(zeta: f64) -> Model {
    let path = common::spec_path("ranger_final.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("default_zeta"))
        .unwrap();
    let text = text.replace(line, &format!("default_zeta = {zeta}"));
    Model::from_spec_str(&text, "ranger_final.toml", LoadOptions::default()).unwrap()
}

/// Synthesizes a record with `truth`, recovers it with `interpreter` on a thread, and
/// returns the recovery's warnings; panics if it takes longer than `budget`.
fn recover_within(
    name: &str,
    truth: Model,
    interpreter: Model,
    options: SynthOptions,
    budget: Duration,
) -> Vec<String> {
    let (send, receive) = mpsc::channel();
    let name = name.to_string();
    let dir = std::env::temp_dir().join(format!("beco-bounds-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.csv"));
    let synthetic = synthesize(&truth, &options).unwrap();
    write_csv(&path, &truth, &synthetic).unwrap();
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    std::thread::spawn(move || {
        let recoverer = Recoverer::new(&interpreter, RecoveryOptions::default()).unwrap();
        let recovery = recoverer.recover(&record).unwrap();
        assert!(recovery.torque.iter().all(|t| t.is_finite()));
        assert!(recovery.outputs.iter().all(|o| o.end_level.is_finite()));
        let _ = send.send(recovery.warnings);
    });
    match receive.recv_timeout(budget) {
        Ok(warnings) => warnings,
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("{name}: the recovery did not finish within {budget:?}")
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("{name}: the recovery panicked"),
    }
}

const BUDGET: Duration = Duration::from_secs(60);

#[test]
fn a_record_at_one_hertz_completes_and_says_the_modes_are_above_nyquist() {
    let warnings = recover_within(
        "one_hz",
        ranger_with_zeta(0.012),
        ranger_with_zeta(0.01),
        SynthOptions {
            sample_rate_hz: 1.0,
            duration_s: 200.0,
            onset_s: 50.0,
            ..SynthOptions::default()
        },
        BUDGET,
    );
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("above the record's Nyquist frequency 0.50 Hz")),
        "{warnings:?}"
    );
}

#[test]
fn a_long_record_at_100_hz_completes() {
    recover_within(
        "long_100_hz",
        ranger_with_zeta(0.012),
        ranger_with_zeta(0.01),
        SynthOptions {
            sample_rate_hz: 100.0,
            duration_s: 300.0,
            onset_s: 50.0,
            ..SynthOptions::default()
        },
        BUDGET,
    );
}

#[test]
fn damping_of_five_percent_over_a_minute_at_500_hz_completes() {
    recover_within(
        "zeta_0.05",
        ranger_with_zeta(0.04),
        ranger_with_zeta(0.05),
        SynthOptions {
            sample_rate_hz: 500.0,
            duration_s: 60.0,
            onset_s: 10.0,
            ..SynthOptions::default()
        },
        BUDGET,
    );
}

#[test]
fn damping_of_fifty_percent_on_a_seven_second_record_completes() {
    recover_within(
        "zeta_0.5",
        ranger_with_zeta(0.4),
        ranger_with_zeta(0.5),
        SynthOptions {
            duration_s: 7.0,
            ..SynthOptions::default()
        },
        BUDGET,
    );
}

#[test]
fn overdamped_interpretation_of_a_shipped_record_completes() {
    // `default_zeta = 3` on the shipped Ranger VI record.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("flight_data/ranger_vi.mcap");
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    let (send, receive) = mpsc::channel();
    std::thread::spawn(move || {
        let recoverer = Recoverer::new(&ranger_with_zeta(3.0), RecoveryOptions::default()).unwrap();
        let _ = send.send(recoverer.recover(&record).map(|r| r.torque));
    });
    let torque = receive
        .recv_timeout(BUDGET)
        .expect("within the budget")
        .unwrap();
    assert!(torque.iter().all(|t| t.is_finite()));
}

#[test]
fn a_megahertz_record_is_linear_in_its_length() {
    // D2: 1.5 × 10⁶ samples; the bias recomputed per sample took more than 120 s.
    recover_within(
        "one_mhz",
        ranger_with_zeta(0.012),
        ranger_with_zeta(0.01),
        SynthOptions {
            sample_rate_hz: 1e6,
            duration_s: 1.5,
            ..SynthOptions::default()
        },
        Duration::from_secs(100),
    );
}
