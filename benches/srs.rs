//! SRS throughput: 10⁶ samples at 10 kHz, 92 natural frequencies (1/12 octave from
//! 10 Hz to 2 kHz), Q = 10, all spectra (absacc, pvel, reldisp; primary and residual).
//! Timed on all cores and on one. The signal and its absacc SRS are written to
//! `target/srs_bench_signal.csv` and `target/srs_bench_rust.csv` for
//! `benches/srs_scipy.py`, which times scipy and pyyeti on the same signal, frequencies
//! and Q and compares the values.
//!
//! What `beco srs target/srs_bench_signal.csv` spends, part by part (`BECO_BENCH_CLOCK=cpu`
//! for CPU time): `srs/1e6_samples_default_grid_one_core`, the spectra it computes (the
//! SRS defaults, 65 frequencies); `csv/load_1e6_rows`, `TimeHistory::load` of the file;
//! `csv/parse_cells_alone_1e6_rows`, `fast-float2` on each of the file's 2·10⁶ cells,
//! their places found beforehand: the floor of the loading with that parser.

#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::response::TimeHistory;
use beco::shock::{octave_frequencies, Srs, SrsOptions, SrsPlan, SrsSettings};
use criterion::{measurement::Measurement, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::Path;

const SAMPLES: usize = 1_000_000;
const DT_S: f64 = 1e-4;
const SEED: u64 = 2026;

/// Seeded Gaussian white noise (ChaCha8, seed 2026), unit standard deviation.
fn signal() -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    (0..SAMPLES)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect()
}

/// `target/NAME` in the crate.
fn target_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target")
        .join(name)
}

fn write_signal(x: &[f64]) {
    let mut text = String::with_capacity(x.len() * 32);
    text.push_str("time_s,accel\n");
    for (k, v) in x.iter().enumerate() {
        let _ = writeln!(text, "{},{v:e}", k as f64 * DT_S);
    }
    beco::io::write_bytes(&target_file("srs_bench_signal.csv"), text.as_bytes())
        .expect("write the bench signal");
}

/// The maximax absolute-acceleration SRS (primary and residual), for the script to
/// compare its values with.
fn write_spectrum(srs: &Srs) {
    let mut text = String::from("frequency_hz,absacc\n");
    for (f, v) in srs.frequency_hz.iter().zip(srs.absacc.overall.maximax()) {
        let _ = writeln!(text, "{f},{v:e}");
    }
    beco::io::write_bytes(&target_file("srs_bench_rust.csv"), text.as_bytes())
        .expect("write the bench spectrum");
}

fn srs<M: Measurement>(c: &mut Criterion<M>) {
    let x = signal();
    write_signal(&x);
    let frequency_hz = octave_frequencies(10.0, 2000.0, 12).expect("frequencies");
    // 2 kHz has 5 points per cycle at 10 kHz: accept it without upsampling, as the
    // per-frequency lfilter loop it is compared with does.
    let options = SrsOptions {
        min_points_per_cycle: 5.0,
        ..SrsOptions::default()
    };
    let plan = SrsPlan::new(&frequency_hz, DT_S, &options).expect("plan");
    assert_eq!(plan.upsampling(), 1);
    write_spectrum(&plan.run(&x).expect("run"));
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("thread pool");
    let mut group = c.benchmark_group("srs");
    group.sample_size(10);
    group.throughput(Throughput::Elements((SAMPLES * frequency_hz.len()) as u64));
    group.bench_function("1e6_samples_92_freqs_all_cores", |b| {
        b.iter(|| black_box(plan.run(black_box(&x)).expect("run")))
    });
    group.bench_function("1e6_samples_92_freqs_one_core", |b| {
        b.iter(|| one_thread.install(|| black_box(plan.run(black_box(&x)).expect("run"))))
    });
    let defaults = SrsSettings::DEFAULT.plan(DT_S).expect("default plan");
    group.bench_function("1e6_samples_default_grid_one_core", |b| {
        b.iter(|| one_thread.install(|| black_box(defaults.run(black_box(&x)).expect("run"))))
    });
    group.finish();
}

/// The CSV the `srs` bench writes: loaded, and its cells parsed alone.
fn csv<M: Measurement>(c: &mut Criterion<M>) {
    let path = target_file("srs_bench_signal.csv");
    let text = std::fs::read(&path).expect("the srs bench writes the signal first");
    let body = text.iter().position(|&b| b == b'\n').expect("a header") + 1;
    let mut cells = Vec::with_capacity(2 * SAMPLES);
    let mut start = body;
    for (i, &b) in text.iter().enumerate().skip(body) {
        if b == b',' || b == b'\n' {
            cells.push((start, i));
            start = i + 1;
        }
    }
    let mut group = c.benchmark_group("csv");
    group.sample_size(10);
    group.throughput(Throughput::Elements(cells.len() as u64));
    group.bench_function("load_1e6_rows", |b| {
        b.iter(|| black_box(TimeHistory::load(&path).expect("load")))
    });
    group.bench_function("parse_cells_alone_1e6_rows", |b| {
        b.iter(|| {
            cells.iter().fold(0.0, |sum, &(a, z)| {
                sum + fast_float2::parse::<f64, _>(&text[a..z]).expect("a number")
            })
        })
    });
    group.finish();
}

cpu_clock::main_with_clock!(srs, csv);
