//! `beco._beco`: the native layer of the Python package `beco`.
//!
//! A thin layer over the library's entry points (spec loading, the modal solve, FRF and
//! transient plans, record reading, the recovery chain, SRS plans, identification and
//! updating (`identify.rs`)): it converts numpy
//! arrays in and out, releases the GIL for the numerical work, and raises the library's
//! errors as Python exceptions with the same messages. The Python-facing signatures,
//! option names and docs live in `beco/__init__.py`.

use beco::flight::{self, Channel, FlightMetadata, FlightRecord, ReadOptions};
use beco::model::{Damping, JointId, LoadOptions, SensorKind};
use beco::pipeline::recover::{EndTreatment, Outputs, Preprocessing};
use beco::pipeline::{PipelineError, Recoverer, RecoveryOptions};
use beco::response::{Frf, Output, SpringRef, TransientPlan, Truncation};
use beco::shock::{SrsOptions, SrsPlan};
use beco::signal::deconvolve::Lambda;
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;
use std::path::PathBuf;

mod identify;

create_exception!(
    beco,
    BecoError,
    PyException,
    "An error of the beco library."
);
create_exception!(
    beco,
    ModelError,
    BecoError,
    "A spec that cannot be read or used, or an unknown point."
);
create_exception!(beco, ModalError, BecoError, "The modal solve failed.");
create_exception!(
    beco,
    ResponseError,
    BecoError,
    "A frequency response or transient that cannot be computed as asked."
);
create_exception!(
    beco,
    FlightError,
    BecoError,
    "A flight record that cannot be read or converted."
);
create_exception!(
    beco,
    SignalError,
    BecoError,
    "A deconvolution that cannot be done as asked."
);
create_exception!(
    beco,
    ShockError,
    BecoError,
    "A shock response spectrum that cannot be computed as asked."
);
create_exception!(
    beco,
    PipelineError_,
    BecoError,
    "A record that cannot be deconvolved as it is."
);

/// A numpy vector and matrix of floats.
type Vector<'py> = Bound<'py, PyArray1<f64>>;
type Matrix<'py> = Bound<'py, PyArray2<f64>>;

/// The error and its sources, as the command line prints them (`a: b: c`).
fn message(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let part = cause.to_string();
        if !text.ends_with(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        source = cause.source();
    }
    text
}

/// The library's error kinds as the exception classes that mirror them.
trait Raise {
    fn raise(self) -> PyErr;
}

macro_rules! raise_as {
    ($($error:ty => $class:ty),* $(,)?) => {$(
        impl Raise for $error {
            fn raise(self) -> PyErr {
                <$class>::new_err(message(&self))
            }
        }
    )*};
}

raise_as! {
    beco::ModelError => ModelError,
    beco::ModalError => ModalError,
    beco::response::ResponseError => ResponseError,
    beco::FlightError => FlightError,
    beco::signal::SignalError => SignalError,
    beco::shock::ShockError => ShockError,
}

impl Raise for PipelineError {
    fn raise(self) -> PyErr {
        let text = message(&self);
        pipeline_error(&self, text)
    }
}

/// `error` as the exception class of its kind, with `text`.
fn pipeline_error(error: &PipelineError, text: String) -> PyErr {
    match error {
        PipelineError::Model(_) => ModelError::new_err(text),
        PipelineError::Modal(_) => ModalError::new_err(text),
        PipelineError::Response(_) => ResponseError::new_err(text),
        PipelineError::Flight(_) => FlightError::new_err(text),
        PipelineError::Signal(_) => SignalError::new_err(text),
        PipelineError::Shock(_) => ShockError::new_err(text),
        _ => PipelineError_::new_err(text),
    }
}

/// An error of one record, named by it as the command line names it (`path: ...`).
struct InRecord {
    source: String,
    error: Box<PipelineError>,
}

