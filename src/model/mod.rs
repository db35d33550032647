//! Model specs: parsing, validation and assembly.
//!
//! A spec (TOML, see `DESIGN.md` and `specs/`) becomes a [`Model`] only through
//! [`Model::from_spec_str`] / [`Model::load`], which check everything the numerical core
//! relies on: known joints, unique ids, finite non-negative inertias, finite positive
//! stiffnesses, no joint without a spring, connectivity (unless allowed), known units.
//! Every error names the file, the line and column, and the problem.

mod spec;

use crate::units::{InertiaUnit, LengthUnit, StiffnessUnit, System, TorqueUnit};
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::ops::Range;
use toml::Spanned;

pub use components::{
    AttachError, AttachedComponent, Attacher, BranchJoint, ComponentEntry, Form, ModalComponent,
};
pub use parameter::{apply, uncertain_parameters, Parameter};
pub use posterior::{Posterior, PosteriorParameter, RecordHash};
pub use reference::{ReferenceMode, ReferenceTable};
pub use uncertainty::{DampingScope, Spread, Uncertainty};

mod components;
mod parameter;
mod posterior;
mod reference;
mod uncertainty;

/// A joint's identifier as written in the spec (the memorandum's joint numbers), never
/// a row index: the row of a joint in the model's matrices is a `usize` that only
/// [`Model::joint_index`] gives, so the two cannot be mixed. It reads and writes as the
/// bare number (`Display`, `FromStr`, serde and `Debug` alike: `[43, 44]` in a message).
#[derive(
    Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Deserialize, serde::Serialize,
)]
#[serde(transparent)]
pub struct JointId(u32);

impl JointId {
    /// The joint numbered `number` in the spec.
    pub const fn new(number: u32) -> Self {
        JointId(number)
    }

    /// The number the spec writes for this joint.
    pub const fn number(self) -> u32 {
        self.0
    }
}

impl fmt::Display for JointId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl fmt::Debug for JointId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl std::str::FromStr for JointId {
    type Err = std::num::ParseIntError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        text.parse().map(JointId)
    }
}

/// A lumped inertia on the roll axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub id: JointId,
    /// Station in the spec's station unit.
    pub station: f64,
    /// Inertia as written, in the spec's inertia unit.
    pub inertia: f64,
    /// Mass moment of inertia in the consistent system (lb·in·s² or kg·m²); zero for a
    /// massless joint, which the modal solver condenses out statically.
    pub mass_inertia: f64,
    pub label: Option<String>,
}

/// A massless torsional spring between two joints (indices into [`Model::joints`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Spring {
    pub a: usize,
    pub b: usize,
    /// Stiffness in the consistent system (in·lb/rad or N·m/rad).
    pub k: f64,
    pub label: Option<String>,
}

/// Units of the spec and the consistent system derived from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Units {
    pub system: System,
    pub station: LengthUnit,
    pub inertia: InertiaUnit,
    pub stiffness: StiffnessUnit,
    /// Gravitational acceleration in the system's length unit per s² (386 in/s² by default).
    pub g: f64,
}

impl Units {
    /// The memorandum's units: in, lb·in² (weight), in·lb/rad, g = 386 in/s².
    pub fn memorandum() -> Self {
        Units {
            system: System::InchPound,
            station: LengthUnit::Inch,
            inertia: InertiaUnit::LbIn2Weight,
            stiffness: StiffnessUnit::InLbPerRad,
            g: crate::units::G_IN_S2,
        }
    }
}

/// Modal damping: a default ratio and per-mode overrides (1-based elastic mode index).
#[derive(Debug, Clone, PartialEq)]
pub struct Damping {
    pub default_zeta: f64,
    pub per_mode: BTreeMap<usize, f64>,
}

impl Damping {
    /// The damping ratio of the elastic mode with 1-based index `elastic_index`.
    pub fn zeta(&self, elastic_index: usize) -> f64 {
        self.per_mode
            .get(&elastic_index)
            .copied()
            .unwrap_or(self.default_zeta)
    }
}

/// A flight sensor declared in the spec (`[[sensors]]`): what its channel measures, and
/// how its readings convert to the model's quantities.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    pub name: String,
    /// MCAP topic (CSV columns and WAV channels go by `name`).
    pub topic: String,
    pub polarity: f64,
    pub kind: SensorKind,
}

/// What a sensor measures (DESIGN.md, "Model spec").
#[derive(Debug, Clone, PartialEq)]
pub enum SensorKind {
    /// An accelerometer that stands for the rotation of a joint (DESIGN.md,
    /// "Conventions"): its reading `a` (g) gives `θ̈ = polarity · ratio · g · a / radius`.
    Accelerometer {
        joint: JointId,
        /// Distance from the roll axis, in the system's length unit.
        radius: f64,
        /// Joint rotation per rotation at the sensor's station.
        ratio: f64,
    },
    /// A strain-gauge bridge measuring the torque carried by a spring: its reading `r`
    /// (in `unit`) gives `k·(θa − θb) = polarity · gain · r`, converted to the system's
    /// torque unit.
    Strain {
        /// The spring, oriented: `[a, b]` measures `k·(θa − θb)`.
        spring: [JointId; 2],
        /// Spring torque per unit of reading (a calibration factor, 1 for a bridge
        /// calibrated in `unit`).
        gain: f64,
        /// The unit of the channel's readings.
        unit: TorqueUnit,
    },
}

impl Sensor {
    /// The joint an accelerometer stands for (`None` for a strain gauge).
    pub fn joint(&self) -> Option<JointId> {
        match self.kind {
            SensorKind::Accelerometer { joint, .. } => Some(joint),
            SensorKind::Strain { .. } => None,
        }
    }

