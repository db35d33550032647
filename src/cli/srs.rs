//! `beco srs FILE.csv|RECORD`: shock response spectra of base-acceleration records, or
//! of a joint's angular acceleration derived from a flight record (MCAP, WAV).

use super::{load_model, Format, UsageError};
use anyhow::Result;
use beco::flight::{convert, read_record, ReadOptions, RecordFormat};
use beco::response::TimeHistory;
use beco::shock::{Peaks, Srs, SrsOptions, SrsPlan, SrsSettings, SrsType};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;

/// The response a spectrum is taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// Absolute acceleration (the input's unit).
    Absacc,
    /// Pseudo-velocity ω·z (the input's unit × s).
    Pvel,
    /// Relative displacement z (the input's unit × s²).
    Reldisp,
}

impl Kind {
    fn srs_type(self) -> SrsType {
        match self {
            Kind::Absacc => SrsType::AbsAcc,
            Kind::Pvel => SrsType::PVel,
            Kind::Reldisp => SrsType::RelDisp,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Kind::Absacc => "absacc",
            Kind::Pvel => "pvel",
            Kind::Reldisp => "reldisp",
        }
    }

    fn axis_label(self) -> &'static str {
        match self {
            Kind::Absacc => "absolute acceleration (input unit)",
            Kind::Pvel => "pseudo-velocity (input unit × s)",
            Kind::Reldisp => "relative displacement (input unit × s²)",
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Base-acceleration record (CSV: `time_s`, then one column per signal; or a universal
    /// file's time histories, .uff/.unv), or a flight record (.mcap, .uff, or .wav with
    /// channels named by --channels or in the spec's sensor order) with --spec.
    file: PathBuf,
    #[command(flatten)]
    reading: super::RecordArgs,
    /// Model spec whose sensors convert a flight record into a joint's angular acceleration.
    #[arg(long)]
    spec: Option<PathBuf>,
    /// The joint of a flight record whose angular acceleration θ̈ (rad/s²) is analysed
    /// (name or id).
    #[arg(long, default_value = "adapter_accelerometers")]
    joint: String,
    #[command(flatten)]
    srs: super::SrsArgs,
    /// Natural frequencies as a comma-separated list, Hz (instead of octaves).
    #[arg(long, value_name = "F,F,...", conflicts_with_all = ["octave", "fmin", "fmax"])]
    freqs: Option<String>,
    /// Response the spectrum is taken of.
    #[arg(long = "type", value_enum, default_value_t = Kind::Absacc)]
    kind: Kind,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Plot the maximax spectra, log-log (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Fewest samples per cycle of the highest frequency before the record is upsampled.
    #[arg(long, value_name = "N", default_value_t = 10.0)]
    min_points_per_cycle: f64,
    /// Refuse, rather than upsample, when a frequency has too few points per cycle.
    #[arg(long)]
    no_upsample: bool,
}

pub fn run(args: Args) -> Result<()> {
    let history = load(&args)?;
    let settings = args.srs.settings(SrsOptions {
        min_points_per_cycle: args.min_points_per_cycle,
        upsample: !args.no_upsample,
        ..SrsOptions::DEFAULT
    })?;
    let frequency_hz = frequencies(&args, &settings)?;
    let plan = SrsPlan::new(&frequency_hz, history.dt_s, &settings.options)?;
    let spectra = history
        .columns
        .iter()
        .zip(&history.names)
        .map(|(column, name)| {
            plan.run(column)
                .map_err(|e| anyhow::Error::new(e).context(format!("column `{name}`")))
        })
        .collect::<Result<Vec<Srs>>>()?;
    let text = match args.format {
        Format::Table => table(&args, &plan, &history.names, &spectra),
        Format::Csv => csv(&args, &plan, &history.names, &spectra),
        Format::Json => {
            serde_json::to_string_pretty(&to_json(&args, &plan, &history.names, &spectra))? + "\n"
        }
    };
    print!("{text}");
    if let Some(path) = &args.plot {
        let lines: Vec<(String, Vec<f64>)> = history
            .names
            .iter()
            .zip(&spectra)
            .map(|(name, srs)| {
                (
                    format!("{name}, {}, Q = {}", args.kind.name(), args.srs.q),
                    maximax(&args, srs),
                )
            })
            .collect();
        beco::plot::plot_srs(
            plan.frequency_hz(),
            &lines,
            args.kind.axis_label(),
            args.resolution.figure(path),
        )?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// The signals: a CSV's columns, or the joint angular acceleration of a flight record
/// (as recorded: no bias removal, no taper).
fn load(args: &Args) -> Result<TimeHistory> {
    let format = RecordFormat::from_path(&args.file);
    if format == Some(RecordFormat::Uff) && args.spec.is_none() {
        return uff_histories(args);
    }
    if !matches!(
        format,
        Some(RecordFormat::Mcap | RecordFormat::Wav | RecordFormat::Uff)
    ) {
        return Ok(TimeHistory::load(&args.file)?);
    }
    let spec = args.spec.as_ref().ok_or_else(|| {
        UsageError(format!(
            "{}: a flight record needs --spec SPEC (its sensors give the joint's θ̈)",
            args.file.display()
        ))
    })?;
    let model = load_model(spec, false)?;
    let joint = model.joints()[model.resolve_point(&args.joint)?].id;
    let record = read_record(&args.file, &args.reading.options(Some(&model))?)?;
    super::warn_problems(&record);
    let series = convert::joint_acceleration(&record, &model, joint)?;
    let times = &series.times_ns;
    if times.len() < 2 {
        return Err(UsageError(format!(
            "{}: {} sample(s) of θ̈{joint}; a spectrum needs at least 2",
            args.file.display(),
            times.len()
        ))
        .into());
    }
    let dt_s = (times[times.len() - 1] - times[0]) as f64 / (times.len() - 1) as f64 * 1e-9;
    Ok(TimeHistory {
        start_s: times[0] as f64 * 1e-9,
        dt_s,
        names: vec![series.column_name()],
        columns: vec![series.accel_rad_s2],
    })
}

/// The time histories of a universal file, as signals (each in its own unit); they
/// must share their time base.
fn uff_histories(args: &Args) -> Result<TimeHistory> {
    let record = read_record(&args.file, &ReadOptions::default())?;
    let Some(first) = record.channels.first() else {
        return Err(UsageError(format!(
            "{}: no time history (dataset 58 of function type 1) in the file",
            args.file.display()
        ))
        .into());
    };
    if let Some(other) = record
        .channels
        .iter()
        .find(|c| c.times_ns != first.times_ns)
    {
        return Err(UsageError(format!(
            "{}: `{}` and `{}` have different time bases; give one time base per file",
            args.file.display(),
            first.name,
            other.name
        ))
        .into());
    }
    let times = &first.times_ns;
    if times.len() < 2 {
        return Err(UsageError(format!(
            "{}: {} sample(s); a spectrum needs at least 2",
            args.file.display(),
            times.len()
        ))
        .into());
    }
    Ok(TimeHistory {
        start_s: times[0] as f64 * 1e-9,
        dt_s: (times[times.len() - 1] - times[0]) as f64 / (times.len() - 1) as f64 * 1e-9,
        names: record.channels.iter().map(|c| c.name.clone()).collect(),
        columns: record.channels.iter().map(|c| c.values.clone()).collect(),
    })
}

/// The natural frequencies: the list given, or octave fractions between the bounds.
fn frequencies(args: &Args, settings: &SrsSettings) -> Result<Vec<f64>> {
    if let Some(list) = &args.freqs {
        return list
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>().map_err(|_| {
                    UsageError(format!("--freqs: `{s}` is not a frequency in Hz")).into()
                })
            })
            .collect();
    }
    Ok(settings.frequencies_hz()?)
}

fn maximax(args: &Args, srs: &Srs) -> Vec<f64> {
    srs.spectra(args.kind.srs_type()).overall.maximax()
}

/// What was computed, for the table's heading.
fn describe(args: &Args, plan: &SrsPlan) -> String {
    let f = plan.frequency_hz();
    let grid = match &args.freqs {
        Some(_) => format!("{} given frequencies", f.len()),
        None => format!(
            "1/{} octave, {} frequencies from {} Hz to {:.6} Hz",
            args.srs.octave,
            f.len(),
            f[0],
            f[f.len() - 1]
        ),
    };
    let mut text = format!(
        "SRS of {}: {} maximax (primary and residual), Q = {}, {grid}, dt = {} s",
        args.file.display(),
        args.kind.name(),
        args.srs.q,
        plan.dt_s()
    );
    if plan.upsampling() > 1 {
        let _ = write!(text, ", upsampled ×{}", plan.upsampling());
    }
    text
}

fn table(args: &Args, plan: &SrsPlan, names: &[String], spectra: &[Srs]) -> String {
    let mut out = describe(args, plan) + "\n";
    let _ = write!(out, "{:>14}", "frequency_hz");
    for name in names {
        let _ = write!(out, " {name:>14}");
    }
    out.push('\n');
    let columns: Vec<Vec<f64>> = spectra.iter().map(|s| maximax(args, s)).collect();
    for (i, f) in plan.frequency_hz().iter().enumerate() {
        let _ = write!(out, "{f:>14.4}");
        for column in &columns {
            let _ = write!(out, " {:>14.6e}", column[i]);
        }
        out.push('\n');
    }
    out
}

fn csv(args: &Args, plan: &SrsPlan, names: &[String], spectra: &[Srs]) -> String {
    let columns: Vec<Vec<f64>> = spectra.iter().map(|s| maximax(args, s)).collect();
    let columns: Vec<(&str, &[f64])> = names
        .iter()
        .zip(&columns)
        .map(|(name, column)| (name.as_str(), column.as_slice()))
        .collect();
    beco::io::csv::table(
        beco::schema::FREQUENCY_COLUMN,
        plan.frequency_hz(),
        &columns,
    )
}

fn peaks_json(peaks: &Peaks) -> serde_json::Value {
    json!({
        "maximax": peaks.maximax(),
        "positive": peaks.positive,
        "negative": peaks.negative,
    })
}

fn to_json(args: &Args, plan: &SrsPlan, names: &[String], spectra: &[Srs]) -> serde_json::Value {
    let signals: Vec<serde_json::Value> = names
        .iter()
        .zip(spectra)
        .map(|(name, srs)| {
            let s = srs.spectra(args.kind.srs_type());
            json!({
                "name": name,
                "maximax": s.overall.maximax(),
                "positive": s.overall.positive,
                "negative": s.overall.negative,
                "primary": peaks_json(&s.primary),
                "residual": peaks_json(&s.residual),
            })
        })
        .collect();
    json!({
        "file": args.file.display().to_string(),
        "type": args.kind.name(),
        "q": args.srs.q,
        "dt_s": plan.dt_s(),
        "upsampling": plan.upsampling(),
        "negative_is": "the magnitude of the most negative value",
        "frequency_hz": plan.frequency_hz(),
        "signals": signals,
    })
}
