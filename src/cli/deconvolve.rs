//! `beco deconvolve RECORD... --spec SPEC`: the BECO torque at the gimbal block recovered
//! from each record's joint angular acceleration by regularized FFT deconvolution, all
//! records with one recoverer (modes and transfer function once, a plan per length).

use super::{load_model, Format, UsageError};
use anyhow::{Context, Result};
use beco::flight::{read_record, FlightRecord};
use beco::model::Model;
use beco::pipeline::chain::model_check_json;
use beco::pipeline::monte_carlo::{self, MonteCarloOptions, TorqueSpread};
use beco::pipeline::recover::{EndTreatment, Outputs, Preprocessing};
use beco::pipeline::report;
use beco::pipeline::{RecordChain, Recovered, Recoverer, Recovery};
use beco::shock::SrsSettings;
use beco::units::System;
use beco::update::Distribution;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Flight records (MCAP, CSV, WAV, universal files), all of one vehicle.
    #[arg(required = true)]
    records: Vec<PathBuf>,
    /// Model spec with the records' sensors.
    #[arg(long)]
    spec: PathBuf,
    #[command(flatten)]
    deconvolution: super::DeconvolutionArgs,
    #[command(flatten)]
    monte_carlo: super::MonteCarloArgs,
    #[command(flatten)]
    reading: super::RecordArgs,
    /// What the record gives, comma-separated, deconvolved together by noise-weighted
    /// least squares: a point name or joint id (its angular acceleration, from its
    /// accelerometers), a spring `A-B` (the torque k·(θA − θB) it carries, from its
    /// strain gauges), a sensor's name (that channel alone), or `all` (every sensor
    /// group of the spec).
    #[arg(long, default_value = "adapter_accelerometers")]
    output: String,
    /// Deconvolve each sensor of the output separately (through its own gain), by
    /// noise-weighted least squares, instead of their combination.
    #[arg(long)]
    per_channel: bool,
    /// How the record's end is continued into the padding: free-decay (the model's
    /// free response fitted to the end), level (its final mean), or taper (10 % Tukey).
    #[arg(long, default_value = "free-decay")]
    end: String,
    /// Onset threshold, in robust σ of the quiet start.
    #[arg(long, default_value_t = 6.0)]
    onset_sigma: f64,
    /// Write the torque: .csv (`time_s`, `torque_41_in_lb`, `torque_41_std_in_lb`,
    /// `torque_41_lo_in_lb`, `torque_41_hi_in_lb`; with --monte-carlo also
    /// `torque_41_model_std_in_lb`, `torque_41_model_bias_in_lb` and
    /// `torque_41_total_std_in_lb`; the input joint's id, `_n_m` for an SI spec)
    /// or .mcap (derived channels, the spec attached). With several records, the
    /// record's name is added to the file name.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Plot measured and re-predicted θ̈ and the torque with its ±1σ band (.svg, .png).
    #[arg(long)]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    let end = EndTreatment::parse(&args.end)
        .ok_or_else(|| UsageError(format!("--end `{}`: free-decay, level or taper", args.end)))?;
    if !(args.onset_sigma.is_finite() && args.onset_sigma > 0.0) {
        return Err(UsageError(format!(
            "--onset-sigma {} must be positive",
            args.onset_sigma
        ))
        .into());
    }
    for path in args.out.iter().chain(&args.plot) {
        check_extension(
            path,
            if Some(path) == args.out.as_ref() {
                &["csv", "mcap"]
            } else {
                &["svg", "png"]
            },
        )?;
    }
    let outputs: Vec<&str> = args
        .output
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if outputs.is_empty() {
        return Err(UsageError(
            "--output: give a point name, a joint id, a spring A-B or a sensor name".into(),
        )
        .into());
    }
    if args.per_channel && outputs.len() > 1 {
        return Err(UsageError("--per-channel takes one --output".into()).into());
    }
    let options = args.deconvolution.options(&args.output)?;
    let outputs = if args.per_channel {
        Outputs::PerChannel
    } else {
        Outputs::Joint
    };
    let recoverer = Recoverer::new(&model, options)?
        .with_preprocessing(Preprocessing {
            end,
            onset_k_sigma: args.onset_sigma,
            ..Preprocessing::default()
        })
        .with_outputs(outputs)?;
    let monte_carlo = args.monte_carlo.plan(&model)?;
    // deconvolve takes no spectrum: the chain's SRS settings are left at their default.
    let chain = RecordChain::new(
        recoverer,
        !args.deconvolution.no_model_check,
        SrsSettings::DEFAULT,
    )?;
    let several = args.records.len() > 1;
    let files = output_files(&args)?;
    let mut rows = Vec::new();
    let mut failures = 0usize;
    for (path, files) in args.records.iter().zip(&files) {
        match recover_one(&args, &model, &chain, monte_carlo.as_ref(), path, files) {
            Ok(row) => rows.push(row),
            Err(error) => {
                if !several {
                    return Err(error);
                }
                failures += 1;
                eprintln!("beco: error: {}", super::message(&error));
                rows.push(json!({
                    "record": path.display().to_string(),
                    "error": super::message(&error),
                }));
            }
        }
    }
    print_summary(
        &args,
        &rows,
        chain.recoverer().options().band_hz,
        model.units().system,
    )?;
    if failures > 0 {
        return Err(super::PartialFailure(format!(
            "{failures} of {} records failed (the others are above)",
            args.records.len()
        ))
        .into());
    }
    Ok(())
}