    /// The spring a strain gauge is on, oriented (`None` for an accelerometer).
    pub fn spring(&self) -> Option<[JointId; 2]> {
        match self.kind {
            SensorKind::Strain { spring, .. } => Some(spring),
            SensorKind::Accelerometer { .. } => None,
        }
    }

    /// The unit of the sensor's readings: `g`, or the strain gauge's torque unit.
    pub fn unit_label(&self) -> &'static str {
        match self.kind {
            SensorKind::Accelerometer { .. } => "g",
            SensorKind::Strain { unit, .. } => unit.label(),
        }
    }

    /// `accelerometer` or `strain`.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            SensorKind::Accelerometer { .. } => "accelerometer",
            SensorKind::Strain { .. } => "strain",
        }
    }
}

/// A validated torsional spring-mass model.
///
/// A `Model` is made by validation ([`Model::from_spec_str`], [`Model::load`]) and
/// changed through methods that check the new value and keep the derived fields
/// consistent ([`Model::set_stiffness`], [`Model::set_mass_inertia`],
/// [`Model::set_inertia`], [`Model::set_damping`] and their `with_` forms, which return
/// a changed copy, and [`Model::attach_modal`], [`Model::attach_branches`]). None
/// re-parses the spec: a change costs a check and, for the `with_` forms, a clone.
/// The fields are private: read them through the accessors ([`Model::joints`],
/// [`Model::springs`], ...), so no derived field can go stale.
#[derive(Debug, Clone)]
pub struct Model {
    name: String,
    source: Option<String>,
    description: Option<String>,
    /// Joints sorted by id.
    joints: Vec<Joint>,
    springs: Vec<Spring>,
    units: Units,
    damping: Damping,
    /// Named points: name → joint id.
    points: BTreeMap<String, JointId>,
    sensors: Vec<Sensor>,
    /// Components attached in modal coordinates (those attached as branches are
    /// already joints and springs).
    components: Vec<AttachedComponent>,
    reference: Option<ReferenceTable>,
    /// What is uncertain about the model (`[uncertainty]`; empty when the spec has none).
    uncertainty: Uncertainty,
    /// What `beco update` recorded when it wrote this spec (`[update]`).
    posterior: Option<Posterior>,
    /// The spec's text, so that results can carry what produced them.
    spec_text: String,
    /// Where the spec came from (a path, or a name for in-memory specs).
    origin: String,
}

/// What is wrong with a spec.
#[derive(Debug, Clone, PartialEq)]
pub enum Problem {
    Syntax(String),
    UnknownKey {
        key: String,
        suggestion: Option<String>,
        expected: Vec<String>,
    },
    UnknownUnit {
        quantity: &'static str,
        given: String,
        known: &'static [&'static str],
    },
    NoJoints,
    DuplicateJoint(JointId),
    DuplicateSpring(JointId, JointId),
    UnknownJoint {
        what: String,
        id: JointId,
    },
    SelfSpring(JointId),
    BadInertia {
        id: JointId,
        value: f64,
    },
    BadStiffness {
        a: JointId,
        b: JointId,
        value: f64,
    },
    BadValue {
        what: String,
        value: f64,
        requirement: &'static str,
    },
    JointWithoutSpring(JointId),
    Disconnected {
        components: Vec<Vec<JointId>>,
    },
    MasslessComponent(Vec<JointId>),
    BadReference(String),
    BadComponent(String),
    BadSensor {
        name: String,
        message: String,
    },
    BadUncertainty(String),
    BadUpdate(String),
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Syntax(message) => write!(f, "{message}"),
            Problem::UnknownKey {
                key,
                suggestion,
                expected,
            } => {
                write!(f, "unknown key `{key}`")?;
                if let Some(s) = suggestion {
                    write!(f, "; did you mean `{s}`?")?;
                } else if !expected.is_empty() {
                    write!(f, "; expected one of {}", expected.join(", "))?;
                }
                Ok(())
            }
            Problem::UnknownUnit {
                quantity,
                given,
                known,
            } => write!(
                f,
                "unknown {quantity} unit \"{given}\"; known units: {}",
                known.join(", ")
            ),
            Problem::NoJoints => write!(f, "the spec has no joints"),
            Problem::DuplicateJoint(id) => write!(f, "duplicate joint id {id}"),
            Problem::DuplicateSpring(a, b) => {
                write!(f, "duplicate spring between joints {a} and {b}")
            }
            Problem::UnknownJoint { what, id } => {
                write!(f, "{what} names joint {id}, which the spec does not define")
            }
            Problem::SelfSpring(id) => write!(f, "spring connects joint {id} to itself"),
            Problem::BadInertia { id, value } => write!(
                f,
                "joint {id} has inertia {value}; an inertia must be finite and not negative"
            ),
            Problem::BadStiffness { a, b, value } => write!(
                f,
                "spring {a}-{b} has stiffness {value}; a stiffness must be finite and positive"
            ),
            Problem::BadValue {
                what,
                value,
                requirement,
            } => write!(f, "{what} is {value}; it must be {requirement}"),
            Problem::JointWithoutSpring(id) => write!(
                f,
                "joint {id} has no spring; connect it, remove it, or set allow_disconnected = true"
            ),
            Problem::Disconnected { components } => {
                let listed: Vec<String> = components
                    .iter()
                    .map(|c| format_id_list(c))
                    .collect();
                write!(
                    f,
                    "the model falls apart into {} unconnected parts ({}); connect them, or set \
                     allow_disconnected = true (CLI: --allow-disconnected) if that is meant",
                    components.len(),
                    listed.join(" | ")
                )
            }
            Problem::MasslessComponent(ids) => write!(
                f,
                "joints {} have no inertia and no path to a joint with inertia; their motion is undetermined",
                format_id_list(ids)
            ),
            Problem::BadReference(message) => write!(f, "reference table: {message}"),
            Problem::BadComponent(message) => write!(f, "component: {message}"),
            Problem::BadSensor { name, message } => write!(f, "sensor `{name}`: {message}"),
            Problem::BadUncertainty(message) => write!(f, "uncertainty: {message}"),
            Problem::BadUpdate(message) => write!(f, "update: {message}"),
        }
    }
}

