//! What `beco qualify` leaves in its output folder: per flight a CSV and an MCAP of the
//! time histories and a plot; the specification's tables and plots; `summary.json`
//! and `report.md`. Every file is written atomically.

use super::monte_carlo::ChainSpread;
use super::qualify::{FlightAnalysis, Qualification};
use super::{PipelineError, Recovery};
use crate::flight::csv::{write_csv, Table};
use crate::flight::{FlightError, McapWriter, SampleTimes};
use crate::io::csv;
use crate::model::JointId;
use crate::plot::{
    plot_spec, plot_time_panels, FigureFile, PlotError, PlotFormat, SpecPlot, TimePanel, Trace,
};
use crate::schema;
use crate::shock::fourier_amplitude;
use crate::units::System;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A time history as written: CSV column, MCAP topic, unit.
pub struct Column {
    pub csv_name: String,
    pub topic: String,
    pub unit: &'static str,
    pub values: Vec<f64>,
}

/// A recovery's time histories: each output (θ̈ of a joint, torque of a spring)
/// measured and re-predicted, the torque, its 1σ and the band torque ∓ 1σ (which
/// Foxglove plots as two lines, `contrib/foxglove/beco.json`).
pub fn recovery_columns(recovery: &Recovery) -> Vec<Column> {
    let input = recovery.input_joint;
    let std = recovery.deconvolution.forcing_std;
    let band = vec![std; recovery.torque.len()];
    let lo: Vec<f64> = recovery.torque.iter().map(|t| t - std).collect();
    let hi: Vec<f64> = recovery.torque.iter().map(|t| t + std).collect();
    let mut columns = Vec::new();
    for output in &recovery.outputs {
        columns.push(column(
            output.column_name(),
            schema::topic(schema::DERIVED, &output.name),
            output.unit,
            &output.measured,
        ));
        columns.push(column(
            output.predicted_column_name(),
            schema::topic(schema::DERIVED, &schema::predicted(&output.name)),
            output.unit,
            &output.predicted,
        ));
    }
    let units = recovery.units;
    for (part, values) in [
        (None, &recovery.torque),
        (Some("std"), &band),
        (Some("lo"), &lo),
        (Some("hi"), &hi),
    ] {
        let name = torque_column(input, part, units);
        columns.push(column(
            name.clone(),
            schema::topic(schema::DERIVED, &name),
            units.torque_label(),
            values,
        ));
    }
    columns
}

/// The parts of the recovered torque's band, in the order they are written: its 1σ,
/// torque ∓ 1σ, and with a Monte Carlo the model's σ, the model's mean − nominal and
/// `√(model² + noise²)`.
pub const TORQUE_BAND: [&str; 6] = ["std", "lo", "hi", "model_std", "model_bias", "total_std"];

/// The column (and topic) name of the torque recovered at joint `input`, or of `part`
/// of its band ([`TORQUE_BAND`]), in `units`: `torque_41_in_lb`, `torque_41_std_in_lb`,
/// `torque_41_lo_n_m`.
pub fn torque_column(input: JointId, part: Option<&str>, units: System) -> String {
    let stem = schema::joint_torque(input);
    match part {
        None => schema::torque_column(&stem, units),
        Some(part) => schema::torque_column(&format!("{stem}_{part}"), units),
    }
}

/// The recovered torque's column, when `names` are a recovered torque's columns as
/// [`torque_column`] names them: the torque, then one or more parts of its band.
pub fn recovered_torque_column(names: &[String]) -> Option<&str> {
    let (torque, band) = names.split_first()?;
    let (stem, units) = System::split_torque_name(torque)?;
    let input: JointId = stem.strip_prefix("torque_")?.parse().ok()?;
    let is_band = |name: &String| {
        TORQUE_BAND
            .iter()
            .any(|part| torque_column(input, Some(part), units) == *name)
    };
    (!band.is_empty() && band.iter().all(is_band)).then_some(torque.as_str())
}

fn column(csv_name: String, topic: String, unit: &'static str, values: &[f64]) -> Column {
    Column {
        csv_name,
        topic,
        unit,
        values: values.to_vec(),
    }
}

/// The time histories of one flight, in the order they are written: the recovery's,
/// then the target's, then the truth where known.
pub fn flight_columns(flight: &FlightAnalysis, target_field_joint: JointId) -> Vec<Column> {
    let input = flight.recovery.input_joint;
    let mut columns = recovery_columns(&flight.recovery);
    let field = schema::joint_acceleration(target_field_joint);
    let field_column = schema::joint_acceleration_column(target_field_joint);
    columns.push(column(
        schema::prefixed(schema::TARGET, &field_column),
        schema::topic(schema::TARGET, &field),
        schema::ACCELERATION_LABEL,
        &flight.carried.accel_rad_s2,
    ));
    for (name, values) in &flight.carried.spring_torques {
        let stem = name.trim_end_matches("_in_lb").trim_end_matches("_n_m");
        columns.push(column(
            schema::prefixed(schema::TARGET, name),
            schema::topic(schema::TARGET, stem),
            flight.carried.units.torque_label(),
            values,
        ));
    }
    if let Some(truth) = &flight.truth {
        let units = flight.recovery.units;
        let torque = torque_column(input, None, units);
        columns.push(column(
            schema::prefixed(schema::TRUTH, &torque),
            schema::topic(schema::TRUTH, &torque),
            units.torque_label(),
            &truth.torque,
        ));
        columns.push(column(
            schema::prefixed(
                schema::TRUTH,
                &schema::prefixed(schema::TARGET, &field_column),
            ),
            schema::topic(schema::TRUTH, &schema::prefixed(schema::TARGET, &field)),
            schema::ACCELERATION_LABEL,
            &truth.carried.accel_rad_s2,
        ));
    }
    columns
}

