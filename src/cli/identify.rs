//! `beco identify RECORD... --spec SPEC`: the modes each record's free response shows
//! (frequency, damping ratio and amplitude, each with its standard deviation), paired
//! with the model's, per record and pooled over the records.

use super::deconvolve::{extension, per_record, record_names, stem};
use super::{load_model, parse_band, Format, UsageError};
use anyhow::{Context, Result};
use beco::flight::{read_record, ReadOptions};
use beco::modal::pairing::PooledMode;
use beco::pipeline::identify::{
    self, ComparisonStatus, FlightIdentification, IdentificationOptions, Identifier,
    IdentifyOutputs, Window, WindowSource,
};
use beco::pipeline::RecoveryOptions;
use beco::signal::identify::IdentifyOptions;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Flight records (MCAP, CSV, WAV, universal files), all of one vehicle.
    #[arg(required = true)]
    records: Vec<PathBuf>,
    /// Model spec with the records' sensors: the modes to pair with, the channel
    /// conversion, and the deconvolution that finds the end of the forcing.
    #[arg(long)]
    spec: PathBuf,
    /// The free-response window, START:END in s from each record's first sample
    /// (default: from the settling of the recovered torque to the record's end).
    #[arg(long)]
    window: Option<String>,
    /// Modes are reported in LO:HI Hz (the upper edge sets the decimation).
    #[arg(long, default_value = "0:200")]
    band: String,
    /// Identify each sensor alone (through its own gain) instead of the joint's
    /// angular acceleration from all of them.
    #[arg(long)]
    per_channel: bool,
    /// Largest model order of the realization (two states per mode).
    #[arg(long, default_value_t = 80)]
    max_order: usize,
    /// Smallest significance (amplitude over its σ) of a reported mode.
    #[arg(long, default_value_t = 5.0)]
    min_significance: f64,
    /// Where the torque acts (name or joint id), for the window and the model's
    /// predicted amplitudes.
    #[arg(long, default_value = "gimbal_block")]
    input: String,
    /// Plot the stabilization diagram and the identified against the model's modes
    /// (.svg or .png); with several records, the record's name is added.
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    reading: super::RecordArgs,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    let options = options(&args)?;
    if let Some(plot) = &args.plot {
        let ext = extension(plot);
        if ext != "svg" && ext != "png" {
            return Err(UsageError(format!(
                "{}: the plot must end in .svg or .png",
                plot.display()
            ))
            .into());
        }
    }
    let recovery = RecoveryOptions {
        input: args.input.clone(),
        ..RecoveryOptions::default()
    };
    let identifier = Identifier::new(&model, recovery, options)?;
    let read_options = args.reading.options(Some(&model))?;
    let several = args.records.len() > 1;
    let plots: Vec<Option<PathBuf>> = record_names(&args.records)
        .iter()
        .map(|name| args.plot.as_ref().map(|p| per_record(p, name.as_deref())))
        .collect();
    let outputs: Vec<(PathBuf, String)> = plots
        .iter()
        .zip(&args.records)
        .filter_map(|(p, r)| Some((p.clone()?, format!("--plot of {}", r.display()))))
        .collect();
    let mut inputs = args.records.clone();
    inputs.push(args.spec.clone());
    super::check_outputs(&outputs, &inputs)?;
    let mut flights = Vec::new();
    let mut failures = Vec::new();
    for (path, plot) in args.records.iter().zip(&plots) {
        match identify_one(&identifier, path, &read_options) {
            Ok(flight) => {
                for warning in &flight.warnings {
                    eprintln!("beco: warning: {}: {warning}", path.display());
                }
                if let Some(plot) = plot {
                    flight.plot(plot)?;
                    eprintln!("beco: wrote {}", plot.display());
                }
                flights.push((path.clone(), flight));
            }
            Err(error) => {
                if !several {
                    return Err(error);
                }
                eprintln!("beco: error: {}", super::message(&error));
                failures.push((path.clone(), super::message(&error)));
            }
        }
    }
    let identified: Vec<FlightIdentification> = flights.iter().map(|(_, f)| f.clone()).collect();
    let pooled = identify::pool(&identified);
    match args.format {
        Format::Json => {
            let records: Vec<serde_json::Value> = flights
                .iter()
                .map(|(path, f)| {
                    let mut value = serde_json::to_value(f).unwrap_or_default();
                    value["path"] = json!(path.display().to_string());
                    value
                })
                .collect();
            let failed: Vec<_> = failures
                .iter()
                .map(|(p, e)| json!({"path": p.display().to_string(), "error": e}))
                .collect();
            let value = json!({"records": records, "pooled": pooled, "failed": failed});
            println!("{}", serde_json::to_string_pretty(&value)?);
        }
        Format::Csv => print!("{}", csv(&flights, &pooled)),
        Format::Table => {
            for (path, flight) in &flights {
                print!("{}", table(path, flight));
            }
            if flights.len() > 1 {
                print!("{}", pooled_table(&pooled, flights.len()));
            }
        }
    }
    if !failures.is_empty() {
        return Err(super::PartialFailure(format!(
            "{} of {} records failed (the others are above)",
            failures.len(),
            args.records.len()
        ))
        .into());
    }
    Ok(())
}

