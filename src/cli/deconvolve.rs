//! `beco deconvolve RECORD --spec SPEC`: the BECO torque at the gimbal block recovered
//! from a record's joint angular acceleration by regularized FFT deconvolution.

use super::{load_model, Format, UsageError};
use anyhow::{Context, Result};
use beco::flight::{convert, read_record, ReadOptions};
use beco::modal;
use beco::response::{Frf, Output};
use beco::signal::deconvolve::{DeconvolutionPlan, Lambda};
use beco::signal::{fast_len, tukey};
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Flight record (MCAP, CSV; WAV with --channels).
    record: PathBuf,
    /// Model spec with the record's sensors.
    #[arg(long)]
    spec: PathBuf,
    /// Where the torque acts (name or joint id).
    #[arg(long, default_value = "gimbal_block")]
    input: String,
    /// The joint whose angular acceleration the record gives (name or id).
    #[arg(long, default_value = "adapter_accelerometers")]
    output: String,
    /// λ: auto (GCV), gcv, lcurve, discrepancy, wiener, or a value relative to max |H|².
    #[arg(long, default_value = "auto")]
    lambda: String,
    /// Band of the recovered torque, LO:HI Hz.
    #[arg(long, default_value = "0:200")]
    band: String,
    /// Write the torque: .csv (`time_s`, `torque_in_lb`, `torque_std_in_lb`).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    let input = model.resolve_point(&args.input)?;
    let output = model.resolve_point(&args.output)?;
    let lambda = Lambda::parse(&args.lambda).ok_or_else(|| {
        UsageError(format!(
            "--lambda `{}`: auto, gcv, lcurve, discrepancy, wiener or a number",
            args.lambda
        ))
    })?;
    let band = parse_band(&args.band)?;
    let record = read_record(&args.record, &ReadOptions::default())?;
    let joint_id = model.joints[output].id;
    let series = convert::joint_acceleration(&record, &model, joint_id)?;
    let times = &series.times_ns;
    if times.len() < 16 {
        return Err(UsageError(format!(
            "{}: only {} samples",
            args.record.display(),
            times.len()
        ))
        .into());
    }
    let dt_s = (times[times.len() - 1] - times[0]) as f64 / (times.len() - 1) as f64 * 1e-9;
    let measured = prepare(&series.accel_rad_s2, times, record.flight.event_time_ns);
    let modes = modal::solve(&model)?;
    let frf = Frf::new(
        &model,
        &modes,
        input,
        Output::Acceleration(output),
        &model.damping,
    )?;
    // Pad so that the slowest mode's impulse response (1/(ζω)) decays before it wraps.
    let slowest = (modes.rigid_count..modes.len())
        .map(|r| model.damping.zeta(r - modes.rigid_count + 1).max(1e-3) * modes.omega2[r].sqrt())
        .fold(f64::INFINITY, f64::min);
    let decay = ((3.0 * 10f64.ln() / slowest) / dt_s).ceil() as usize;
    let padded = fast_len(measured.len() + decay.min(8 * measured.len()));
    let plan = DeconvolutionPlan::new(padded, dt_s, |f| frf.eval(f), band)?;
    let result = plan.run(&measured, lambda, None)?;
    let peak = result.forcing.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    match args.format {
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "record": args.record.display().to_string(),
                "criterion": result.criterion,
                "lambda_relative": result.lambda_relative,
                "residual_rms_rad_s2": result.residual_rms,
                "noise_rms_rad_s2": result.noise_rms,
                "torque_std_in_lb": result.forcing_std,
                "torque_peak_in_lb": peak,
                "padded_length": padded,
                "band_hz": [band.0, band.1],
            }))?
        ),
        _ => println!(
            "{}: θ̈{joint_id} → torque at joint {}\n  λ = {:.3e} × max|H|² ({}), residual {:.3e} rad/s² RMS, noise {:.3e} rad/s² RMS (estimated above the band)\n  peak torque {:.1} in*lb, 1σ band ±{:.1} in*lb; {} samples padded to {padded}",
            args.record.display(), model.joints[input].id, result.lambda_relative, result.criterion,
            result.residual_rms, result.noise_rms, peak, result.forcing_std, measured.len()
        ),
    }
    if let Some(path) = &args.out {
        let mut text = String::from("time_s,torque_in_lb,torque_std_in_lb\n");
        for (n, torque) in result.forcing.iter().enumerate() {
            text += &format!(
                "{},{torque:?},{:?}\n",
                beco::flight::format_seconds(times[n] - times[0]),
                result.forcing_std
            );
        }
        beco::io::write_bytes(path, text.as_bytes())
            .with_context(|| format!("{}: cannot write", path.display()))?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// Bias removal (the mean before the event, or of the first tenth when the record
/// does not say when BECO was) and a 10 % Tukey taper.
fn prepare(samples: &[f64], times_ns: &[i64], event_ns: Option<i64>) -> Vec<f64> {
    let quiet = match event_ns {
        Some(event) => times_ns.iter().take_while(|&&t| t < event).count().max(1),
        None => (samples.len() / 10).max(1),
    };
    let bias = samples[..quiet].iter().sum::<f64>() / quiet as f64;
    let window = tukey(samples.len(), 0.1);
    samples
        .iter()
        .zip(&window)
        .map(|(v, w)| (v - bias) * w)
        .collect()
}

fn parse_band(text: &str) -> Result<(f64, f64)> {
    let parsed = text.split_once(':').and_then(|(lo, hi)| {
        Some((
            lo.trim().parse::<f64>().ok()?,
            hi.trim().parse::<f64>().ok()?,
        ))
    });
    match parsed {
        Some((lo, hi)) if lo >= 0.0 && hi > lo => Ok((lo, hi)),
        _ => Err(UsageError(format!("--band `{text}`: give LO:HI in Hz, 0 ≤ LO < HI")).into()),
    }
}
