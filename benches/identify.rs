//! Modal identification of one 10⁵-sample record: 25 s at 4 kHz of the free response
//! of the perturbed Ranger vehicle (`tests/it/common.rs`'s "true" spec) after a BECO torque,
//! at 30 dB, identified in 0–200 Hz (decimation ×7, realization to order 80,
//! stabilization, maximum-likelihood refinement). The breakdown times the decimation
//! alone, the identification of the already decimated samples, and the whole.
//!
//! `cargo bench --bench identify` (`BECO_BENCH_CLOCK=cpu`: CPU time, for a shared
//! machine).

#[path = "../tests/it/common.rs"]
mod common;
#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::flight::convert;
use beco::model::{LoadOptions, Model};
use beco::signal::identify::{identify, Decimator, IdentifyOptions};
use beco::synth::{synthesize, SynthOptions};
use criterion::measurement::Measurement;
use criterion::{Criterion, Throughput};
use std::hint::black_box;

const SAMPLES: usize = 100_000;

/// θ̈43 of a 30 dB record of the perturbed vehicle from 0.7 s (after the forcing), 10⁵
/// samples, and its step.
fn record() -> (Vec<f64>, f64) {
    let model = Model::from_spec_str(
        &common::perturbed_ranger_text(),
        "true.toml",
        LoadOptions::default(),
    )
    .expect("the perturbed spec");
    let options = SynthOptions {
        seed: 12,
        snr_db: 30.0,
        duration_s: 0.7 + SAMPLES as f64 / 4000.0,
        ..SynthOptions::default()
    };
    let synthetic = synthesize(&model, &options).expect("a record");
    let start = (0.7 / synthetic.dt_s).round() as usize;
    let count = synthetic.channels.len() as f64;
    let theta: Vec<f64> = (start..start + SAMPLES)
        .map(|k| {
            synthetic
                .channels
                .iter()
                .map(|(sensor, samples)| convert::sensor_gain(&model, sensor) * samples[k])
                .sum::<f64>()
                / count
        })
        .collect();
    (theta, synthetic.dt_s)
}

fn bench<M: Measurement>(c: &mut Criterion<M>) {
    let (y, dt_s) = record();
    let options = IdentifyOptions {
        band_hz: (0.0, 200.0),
        ..IdentifyOptions::default()
    };
    let found = identify(&[&y], dt_s, &options).expect("identification");
    eprintln!(
        "identify bench: {} modes: {}",
        found.modes.len(),
        found
            .modes
            .iter()
            .map(|m| format!("{:.3} Hz ζ {:.4}", m.frequency_hz, m.damping_ratio))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let decimator = Decimator::new(1.0 / dt_s, 200.0);
    let decimated = decimator.apply(&y);
    let coarse_dt = dt_s * decimator.factor() as f64;

    let mut group = c.benchmark_group("identify");
    group.sample_size(20);
    group.throughput(Throughput::Elements(SAMPLES as u64));
    group.bench_function("record_1e5", |b| {
        b.iter(|| identify(&[black_box(&y)], dt_s, &options).expect("identification"))
    });
    group.bench_function("decimation_only", |b| {
        b.iter(|| decimator.apply(black_box(&y)))
    });
    group.bench_function("decimated_record", |b| {
        b.iter(|| identify(&[black_box(&decimated)], coarse_dt, &options).expect("identification"))
    });
    group.finish();
}

cpu_clock::main_with_clock!(bench);
