//! `beco replay RECORD`: what a flight record holds (channels, schema, rates, start,
//! duration, problems) and, with a spec, the angular acceleration of each sensor joint.

use super::{load_model, UsageError};
use anyhow::Result;
use beco::flight::{
    self, csv, format_seconds, FlightRecord, JointSeries, McapWriter, ReadOptions, RecordFormat,
    SampleTimes,
};
use beco::model::Model;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Flight record: .mcap, .wav, .csv, or a universal file (.uff/.unv, dataset 58/58b).
    record: PathBuf,
    /// Model spec whose [[sensors]] convert the channels to joint angular acceleration.
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Output format of the summary (write CSV with --out FILE.csv).
    #[arg(long, value_enum, default_value_t = SummaryFormat::Table)]
    format: SummaryFormat,
    /// Write the result: FILE.csv (time_s, then θ̈ of each joint; without a spec, the
    /// channels), FILE.mcap (the channels as beco.Sample, and θ̈ on /derived/thetaN_ddot)
    /// or FILE.uff (universal file dataset 58: θ̈ of each joint, or the channels).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    #[command(flatten)]
    reading: super::RecordArgs,
    /// Write universal files as binary 58b (little endian, IEEE 754) rather than ASCII 58.
    #[arg(long)]
    binary_uff: bool,
    /// Time of the first WAV sample, in seconds.
    #[arg(
        long,
        value_name = "S",
        default_value = "0",
        allow_hyphen_values = true
    )]
    start_time: String,
}

/// The formats of the summary (a record's samples are written with `--out`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SummaryFormat {
    Table,
    Json,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(out) = &args.out {
        let inputs: Vec<PathBuf> = std::iter::once(args.record.clone())
            .chain(args.spec.clone())
            .collect();
        super::check_outputs(&[(out.clone(), "--out".into())], &inputs)?;
    }
    let model = args
        .spec
        .as_ref()
        .map(|p| load_model(p, true))
        .transpose()?;
    let options = read_options(&args, model.as_ref())?;
    let record = flight::read_record(&args.record, &options)?;
    let series = match &model {
        Some(model) => flight::joint_accelerations(&record, model)?,
        None => Vec::new(),
    };
    if let Some(out) = &args.out {
        write_output(out, &record, model.as_ref(), &series, args.binary_uff)?;
    }
    let text = match args.format {
        SummaryFormat::Json => serde_json::to_string_pretty(&to_json(&record, &series))? + "\n",
        SummaryFormat::Table => table(&record, &series),
    };
    print!("{text}");
    if let Some(out) = &args.out {
        eprintln!("beco: wrote {}", out.display());
    }
    Ok(())
}

fn read_options(args: &Args, model: Option<&Model>) -> Result<ReadOptions> {
    let start_time_ns = csv::parse_seconds_ns(args.start_time.trim()).ok_or_else(|| {
        UsageError(format!(
            "--start-time {}: not a time in seconds",
            args.start_time
        ))
    })?;
    let options = ReadOptions {
        start_time_ns,
        ..args.reading.options(model)?
    };
    let is_wav = RecordFormat::from_path(&args.record) == Some(RecordFormat::Wav);
    if is_wav && options.channel_names.is_empty() {
        return Err(UsageError(
            "a WAV record needs its channel names: --channels ch12,ch11 (or --spec)".into(),
        )
        .into());
    }
    Ok(options)
}

fn write_output(
    out: &Path,
    record: &FlightRecord,
    model: Option<&Model>,
    series: &[JointSeries],
    binary_uff: bool,
) -> Result<()> {
    match RecordFormat::from_path(out) {
        Some(RecordFormat::Csv) if series.is_empty() => {
            csv::write_csv(out, &csv::record_table(record)?)?
        }
        Some(RecordFormat::Csv) => csv::write_csv(out, &series_table(record, series)?)?,
        Some(RecordFormat::Mcap) => write_mcap(out, record, model, series)?,
        Some(RecordFormat::Uff) => write_uff(out, record, series, binary_uff)?,
        _ => {
            return Err(UsageError(format!(
                "--out {}: expected FILE.csv, FILE.mcap or FILE.uff",
                out.display()
            ))
            .into())
        }
    }
    Ok(())
}