/// Writes `columns` at `times_ns` as CSV (`time_s` from the first sample).
pub fn write_columns_csv(
    path: &Path,
    times_ns: &[i64],
    columns: &[Column],
) -> Result<(), FlightError> {
    let table = Table {
        times_ns,
        origin_ns: times_ns.first().copied().unwrap_or(0),
        columns: columns
            .iter()
            .map(|c| (c.csv_name.clone(), c.values.as_slice()))
            .collect(),
    };
    write_csv(path, &table)
}

/// Writes `columns` at `times_ns` as `beco.Sample` channels of an MCAP file, with the
/// spec attached and the flight metadata.
pub fn write_columns_mcap(
    path: &Path,
    times_ns: &[i64],
    columns: &[Column],
    spec_text: Option<&str>,
    flight: &crate::flight::FlightMetadata,
) -> Result<(), FlightError> {
    let mut writer = McapWriter::create(path, spec_text, flight)?;
    for column in columns {
        let id = writer.add_channel(&column.topic, column.unit)?;
        writer.write_samples(id, SampleTimes::Stamps(times_ns), &column.values)?;
    }
    writer.finish()
}

/// A flight's histories: θ̈ measured and re-predicted, the target's field-joint
/// transient, the recovered torque with its band (and the truth where known), and the
/// band where it can be seen (the error against the truth where known).
pub fn plot_flight(
    figure: FigureFile<'_>,
    flight: &FlightAnalysis,
    field_joint: JointId,
) -> Result<(), PlotError> {
    let recovery = &flight.recovery;
    let times: Vec<f64> = (0..recovery.times_ns.len())
        .map(|n| recovery.time_s(n))
        .collect();
    let band = vec![recovery.deconvolution.forcing_std; times.len()];
    let trace = Trace::new;
    let output = recovery.primary();
    let mut torque = vec![Trace {
        band: Some(&band),
        ..trace("recovered", &times, &recovery.torque)
    }];
    let mut target = vec![trace(
        "from recovered torque",
        &times,
        &flight.carried.accel_rad_s2,
    )];
    let error: Option<Vec<f64>> = flight.truth.as_ref().map(|truth| {
        let pairs = recovery.torque.iter().zip(&truth.torque);
        pairs.map(|(r, t)| r - t).collect()
    });
    if let Some(truth) = &flight.truth {
        torque.push(trace("true", &times, &truth.torque));
        target.push(trace(
            "from true torque",
            &times,
            &truth.carried.accel_rad_s2,
        ));
    }
    let panels = [
        TimePanel {
            title: format!(
                "{}: {} measured and re-predicted",
                flight.name,
                output.label()
            ),
            y_label: format!("{}, {}", output.quantity, output.display_unit()),
            traces: vec![
                trace("measured", &times, &output.measured),
                trace("re-predicted", &times, &output.predicted),
            ],
        },
        TimePanel {
            title: format!("target field joint θ̈{field_joint}"),
            y_label: "angular acceleration, rad/s²".into(),
            traces: target,
        },
        TimePanel {
            title: format!("recovered torque at joint {}", recovery.input_joint),
            y_label: format!("torque change, {}", recovery.units.torque_display()),
            traces: torque,
        },
        super::recover::band_panel(recovery, &times, &band, error.as_deref()),
    ];
    plot_time_panels(figure, &panels)
}

/// A file name stem for a flight: its record's file stem.
pub fn flight_stem(flight: &FlightAnalysis) -> String {
    flight.stem.clone()
}

/// Path of a flight's output with this extension under `dir`.
fn flight_path(dir: &Path, flight: &FlightAnalysis, extension: &str) -> PathBuf {
    dir.join(format!("{}.{extension}", flight_stem(flight)))
}

/// Every file [`write_flight`] writes for a flight, so that they can be checked against
/// the inputs before anything is written.
fn flight_paths(dir: &Path, flight: &FlightAnalysis, plots: PlotFormat) -> Vec<PathBuf> {
    let mut paths = vec![
        flight_path(dir, flight, "csv"),
        flight_path(dir, flight, "mcap"),
        flight_path(dir, flight, "fourier.csv"),
    ];
    paths.extend(plots.extension().map(|ext| flight_path(dir, flight, ext)));
    paths
}

