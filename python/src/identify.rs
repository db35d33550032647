//! `beco.identify`, `beco.identify_free_decay` and `beco.update`: the modes records
//! show, paired with a model's, and the model updated to them, driven as `beco identify`
//! and `beco update` drive the library. Results cross to Python as the JSON the command
//! line prints (`beco/__init__.py` makes numpy arrays of them).

use super::{raise, InRecord, Model, Raise, Record};
use beco::flight::{self, FlightRecord, ReadOptions};
use beco::io::measured;
use beco::model::RecordHash;
use beco::pipeline::identify::{
    pool, FlightIdentification, IdentificationOptions, Identifier, IdentifyOutputs, Window,
};
use beco::pipeline::update::{
    to_json, updated_spec_text, DampingChoice, FlightUpdate, Updater, Vary,
};
use beco::pipeline::{PipelineError, RecoveryOptions};
use beco::signal::identify::IdentifyOptions;
use beco::update::UpdateOptions;
use numpy::PyReadonlyArray2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// A record to identify: a file to read, or a record read (or built) already.
enum Source<'a> {
    File(PathBuf),
    Read(&'a FlightRecord),
}

/// Each item a `Record` or a path.
fn sources<'a>(items: &'a [Bound<'_, PyAny>]) -> PyResult<Vec<Source<'a>>> {
    items
        .iter()
        .map(|item| match item.cast::<Record>() {
            Ok(record) => Ok(Source::Read(&record.get().record)),
            Err(_) => Ok(Source::File(item.extract::<PathBuf>()?)),
        })
        .collect()
}

impl Source<'_> {
    /// The path, or the record's source, as errors and results name it.
    fn name(&self) -> String {
        match self {
            Source::File(path) => path.display().to_string(),
            Source::Read(record) => record.source.clone(),
        }
    }

    /// Reads (if a file) and identifies the record; a record without a flight name is
    /// named by its file stem, as `beco identify` names it.
    fn identify(
        &self,
        identifier: &Identifier,
        options: &ReadOptions,
    ) -> Result<FlightIdentification, InRecord> {
        let record = self.named_record(options)?;
        identifier
            .identify(&record)
            .map_err(|error| InRecord::new(self.name(), error))
    }

    /// The record, read if a file; without a flight name, named by its file stem.
    fn named_record(&self, options: &ReadOptions) -> Result<FlightRecord, InRecord> {
        let mut record = match self {
            Source::File(path) => flight::read_record(path, options)
                .map_err(|e| InRecord::new(self.name(), e.into()))?,
            Source::Read(record) => (*record).clone(),
        };
        if record.flight.flight.is_none() {
            record.flight.flight = Some(
                Path::new(&record.source)
                    .file_stem()
                    .map_or_else(|| "record".into(), |s| s.to_string_lossy().into_owned()),
            );
        }
        Ok(record)
    }

    /// The SHA-256 of the file (a record read from a file still there: of that file;
    /// a record built in memory: of its samples, each channel's f64 little-endian in
    /// channel order), for the updated spec's provenance.
    fn hash(&self) -> Result<RecordHash, PipelineError> {
        let bytes = match self {
            Source::File(path) => std::fs::read(path).map_err(|e| PipelineError::io(path, e))?,
            Source::Read(record) => std::fs::read(&record.source).unwrap_or_else(|_| {
                record
                    .channels
                    .iter()
                    .flat_map(|c| c.values.iter().flat_map(|v| v.to_le_bytes()))
                    .collect()
            }),
        };
        Ok(RecordHash {
            path: self.name(),
            sha256: beco::io::sha256_hex(&bytes),
        })
    }
}

/// One record's identification as `beco identify --format json` prints it, with the
/// table of identified against model modes beside.
fn flight_json(flight: &FlightIdentification, path: String) -> Value {
    let mut value = serde_json::to_value(flight).unwrap_or_default();
    value["path"] = json!(path);
    value["comparisons"] = serde_json::to_value(flight.comparisons()).unwrap_or_default();
    value
}

fn check_band(name: &str, (lo, hi): (f64, f64)) -> PyResult<()> {
    if lo >= 0.0 && hi > lo && !hi.is_nan() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} ({lo}, {hi}): give (lo, hi), 0 ≤ lo < hi"
        )))
    }
}

