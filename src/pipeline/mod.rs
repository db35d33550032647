//! The chains the program runs end to end: a flight record to the BECO torque that
//! explains it ([`recover`]), that torque carried to another vehicle ([`carry`]), and
//! on top of them the qualification run and the batch.
//!
//! Each stage is a plan made once (modes, transfer functions, FFT and transient plans)
//! and run on many records.

pub mod batch;
mod cache;
pub mod carry;
pub mod chain;
mod deadline;
pub mod identify;
pub mod monte_carlo;
pub mod placement;
pub mod qualify;
pub mod recover;
pub mod report;
pub mod report_html;
pub mod stages;
mod torque_keys;
pub mod update;

pub use cache::PlanCache;
pub use carry::{Carried, Carrier};
pub use chain::{ModelCheck, ModelCheckError, RecordChain, Recovered};
pub use recover::{RecoveredOutput, Recoverer, Recovery, RecoveryOptions};

use crate::flight::FlightError;
use crate::modal::ModalError;
use crate::model::ModelError;
use crate::response::ResponseError;
use crate::shock::ShockError;
use crate::signal::SignalError;

/// What can go wrong in a pipeline stage; each variant keeps the stage's own error.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Modal(#[from] ModalError),
    #[error(transparent)]
    Response(#[from] ResponseError),
    #[error(transparent)]
    Flight(#[from] FlightError),
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error(transparent)]
    Shock(#[from] ShockError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Update(#[from] crate::update::UpdateError),
    /// An output that cannot be written.
    #[error(transparent)]
    Output(#[from] crate::io::OutputError),
    /// An input that cannot be read.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The record cannot be deconvolved as it is.
    #[error("{record}: {problem}")]
    Record { record: String, problem: String },
}

impl PipelineError {
    pub fn io(path: &std::path::Path, source: std::io::Error) -> PipelineError {
        PipelineError::Io {
            path: path.display().to_string(),
            source,
        }
    }

    /// Whether the error is the user's request (a bad option) rather than the data.
    pub fn is_usage(&self) -> bool {
        match self {
            PipelineError::Response(e) => e.is_usage(),
            PipelineError::Shock(e) => e.is_usage(),
            PipelineError::Update(e) => e.is_usage(),
            PipelineError::Model(ModelError::UnknownPoint { .. }) => true,
            _ => false,
        }
    }
}