/// What the run was given, for the summary and the report.
#[derive(Debug, Clone)]
pub struct RunInputs {
    pub source_spec: PathBuf,
    pub target_spec: PathBuf,
    /// Every option of the run as `name = value`, in the order to print them.
    pub options: Vec<(String, String)>,
    /// Records that could not be used, with the reason.
    pub failures: Vec<(PathBuf, String)>,
    /// Which figures to draw (none for a headless run).
    pub plots: PlotFormat,
}

/// Writes every output of a qualification run under `dir`; returns the files written.
pub fn write_run(
    dir: &Path,
    flights: &[FlightAnalysis],
    qualification: &Qualification,
    inputs: &RunInputs,
    target_field_joint: JointId,
) -> Result<Vec<PathBuf>, PipelineError> {
    let flights_dir = dir.join("flights");
    crate::io::create_dir_all(&flights_dir)?;
    let records: Vec<PathBuf> = flights.iter().map(|f| f.path.clone()).collect();
    for flight in flights {
        for path in flight_paths(&flights_dir, flight, inputs.plots) {
            crate::io::check_not_input(&path, &records)?;
        }
    }
    let mut written = Vec::new();
    for flight in flights {
        written.extend(write_flight(
            &flights_dir,
            flight,
            target_field_joint,
            inputs.plots,
        )?);
    }
    written.extend(write_spec(
        dir,
        flights,
        qualification,
        inputs.plots,
        target_field_joint,
    )?);
    written.extend(super::stages::write_transient_files(
        dir,
        &qualification.transient,
        &super::stages::TransientFiles {
            unit: super::stages::LevelUnit::rad_s2(),
            plots: inputs.plots,
            binary_uff: false,
            node: i64::from(target_field_joint.number()),
            name: "qualification test transient",
        },
    )?);
    if let Some(spread) = &qualification.model_uncertainty {
        written.push(write_monte_carlo_csv(dir, qualification, spread)?);
    }
    let summary = dir.join("summary.json");
    let json = summary_json(flights, qualification, inputs);
    let text = serde_json::to_string_pretty(&json).expect("a JSON value serializes");
    crate::io::write_bytes(&summary, text.as_bytes())?;
    written.push(summary);
    let report = dir.join("report.md");
    let markdown = report_markdown(flights, qualification, inputs, target_field_joint);
    crate::io::write_bytes(&report, markdown.as_bytes())?;
    written.push(report);
    written.push(super::report_html::write_report_html(
        dir, &markdown, flights, inputs,
    )?);
    // Flights of an earlier run into this folder that this run does not have.
    crate::io::remove_previous(&flights_dir, &written)?;
    Ok(written)
}

fn write_flight(
    dir: &Path,
    flight: &FlightAnalysis,
    field_joint: JointId,
    plots: PlotFormat,
) -> Result<Vec<PathBuf>, PipelineError> {
    let (csv, mcap) = (
        flight_path(dir, flight, "csv"),
        flight_path(dir, flight, "mcap"),
    );
    let columns = flight_columns(flight, field_joint);
    let times = &flight.recovery.times_ns;
    write_columns_csv(&csv, times, &columns)?;
    let spec_text = flight.record.spec_text.as_deref();
    write_columns_mcap(&mcap, times, &columns, spec_text, &flight.record.flight)?;
    let mut written = vec![csv, mcap];
    if let Some(extension) = plots.extension() {
        let figure = flight_path(dir, flight, extension);
        plot_flight(plots.figure(&figure), flight, field_joint)?;
        written.push(figure);
    }
    let fourier = flight_path(dir, flight, "fourier.csv");
    let recovery = &flight.recovery;
    let output = recovery.primary();
    write_fourier(
        &fourier,
        recovery.dt_s,
        &[
            (output.column_name(), &output.measured),
            (
                torque_column(recovery.input_joint, None, recovery.units),
                &recovery.torque,
            ),
            (
                schema::prefixed(
                    schema::TARGET,
                    &schema::joint_acceleration_column(field_joint),
                ),
                &flight.carried.accel_rad_s2,
            ),
        ],
    )?;
    written.push(fourier);
    Ok(written)
}

/// Fourier amplitude spectra (rectangular window over the whole history, no padding,
/// `2|X_k|/N`) of equally long histories, one column each.
pub(super) fn write_fourier(
    path: &Path,
    dt_s: f64,
    signals: &[(String, &Vec<f64>)],
) -> Result<(), PipelineError> {
    let spectra = signals
        .iter()
        .map(|(_, values)| fourier_amplitude(values, dt_s))
        .collect::<Result<Vec<_>, _>>()?;
    let columns: Vec<(&str, &[f64])> = signals
        .iter()
        .zip(&spectra)
        .map(|((name, _), s)| (name.as_str(), s.amplitude.as_slice()))
        .collect();
    let text = csv::table(schema::FREQUENCY_COLUMN, &spectra[0].frequency_hz, &columns);
    Ok(crate::io::write_bytes(path, text.as_bytes())?)
}