/// The options of `beco identify`, checked as it checks its flags.
fn identification_options(
    window: Option<(f64, f64)>,
    band: (f64, f64),
    per_channel: bool,
    max_order: usize,
    min_significance: f64,
) -> PyResult<IdentificationOptions> {
    check_band("band", band)?;
    let window = match window {
        None => Window::Detected,
        Some(w) => {
            check_band("window", w)?;
            Window::Given {
                start_s: w.0,
                end_s: w.1,
            }
        }
    };
    if max_order < 2 {
        return Err(PyValueError::new_err(format!(
            "max_order {max_order}: at least 2"
        )));
    }
    if !(min_significance.is_finite() && min_significance >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "min_significance {min_significance}: a number, 0 or more"
        )));
    }
    Ok(IdentificationOptions {
        window,
        outputs: if per_channel {
            IdentifyOutputs::PerChannel
        } else {
            IdentifyOutputs::Joints
        },
        identify: IdentifyOptions {
            band_hz: band,
            max_order,
            min_significance,
            ..IdentifyOptions::default()
        },
        ..IdentificationOptions::default()
    })
}

/// The read options of `beco identify`: the spec's sensors, `channels`, `full_scale`.
fn read_options(
    model: &beco::Model,
    channels: Option<Vec<String>>,
    full_scale: Option<f64>,
) -> PyResult<ReadOptions> {
    if let Some(fs) = full_scale.filter(|fs| !(fs.is_finite() && *fs > 0.0)) {
        return Err(PyValueError::new_err(format!(
            "full_scale {fs}: must be a positive number of g"
        )));
    }
    let mut options = ReadOptions::for_sensors(model);
    if let Some(names) = channels {
        options.channel_names = names.iter().map(|n| n.trim().to_string()).collect();
        options.dataset_names = options.channel_names.clone();
    }
    options.full_scale_g = full_scale;
    Ok(options)
}

/// A record's name, and its identification (JSON) or its error.
type RecordResult = (String, Option<String>, Option<PyErr>);

/// A record identified, with the hash of what was read (the updated spec's provenance).
type IdentifiedRecord = (FlightIdentification, RecordHash);

/// What `beco.identify` found, as the library has it: each record identified and its
/// hash, so that `beco.update(modes=...)` updates against them without identifying
/// the records again.
#[pyclass(module = "beco", frozen)]
pub struct Identified {
    records: Vec<IdentifiedRecord>,
}

impl Source<'_> {
    /// Identifies the record, and hashes it.
    fn identify_and_hash(
        &self,
        identifier: &Identifier,
        options: &ReadOptions,
    ) -> Result<IdentifiedRecord, InRecord> {
        let flight = self.identify(identifier, options)?;
        let hash = self
            .hash()
            .map_err(|error| InRecord::new(self.name(), error))?;
        Ok((flight, hash))
    }
}

/// Identifies each record with `model` as `beco identify` does: for each record its
/// name and either its identification (JSON) or the error; the modes pooled over the
/// records identified (JSON); and the identifications themselves, for `update`.
#[pyfunction]
#[pyo3(name = "identify", signature = (records, model, input, window, band, per_channel, max_order, min_significance, channels, full_scale))]
#[allow(clippy::too_many_arguments)]
pub fn identify_records(
    py: Python<'_>,
    records: Vec<Bound<'_, PyAny>>,
    model: &Model,
    input: &str,
    window: Option<(f64, f64)>,
    band: (f64, f64),
    per_channel: bool,
    max_order: usize,
    min_significance: f64,
    channels: Option<Vec<String>>,
    full_scale: Option<f64>,
) -> PyResult<(Vec<RecordResult>, String, Identified)> {
    let options = identification_options(window, band, per_channel, max_order, min_significance)?;
    let reading = read_options(&model.model, channels, full_scale)?;
    let sources = sources(&records)?;
    let recovery = RecoveryOptions {
        input: input.to_string(),
        ..RecoveryOptions::default()
    };
    let identified = py
        .detach(|| {
            let identifier = Identifier::new(&model.model, recovery, options)?;
            let results: Vec<_> = sources
                .iter()
                .map(|s| s.identify_and_hash(&identifier, &reading))
                .collect();
            let records: Vec<IdentifiedRecord> = results
                .iter()
                .filter_map(|r| r.as_ref().ok())
                .cloned()
                .collect();
            let flights: Vec<FlightIdentification> =
                records.iter().map(|(f, _)| f.clone()).collect();
            let pooled = serde_json::to_string(&pool(&flights)).unwrap_or_default();
            Ok::<_, PipelineError>((results, pooled, records))
        })
        .map_err(Raise::raise)?;
    let (results, pooled, records) = identified;
    let rows = sources
        .iter()
        .zip(results)
        .map(|(source, result)| match result {
            Ok((flight, _)) => (
                source.name(),
                Some(flight_json(&flight, source.name()).to_string()),
                None,
            ),
            Err(error) => (source.name(), None, Some(error.raise())),
        })
        .collect();
    Ok((rows, pooled, Identified { records }))
}

