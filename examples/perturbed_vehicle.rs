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

use beco::flight::{read_record, FlightRecord, ReadOptions};
use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::pipeline::identify::{IdentificationOptions, Identifier};
use beco::pipeline::monte_carlo::{self, MonteCarloOptions};
use beco::pipeline::update::{Updater, Vary};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::{band_limited_step, relative_band_error, relative_dynamic_error};
use beco::synth::{self, SynthOptions};
use beco::update::{Distribution, UpdateOptions};

type Error = Box<dyn std::error::Error>;

/// The band of the dynamic part: from the lowest frequency the shock spectra look at to
/// the recovery's upper edge.
const DYNAMIC_BAND_HZ: (f64, f64) = (5.0, 200.0);

/// A flight's record and its truth: the torque, and its step without the pulsation.
struct Flight {
    record: FlightRecord,
    torque: Vec<f64>,
    ramp: Vec<f64>,
}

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
    let identifier = Identifier::new(&nominal, options.clone(), IdentificationOptions::default())?;
    let updater = Updater::new(&nominal, &Vary::default(), UpdateOptions::default())?;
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
        let identified = flights
            .iter()
            .map(|f| identifier.identify(&f.record))
            .collect::<Result<Vec<_>, _>>()?;
        let update = updater.update_from_flights(identified)?.update;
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
                    .zip(&spread.model_std_in_lb)
                    .filter(|((t, r), m)| (*t - *r).abs() <= 2.0 * m.hypot(spread.noise_std_in_lb))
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

/// One flight of `truth` (`beco synth`'s defaults but the seed and SNR), through an
/// MCAP file and back, with its truth.
fn flight(truth: &Model, seed: u64, snr_db: f64) -> Result<Flight, Error> {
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
    let ramp = synthetic.torque.ramp();
    let ramp = (0..synthetic.truth_torque.len())
        .map(|n| ramp.sample(n as f64 * synthetic.dt_s))
        .collect();
    Ok(Flight {
        record,
        torque: synthetic.truth_torque,
        ramp,
    })
}
