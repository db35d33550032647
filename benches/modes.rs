//! Free-free modal solve: the two shipped models (one-off solve and a reused
//! `ModalPlan`), random trees of 500 to 2000 joints (all modes, dense) and the lowest
//! 13 modes by sparse Lanczos up to 10⁵ joints; `crossover/{tree,dense}/N`, the two
//! paths of a plan side by side near the size where the tree solve takes over.
//!
//! `cargo bench --bench modes` (add `-- tree/solve/2000` etc. to pick one). The random
//! trees' specs are written to `target/bench-specs/` for `benches/peers.py eigen`
//! (LAPACK dsyevd on the same matrices).

#[path = "../tests/it/common.rs"]
mod common;

#[path = "support/cpu_clock.rs"]
mod cpu_clock;

use beco::modal::{self, ModalPlan};
use beco::model::{LoadOptions, Model};
use criterion::{measurement::Measurement, BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::Duration;

fn shipped<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("shipped");
    for name in ["ranger_final.toml", "surveyor_final.toml"] {
        let path = common::spec_path(name);
        let text = std::fs::read_to_string(&path).unwrap();
        let model = Model::load(&path, LoadOptions::default()).unwrap();
        group.bench_function(BenchmarkId::new("solve", model.len()), |b| {
            b.iter(|| modal::solve(black_box(&model)).unwrap())
        });
        let mut plan = ModalPlan::new(&model).unwrap();
        let k: Vec<f64> = model.springs().iter().map(|s| s.k).collect();
        let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
        group.bench_function(BenchmarkId::new("plan_solve", model.len()), |b| {
            b.iter(|| plan.solve(black_box(&k), black_box(&mass)).unwrap().omega2[1])
        });
        group.bench_function(BenchmarkId::new("parse_and_validate", model.len()), |b| {
            b.iter(|| Model::from_spec_str(black_box(&text), name, LoadOptions::default()).unwrap())
        });
    }
    group.finish();
}

/// A random tree of `n` joints (10 % massless), its spec also written for the peers.
fn tree(n: usize) -> Model {
    let text = common::random_tree_spec(n, n as u64, 0.1);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-specs");
    if n <= 5000 && std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(dir.join(format!("tree_{n}.toml")), &text);
    }
    Model::from_spec_str(&text, "tree", LoadOptions::default()).unwrap()
}

fn random_trees<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("tree");
    for n in [100usize, 200, 500, 1000, 2000] {
        let model = tree(n);
        if n >= 1000 {
            group.sample_size(10);
            group.measurement_time(Duration::from_secs(if n >= 2000 { 40 } else { 10 }));
        }
        group.bench_function(BenchmarkId::new("solve", n), |b| {
            b.iter(|| modal::solve(black_box(&model)).unwrap())
        });
    }
    group.finish();
}

/// Where the tree solve starts to win: a reused plan solved on the tree and densely,
/// on the two shipped models and on random trees (all joints with inertia, as theirs)
/// around [`modal::TREE_FROM_JOINTS`].
fn crossover<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("crossover");
    let shipped = ["ranger_final.toml", "surveyor_final.toml"]
        .map(|name| Model::load(common::spec_path(name), LoadOptions::default()).unwrap());
    let random = [30usize, 40, 60, 70, 80, 100, 150].map(|n| {
        let text = common::random_tree_spec(n, n as u64, 0.0);
        Model::from_spec_str(&text, "tree", LoadOptions::default()).unwrap()
    });
    for model in shipped.iter().chain(&random) {
        let k: Vec<f64> = model.springs().iter().map(|s| s.k).collect();
        let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
        for (path, from) in [("tree", 0), ("dense", usize::MAX)] {
            let mut plan = ModalPlan::with_tree_from(model, from).unwrap();
            group.bench_function(BenchmarkId::new(path, model.len()), |b| {
                b.iter(|| plan.solve(black_box(&k), black_box(&mass)).unwrap().omega2[1])
            });
        }
    }
    group.finish();
}

fn lowest_modes<M: Measurement>(c: &mut Criterion<M>) {
    let mut group = c.benchmark_group("lowest13");
    group.sample_size(10);
    for n in [1000usize, 2000, 100_000] {
        let model = tree(n);
        group.bench_function(BenchmarkId::new("lanczos", n), |b| {
            b.iter(|| modal::solve_lowest(black_box(&model), 13).unwrap())
        });
    }
    group.finish();
}

cpu_clock::main_with_clock!(shipped, random_trees, crossover, lowest_modes);