/// The modes of a free decay, each column of `signals` an output sampled at `sr` Hz
/// (`beco::signal::identify`), as JSON.
#[pyfunction]
#[pyo3(signature = (signals, sr, band, max_order, min_significance))]
pub fn identify_free_decay(
    py: Python<'_>,
    signals: PyReadonlyArray2<'_, f64>,
    sr: f64,
    band: (f64, f64),
    max_order: usize,
    min_significance: f64,
) -> PyResult<String> {
    if !(sr.is_finite() && sr > 0.0) {
        return Err(PyValueError::new_err(format!(
            "sr {sr}: the sample rate must be finite and positive, Hz"
        )));
    }
    let options = identification_options(None, band, false, max_order, min_significance)?;
    let columns = super::columns(&signals);
    let identification = py
        .detach(|| {
            let views: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
            beco::signal::identify::identify(&views, 1.0 / sr, &options.identify)
        })
        .map_err(Raise::raise)?;
    Ok(serde_json::to_string(&identification).unwrap_or_default())
}

/// What `update` varies, as `beco update`'s flags give it.
fn vary(
    springs: Option<&str>,
    inertias: Option<&str>,
    damping: Option<&str>,
    prior_pct: Option<f64>,
) -> PyResult<Vary> {
    let damping = match damping {
        None => DampingChoice::FromSpec,
        Some(text) => DampingChoice::parse(text).ok_or_else(|| {
            PyValueError::new_err(format!("damping `{text}`: uniform, per-mode or none"))
        })?,
    };
    Ok(Vary {
        damping,
        prior_pct,
        ..Vary::from_lists(springs, inertias)
    })
}

/// Updates `model` against a measured-mode table (`modes`: its CSV text and where it
/// came from), the modes `beco.identify` found (`identified`, made with this model) or
/// the modes identified in `records`, as `beco update` does: the update
/// (JSON, as `beco update --format json` prints it, with the identifications, pooled
/// modes, targets, what was left out and the records' hashes) and the updated spec's
/// text.
#[pyfunction]
#[pyo3(name = "update", signature = (model, records, modes, identified, vary_springs, vary_inertia, damping, prior_pct))]
#[allow(clippy::too_many_arguments)]
pub fn update_model(
    py: Python<'_>,
    model: &Model,
    records: Vec<Bound<'_, PyAny>>,
    modes: Option<(String, String)>,
    identified: Option<Bound<'_, Identified>>,
    vary_springs: Option<&str>,
    vary_inertia: Option<&str>,
    damping: Option<&str>,
    prior_pct: Option<f64>,
) -> PyResult<(String, String)> {
    let vary = vary(vary_springs, vary_inertia, damping, prior_pct)?;
    let sources = sources(&records)?;
    let updater = py
        .detach(|| Updater::new(&model.model, &vary, UpdateOptions::default()))
        .map_err(Raise::raise)?;
    let (extra, result, hashes) = match (&modes, identified) {
        (Some((text, origin)), _) => from_table(py, &updater, text, origin)?,
        (None, Some(identified)) => from_flights(py, &updater, identified.get().records.clone())?,
        (None, None) => from_records(py, &updater, &sources)?,
    };
    let spec = &model.model;
    let text = raise(updated_spec_text(
        spec,
        spec.origin(),
        &result,
        hashes.clone(),
        &format!("{} (updated)", spec.origin()),
    ))?;
    let mut value = to_json(&result);
    if let Value::Object(extra) = extra {
        for (key, v) in extra {
            value[key] = v;
        }
    }
    value["records"] = serde_json::to_value(&hashes).unwrap_or_default();
    Ok((value.to_string(), text))
}

