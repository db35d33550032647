//! Records of a vehicle that is not the model: `specs/test_vehicles/ranger_perturbed.toml`
//! (the Ranger final model with the payload spring −15 %, the adapter spring +8 %, the
//! first engine branch −10 %, damping 2 % instead of 1 %) flies four synthetic flights
//! at 20, 30 and 40 dB. The nominal spec is updated from the four flights' identified
//! modes (`beco update --records`: what the spec's `[uncertainty]` lists, five springs
//! and per-mode damping), and each flight is deconvolved with the nominal spec, with the
//! updated one and with the true one. Then the Monte Carlo of `--monte-carlo`: how
//! often the reported ±2σ band (model and noise parts combined) covers the true torque.
//!
//! `cargo run --release --example perturbed_vehicle [SAMPLES [TRUE_SPEC]]` (Monte Carlo
//! samples per flight, 200 by default; the vehicle that flies, the perturbed Ranger by
//! default: any spec of the Ranger's structure with other springs or damping).
//!
//! With each flight's model check (`deconvolve`'s): how many of the four flights warn
//! with the nominal model, and with the updated one.
//!
//! A second table: the modes the update used, identified and pooled over the four
//! flights, against the true vehicle's (the nearest in frequency): the pooled value and
//! the worst single flight, marked ✗ beyond the 0.5 % in frequency and 20 % in
//! damping.
//!
//! Two torque errors, each the mean over the four flights: the relative L2 error over
//! the record against the true torque limited to the recovery's band
//! (`beco::signal::relative_band_error`), which the torque's step dominates, and that
//! of its dynamic part in 5–200 Hz, the part that drives the shock spectra
//! (`beco::signal::relative_dynamic_error`: the step taken out as the ramp between its
//! end values).

#[path = "support/perturbed.rs"]
mod perturbed;

use beco::modal::{self, Modes};
use beco::model::{LoadOptions, Model};
use beco::pipeline::identify::{IdentificationOptions, ModelChecker};
use beco::pipeline::monte_carlo::{self, MonteCarloOptions};
use beco::pipeline::update::FlightUpdate;
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::{band_limited_step, relative_band_error, relative_dynamic_error};
use beco::update::Distribution;
use perturbed::{flight, updated, Error, Flight, DYNAMIC_BAND_HZ};

fn main() -> Result<(), Error> {
    let samples: usize = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 200,
    };
    let root = env!("CARGO_MANIFEST_DIR");
    let truth_path = std::env::args()
        .nth(2)
        .unwrap_or_else(|| format!("{root}/specs/test_vehicles/ranger_perturbed.toml"));
    let nominal = Model::load(
        format!("{root}/specs/ranger_final.toml"),
        LoadOptions::default(),
    )?;
    let truth = Model::load(&truth_path, LoadOptions::default())?;
    let truth_modes = modal::solve(&truth)?;
    let band = RecoveryOptions::default().band_hz;
    println!(
        "Torque error, mean over 4 flights: relative L2 in {}–{} Hz over the record, and of the dynamic part in {}–{} Hz:\n",
        band.0, band.1, DYNAMIC_BAND_HZ.0, DYNAMIC_BAND_HZ.1
    );
    println!("| SNR (dB) | nominal model | updated model | true model | dynamic: nominal | updated | true | ±2σ covers the truth: nominal + prior MC | updated + posterior MC | flights warned: nominal | updated |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut identified = Vec::new();
    for snr_db in [20.0, 30.0, 40.0] {
        let flights = (1..=4u64)
            .map(|seed| flight(&truth, seed, snr_db))
            .collect::<Result<Vec<_>, _>>()?;
        let update = updated(&nominal, &flights)?;
        identified.extend(identification_rows(snr_db, &update, &truth, &truth_modes));
        println!(
            "{}",
            torque_row(snr_db, &flights, &nominal, &update, &truth, samples)?
        );
    }
    println!("\n({samples} Monte Carlo samples per flight; the band is the recovered torque ± 2√(σ_model² + σ_noise²) at each sample.)");
    println!("\nThe modes the update used, pooled over the 4 flights (± σ), against the true vehicle's; worst: the single flight farthest from the truth; ✗ beyond 0.5 % in frequency or 20 % in damping:\n");
    println!("| SNR (dB) | mode | true Hz, ζ | pooled Hz (Δ) | worst flight Δf | pooled ζ (Δ) | worst flight Δζ | flights |");
    println!("|---|---|---|---|---|---|---|---|");
    for row in identified {
        println!("{row}");
    }
    Ok(())
}