fn format_id_list(ids: &[JointId]) -> String {
    const SHOWN: usize = 8;
    let mut text: Vec<String> = ids.iter().take(SHOWN).map(|id| id.to_string()).collect();
    if ids.len() > SHOWN {
        text.push(format!("… {} in all", ids.len()));
    }
    text.join(", ")
}

/// An error reading or validating a spec.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: cannot read the spec")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}:{column}: {problem}")]
    Invalid {
        path: String,
        line: usize,
        column: usize,
        problem: Problem,
    },
    #[error("{model}: no point or joint named `{name}`{hint}")]
    UnknownPoint {
        model: String,
        name: String,
        hint: String,
    },
    /// A change to a validated model that would make it invalid (it is left as it was).
    #[error("{model}: {problem}")]
    Change { model: String, problem: String },
}

/// Options for turning a spec into a model.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions {
    /// Accept a model that falls apart into several parts (one rigid-body mode each).
    pub allow_disconnected: bool,
}

impl Model {
    /// Parses and validates spec text; `origin` names it in errors, and `attach` puts
    /// each `[[components]]` entry into the model once its joints and springs are
    /// built (the loading layer reads the entry's file, and component synthesis attaches
    /// it: `Model::load`, `Model::from_spec_str`). Points, sensors and the rest are
    /// checked against the model with its components.
    pub fn parse_spec(
        text: &str,
        origin: &str,
        options: LoadOptions,
        attach: &Attacher,
    ) -> Result<Model, ModelError> {
        let located = |span: Range<usize>, problem: Problem| {
            let (line, column) = line_column(text, span.start);
            ModelError::Invalid {
                path: origin.to_string(),
                line,
                column,
                problem,
            }
        };
        let raw: spec::SpecFile = toml::from_str(text)
            .map_err(|e| located(e.span().unwrap_or(0..0), problem_from_toml(e.message())))?;
        build(raw, text, origin, options, attach).map_err(|(span, problem)| located(span, problem))
    }

    /// The spec's `name`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The spec's `source` (where its data come from), if given.
    pub fn source(&self) -> Option<&str> {
        self.source.as_deref()
    }

    /// The spec's `description`, if given.
    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// The joints, sorted by id; a joint's index here is its row in every matrix.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The springs (their ends are joint indices).
    pub fn springs(&self) -> &[Spring] {
        &self.springs
    }

    /// The spec's units.
    pub fn units(&self) -> &Units {
        &self.units
    }

    /// Modal damping: the spec's default and per-mode values.
    pub fn damping(&self) -> &Damping {
        &self.damping
    }

    /// Named points: name → joint id.
    pub fn points(&self) -> &BTreeMap<String, JointId> {
        &self.points
    }

    /// The accelerometers of the spec's `[[sensors]]`.
    pub fn sensors(&self) -> &[Sensor] {
        &self.sensors
    }

    /// Components attached in modal coordinates (those attached as branches are
    /// already joints and springs).
    pub fn attached(&self) -> &[AttachedComponent] {
        &self.components
    }

    /// The spec's `[reference]` table, if any.
    pub fn reference(&self) -> Option<&ReferenceTable> {
        self.reference.as_ref()
    }

    /// The spec's text, so that results can carry what produced them.
    pub fn spec_text(&self) -> &str {
        &self.spec_text
    }

    /// Where the spec came from (a path, or a name for in-memory specs).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Sets the stiffness of spring `spring` (an index into [`Model::springs`]) to `k`
    /// in the consistent system (in·lb/rad or N·m/rad). Refused unless finite and
    /// positive, as in a spec.
    pub fn set_stiffness(&mut self, spring: usize, k: f64) -> Result<(), ModelError> {
        let Some(s) = self.springs.get(spring) else {
            return Err(self.change_error(format!(
                "no spring {spring} (the model has {})",
                self.springs.len()
            )));
        };
        if !k.is_finite() || k <= 0.0 {
            let (a, b) = (self.joints[s.a].id, self.joints[s.b].id);
            return Err(self.change_error(Problem::BadStiffness { a, b, value: k }.to_string()));
        }
        self.springs[spring].k = k;
        Ok(())
    }

    /// A copy with spring `spring`'s stiffness set to `k` ([`Model::set_stiffness`]).
    pub fn with_stiffness(&self, spring: usize, k: f64) -> Result<Model, ModelError> {
        let mut model = self.clone();
        model.set_stiffness(spring, k)?;
        Ok(model)
    }

    /// Sets the mass moment of inertia of joint `joint` (an index into
    /// [`Model::joints`]) in the consistent system (lb·in·s² or kg·m²), and its inertia
    /// in the spec's unit with it. Refused unless finite and non-negative, or if the
    /// joint's connected part would be left without inertia.
    pub fn set_mass_inertia(&mut self, joint: usize, mass_inertia: f64) -> Result<(), ModelError> {
        let Some(j) = self.joints.get(joint) else {
            return Err(self.change_error(format!(
                "no joint index {joint} (the model has {})",
                self.joints.len()
            )));
        };
        if !mass_inertia.is_finite() || mass_inertia < 0.0 {
            let problem = Problem::BadInertia {
                id: j.id,
                value: mass_inertia,
            };
            return Err(self.change_error(problem.to_string()));
        }
        let factor = self.inertia_factor();
        let previous = self.joints[joint].clone();
        self.joints[joint].mass_inertia = mass_inertia;
        self.joints[joint].inertia = mass_inertia / factor;
        let massless = self.components().into_iter().find(|part| {
            part.contains(&joint) && part.iter().all(|&i| self.joints[i].mass_inertia == 0.0)
        });
        if let Some(part) = massless {
            self.joints[joint] = previous;
            let ids = part.iter().map(|&i| self.joints[i].id).collect();
            return Err(self.change_error(Problem::MasslessComponent(ids).to_string()));
        }
        Ok(())
    }

