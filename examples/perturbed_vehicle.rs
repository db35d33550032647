//! Records of a vehicle that is not the model: `specs/test_vehicles/ranger_perturbed.toml`
//! (the Ranger final model with the payload spring −15 %, the adapter spring +8 %, the
//! first engine branch −10 %, damping 2 % instead of 1 %) flies four synthetic flights
//! at 20, 30 and 40 dB; each is deconvolved with the nominal spec, with the spec
//! updated from the vehicle's measured modes (`beco update --modes
//! docs/examples/perturbed_modes.csv`, as the README shows), and with the true spec.
//! Then the Monte Carlo of `--monte-carlo`: how often the reported ±2σ band (model and
//! noise parts combined) covers the true torque.
//!
//! `cargo run --release --example perturbed_vehicle [SAMPLES]` (Monte Carlo samples per
//! flight, 200 by default).
//!
//! The torque error is the relative L2 error over the record against the true torque
//! limited to the recovery's band (`beco::signal::relative_band_error`), the
//! mean over the four flights.

use beco::flight::{read_record, FlightRecord, ReadOptions};
use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::pipeline::monte_carlo::{self, MonteCarloOptions};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::{band_limited_step, relative_band_error};
use beco::synth::{self, SynthOptions};
use beco::update::{self, measured, Distribution, Parameter, Prior, UpdateOptions};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let samples: usize = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 200,
    };
    let root = env!("CARGO_MANIFEST_DIR");
    let load = |p: &str| Model::load(format!("{root}/{p}"), LoadOptions::default());
    let nominal = load("specs/ranger_final.toml")?;
    let truth = load("specs/test_vehicles/ranger_perturbed.toml")?;
    let (updated, posterior) = updated(&nominal, root)?;
    let elastic = {
        let modes = modal::solve(&nominal)?;
        modes.len() - modes.rigid_count
    };
    let prior = Distribution::of_spec(&nominal, elastic).ok_or("the spec states no uncertainty")?;
    let options = RecoveryOptions::default();
    let band = options.band_hz;
    let recoverers = [&nominal, &updated, &truth]
        .map(|m| Recoverer::new(m, options.clone()))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    println!(
        "Torque error, relative L2 in {}–{} Hz, mean over 4 flights:\n",
        band.0, band.1
    );
    println!("| SNR (dB) | nominal model | updated model | true model | ±2σ covers the truth: nominal + prior MC | updated + posterior MC |");
    println!("|---|---|---|---|---|---|");
    for snr_db in [20.0, 30.0, 40.0] {
        let mut errors = [0.0; 3];
        let mut coverage = [0.0; 2];
        for seed in 1..=4u64 {
            let (record, true_torque) = flight(&truth, seed, snr_db)?;
            let mut torques = Vec::new();
            for (k, r) in recoverers.iter().enumerate() {
                let recovery = r.recover(&record)?;
                errors[k] +=
                    relative_band_error(&recovery.torque, &true_torque, band, recovery.dt_s) / 4.0;
                let reference = band_limited_step(&true_torque, band, recovery.dt_s);
                torques.push((recovery, reference));
            }
            for (k, distribution) in [(0, &prior), (1, &posterior)] {
                let (recovery, reference) = &torques[k];
                let spread = monte_carlo::torque_spread(
                    &recoverers[k],
                    distribution,
                    &record,
                    recovery,
                    MonteCarloOptions { samples, seed },
                    &|_, _| {},
                );
                let inside = recovery
                    .torque
                    .iter()
                    .zip(reference)
                    .zip(&spread.model_std_in_lb)
                    .filter(|((t, r), m)| (*t - *r).abs() <= 2.0 * m.hypot(spread.noise_std_in_lb))
                    .count();
                coverage[k] += inside as f64 / reference.len() as f64 / 4.0;
            }
        }
        println!(
            "| {snr_db} | {:.3} | {:.3} | {:.3} | {:.0} % | {:.0} % |",
            errors[0],
            errors[1],
            errors[2],
            100.0 * coverage[0],
            100.0 * coverage[1]
        );
    }
    println!("\n({samples} Monte Carlo samples per flight; the band is the recovered torque ± 2√(σ_model² + σ_noise²) at each sample.)");
    Ok(())
}

/// The nominal spec updated from `docs/examples/perturbed_modes.csv` (payload, adapter
/// and first engine springs and a uniform damping factor, the spec's priors), and its
/// posterior.
fn updated(nominal: &Model, root: &str) -> Result<(Model, Distribution), Error> {
    let text = std::fs::read_to_string(format!("{root}/docs/examples/perturbed_modes.csv"))?;
    let modes = modal::solve(nominal)?;
    let (targets, _) = measured::pair(
        &measured::read_csv(&text, "perturbed_modes.csv")?,
        &modes,
        15.0,
    );
    let spring = |a: u32, b: u32| -> Result<Parameter, Error> {
        let index = |j: u32| nominal.joint_index(j).ok_or("no such joint");
        let (a, b) = (index(a)?, index(b)?);
        let s = nominal
            .springs()
            .iter()
            .position(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
            .ok_or("no such spring")?;
        Ok(Parameter::Stiffness(s))
    };
    let priors = [
        spring(44, 45)?,
        spring(43, 44)?,
        spring(41, 46)?,
        Parameter::DampingUniform,
    ]
    .into_iter()
    .map(|p| Prior::from_spec(nominal, p).ok_or("no prior in the spec"))
    .collect::<Result<Vec<_>, _>>()?;
    let result = update::update(nominal, &priors, &targets, &UpdateOptions::default())?;
    let posterior = result.posterior(nominal);
    Ok((result.model, posterior))
}

/// One flight of `truth` (`beco synth`'s defaults but the seed and SNR), through an
/// MCAP file and back, and its true torque.
fn flight(truth: &Model, seed: u64, snr_db: f64) -> Result<(FlightRecord, Vec<f64>), Error> {
    let options = SynthOptions {
        flight: format!("perturbed {seed}"),
        seed,
        snr_db,
        ..SynthOptions::default()
    };
    let synthetic = synth::synthesize(truth, &options)?;
    let path = std::env::temp_dir().join(format!(
        "beco-perturbed-{}-{seed}-{snr_db}.mcap",
        std::process::id()
    ));
    let metadata = synth::metadata(&options, &synthetic, "examples/perturbed_vehicle");
    synth::write_mcap(&path, truth, &synthetic, &metadata, true)?;
    let record = read_record(&path, &ReadOptions::default())?;
    let _ = std::fs::remove_file(&path);
    Ok((record, synthetic.truth_torque))
}
