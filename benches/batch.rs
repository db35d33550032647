//! `beco batch` throughput: records per second and MB/s of input for a batch of
//! synthetic Ranger records (default 200, 0.5 s at 4 kHz, `beco.Block` MCAP) with 1
//! and 2 jobs, each the best of 3 full runs (every record processed, outputs
//! written), and the speed-up from 1 to 2.
//!
//! The CPU time per record is printed too: on a machine shared with other work the
//! wall-clock speed-up understates what two idle cores give.
//!
//! `cargo bench --bench batch` (`BECO_BATCH_RECORDS=N` for another count).

use beco::model::{LoadOptions, Model};
use beco::pipeline::batch::{collect_inputs, Batch, BatchOptions, RecordOptions};
use beco::synth::{self, SynthOptions};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn main() {
    let count: u64 = std::env::var("BECO_BATCH_RECORDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let root = std::env::temp_dir().join(format!("beco-bench-batch-{}", std::process::id()));
    let inputs_dir = root.join("in");
    std::fs::create_dir_all(&inputs_dir).unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/ranger_final.toml");
    let model = Model::load(&spec, LoadOptions::default()).unwrap();
    (0..count).into_par_iter().for_each(|seed| {
        let options = SynthOptions {
            flight: format!("bench {seed}"),
            seed,
            duration_s: 0.5,
            onset_s: 0.15,
            ..SynthOptions::default()
        };
        let synthetic = synth::synthesize(&model, &options).unwrap();
        let flight = synth::metadata(&options, &synthetic, "benches/batch.rs");
        let path = inputs_dir.join(format!("r{seed:04}.mcap"));
        synth::write_mcap(&path, &model, &synthetic, &flight, true).unwrap();
    });
    let inputs = collect_inputs(
        std::slice::from_ref(&inputs_dir),
        &RecordOptions::default(),
        None,
    )
    .unwrap()
    .inputs;
    let bytes: u64 = inputs
        .iter()
        .map(|i| std::fs::metadata(&i.path).unwrap().len())
        .sum();
    println!(
        "batch bench: {} records, {:.2} MB of MCAP (0.5 s at 4 kHz each), {} cores",
        inputs.len(),
        bytes as f64 / 1e6,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let mut best = Vec::new();
    for jobs in [1, 2] {
        let batch = std::sync::Arc::new(
            Batch::new(
                &model,
                None,
                BatchOptions {
                    jobs,
                    force: true,
                    ..BatchOptions::default()
                },
            )
            .unwrap(),
        );
        let mut times = Vec::new();
        let mut cpus = Vec::new();
        for run in 0..3 {
            let out: PathBuf = root.join(format!("out-{jobs}-{run}"));
            let start = Instant::now();
            let cpu0 = cpu_s();
            let summary = batch.run(&inputs, &out, None, &|_| {}).unwrap().summary;
            times.push(start.elapsed().as_secs_f64());
            cpus.push(cpu_s() - cpu0);
            assert_eq!(summary.counts.ok, inputs.len());
            let _ = std::fs::remove_dir_all(&out);
        }
        let t = times.iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "  --jobs {jobs}: {:.3} s (best of 3: {}), {:.1} records/s, {:.2} MB/s; CPU {:.2} ms per record",
            t,
            times
                .iter()
                .map(|t| format!("{t:.3}"))
                .collect::<Vec<_>>()
                .join(", "),
            inputs.len() as f64 / t,
            bytes as f64 / 1e6 / t,
            1e3 * cpus.iter().copied().fold(f64::INFINITY, f64::min) / inputs.len() as f64
        );
        best.push(t);
    }
    println!("  speed-up 1 → 2 jobs: {:.2}×", best[0] / best[1]);
    let _ = std::fs::remove_dir_all(&root);
}

/// CPU time of this process (user + system, all threads), s: unlike the wall time it
/// does not depend on what else the machine runs.
fn cpu_s() -> f64 {
    #[cfg(unix)]
    {
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: getrusage fills the struct it is given.
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0 {
            let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
            return t(usage.ru_utime) + t(usage.ru_stime);
        }
    }
    f64::NAN
}
