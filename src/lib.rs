//! # beco — launch-vehicle torsional dynamics and flight-data interpretation
//!
//! From lumped torsional spring-mass models of a space vehicle (NASA/JPL TM 33-277,
//! Garba, Gayman and Wada, 1968), `beco` computes free-free modes and the responses
//! built on them.
//!
//! ## Conventions
//!
//! - **Units** follow the memorandum unless a spec says otherwise: stations in inches,
//!   inertias in lb·in² (*weight* units), stiffness in in·lb/rad, g = 386 in/s². The mass
//!   moment of inertia of a joint is `inertia / g` (lb·in·s²). SI specs (`kg*m^2`,
//!   `N*m/rad`, `m`) work in kg·m², N·m/rad and m. See [`units`].
//! - **Mode shapes** are normalized to unit generalized mass, `φᵀ (I/g) φ = 1`, as the
//!   memorandum's Tables 3, 4, 6 and 7 are. A shape's sign is arbitrary; `beco` makes the
//!   largest-magnitude component of each mode positive.
//! - **Modes** are sorted by frequency. A free-free model has exactly one rigid-body mode
//!   per connected part, at 0 Hz, counted from connectivity and checked against the
//!   uniform rotation.
//! - **Joints of zero inertia** are condensed out statically (exactly), not given a
//!   fictitious mass.
//! - **Joint ids** are the spec's (the memorandum's joint numbers); points may also be
//!   named in the spec's `[points]` table.
//! - **Responses** ([`response`]) take torques at joints and give joint angles, angular
//!   velocities and accelerations, or the torque `k·(θa − θb)` a spring carries (positive
//!   when `a` is turned ahead of `b`); torque histories are linear between samples.
//! - **Flight records** ([`flight`]) carry integer time stamps in ns (MCAP log time) and
//!   accelerometer samples in g; a joint's angular acceleration is the mean over its
//!   spec sensors of `polarity · ratio · g · a / radius` (rad/s²), written as
//!   `/derived/thetaN_ddot` (MCAP) or `thetaN_ddot_rad_s2` (CSV, `time_s` from the
//!   record's first sample).
//! - **Shock response spectra** ([`shock`]) are of base-excitation SDOFs, Q = 10 by
//!   default (ζ = 1/(2Q)), the input linear between samples (ramp-invariant filters);
//!   negative spectra are magnitudes; residual spectra are exact free-vibration peaks
//!   after the last sample; octave frequencies are `fmin·2^(k/N)`.
//! - **Recovered torques** ([`pipeline`]) are the change from the state at the record's
//!   start, in·lb, one sample per record sample; carried to a target, they act from rest
//!   at its first sample. Test specifications are maximax absolute-acceleration SRS of
//!   the target's field-joint angular acceleration (rad/s²), enveloped over flights.

pub mod error;
pub mod flight;
pub mod io;
pub mod modal;
pub mod model;
pub mod pipeline;
pub mod plot;
pub mod response;
pub mod schema;
pub mod shock;
pub mod signal;
pub mod synth;
pub mod synthesis;
pub mod units;
pub mod update;

pub use flight::{FlightError, FlightRecord};
pub use modal::{ModalError, Modes};
pub use model::{LoadOptions, Model, ModelError};