/// `spec.csv` (every spectrum at the spec frequencies) and `spec.svg`.
fn write_spec(
    dir: &Path,
    flights: &[FlightAnalysis],
    qualification: &Qualification,
    plots: PlotFormat,
    field_joint: JointId,
) -> Result<Vec<PathBuf>, PipelineError> {
    let spec = &qualification.specification;
    let transient = &qualification.transient;
    let line = spec.line_levels();
    let band = |db: f64| -> Vec<f64> { line.iter().map(|v| v * 10f64.powf(db / 20.0)).collect() };
    let mut columns: Vec<(String, Vec<f64>)> = flights
        .iter()
        .map(|f| {
            (
                schema::column(
                    &schema::spectrum(&flight_stem(f)),
                    schema::ACCELERATION_SUFFIX,
                ),
                f.srs_rad_s2.clone(),
            )
        })
        .collect();
    for f in flights {
        if let Some(truth) = &f.truth {
            columns.push((
                schema::column(
                    &schema::prefixed(schema::TRUTH, &schema::spectrum(&flight_stem(f))),
                    schema::ACCELERATION_SUFFIX,
                ),
                truth.srs_rad_s2.clone(),
            ));
        }
    }
    columns.extend([
        ("maximum_rad_s2".to_string(), spec.maximum.clone()),
        ("envelope_rad_s2".to_string(), spec.envelope.clone()),
        ("level_rad_s2".to_string(), spec.level.clone()),
        ("spec_rad_s2".to_string(), line.clone()),
        (
            "spec_low_rad_s2".to_string(),
            band(transient.tolerance_low_db),
        ),
        (
            "spec_high_rad_s2".to_string(),
            band(transient.tolerance_high_db),
        ),
        ("transient_srs_rad_s2".to_string(), transient.srs.clone()),
    ]);
    if let Some(truth) = &qualification.truth {
        columns.push((
            "truth_level_rad_s2".to_string(),
            truth.specification.level.clone(),
        ));
        columns.push((
            "truth_spec_rad_s2".to_string(),
            truth.specification.line_levels(),
        ));
    }
    let table: Vec<(&str, &[f64])> = columns
        .iter()
        .map(|(name, values)| (name.as_str(), values.as_slice()))
        .collect();
    let text = csv::table(
        schema::FREQUENCY_COLUMN,
        &qualification.frequency_hz,
        &table,
    );
    let spec_csv = dir.join("spec.csv");
    crate::io::write_bytes(&spec_csv, text.as_bytes())?;
    let mut written = vec![spec_csv];
    written.extend(write_stage_tables(
        dir,
        flights,
        qualification,
        &columns,
        field_joint,
    )?);
    let Some(extension) = plots.extension() else {
        return Ok(written);
    };
    let figure = dir.join(format!("spec.{extension}"));
    let named: Vec<(String, Vec<f64>)> = flights
        .iter()
        .map(|f| (f.name.clone(), f.srs_rad_s2.clone()))
        .collect();
    let y_label = format!(
        "SRS of field-joint angular acceleration, rad/s² (Q = {})",
        qualification.spectrum.options.q
    );
    let plot = SpecPlot {
        flights: &named,
        band_db: (transient.tolerance_low_db, transient.tolerance_high_db),
        synthesized: Some(&transient.srs),
        y_label: &y_label,
    };
    plot_spec(spec, &plot, plots.figure(&figure))?;
    written.push(figure);
    Ok(written)
}

/// The stages' own tables, so that `beco envelope`, `beco spec` and `beco transient` run
/// on them reproduce this run: `srs.csv`, `envelope.csv`, `breakpoints.csv`, and every
/// spectrum of `spec.csv` as `spec.uff`.
fn write_stage_tables(
    dir: &Path,
    flights: &[FlightAnalysis],
    qualification: &Qualification,
    columns: &[(String, Vec<f64>)],
    field_joint: JointId,
) -> Result<Vec<PathBuf>, PipelineError> {
    use super::stages::{self, LevelUnit, SpectrumTable};
    let spec = &qualification.specification;
    let unit = LevelUnit::rad_s2();
    let table = SpectrumTable {
        frequency_hz: qualification.frequency_hz.clone(),
        names: flights.iter().map(flight_stem).collect(),
        spectra: flights.iter().map(|f| f.srs_rad_s2.clone()).collect(),
        unit: unit.clone(),
    };
    let envelope = crate::shock::Envelope {
        frequency_hz: spec.frequency_hz.clone(),
        flights: spec.flights,
        maximum: spec.maximum.clone(),
        kind: spec.kind,
        tolerance_factor: spec.tolerance_factor,
        envelope: spec.envelope.clone(),
        margin_db: spec.margin_db,
        level: spec.level.clone(),
    };
    let [srs, envelope_csv, breakpoints, uff] =
        ["srs.csv", "envelope.csv", "breakpoints.csv", "spec.uff"].map(|n| dir.join(n));
    stages::write_spectrum_table(&srs, &table)?;
    stages::write_envelope_table(&envelope_csv, &table, &envelope)?;
    stages::write_breakpoints(&breakpoints, &spec.line, &unit)?;
    let named: Vec<(String, &[f64])> = columns
        .iter()
        .map(|(n, v)| (n.clone(), v.as_slice()))
        .collect();
    let node = i64::from(field_joint.number());
    let q = qualification.transient.q;
    let functions = stages::spectrum_functions(&qualification.frequency_hz, &named, &unit, node, q);
    crate::flight::uff::write_uff(&uff, &functions, crate::flight::uff::Encoding::Ascii)?;
    Ok(vec![srs, envelope_csv, breakpoints, uff])
}

