//! Responses of a [`Model`] to torques at its joints: frequency response functions
//! ([`Frf`]), exact modal transients ([`TransientPlan`]), the torques carried by springs
//! ([`SpringRef`]), and the forcing histories that drive them ([`Shape`], [`BecoTorque`],
//! [`TimeHistory`]).
//!
//! Conventions:
//! - inputs are torques in the system's torque unit (in·lb for the memorandum's specs) at
//!   joints; outputs are the angle (rad), angular velocity (rad/s) and angular
//!   acceleration (rad/s²) of joints, or the torque `k·(θa − θb)` carried by the spring
//!   joining joints `a` and `b` (positive when `a` is turned ahead of `b`);
//! - responses are built on the free-free modes of [`crate::modal::solve`] (unit
//!   generalized mass); the rigid-body modes are undamped, each elastic mode has the
//!   damping ratio of [`modal_damping`];
//! - the modal expansion is exact at joints with inertia; at a massless joint it lacks the
//!   local static deflection under a torque applied at a massless joint.

mod forcing;
mod frf;
mod step;
mod transient;

pub use forcing::{BecoTorque, Shape, TimeHistory};
pub use frf::{fft_grid_hz, parse_grid_hz, Frf, PoleFactors};
pub use step::ModeStep;
pub use transient::{
    InitialConditions, ModeSelection, OutputTruncation, Response, TransientPlan, Truncation,
    TruncationReport,
};

use crate::modal::Modes;
use crate::model::{Damping, JointId, Model};
use crate::schema;
use crate::units::System;

/// Errors of response computations and of their inputs.
#[derive(Debug, thiserror::Error)]
pub enum ResponseError {
    #[error("{model}: no spring joins joints {a} and {b}")]
    UnknownSpring {
        model: String,
        a: JointId,
        b: JointId,
    },
    #[error("`{text}` does not name a spring; write it as A-B, two points joined by a spring (e.g. 5-43)")]
    BadSpringName { text: String },
    #[error("time step {dt_s} s: it must be finite and positive")]
    BadTimeStep { dt_s: f64 },
    #[error("duration {duration_s} s: it must be finite and not negative")]
    BadDuration { duration_s: f64 },
    #[error("{what} would need {count} samples; the limit is {limit}")]
    TooManySamples {
        what: &'static str,
        count: f64,
        limit: usize,
    },
    #[error("damping ratio {zeta} of elastic mode {mode}: it must be finite and not negative")]
    BadDamping { mode: usize, zeta: f64 },
    #[error("{count} torque histories given for {expected} input(s)")]
    InputCount { expected: usize, count: usize },
    #[error("the torque histories have {lengths:?} samples; they must all have the same number, at least 1")]
    InputLength { lengths: Vec<usize> },
    #[error("input {input}: sample {index} is {value}; torques must be finite")]
    NonFiniteTorque {
        input: usize,
        index: usize,
        value: f64,
    },
    #[error("initial conditions give {given} values for a model of {joints} joints")]
    InitialLength { given: usize, joints: usize },
    #[error("frequency {frequency_hz} Hz: it must be finite and not negative")]
    BadFrequency { frequency_hz: f64 },
    #[error(
        "the {quantity} response is infinite at 0 Hz (the rigid-body mode); start the frequency grid above 0"
    )]
    ZeroFrequency { quantity: &'static str },
    #[error("frequency grid `{text}`: {problem}")]
    BadGrid { text: String, problem: String },
    #[error("force shape `{text}`: {problem}")]
    BadShape { text: String, problem: String },
    #[error("{path}: cannot read the time history: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: {found} torque column(s) after `time_s` ({names}) but {expected} input point(s) given; \
         give one column per input, in the order of the inputs"
    )]
    ColumnCount {
        path: String,
        found: usize,
        names: String,
        expected: usize,
    },
    #[error(
        "{path}: column `{column}` is in {unit}, but the model's torques are in {expected}; \
         convert it (or give a spec in {unit}'s unit system)"
    )]
    TorqueUnit {
        path: String,
        column: String,
        unit: &'static str,
        expected: &'static str,
    },
    #[error("{path}, line {line}: {problem}")]
    Csv {
        path: String,
        line: usize,
        problem: String,
    },
}

impl ResponseError {
    /// Whether the error is in what the user asked for (a name, a shape, a grid) rather
    /// than in data (a file, a model).
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            ResponseError::UnknownSpring { .. }
                | ResponseError::BadSpringName { .. }
                | ResponseError::BadTimeStep { .. }
                | ResponseError::BadDuration { .. }
                | ResponseError::TooManySamples { .. }
                | ResponseError::BadDamping { .. }
                | ResponseError::BadFrequency { .. }
                | ResponseError::ZeroFrequency { .. }
                | ResponseError::BadGrid { .. }
                | ResponseError::BadShape { .. }
        )
    }
}

