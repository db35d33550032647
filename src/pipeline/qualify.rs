//! The main job (`beco qualify`): flight records → recovered BECO torques → the
//! target's field-joint transient per flight → shock response spectra → an envelope
//! over flights with margin → a straight-line test specification → a synthesized test
//! transient that meets it.
//!
//! When a record carries its true torque (`/truth/torque`, as the synthetic records of
//! `beco synth` do), the whole chain is run on the truth too, and the specification
//! from recovered torques is compared with the one from true torques.
//!
//! Every record is also checked against the source model ([`RecordChain`]'s check: the modes
//! its free response shows against the model's, and the recovered torque after the
//! forcing against its band); the findings are warnings with numbers, and
//! `summary.json` carries them per flight.

use super::chain::{ModelCheck, RecordChain, Recovered};
use super::{Carried, Carrier, PipelineError, Recoverer, Recovery, RecoveryOptions};
use crate::flight::{read_record, FlightRecord, ReadOptions};
use crate::model::Model;
use crate::shock::{
    smooth, Envelope, LimitCheck, ShakerLimits, ShockError, SpecOptions, Specification,
    SrsSettings, Synthesis, SynthesisOptions,
};
use crate::synth::{TRUTH_TORQUE_STEM, TRUTH_TORQUE_TOPIC};
use crate::units::{System, TorqueUnit};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// One flight through the chain.
#[derive(Debug, Clone)]
pub struct FlightAnalysis {
    /// The record's flight name (metadata), or its file stem.
    pub name: String,
    pub path: PathBuf,
    /// What its outputs are named by: the file stem, made distinct among the flights of
    /// one run by [`FlightChain::analyze_all`] ([`crate::io::unique_stems`]).
    pub stem: String,
    pub record: FlightRecord,
    pub recovery: Recovery,
    /// The target's response to the recovered torque.
    pub carried: Carried,
    /// Maximax absolute-acceleration SRS of the target's field-joint transient.
    pub srs_rad_s2: Vec<f64>,
    /// The same chain on the record's true torque, where it carries one.
    pub truth: Option<TruthRun>,
    /// The record against the source model, or why it could not be checked (`None`
    /// when the check is off).
    pub model_check: Option<ModelCheck>,
}

/// The chain run on a record's true torque.
#[derive(Debug, Clone)]
pub struct TruthRun {
    pub torque: Vec<f64>,
    pub carried: Carried,
    pub srs_rad_s2: Vec<f64>,
    /// Relative L2 error of the recovered torque against the truth, over the record.
    pub torque_relative_error: f64,
}

/// The vehicles and plans the flights go through: the one per-record chain
/// ([`RecordChain`]) and the target the torques are carried to.
pub struct FlightChain {
    /// The recovery, the model check and the spectra.
    pub records: RecordChain,
    pub carrier: Carrier,
}

impl FlightChain {
    pub fn new(
        source: &Model,
        target: &Model,
        recovery: RecoveryOptions,
        target_input: &str,
        field_joint: &str,
        spectrum: SrsSettings,
    ) -> Result<FlightChain, PipelineError> {
        Ok(FlightChain {
            records: RecordChain::new(Recoverer::new(source, recovery)?, true, spectrum)?,
            carrier: Carrier::new(target, target_input, field_joint)?,
        })
    }

    /// The same chain with another model of the flown vehicle (an updated one): the
    /// recovery and the model check remade for it.
    pub fn with_source(mut self, source: &Model) -> Result<FlightChain, PipelineError> {
        self.records = self.records.with_source(source)?;
        Ok(self)
    }

    /// The same chain without the model check.
    pub fn without_model_check(mut self) -> FlightChain {
        self.records = self.records.without_model_check();
        self
    }