fn peak(values: &[f64]) -> f64 {
    values.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

fn flight_json(flight: &FlightAnalysis) -> serde_json::Value {
    let recovery = &flight.recovery;
    let deconvolution = &recovery.deconvolution;
    let springs: serde_json::Map<String, serde_json::Value> = flight
        .carried
        .spring_torques
        .iter()
        .map(|(name, values)| (name.clone(), peak(values).into()))
        .collect();
    let u = recovery.units.torque_suffix();
    json!({
        "flight": flight.name,
        "record": flight.path.display().to_string(),
        "samples": recovery.times_ns.len(),
        "dt_s": recovery.dt_s,
        "criterion": deconvolution.criterion,
        "lambda_relative": deconvolution.lambda_relative,
        "residual_rms_rad_s2": deconvolution.residual_rms,
        "noise_rms_rad_s2": deconvolution.noise_rms,
        "measured_peak_rad_s2": peak(&recovery.primary().measured),
        format!("torque_peak_{u}"): recovery.torque_peak(),
        format!("torque_std_{u}"): deconvolution.forcing_std,
        "target_accel_peak_rad_s2": flight.carried.accel_peak_rad_s2(),
        format!("target_spring_torque_peaks_{}", flight.carried.units.torque_suffix()): springs,
        "srs_rad_s2": flight.srs_rad_s2,
        "model_check": super::chain::model_check_json(flight.model_check.as_ref()),
        "truth": flight.truth.as_ref().map(|t| json!({
            "torque_relative_error": t.torque_relative_error,
            "target_accel_peak_rad_s2": t.carried.accel_peak_rad_s2(),
            "srs_rad_s2": t.srs_rad_s2,
        })),
    })
}

fn summary_json(
    flights: &[FlightAnalysis],
    qualification: &Qualification,
    inputs: &RunInputs,
) -> serde_json::Value {
    let spec = &qualification.specification;
    let transient = &qualification.transient;
    let (low, high) = transient.error_range_db();
    let options: serde_json::Map<String, serde_json::Value> = inputs
        .options
        .iter()
        .map(|(k, v)| (k.clone(), v.clone().into()))
        .collect();
    json!({
        "program": format!("beco {}", env!("CARGO_PKG_VERSION")),
        "source_spec": inputs.source_spec.display().to_string(),
        "target_spec": inputs.target_spec.display().to_string(),
        "options": options,
        "flights": flights.iter().map(flight_json).collect::<Vec<_>>(),
        "failures": inputs.failures.iter().map(|(path, reason)| json!({
            "record": path.display().to_string(), "error": reason,
        })).collect::<Vec<_>>(),
        "frequency_hz": qualification.frequency_hz,
        "specification": {
            "envelope": spec.kind.name(),
            "tolerance_factor": spec.tolerance_factor,
            "margin_db": spec.margin_db,
            "maximum_rad_s2": spec.maximum,
            "envelope_rad_s2": spec.envelope,
            "level_rad_s2": spec.level,
            "spec_rad_s2": spec.line_levels(),
            "breakpoints": spec.line.breakpoints.iter().map(|b| json!({
                "frequency_hz": b.frequency_hz, "level_rad_s2": b.level,
            })).collect::<Vec<_>>(),
        },
        "transient": {
            "dt_s": transient.dt_s,
            "samples": transient.accel.len(),
            "wavelets": transient.wavelets,
            "within_band": transient.within_band,
            "tolerance_db": [transient.tolerance_low_db, transient.tolerance_high_db],
            "error_db_range": [low, high],
            "error_db": transient.error_db,
            "peak_accel_rad_s2": transient.peak_accel,
            "peak_velocity_rad_s": transient.peak_velocity,
            "peak_displacement_rad": transient.peak_displacement,
            "final_velocity_rad_s": transient.velocity.last(),
            "final_displacement_rad": transient.displacement.last(),
            "shaker_limits": qualification.limits,
        },
        "monte_carlo": qualification.model_uncertainty.as_ref().map(monte_carlo_json),
        "model_against_flight": qualification.model_update.as_ref().map(|m| m.json()),
        "truth_comparison": qualification.truth.as_ref().map(|t| json!({
            "worst_db": t.worst_db(),
            "level_difference_db": t.level_difference_db,
            "spec_difference_db": t.line_difference_db,
            "truth_spec_rad_s2": t.specification.line_levels(),
        })),
    })
}

fn report_markdown(
    flights: &[FlightAnalysis],
    qualification: &Qualification,
    inputs: &RunInputs,
    field_joint: JointId,
) -> String {
    let mut md = String::new();
    let transient = &qualification.transient;
    let _ = writeln!(
        md,
        "# Qualification test derivation: BECO torsional transient at the field joint\n"
    );
    let _ = writeln!(
        md,
        "Made by `beco {}` from {} flight record(s): the BECO torque recovered from each \
         record with `{}`, applied at the gimbal block of `{}`, and the angular acceleration \
         at its field joint (joint {field_joint}) taken through shock response spectra to a \
         test specification and a shaker transient.\n",
        env!("CARGO_PKG_VERSION"),
        flights.len(),
        inputs.source_spec.display(),
        inputs.target_spec.display(),
    );
    if flights
        .iter()
        .any(|f| f.record.flight.extra.contains_key("synthetic"))
    {
        let _ = writeln!(md, "> **The records are synthetic** (made by `beco synth`, each says so in its metadata); they are not flight data.\n");
    }
    let figures = inputs.plots.extension();
    write_flight_table(&mut md, flights, figures.unwrap_or("csv"));
    for (path, reason) in &inputs.failures {
        let _ = writeln!(md, "- **Not used:** `{}`: {reason}", path.display());
    }
    if let Some(ext) = figures {
        let _ = writeln!(
            md,
            "\n![spectra, envelope, specification and test transient](spec.{ext})\n"
        );
    }
    if let Some(update) = &qualification.model_update {
        md.push_str(&update.markdown());
    }
    write_spec_section(&mut md, qualification);
    let _ = writeln!(md, "## Test transient\n");
    let (low, high) = transient.error_range_db();
    let _ = writeln!(
        md,
        "A sum of {} wavelets, {} samples at {:.1} µs ({:.3} s). Its SRS lies between {low:+.2} and \
         {high:+.2} dB of the specification (tolerance {:+.1}/{:+.1} dB): **{}**. Final velocity \
         {:.2e} rad/s and angle {:.2e} rad (zero by construction).\n",
        transient.wavelets.len(),
        transient.accel.len(),
        transient.dt_s * 1e6,
        transient.dt_s * transient.accel.len() as f64,
        transient.tolerance_low_db,
        transient.tolerance_high_db,
        if transient.within_band { "within the band at every frequency" } else { "NOT within the band" },
        transient.velocity.last().copied().unwrap_or(0.0),
        transient.displacement.last().copied().unwrap_or(0.0),
    );
    write_peaks_table(&mut md, qualification);
    if let Some(ext) = figures {
        let _ = writeln!(md, "\n![test transient](transient.{ext})\n");
    }
    write_truth_section(&mut md, qualification);
    if let Some(spread) = &qualification.model_uncertainty {
        write_monte_carlo_section(&mut md, flights, spread);
    }
    let _ = writeln!(md, "## Options\n");
    let _ = writeln!(md, "| option | value |\n|---|---|");
    for (name, value) in &inputs.options {
        let _ = writeln!(md, "| {name} | {value} |");
    }
    let plots = figures.map_or(String::new(), |ext| {
        format!("- `flights/*.{ext}`: the same as plots.\n")
    });
    let _ = writeln!(
        md,
        "\n## Files\n\n- `summary.json`: every number above.\n- `spec.csv`: the spectra, envelope, specification and band at each frequency.\n- `transient.csv`, `transient.mcap`: the test transient (acceleration, velocity, angle).\n- `flights/*.csv`, `flights/*.mcap`: per flight, the measured and re-predicted angular acceleration, the recovered torque and its 1σ band, the field-joint transient and the spring torques at the field joint (MCAP: `beco.Sample` channels, replayable in Foxglove).\n{plots}- `flights/*.fourier.csv`, `transient.fourier.csv`: Fourier amplitude spectra of the measured angular acceleration, the recovered torque, the field-joint transient and the test transient (rectangular window over the whole history, no padding; amplitude `2|X_k|/N`, so a sine of amplitude A at a bin frequency reads A).\n"
    );
    md
}

/// The flights' torque unit as the report prints it (in·lb with no flight).
fn torque_display(flights: &[FlightAnalysis]) -> &'static str {
    flights
        .first()
        .map_or(crate::units::System::InchPound, |f| f.recovery.units)
        .torque_display()
}

