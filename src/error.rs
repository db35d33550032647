//! What kind of failure an error is, in one place: every library error type says
//! whether it is the user's request ([`ErrorKind::Usage`]), the data
//! ([`ErrorKind::Data`]), a run that completed without some of its inputs
//! ([`ErrorKind::Partial`]) or an output write that failed during the run
//! ([`ErrorKind::Output`]; an output found unwritable by the checks before any work is
//! the request's: usage);
//! the program maps each kind to its exit code (README, "When something goes wrong").
//!
//! [`ErrorKind::of_chain`] looks through an error and its sources for the first one
//! that has a kind, so that a context added on the way up never hides it.

use std::error::Error;

/// The kind of a failure, and so the program's exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A bad flag, an unknown point, an output that is an input or that the checks before
    /// any work find cannot be written (its folder missing, read-only, a file): exit 2.
    Usage,
    /// A spec, record or table that cannot be used as it is: exit 3.
    Data,
    /// A run that wrote its results without some of its inputs (each reported): exit 4.
    Partial,
    /// An output write that failed during the run, after the checks (a full disk, a
    /// folder removed meanwhile): exit 5.
    Output,
}

impl ErrorKind {
    /// The exit code of this kind.
    pub fn exit_code(self) -> u8 {
        match self {
            ErrorKind::Usage => 2,
            ErrorKind::Data => 3,
            ErrorKind::Partial => 4,
            ErrorKind::Output => 5,
        }
    }

    /// The kind of the first error of `error`'s chain (itself, then its sources) that
    /// has one; `None` for an error of no kind (an internal failure).
    pub fn of_chain(error: &(dyn Error + 'static)) -> Option<ErrorKind> {
        let mut cause = Some(error);
        while let Some(e) = cause {
            if let Some(kind) = ErrorKind::of(e) {
                return Some(kind);
            }
            cause = e.source();
        }
        None
    }

    /// The kind of `error` itself (not its sources), if it is a library error that
    /// has one.
    pub fn of(error: &(dyn Error + 'static)) -> Option<ErrorKind> {
        macro_rules! kinds {
            ($($t:ty),* $(,)?) => {
                $(if let Some(e) = error.downcast_ref::<$t>() {
                    return e.kind();
                })*
            };
        }
        kinds!(
            UsageError,
            DataError,
            PartialFailure,
            crate::io::OutputError,
            crate::pipeline::batch::BatchError,
            crate::pipeline::PipelineError,
            crate::model::ModelError,
            crate::model::AttachError,
            crate::modal::ModalError,
            crate::response::ResponseError,
            crate::signal::SignalError,
            crate::shock::ShockError,
            crate::synthesis::SynthesisError,
            crate::update::UpdateError,
            crate::io::measured::MeasuredError,
            crate::update::write::WriteError,
            crate::flight::FlightError,
            crate::synth::SynthError,
            crate::plot::PlotError,
            crate::pipeline::ModelCheckError,
        );
        None
    }
}

/// An error that knows its kind (`None`: look at its source).
pub trait Kind {
    fn kind(&self) -> Option<ErrorKind>;
}

/// A usage error found after flag parsing (for example an unknown point name).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// A result that cannot be accepted as it is (a shaker limit exceeded): a data error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DataError(pub String);

/// A run that wrote its results but could not use every input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct PartialFailure(pub String);

impl Kind for UsageError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(ErrorKind::Usage)
    }
}

impl Kind for DataError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(ErrorKind::Data)
    }
}

impl Kind for PartialFailure {
    fn kind(&self) -> Option<ErrorKind> {
        Some(ErrorKind::Partial)
    }
}

impl Kind for crate::io::OutputError {
    fn kind(&self) -> Option<ErrorKind> {
        use crate::io::OutputError;
        Some(match self {
            OutputError::Unwritable { .. } => ErrorKind::Output,
            OutputError::MissingFolder { .. }
            | OutputError::Refused { .. }
            | OutputError::IsInput { .. }
            | OutputError::Collision { .. }
            | OutputError::Locked { .. } => ErrorKind::Usage,
        })
    }
}

impl Kind for crate::pipeline::batch::BatchError {
    fn kind(&self) -> Option<ErrorKind> {
        use crate::pipeline::batch::BatchError;
        match self {
            BatchError::Output(e) => e.kind(),
            BatchError::Pipeline(e) => e.kind(),
            _ if self.is_usage() => Some(ErrorKind::Usage),
            _ if self.is_data() => Some(ErrorKind::Data),
            _ => None,
        }
    }
}

impl Kind for crate::pipeline::PipelineError {
    fn kind(&self) -> Option<ErrorKind> {
        use crate::pipeline::PipelineError;
        match self {
            PipelineError::Plot(e) => e.kind(),
            PipelineError::Output(e) => e.kind(),
            PipelineError::Flight(e) => e.kind(),
            _ if self.is_usage() => Some(ErrorKind::Usage),
            _ => Some(ErrorKind::Data),
        }
    }
}

impl Kind for crate::model::ModelError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(match self {
            crate::model::ModelError::UnknownPoint { .. } => ErrorKind::Usage,
            _ => ErrorKind::Data,
        })
    }
}