/// The files of one record: its torque (`--out`) and its plot (`--plot`).
type RecordFiles = (Option<PathBuf>, Option<PathBuf>);

/// Each record's files, checked before any record is read: every folder exists and
/// takes files, no output is an input (a record or the spec), and no two outputs are
/// one file (records of one name in two folders get distinct names).
fn output_files(args: &Args) -> Result<Vec<RecordFiles>> {
    let names = record_names(&args.records);
    let files: Vec<RecordFiles> = names
        .iter()
        .map(|name| {
            let name = name.as_deref();
            (
                args.out.as_ref().map(|out| per_record(out, name)),
                args.plot.as_ref().map(|plot| per_record(plot, name)),
            )
        })
        .collect();
    let mut outputs = Vec::new();
    for (record, (out, plot)) in args.records.iter().zip(&files) {
        let what = |flag: &str| format!("{flag} of {}", record.display());
        outputs.extend(out.iter().map(|p| (p.clone(), what("--out"))));
        outputs.extend(plot.iter().map(|p| (p.clone(), what("--plot"))));
    }
    let mut inputs = args.records.clone();
    inputs.push(args.spec.clone());
    super::check_outputs(&outputs, &inputs)?;
    Ok(files)
}

/// Recovers one record, writes its files, and returns its summary row.
fn recover_one(
    args: &Args,
    model: &Model,
    chain: &RecordChain,
    monte_carlo: Option<&(Distribution, MonteCarloOptions)>,
    path: &Path,
    (out, plot): &RecordFiles,
) -> Result<Value> {
    let record = read_record(path, &args.reading.options(Some(model))?)?;
    super::warn_problems(&record);
    let Recovered {
        recovery,
        model_check,
    } = chain
        .recover(&record)
        .with_context(|| format!("{}", path.display()))?;
    for warning in &recovery.warnings {
        eprintln!("beco: warning: {}: {warning}", path.display());
    }
    match &model_check {
        Some(Ok(check)) => {
            for warning in &check.warnings {
                eprintln!("beco: warning: {}: {warning}", path.display());
            }
        }
        Some(Err(reason)) => eprintln!("beco: warning: {}: {reason}", path.display()),
        None => {}
    }
    let spread = monte_carlo.map(|(distribution, options)| {
        let label = path.display().to_string();
        let spread = monte_carlo::torque_spread(
            chain.recoverer(),
            distribution,
            &record,
            &recovery,
            *options,
            &super::monte_carlo_progress(&label),
        );
        if spread.failed > 0 {
            eprintln!(
                "beco: warning: {}: {} of {} Monte Carlo samples failed and are left out; the first: {}",
                path.display(),
                spread.failed,
                options.samples,
                spread.first_failure.as_deref().unwrap_or("")
            );
        }
        spread
    });
    if let Some(out) = out {
        if extension(out) == "mcap" {
            write_mcap(out, model, &record, &recovery)?;
        } else {
            write_csv(out, &recovery, spread.as_ref())?;
        }
        eprintln!("beco: wrote {}", out.display());
    }
    if let Some(plot) = plot {
        let title = record.flight.flight.clone().unwrap_or_else(|| stem(path));
        recovery.plot(&title, args.resolution.figure(plot))?;
        eprintln!("beco: wrote {}", plot.display());
    }
    let mut row = summary_row(path, &recovery);
    row["model_check"] = model_check_json(model_check.as_ref());
    if let Some(spread) = &spread {
        let u = recovery.units.torque_suffix();
        row["monte_carlo"] = json!({
            "samples": spread.samples,
            "failed": spread.failed,
            "seed": args.monte_carlo.mc_seed,
            format!("model_std_peak_{u}"): spread.model_std_peak,
            format!("model_std_rms_{u}"): spread.model_std_rms,
            format!("model_bias_peak_{u}"): spread.model_bias_peak(),
            format!("noise_std_{u}"): spread.noise_std,
        });
    }
    Ok(row)
}

