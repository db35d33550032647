//! Records of a vehicle that is not the model: `specs/test_vehicles/ranger_perturbed.toml`
//! (the Ranger final model with the payload spring −15 %, the adapter spring +8 %, the
//! first engine branch −10 %, damping 2 % instead of 1 %) flies four synthetic flights
//! at 20, 30 and 40 dB. The nominal spec is updated from the four flights' identified
//! modes (`beco update --records`: what the spec's `[uncertainty]` lists, five springs
//! and per-mode damping), and each flight is deconvolved with the nominal spec, with the
//! updated one and with the true one. Then the Monte Carlo of `--monte-carlo`: how
//! often the reported ±2σ band (model and noise parts combined) covers the true torque.
//!
//! `cargo run --release --example perturbed_vehicle [SAMPLES]` (Monte Carlo samples per
//! flight, 200 by default).
//!
//! Two torque errors, each the mean over the four flights: the relative L2 error over
//! the record against the true torque limited to the recovery's band
//! (`beco::signal::relative_band_error`), which the torque's step dominates, and that
//! of its dynamic part in 5–200 Hz, the part that drives the shock spectra
//! (`beco::signal::relative_dynamic_error`: the step taken out as the ramp between its
//! end values).

#[path = "support/perturbed.rs"]
mod perturbed;

use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::pipeline::monte_carlo::{self, MonteCarloOptions};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::{band_limited_step, relative_band_error, relative_dynamic_error};
use beco::update::Distribution;
use perturbed::{flight, updated, Error, DYNAMIC_BAND_HZ};

fn main() -> Result<(), Error> {
    let samples: usize = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 200,
    };
    let root = env!("CARGO_MANIFEST_DIR");
    let load = |p: &str| Model::load(format!("{root}/{p}"), LoadOptions::default());
    let nominal = load("specs/ranger_final.toml")?;
    let truth = load("specs/test_vehicles/ranger_perturbed.toml")?;
    let elastic = {
        let modes = modal::solve(&nominal)?;
        modes.len() - modes.rigid_count
    };
    let prior = Distribution::of_spec(&nominal, elastic).ok_or("the spec states no uncertainty")?;
    let options = RecoveryOptions::default();
    let band = options.band_hz;
    println!(
        "Torque error, mean over 4 flights: relative L2 in {}–{} Hz over the record, and of the dynamic part in {}–{} Hz:\n",
        band.0, band.1, DYNAMIC_BAND_HZ.0, DYNAMIC_BAND_HZ.1
    );
    println!("| SNR (dB) | nominal model | updated model | true model | dynamic: nominal | updated | true | ±2σ covers the truth: nominal + prior MC | updated + posterior MC |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for snr_db in [20.0, 30.0, 40.0] {
        let flights = (1..=4u64)
            .map(|seed| flight(&truth, seed, snr_db))
            .collect::<Result<Vec<_>, _>>()?;
        let update = updated(&nominal, &flights)?;
        let posterior = update.posterior(&nominal);
        let recoverers = [&nominal, &update.model, &truth]
            .map(|m| Recoverer::new(m, options.clone()))
            .into_iter()
            .collect::<Result<Vec<_>, _>>()?;
        let mut errors = [0.0; 3];
        let mut dynamic = [0.0; 3];
        let mut coverage = [0.0; 2];
        for (seed, f) in (1..=4u64).zip(&flights) {
            let mut recoveries = Vec::new();
            for (k, r) in recoverers.iter().enumerate() {
                let recovery = r.recover(&f.record)?;
                let (torque, dt_s) = (&recovery.torque, recovery.dt_s);
                errors[k] += relative_band_error(torque, &f.torque, band, dt_s) / 4.0;
                dynamic[k] +=
                    relative_dynamic_error(torque, &f.torque, &f.ramp, DYNAMIC_BAND_HZ, dt_s) / 4.0;
                recoveries.push(recovery);
            }
            let reference = band_limited_step(&f.torque, band, recoveries[0].dt_s);
            for (k, distribution) in [(0, &prior), (1, &posterior)] {
                let recovery = &recoveries[k];
                let spread = monte_carlo::torque_spread(
                    &recoverers[k],
                    distribution,
                    &f.record,
                    recovery,
                    MonteCarloOptions { samples, seed },
                    &|_, _| {},
                );
                let inside = recovery
                    .torque
                    .iter()
                    .zip(&reference)
                    .zip(&spread.model_std)
                    .filter(|((t, r), m)| (*t - *r).abs() <= 2.0 * m.hypot(spread.noise_std))
                    .count();
                coverage[k] += inside as f64 / reference.len() as f64 / 4.0;
            }
        }
        println!(
            "| {snr_db} | {:.3} | {:.3} | {:.3} | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {:.0} % |",
            errors[0],
            errors[1],
            errors[2],
            100.0 * dynamic[0],
            100.0 * dynamic[1],
            100.0 * dynamic[2],
            100.0 * coverage[0],
            100.0 * coverage[1]
        );
    }
    println!("\n({samples} Monte Carlo samples per flight; the band is the recovered torque ± 2√(σ_model² + σ_noise²) at each sample.)");
    Ok(())
}