    /// Reads, recovers, carries and takes the spectrum of one record.
    pub fn analyze(&self, path: &Path) -> Result<FlightAnalysis, PipelineError> {
        let model = self.records.recoverer().model();
        let record = read_record(path, &ReadOptions::for_sensors(model))?;
        let Recovered {
            recovery,
            model_check,
        } = self.records.recover(&record)?;
        let carried = self
            .carrier
            .carry(&recovery.torque, recovery.units, recovery.dt_s)?;
        let srs = |accel: &[f64]| self.records.maximax(accel, recovery.dt_s);
        let srs_rad_s2 = srs(&carried.accel_rad_s2)?;
        let truth = match truth_torque(&record, recovery.times_ns.len(), recovery.units) {
            Some(torque) => {
                let carried = self.carrier.carry(&torque, recovery.units, recovery.dt_s)?;
                Some(TruthRun {
                    torque_relative_error: relative_error(&recovery.torque, &torque),
                    srs_rad_s2: srs(&carried.accel_rad_s2)?,
                    carried,
                    torque,
                })
            }
            None => None,
        };
        Ok(FlightAnalysis {
            model_check,
            name: flight_name(&record, path),
            path: path.to_path_buf(),
            stem: crate::io::unique_stems(&[path.to_path_buf()]).remove(0),
            record,
            recovery,
            carried,
            srs_rad_s2,
            truth,
        })
    }

    /// Every record, in parallel; `progress` is told of each as it finishes. The
    /// result keeps the order of `paths`; the flights' stems are distinct.
    pub fn analyze_all(
        &self,
        paths: &[PathBuf],
        progress: &(dyn Fn(&Path, &Result<FlightAnalysis, PipelineError>) + Sync),
    ) -> Vec<Result<FlightAnalysis, PipelineError>> {
        let mut results: Vec<Result<FlightAnalysis, PipelineError>> = paths
            .par_iter()
            .map(|path| {
                let result = self.analyze(path);
                progress(path, &result);
                result
            })
            .collect();
        let stems = crate::io::unique_stems(paths);
        for (result, stem) in results.iter_mut().zip(stems) {
            if let Ok(flight) = result {
                flight.stem = stem;
            }
        }
        results
    }
}

/// The record's true torque (topic [`TRUTH_TORQUE_TOPIC`], or a column
/// `truth_torque_in_lb`/`truth_torque_n_m`/...), when it carries one sample per
/// converted sample, in `units`' torque unit (the channel's is its `unit`: its metadata,
/// or its column's suffix; in·lb when it has none, as records written before the truth
/// was labelled in the spec's unit).
fn truth_torque(record: &FlightRecord, samples: usize, units: System) -> Option<Vec<f64>> {
    let is_truth = |c: &&crate::flight::Channel| {
        c.topic.as_deref() == Some(TRUTH_TORQUE_TOPIC)
            || System::split_torque_name(&c.name).map(|(stem, _)| stem) == Some(TRUTH_TORQUE_STEM)
    };
    let channel = record
        .channels
        .iter()
        .find(is_truth)
        .filter(|c| c.values.len() == samples)?;
    let unit = channel.unit.as_deref().and_then(TorqueUnit::parse);
    let factor = unit.unwrap_or(TorqueUnit::InLb).to_system(units);
    Some(channel.values.iter().map(|v| v * factor).collect())
}

fn flight_name(record: &FlightRecord, path: &Path) -> String {
    record.flight.flight.clone().unwrap_or_else(|| {
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string())
    })
}

/// `‖a − b‖ / ‖b‖`.
pub fn relative_error(a: &[f64], b: &[f64]) -> f64 {
    let error: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let norm: f64 = b.iter().map(|y| y * y).sum();
    (error / norm).sqrt()
}

/// How the specification and the test transient are made from the flights' spectra.
#[derive(Debug, Clone)]
pub struct DerivationOptions {
    pub spec: SpecOptions,
    pub synthesis: SynthesisOptions,
    pub shaker: ShakerLimits,
    /// Frequencies per octave of the test transient's synthesis across the spec's band.
    pub transient_octave: u32,
}

