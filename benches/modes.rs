//! Free-free modal solve: the two shipped models and random trees of growing size.
//!
//! `cargo bench --bench modes` (add `-- tree_5000` etc. to pick one).

#[path = "../tests/it/common.rs"]
mod common;

use beco::modal;
use beco::model::{LoadOptions, Model};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::Duration;

fn shipped(c: &mut Criterion) {
    let mut group = c.benchmark_group("shipped");
    for name in ["ranger_final.toml", "surveyor_final.toml"] {
        let path = common::spec_path(name);
        let text = std::fs::read_to_string(&path).unwrap();
        let model = Model::load(&path, LoadOptions::default()).unwrap();
        group.bench_function(BenchmarkId::new("solve", model.len()), |b| {
            b.iter(|| modal::solve(black_box(&model)).unwrap())
        });
        group.bench_function(BenchmarkId::new("parse_and_validate", model.len()), |b| {
            b.iter(|| Model::from_spec_str(black_box(&text), name, LoadOptions::default()).unwrap())
        });
    }
    group.finish();
}

fn random_trees(c: &mut Criterion) {
    let mut group = c.benchmark_group("tree");
    for n in [100usize, 1000, 5000] {
        let text = common::random_tree_spec(n, n as u64, 0.1);
        let model = Model::from_spec_str(&text, "tree", LoadOptions::default()).unwrap();
        if n >= 1000 {
            group.sample_size(10);
            group.measurement_time(Duration::from_secs(if n >= 5000 { 120 } else { 20 }));
        }
        group.bench_function(BenchmarkId::new("solve", n), |b| {
            b.iter(|| modal::solve(black_box(&model)).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, shipped, random_trees);
criterion_main!(benches);