/// The torque table's row at `snr_db`: each flight recovered with the nominal, the
/// updated and the true model, the Monte Carlo's coverage of the truth, and the flights
/// whose model check warns.
fn torque_row(
    snr_db: f64,
    flights: &[Flight],
    nominal: &Model,
    update: &FlightUpdate,
    truth: &Model,
    samples: usize,
) -> Result<String, Error> {
    let options = RecoveryOptions::default();
    let band = options.band_hz;
    let elastic = {
        let modes = modal::solve(nominal)?;
        modes.len() - modes.rigid_count
    };
    let prior = Distribution::of_spec(nominal, elastic).ok_or("the spec states no uncertainty")?;
    let posterior = update.update.posterior(nominal);
    let models = [nominal, &update.update.model, truth];
    let recoverers = models
        .map(|m| Recoverer::new(m, options.clone()))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    let checkers = [nominal, &update.update.model]
        .map(|m| ModelChecker::new(m, &options.input, IdentificationOptions::default()))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    let count = flights.len() as f64;
    let mut errors = [0.0; 3];
    let mut dynamic = [0.0; 3];
    let mut coverage = [0.0; 2];
    let mut warned = [0; 2];
    for (seed, f) in (1..).zip(flights) {
        let mut recoveries = Vec::new();
        for (k, r) in recoverers.iter().enumerate() {
            let recovery = r.recover(&f.record)?;
            let (torque, dt_s) = (&recovery.torque, recovery.dt_s);
            errors[k] += relative_band_error(torque, &f.torque, band, dt_s) / count;
            dynamic[k] +=
                relative_dynamic_error(torque, &f.torque, &f.ramp, DYNAMIC_BAND_HZ, dt_s) / count;
            recoveries.push(recovery);
        }
        let reference = band_limited_step(&f.torque, band, recoveries[0].dt_s);
        for (k, distribution) in [(0, &prior), (1, &posterior)] {
            let recovery = &recoveries[k];
            let quiet = checkers[k]
                .check_summary(&f.record, recovery)
                .is_ok_and(|check| check.warnings.is_empty());
            warned[k] += usize::from(!quiet);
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
            coverage[k] += inside as f64 / reference.len() as f64 / count;
        }
    }
    Ok(format!(
        "| {snr_db} | {:.3} | {:.3} | {:.3} | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {} of {} | {} of {} |",
        errors[0],
        errors[1],
        errors[2],
        100.0 * dynamic[0],
        100.0 * dynamic[1],
        100.0 * dynamic[2],
        100.0 * coverage[0],
        100.0 * coverage[1],
        warned[0],
        flights.len(),
        warned[1],
        flights.len()
    ))
}

/// The identification table's rows at `snr_db`: each model mode the update pooled,
/// against the true vehicle's mode nearest in frequency.
fn identification_rows(
    snr_db: f64,
    update: &FlightUpdate,
    truth: &Model,
    truth_modes: &Modes,
) -> Vec<String> {
    let true_modes: Vec<(f64, f64)> = (truth_modes.rigid_count..truth_modes.len())
        .map(|r| {
            let elastic_index = r - truth_modes.rigid_count + 1;
            (
                truth_modes.frequency_hz[r],
                truth.damping().zeta(elastic_index),
            )
        })
        .collect();
    let percent = |value: f64, truth: f64| 100.0 * (value / truth - 1.0);
    let worst = |values: Vec<f64>| {
        values
            .into_iter()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(f64::NAN)
    };
    let mark = |delta_pct: f64, bar_pct: f64| {
        if delta_pct.abs() > bar_pct {
            " ✗"
        } else {
            ""
        }
    };
    update
        .pooled
        .iter()
        .filter_map(|pooled| {
            let index = pooled.elastic_index?;
            let f = pooled.frequency.value;
            let &(f_true, zeta_true) = true_modes
                .iter()
                .min_by(|a, b| (a.0 - f).abs().total_cmp(&(b.0 - f).abs()))?;
            let modes: Vec<_> = pooled
                .records
                .iter()
                .map(|&(r, m)| &update.flights[r].identification.modes[m])
                .collect();
            let worst_f = worst(modes.iter().map(|m| percent(m.frequency_hz, f_true)).collect());
            let worst_z = worst(modes.iter().map(|m| percent(m.damping_ratio, zeta_true)).collect());
            let (df, dz) = (percent(f, f_true), percent(pooled.damping.value, zeta_true));
            Some(format!(
                "| {snr_db} | {index} | {f_true:.3}, {zeta_true} | {f:.3} ± {:.3} ({df:+.2} %{}) | {worst_f:+.2} %{} | {:.4} ± {:.4} ({dz:+.0} %{}) | {worst_z:+.0} %{} | {} |",
                pooled.frequency.std,
                mark(df, 0.5),
                mark(worst_f, 0.5),
                pooled.damping.value,
                pooled.damping.std,
                mark(dz, 20.0),
                mark(worst_z, 20.0),
                modes.len()
            ))
        })
        .collect()
}