/// The flights table; the column of the error against the truth only when some flight
/// has its truth (no empty column).
fn write_flight_table(md: &mut String, flights: &[FlightAnalysis], ext: &str) {
    let _ = writeln!(md, "## Flights\n");
    let unit = torque_display(flights);
    let any_truth = flights.iter().any(|f| f.truth.is_some());
    let (truth_header, truth_rule) = if any_truth {
        (" torque error vs truth |", "---|")
    } else {
        ("", "")
    };
    let _ = writeln!(
        md,
        "| flight | λ / max\\|H\\|² | residual (rad/s² RMS) | noise (rad/s² RMS) | torque peak, signed ({unit}) | 1σ ({unit}) | field joint peak, signed (rad/s²) |{truth_header}\n|---|---|---|---|---|---|---|{truth_rule}"
    );
    for flight in flights {
        let d = &flight.recovery.deconvolution;
        let truth = match (&flight.truth, any_truth) {
            (Some(t), _) => format!(" {:.1} % |", 100.0 * t.torque_relative_error),
            (None, true) => " — |".to_string(),
            (None, false) => String::new(),
        };
        let _ = writeln!(
            md,
            "| [{}](flights/{}.{ext}) | {:.2e} ({}) | {:.2e} | {:.2e} | {:.0} | {:.0} | {:.3} |{truth}",
            flight.name,
            flight_stem(flight),
            d.lambda_relative,
            d.criterion,
            d.residual_rms,
            d.noise_rms,
            signed_peak(&flight.recovery.torque),
            d.forcing_std,
            signed_peak(&flight.carried.accel_rad_s2),
        );
    }
    let _ = writeln!(md);
}

