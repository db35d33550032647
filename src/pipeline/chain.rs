//! The one per-record flight chain that `qualify`, `batch` and `deconvolve` run: a
//! record → its recovered torque ([`Recoverer`]), checked against the source model
//! ([`ModelChecker`]) → the shock response spectra of what the caller asks (the
//! measured θ̈, or the target's response to the torque, carried by a [`super::Carrier`]).
//! Each command adds only its own outputs: qualify the truth run and the
//! specification, batch its record folders, deconvolve its files and Monte Carlo.

use super::identify::{IdentificationOptions, ModelCheckSummary, ModelChecker};
use super::{PipelineError, PlanCache, Recoverer, Recovery};
use crate::flight::FlightRecord;
use crate::model::Model;
use crate::shock::{Srs, SrsPlan, SrsSettings};
use std::sync::Arc;

/// The recovery, the model check and the spectra, planned once for many records.
pub struct RecordChain {
    recoverer: Recoverer,
    /// Checks each record against the source model (`None`: no check).
    checker: Option<ModelChecker>,
    spectrum: SrsSettings,
    srs_plans: PlanCache<u64, SrsPlan>,
}

/// Why a record could not be checked against the model (a record too short to
/// identify, a channel at other times than the torque): a warning, never a failure of
/// the record, which still gives its torque.
#[derive(Debug, Clone, thiserror::Error)]
#[error("the model could not be checked against the record: {0}")]
pub struct ModelCheckError(#[source] Arc<PipelineError>);

impl ModelCheckError {
    pub fn new(problem: PipelineError) -> Self {
        ModelCheckError(Arc::new(problem))
    }
}

/// A record against the source model: its summary, or why it could not be checked.
pub type ModelCheck = Result<ModelCheckSummary, ModelCheckError>;

/// A record's model check as its JSON report writes it: the summary, `{"error": why}`,
/// or `null` when the check is off.
pub fn model_check_json(check: Option<&ModelCheck>) -> serde_json::Value {
    match check {
        None => serde_json::Value::Null,
        Some(Ok(summary)) => serde_json::json!(summary),
        Some(Err(reason)) => serde_json::json!({ "error": reason.to_string() }),
    }
}

/// A record through the chain: its recovery and its check against the model.
#[derive(Debug, Clone)]
pub struct Recovered {
    pub recovery: Recovery,
    /// The record against the source model, or why it could not be checked (`None`
    /// when the check is off).
    pub model_check: Option<ModelCheck>,
}

impl RecordChain {
    /// The chain of `recoverer`, each record checked against its model (the check's
    /// default options) when `model_check`, spectra taken with `spectrum` (checked here,
    /// so that a bad Q or frequency range is the request's, not every record's).
    pub fn new(
        recoverer: Recoverer,
        model_check: bool,
        spectrum: SrsSettings,
    ) -> Result<RecordChain, PipelineError> {
        spectrum.check()?;
        let checker = model_check
            .then(|| checker_of(&recoverer, IdentificationOptions::default()))
            .transpose()?;
        Ok(RecordChain {
            recoverer,
            checker,
            spectrum,
            srs_plans: PlanCache::default(),
        })
    }

    /// The same chain with another model of the flown vehicle (an updated one): the
    /// recovery (with the same options) and the model check remade for it.
    pub fn with_source(mut self, source: &Model) -> Result<RecordChain, PipelineError> {
        let recoverer = Recoverer::new(source, self.recoverer.options().clone())?;
        if let Some(checker) = &self.checker {
            self.checker = Some(checker_of(&recoverer, checker.options().clone())?);
        }
        self.recoverer = recoverer;
        Ok(self)
    }

    /// The same chain without the model check.
    pub fn without_model_check(mut self) -> RecordChain {
        self.checker = None;
        self
    }

    /// The recovery: its model and options.
    pub fn recoverer(&self) -> &Recoverer {
        &self.recoverer
    }

    /// The spectra's settings.
    pub fn spectrum(&self) -> &SrsSettings {
        &self.spectrum
    }

    /// The record's recovered torque and its check against the model.
    pub fn recover(&self, record: &FlightRecord) -> Result<Recovered, PipelineError> {
        let recovery = self.recoverer.recover(record)?;
        let model_check = self
            .checker
            .as_ref()
            .map(|c| c.check_summary(record, &recovery));
        Ok(Recovered {
            recovery,
            model_check,
        })
    }

    /// The spectra of an angular acceleration sampled every `dt_s` (the plan made once
    /// per step).
    pub fn srs(&self, accel_rad_s2: &[f64], dt_s: f64) -> Result<Srs, PipelineError> {
        Ok(self.srs_plan(dt_s)?.run(accel_rad_s2)?)
    }

    /// The maximax absolute-acceleration SRS of an angular acceleration sampled every
    /// `dt_s`.
    pub fn maximax(&self, accel_rad_s2: &[f64], dt_s: f64) -> Result<Vec<f64>, PipelineError> {
        Ok(self.srs(accel_rad_s2, dt_s)?.absacc.overall.maximax())
    }

    fn srs_plan(&self, dt_s: f64) -> Result<Arc<SrsPlan>, PipelineError> {
        Ok(self
            .srs_plans
            .get_or_make(dt_s.to_bits(), || self.spectrum.plan(dt_s))?)
    }
}

/// The check of the records that `recoverer` recovers, against its model.
fn checker_of(
    recoverer: &Recoverer,
    options: IdentificationOptions,
) -> Result<ModelChecker, PipelineError> {
    ModelChecker::new(recoverer.model(), &recoverer.options().input, options)
}
