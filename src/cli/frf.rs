//! `beco frf SPEC --input POINT --output POINT`: frequency response functions.

use super::{load_model, Format, UsageError};
use anyhow::Result;
use beco::modal;
use beco::model::{Damping, Model};
use beco::response::{self, Frf, Output, SpringRef};
use faer::c64;
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Highest frequency of the default grid, Hz (the models are not valid much above 100 Hz).
const DEFAULT_STOP_HZ: f64 = 150.0;
/// Step of the default grid, Hz.
const DEFAULT_STEP_HZ: f64 = 0.1;

/// The quantity an FRF or a transient output is taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Quantity {
    Angle,
    Velocity,
    Acceleration,
    /// Torque in a spring (`--output A-B`).
    Torque,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML).
    spec: PathBuf,
    /// Joint the input torque acts on: point name or joint id.
    #[arg(long)]
    input: String,
    /// Output joint (point name or joint id), or for --quantity torque the spring A-B.
    #[arg(long)]
    output: String,
    /// Output quantity.
    #[arg(long, value_enum, default_value_t = Quantity::Acceleration)]
    quantity: Quantity,
    /// Frequency grid START:STOP:STEP, Hz. Default 0:150:0.1 (from 0.1 Hz for angle and
    /// velocity, which the rigid-body mode makes infinite at 0 Hz).
    #[arg(long, value_name = "START:STOP:STEP", conflicts_with = "fft")]
    freq: Option<String>,
    /// The grid of a real FFT of N samples at DT_S seconds: k/(N·DT_S), k = 0..=N/2.
    #[arg(long, value_name = "N:DT_S")]
    fft: Option<String>,
    /// Damping ratio of every elastic mode, overriding the spec's default and per-mode values.
    #[arg(long)]
    zeta: Option<f64>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Plot magnitude and phase (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Accept a model that falls apart into several parts.
    #[arg(long)]
    allow_disconnected: bool,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, args.allow_disconnected)?;
    let modes = modal::solve(&model)?;
    let input = model.resolve_point(&args.input)?;
    let output = resolve_output(&model, &args.output, args.quantity)?;
    let damping = damping_with_override(&model, args.zeta);
    let frf = Frf::new(&model, &modes, input, output, &damping)?;
    let frequency_hz = grid(&args, frf.is_finite_at_zero())?;
    let values = frf.eval_many(&frequency_hz)?;
    let unit = frf_unit(&model, output);
    let title = format!(
        "{} {} per torque at {}",
        describe(&model, output),
        output.quantity(),
        model.joints()[input].id
    );
    let text = match args.format {
        Format::Table => table(&model, &title, &unit, &damping, &frequency_hz, &values),
        Format::Json => {
            let value = to_json(
                &model,
                &args,
                output,
                &unit,
                &damping,
                &frequency_hz,
                &values,
            );
            serde_json::to_string_pretty(&value)? + "\n"
        }
        Format::Csv => csv(&frequency_hz, &values),
    };
    print!("{text}");
    if let Some(path) = &args.plot {
        beco::plot::plot_frf(
            &frequency_hz,
            &values,
            &title,
            &unit,
            args.resolution.figure(path),
        )?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// The output named `name`: a joint for angle, velocity and acceleration, a spring `A-B`
/// for torque.
pub fn resolve_output(model: &Model, name: &str, quantity: Quantity) -> Result<Output> {
    Ok(match quantity {
        Quantity::Angle => Output::Angle(model.resolve_point(name)?),
        Quantity::Velocity => Output::Velocity(model.resolve_point(name)?),
        Quantity::Acceleration => Output::Acceleration(model.resolve_point(name)?),
        Quantity::Torque => Output::Torque(resolve_spring(model, name)?),
    })
}

/// The spring `A-B` (points by name or joint id), oriented as written.
pub fn resolve_spring(model: &Model, name: &str) -> Result<SpringRef> {
    let (a, b) = SpringRef::split_name(name)?;
    let (a, b) = (model.resolve_point(a)?, model.resolve_point(b)?);
    Ok(SpringRef::find(model, a, b)?)
}

/// The spec's damping, or every elastic mode at `zeta`.
pub fn damping_with_override(model: &Model, zeta: Option<f64>) -> Damping {
    match zeta {
        Some(z) => Damping {
            default_zeta: z,
            per_mode: Default::default(),
        },
        None => model.damping().clone(),
    }
}

/// A description of the damping for reports.
pub fn describe_damping(damping: &Damping) -> String {
    let mut text = format!("ζ = {}", damping.default_zeta);
    if !damping.per_mode.is_empty() {
        let overrides: Vec<String> = damping
            .per_mode
            .iter()
            .map(|(m, z)| format!("mode {m}: {z}"))
            .collect();
        let _ = write!(text, " ({})", overrides.join(", "));
    }
    text
}

fn grid(args: &Args, finite_at_zero: bool) -> Result<Vec<f64>> {
    if let Some(text) = &args.fft {
        let bad = || {
            UsageError(format!(
                "--fft `{text}`: write it as N:DT_S, N samples (at least 2) at DT_S seconds"
            ))
        };
        let (n, dt) = text.split_once(':').ok_or_else(bad)?;
        let n: usize = n.trim().parse().ok().filter(|&n| n >= 2).ok_or_else(bad)?;
        let dt: f64 = dt.trim().parse().map_err(|_| bad())?;
        let mut grid = response::fft_grid_hz(n, dt)?;
        if !finite_at_zero {
            grid.remove(0);
        }
        return Ok(grid);
    }
    Ok(match &args.freq {
        Some(text) => response::parse_grid_hz(text)?,
        None => {
            let start = if finite_at_zero { 0.0 } else { DEFAULT_STEP_HZ };
            response::parse_grid_hz(&format!("{start}:{DEFAULT_STOP_HZ}:{DEFAULT_STEP_HZ}"))?
        }
    })
}

fn describe(model: &Model, output: Output) -> String {
    let id = |j: usize| model.joints()[j].id;
    match output {
        Output::Angle(j) | Output::Velocity(j) | Output::Acceleration(j) => {
            format!("joint {}", id(j))
        }
        Output::Torque(s) => format!("spring {}-{}", id(s.a), id(s.b)),
    }
}

fn frf_unit(model: &Model, output: Output) -> String {
    format!(
        "({}) / ({})",
        output.unit(model.units().system),
        model.units().system.torque_label()
    )
}

/// Phase in degrees, with −0 shown as 0.
fn phase_deg(v: c64) -> f64 {
    v.arg().to_degrees() + 0.0
}

fn table(
    model: &Model,
    title: &str,
    unit: &str,
    damping: &Damping,
    frequency_hz: &[f64],
    values: &[c64],
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{} ({})", model.name(), model.origin());
    let _ = writeln!(
        out,
        "FRF: {title}, {unit}; modal damping {}; all modes",
        describe_damping(damping)
    );
    let _ = writeln!(
        out,
        "{:>10} {:>14} {:>14} {:>14} {:>10}",
        "frequency_hz", "real", "imag", "magnitude", "phase_deg"
    );
    for (f, v) in frequency_hz.iter().zip(values) {
        let _ = writeln!(
            out,
            "{f:>10.3} {:>14.6e} {:>14.6e} {:>14.6e} {:>10.2}",
            v.re + 0.0,
            v.im + 0.0,
            v.norm(),
            phase_deg(*v)
        );
    }
    out
}

fn csv(frequency_hz: &[f64], values: &[c64]) -> String {
    let mut out = String::from("frequency_hz,real,imag,magnitude,phase_deg\n");
    for (f, v) in frequency_hz.iter().zip(values) {
        let _ = writeln!(
            out,
            "{f},{:e},{:e},{:e},{}",
            v.re,
            v.im,
            v.norm(),
            phase_deg(*v)
        );
    }
    out
}

fn to_json(
    model: &Model,
    args: &Args,
    output: Output,
    unit: &str,
    damping: &Damping,
    frequency_hz: &[f64],
    values: &[c64],
) -> serde_json::Value {
    let points: Vec<serde_json::Value> = frequency_hz
        .iter()
        .zip(values)
        .map(|(f, v)| {
            json!({
                "frequency_hz": f,
                "real": v.re,
                "imag": v.im,
                "magnitude": v.norm(),
                "phase_deg": phase_deg(*v),
            })
        })
        .collect();
    json!({
        "model": model.name(),
        "spec": model.origin(),
        "input": args.input,
        "output": args.output,
        "quantity": output.quantity(),
        "unit": unit,
        "damping": {
            "default_zeta": damping.default_zeta,
            "per_mode": damping.per_mode,
        },
        "frf": points,
    })
}