fn write_spec_section(md: &mut String, qualification: &Qualification) {
    let spec = &qualification.specification;
    let _ = writeln!(md, "## Specification\n");
    let factor = spec.tolerance_factor.map_or(String::new(), |k| {
        format!(" (k = {k:.4} for {} flights)", spec.flights)
    });
    let _ = writeln!(
        md,
        "Maximax absolute-acceleration SRS of the field-joint transient, enveloped by the {}{factor}, plus {:+.1} dB margin, written as straight lines on log-log axes through these breakpoints:\n",
        spec.kind.describe(),
        spec.margin_db,
    );
    let _ = writeln!(
        md,
        "| frequency (Hz) | level (rad/s²) | slope to next (dB/octave) |\n|---|---|---|"
    );
    let slopes = spec.line.slopes_db_per_octave();
    for (i, b) in spec.line.breakpoints.iter().enumerate() {
        let slope = slopes.get(i).map_or(String::new(), |s| format!("{s:+.2}"));
        let _ = writeln!(md, "| {:.2} | {:.4} | {slope} |", b.frequency_hz, b.level);
    }
    let _ = writeln!(md);
}

/// The test transient's peaks, each against its shaker limit (with its unit) where one
/// was given; without any limit, no limit columns.
fn write_peaks_table(md: &mut String, qualification: &Qualification) {
    let transient = &qualification.transient;
    let limits = &qualification.limits;
    if limits.is_empty() {
        let _ = writeln!(md, "| quantity | peak |\n|---|---|");
    } else {
        let _ = writeln!(
            md,
            "| quantity | peak | shaker limit | verdict |\n|---|---|---|---|"
        );
    }
    for (quantity, unit, value) in [
        ("acceleration", "rad/s²", transient.peak_accel),
        ("velocity", "rad/s", transient.peak_velocity),
        ("displacement", "rad", transient.peak_displacement),
    ] {
        let limit = limits.iter().find(|l| l.quantity == quantity);
        let columns = match (limit, limits.is_empty()) {
            (_, true) => String::new(),
            (Some(l), false) => format!(
                " {:.4e} {unit} | {} |",
                l.limit,
                if l.pass { "pass" } else { "**exceeds**" }
            ),
            (None, false) => " not given | — |".to_string(),
        };
        let _ = writeln!(md, "| {quantity} | {value:.4e} {unit} |{columns}");
    }
    if limits.is_empty() {
        let _ = writeln!(
            md,
            "\nNo shaker limits were given (`--shaker-accel`, `--shaker-velocity`, `--shaker-displacement`)."
        );
    }
}

fn write_truth_section(md: &mut String, qualification: &Qualification) {
    let Some(truth) = &qualification.truth else {
        return;
    };
    let _ = writeln!(md, "## Check against the true torques\n");
    let _ = writeln!(
        md,
        "Every record carries its true torque, so the chain was run on the truth as well. The specification from recovered torques differs from the one from true torques by at most **{:.2} dB** (envelope plus margin: {:+.2} to {:+.2} dB; straight-line spec: {:+.2} to {:+.2} dB).\n",
        truth.worst_db(),
        min(&truth.level_difference_db),
        max(&truth.level_difference_db),
        min(&truth.line_difference_db),
        max(&truth.line_difference_db),
    );
}

/// The value of largest magnitude, with its sign (the BECO torque step is negative).
fn signed_peak(values: &[f64]) -> f64 {
    values
        .iter()
        .copied()
        .fold(0.0, |peak, v| if v.abs() > peak.abs() { v } else { peak })
}