fn options(args: &Args) -> Result<IdentificationOptions> {
    let band_hz = parse_band(&args.band)?;
    let window = match &args.window {
        None => Window::Detected,
        Some(text) => {
            let (start_s, end_s) = parse_band(text).map_err(|_| {
                UsageError(format!(
                    "--window `{text}`: give START:END in s, 0 ≤ START < END"
                ))
            })?;
            Window::Given { start_s, end_s }
        }
    };
    if args.max_order < 2 {
        return Err(UsageError(format!("--max-order {}: at least 2", args.max_order)).into());
    }
    if !(args.min_significance.is_finite() && args.min_significance >= 0.0) {
        return Err(UsageError(format!(
            "--min-significance {}: a number, 0 or more",
            args.min_significance
        ))
        .into());
    }
    Ok(IdentificationOptions {
        window,
        outputs: if args.per_channel {
            IdentifyOutputs::PerChannel
        } else {
            IdentifyOutputs::Joints
        },
        identify: IdentifyOptions {
            band_hz,
            max_order: args.max_order,
            min_significance: args.min_significance,
            ..IdentifyOptions::default()
        },
        ..IdentificationOptions::default()
    })
}

fn identify_one(
    identifier: &Identifier,
    path: &Path,
    options: &ReadOptions,
) -> Result<FlightIdentification> {
    let record = read_record(path, options)?;
    super::warn_problems(&record);
    let mut flight = identifier
        .identify(&record)
        .with_context(|| format!("{}", path.display()))?;
    if record.flight.flight.is_none() {
        flight.record = stem(path);
    }
    Ok(flight)
}

/// One record's table: every identified mode beside its model mode, then the model
/// modes the record does not show.
fn table(path: &Path, flight: &FlightIdentification) -> String {
    let id = &flight.identification;
    let mut out = String::new();
    let window = match flight.window {
        WindowSource::Given => "given".to_string(),
        WindowSource::Detected { onset_s, settled_s } => {
            format!("onset {onset_s:.3} s, torque settled {settled_s:.3} s")
        }
    };
    let _ = writeln!(
        out,
        "{} ({}): window {:.3}–{:.3} s ({window}); {}; {} samples, decimated ×{}, orders 2–{}, band {}–{} Hz",
        flight.record,
        path.display(),
        flight.window_s.0,
        flight.window_s.1,
        flight.outputs.join(", "),
        id.samples,
        id.decimation,
        id.orders.last().copied().unwrap_or(0),
        id.band_hz.0,
        id.band_hz.1,
    );
    let _ = writeln!(
        out,
        "{:>5} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>10} {:>10} {:>5}  note",
        "mode", "model Hz", "Hz", "±σ", "Δf %", "model ζ", "ζ", "±σ", "Δζ", "A", "model A", "sig"
    );
    let text = |v: Option<f64>, width: usize, precision: usize, signed: bool| match v {
        None => format!("{:>width$}", "-"),
        Some(v) if signed => format!("{v:>+width$.precision$}"),
        Some(v) => format!("{v:>width$.precision$}"),
    };
    let sci = |v: Option<f64>| v.map_or(format!("{:>10}", "-"), |v| format!("{v:>10.3e}"));
    for row in flight.comparisons() {
        let note = match row.status {
            ComparisonStatus::Paired if row.unresolved_hz.is_empty() => String::new(),
            ComparisonStatus::Paired => {
                let hz: Vec<String> = row
                    .unresolved_hz
                    .iter()
                    .map(|f| format!("{f:.2}"))
                    .collect();
                format!("unresolved from {} Hz", hz.join(", "))
            }
            ComparisonStatus::NotInModel => "not in the model".into(),
            ComparisonStatus::Invisible => "invisible at the outputs".into(),
            ComparisonStatus::Unresolved => "unresolved from its neighbour".into(),
            ComparisonStatus::Missing => "MISSING from the record".into(),
        };
        let _ = writeln!(
            out,
            "{:>5} {} {} {} {} {} {} {} {} {} {} {}  {note}",
            row.elastic_index.map_or("-".into(), |e| e.to_string()),
            text(row.model_frequency_hz, 9, 3, false),
            text(row.frequency_hz, 9, 3, false),
            text(row.frequency_std_hz, 7, 3, false),
            text(row.delta_frequency_pct, 7, 2, true),
            text(row.model_damping_ratio, 7, 4, false),
            text(row.damping_ratio, 7, 4, false),
            text(row.damping_ratio_std, 7, 4, false),
            text(row.delta_damping, 8, 4, true),
            sci(row.amplitude),
            sci(row.model_amplitude),
            text(row.significance, 5, 0, false),
        );
    }
    let t = &flight.torque_after_forcing;
    let _ = writeln!(
        out,
        "torque after the forcing: RMS {:.0} {unit} against its 1σ band {:.0} ({:.1}×)\n",
        t.rms,
        t.std,
        t.ratio,
        unit = t.units.torque_display()
    );
    out
}

