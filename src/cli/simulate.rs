//! `beco simulate SPEC --input POINTS --force FILE.csv|SHAPE --output POINTS`: exact modal
//! transient response to torque histories.

use super::frf::{damping_with_override, describe_damping, resolve_spring, Quantity};
use super::{load_model, resolve_points, UsageError};
use anyhow::Result;
use beco::modal;
use beco::model::Model;
use beco::pipeline::report;
use beco::response::{
    ModeSelection, Output, Response, Shape, TimeHistory, TransientPlan, Truncation,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Duration of a built-in shape's history when `--duration` is not given, s.
const DEFAULT_DURATION_S: f64 = 0.5;
/// Time step of a built-in shape's history when `--dt` is not given, s.
const DEFAULT_DT_S: f64 = 1e-4;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML).
    spec: PathBuf,
    /// Joints the torques act on: point names or joint ids, comma separated (one per CSV
    /// column; a built-in shape acts at each).
    #[arg(long)]
    input: String,
    /// Torque history: a CSV file (`time_s`, then one column per input, in the spec's
    /// torque unit; a column named in another, `_n_m` on an inch-pound spec or `_in_lb`
    /// on an SI one, is refused) or a shape:
    /// step:AMP, ramp:AMP:RISE_S, halfsine:AMP:DURATION_S, decaysine:AMP:FREQ_HZ:ZETA, beco.
    #[arg(long, value_name = "FILE.csv|SHAPE")]
    force: String,
    /// The CSV's columns that act, one per input, in order (default: every column; of a
    /// torque recovered by `beco deconvolve`, its torque, not its band).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    force_columns: Option<Vec<String>>,
    /// Joints whose response to write: point names or joint ids, comma separated.
    #[arg(long, value_name = "POINTS")]
    output: Option<String>,
    /// Quantities at each output joint, comma separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "acceleration"
    )]
    quantity: Vec<Quantity>,
    /// Springs whose torque k·(θA − θB) to write, comma separated (e.g. 5-43).
    #[arg(long, value_name = "A-B,...")]
    springs: Option<String>,
    /// Damping ratio of every elastic mode, overriding the spec's default and per-mode values.
    #[arg(long)]
    zeta: Option<f64>,
    /// Duration of a built-in shape's history, s [default: 0.5].
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Time step of a built-in shape's history, s [default: 1e-4].
    #[arg(long, value_name = "S")]
    dt: Option<f64>,
    /// Keep only the lowest N elastic modes.
    #[arg(long, value_name = "N", conflicts_with = "max_freq")]
    modes: Option<usize>,
    /// Keep only the elastic modes at or below this frequency, Hz.
    #[arg(long, value_name = "HZ")]
    max_freq: Option<f64>,
    /// Do not replace the dropped modes by their static contribution.
    #[arg(long)]
    no_static_correction: bool,
    /// Write the time histories: .csv, or .mcap (`beco.Sample` channels, Foxglove-ready).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Plot the time histories, one panel per output (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Accept a model that falls apart into several parts.
    #[arg(long)]
    allow_disconnected: bool,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(out) = &args.out {
        check_out_path(out)?;
    }
    let files: Vec<(PathBuf, String)> = [(&args.out, "--out"), (&args.plot, "--plot")]
        .into_iter()
        .filter_map(|(path, flag)| Some((path.clone()?, flag.to_string())))
        .collect();
    super::check_outputs(&files, &[args.spec.clone(), PathBuf::from(&args.force)])?;
    let model = load_model(&args.spec, args.allow_disconnected)?;
    let modes = modal::solve(&model)?;
    let inputs = resolve_points(&model, &args.input)?;
    if inputs.is_empty() {
        return Err(UsageError("--input names no point".into()).into());
    }
    let outputs = outputs(&model, &args)?;
    let (start_s, dt_s, torques) = forcing(&args, &model, inputs.len())?;
    let damping = damping_with_override(&model, args.zeta);
    let truncation = Truncation {
        keep: match (args.modes, args.max_freq) {
            (Some(n), _) => ModeSelection::Count(n),
            (None, Some(f)) => ModeSelection::UpToHz(f),
            (None, None) => ModeSelection::All,
        },
        static_correction: !args.no_static_correction,
    };
    let plan = TransientPlan::new(
        &model, &modes, &damping, dt_s, &inputs, &outputs, truncation,
    )?;
    let histories: Vec<&[f64]> = torques.iter().map(Vec::as_slice).collect();
    let mut response = plan.run(&histories)?;
    response.start_s = start_s;
    let cost = if truncation.keep == ModeSelection::All {
        None
    } else {
        let full = TransientPlan::new(
            &model,
            &modes,
            &damping,
            dt_s,
            &inputs,
            &outputs,
            Truncation::none(),
        )?;
        Some(response.peak_difference(&full.run(&histories)?))
    };
    let damping_text = describe_damping(&damping);
    print!(
        "{}",
        summary(
            &model,
            &args,
            &plan,
            &response,
            cost.as_deref(),
            &damping_text
        )
    );
    if let Some(path) = &args.out {
        write_out(path, &model, &response)?;
        eprintln!("beco: wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        let title = format!("{} at {}", args.force, args.input);
        beco::plot::plot_time_histories(&model, &response, &title, args.resolution.figure(path))?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// Writes the histories as CSV, or as MCAP `beco.Sample` channels named
/// `/simulate/<column>` with the spec attached (replayable in Foxglove).
fn write_out(path: &Path, model: &Model, response: &beco::response::Response) -> Result<()> {
    if extension(path) == "csv" {
        return Ok(beco::io::write_bytes(
            path,
            response.to_csv(model).as_bytes(),
        )?);
    }
    use beco::flight::mcap_write::{McapWriter, SampleTimes};
    let flight = beco::flight::FlightMetadata {
        event: Some("simulate".into()),
        ..Default::default()
    };
    let mut writer = McapWriter::create(path, Some(model.spec_text()), &flight)?;
    let start_ns = (response.start_s * 1e9).round() as i64;
    for (output, values) in response.outputs.iter().zip(&response.values) {
        let topic = format!("/simulate/{}", output.column_name(model));
        let id = writer.add_channel(&topic, output.unit(model.units().system))?;
        let times = SampleTimes::Uniform {
            t0_ns: start_ns,
            sample_rate_hz: 1.0 / response.dt_s,
        };
        writer.write_samples(id, times, values)?;
    }
    Ok(writer.finish()?)
}

fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// `--out` writes `.csv` or `.mcap`.
fn check_out_path(path: &Path) -> Result<()> {
    let extension = extension(path);
    match extension.as_str() {
        "csv" | "mcap" => Ok(()),
        _ => Err(UsageError(format!(
            "{}: --out writes .csv files, not `{extension}`",
            path.display()
        ))
        .into()),
    }
}

fn outputs(model: &Model, args: &Args) -> Result<Vec<Output>> {
    let mut outputs = Vec::new();
    if let Some(list) = &args.output {
        for joint in resolve_points(model, list)? {
            for quantity in &args.quantity {
                outputs.push(match quantity {
                    Quantity::Angle => Output::Angle(joint),
                    Quantity::Velocity => Output::Velocity(joint),
                    Quantity::Acceleration => Output::Acceleration(joint),
                    Quantity::Torque => {
                        return Err(UsageError(
                            "--quantity torque is for springs: name them with --springs A-B".into(),
                        )
                        .into())
                    }
                });
            }
        }
    }
    if let Some(list) = &args.springs {
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            outputs.push(Output::Torque(resolve_spring(model, name)?));
        }
    }
    if outputs.is_empty() {
        return Err(
            UsageError("give --output POINTS or --springs A-B,... (or both)".into()).into(),
        );
    }
    Ok(outputs)
}

/// The torque histories: (start time s, time step s, one history per input).
fn forcing(args: &Args, model: &Model, inputs: usize) -> Result<(f64, f64, Vec<Vec<f64>>)> {
    let path = Path::new(&args.force);
    let is_file = args.force.to_ascii_lowercase().ends_with(".csv") || path.is_file();
    if is_file {
        if args.dt.is_some() || args.duration.is_some() {
            return Err(UsageError(
                "--dt and --duration apply to built-in shapes; a CSV history carries its own time"
                    .into(),
            )
            .into());
        }
        let history = TimeHistory::load(path)?;
        let columns = args
            .force_columns
            .clone()
            .or_else(|| recovered_torque(&history.names));
        let history = match columns {
            Some(names) => history.select(&names, &args.force)?,
            None => history,
        };
        history.check_columns(inputs, &args.force)?;
        history.check_torque_units(model.units().system, &args.force)?;
        return Ok((history.start_s, history.dt_s, history.columns));
    }
    let shape = Shape::parse(&args.force)?;
    let dt_s = args.dt.unwrap_or(DEFAULT_DT_S);
    let samples = shape.samples(dt_s, args.duration.unwrap_or(DEFAULT_DURATION_S))?;
    Ok((0.0, dt_s, vec![samples; inputs]))
}

/// The torque column of a history `beco deconvolve` wrote (`torque_41_UNIT`, then its
/// band `torque_41_std_UNIT`, `torque_41_lo_UNIT`, ...): the torque alone acts.
fn recovered_torque(names: &[String]) -> Option<Vec<String>> {
    report::recovered_torque_column(names).map(|torque| vec![torque.to_string()])
}

fn summary(
    model: &Model,
    args: &Args,
    plan: &TransientPlan,
    response: &Response,
    cost: Option<&[f64]>,
    damping: &str,
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{} ({})", model.name(), model.origin());
    let _ = writeln!(
        out,
        "torque {} at {}; {} samples at dt = {} s from {} s; modal damping {damping}",
        args.force,
        args.input,
        response.len(),
        response.dt_s,
        response.start_s
    );
    let report = plan.truncation_report();
    if report.kept_elastic == report.total_elastic {
        let _ = writeln!(out, "all {} elastic modes kept", report.total_elastic);
    } else {
        let _ =
            writeln!(
            out,
            "{} of {} elastic modes kept (up to {} Hz; first dropped {} Hz); static correction {}",
            report.kept_elastic,
            report.total_elastic,
            report
                .highest_kept_hz
                .map_or("-".into(), |f| format!("{f:.2}")),
            report
                .lowest_dropped_hz
                .map_or("-".into(), |f| format!("{f:.2}")),
            if report.static_correction { "on" } else { "off" }
        );
    }
    let _ = write!(
        out,
        "{:>28} {:>14} {:>10} {:>14}",
        "output", "peak_abs", "peak_t_s", "final"
    );
    if cost.is_some() {
        let _ = write!(out, " {:>15} {:>14}", "trunc_err_peak", "dropped_static");
    }
    let _ = writeln!(out);
    for (o, output) in response.outputs.iter().enumerate() {
        let values = &response.values[o];
        let (peak_k, peak) = values
            .iter()
            .enumerate()
            .fold(
                (0, 0.0f64),
                |(k, p), (i, v)| if v.abs() > p { (i, v.abs()) } else { (k, p) },
            );
        let _ = write!(
            out,
            "{:>28} {:>14.6e} {:>10.5} {:>14.6e}",
            output.column_name(model),
            peak,
            response.time_s(peak_k),
            values.last().copied().unwrap_or(0.0)
        );
        if let Some(cost) = cost {
            let share = report.outputs[o]
                .dropped_static_share
                .map_or("-".into(), |s| format!("{:.2} %", 100.0 * s));
            let relative = if peak > 0.0 { cost[o] / peak } else { 0.0 };
            let _ = write!(out, " {:>13.3} % {share:>14}", 100.0 * relative);
        }
        let _ = writeln!(out);
    }
    if cost.is_some() {
        let _ = writeln!(
            out,
            "trunc_err_peak: largest difference from the all-mode response, % of the peak; \
             dropped_static: share of the static flexibility in the dropped modes"
        );
    }
    out
}