    /// A copy with joint `joint`'s mass moment of inertia set
    /// ([`Model::set_mass_inertia`]).
    pub fn with_mass_inertia(&self, joint: usize, mass_inertia: f64) -> Result<Model, ModelError> {
        let mut model = self.clone();
        model.set_mass_inertia(joint, mass_inertia)?;
        Ok(model)
    }

    /// Sets the inertia of joint `id` in the spec's unit (lb·in² weight units for the
    /// memorandum's), its mass moment of inertia with it ([`Model::set_mass_inertia`]).
    pub fn set_inertia(&mut self, id: JointId, inertia: f64) -> Result<(), ModelError> {
        let Some(index) = self.joint_index(id) else {
            return Err(self.change_error(format!("no joint {id}")));
        };
        self.set_mass_inertia(index, inertia * self.inertia_factor())
    }

    /// A copy with the inertia of joint `id` replaced (in the spec's unit).
    pub fn with_inertia(&self, id: JointId, inertia: f64) -> Result<Model, ModelError> {
        let mut model = self.clone();
        model.set_inertia(id, inertia)?;
        Ok(model)
    }

    /// Sets the modal damping; every ratio must be finite and non-negative.
    pub fn set_damping(&mut self, damping: Damping) -> Result<(), ModelError> {
        let zetas = std::iter::once(damping.default_zeta).chain(damping.per_mode.values().copied());
        if let Some(bad) = zetas.into_iter().find(|z| !z.is_finite() || *z < 0.0) {
            return Err(self.change_error(format!(
                "damping ratio {bad}: must be finite and non-negative"
            )));
        }
        self.damping = damping;
        Ok(())
    }

    /// A copy with the modal damping replaced ([`Model::set_damping`]).
    pub fn with_damping(&self, damping: Damping) -> Result<Model, ModelError> {
        let mut model = self.clone();
        model.set_damping(damping)?;
        Ok(model)
    }

    /// A copy with these sensors instead of the spec's (each on a joint, or a spring,
    /// of the model).
    pub fn with_sensors(&self, sensors: Vec<Sensor>) -> Result<Model, ModelError> {
        for s in &sensors {
            let missing = match (s.joint(), s.spring()) {
                (Some(joint), _) => self
                    .joint_index(joint)
                    .is_none()
                    .then(|| format!("joint {joint}, which the model lacks")),
                (_, Some([a, b])) => {
                    let (ia, ib) = (self.joint_index(a), self.joint_index(b));
                    let joined = self.springs.iter().any(|sp| {
                        (Some(sp.a), Some(sp.b)) == (ia, ib) || (Some(sp.b), Some(sp.a)) == (ia, ib)
                    });
                    (!joined).then(|| format!("the spring {a}-{b}, which the model lacks"))
                }
                (None, None) => None,
            };
            if let Some(place) = missing {
                return Err(self.change_error(format!("sensor `{}` is on {place}", s.name)));
            }
        }
        let mut model = self.clone();
        model.sensors = sensors;
        Ok(model)
    }

    /// Spec inertia unit → consistent mass moment of inertia.
    fn inertia_factor(&self) -> f64 {
        self.units
            .inertia
            .to_mass_inertia(self.units.system, self.g_in_s2())
    }

    fn change_error(&self, problem: String) -> ModelError {
        ModelError::Change {
            model: self.origin.clone(),
            problem,
        }
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the model has no joints (never true of a validated model).
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Index of a joint id in [`Model::joints`].
    pub fn joint_index(&self, id: JointId) -> Option<usize> {
        self.joints.binary_search_by_key(&id, |j| j.id).ok()
    }

    /// Resolves a point given by name (`gimbal_block`) or joint id (`41`) to a joint index.
    pub fn resolve_point(&self, name: &str) -> Result<usize, ModelError> {
        let name = name.trim();
        let id = match self.points.get(name) {
            Some(&id) => Some(id),
            None => name.parse::<JointId>().ok(),
        };
        if let Some(index) = id.and_then(|id| self.joint_index(id)) {
            return Ok(index);
        }
        let names: Vec<&str> = self.points.keys().map(String::as_str).collect();
        let hint = match closest(name, names.iter().copied()) {
            Some(s) => format!("; did you mean `{s}`?"),
            None if names.is_empty() => " (the spec names no points; give a joint id)".into(),
            None => format!("; named points: {}", names.join(", ")),
        };
        Err(ModelError::UnknownPoint {
            model: self.origin.clone(),
            name: name.to_string(),
            hint,
        })
    }

    /// The name of the point at joint `id`, if the spec names one.
    pub fn point_name(&self, id: JointId) -> Option<&str> {
        self.points
            .iter()
            .find(|(_, &j)| j == id)
            .map(|(n, _)| n.as_str())
    }

    /// Connected parts of the model, each as sorted joint indices, ordered by their
    /// smallest index.
    pub fn components(&self) -> Vec<Vec<usize>> {
        components(self.joints.len(), self.springs.iter().map(|s| (s.a, s.b)))
    }

    /// What is uncertain about the model (`[uncertainty]`), empty when nothing is.
    pub fn uncertainty(&self) -> &Uncertainty {
        &self.uncertainty
    }

    /// What `beco update` recorded in the spec (`[update]`): provenance and posterior.
    pub fn posterior(&self) -> Option<&Posterior> {
        self.posterior.as_ref()
    }

    /// Replaces the spec text the model carries (after an update has written the spec
    /// that describes it).
    pub fn set_spec_text(&mut self, text: String) {
        self.spec_text = text;
    }

    /// Gravitational acceleration in in/s² (what weight inertias are divided by).
    pub fn g_in_s2(&self) -> f64 {
        self.units.g / LengthUnit::Inch.to_system(self.units.system)
    }
}

/// 1-based line and column (in characters) of a byte offset.
pub(crate) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = text[line_start..offset].chars().count() + 1;
    (line, column)
}

