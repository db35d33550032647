//! Model uncertainty through the chain (`--monte-carlo`): the noise part against the
//! deconvolution's analytic σ, the model part against linear propagation of the
//! parameter σ (finite differences of the recovery, a second method), a vanishing
//! model σ giving no spread, seeded results independent of the thread count, and the
//! commands. The records are made by a perturbed "true" vehicle, not by the model that
//! interprets them.

use crate::common;
use beco::flight::{read_record, FlightRecord, ReadOptions};
use beco::modal;
use beco::model::{JointId, LoadOptions, Model};
use beco::pipeline::monte_carlo::{self, ChainDistributions, MonteCarloOptions, TorqueSpread};
use beco::pipeline::qualify::{DerivationOptions, FlightChain};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::shock::SrsSettings;
use beco::synth::{synthesize, write_csv, SynthOptions};
use beco::update::Distribution;
use std::path::PathBuf;

/// The Ranger final spec with `uncertainty` in place of its `[uncertainty]` table.
fn ranger_with(uncertainty: &str) -> Model {
    let path = common::spec_path("ranger_final.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text.find("[uncertainty]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    let text = format!("{}{uncertainty}{}", &text[..start], &text[end..]);
    Model::from_spec_str(&text, &path.display().to_string(), LoadOptions::default()).unwrap()
}

/// The perturbed vehicle: payload spring −15 %, adapter spring +8 %, first
/// engine branch −10 %, damping 2 %.
fn true_vehicle(nominal: &Model) -> Model {
    let mut truth = nominal.clone();
    for (a, b, factor) in [(44, 45, 0.85), (43, 44, 1.08), (41, 46, 0.90)] {
        let (a, b) = (
            nominal.joint_index(JointId::new(a)).unwrap(),
            nominal.joint_index(JointId::new(b)).unwrap(),
        );
        let s = nominal
            .springs()
            .iter()
            .position(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
            .unwrap();
        truth
            .set_stiffness(s, nominal.springs()[s].k * factor)
            .unwrap();
    }
    let mut damping = nominal.damping().clone();
    damping.default_zeta = 0.02;
    truth.set_damping(damping).unwrap();
    truth
}

/// A 30 dB record of `truth` (1.5 s at 2 kHz), written as CSV under `dir`.
fn record_of(truth: &Model, seed: u64, dir: &std::path::Path) -> (PathBuf, FlightRecord) {
    let options = SynthOptions {
        flight: format!("flight {seed}"),
        seed,
        sample_rate_hz: 2000.0,
        duration_s: 1.5,
        onset_s: 0.3,
        snr_db: 30.0,
        ..SynthOptions::default()
    };
    let path = dir.join(format!("flight_{seed}.csv"));
    write_csv(&path, truth, &synthesize(truth, &options).unwrap()).unwrap();
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    (path, record)
}

fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

const NO_PROGRESS: &(dyn Fn(usize, usize) + Sync) = &|_, _| {};

#[test]
fn noise_realizations_have_the_deconvolutions_sigma() {
    let nominal = ranger_with("");
    let dir = common::scratch("mc", "noise");
    let (_, record) = record_of(&true_vehicle(&nominal), 3, &dir);
    let recoverer = Recoverer::new(&nominal, RecoveryOptions::default()).unwrap();
    let recovery = recoverer.recover(&record).unwrap();
    let realizations = 100;
    let mut squares = 0.0;
    let mut count = 0usize;
    for stream in 0..realizations {
        let noise = recoverer.noise_realization(&recovery, 11, stream).unwrap();
        assert_eq!(noise.len(), recovery.torque.len());
        squares += noise.iter().map(|n| n * n).sum::<f64>();
        count += noise.len();
    }
    let empirical = (squares / count as f64).sqrt();
    let analytic = recovery.deconvolution.forcing_std;
    assert!(
        (empirical / analytic - 1.0).abs() < 0.05,
        "noise σ {empirical:.2} in·lb from {realizations} realizations against {analytic:.2} from the filter"
    );
    // Another seed gives other noise; the same seed the same.
    let a = recoverer.noise_realization(&recovery, 11, 0).unwrap();
    assert_eq!(a, recoverer.noise_realization(&recovery, 11, 0).unwrap());
    assert_ne!(a, recoverer.noise_realization(&recovery, 12, 0).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One uncertain spring of σ = 0.5 % (small enough for the recovery to be linear in
/// it): the Monte Carlo's σ of the torque against `|∂T/∂θ|·σ` by central differences.
#[test]
fn the_model_spread_is_the_linear_propagation_for_a_small_sigma() {
    let sigma = 0.005;
    let nominal = ranger_with(&format!(
        "[uncertainty]\nsprings = [ {{ between = [44, 45], sigma_pct = {} }} ]\n",
        sigma * 100.0
    ));
    let dir = common::scratch("mc", "linear");
    let (_, record) = record_of(&true_vehicle(&nominal), 5, &dir);
    let recoverer = Recoverer::new(&nominal, RecoveryOptions::default()).unwrap();
    let recovery = recoverer.recover(&record).unwrap();
    let distribution = Distribution::of_spec(&nominal, 0).unwrap();
    assert_eq!(distribution.parameters().len(), 1);
    let at = |theta: f64| {
        let model = distribution.model_at(&[theta]).unwrap();
        let modes = modal::solve(&model).unwrap();
        recoverer
            .with_model(&model, modes)
            .unwrap()
            .recover(&record)
            .unwrap()
            .torque
    };
    let h = 0.5 * sigma;
    let (plus, minus) = (at(h), at(-h));
    let linear: Vec<f64> = plus
        .iter()
        .zip(&minus)
        .map(|(p, m)| (p - m) / (2.0 * h) * sigma)
        .collect();
    let spread = monte_carlo::torque_spread(
        &recoverer,
        &distribution,
        &record,
        &recovery,
        MonteCarloOptions {
            samples: 400,
            seed: 2,
        },
        NO_PROGRESS,
    );
    assert_eq!((spread.samples, spread.failed), (400, 0));
    let (mc, lin) = (rms(&spread.model_std), rms(&linear));
    assert!(
        (mc / lin - 1.0).abs() < 0.1,
        "Monte Carlo σ RMS {mc:.1} in·lb against linear {lin:.1}"
    );
    assert!(lin > 1.0, "the spring must matter: {lin} in·lb");
    assert_eq!(spread.noise_std, recovery.deconvolution.forcing_std);
    let _ = std::fs::remove_dir_all(&dir);
}

fn spread_on(
    threads: usize,
    recoverer: &Recoverer,
    d: &Distribution,
    record: &FlightRecord,
) -> TorqueSpread {
    let nominal = recoverer.recover(record).unwrap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            monte_carlo::torque_spread(
                recoverer,
                d,
                record,
                &nominal,
                MonteCarloOptions {
                    samples: 70,
                    seed: 9,
                },
                NO_PROGRESS,
            )
        })
}

#[test]
fn a_seed_gives_the_same_numbers_on_any_number_of_threads() {
    let nominal = ranger_with("[uncertainty]\ndamping_sigma_pct = 30.0\nsprings = [ { between = [44, 45], sigma_pct = 20.0 } ]\n");
    let dir = common::scratch("mc", "threads");
    let (_, record) = record_of(&true_vehicle(&nominal), 7, &dir);
    let recoverer = Recoverer::new(&nominal, RecoveryOptions::default()).unwrap();
    let d = Distribution::of_spec(&nominal, 12).unwrap();
    let one = spread_on(1, &recoverer, &d, &record);
    let three = spread_on(3, &recoverer, &d, &record);
    assert_eq!(one.model_std, three.model_std);
    assert_eq!(one.model_bias, three.model_bias);
    assert!(one.model_std_peak > 0.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Two flights through the qualification's chain: a vanishing model σ leaves no model
/// spread (the chain adds none of its own); the spec's spreads give one, reported
/// beside the noise part.
#[test]
fn the_chain_spread_separates_the_model_from_the_noise() {
    let spread_with = |uncertainty: &str, samples: usize| {
        let nominal = ranger_with(uncertainty);
        let target = Model::load(
            common::spec_path("surveyor_final.toml"),
            LoadOptions::default(),
        )
        .unwrap();
        let dir = common::scratch("mc", &format!("chain-{}", uncertainty.len()));
        let paths: Vec<PathBuf> = (1..=2)
            .map(|s| record_of(&true_vehicle(&nominal), s, &dir).0)
            .collect();
        let chain = FlightChain::new(
            &nominal,
            &target,
            RecoveryOptions::default(),
            "gimbal_block",
            "field_joint",
            SrsSettings::default(),
        )
        .unwrap();
        let flights: Vec<_> = paths.iter().map(|p| chain.analyze(p).unwrap()).collect();
        let options = DerivationOptions::default();
        let q =
            beco::pipeline::qualify::derive(chain.records.spectrum(), &flights, &options).unwrap();
        let source = Distribution::of_spec(&nominal, 12).unwrap();
        let spread = monte_carlo::chain_spread(
            &chain,
            &flights,
            &options.spec,
            ChainDistributions {
                source: &source,
                target: None,
            },
            &q.specification.level,
            MonteCarloOptions { samples, seed: 4 },
            NO_PROGRESS,
        )
        .unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        spread
    };
    let tiny = spread_with(
        "[uncertainty]\nsprings = [ { between = [44, 45], sigma_pct = 1e-7 } ]\n",
        8,
    );
    assert!(
        tiny.model.worst_std_db() < 1e-3,
        "{}",
        tiny.model.worst_std_db()
    );
    assert!(tiny.noise.worst_std_db() > 1e-3);
    let spec = spread_with("[uncertainty]\ndamping_sigma_pct = 50.0\nsprings = [ { between = [44, 45], sigma_pct = 25.0 }, { between = [41, 46], sigma_pct = 10.0 } ]\n", 24);
    assert_eq!((spec.model.samples, spec.model.failed), (24, 0));
    assert_eq!(spec.noise.samples, 24);
    assert_eq!(spec.torque.len(), 2);
    assert!(
        spec.model.worst_std_db() > 0.1,
        "{}",
        spec.model.worst_std_db()
    );
    for j in 0..spec.frequency_hz.len() {
        let (m, n, t) = (
            spec.model.std_db[j],
            spec.noise.std_db[j],
            spec.total_std_db[j],
        );
        assert!((t - m.hypot(n)).abs() < 1e-12 && t >= m && t >= n);
        assert!(spec.model.p05_db[j] <= spec.model.p95_db[j]);
    }
}

#[test]
fn deconvolve_and_qualify_take_monte_carlo() {
    let nominal = ranger_with("");
    let dir = common::scratch("mc", "cli");
    let (path, _) = record_of(&true_vehicle(&nominal), 8, &dir);
    let record = path.display().to_string();
    let csv = dir.join("torque.csv");
    let run = common::beco(&[
        "deconvolve",
        &record,
        "--spec",
        "specs/ranger_final.toml",
        "--monte-carlo",
        "40",
        "--format",
        "json",
        "--out",
        &csv.display().to_string(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let mc = &json["monte_carlo"];
    assert_eq!(mc["samples"], 40);
    assert!(mc["model_std_peak_in_lb"].as_f64().unwrap() > 0.0);
    assert_eq!(mc["noise_std_in_lb"], json["torque_std_in_lb"]);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("time_s,torque_41_in_lb,torque_41_std_in_lb,torque_41_lo_in_lb,torque_41_hi_in_lb,torque_41_model_std_in_lb,torque_41_model_bias_in_lb,torque_41_total_std_in_lb\n"));

    // A spec stating no uncertainty: a usage error that says what to add.
    let bare = dir.join("bare.toml");
    let text = std::fs::read_to_string(common::spec_path("ranger_final.toml")).unwrap();
    let start = text.find("[uncertainty]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    std::fs::write(&bare, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let run = common::beco(&[
        "deconvolve",
        &record,
        "--spec",
        &bare.display().to_string(),
        "--monte-carlo",
        "10",
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("[uncertainty]"));

    let out = dir.join("out");
    let (second, _) = record_of(&true_vehicle(&nominal), 9, &dir);
    let second = second.display().to_string();
    let run = common::beco(&[
        "qualify",
        &record,
        &second,
        "--monte-carlo",
        "12",
        "--plots",
        "none",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Model uncertainty (Monte Carlo)"),
        "{report}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["monte_carlo"]["samples"], 12);
    assert!(summary["monte_carlo"]["target_sampled"].as_bool().unwrap());
    let table = std::fs::read_to_string(out.join("monte_carlo.csv")).unwrap();
    assert!(table.starts_with("frequency_hz,level_rad_s2,model_mean_db,model_std_db,"));
    let _ = std::fs::remove_dir_all(&dir);
}
