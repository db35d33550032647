//! The relative L2 error of the recovered BECO torque in the band, for synthetic Ranger
//! VI records at SNR 20, 30 and 40 dB: `cargo run --release --example deconvolution_snr`.
//!
//! Each record is made by `beco::synth` (seed 6), written as MCAP and read back,
//! converted to θ̈43 by the spec's sensors, and deconvolved on the model FRF from the gimbal block (GCV λ); the error is
//! against the true torque restricted to the same band, over the whole record.

use beco::flight::{convert, read_record, ReadOptions};
use beco::modal;
use beco::model::{LoadOptions, Model};
use beco::response::{Frf, Output};
use beco::signal::deconvolve::{DeconvolutionPlan, Lambda};
use beco::signal::{fast_len, RealFft};
use beco::synth::{self, SynthOptions};

const BAND_HZ: (f64, f64) = (0.0, 200.0);

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml");
    let model = Model::load(spec, LoadOptions::default())?;
    let modes = modal::solve(&model)?;
    let (gimbal, adapter) = (
        model.resolve_point("gimbal_block")?,
        model.resolve_point("adapter_accelerometers")?,
    );
    let frf = Frf::new(
        &model,
        &modes,
        gimbal,
        Output::Acceleration(adapter),
        &model.damping,
    )?;
    println!("| SNR (dB) | λ / max|H|² (GCV) | relative L2 error in 0–200 Hz |");
    println!("|---|---|---|");
    for snr_db in [20.0, 30.0, 40.0] {
        let options = SynthOptions {
            flight: "Ranger VI".into(),
            seed: 6,
            snr_db,
            ..SynthOptions::default()
        };
        let synthetic = synth::synthesize(&model, &options)?;
        let path = std::env::temp_dir().join(format!("beco-snr-{snr_db}.mcap"));
        let flight = synth::metadata(&options, &synthetic, "examples/deconvolution_snr");
        synth::write_mcap(&path, &model, &synthetic, &flight, true)?;
        let record = read_record(&path, &ReadOptions::default())?;
        let theta = convert::joint_acceleration(&record, &model, 43)?;
        let padded = fast_len(8 * theta.accel_rad_s2.len());
        let plan = DeconvolutionPlan::new(padded, synthetic.dt_s, |f| frf.eval(f), BAND_HZ)?;
        let result = plan.run(&theta.accel_rad_s2, Lambda::Gcv, None)?;
        let truth = band_limited(&synthetic.truth_torque, padded, synthetic.dt_s);
        let error: f64 = result
            .forcing
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        let norm: f64 = truth.iter().map(|b| b * b).sum();
        println!(
            "| {snr_db} | {:.2e} | {:.3} |",
            result.lambda_relative,
            (error / norm).sqrt()
        );
    }
    Ok(())
}

/// `x` with its content above the band removed (on the padded grid).
fn band_limited(x: &[f64], padded: usize, dt_s: f64) -> Vec<f64> {
    let fft = RealFft::new(padded);
    let mut spectrum = fft.forward(x);
    for (bin, f) in spectrum.iter_mut().zip(fft.frequencies_hz(dt_s)) {
        if f > BAND_HZ.1 {
            *bin = Default::default();
        }
    }
    let mut y = fft.inverse(&spectrum);
    y.truncate(x.len());
    y
}