/// Each output: its name, quantity, unit, channels, weight, noise, residual, bias and
/// end level, in its own unit.
fn output_details(recovery: &Recovery) -> Value {
    let d = &recovery.deconvolution;
    Value::Array(
        recovery
            .outputs
            .iter()
            .enumerate()
            .map(|(i, o)| {
                json!({
                    "name": o.name,
                    "quantity": o.quantity,
                    "unit": o.unit,
                    "sensors": o.sensors,
                    "weight": d.output_weights[i],
                    "noise_rms": d.noise_rms_outputs[i],
                    "residual_rms": d.residual_rms_outputs[i],
                    "bias": o.bias,
                    "end_level": o.end_level,
                })
            })
            .collect(),
    )
}

fn summary_row(path: &Path, recovery: &Recovery) -> Value {
    let result = &recovery.deconvolution;
    let onset = |t: Option<i64>| t.map(|t| (t - recovery.times_ns[0]) as f64 * 1e-9);
    // The combined residual and noise are in rad/s² when every output is an angular
    // acceleration; with strain gauges among them, see `output_details`.
    let accelerations = recovery
        .outputs
        .iter()
        .all(|o| o.quantity == "acceleration");
    let primary = recovery.primary();
    let in_rad_s2 = |v: f64| accelerations.then_some(v);
    let u = recovery.units.torque_suffix();
    json!({
        "record": path.display().to_string(),
        "criterion": result.criterion,
        "lambda_relative": result.lambda_relative,
        "residual_rms_rad_s2": in_rad_s2(result.residual_rms),
        "noise_rms_rad_s2": in_rad_s2(result.noise_rms),
        "noise_rms_outputs_rad_s2": accelerations.then_some(&result.noise_rms_outputs),
        "residual_to_noise": result.residual_rms / result.noise_rms,
        "output_weights": result.output_weights,
        "outputs": recovery.output_names(),
        "output_details": output_details(recovery),
        format!("torque_std_{u}"): result.forcing_std,
        format!("torque_peak_{u}"): recovery.torque_peak(),
        "padded_length": recovery.padded_len,
        "samples": recovery.times_ns.len(),
        "onset_s": recovery.onset_s(),
        "onset_source": recovery.onset_source.name(),
        "detected_onset_s": onset(recovery.detected_onset_ns),
        "metadata_onset_s": onset(recovery.metadata_onset_ns),
        "bias_rad_s2": (primary.quantity == "acceleration").then_some(primary.bias),
        "end_treatment": recovery.end_treatment.name(),
        "end_level_rad_s2": (primary.quantity == "acceleration").then_some(primary.end_level),
        "warnings": recovery.warnings,
    })
}

fn print_summary(args: &Args, rows: &[Value], band: (f64, f64), units: System) -> Result<()> {
    let u = units.torque_suffix();
    match args.format {
        Format::Json => {
            let with_band = |row: &Value| {
                let mut row = row.clone();
                row["band_hz"] = json!([band.0, band.1]);
                row
            };
            let value = if rows.len() == 1 {
                with_band(&rows[0])
            } else {
                Value::Array(rows.iter().map(with_band).collect())
            };
            println!("{}", serde_json::to_string_pretty(&value)?);
        }
        _ => {
            println!(
                "band {}–{} Hz; λ relative to max|H|²; θ̈ in rad/s², torque in {} \
                 (with strain gauges among the outputs, residual is relative to the noise)",
                band.0,
                band.1,
                units.torque_display()
            );
            println!(
                "{:<28} {:>16} {:>10} {:>12} {:>10} {:>10} {:>10} {:>9} {:>9}  notes",
                "record",
                "onset s (src)",
                "λ",
                "criterion",
                "residual",
                "noise",
                "peak",
                "±1σ",
                "model σ"
            );
            for row in rows {
                let record = row["record"].as_str().unwrap_or("");
                if let Some(error) = row.get("error") {
                    println!("{record:<28} FAILED: {}", error.as_str().unwrap_or(""));
                    continue;
                }
                let number = |key: &str| row[key].as_f64().unwrap_or(f64::NAN);
                let warnings = row["warnings"].as_array().map_or(0, |w| w.len());
                let onset = format!(
                    "{:.4} ({})",
                    number("onset_s"),
                    match row["onset_source"].as_str() {
                        Some("metadata") => "meta",
                        Some("detected") => "data",
                        _ => "start",
                    }
                );
                let (residual, noise) = if row["residual_rms_rad_s2"].is_null() {
                    (
                        format!("{:.3}", number("residual_to_noise")),
                        "-".to_string(),
                    )
                } else {
                    (
                        format!("{:.3e}", number("residual_rms_rad_s2")),
                        format!("{:.3e}", number("noise_rms_rad_s2")),
                    )
                };
                let model_std = row["monte_carlo"][format!("model_std_peak_{u}")]
                    .as_f64()
                    .map_or_else(|| "-".to_string(), |s| format!("{s:.1}"));
                println!(
                    "{record:<28} {onset:>16} {:>10.3e} {:>12} {residual:>10} {noise:>10} {:>10.1} {:>9.1} {model_std:>9}  {}",
                    number("lambda_relative"),
                    row["criterion"].as_str().unwrap_or(""),
                    number(&format!("torque_peak_{u}")),
                    number(&format!("torque_std_{u}")),
                    if warnings > 0 {
                        format!("{warnings} warning(s), see stderr")
                    } else {
                        String::new()
                    }
                );
            }
        }
    }
    Ok(())
}