impl Kind for crate::response::ResponseError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(if self.is_usage() {
            ErrorKind::Usage
        } else {
            ErrorKind::Data
        })
    }
}

impl Kind for crate::shock::ShockError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(if self.is_usage() {
            ErrorKind::Usage
        } else {
            ErrorKind::Data
        })
    }
}

impl Kind for crate::update::UpdateError {
    fn kind(&self) -> Option<ErrorKind> {
        Some(if self.is_usage() {
            ErrorKind::Usage
        } else {
            ErrorKind::Data
        })
    }
}

impl Kind for crate::plot::PlotError {
    fn kind(&self) -> Option<ErrorKind> {
        use crate::plot::PlotError;
        Some(match self {
            PlotError::Format { .. } | PlotError::Disabled { .. } => ErrorKind::Usage,
            PlotError::Output(e) => return e.kind(),
            PlotError::Draw { .. } => ErrorKind::Data,
        })
    }
}

/// The errors that are always in the data: a spec, record, table or model that cannot
/// be used as it is.
macro_rules! data_errors {
    ($($t:ty),* $(,)?) => {
        $(impl Kind for $t {
            fn kind(&self) -> Option<ErrorKind> {
                Some(ErrorKind::Data)
            }
        })*
    };
}

data_errors!(
    crate::model::AttachError,
    crate::modal::ModalError,
    crate::signal::SignalError,
    crate::synthesis::SynthesisError,
    crate::io::measured::MeasuredError,
    crate::update::write::WriteError,
);

/// A record that could not be checked against the model is a warning; raised, its
/// kind is its source's.
impl Kind for crate::pipeline::ModelCheckError {
    fn kind(&self) -> Option<ErrorKind> {
        None
    }
}

impl Kind for crate::flight::FlightError {
    fn kind(&self) -> Option<ErrorKind> {
        match self {
            crate::flight::FlightError::Output(e) => e.kind(),
            _ => Some(ErrorKind::Data),
        }
    }
}

impl Kind for crate::synth::SynthError {
    fn kind(&self) -> Option<ErrorKind> {
        match self {
            crate::synth::SynthError::Flight(e) => e.kind(),
            _ => Some(ErrorKind::Data),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kind_is_found_below_a_context() {
        let failure = PartialFailure("2 of 4 records failed".into());
        let wrapped = anyhow::Error::new(failure).context("qualify");
        let kind = wrapped.chain().find_map(ErrorKind::of);
        assert_eq!(kind, Some(ErrorKind::Partial));
        let plain = std::io::Error::other("disk on fire");
        assert_eq!(ErrorKind::of_chain(&plain), None);
    }

    /// Every error type of the library (a `thiserror` derive under `src/`) is in
    /// [`ErrorKind::of`]'s list, so none can reach the program as an error of no kind
    /// (exit 1) for want of being listed; the list needs each to implement [`Kind`].
    #[test]
    fn every_library_error_type_is_classified() {
        let this = include_str!("error.rs");
        let list = &this[this.find("kinds!(\n").unwrap()..];
        let list = &list[..list.find(");").unwrap()];
        let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let types = error_types(&src);
        assert!(types.len() >= 20, "found only {types:?}");
        for (file, name) in types {
            assert!(
                list.contains(&format!("::{name},")) || list.contains(&format!(" {name},")),
                "{file}: the error type {name} is not in ErrorKind::of's list"
            );
        }
    }

    /// The types that derive `thiserror::Error` in the source files under `dir`.
    fn error_types(dir: &std::path::Path) -> Vec<(String, String)> {
        let mut found = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                found.extend(error_types(&path));
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                for (i, line) in lines.iter().enumerate() {
                    let derives_error = line.trim_start().starts_with("#[derive(")
                        && (line.contains("thiserror::Error") || line.contains(" Error)"));
                    let declared = lines[i + 1..].iter().take(4).find_map(|l| {
                        let after = l.split_once("struct ").or(l.split_once("enum "))?.1;
                        Some(
                            after
                                .split(|c: char| !c.is_alphanumeric())
                                .next()?
                                .to_string(),
                        )
                    });
                    if let (true, Some(name)) = (derives_error, declared) {
                        found.push((path.display().to_string(), name));
                    }
                }
            }
        }
        found
    }

    #[test]
    fn an_output_refused_up_front_is_usage_and_a_failed_write_an_output_error() {
        let missing = crate::io::OutputError::MissingFolder {
            path: "a/b.csv".into(),
            folder: "a".into(),
        };
        assert_eq!(ErrorKind::of_chain(&missing), Some(ErrorKind::Usage));
        let full = crate::io::OutputError::unwritable(std::path::Path::new("t.csv"), "disk full");
        assert_eq!(ErrorKind::of_chain(&full), Some(ErrorKind::Output));
        assert_eq!(ErrorKind::Output.exit_code(), 5);
        let collision = crate::io::OutputError::Collision {
            path: "t.csv".into(),
            first: "a".into(),
            second: "b".into(),
        };
        assert_eq!(ErrorKind::of_chain(&collision), Some(ErrorKind::Usage));
    }
}