/// θ̈ of each joint (rad/s², at the joint about the roll axis), or without a spec the
/// channels (in their units), as dataset 58 time responses from the record's first
/// sample; a channel must be evenly sampled.
fn write_uff(
    out: &Path,
    record: &FlightRecord,
    series: &[JointSeries],
    binary: bool,
) -> Result<()> {
    use beco::flight::uff::{self, Axis, Function, DATA_ACCELERATION, DIRECTION_ROLL};
    let origin_ns = record.start_ns().unwrap_or(0);
    let flight = record.flight.flight.clone().unwrap_or_default();
    let even = |name: &str, times_ns: &[i64]| -> Result<(f64, f64)> {
        let dt_ns = flight::median_interval_ns(times_ns)
            .ok_or_else(|| anyhow::anyhow!("{name}: fewer than two samples"))?;
        let uniform = times_ns
            .windows(2)
            .all(|w| ((w[1] - w[0]) - dt_ns).abs() <= 1);
        anyhow::ensure!(
            uniform,
            "{}: {name} is not evenly sampled; a universal file needs even spacing (write MCAP)",
            record.source
        );
        Ok(((times_ns[0] - origin_ns) as f64 * 1e-9, dt_ns as f64 * 1e-9))
    };
    let mut functions = Vec::new();
    if series.is_empty() {
        for c in &record.channels {
            let (start_s, dt_s) = even(&c.name, &c.times_ns)?;
            let units = c.unit.as_deref().unwrap_or("g");
            let axis = Axis::new(DATA_ACCELERATION, &c.name, units);
            functions.push(Function::time_response(
                &c.name,
                axis,
                start_s,
                dt_s,
                c.values.clone(),
            ));
        }
    } else {
        for s in series {
            let name = s.column_name();
            let (start_s, dt_s) = even(&name, &s.times_ns)?;
            let axis = Axis::new(DATA_ACCELERATION, &s.name, beco::schema::ACCELERATION_LABEL);
            functions.push(
                Function::time_response(&name, axis, start_s, dt_s, s.accel_rad_s2.clone())
                    .at(i64::from(s.joint.number()), DIRECTION_ROLL),
            );
        }
    }
    let functions: Vec<Function> = functions
        .into_iter()
        .map(|f| f.with_load_case_name(&flight))
        .collect();
    let encoding = if binary {
        uff::Encoding::Binary
    } else {
        uff::Encoding::Ascii
    };
    uff::write_uff(out, &functions, encoding)?;
    Ok(())
}

/// time_s (from the record's first sample) and one column per joint.
fn series_table<'a>(record: &FlightRecord, series: &'a [JointSeries]) -> Result<csv::Table<'a>> {
    let first = &series[0];
    if let Some(other) = series.iter().find(|s| s.times_ns != first.times_ns) {
        anyhow::bail!(
            "{}: {} and {} have different time bases: write MCAP instead of CSV",
            record.source,
            first.name,
            other.name
        );
    }
    Ok(csv::Table {
        times_ns: &first.times_ns,
        origin_ns: record.start_ns().unwrap_or(0),
        columns: series
            .iter()
            .map(|s| (s.column_name(), s.accel_rad_s2.as_slice()))
            .collect(),
    })
}

/// The record's channels (on their topics; CSV and WAV channels on the spec's sensor
/// topic, or `/NAME`) and the derived joints.
fn write_mcap(
    out: &Path,
    record: &FlightRecord,
    model: Option<&Model>,
    series: &[JointSeries],
) -> Result<()> {
    let spec_text = model.map(|m| m.spec_text()).or(record.spec_text.as_deref());
    let mut writer = McapWriter::create(out, spec_text, &record.flight)?;
    for channel in &record.channels {
        let topic = channel.topic.clone().unwrap_or_else(|| {
            model
                .and_then(|m| m.sensors().iter().find(|s| s.name == channel.name))
                .map_or_else(|| format!("/{}", channel.name), |s| s.topic.clone())
        });
        if series.iter().any(|s| s.topic() == topic) {
            continue; // a derived channel of an earlier run, derived anew below
        }
        let id = writer.add_channel(&topic, channel.unit.as_deref().unwrap_or("g"))?;
        writer.write_samples(id, SampleTimes::Stamps(&channel.times_ns), &channel.values)?;
    }
    for s in series {
        let id = writer.add_channel(&s.topic(), "rad/s^2")?;
        writer.write_samples(id, SampleTimes::Stamps(&s.times_ns), &s.accel_rad_s2)?;
    }
    writer.finish()?;
    Ok(())
}

fn seconds(time_ns: Option<i64>) -> Value {
    time_ns.map_or(Value::Null, |t| json!(t as f64 / 1e9))
}