impl InRecord {
    fn new(source: String, error: PipelineError) -> InRecord {
        InRecord {
            source,
            error: Box::new(error),
        }
    }
}

impl Raise for InRecord {
    fn raise(self) -> PyErr {
        let text = message(&self.error);
        let text = if text.starts_with(&self.source) {
            text
        } else {
            format!("{}: {text}", self.source)
        };
        pipeline_error(&self.error, text)
    }
}

impl Raise for beco::update::UpdateError {
    fn raise(self) -> PyErr {
        PipelineError::from(self).raise()
    }
}

impl Raise for beco::io::measured::MeasuredError {
    fn raise(self) -> PyErr {
        PipelineError_::new_err(message(&self))
    }
}

fn raise<T, E: Raise>(result: Result<T, E>) -> PyResult<T> {
    result.map_err(Raise::raise)
}

/// Columns of a 2-D array (samples × signals) as vectors.
fn columns(array: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    array
        .as_array()
        .columns()
        .into_iter()
        .map(|c| c.to_vec())
        .collect()
}

/// Vectors of equal length as the columns of a 2-D array.
fn to_columns(columns: &[Vec<f64>], rows: usize) -> Array2<f64> {
    Array2::from_shape_fn((rows, columns.len()), |(i, j)| columns[j][i])
}

/// Positive and negative peaks `(freq × signals)` of the `kind` spectrum (`absacc`,
/// `pvel`, `reldisp`) over `interval` (`primary`, `residual`, `total`), and the
/// upsampling factor used. `prepend_zero` puts a zero sample one step before each
/// signal (the system at rest with the input ramping from zero).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn srs_peaks<'py>(
    py: Python<'py>,
    signals: PyReadonlyArray2<'py, f64>,
    sr: f64,
    freq: PyReadonlyArray1<'py, f64>,
    q: f64,
    kind: &str,
    interval: &str,
    prepend_zero: bool,
    min_points_per_cycle: f64,
    upsample: bool,
) -> PyResult<(Matrix<'py>, Matrix<'py>, usize)> {
    let frequency_hz = freq.as_slice()?.to_vec();
    let mut signals = columns(&signals);
    if prepend_zero {
        for s in &mut signals {
            s.insert(0, 0.0);
        }
    }
    let kind = match kind {
        "absacc" => beco::shock::SrsType::AbsAcc,
        "pvel" => beco::shock::SrsType::PVel,
        "reldisp" => beco::shock::SrsType::RelDisp,
        other => return Err(PyValueError::new_err(format!("unknown SRS type `{other}`"))),
    };
    let options = SrsOptions {
        q,
        min_points_per_cycle,
        upsample,
    };
    let interval = interval.to_string();
    let (positive, negative, upsampling) = py
        .detach(move || {
            let plan = SrsPlan::new(&frequency_hz, 1.0 / sr, &options)?;
            let mut positive = Vec::with_capacity(signals.len());
            let mut negative = Vec::with_capacity(signals.len());
            for signal in &signals {
                let srs = plan.run(signal)?;
                let spectra = srs.spectra(kind);
                let peaks = match interval.as_str() {
                    "primary" => &spectra.primary,
                    "residual" => &spectra.residual,
                    _ => &spectra.overall,
                };
                positive.push(peaks.positive.clone());
                negative.push(peaks.negative.clone());
            }
            Ok::<_, beco::shock::ShockError>((positive, negative, plan.upsampling()))
        })
        .map_err(Raise::raise)?;
    let rows = freq.len();
    Ok((
        to_columns(&positive, rows).into_pyarray(py),
        to_columns(&negative, rows).into_pyarray(py),
        upsampling,
    ))
}

/// A validated torsional spring-mass model, with its modes computed once.
#[pyclass(module = "beco", frozen)]
struct Model {
    model: beco::Model,
    modes: beco::Modes,
}

