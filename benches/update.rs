//! Model updating and the Monte Carlo over model uncertainty.
//!
//! - `update/three_parameters_four_flights`: the payload, adapter and first engine
//!   springs of the Ranger model updated (LM with the spec's prior, posterior,
//!   identifiability) against the first six elastic modes seen by four flights of the
//!   perturbed vehicle (seeded measurement errors of 0.2 % in frequency).
//! - `monte_carlo/deconvolve_1000`: `--monte-carlo 1000` on one 1.5 s record at 2 kHz:
//!   1000 models drawn from the spec's `[uncertainty]`, each with its own modes
//!   (`ModalPlan`), transfer function, λ and deconvolution.
//!
//! `cargo bench --bench update` (`BECO_BENCH_CLOCK=cpu`: CPU time, for a shared
//! machine).

#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::flight::{read_record, ReadOptions};
use beco::modal;
use beco::model::{JointId, LoadOptions, Model};
use beco::pipeline::monte_carlo::{self, MonteCarloOptions};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::synth::{synthesize, write_csv, SynthOptions};
use beco::update::{self, ModalTarget, Parameter, Prior, UpdateOptions};
use criterion::measurement::Measurement;
use criterion::Criterion;
use rand::SeedableRng;
use rand_distr::{Distribution as _, Normal};
use std::hint::black_box;
use std::time::Duration;

fn ranger() -> Model {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");
    Model::load(spec, LoadOptions::default()).unwrap()
}

fn spring(model: &Model, a: u32, b: u32) -> usize {
    let (a, b) = (
        model.joint_index(JointId::new(a)).unwrap(),
        model.joint_index(JointId::new(b)).unwrap(),
    );
    model
        .springs()
        .iter()
        .position(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
        .unwrap()
}

/// The perturbed vehicle (its springs; damping 2 %).
fn truth(nominal: &Model) -> Model {
    let mut truth = nominal.clone();
    for (a, b, factor) in [(44, 45, 0.85), (43, 44, 1.08), (41, 46, 0.90)] {
        let s = spring(nominal, a, b);
        truth
            .set_stiffness(s, nominal.springs()[s].k * factor)
            .unwrap();
    }
    let mut damping = nominal.damping().clone();
    damping.default_zeta = 0.02;
    truth.set_damping(damping).unwrap();
    truth
}

fn targets(truth: &Model) -> Vec<ModalTarget> {
    let modes = modal::solve(truth).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut targets = Vec::new();
    for flight in 0..4 {
        for e in 1..=6 {
            let f = modes.frequency_hz[modes.rigid_count + e - 1];
            targets.push(ModalTarget {
                source: format!("flight {flight}"),
                elastic_mode: e,
                frequency_hz: f * (1.0 + 0.002 * unit.sample(&mut rng)),
                frequency_std_hz: 0.002 * f,
                damping_ratio: None,
                damping_std: None,
            });
        }
    }
    targets
}

fn bench_update<M: Measurement>(c: &mut Criterion<M>) {
    let nominal = ranger();
    let targets = targets(&truth(&nominal));
    let priors: Vec<Prior> = [(44, 45), (43, 44), (41, 46)]
        .into_iter()
        .map(|(a, b)| {
            Prior::from_spec(&nominal, Parameter::Stiffness(spring(&nominal, a, b))).unwrap()
        })
        .collect();
    let options = UpdateOptions::default();
    let result = update::update(&nominal, &priors, &targets, &options).unwrap();
    assert!(result.converged);
    let mut group = c.benchmark_group("update");
    group.bench_function("three_parameters_four_flights", |b| {
        b.iter(|| black_box(update::update(&nominal, &priors, &targets, &options).unwrap()))
    });
    group.finish();
}

fn bench_monte_carlo<M: Measurement>(c: &mut Criterion<M>) {
    let nominal = ranger();
    let dir = std::env::temp_dir().join(format!("beco-bench-update-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flight.csv");
    let options = SynthOptions {
        seed: 5,
        sample_rate_hz: 2000.0,
        duration_s: 1.5,
        onset_s: 0.3,
        snr_db: 30.0,
        ..SynthOptions::default()
    };
    let truth = truth(&nominal);
    write_csv(&path, &truth, &synthesize(&truth, &options).unwrap()).unwrap();
    let record = read_record(&path, &ReadOptions::default()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let recoverer = Recoverer::new(&nominal, RecoveryOptions::default()).unwrap();
    let recovery = recoverer.recover(&record).unwrap();
    let modes = modal::solve(&nominal).unwrap();
    let distribution =
        beco::update::Distribution::of_spec(&nominal, modes.len() - modes.rigid_count).unwrap();
    let mut group = c.benchmark_group("monte_carlo");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(30));
    group.bench_function("deconvolve_1000", |b| {
        b.iter(|| {
            black_box(monte_carlo::torque_spread(
                &recoverer,
                &distribution,
                &record,
                &recovery,
                MonteCarloOptions {
                    samples: 1000,
                    seed: 1,
                },
                &|_, _| {},
            ))
        })
    });
    group.finish();
}

cpu_clock::main_with_clock!(bench_update, bench_monte_carlo);