/// Most samples a built-in history or a frequency grid may have, and most values
/// (samples × outputs) a transient may return: 5·10⁷, 400 MB, so that a mistyped `--dt`
/// is an error, not an allocation failure.
pub const MAX_SAMPLES: usize = 50_000_000;

/// A spring, oriented: its torque is `k·(θa − θb)`, `a` and `b` joint indices in the
/// order the user named them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpringRef {
    pub a: usize,
    pub b: usize,
    /// Stiffness in the consistent system.
    pub k: f64,
}

impl SpringRef {
    /// The spring joining joint indices `a` and `b` (either order in the spec).
    pub fn find(model: &Model, a: usize, b: usize) -> Result<SpringRef, ResponseError> {
        model
            .springs()
            .iter()
            .find(|s| (s.a == a && s.b == b) || (s.a == b && s.b == a))
            .map(|s| SpringRef { a, b, k: s.k })
            .ok_or_else(|| ResponseError::UnknownSpring {
                model: model.origin().to_string(),
                a: model.joints()[a].id,
                b: model.joints()[b].id,
            })
    }

    /// Splits `A-B` into its two point names.
    pub fn split_name(text: &str) -> Result<(&str, &str), ResponseError> {
        text.trim()
            .split_once('-')
            .filter(|(a, b)| !a.trim().is_empty() && !b.trim().is_empty())
            .map(|(a, b)| (a.trim(), b.trim()))
            .ok_or_else(|| ResponseError::BadSpringName {
                text: text.to_string(),
            })
    }
}

/// What a response is taken of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// Angle of a joint (index), rad.
    Angle(usize),
    /// Angular velocity of a joint, rad/s.
    Velocity(usize),
    /// Angular acceleration of a joint, rad/s².
    Acceleration(usize),
    /// Torque carried by a spring, in the system's torque unit.
    Torque(SpringRef),
}

impl Output {
    /// The quantity's name: `angle`, `velocity`, `acceleration` or `torque`.
    pub fn quantity(&self) -> &'static str {
        match self {
            Output::Angle(_) => "angle",
            Output::Velocity(_) => "velocity",
            Output::Acceleration(_) => "acceleration",
            Output::Torque(_) => "torque",
        }
    }

    /// Column name with point and unit: `theta43_rad`, `theta43_dot_rad_s`,
    /// `theta43_ddot_rad_s2`, `torque_5_43_in_lb` (`_n_m` in SI).
    pub fn column_name(&self, model: &Model) -> String {
        let id = |j: usize| model.joints()[j].id;
        match *self {
            Output::Angle(j) => format!("theta{}_rad", id(j)),
            Output::Velocity(j) => format!("theta{}_dot_rad_s", id(j)),
            Output::Acceleration(j) => schema::joint_acceleration_column(id(j)),
            Output::Torque(s) => schema::torque_column(
                &schema::spring_torque([id(s.a), id(s.b)]),
                model.units().system,
            ),
        }
    }

    /// Unit label of the output in `system`.
    pub fn unit(&self, system: System) -> &'static str {
        match self {
            Output::Angle(_) => "rad",
            Output::Velocity(_) => "rad/s",
            Output::Acceleration(_) => "rad/s^2",
            Output::Torque(_) => system.torque_label(),
        }
    }

    /// The output's value per unit of modal coordinate in mode `r` (its "shape"):
    /// `φ_j` for a joint, `k·(φa − φb)` for a spring, exactly 0 for a spring in a
    /// rigid-body mode.
    pub fn modal_coefficient(&self, modes: &Modes, r: usize) -> f64 {
        match *self {
            Output::Angle(j) | Output::Velocity(j) | Output::Acceleration(j) => {
                modes.component(r, j)
            }
            Output::Torque(_) if modes.is_rigid(r) => 0.0,
            Output::Torque(s) => s.k * (modes.component(r, s.a) - modes.component(r, s.b)),
        }
    }
}

/// Damping ratio per mode (0 for the rigid-body modes, [`Damping::zeta`] for the elastic
/// ones), checked finite and not negative.
pub fn modal_damping(modes: &Modes, damping: &Damping) -> Result<Vec<f64>, ResponseError> {
    (0..modes.len())
        .map(|r| match modes.elastic_index(r) {
            None => Ok(0.0),
            Some(e) => {
                let zeta = damping.zeta(e);
                if zeta.is_finite() && zeta >= 0.0 {
                    Ok(zeta)
                } else {
                    Err(ResponseError::BadDamping { mode: e, zeta })
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests;