fn monte_carlo_json(spread: &ChainSpread) -> serde_json::Value {
    json!({
        "samples": spread.model.samples,
        "failed": spread.model.failed,
        "first_failure": spread.model.first_failure,
        "target_sampled": spread.target_sampled,
        "worst_model_std_db": spread.model.worst_std_db(),
        "worst_noise_std_db": spread.noise.worst_std_db(),
        "model": spread.model,
        "noise": spread.noise,
        "total_std_db": spread.total_std_db,
        "torque": spread.torque,
    })
}

fn write_monte_carlo_section(md: &mut String, flights: &[FlightAnalysis], spread: &ChainSpread) {
    let _ = writeln!(md, "## Model uncertainty (Monte Carlo)\n");
    let _ = writeln!(
        md,
        "{} samples of the flown vehicle's model uncertainty{} (the spec's `[update]` posterior, else its `[uncertainty]`), each through recovery, carry, SRS and envelope; {} noise realizations through the nominal chain (the same λ).{}\n",
        spread.model.samples,
        if spread.target_sampled { " and the target's" } else { "" },
        spread.noise.samples,
        if spread.model.failed + spread.noise.failed > 0 {
            format!(
                " **{} model and {} noise samples failed** and are left out (first: {}).",
                spread.model.failed,
                spread.noise.failed,
                spread.model.first_failure.as_deref().or(spread.noise.first_failure.as_deref()).unwrap_or("")
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        md,
        "| flight | torque 1σ, noise ({unit}) | torque 1σ, model: peak / RMS ({unit}) | model mean − nominal, peak ({unit}) |\n|---|---|---|---|",
        unit = torque_display(flights)
    );
    for (flight, t) in flights.iter().zip(&spread.torque) {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {:.0} / {:.0} | {:.0} |",
            flight.name,
            t.noise_std,
            t.model_std_peak,
            t.model_std_rms,
            t.model_bias_peak()
        );
    }
    let worst = |values: &[f64]| {
        values
            .iter()
            .zip(&spread.frequency_hz)
            .fold(
                (0.0f64, f64::NAN),
                |(a, f), (&v, &g)| if v > a { (v, g) } else { (a, f) },
            )
    };
    let (model, model_at) = worst(&spread.model.std_db);
    let (noise, noise_at) = worst(&spread.noise.std_db);
    let (total, total_at) = worst(&spread.total_std_db);
    let _ = writeln!(
        md,
        "\nSpread of the specification level (envelope plus margin), 1σ in dB: model up to **{model:.2} dB** (at {model_at:.1} Hz), noise up to {noise:.2} dB (at {noise_at:.1} Hz), both up to {total:.2} dB (at {total_at:.1} Hz); per frequency in `monte_carlo.csv`.\n"
    );
}

/// The specification's spread per frequency: `monte_carlo.csv`.
fn write_monte_carlo_csv(
    dir: &Path,
    qualification: &Qualification,
    spread: &ChainSpread,
) -> Result<PathBuf, PipelineError> {
    let path = dir.join("monte_carlo.csv");
    let mut text = String::from(
        "frequency_hz,level_rad_s2,model_mean_db,model_std_db,model_p05_db,model_p95_db,noise_std_db,total_std_db\n",
    );
    for (j, f) in spread.frequency_hz.iter().enumerate() {
        let _ = writeln!(
            text,
            "{f:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            qualification.specification.level[j],
            spread.model.mean_db[j],
            spread.model.std_db[j],
            spread.model.p05_db[j],
            spread.model.p95_db[j],
            spread.noise.std_db[j],
            spread.total_std_db[j]
        );
    }
    crate::io::write_bytes(&path, text.as_bytes())?;
    Ok(path)
}

fn min(values: &[f64]) -> f64 {
    values.iter().copied().fold(f64::INFINITY, f64::min)
}

fn max(values: &[f64]) -> f64 {
    values.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_recovered_torque_is_found_among_its_band_as_documented() {
        let csv = names(&[
            "torque_41_in_lb",
            "torque_41_std_in_lb",
            "torque_41_lo_in_lb",
            "torque_41_hi_in_lb",
        ]);
        assert_eq!(recovered_torque_column(&csv), Some("torque_41_in_lb"));
        let monte_carlo = names(&[
            "torque_41_n_m",
            "torque_41_std_n_m",
            "torque_41_lo_n_m",
            "torque_41_hi_n_m",
            "torque_41_model_std_n_m",
            "torque_41_model_bias_n_m",
            "torque_41_total_std_n_m",
        ]);
        assert_eq!(recovered_torque_column(&monte_carlo), Some("torque_41_n_m"));
        for not_a_band in [
            &["torque_41_in_lb"][..],
            &["torque_41_in_lb", "torque_41_std_n_m"],
            &["torque_41_in_lb", "torque_42_std_in_lb"],
            &[
                "torque_41_in_lb",
                "torque_41_std_in_lb",
                "theta43_ddot_rad_s2",
            ],
            &["theta43_ddot_rad_s2", "theta43_ddot_std_rad_s2"],
        ] {
            assert_eq!(
                recovered_torque_column(&names(not_a_band)),
                None,
                "{not_a_band:?}"
            );
        }
    }
}
