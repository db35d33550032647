//! The raw TOML form of a model spec, as people write it. Nothing here is validated;
//! [`super::Model::from_spec_str`] turns it into a [`super::Model`] or an error with a
//! place in the file.

use super::JointId;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpecFile {
    pub name: Spanned<String>,
    #[serde(default)]
    pub source: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    #[serde(default)]
    pub allow_disconnected: bool,
    #[serde(default)]
    pub joints: Vec<Spanned<JointSpec>>,
    #[serde(default)]
    pub springs: Vec<Spanned<SpringSpec>>,
    #[serde(default)]
    pub units: Option<UnitsSpec>,
    #[serde(default)]
    pub damping: Option<DampingSpec>,
    #[serde(default)]
    pub points: BTreeMap<String, Spanned<JointId>>,
    #[serde(default)]
    pub sensors: Vec<Spanned<SensorSpec>>,
    #[serde(default)]
    pub components: Vec<Spanned<super::ComponentEntry>>,
    #[serde(default)]
    pub reference: Option<ReferenceSpec>,
    #[serde(default)]
    pub uncertainty: Option<UncertaintySpec>,
    #[serde(default)]
    pub update: Option<UpdateSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct JointSpec {
    pub id: Spanned<JointId>,
    pub station: Spanned<f64>,
    pub inertia: Spanned<f64>,
    #[serde(default)]
    pub label: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpringSpec {
    pub between: Spanned<[JointId; 2]>,
    pub k: Spanned<f64>,
    #[serde(default)]
    pub label: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct UnitsSpec {
    #[serde(default)]
    pub station: Option<Spanned<String>>,
    #[serde(default)]
    pub inertia: Option<Spanned<String>>,
    #[serde(default)]
    pub stiffness: Option<Spanned<String>>,
    #[serde(default)]
    pub g: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct DampingSpec {
    #[serde(default)]
    pub default_zeta: Option<Spanned<f64>>,
    #[serde(default)]
    pub modes: Vec<Spanned<ModeDampingSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ModeDampingSpec {
    /// 1-based index among the elastic modes.
    pub mode: usize,
    pub zeta: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SensorSpec {
    pub name: String,
    /// `accelerometer` (the default) or `strain`.
    #[serde(default)]
    pub kind: Option<Spanned<String>>,
    #[serde(default)]
    pub topic: Option<String>,
    /// Accelerometers: the joint, the radius and the ratio.
    #[serde(default)]
    pub joint: Option<Spanned<JointId>>,
    #[serde(default)]
    pub radius: Option<Spanned<f64>>,
    #[serde(default)]
    pub ratio: Option<Spanned<f64>>,
    /// Strain gauges: the spring, the gain and the unit of the readings.
    #[serde(default)]
    pub spring: Option<Spanned<[JointId; 2]>>,
    #[serde(default)]
    pub gain: Option<Spanned<f64>>,
    #[serde(default)]
    pub unit: Option<Spanned<String>>,
    #[serde(default = "one")]
    pub polarity: Spanned<f64>,
}

fn one() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ReferenceSpec {
    pub source: String,
    #[serde(default)]
    pub description: Option<String>,
    pub joints: Spanned<Vec<JointId>>,
    pub frequency_tolerance_pct: f64,
    pub shape_tolerance_pct: f64,
    #[serde(default)]
    pub damping_tolerance_pct: Option<f64>,
    #[serde(default)]
    pub modes: Vec<Spanned<ReferenceModeSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ReferenceModeSpec {
    pub frequency_hz: f64,
    pub shape: Vec<f64>,
    #[serde(default)]
    pub printed_hz: Option<f64>,
    #[serde(default)]
    pub mode: Option<usize>,
    #[serde(default)]
    pub note: Option<String>,
    #[serde(default)]
    pub known_discrepancy: bool,
    #[serde(default)]
    pub vanishing: bool,
    #[serde(default)]
    pub damping_ratio: Option<f64>,
}

/// `[uncertainty]`: 1σ (log-normal, percent) per spring, per inertia, for damping.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct UncertaintySpec {
    #[serde(default)]
    pub note: Option<String>,
    #[serde(default)]
    pub damping_sigma_pct: Option<Spanned<f64>>,
    #[serde(default)]
    pub damping_modes: Option<Spanned<String>>,
    #[serde(default)]
    pub springs: Vec<Spanned<SpringUncertaintySpec>>,
    #[serde(default)]
    pub inertias: Vec<Spanned<InertiaUncertaintySpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SpringUncertaintySpec {
    pub between: Spanned<[JointId; 2]>,
    pub sigma_pct: Spanned<f64>,
    #[serde(default)]
    pub note: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InertiaUncertaintySpec {
    pub joint: Spanned<JointId>,
    pub sigma_pct: Spanned<f64>,
    #[serde(default)]
    pub note: Option<String>,
}

/// `[update]`: written by `beco update`: where the spec came from and the posterior of
/// its updated parameters.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct UpdateSpec {
    #[serde(default)]
    pub by: Option<String>,
    #[serde(default)]
    pub date: Option<String>,
    #[serde(default)]
    pub from_spec: Option<String>,
    #[serde(default)]
    pub from_spec_sha256: Option<String>,
    #[serde(default)]
    pub damping: Option<String>,
    #[serde(default)]
    pub records: Vec<RecordHashSpec>,
    #[serde(default)]
    pub chi2_before: Option<f64>,
    #[serde(default)]
    pub chi2_after: Option<f64>,
    #[serde(default)]
    pub data_count: Option<usize>,
    #[serde(default)]
    pub variance_scale: Option<f64>,
    #[serde(default)]
    pub parameters: Vec<Spanned<PosteriorParameterSpec>>,
    #[serde(default)]
    pub correlation: Option<Spanned<Vec<Vec<f64>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RecordHashSpec {
    pub path: String,
    pub sha256: String,
}

/// One updated parameter: exactly one of `spring`, `inertia`, `damping`,
/// `damping_mode` says which.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PosteriorParameterSpec {
    /// For the reader; the parameter is what the other keys say.
    #[serde(default, rename = "name")]
    pub _name: Option<String>,
    #[serde(default)]
    pub spring: Option<Spanned<[JointId; 2]>>,
    #[serde(default)]
    pub inertia: Option<Spanned<JointId>>,
    #[serde(default)]
    pub damping: Option<Spanned<String>>,
    #[serde(default)]
    pub damping_mode: Option<Spanned<usize>>,
    pub before: f64,
    pub after: Spanned<f64>,
    pub prior_sigma_pct: f64,
    pub sigma_pct: Spanned<f64>,
    #[serde(default)]
    pub seen: Option<bool>,
}