/// The spec's damping, or every elastic mode at `zeta`.
fn damping(model: &beco::Model, zeta: Option<f64>) -> Damping {
    match zeta {
        Some(z) => Damping {
            default_zeta: z,
            per_mode: BTreeMap::new(),
        },
        None => model.damping().clone(),
    }
}

impl Model {
    fn new(py: Python<'_>, model: beco::Model) -> PyResult<Model> {
        let (model, modes) = py
            .detach(move || beco::modal::solve(&model).map(|modes| (model, modes)))
            .map_err(Raise::raise)?;
        Ok(Model { model, modes })
    }

    fn point(&self, name: &str) -> PyResult<usize> {
        raise(self.model.resolve_point(name))
    }

    /// `quantity` of `point` (`angle`, `velocity`, `acceleration`), or the torque of the
    /// spring `A-B` (`torque`).
    fn output(&self, point: &str, quantity: &str) -> PyResult<Output> {
        match quantity {
            "angle" => Ok(Output::Angle(self.point(point)?)),
            "velocity" => Ok(Output::Velocity(self.point(point)?)),
            "acceleration" => Ok(Output::Acceleration(self.point(point)?)),
            "torque" => {
                let (a, b) = raise(SpringRef::split_name(point))?;
                let (a, b) = (self.point(a)?, self.point(b)?);
                Ok(Output::Torque(raise(SpringRef::find(&self.model, a, b))?))
            }
            other => Err(PyValueError::new_err(format!(
                "quantity `{other}`: angle, velocity, acceleration or torque"
            ))),
        }
    }
}

#[pymethods]
impl Model {
    /// Reads and validates a spec file (TOML).
    #[staticmethod]
    #[pyo3(signature = (path, *, allow_disconnected = false))]
    fn from_toml(py: Python<'_>, path: PathBuf, allow_disconnected: bool) -> PyResult<Model> {
        let options = LoadOptions { allow_disconnected };
        let model = raise(beco::Model::load(&path, options))?;
        Model::new(py, model)
    }

    /// Parses and validates spec text; `origin` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>", *, allow_disconnected = false))]
    fn from_spec(
        py: Python<'_>,
        text: &str,
        origin: &str,
        allow_disconnected: bool,
    ) -> PyResult<Model> {
        let options = LoadOptions { allow_disconnected };
        let model = raise(beco::Model::from_spec_str(text, origin, options))?;
        Model::new(py, model)
    }

    #[getter]
    fn name(&self) -> &str {
        self.model.name()
    }

    #[getter]
    fn origin(&self) -> &str {
        self.model.origin()
    }

    #[getter]
    fn spec_text(&self) -> &str {
        self.model.spec_text()
    }

