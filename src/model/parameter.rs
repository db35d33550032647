//! What can be varied in a model (by an update, a Monte Carlo): a stiffness, an
//! inertia or damping ratios, each as the logarithm of its factor on the spec's value
//! (`θ = ln(p / p_spec)`).

use super::{Damping, DampingScope, Model, ModelError};

/// One parameter of an update or a Monte Carlo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Parameter {
    /// The stiffness of the spring with this index in [`Model::springs`].
    Stiffness(usize),
    /// The inertia of the joint with this index in [`Model::joints`].
    Inertia(usize),
    /// One factor on every elastic mode's damping ratio.
    DampingUniform,
    /// The damping ratio of the elastic mode with this 1-based index (of the model the
    /// parameter belongs to).
    DampingMode(usize),
}

impl Parameter {
    /// A short name: `k 44-45`, `I 45`, `zeta (all modes)`, `zeta mode 3`.
    pub fn name(&self, model: &Model) -> String {
        match *self {
            Parameter::Stiffness(s) => {
                let spring = &model.springs()[s];
                format!(
                    "k {}-{}",
                    model.joints()[spring.a].id,
                    model.joints()[spring.b].id
                )
            }
            Parameter::Inertia(j) => format!("I {}", model.joints()[j].id),
            Parameter::DampingUniform => "zeta (all modes)".into(),
            Parameter::DampingMode(e) => format!("zeta mode {e}"),
        }
    }

    /// The parameter's value in `model`, in the spec's unit (stiffness unit, inertia
    /// unit, or a damping ratio; the uniform factor reads the default ratio).
    pub fn value(&self, model: &Model) -> f64 {
        match *self {
            Parameter::Stiffness(s) => {
                model.springs()[s].k / model.units().stiffness.to_consistent()
            }
            Parameter::Inertia(j) => model.joints()[j].inertia,
            Parameter::DampingUniform => model.damping().default_zeta,
            Parameter::DampingMode(e) => model.damping().zeta(e),
        }
    }

    /// The unit of [`Self::value`].
    pub fn unit(&self, model: &Model) -> &'static str {
        match self {
            Parameter::Stiffness(_) => model.units().stiffness.label(),
            Parameter::Inertia(_) => model.units().inertia.label(),
            Parameter::DampingUniform | Parameter::DampingMode(_) => "",
        }
    }

    /// Whether the parameter is a damping ratio (it moves no frequency).
    pub fn is_damping(&self) -> bool {
        matches!(self, Parameter::DampingUniform | Parameter::DampingMode(_))
    }

    /// Its 1σ in the spec's `[uncertainty]`, percent (log-normal); `None` when the spec
    /// takes it as exact.
    pub fn prior_sigma_pct(&self, model: &Model) -> Option<f64> {
        let u = model.uncertainty();
        match *self {
            Parameter::Stiffness(s) => u.spring_sigma_pct(s),
            Parameter::Inertia(j) => u.inertia_sigma_pct(j),
            Parameter::DampingUniform | Parameter::DampingMode(_) => u.damping_sigma_pct(),
        }
    }
}

/// Every parameter the spec's `[uncertainty]` lists: its springs, its inertias, and the
/// damping (one uniform factor, or one per elastic mode up to `elastic_modes`).
pub fn uncertain_parameters(model: &Model, elastic_modes: usize) -> Vec<Parameter> {
    let u = model.uncertainty();
    let mut parameters: Vec<Parameter> = u
        .springs()
        .iter()
        .map(|s| Parameter::Stiffness(s.index))
        .chain(u.inertias().iter().map(|s| Parameter::Inertia(s.index)))
        .collect();
    if u.damping_sigma_pct().is_some() {
        match u.damping_scope() {
            DampingScope::Uniform => parameters.push(Parameter::DampingUniform),
            DampingScope::PerMode => {
                parameters.extend((1..=elastic_modes).map(Parameter::DampingMode))
            }
        }
    }
    parameters
}

/// `model` with each parameter multiplied by `exp(θ)`. A damping mode's ratio is written
/// for the elastic index `mode_map[e − 1]` (1-based), and the spec's own per-mode
/// ratios are moved the same way, so that a mode keeps its damping when the change of
/// the model reorders the modes; `None` keeps the indices.
pub fn apply(
    model: &Model,
    parameters: &[Parameter],
    theta: &[f64],
    mode_map: Option<&[usize]>,
) -> Result<Model, ModelError> {
    let mut updated = model.clone();
    let mut uniform = 1.0;
    let mut per_mode = Vec::new();
    for (p, &t) in parameters.iter().zip(theta) {
        let factor = t.exp();
        match *p {
            Parameter::Stiffness(s) => {
                updated.set_stiffness(s, model.springs()[s].k * factor)?;
            }
            Parameter::Inertia(j) => {
                updated.set_mass_inertia(j, model.joints()[j].mass_inertia * factor)?;
            }
            Parameter::DampingUniform => uniform *= factor,
            Parameter::DampingMode(e) => per_mode.push((e, factor)),
        }
    }
    let moved = |e: usize| {
        mode_map
            .and_then(|map| map.get(e.wrapping_sub(1)).copied())
            .unwrap_or(e)
    };
    let old = model.damping();
    let mut damping = Damping {
        default_zeta: old.default_zeta * uniform,
        per_mode: Default::default(),
    };
    for (&e, &zeta) in &old.per_mode {
        damping.per_mode.insert(moved(e), zeta * uniform);
    }
    for (e, factor) in per_mode {
        damping
            .per_mode
            .insert(moved(e), old.zeta(e) * uniform * factor);
    }
    updated.set_damping(damping)?;
    Ok(updated)
}
