//! Property test across the chain (#13): on random but valid small models and records,
//! synthesize → replay (the sensors' joint acceleration) → deconvolve ends in a
//! documented way: a recovery whose every number is finite, or a typed error of a
//! documented kind ([`ErrorKind`]). Never a panic, a hang or an inf. The record is made
//! with one model and interpreted with another (its stiffnesses and damping off), as a
//! flight record would be. Fixed seed, few cases.

use beco::error::ErrorKind;
use beco::flight::{joint_accelerations, read_record, ReadOptions};
use beco::model::{LoadOptions, Model};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::synth::{synthesize, write_csv, SynthOptions};
use proptest::prelude::*;
use std::fmt::Write as _;

/// A chain of `inertias.len()` joints with springs `stiffnesses` (scaled by
/// `stiffness_factor`), the torque at `gimbal` and two accelerometers at `sensor`.
fn spec(
    inertias: &[f64],
    stiffnesses: &[f64],
    stiffness_factor: f64,
    zeta: f64,
    gimbal: usize,
    sensor: usize,
) -> String {
    let mut text = String::from("name = \"random chain\"\njoints = [\n");
    for (i, inertia) in inertias.iter().enumerate() {
        let _ = writeln!(
            text,
            "  {{ id = {}, station = {}, inertia = {inertia:e} }},",
            i + 1,
            10.0 * i as f64
        );
    }
    text += "]\nsprings = [\n";
    for (i, k) in stiffnesses.iter().enumerate() {
        let _ = writeln!(
            text,
            "  {{ between = [{}, {}], k = {:e} }},",
            i + 1,
            i + 2,
            k * stiffness_factor
        );
    }
    let _ = write!(
        text,
        "]\n[damping]\ndefault_zeta = {zeta}\n[points]\ngimbal_block = {}\n\
         adapter_accelerometers = {}\n",
        gimbal + 1,
        sensor + 1
    );
    for (name, ratio) in [("ch12", 1.0), ("ch11", 0.8)] {
        let _ = write!(
            text,
            "[[sensors]]\nname = \"{name}\"\njoint = {}\nradius = 30.0\nratio = {ratio}\n",
            sensor + 1
        );
    }
    text
}

fn model(text: &str) -> Model {
    Model::from_spec_str(text, "random.toml", LoadOptions::default()).unwrap()
}

/// The documented kind of a library error, which every failure must have.
fn documented(error: &(dyn std::error::Error + 'static)) -> bool {
    ErrorKind::of_chain(error).is_some()
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 12,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x13),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn synthesize_replay_deconvolve_ends_in_a_documented_way(
        inertias in proptest::collection::vec(1e3f64..1e6, 3..7),
        stiffness_log10 in proptest::collection::vec(6.0f64..9.0, 6),
        truth_zeta in 0.002f64..0.2,
        interpreted_zeta in 0.002f64..0.2,
        off in 0.8f64..1.25,
        places in (0usize..6, 0usize..6),
        rate_hz in prop_oneof![Just(150.0), 400.0f64..6000.0],
        duration_s in 0.3f64..2.0,
        band_top_hz in 20.0f64..400.0,
        seed in 0u64..1000,
    ) {
        let n = inertias.len();
        let stiffnesses: Vec<f64> = stiffness_log10[..n - 1].iter().map(|e| 10f64.powf(*e)).collect();
        let (gimbal, sensor) = (places.0 % n, places.1 % n);
        let truth = model(&spec(&inertias, &stiffnesses, 1.0, truth_zeta, gimbal, sensor));
        let interpreter = model(&spec(&inertias, &stiffnesses, off, interpreted_zeta, gimbal, sensor));
        let options = SynthOptions {
            seed,
            sample_rate_hz: rate_hz,
            duration_s,
            onset_s: 0.3 * duration_s,
            ..SynthOptions::default()
        };
        let synthetic = match synthesize(&truth, &options) {
            Ok(s) => s,
            Err(e) => {
                prop_assert!(documented(&e), "{e}");
                return Ok(());
            }
        };
        let dir = std::env::temp_dir().join(format!("beco-chain-{}-{seed}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.csv");
        write_csv(&path, &truth, &synthetic).unwrap();
        let record = read_record(&path, &ReadOptions::default());
        let _ = std::fs::remove_dir_all(&dir);
        let record = record.unwrap();
        match joint_accelerations(&record, &interpreter) {
            Ok(series) => {
                for s in &series {
                    prop_assert!(s.accel_rad_s2.iter().all(|v| v.is_finite()));
                }
            }
            Err(e) => {
                prop_assert!(documented(&e), "{e}");
                return Ok(());
            }
        }
        let recovery = Recoverer::new(
            &interpreter,
            RecoveryOptions { band_hz: (0.0, band_top_hz), ..RecoveryOptions::default() },
        )
        .and_then(|r| r.recover(&record));
        match recovery {
            Ok(recovery) => {
                prop_assert!(recovery.torque.iter().all(|t| t.is_finite()));
                prop_assert!(recovery.deconvolution.forcing_std.is_finite());
                prop_assert!(recovery.deconvolution.lambda_relative.is_finite());
                for output in &recovery.outputs {
                    prop_assert!(output.predicted.iter().all(|p| p.is_finite()));
                    prop_assert!(output.end_level.is_finite());
                }
            }
            Err(e) => prop_assert!(documented(&e), "{e}"),
        }
    }
}