    /// Joint ids in the model's order (the rows of mode shapes).
    #[getter]
    fn joint_ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let ids: Vec<i64> = self
            .model
            .joints()
            .iter()
            .map(|j| i64::from(j.id.number()))
            .collect();
        ids.into_pyarray(py)
    }

    /// Named points: name → joint id.
    #[getter]
    fn points(&self) -> BTreeMap<String, u32> {
        self.model
            .points()
            .iter()
            .map(|(name, id)| (name.clone(), id.number()))
            .collect()
    }

    /// Sensors: name, kind, topic, polarity; accelerometers joint, radius, ratio; strain
    /// gauges spring, gain, unit.
    #[getter]
    fn sensors<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.model
            .sensors()
            .iter()
            .map(|s| {
                let d = PyDict::new(py);
                d.set_item("name", &s.name)?;
                d.set_item("kind", s.kind_name())?;
                d.set_item("topic", &s.topic)?;
                match &s.kind {
                    SensorKind::Accelerometer {
                        joint,
                        radius,
                        ratio,
                    } => {
                        d.set_item("joint", joint.number())?;
                        d.set_item("radius", radius)?;
                        d.set_item("ratio", ratio)?;
                    }
                    SensorKind::Strain { spring, gain, unit } => {
                        d.set_item("spring", spring.map(JointId::number).to_vec())?;
                        d.set_item("gain", gain)?;
                        d.set_item("unit", unit.label())?;
                    }
                }
                d.set_item("polarity", s.polarity)?;
                Ok(d)
            })
            .collect()
    }

    /// Mass moment of inertia per joint in the consistent system (lb·in·s² or kg·m²).
    #[getter]
    fn mass_inertia<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let m: Vec<f64> = self.model.joints().iter().map(|j| j.mass_inertia).collect();
        m.into_pyarray(py)
    }

    /// Unit system of the consistent quantities: `in-lb` or `si`.
    #[getter]
    fn units(&self) -> &'static str {
        match self.model.units().system {
            beco::units::System::InchPound => "in-lb",
            beco::units::System::Si => "si",
        }
    }

    /// The modes as a dict: frequency_hz, omega2, shapes (joints × modes),
    /// generalized_mass, rigid_count, joint_ids; the first `count` (all when None).
    #[pyo3(signature = (count = None))]
    fn modes<'py>(&self, py: Python<'py>, count: Option<usize>) -> PyResult<Bound<'py, PyDict>> {
        let modes = &self.modes;
        let n = count.unwrap_or(modes.len()).min(modes.len());
        let joints = self.model.len();
        let shapes = Array2::from_shape_fn((joints, n), |(j, r)| modes.component(r, j));
        let d = PyDict::new(py);
        d.set_item(
            "frequency_hz",
            modes.frequency_hz[..n].to_vec().into_pyarray(py),
        )?;
        d.set_item("omega2", modes.omega2[..n].to_vec().into_pyarray(py))?;
        d.set_item("shapes", shapes.into_pyarray(py))?;
        d.set_item(
            "generalized_mass",
            modes.generalized_mass[..n].to_vec().into_pyarray(py),
        )?;
        d.set_item("rigid_count", modes.rigid_count.min(n))?;
        d.set_item("joint_ids", self.joint_ids(py))?;
        Ok(d)
    }

    /// Complex FRF from a unit torque at `input` to `output` at `freq` (Hz).
    #[pyo3(signature = (input, output, freq, quantity = "acceleration", zeta = None))]
    fn frf<'py>(
        &self,
        py: Python<'py>,
        input: &str,
        output: &str,
        freq: PyReadonlyArray1<'py, f64>,
        quantity: &str,
        zeta: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<numpy::Complex64>>> {
        let input = self.point(input)?;
        let output = self.output(output, quantity)?;
        let damping = damping(&self.model, zeta);
        let frf = raise(Frf::new(&self.model, &self.modes, input, output, &damping))?;
        let frequency_hz = freq.as_slice()?.to_vec();
        let values = py
            .detach(move || frf.eval_many(&frequency_hz))
            .map_err(Raise::raise)?;
        let values: Vec<numpy::Complex64> = values
            .into_iter()
            .map(|c| numpy::Complex64::new(c.re, c.im))
            .collect();
        Ok(values.into_pyarray(py))
    }

    /// The response from rest to torque histories `force` (samples × inputs, every
    /// `dt` s, linear between samples) at `outputs` (one quantity each): samples ×
    /// outputs, with the names of the columns.
    #[pyo3(signature = (force, dt, inputs, outputs, quantities, zeta = None, modes = None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        force: PyReadonlyArray2<'py, f64>,
        dt: f64,
        inputs: Vec<String>,
        outputs: Vec<String>,
        quantities: Vec<String>,
        zeta: Option<f64>,
        modes: Option<usize>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Vec<String>)> {
        let inputs = inputs
            .iter()
            .map(|p| self.point(p))
            .collect::<PyResult<Vec<_>>>()?;
        let outputs = outputs
            .iter()
            .zip(&quantities)
            .map(|(p, q)| self.output(p, q))
            .collect::<PyResult<Vec<_>>>()?;
        let names = outputs.iter().map(|o| o.column_name(&self.model)).collect();
        let truncation = match modes {
            Some(n) => Truncation {
                keep: beco::response::ModeSelection::Count(n),
                ..Truncation::none()
            },
            None => Truncation::none(),
        };
        let damping = damping(&self.model, zeta);
        let plan = raise(TransientPlan::new(
            &self.model,
            &self.modes,
            &damping,
            dt,
            &inputs,
            &outputs,
            truncation,
        ))?;
        let torques = columns(&force);
        let response = py
            .detach(move || {
                let views: Vec<&[f64]> = torques.iter().map(Vec::as_slice).collect();
                plan.run(&views)
            })
            .map_err(Raise::raise)?;
        let rows = response.len();
        Ok((to_columns(&response.values, rows).into_pyarray(py), names))
    }
}

