//! Modal transient throughput: 70 modes × 10⁶ time steps, 10 outputs recovered.
//! Reported as elements = mode-steps per second (target ≥ 10⁸ on one core).

use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::response::{BecoTorque, Output, Shape, TransientPlan, Truncation};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::fmt::Write as _;
use std::hint::black_box;

const JOINTS: usize = 70;
const STEPS: usize = 1_000_000;
const OUTPUTS: usize = 10;
const DT_S: f64 = 1e-4;

/// A 70-joint chain of Ranger-like inertias and stiffnesses (70 modes, one rigid).
fn chain_model() -> Model {
    let mut spec = String::from("name = \"bench chain\"\njoints = [\n");
    for j in 1..=JOINTS {
        let inertia = 1.0e5 * (1.0 + 0.5 * ((j * 7) % 11) as f64 / 11.0);
        let _ = writeln!(
            spec,
            "  {{ id = {j}, station = {}.0, inertia = {inertia} }},",
            10 * j
        );
    }
    spec.push_str("]\nsprings = [\n");
    for j in 1..JOINTS {
        let k = 1.0e9 * (1.0 + ((j * 5) % 7) as f64 / 7.0);
        let _ = writeln!(spec, "  {{ between = [{j}, {}], k = {k} }},", j + 1);
    }
    spec.push_str("]\n[damping]\ndefault_zeta = 0.01\n");
    Model::from_spec_str(&spec, "bench chain", LoadOptions::default()).expect("valid chain")
}

fn transient(c: &mut Criterion) {
    let model = chain_model();
    let modes = modal::solve(&model).expect("modes");
    assert_eq!(modes.len(), JOINTS);
    let outputs: Vec<Output> = (0..OUTPUTS)
        .map(|o| Output::Acceleration(o * JOINTS / OUTPUTS))
        .collect();
    let plan = TransientPlan::new(
        &model,
        &modes,
        model.damping(),
        DT_S,
        &[JOINTS - 1],
        &outputs,
        Truncation::none(),
    )
    .expect("plan");
    let torque = Shape::Beco(BecoTorque::default())
        .samples(DT_S, (STEPS - 1) as f64 * DT_S)
        .expect("samples");
    assert_eq!(torque.len(), STEPS);
    let mut group = c.benchmark_group("transient");
    group.sample_size(10);
    group.throughput(Throughput::Elements((JOINTS * STEPS) as u64));
    group.bench_function("70_modes_1e6_steps_10_outputs", |b| {
        b.iter(|| black_box(plan.run(&[black_box(&torque)]).expect("run")))
    });
    group.finish();
}

criterion_group!(benches, transient);
criterion_main!(benches);
