//! What is uncertain about a model (`[uncertainty]`): a 1σ per spring, per inertia and
//! for the damping ratios. It is the prior of model updating (`beco::update`) and the
//! distribution a Monte Carlo samples.
//!
//! Every σ is a log-normal spread written in percent: `sigma_pct = 10` means
//! `ln(p / p_spec) ~ N(0, 0.10²)`, about ±10 % at 1σ, positive by construction (a
//! stiffness, an inertia or a damping ratio never changes sign). A spring or joint the
//! table does not list is exact.
//!
//! ```toml
//! [uncertainty]
//! note = "why these numbers"                  # optional
//! damping_sigma_pct = 50.0                    # every elastic mode's damping ratio
//! damping_modes = "per-mode"                  # or "uniform": one factor for all modes
//! springs = [
//!   { between = [44, 45], sigma_pct = 25.0, note = "..." },
//! ]
//! inertias = [
//!   { joint = 45, sigma_pct = 5.0 },
//! ]
//! ```

use super::{spec, Joint, JointId, Located, Problem, Spring};
use std::ops::Range;

/// The largest σ accepted, percent: beyond it a log-normal spread is a factor of
/// e³ ≈ 20 at 3σ, no longer an uncertainty about a value but ignorance of it.
pub const MAX_SIGMA_PCT: f64 = 100.0;

/// Whether the damping ratios of different modes vary together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DampingScope {
    /// Each elastic mode's damping ratio has its own independent spread (the default).
    PerMode,
    /// One factor scales every mode's damping ratio.
    Uniform,
}

impl DampingScope {
    /// Parses `per-mode` or `uniform`.
    pub fn parse(text: &str) -> Option<DampingScope> {
        match text.trim() {
            "per-mode" | "per_mode" => Some(DampingScope::PerMode),
            "uniform" => Some(DampingScope::Uniform),
            _ => None,
        }
    }

    /// The name as written in specs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DampingScope::PerMode => "per-mode",
            DampingScope::Uniform => "uniform",
        }
    }
}

/// One uncertain spring or inertia.
#[derive(Debug, Clone, PartialEq)]
pub struct Spread {
    /// Index into [`super::Model::springs`] or [`super::Model::joints`].
    pub index: usize,
    /// 1σ of the logarithm, percent.
    pub sigma_pct: f64,
    pub note: Option<String>,
}

/// The `[uncertainty]` table of a spec, validated (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    springs: Vec<Spread>,
    inertias: Vec<Spread>,
    damping_sigma_pct: Option<f64>,
    damping_scope: DampingScope,
    note: Option<String>,
}

impl Default for Uncertainty {
    fn default() -> Self {
        Uncertainty {
            springs: Vec::new(),
            inertias: Vec::new(),
            damping_sigma_pct: None,
            damping_scope: DampingScope::PerMode,
            note: None,
        }
    }
}

impl Uncertainty {
    /// Whether nothing is uncertain (no table, or an empty one).
    pub fn is_empty(&self) -> bool {
        self.springs.is_empty() && self.inertias.is_empty() && self.damping_sigma_pct.is_none()
    }

    /// Uncertain springs, in the order of the spec.
    pub fn springs(&self) -> &[Spread] {
        &self.springs
    }

    /// Uncertain inertias, in the order of the spec.
    pub fn inertias(&self) -> &[Spread] {
        &self.inertias
    }

    /// The σ of the spring with index `spring`, percent; `None` when it is exact.
    pub fn spring_sigma_pct(&self, spring: usize) -> Option<f64> {
        find(&self.springs, spring)
    }

    /// The σ of the inertia of the joint with index `joint`, percent.
    pub fn inertia_sigma_pct(&self, joint: usize) -> Option<f64> {
        find(&self.inertias, joint)
    }

    /// The σ of the damping ratios, percent; `None` when damping is exact.
    pub fn damping_sigma_pct(&self) -> Option<f64> {
        self.damping_sigma_pct
    }

    pub fn damping_scope(&self) -> DampingScope {
        self.damping_scope
    }

    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }
}