/// Turns serde's "unknown field `x`, expected one of `a`, `b`" into a did-you-mean.
pub(crate) fn problem_from_toml(message: &str) -> Problem {
    let message = message.trim();
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some((key, tail)) = rest.split_once('`') {
            let expected: Vec<String> = tail
                .split('`')
                .skip(1)
                .step_by(2)
                .map(str::to_string)
                .collect();
            let suggestion = closest(key, expected.iter().map(String::as_str)).map(str::to_string);
            return Problem::UnknownKey {
                key: key.to_string(),
                suggestion,
                expected,
            };
        }
    }
    Problem::Syntax(message.to_string())
}

/// The candidate closest to `word` by edit distance, if close enough to be a typo.
pub(crate) fn closest<'a>(
    word: &str,
    candidates: impl Iterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .map(|c| (edit_distance(word, c), c))
        .filter(|&(d, _)| d <= limit)
        .min_by_key(|&(d, _)| d)
        .map(|(_, c)| c)
}

/// Optimal-string-alignment distance: insertions, deletions, substitutions and
/// transpositions of neighbours each count one (`nmae` is one edit from `name`).
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut best = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                best = best.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = best;
        }
    }
    d[a.len()][b.len()]
}

/// Connected components of a graph given by edges, by union-find.
pub fn components(n: usize, edges: impl Iterator<Item = (usize, usize)>) -> Vec<Vec<usize>> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for (a, b) in edges {
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for i in 0..n {
        let r = root(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    groups.into_values().collect()
}

type Located = (Range<usize>, Problem);

fn build(
    raw: spec::SpecFile,
    text: &str,
    origin: &str,
    options: LoadOptions,
    attach: &Attacher,
) -> Result<Model, Located> {
    let units = build_units(raw.units.as_ref())?;
    let g_in_s2 = units.g / LengthUnit::Inch.to_system(units.system);
    let station_factor = units.station.to_system(units.system);
    let inertia_factor = units.inertia.to_mass_inertia(units.system, g_in_s2);
    let stiffness_factor = units.stiffness.to_consistent();

    if raw.joints.is_empty() {
        return Err((raw.name.span(), Problem::NoJoints));
    }
    let mut joints = Vec::with_capacity(raw.joints.len());
    let mut first_seen: HashMap<JointId, ()> = HashMap::new();
    for joint in &raw.joints {
        let j = joint.get_ref();
        let id = *j.id.get_ref();
        if first_seen.insert(id, ()).is_some() {
            return Err((j.id.span(), Problem::DuplicateJoint(id)));
        }
        let inertia = *j.inertia.get_ref();
        if !inertia.is_finite() || inertia < 0.0 {
            return Err((j.inertia.span(), Problem::BadInertia { id, value: inertia }));
        }
        let station = *j.station.get_ref();
        if !station.is_finite() {
            return Err((
                j.station.span(),
                Problem::BadValue {
                    what: format!("the station of joint {id}"),
                    value: station,
                    requirement: "finite",
                },
            ));
        }
        joints.push(Joint {
            id,
            station: station * station_factor,
            inertia,
            mass_inertia: inertia * inertia_factor,
            label: j.label.clone(),
        });
    }
    joints.sort_by_key(|j| j.id);
    let index_of = |id: JointId| joints.binary_search_by_key(&id, |j| j.id).ok();

    let mut springs = Vec::with_capacity(raw.springs.len());
    let mut pairs: HashMap<(JointId, JointId), ()> = HashMap::new();
    for spring in &raw.springs {
        let s = spring.get_ref();
        let [a, b] = *s.between.get_ref();
        for id in [a, b] {
            if index_of(id).is_none() {
                return Err((
                    s.between.span(),
                    Problem::UnknownJoint {
                        what: format!("spring {a}-{b}"),
                        id,
                    },
                ));
            }
        }
        if a == b {
            return Err((s.between.span(), Problem::SelfSpring(a)));
        }
        if pairs.insert((a.min(b), a.max(b)), ()).is_some() {
            return Err((s.between.span(), Problem::DuplicateSpring(a, b)));
        }
        let k = *s.k.get_ref();
        if !k.is_finite() || k <= 0.0 {
            return Err((s.k.span(), Problem::BadStiffness { a, b, value: k }));
        }
        springs.push(Spring {
            a: index_of(a).unwrap_or_default(),
            b: index_of(b).unwrap_or_default(),
            k: k * stiffness_factor,
            label: s.label.clone(),
        });
    }

    let allow_disconnected = options.allow_disconnected || raw.allow_disconnected;
    let joint_span = |id: JointId| {
        raw.joints
            .iter()
            .find(|j| *j.get_ref().id.get_ref() == id)
            .map_or(0..0, |j| j.span())
    };
    check_connectivity(&joints, &springs, allow_disconnected, joint_span)?;

    let mut model = Model {
        name: raw.name.get_ref().clone(),
        source: raw.source.clone(),
        description: raw.description.clone(),
        joints,
        springs,
        units,
        damping: build_damping(raw.damping.as_ref())?,
        points: BTreeMap::new(),
        sensors: Vec::new(),
        components: Vec::new(),
        reference: None,
        uncertainty: Uncertainty::default(),
        posterior: None,
        spec_text: text.to_string(),
        origin: origin.to_string(),
    };
    attach_components(&mut model, &raw.components, attach)?;

    let index_of = |id: JointId| model.joint_index(id);
    let mut points = BTreeMap::new();
    for (name, id) in &raw.points {
        if index_of(*id.get_ref()).is_none() {
            return Err((
                id.span(),
                Problem::UnknownJoint {
                    what: format!("point `{name}`"),
                    id: *id.get_ref(),
                },
            ));
        }
        points.insert(name.clone(), *id.get_ref());
    }
    let sensors = build_sensors(
        &raw.sensors,
        &model.joints,
        &model.springs,
        &model.units,
        station_factor,
    )?;
    let reference = match raw.reference {
        Some(r) => Some(reference::build(r, &|id| index_of(id).is_some())?),
        None => None,
    };
    if let Some(raw) = &raw.uncertainty {
        model.uncertainty = uncertainty::build(raw, &model.joints, &model.springs)?;
    }
    model.points = points;
    model.sensors = sensors;
    model.reference = reference;
    if let Some(raw) = &raw.update {
        model.posterior = Some(posterior::build(raw, &model)?);
    }
    Ok(model)
}

/// Attaches each `[[components]]` entry (by `attach`).
fn attach_components(
    model: &mut Model,
    entries: &[Spanned<ComponentEntry>],
    attach: &Attacher,
) -> Result<(), Located> {
    for spanned in entries {
        let entry = ComponentEntry {
            count: spanned.get_ref().count.max(1),
            ..spanned.get_ref().clone()
        };
        attach(model, &entry).map_err(|m| (spanned.span(), Problem::BadComponent(m)))?;
    }
    Ok(())
}

fn check_connectivity(
    joints: &[Joint],
    springs: &[Spring],
    allow_disconnected: bool,
    joint_span: impl Fn(JointId) -> Range<usize>,
) -> Result<(), Located> {
    let mut degree = vec![0usize; joints.len()];
    for s in springs {
        degree[s.a] += 1;
        degree[s.b] += 1;
    }
    let parts = components(joints.len(), springs.iter().map(|s| (s.a, s.b)));
    if !allow_disconnected {
        if let Some(i) = degree.iter().position(|&d| d == 0) {
            if joints.len() > 1 {
                let id = joints[i].id;
                return Err((joint_span(id), Problem::JointWithoutSpring(id)));
            }
        }
        if parts.len() > 1 {
            let components: Vec<Vec<JointId>> = parts
                .iter()
                .map(|c| c.iter().map(|&i| joints[i].id).collect())
                .collect();
            let second = components[1][0];
            return Err((joint_span(second), Problem::Disconnected { components }));
        }
    }
    for part in &parts {
        if part.iter().all(|&i| joints[i].mass_inertia == 0.0) {
            let ids: Vec<JointId> = part.iter().map(|&i| joints[i].id).collect();
            return Err((joint_span(ids[0]), Problem::MasslessComponent(ids)));
        }
    }
    Ok(())
}

fn build_units(raw: Option<&spec::UnitsSpec>) -> Result<Units, Located> {
    let mut units = Units::memorandum();
    let Some(raw) = raw else { return Ok(units) };
    fn parse<U>(
        field: &Option<Spanned<String>>,
        quantity: &'static str,
        known: &'static [&'static str],
        parse: fn(&str) -> Option<U>,
    ) -> Result<Option<U>, Located> {
        match field {
            None => Ok(None),
            Some(s) => parse(s.get_ref()).map(Some).ok_or_else(|| {
                (
                    s.span(),
                    Problem::UnknownUnit {
                        quantity,
                        given: s.get_ref().clone(),
                        known,
                    },
                )
            }),
        }
    }
    if let Some(u) = parse(
        &raw.stiffness,
        "stiffness",
        StiffnessUnit::NAMES,
        StiffnessUnit::parse,
    )? {
        units.stiffness = u;
        units.system = u.system();
    }
    let system = units.system;
    units.station = parse(
        &raw.station,
        "station",
        LengthUnit::NAMES,
        LengthUnit::parse,
    )?
    .unwrap_or(match system {
        System::InchPound => LengthUnit::Inch,
        System::Si => LengthUnit::Metre,
    });
    units.inertia = parse(
        &raw.inertia,
        "inertia",
        InertiaUnit::NAMES,
        InertiaUnit::parse,
    )?
    .unwrap_or(match system {
        System::InchPound => InertiaUnit::LbIn2Weight,
        System::Si => InertiaUnit::KgM2,
    });
    units.g = match &raw.g {
        Some(g) => {
            let value = *g.get_ref();
            if !(value.is_finite() && value > 0.0) {
                return Err((
                    g.span(),
                    Problem::BadValue {
                        what: "units.g".into(),
                        value,
                        requirement: "finite and positive",
                    },
                ));
            }
            // `g` is written in the station unit per s²; keep it in the system's.
            value * units.station.to_system(system)
        }
        None => system.default_g(),
    };
    Ok(units)
}

fn build_damping(raw: Option<&spec::DampingSpec>) -> Result<Damping, Located> {
    let mut damping = Damping {
        default_zeta: 0.0,
        per_mode: BTreeMap::new(),
    };
    let Some(raw) = raw else { return Ok(damping) };
    let check = |span: Range<usize>, what: String, value: f64| {
        if value.is_finite() && value >= 0.0 {
            Ok(value)
        } else {
            Err((
                span,
                Problem::BadValue {
                    what,
                    value,
                    requirement: "finite and not negative",
                },
            ))
        }
    };
    if let Some(z) = &raw.default_zeta {
        damping.default_zeta = check(z.span(), "damping.default_zeta".into(), *z.get_ref())?;
    }
    for m in &raw.modes {
        let spec = m.get_ref();
        if spec.mode == 0 {
            return Err((
                m.span(),
                Problem::BadValue {
                    what: "damping.modes.mode".into(),
                    value: 0.0,
                    requirement: "a 1-based elastic mode index",
                },
            ));
        }
        let zeta = check(
            m.span(),
            format!("damping of mode {}", spec.mode),
            spec.zeta,
        )?;
        damping.per_mode.insert(spec.mode, zeta);
    }
    Ok(damping)
}

fn build_sensors(
    raw: &[Spanned<spec::SensorSpec>],
    joints: &[Joint],
    springs: &[Spring],
    units: &Units,
    station_factor: f64,
) -> Result<Vec<Sensor>, Located> {
    let mut sensors: Vec<Sensor> = Vec::with_capacity(raw.len());
    for s in raw {
        let spec = s.get_ref();
        if sensors.iter().any(|other| other.name == spec.name) {
            return Err((
                s.span(),
                Problem::BadSensor {
                    name: spec.name.clone(),
                    message: "another sensor has the same name (channels are found by name)".into(),
                },
            ));
        }
        let polarity = *spec.polarity.get_ref();
        nonzero(&spec.name, "polarity", &spec.polarity)?;
        let strain = match &spec.kind {
            None => false,
            Some(kind) => match kind.get_ref().trim().to_ascii_lowercase().as_str() {
                "accelerometer" | "accel" => false,
                "strain" | "strain_gauge" | "strain-gauge" => true,
                other => {
                    return Err((
                        kind.span(),
                        Problem::BadSensor {
                            name: spec.name.clone(),
                            message: format!(
                                "kind `{other}`: a sensor is an `accelerometer` (the default) or `strain`"
                            ),
                        },
                    ))
                }
            },
        };
        let (kind, default_topic) = if strain {
            (
                strain_kind(spec, s.span(), joints, springs, units)?,
                format!("/strain/{}", spec.name),
            )
        } else {
            (
                accelerometer_kind(spec, s.span(), joints, station_factor)?,
                format!("/accel/{}", spec.name),
            )
        };
        let topic = spec.topic.clone().unwrap_or(default_topic);
        if let Some(other) = sensors.iter().find(|other| other.topic == topic) {
            return Err((
                s.span(),
                Problem::BadSensor {
                    name: spec.name.clone(),
                    message: format!(
                        "its topic {topic} is also sensor `{}`'s: one channel would be counted twice",
                        other.name
                    ),
                },
            ));
        }
        sensors.push(Sensor {
            name: spec.name.clone(),
            topic,
            polarity,
            kind,
        });
    }
    Ok(sensors)
}

/// The keys of the other kind are refused: a strain gauge with a `radius` is a mistake
/// the user should hear about.
fn refuse_keys(
    spec: &spec::SensorSpec,
    span: &Range<usize>,
    keys: &[(&str, bool)],
    kind: &str,
) -> Result<(), Located> {
    match keys.iter().find(|(_, given)| *given) {
        Some((key, _)) => Err((
            span.clone(),
            Problem::BadSensor {
                name: spec.name.clone(),
                message: format!("`{key}` does not apply to {kind}"),
            },
        )),
        None => Ok(()),
    }
}

fn accelerometer_kind(
    spec: &spec::SensorSpec,
    span: Range<usize>,
    joints: &[Joint],
    station_factor: f64,
) -> Result<SensorKind, Located> {
    refuse_keys(
        spec,
        &span,
        &[
            ("spring", spec.spring.is_some()),
            ("gain", spec.gain.is_some()),
            ("unit", spec.unit.is_some()),
        ],
        "an accelerometer (it has `joint`, `radius` and `ratio`; set kind = \"strain\" for a strain gauge)",
    )?;
    let missing = |key: &str| {
        (
            span.clone(),
            Problem::BadSensor {
                name: spec.name.clone(),
                message: format!("an accelerometer needs `{key}`"),
            },
        )
    };
    let joint_spec = spec.joint.as_ref().ok_or_else(|| missing("joint"))?;
    let joint = *joint_spec.get_ref();
    if joints.binary_search_by_key(&joint, |j| j.id).is_err() {
        return Err((
            joint_spec.span(),
            Problem::UnknownJoint {
                what: format!("sensor `{}`", spec.name),
                id: joint,
            },
        ));
    }
    let radius_spec = spec.radius.as_ref().ok_or_else(|| missing("radius"))?;
    let radius = *radius_spec.get_ref();
    if !(radius.is_finite() && radius > 0.0) {
        return Err((
            radius_spec.span(),
            Problem::BadValue {
                what: format!("the radius of sensor `{}`", spec.name),
                value: radius,
                requirement: "finite and positive",
            },
        ));
    }
    let ratio = match &spec.ratio {
        Some(ratio) => nonzero(&spec.name, "ratio", ratio)?,
        None => 1.0,
    };
    Ok(SensorKind::Accelerometer {
        joint,
        radius: radius * station_factor,
        ratio,
    })
}

fn strain_kind(
    spec: &spec::SensorSpec,
    span: Range<usize>,
    joints: &[Joint],
    springs: &[Spring],
    units: &Units,
) -> Result<SensorKind, Located> {
    refuse_keys(
        spec,
        &span,
        &[
            ("joint", spec.joint.is_some()),
            ("radius", spec.radius.is_some()),
            ("ratio", spec.ratio.is_some()),
        ],
        "a strain gauge (it has `spring`, `gain` and `unit`)",
    )?;
    let spring_spec = spec.spring.as_ref().ok_or_else(|| {
        (
            span.clone(),
            Problem::BadSensor {
                name: spec.name.clone(),
                message:
                    "a strain gauge needs `spring = [A, B]`, the joints of the spring it is on"
                        .into(),
            },
        )
    })?;
    let [a, b] = *spring_spec.get_ref();
    let index = |id: JointId| joints.binary_search_by_key(&id, |j| j.id).ok();
    for id in [a, b] {
        if index(id).is_none() {
            return Err((
                spring_spec.span(),
                Problem::UnknownJoint {
                    what: format!("strain gauge `{}`", spec.name),
                    id,
                },
            ));
        }
    }
    let (ia, ib) = (index(a), index(b));
    let exists = springs
        .iter()
        .any(|s| (Some(s.a), Some(s.b)) == (ia, ib) || (Some(s.b), Some(s.a)) == (ia, ib));
    if !exists {
        return Err((
            spring_spec.span(),
            Problem::BadSensor {
                name: spec.name.clone(),
                message: format!("no spring joins joints {a} and {b}"),
            },
        ));
    }
    let gain = match &spec.gain {
        Some(gain) => nonzero(&spec.name, "gain", gain)?,
        None => 1.0,
    };
    let unit = match &spec.unit {
        None => TorqueUnit::of(units.system),
        Some(text) => TorqueUnit::parse(text.get_ref()).ok_or_else(|| {
            (
                text.span(),
                Problem::UnknownUnit {
                    quantity: "torque",
                    given: text.get_ref().clone(),
                    known: TorqueUnit::NAMES,
                },
            )
        })?,
    };
    Ok(SensorKind::Strain {
        spring: [a, b],
        gain,
        unit,
    })
}

/// A finite, non-zero sensor value.
fn nonzero(name: &str, what: &str, value: &Spanned<f64>) -> Result<f64, Located> {
    let v = *value.get_ref();
    if v.is_finite() && v != 0.0 {
        Ok(v)
    } else {
        Err((
            value.span(),
            Problem::BadValue {
                what: format!("the {what} of sensor `{name}`"),
                value: v,
                requirement: "finite and not zero",
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CHAIN: &str = "name = \"chain\"\n\
        joints = [{ id = 1, station = 0, inertia = 2e6 }, { id = 2, station = 1, inertia = 1e6 },\n\
                  { id = 3, station = 2, inertia = 0 }]\n\
        springs = [{ between = [1, 2], k = 3e9 }, { between = [2, 3], k = 2e9 }]\n";

    fn chain(text: &str) -> Model {
        Model::from_spec_str(text, "chain.toml", LoadOptions::default()).unwrap()
    }

    #[test]
    fn a_changed_stiffness_is_the_model_of_the_changed_spec() {
        let changed = chain(CHAIN).with_stiffness(1, 5e9).unwrap();
        let parsed = chain(&CHAIN.replace("k = 2e9", "k = 5e9"));
        assert_eq!(changed.springs(), parsed.springs());
        assert_eq!(changed.joints(), parsed.joints());
    }

    #[test]
    fn a_changed_inertia_keeps_both_units_consistent() {
        let model = chain(CHAIN);
        // The spec's unit (lb·in², weight) from the consistent one, and back.
        let by_mass = model.with_mass_inertia(1, 4e6 / 386.0).unwrap();
        let by_spec = model.with_inertia(JointId::new(2), 4e6).unwrap();
        let parsed = chain(&CHAIN.replace("inertia = 1e6", "inertia = 4e6"));
        for changed in [&by_mass, &by_spec] {
            let (j, p) = (&changed.joints()[1], &parsed.joints()[1]);
            assert!((j.inertia - p.inertia).abs() <= 1e-9 * p.inertia, "{j:?}");
            assert!((j.mass_inertia - p.mass_inertia).abs() <= 1e-12 * p.mass_inertia);
        }
    }

    #[test]
    fn a_change_that_would_invalidate_the_model_is_refused_and_leaves_it_as_it_was() {
        let mut model = chain(CHAIN);
        let before = model.clone();
        for k in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(model.set_stiffness(0, k).is_err(), "k = {k}");
        }
        assert!(model.set_stiffness(7, 1.0).is_err(), "no spring 7");
        assert!(model.set_mass_inertia(0, -1.0).is_err());
        assert!(
            model.set_inertia(JointId::new(9), 1.0).is_err(),
            "no joint 9"
        );
        // Joints 1 and 3 massless with 2: the model would have no inertia at all.
        let mut part = chain(&CHAIN.replace("inertia = 2e6", "inertia = 0"));
        let error = part.set_mass_inertia(1, 0.0).unwrap_err().to_string();
        assert!(error.contains("chain.toml"), "{error}");
        assert_eq!(part.joints()[1].inertia, 1e6);
        let mut damping = model.damping().clone();
        damping.default_zeta = -0.1;
        assert!(model.set_damping(damping).is_err());
        assert_eq!(model.springs(), before.springs());
        assert_eq!(model.joints(), before.joints());
        assert_eq!(model.damping(), before.damping());
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn did_you_mean() {
        assert_eq!(
            closest("statoin", ["id", "station", "inertia"].into_iter()),
            Some("station")
        );
        assert_eq!(closest("zzz", ["id", "station"].into_iter()), None);
    }

    #[test]
    fn components_by_union_find() {
        let parts = components(5, [(0, 1), (3, 4)].into_iter());
        assert_eq!(parts, vec![vec![0, 1], vec![2], vec![3, 4]]);
    }
}