type Updated = (Value, beco::update::Update, Vec<RecordHash>);

/// The update against a measured-mode table; the modes left out (`left_out`).
fn from_table(py: Python<'_>, updater: &Updater, text: &str, origin: &str) -> PyResult<Updated> {
    let measured = raise(measured::from_csv_str(text, origin))?;
    let (targets, unpaired) = updater.pair_measured(&measured);
    let left_out: Vec<String> = unpaired
        .iter()
        .map(|(m, reason)| {
            format!(
                "{origin}: measured mode {:.3} Hz ({}) is left out: {reason}",
                m.frequency_hz, m.source
            )
        })
        .collect();
    let result = py
        .detach(|| updater.update(&targets))
        .map_err(Raise::raise)?;
    let hash = RecordHash {
        path: origin.to_string(),
        sha256: beco::io::sha256_hex(text.as_bytes()),
    };
    let value = json!({"targets": targets, "left_out": left_out});
    Ok((value, result, vec![hash]))
}

/// The update against the modes identified in the records (identified as `beco update
/// --records` does, with the default options, in its two passes); the identifications,
/// pooled modes, targets and what was left out.
fn from_records(py: Python<'_>, updater: &Updater, sources: &[Source<'_>]) -> PyResult<Updated> {
    if sources.is_empty() {
        return Err(PyValueError::new_err(
            "give records (paths, beco.Record objects or arrays) or modes (a measured-mode table, or what beco.identify found)",
        ));
    }
    let model = updater.model();
    let records = sources
        .iter()
        .map(|s| {
            Ok((
                PathBuf::from(s.name()),
                s.named_record(&ReadOptions::default())?,
            ))
        })
        .collect::<Result<Vec<_>, InRecord>>()
        .map_err(Raise::raise)?;
    let hashes = sources
        .iter()
        .map(|s| s.hash().map_err(|e| InRecord::new(s.name(), e)))
        .collect::<Result<Vec<_>, InRecord>>()
        .map_err(Raise::raise)?;
    let update = py
        .detach(|| updater.update_from_records(&records, RecoveryOptions::default()))
        .map_err(|e| InRecord::new(format!("{}: update", model.origin()), e).raise())?;
    if let Some((path, why)) = update.failed.first() {
        let error = PipelineError::Record {
            record: path.display().to_string(),
            problem: why.clone(),
        };
        return Err(InRecord::new(path.display().to_string(), error).raise());
    }
    updated(update, hashes)
}

/// The update against identified records; their identifications, pooled modes,
/// targets and what was left out.
fn from_flights(
    py: Python<'_>,
    updater: &Updater,
    records: Vec<IdentifiedRecord>,
) -> PyResult<Updated> {
    let (flights, hashes): (Vec<_>, Vec<_>) = records.into_iter().unzip();
    let origin = updater.model().origin();
    let update = py
        .detach(|| updater.update_from_flights(flights))
        .map_err(|e| InRecord::new(format!("{origin}: update"), e.into()).raise())?;
    updated(update, hashes)
}

/// An update's identifications, pooled modes, targets and what was left out, with
/// the records' hashes.
fn updated(update: FlightUpdate, hashes: Vec<RecordHash>) -> PyResult<Updated> {
    let flights: Vec<Value> = update
        .flights
        .iter()
        .zip(&hashes)
        .map(|(f, h)| flight_json(f, h.path.clone()))
        .collect();
    let value = json!({
        "flights": flights,
        "pooled": update.pooled,
        "targets": update.targets,
        "left_out": update.left_out,
    });
    Ok((value, update.update, hashes))
}
