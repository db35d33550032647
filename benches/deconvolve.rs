//! Deconvolution throughput: a 10⁶-sample record (250 s at 4 kHz) of the Ranger θ̈43
//! response to a BECO-like torque with seeded noise, deconvolved on the model FRF from
//! the gimbal block with λ chosen by GCV (and, for comparison, given). The plan (FFT
//! plans, transfer function on the grid) is made once, outside the timed loop, and
//! padded as `Recoverer` pads (the slowest mode's decay to 10⁻³).
//!
//! `cargo bench --bench deconvolve`

use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::response::{Frf, Output};
use beco::signal::deconvolve::{DeconvolutionPlan, Lambda};
use beco::signal::{fast_len, RealFft};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;

const SAMPLES: usize = 1_000_000;
const DT_S: f64 = 1.0 / 4000.0;
const SEED: u64 = 2026;

fn setup() -> (DeconvolutionPlan, Vec<f64>) {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");
    let model = Model::load(spec, LoadOptions::default()).unwrap();
    let modes = modal::solve(&model).unwrap();
    let frf = Frf::new(
        &model,
        &modes,
        model.resolve_point("gimbal_block").unwrap(),
        Output::Acceleration(model.resolve_point("adapter_accelerometers").unwrap()),
        model.damping(),
    )
    .unwrap();
    // 8.8 s: the 12.6 Hz mode at 1 % damping decays to 1e-3.
    let padded = fast_len(SAMPLES + (8.8 / DT_S) as usize);
    let plan = DeconvolutionPlan::new(padded, DT_S, |f| frf.eval(f), (0.0, 200.0)).unwrap();
    // A BECO every 10 s: a ramp down with a 67 Hz pulsation.
    let torque: Vec<f64> = (0..SAMPLES)
        .map(|n| {
            let t = (n as f64 * DT_S) % 10.0 - 1.0;
            if t < 0.0 {
                0.0
            } else {
                -1e4 * (t / 0.1).min(1.0)
                    + 3e3 * (-t / 0.05).exp() * (std::f64::consts::TAU * 67.0 * t).sin()
            }
        })
        .collect();
    let fft = RealFft::new(padded);
    let response: Vec<_> = fft
        .forward(&torque)
        .iter()
        .zip(plan.transfer())
        .map(|(t, h)| t * h)
        .collect();
    let mut clean = fft.inverse(&response);
    clean.truncate(SAMPLES);
    let rms = (clean.iter().map(|v| v * v).sum::<f64>() / SAMPLES as f64).sqrt();
    let normal = Normal::new(0.0, rms / 10f64.powf(30.0 / 20.0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let measured = clean.iter().map(|v| v + normal.sample(&mut rng)).collect();
    (plan, measured)
}

fn bench(c: &mut Criterion) {
    let (plan, measured) = setup();
    let mut group = c.benchmark_group("deconvolve_1e6");
    group.sample_size(10);
    group.bench_function("gcv", |b| {
        b.iter(|| black_box(plan.run(black_box(&measured), Lambda::Gcv, None).unwrap()))
    });
    group.bench_function("given_lambda", |b| {
        b.iter(|| {
            black_box(
                plan.run(black_box(&measured), Lambda::Relative(1e-7), None)
                    .unwrap(),
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
