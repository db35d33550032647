//! The flights of the perturbed vehicle the examples share: `beco synth`'s records of
//! `specs/test_vehicles/ranger_perturbed.toml` (its defaults but the seed, the flight's
//! name and the SNR, as the README's `beco synth ... --flight "perturbed N" --seed N`
//! makes them), through an MCAP file and back, with their truth.

use beco::flight::{read_record, FlightRecord, ReadOptions};
use beco::model::Model;
use beco::pipeline::update::{FlightUpdate, Updater, Vary};
use beco::pipeline::RecoveryOptions;
use beco::synth::{self, SynthOptions};
use beco::update::UpdateOptions;
use std::path::PathBuf;

pub type Error = Box<dyn std::error::Error>;

/// The band of the dynamic part: from the lowest frequency the shock spectra look at to
/// the recovery's upper edge.
pub const DYNAMIC_BAND_HZ: (f64, f64) = (5.0, 200.0);

/// A flight's record and its truth: the torque, and its step without the pulsation.
pub struct Flight {
    pub record: FlightRecord,
    pub torque: Vec<f64>,
    pub ramp: Vec<f64>,
}

/// Flight `seed` of `truth` at `snr_db`, named "perturbed SEED".
pub fn flight(truth: &Model, seed: u64, snr_db: f64) -> Result<Flight, Error> {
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
    let metadata = synth::metadata(&options, &synthetic, "examples/support/perturbed.rs");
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

/// `nominal` updated from the modes identified in `flights` (as `beco update --records`
/// does: what the spec's `[uncertainty]` lists, in two passes), with the flights'
/// identifications and the modes the update pooled.
pub fn updated(nominal: &Model, flights: &[Flight]) -> Result<FlightUpdate, Error> {
    let records: Vec<_> = flights
        .iter()
        .map(|f| {
            let name = f.record.flight.flight.as_deref().unwrap_or("a flight");
            (PathBuf::from(name), f.record.clone())
        })
        .collect();
    let updater = Updater::new(nominal, &Vary::default(), UpdateOptions::default())?;
    Ok(updater.update_from_records(&records, RecoveryOptions::default())?)
}