impl Default for DerivationOptions {
    /// The default spec, synthesis at 1/12 octave, no shaker limits.
    fn default() -> Self {
        DerivationOptions {
            spec: SpecOptions::default(),
            synthesis: SynthesisOptions::default(),
            shaker: ShakerLimits::default(),
            transient_octave: 12,
        }
    }
}

impl DerivationOptions {
    /// Checks the options for `flights` flights before any is processed (the spec's
    /// margin, smoothing and envelope, the synthesis options).
    pub fn check(&self, flights: usize) -> Result<(), ShockError> {
        self.spec.check(flights)?;
        self.synthesis.check()
    }
}

/// The test derived from the flights.
#[derive(Debug, Clone)]
pub struct Qualification {
    /// The spectra's settings (their Q, their frequencies).
    pub spectrum: SrsSettings,
    pub frequency_hz: Vec<f64>,
    pub specification: Specification,
    pub transient: Synthesis,
    pub limits: Vec<LimitCheck>,
    /// The specification the true torques give, when every flight carries its truth.
    pub truth: Option<TruthComparison>,
    /// The spread from model uncertainty and from noise (`--monte-carlo`), where run.
    pub model_uncertainty: Option<super::monte_carlo::ChainSpread>,
    /// The model of the flown vehicle updated from the flights before the recovery
    /// (`--update-model`), where run.
    pub model_update: Option<super::update::ModelAgainstFlight>,
}

/// The specification from true torques against the one from recovered torques.
#[derive(Debug, Clone)]
pub struct TruthComparison {
    pub specification: Specification,
    /// `20·log10(recovered / true)` of the envelope-plus-margin level, per frequency.
    pub level_difference_db: Vec<f64>,
    /// The same for the straight-line specification.
    pub line_difference_db: Vec<f64>,
}

impl TruthComparison {
    /// Largest |difference| of the two, dB.
    pub fn worst_db(&self) -> f64 {
        self.level_difference_db
            .iter()
            .chain(&self.line_difference_db)
            .fold(0.0f64, |a, d| a.max(d.abs()))
    }
}

/// The specification over `flights` (their spectra taken with `spectrum`, as
/// `FlightChain`'s `records.spectrum()`) and a test transient that meets it: the stages of
/// `beco envelope`, `beco spec` and `beco transient` ([`super::stages`]) chained.
pub fn derive(
    spectrum: &SrsSettings,
    flights: &[FlightAnalysis],
    options: &DerivationOptions,
) -> Result<Qualification, PipelineError> {
    let frequency_hz = &spectrum.frequencies_hz()?[..];
    let spectra: Vec<Vec<f64>> = flights.iter().map(|f| f.srs_rad_s2.clone()).collect();
    let envelope = Envelope::new(
        frequency_hz,
        &spectra,
        options.spec.envelope,
        options.spec.margin_db,
    )?;
    let line = smooth(frequency_hz, &envelope.level, &options.spec.smoothing)?;
    let specification = Specification::from_envelope(envelope, line);
    let transient = super::stages::test_transient(
        &specification.line,
        options.transient_octave,
        &options.synthesis,
    )?;
    let truths: Option<Vec<Vec<f64>>> = flights
        .iter()
        .map(|f| f.truth.as_ref().map(|t| t.srs_rad_s2.clone()))
        .collect();
    let truth = match truths {
        Some(spectra) if !spectra.is_empty() => {
            let truth_spec = Specification::new(frequency_hz, &spectra, &options.spec)?;
            Some(TruthComparison {
                level_difference_db: db_ratio(&specification.level, &truth_spec.level),
                line_difference_db: db_ratio(
                    &specification.line_levels(),
                    &truth_spec.line_levels(),
                ),
                specification: truth_spec,
            })
        }
        _ => None,
    };
    Ok(Qualification {
        spectrum: *spectrum,
        frequency_hz: frequency_hz.to_vec(),
        limits: transient.check_limits(&options.shaker),
        specification,
        transient,
        truth,
        model_uncertainty: None,
        model_update: None,
    })
}

fn db_ratio(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(x, y)| 20.0 * (x / y).log10())
        .collect()
}
