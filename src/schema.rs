//! The names of the quantities beco writes, made in one place: a joint's angular
//! acceleration `theta43_ddot`, a spring's torque `torque_43_44`, the torque recovered
//! at a joint `torque_41`; each stem becomes a CSV column with its unit
//! (`theta43_ddot_rad_s2`, `torque_43_44_in_lb`, `torque_41_n_m` for an SI spec) and an
//! MCAP topic (`/derived/theta43_ddot`). A prefix says whose it is (`target_`,
//! `truth_`), `_predicted` what the model re-predicts, `srs_` a spectrum.

use crate::model::JointId;
use crate::units::System;

/// Whose a quantity is, as a column prefix (`target_theta16_ddot_rad_s2`) and a topic's
/// group (`/target/theta16_ddot`): derived from a record, the target vehicle's response,
/// a synthetic record's truth.
pub const DERIVED: &str = "derived";
pub const TARGET: &str = "target";
pub const TRUTH: &str = "truth";

/// The column every spectrum and frequency table starts with.
pub const FREQUENCY_COLUMN: &str = "frequency_hz";

/// The prefix of a shock response spectrum's name (`srs_theta43_maximax_rad_s2`).
pub const SPECTRUM: &str = "srs";

/// The three spectra of one response, as name suffixes: its positive, negative and
/// maximax (the larger of the two) absolute-acceleration SRS.
pub const SPECTRUM_PARTS: [&str; 3] = ["pos", "neg", "maximax"];

/// The unit suffix of an angular acceleration.
pub const ACCELERATION_SUFFIX: &str = "rad_s2";

/// The unit label of an angular acceleration in file metadata.
pub const ACCELERATION_LABEL: &str = "rad/s^2";

/// `theta43`: the rotation of `joint`, the stem of its acceleration's names.
pub fn joint_rotation(joint: JointId) -> String {
    format!("theta{joint}")
}

/// `theta43_ddot`: the angular acceleration of `joint`.
pub fn joint_acceleration(joint: JointId) -> String {
    format!("{}_ddot", joint_rotation(joint))
}

/// `theta43_ddot_rad_s2`.
pub fn joint_acceleration_column(joint: JointId) -> String {
    column(&joint_acceleration(joint), ACCELERATION_SUFFIX)
}

/// `torque_43_44`: the torque `k·(θa − θb)` the spring `[a, b]` carries.
pub fn spring_torque([a, b]: [JointId; 2]) -> String {
    format!("torque_{a}_{b}")
}

/// `torque_41`: the torque recovered (or applied) at `joint`.
pub fn joint_torque(joint: JointId) -> String {
    format!("torque_{joint}")
}

/// A torque's column in `units`: `torque_43_44_in_lb`, `torque_41_n_m`.
pub fn torque_column(stem: &str, units: System) -> String {
    units.torque_name(stem)
}

/// `STEM_SUFFIX`: a quantity's column with its unit.
pub fn column(stem: &str, suffix: &str) -> String {
    format!("{stem}_{suffix}")
}

/// `srs_NAME`: the shock response spectrum of `NAME`.
pub fn spectrum(name: &str) -> String {
    prefixed(SPECTRUM, name)
}

/// `NAME_5.000hz`: `NAME` at one frequency (a spectrum's value as a column of a table
/// with one line per record).
pub fn at_frequency(name: &str, frequency_hz: f64) -> String {
    format!("{name}_{frequency_hz:.3}hz")
}

/// `NAME_peak`: the largest absolute value of `NAME`.
pub fn peak(name: &str) -> String {
    format!("{name}_peak")
}

/// `STEM_predicted`: what the model re-predicts of a measured quantity.
pub fn predicted(stem: &str) -> String {
    format!("{stem}_predicted")
}

/// `GROUP_NAME`: `name` of `group` ([`TARGET`], [`TRUTH`]) as a column.
pub fn prefixed(group: &str, name: &str) -> String {
    format!("{group}_{name}")
}

/// `/GROUP/STEM`: the MCAP topic of a quantity of `group` ([`DERIVED`], [`TARGET`],
/// [`TRUTH`]).
pub fn topic(group: &str, stem: &str) -> String {
    format!("/{group}/{stem}")
}
