//! `beco synth SPEC --out FILE`: a synthetic BECO flight record (see `beco::synth`).

use super::{load_model, UsageError};
use anyhow::Result;
use beco::synth::{self, SynthOptions};
use beco::units::System;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec with [[sensors]] and a `gimbal_block` point.
    spec: PathBuf,
    /// Output record: .mcap (sensors and truth), .csv (sensors and truth) or .wav (sensors).
    #[arg(long)]
    out: PathBuf,
    /// Name of the flight, e.g. "Ranger VI".
    #[arg(long, default_value = "synthetic")]
    flight: String,
    /// Seed of the torque variation, the noise and the lateral motion.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 4000.0)]
    rate: f64,
    /// Record length, s.
    #[arg(long, default_value_t = 1.5)]
    duration: f64,
    /// Cutoff (BECO) time from the record's start, s.
    #[arg(long, default_value_t = 0.5)]
    onset: f64,
    /// Signal-to-noise ratio of each channel, dB.
    #[arg(long, default_value_t = 30.0)]
    snr_db: f64,
    /// Lateral-bending amplitude on the first sensor of each joint, g.
    #[arg(long, default_value_t = 0.05)]
    lateral_g: f64,
    /// Converter word length, bits (0: none).
    #[arg(long, default_value_t = 12)]
    bits: u32,
    /// Converter full scale of the accelerometer channels, g.
    #[arg(long, default_value_t = 0.25)]
    full_scale: f64,
    /// Converter full scale of the strain-gauge channels, in each gauge's unit
    /// (default: twice the channel's peak, rounded up to 1, 2 or 5 × 10ᵏ).
    #[arg(long)]
    strain_full_scale: Option<f64>,
    /// MCAP message schema: block (beco.Block) or sample (beco.Sample).
    #[arg(long, default_value = "block")]
    schema: String,
}

pub fn run(args: Args) -> Result<()> {
    super::check_outputs(
        &[(args.out.clone(), "--out".into())],
        std::slice::from_ref(&args.spec),
    )?;
    let model = load_model(&args.spec, false)?;
    let block = match args.schema.as_str() {
        "block" => true,
        "sample" => false,
        other => {
            return Err(UsageError(format!("--schema is block or sample, not `{other}`")).into())
        }
    };
    let options = SynthOptions {
        flight: args.flight.clone(),
        seed: args.seed,
        sample_rate_hz: args.rate,
        duration_s: args.duration,
        onset_s: args.onset,
        snr_db: args.snr_db,
        lateral_g: args.lateral_g,
        bits: args.bits,
        full_scale_g: args.full_scale,
        strain_full_scale: args.strain_full_scale,
        block,
        ..SynthOptions::default()
    };
    let synthetic = synth::synthesize(&model, &options).map_err(|e| match e {
        synth::SynthError::Options(m) => anyhow::Error::new(UsageError(m)),
        other => other.into(),
    })?;
    let strain_full_scale = args
        .strain_full_scale
        .map(|v| format!(" --strain-full-scale {v}"))
        .unwrap_or_default();
    let command = format!(
        "beco synth {} --flight \"{}\" --seed {} --rate {} --duration {} --onset {} --snr-db {} --lateral-g {} --bits {} --full-scale {}{strain_full_scale} --schema {} --out FILE",
        args.spec.display(), args.flight, args.seed, args.rate, args.duration, args.onset,
        args.snr_db, args.lateral_g, args.bits, args.full_scale, args.schema
    );
    let extension = args
        .out
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match extension.as_str() {
        "mcap" => {
            let flight = synth::metadata(&options, &synthetic, &command);
            synth::write_mcap(&args.out, &model, &synthetic, &flight, block)?
        }
        "csv" => synth::write_csv(&args.out, &model, &synthetic)?,
        "wav" => synth::write_wav(&args.out, &synthetic)?,
        _ => {
            return Err(
                UsageError(format!("{}: write .mcap, .csv or .wav", args.out.display())).into(),
            )
        }
    }
    let noise: Vec<String> = synthetic
        .channels
        .iter()
        .zip(&synthetic.noise_std)
        .map(|((sensor, _), sigma)| format!("{} {sigma:.2e} {}", sensor.name, sensor.unit_label()))
        .collect();
    let system = model.units().system;
    eprintln!(
        "beco: wrote {} ({} samples per channel at {} Hz; torque {:.0} {}, pulsation {:.1} Hz; noise {})",
        args.out.display(),
        synthetic.times_ns.len(),
        args.rate,
        synthetic.torque.level_in_lb * System::InchPound.torque_factor_to(system),
        system.torque_display(),
        synthetic.torque.pulsation_hz,
        noise.join(", ")
    );
    Ok(())
}
