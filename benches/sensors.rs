//! `beco sensors` on the Ranger final model over every joint and spring (93 places):
//! the nominal study (each place, the best pair among 16, the greedy set of 3, the
//! flown pair, and the model floor over 16 vehicles), and the same with
//! `--monte-carlo 200` (every place over 200 vehicles drawn from the spec's
//! `[uncertainty]`).
//!
//! `cargo bench --bench sensors -- --warm-up-time 1 --measurement-time 3`
//! (`BECO_BENCH_CLOCK=cpu`: the process's CPU time, see `support/cpu_clock.rs`)

#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::model::{LoadOptions, Model};
use beco::pipeline::placement::{study, PlacementOptions};
use criterion::{measurement::Measurement, Criterion};
use std::hint::black_box;

fn bench<M: Measurement>(c: &mut Criterion<M>) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/ranger_final.toml");
    let model = Model::load(&path, LoadOptions::default()).expect("the Ranger spec");
    let nominal = PlacementOptions::default();
    let monte_carlo = PlacementOptions {
        monte_carlo: 200,
        ..PlacementOptions::default()
    };
    let mut group = c.benchmark_group("sensors");
    group.sample_size(10);
    group.bench_function("ranger_all_places", |b| {
        b.iter(|| study(black_box(&model), &nominal).expect("a study"))
    });
    group.bench_function("ranger_all_places_monte_carlo_200", |b| {
        b.iter(|| study(black_box(&model), &monte_carlo).expect("a study"))
    });
    group.finish();
}

cpu_clock::main_with_clock!(bench);
