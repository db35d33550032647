//! The relative L2 error of the recovered BECO torque in the band, through the shipped
//! pipeline (`beco::pipeline::Recoverer`, what `beco deconvolve` runs):
//! `cargo run --release --example deconvolution_snr`.
//!
//! 1. Synthetic Ranger VI records (`beco::synth`, seed 6) at SNR 20, 30 and 40 dB,
//!    written as MCAP and read back.
//! 2. The four shipped records `flight_data/ranger_{vi,vii,viii,ix}.mcap` (30 dB), each
//!    against its own truth (`/truth/torque`), with each end treatment: the 10 % taper
//!    of earlier versions, the final level, and the fitted free decay (the default).
//!
//! The error is over the whole record, against the true torque restricted to the same
//! band (`beco::signal::relative_band_error`: the truth is a step, so it is
//! band-limited after extending it by its final value).

use beco::flight::{read_record, FlightRecord, ReadOptions};
use beco::model::{LoadOptions, Model};
use beco::pipeline::recover::{EndTreatment, Outputs, Preprocessing};
use beco::pipeline::{Recoverer, RecoveryOptions};
use beco::signal::relative_band_error;
use beco::synth::{self, SynthOptions};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = env!("CARGO_MANIFEST_DIR");
    let model = Model::load(
        format!("{root}/specs/ranger_final.toml"),
        LoadOptions::default(),
    )?;
    let options = RecoveryOptions::default();
    let band = options.band_hz;
    let recoverer = Recoverer::new(&model, options)?;
    println!("Synthetic Ranger VI (seed 6), through Recoverer (GCV λ):\n");
    println!(
        "| SNR (dB) | λ / max|H|² (GCV) | relative L2 error in {}–{} Hz |",
        band.0, band.1
    );
    println!("|---|---|---|");
    for snr_db in [20.0, 30.0, 40.0] {
        let options = SynthOptions {
            flight: "Ranger VI".into(),
            seed: 6,
            snr_db,
            ..SynthOptions::default()
        };
        let synthetic = synth::synthesize(&model, &options)?;
        let path =
            std::env::temp_dir().join(format!("beco-snr-{}-{snr_db}.mcap", std::process::id()));
        let flight = synth::metadata(&options, &synthetic, "examples/deconvolution_snr");
        synth::write_mcap(&path, &model, &synthetic, &flight, true)?;
        let record = read_record(&path, &ReadOptions::default())?;
        let _ = std::fs::remove_file(&path);
        let (error, lambda) = record_error(&recoverer, &record, band)?;
        println!("| {snr_db} | {lambda:.2e} | {error:.3} |");
    }
    println!("\nShipped records (30 dB), through Recoverer (GCV λ), by end treatment:\n");
    println!("| record | taper (before) | level | free decay (default) | onset used (source; detected) |");
    println!("|---|---|---|---|---|");
    let treatments = [
        EndTreatment::Taper,
        EndTreatment::Level,
        EndTreatment::FreeDecay,
    ];
    let recoverers = treatments
        .iter()
        .map(|&end| {
            Ok(
                Recoverer::new(&model, RecoveryOptions::default())?.with_preprocessing(
                    Preprocessing {
                        end,
                        ..Preprocessing::default()
                    },
                ),
            )
        })
        .collect::<Result<Vec<_>, beco::pipeline::PipelineError>>()?;
    for name in ["ranger_vi", "ranger_vii", "ranger_viii", "ranger_ix"] {
        let path = format!("{root}/flight_data/{name}.mcap");
        let record = read_record(Path::new(&path), &ReadOptions::default())?;
        let mut row = format!("| {name} |");
        for recoverer in &recoverers {
            let (error, _) = record_error(recoverer, &record, band)?;
            row += &format!(" {error:.3} |");
        }
        println!("{row} {} |", onset(&recoverers[2], &record));
    }
    println!("\nShipped records, channels 12 and 11 deconvolved separately (least squares, `--per-channel`):\n");
    println!("| record | combined θ̈43 | per channel | output weights |");
    println!("|---|---|---|---|");
    let per_channel =
        Recoverer::new(&model, RecoveryOptions::default())?.with_outputs(Outputs::PerChannel)?;
    for name in ["ranger_vi", "ranger_vii", "ranger_viii", "ranger_ix"] {
        let path = format!("{root}/flight_data/{name}.mcap");
        let record = read_record(Path::new(&path), &ReadOptions::default())?;
        let (joint, _) = record_error(&recoverers[2], &record, band)?;
        let (separate, _) = record_error(&per_channel, &record, band)?;
        let weights = per_channel.recover(&record)?.deconvolution.output_weights;
        println!("| {name} | {joint:.3} | {separate:.3} | {weights:.3?} |");
    }
    Ok(())
}

/// Relative in-band L2 error of the recovered torque against the record's truth, and λ.
fn record_error(
    recoverer: &Recoverer,
    record: &FlightRecord,
    band: (f64, f64),
) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    let recovery = recoverer.recover(record)?;
    let truth = &record
        .channel("/truth/torque")
        .ok_or("the record has no /truth/torque")?
        .values;
    let error = relative_band_error(&recovery.torque, truth, band, recovery.dt_s);
    Ok((error, recovery.deconvolution.lambda_relative))
}

fn onset(recoverer: &Recoverer, record: &FlightRecord) -> String {
    match recoverer.recover(record) {
        Ok(r) => format!(
            "{:.4} s ({}{})",
            (r.onset_ns - r.times_ns[0]) as f64 * 1e-9,
            r.onset_source.name(),
            match r.detected_onset_ns {
                Some(d) => format!(", detected {:.4} s", (d - r.times_ns[0]) as f64 * 1e-9),
                None => String::new(),
            }
        ),
        Err(e) => e.to_string(),
    }
}