fn find(spreads: &[Spread], index: usize) -> Option<f64> {
    spreads
        .iter()
        .find(|s| s.index == index)
        .map(|s| s.sigma_pct)
}

/// Checks a σ in percent: finite, positive, at most [`MAX_SIGMA_PCT`].
fn sigma(value: f64, span: Range<usize>, what: String) -> Result<f64, Located> {
    if value.is_finite() && value > 0.0 && value <= MAX_SIGMA_PCT {
        Ok(value)
    } else {
        Err((
            span,
            Problem::BadValue {
                what,
                value,
                requirement: "a percentage above 0 and at most 100",
            },
        ))
    }
}

pub(super) fn build(
    raw: &spec::UncertaintySpec,
    joints: &[Joint],
    springs: &[Spring],
) -> Result<Uncertainty, Located> {
    let index_of = |id: JointId| joints.binary_search_by_key(&id, |j| j.id).ok();
    let bad = |span: Range<usize>, message: String| (span, Problem::BadUncertainty(message));
    let mut result = Uncertainty {
        note: raw.note.clone(),
        ..Uncertainty::default()
    };
    for entry in &raw.springs {
        let e = entry.get_ref();
        let [a, b] = *e.between.get_ref();
        let (ia, ib) = match (index_of(a), index_of(b)) {
            (Some(ia), Some(ib)) => (ia, ib),
            _ => {
                let id = if index_of(a).is_none() { a } else { b };
                return Err((
                    e.between.span(),
                    Problem::UnknownJoint {
                        what: format!("uncertainty of spring {a}-{b}"),
                        id,
                    },
                ));
            }
        };
        let index = springs
            .iter()
            .position(|s| (s.a, s.b) == (ia, ib) || (s.a, s.b) == (ib, ia))
            .ok_or_else(|| {
                bad(
                    e.between.span(),
                    format!("the spec has no spring between joints {a} and {b}"),
                )
            })?;
        if result.springs.iter().any(|s| s.index == index) {
            return Err(bad(
                e.between.span(),
                format!("spring {a}-{b} is listed twice"),
            ));
        }
        let sigma_pct = sigma(
            *e.sigma_pct.get_ref(),
            e.sigma_pct.span(),
            format!("the sigma_pct of spring {a}-{b}"),
        )?;
        result.springs.push(Spread {
            index,
            sigma_pct,
            note: e.note.clone(),
        });
    }
    for entry in &raw.inertias {
        let e = entry.get_ref();
        let id = *e.joint.get_ref();
        let index = index_of(id).ok_or((
            e.joint.span(),
            Problem::UnknownJoint {
                what: "an inertia uncertainty".into(),
                id,
            },
        ))?;
        if joints[index].mass_inertia == 0.0 {
            return Err(bad(
                e.joint.span(),
                format!(
                    "joint {id} has no inertia; a zero inertia cannot be uncertain by a percentage"
                ),
            ));
        }
        if result.inertias.iter().any(|s| s.index == index) {
            return Err(bad(
                e.joint.span(),
                format!("the inertia of joint {id} is listed twice"),
            ));
        }
        let sigma_pct = sigma(
            *e.sigma_pct.get_ref(),
            e.sigma_pct.span(),
            format!("the sigma_pct of the inertia of joint {id}"),
        )?;
        result.inertias.push(Spread {
            index,
            sigma_pct,
            note: e.note.clone(),
        });
    }
    if let Some(value) = &raw.damping_sigma_pct {
        result.damping_sigma_pct = Some(sigma(
            *value.get_ref(),
            value.span(),
            "uncertainty.damping_sigma_pct".into(),
        )?);
    }
    if let Some(scope) = &raw.damping_modes {
        result.damping_scope = DampingScope::parse(scope.get_ref()).ok_or_else(|| {
            bad(
                scope.span(),
                format!(
                    "damping_modes = \"{}\": give \"per-mode\" or \"uniform\"",
                    scope.get_ref()
                ),
            )
        })?;
    }
    Ok(result)
}