fn to_json(record: &FlightRecord, series: &[JointSeries]) -> Value {
    let channels: Vec<Value> = record
        .channels
        .iter()
        .map(|c| {
            json!({
                "name": c.name, "topic": c.topic, "schema": c.schema, "unit": c.unit,
                "samples": c.len(), "sample_rate_hz": c.sample_rate_hz(),
                "start_s": seconds(c.start_ns()),
                "duration_s": c.start_ns().zip(c.end_ns()).map(|(a, b)| (b - a) as f64 / 1e9),
            })
        })
        .collect();
    let problems: Vec<Value> = record
        .problems
        .iter()
        .map(|p| json!({"kind": p.kind.name(), "channel": p.channel, "time_s": seconds(p.time_ns), "message": p.message}))
        .collect();
    let derived: Vec<Value> = series
        .iter()
        .map(|s| {
            json!({
                "joint": s.joint, "name": s.column_name(), "topic": s.topic(), "unit": "rad/s^2",
                "sensors": s.sensors, "resampled": s.resampled, "samples": s.times_ns.len(),
                "start_s": seconds(s.times_ns.first().copied()),
                "peak_abs_rad_s2": peak_abs(&s.accel_rad_s2),
            })
        })
        .collect();
    json!({
        "record": record.source, "format": record.format.name(), "read_mode": record.read_mode,
        "partial": record.partial, "flight": record.flight.to_map(),
        "start_s": seconds(record.start_ns()),
        "duration_s": record.start_ns().zip(record.end_ns()).map(|(a, b)| (b - a) as f64 / 1e9),
        "channels": channels,
        "other_channels": record.other_channels.iter().map(|c| json!({
            "topic": c.topic, "schema": c.schema, "message_encoding": c.message_encoding, "messages": c.message_count,
        })).collect::<Vec<_>>(),
        "metadata": record.metadata.iter().map(|m| json!({"name": m.name, "metadata": m.metadata})).collect::<Vec<_>>(),
        "attachments": record.attachments.iter().map(|a| json!({
            "name": a.name, "media_type": a.media_type, "bytes": a.size_bytes,
        })).collect::<Vec<_>>(),
        "problems": problems,
        "derived": derived,
    })
}

fn peak_abs(values: &[f64]) -> f64 {
    values.iter().fold(0.0, |m, v| m.max(v.abs()))
}

fn table(record: &FlightRecord, series: &[JointSeries]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "Record {} ({}, {} read)",
        record.source,
        record.format.name(),
        record.read_mode
    );
    if record.partial {
        let _ = writeln!(
            t,
            "PARTIAL RECORD: the file is damaged; only the data before the damage are used"
        );
    }
    let flight = record.flight.to_map();
    if !flight.is_empty() {
        let items: Vec<String> = flight.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let _ = writeln!(t, "Flight: {}", items.join(", "));
    }
    let _ = writeln!(
        t,
        "\n{:<16} {:<12} {:<6} {:>10} {:>12} {:>16} {:>12}",
        "channel", "schema", "unit", "samples", "rate (Hz)", "start (s)", "duration (s)"
    );
    for c in &record.channels {
        let duration = c
            .start_ns()
            .zip(c.end_ns())
            .map_or(String::new(), |(a, b)| format_seconds(b - a));
        let _ = writeln!(
            t,
            "{:<16} {:<12} {:<6} {:>10} {:>12} {:>16} {:>12}",
            c.name,
            c.schema,
            c.unit.as_deref().unwrap_or("?"),
            c.len(),
            c.sample_rate_hz().map_or("-".into(), |r| format!("{r:.3}")),
            c.start_ns().map_or("-".into(), format_seconds),
            duration
        );
    }
    for c in &record.other_channels {
        let _ = writeln!(
            t,
            "{:<16} (not read: schema {}, encoding {}, {} messages)",
            c.topic,
            c.schema.as_deref().unwrap_or("none"),
            c.message_encoding,
            c.message_count
        );
    }
    for a in &record.attachments {
        let _ = writeln!(
            t,
            "Attachment {} ({}, {} bytes)",
            a.name, a.media_type, a.size_bytes
        );
    }
    for m in record.metadata.iter().filter(|m| m.name != "flight") {
        let _ = writeln!(t, "Metadata {}: {:?}", m.name, m.metadata);
    }
    if record.problems.is_empty() {
        let _ = writeln!(t, "\nProblems: none");
    } else {
        let _ = writeln!(t, "\nProblems:");
        for p in &record.problems {
            let _ = writeln!(t, "  - {p}");
        }
    }
    for s in series {
        let _ = writeln!(
            t,
            "\nJoint {}: {} from {} ({} samples{}), peak |θ̈| = {:.4} rad/s²",
            s.joint,
            s.column_name(),
            s.sensors.join(" + "),
            s.times_ns.len(),
            if s.resampled {
                ", interpolated onto a common time base"
            } else {
                ""
            },
            peak_abs(&s.accel_rad_s2)
        );
    }
    t
}