fn write_csv(path: &Path, recovery: &Recovery, spread: Option<&TorqueSpread>) -> Result<()> {
    let parts = if spread.is_some() {
        &report::TORQUE_BAND[..]
    } else {
        &report::TORQUE_BAND[..3]
    };
    let mut text = String::from("time_s");
    for part in std::iter::once(None).chain(parts.iter().map(|p| Some(*p))) {
        text += ",";
        text += &report::torque_column(recovery.input_joint, part, recovery.units);
    }
    text += "\n";
    let std = recovery.deconvolution.forcing_std;
    for (n, torque) in recovery.torque.iter().enumerate() {
        text += &format!(
            "{},{torque:?},{std:?},{:?},{:?}",
            beco::flight::format_seconds(recovery.times_ns[n] - recovery.times_ns[0]),
            torque - std,
            torque + std,
        );
        if let Some(spread) = spread {
            let model = spread.model_std[n];
            text += &format!(
                ",{model:?},{:?},{:?}",
                spread.model_bias[n],
                model.hypot(std)
            );
        }
        text.push('\n');
    }
    Ok(beco::io::write_bytes(path, text.as_bytes())?)
}

/// The derived channels as `beco.Sample` messages at the record's times, the spec
/// attached and the record's flight metadata.
fn write_mcap(
    path: &Path,
    model: &Model,
    record: &FlightRecord,
    recovery: &Recovery,
) -> Result<()> {
    let mut flight = record.flight.clone();
    flight
        .extra
        .insert("derived_by".into(), "beco deconvolve".into());
    flight.extra.insert(
        "deconvolution".into(),
        serde_json::to_string(&json!({
            "criterion": recovery.deconvolution.criterion,
            "lambda_relative": recovery.deconvolution.lambda_relative,
            format!("torque_std_{}", recovery.units.torque_suffix()): recovery.deconvolution.forcing_std,
            "onset_ns": recovery.onset_ns,
            "onset_source": recovery.onset_source.name(),
            "outputs": output_details(recovery),
        }))?,
    );
    let columns = report::recovery_columns(recovery);
    report::write_columns_mcap(
        path,
        &recovery.times_ns,
        &columns,
        Some(model.spec_text()),
        &flight,
    )?;
    Ok(())
}

pub(super) fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn check_extension(path: &Path, allowed: &[&str]) -> Result<()> {
    let ext = extension(path);
    if allowed.contains(&ext.as_str()) {
        Ok(())
    } else {
        Err(UsageError(format!(
            "{}: the file must end in .{}",
            path.display(),
            allowed.join(" or .")
        ))
        .into())
    }
}

pub(super) fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "record".into())
}

/// Each record's name in its outputs' file names: none for one record; for several,
/// its file stem, or where two share one, its path below their common folder
/// (`a/r.mcap`, `b/r.mcap` → `a_r`, `b_r`; [`beco::io::unique_stems`]).
pub(super) fn record_names(records: &[PathBuf]) -> Vec<Option<String>> {
    if records.len() < 2 {
        return vec![None; records.len()];
    }
    beco::io::unique_stems(records)
        .into_iter()
        .map(Some)
        .collect()
}

/// `out.csv` for one record (`name` none); `out_NAME.csv` for each of several.
pub(super) fn per_record(out: &Path, name: Option<&str>) -> PathBuf {
    match name {
        None => out.to_path_buf(),
        Some(name) => out.with_file_name(format!("{}_{name}.{}", stem(out), extension(out))),
    }
}