/// A flight record: channels of samples with their times, metadata and problems.
#[pyclass(module = "beco", frozen)]
struct Record {
    record: FlightRecord,
}

#[pymethods]
impl Record {
    /// A record of channels given as columns of `samples` (samples × channels, in g for
    /// accelerometers) every `dt` s from `start_time` s, named `channels`.
    #[staticmethod]
    #[pyo3(signature = (samples, dt, channels, start_time = 0.0, source = "<array>", event_time = None, full_scale = None))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        samples: PyReadonlyArray2<'_, f64>,
        dt: f64,
        channels: Vec<String>,
        start_time: f64,
        source: &str,
        event_time: Option<f64>,
        full_scale: Option<f64>,
    ) -> PyResult<Record> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PyValueError::new_err(format!(
                "dt = {dt}: the time step must be finite and positive, s"
            )));
        }
        let columns = columns(&samples);
        if columns.len() != channels.len() {
            return Err(PyValueError::new_err(format!(
                "{} column(s) of samples but {} channel name(s)",
                columns.len(),
                channels.len()
            )));
        }
        let ns = |t_s: f64| (t_s * 1e9).round() as i64;
        let start_ns = ns(start_time);
        let channels = channels
            .into_iter()
            .zip(columns)
            .map(|(name, values)| {
                let mut channel = Channel::new(name, "array");
                channel.unit = Some("g".into());
                channel.declared_rate_hz = Some(1.0 / dt);
                channel.times_ns = (0..values.len())
                    .map(|i| start_ns + ns(i as f64 * dt))
                    .collect();
                channel.values = values;
                channel
            })
            .collect();
        let flight = FlightMetadata {
            event_time_ns: event_time.map(ns),
            ..FlightMetadata::default()
        };
        Ok(Record {
            record: FlightRecord::from_channels(source, flight, channels, full_scale),
        })
    }

    #[getter]
    fn source(&self) -> &str {
        &self.record.source
    }

    #[getter]
    fn format(&self) -> &'static str {
        self.record.format.name()
    }

    /// The file was damaged (truncated): only what came before the damage is here.
    #[getter]
    fn partial(&self) -> bool {
        self.record.partial
    }

    /// The `flight` metadata (vehicle, flight, event, event_time_ns, ...).
    #[getter]
    fn flight(&self) -> BTreeMap<String, String> {
        self.record.flight.to_map()
    }

    /// What was found wrong, one message each (channel and time named).
    #[getter]
    fn problems(&self) -> Vec<String> {
        self.record.problems.iter().map(|p| p.to_string()).collect()
    }

    /// Channel names, in the record's order.
    #[getter]
    fn channel_names(&self) -> Vec<String> {
        self.record
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect()
    }

    /// The record's first sample time over all channels, ns.
    #[getter]
    fn start_ns(&self) -> Option<i64> {
        self.record.start_ns()
    }

    /// One channel as a dict: name, topic, unit, schema, sample_rate_hz, times_ns,
    /// time_s (from the record's first sample), values.
    fn channel<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
        let channel = self.record.channel(name).ok_or_else(|| {
            FlightError::new_err(format!(
                "{}: no channel `{name}` (channels: {})",
                self.record.source,
                self.channel_names().join(", ")
            ))
        })?;
        let start = self.record.start_ns().unwrap_or(0);
        let d = PyDict::new(py);
        d.set_item("name", &channel.name)?;
        d.set_item("topic", &channel.topic)?;
        d.set_item("unit", &channel.unit)?;
        d.set_item("schema", &channel.schema)?;
        d.set_item("sample_rate_hz", channel.sample_rate_hz())?;
        d.set_item("times_ns", channel.times_ns.clone().into_pyarray(py))?;
        let time_s: Vec<f64> = channel
            .times_ns
            .iter()
            .map(|t| (t - start) as f64 * 1e-9)
            .collect();
        d.set_item("time_s", time_s.into_pyarray(py))?;
        d.set_item("values", channel.values.clone().into_pyarray(py))?;
        Ok(d)
    }

    /// The angular acceleration of `joint` (a point name or id) from its sensors in the
    /// spec, rad/s²: (time_s, values). Called as `beco.Model.joint_acceleration`.
    fn _joint_acceleration<'py>(
        &self,
        py: Python<'py>,
        model: &Model,
        joint: &str,
    ) -> PyResult<(Vector<'py>, Vector<'py>)> {
        let index = model.point(joint)?;
        let id = model.model.joints()[index].id;
        let series = raise(flight::convert::joint_acceleration(
            &self.record,
            &model.model,
            id,
        ))?;
        let start = self.record.start_ns().unwrap_or(0);
        let time_s: Vec<f64> = series
            .times_ns
            .iter()
            .map(|t| (t - start) as f64 * 1e-9)
            .collect();
        Ok((
            time_s.into_pyarray(py),
            series.accel_rad_s2.into_pyarray(py),
        ))
    }
}