fn pooled_table(pooled: &[PooledMode], records: usize) -> String {
    let mut out = format!("pooled over {records} records (weighted mean, σ inflated by √(χ²/dof) when the records disagree; spread = standard deviation between records)\n");
    let _ = writeln!(
        out,
        "{:>5} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
        "mode", "model Hz", "Hz", "±σ", "spread", "Δf %", "model ζ", "ζ", "±σ", "spread", "records"
    );
    for mode in pooled {
        let f = &mode.frequency;
        let z = &mode.damping;
        let delta = mode.model_frequency_hz.map_or(String::new(), |m| {
            format!("{:+.2}", 100.0 * (f.value / m - 1.0))
        });
        let _ = writeln!(
            out,
            "{:>5} {:>9} {:>9.3} {:>7.3} {:>7.3} {:>7} {:>7} {:>7.4} {:>7.4} {:>7.4} {:>7}",
            mode.elastic_index.map_or("-".into(), |e| e.to_string()),
            mode.model_frequency_hz
                .map_or("-".into(), |m| format!("{m:.3}")),
            f.value,
            f.std,
            f.spread,
            delta,
            mode.model_damping_ratio
                .map_or("-".into(), |m| format!("{m:.4}")),
            z.value,
            z.std,
            z.spread,
            f.count,
        );
    }
    out
}

/// One row per identified or missing mode and record, then the pooled rows.
fn csv(flights: &[(PathBuf, FlightIdentification)], pooled: &[PooledMode]) -> String {
    let mut out = String::from(
        "record,status,elastic_mode,model_frequency_hz,frequency_hz,frequency_std_hz,delta_frequency_pct,model_damping_ratio,damping_ratio,damping_ratio_std,delta_damping,model_amplitude,amplitude,amplitude_std,significance\n",
    );
    let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:?}"));
    for (_, flight) in flights {
        for row in flight.comparisons() {
            let status = serde_json::to_value(row.status).unwrap_or_default();
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                flight.record,
                status.as_str().unwrap_or_default(),
                row.elastic_index.map_or(String::new(), |e| e.to_string()),
                cell(row.model_frequency_hz),
                cell(row.frequency_hz),
                cell(row.frequency_std_hz),
                cell(row.delta_frequency_pct),
                cell(row.model_damping_ratio),
                cell(row.damping_ratio),
                cell(row.damping_ratio_std),
                cell(row.delta_damping),
                cell(row.model_amplitude),
                cell(row.amplitude),
                cell(row.amplitude_std),
                cell(row.significance),
            );
        }
    }
    for mode in pooled {
        let _ = writeln!(
            out,
            "pooled,{},{},{},{:?},{:?},{},{},{:?},{:?},,,,,",
            if mode.elastic_index.is_some() {
                "paired"
            } else {
                "not_in_model"
            },
            mode.elastic_index.map_or(String::new(), |e| e.to_string()),
            cell(mode.model_frequency_hz),
            mode.frequency.value,
            mode.frequency.std,
            cell(
                mode.model_frequency_hz
                    .map(|m| 100.0 * (mode.frequency.value / m - 1.0))
            ),
            cell(mode.model_damping_ratio),
            mode.damping.value,
            mode.damping.std,
        );
    }
    out
}