/// Reads a record (.mcap, .wav, .csv, .uff/.unv) and checks its channels.
#[pyfunction]
#[pyo3(signature = (path, channels = None, full_scale = None, start_time = 0.0))]
fn read_record(
    py: Python<'_>,
    path: PathBuf,
    channels: Option<Vec<String>>,
    full_scale: Option<f64>,
    start_time: f64,
) -> PyResult<Record> {
    let names = channels.unwrap_or_default();
    // Every field is set today; the update keeps the defaults of fields added later.
    #[allow(clippy::needless_update)]
    let options = ReadOptions {
        dataset_names: names.clone(),
        channel_names: names,
        full_scale_g: full_scale,
        start_time_ns: (start_time * 1e9).round() as i64,
        ..ReadOptions::default()
    };
    let record = py
        .detach(move || flight::read_record(&path, &options))
        .map_err(Raise::raise)?;
    Ok(Record { record })
}

/// The BECO torque recovered from `record` through `model`, as a dict of the recovery.
#[pyfunction]
#[pyo3(signature = (record, model, input, output, lam, band, end, per_channel, onset_sigma))]
#[allow(clippy::too_many_arguments)]
fn deconvolve<'py>(
    py: Python<'py>,
    record: &Record,
    model: &Model,
    input: &str,
    output: Vec<String>,
    lam: &str,
    band: (f64, f64),
    end: &str,
    per_channel: bool,
    onset_sigma: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let lambda = Lambda::parse(lam).ok_or_else(|| {
        PyValueError::new_err(format!(
            "lam `{lam}`: gcv, lcurve, discrepancy, wiener or a number ≥ 0"
        ))
    })?;
    let end = EndTreatment::parse(end)
        .ok_or_else(|| PyValueError::new_err(format!("end `{end}`: free-decay, level or taper")))?;
    let (lo, hi) = band;
    if !(lo >= 0.0 && hi > lo && hi.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "band ({lo}, {hi}): give (lo, hi) in Hz, 0 ≤ lo < hi"
        )));
    }
    let Some(first) = output.first() else {
        return Err(PyValueError::new_err(
            "output: give a point name, joint id, spring A-B or sensor name",
        ));
    };
    if per_channel && output.len() > 1 {
        return Err(PyValueError::new_err("per_channel takes one output"));
    }
    let outputs = if per_channel {
        Outputs::PerChannel
    } else if output.len() > 1 {
        Outputs::Named(output.clone())
    } else {
        Outputs::Joint
    };
    let options = RecoveryOptions {
        input: input.to_string(),
        output: first.clone(),
        lambda,
        band_hz: band,
    };
    let recovery = py
        .detach(|| {
            let recoverer = Recoverer::new(&model.model, options)?
                .with_preprocessing(Preprocessing {
                    end,
                    onset_k_sigma: onset_sigma,
                    ..Preprocessing::default()
                })
                .with_outputs(outputs)?;
            recoverer.recover(&record.record)
        })
        .map_err(Raise::raise)?;
    let d = PyDict::new(py);
    let time_s: Vec<f64> = (0..recovery.times_ns.len())
        .map(|n| recovery.time_s(n))
        .collect();
    let deconvolution = &recovery.deconvolution;
    d.set_item("time_s", time_s.into_pyarray(py))?;
    d.set_item("torque", recovery.torque.clone().into_pyarray(py))?;
    d.set_item("torque_std", deconvolution.forcing_std)?;
    d.set_item("band_hz", band)?;
    // The first output (an angular acceleration, or a spring's torque from strain
    // gauges: see "output_units").
    let primary = recovery.primary();
    d.set_item("measured", primary.measured.clone().into_pyarray(py))?;
    d.set_item("predicted", primary.predicted.clone().into_pyarray(py))?;
    d.set_item("bias", primary.bias)?;
    d.set_item("input_joint", recovery.input_joint.number())?;
    d.set_item("output_joint", primary.joint.map(JointId::number))?;
    d.set_item("outputs", recovery.output_names())?;
    d.set_item(
        "output_units",
        recovery.outputs.iter().map(|o| o.unit).collect::<Vec<_>>(),
    )?;
    d.set_item("criterion", deconvolution.criterion)?;
    d.set_item("lambda_relative", deconvolution.lambda_relative)?;
    d.set_item("residual_rms", deconvolution.residual_rms)?;
    d.set_item("noise_rms", deconvolution.noise_rms)?;
    d.set_item("noise_estimated", deconvolution.noise_estimated)?;
    d.set_item("output_weights", deconvolution.output_weights.clone())?;
    d.set_item("effective_dof", deconvolution.effective_dof)?;
    d.set_item("padded_len", recovery.padded_len)?;
    d.set_item("onset_s", recovery.onset_s())?;
    d.set_item("onset_source", recovery.onset_source.name())?;
    d.set_item("end_treatment", recovery.end_treatment.name())?;
    d.set_item("warnings", recovery.warnings.clone())?;
    d.set_item("units", model.units())?;
    Ok(d)
}

#[pymodule]
fn _beco(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BecoError", py.get_type::<BecoError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("ModalError", py.get_type::<ModalError>())?;
    m.add("ResponseError", py.get_type::<ResponseError>())?;
    m.add("FlightError", py.get_type::<FlightError>())?;
    m.add("SignalError", py.get_type::<SignalError>())?;
    m.add("ShockError", py.get_type::<ShockError>())?;
    m.add("PipelineError", py.get_type::<PipelineError_>())?;
    m.add_class::<Model>()?;
    m.add_class::<Record>()?;
    m.add_class::<identify::Identified>()?;
    m.add_function(wrap_pyfunction!(srs_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(read_record, m)?)?;
    m.add_function(wrap_pyfunction!(deconvolve, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify_records, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify_free_decay, m)?)?;
    m.add_function(wrap_pyfunction!(identify::update_model, m)?)?;
    Ok(())
}
