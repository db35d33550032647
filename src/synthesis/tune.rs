//! Inverse solution (model updating): the value of one stiffness or inertia that gives a
//! chosen mode a measured frequency, by Newton iteration on the eigenvalue sensitivity
//! `dω²/dp = φᵀ (∂K/∂p − ω² ∂M/∂p) φ` (unit generalized mass φ), safeguarded by
//! bisection inside the bracket.

use super::SynthesisError;
use crate::modal::{self, Assembly, Eigen};
use faer::Mat;
use std::f64::consts::PI;

/// A matrix pair `(K, M)` with no rigid-body modes (a grounded system).
pub fn eigen(k: &Mat<f64>, m: &Mat<f64>) -> Result<Eigen, SynthesisError> {
    let n = k.nrows();
    let assembly = Assembly {
        k: k.clone(),
        m: m.clone(),
        rigid: Mat::zeros(n, 0),
        dof_names: (1..=n).map(|i| format!("dof {i}")).collect(),
        joint_count: n,
    };
    modal::solve_assembly(&assembly, "inverse solution")
        .map_err(|e| SynthesisError::Eigen(e.to_string()))
}

/// A one-parameter family of systems: `build(p)` gives `(K, M, ∂K/∂p)` of a grounded
/// system, or [`tune_model`] for a model.
pub struct Parameter<'a> {
    pub what: String,
    pub build: &'a dyn Fn(f64) -> (Mat<f64>, Mat<f64>, Mat<f64>),
    /// 0-based index of the mode to place.
    pub mode: usize,
    pub target_hz: f64,
    pub initial: f64,
    pub bounds: (f64, f64),
}

/// The solution of an inverse problem.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Solved {
    pub value: f64,
    pub frequency_hz: f64,
    pub iterations: usize,
}

const MAX_ITERATIONS: usize = 100;
const TOLERANCE: f64 = 1e-12;

/// Solves a grounded [`Parameter`] problem.
pub fn solve(parameter: &Parameter<'_>) -> Result<Solved, SynthesisError> {
    let evaluate = |p: f64| -> Result<(f64, f64), SynthesisError> {
        let (k, m, dk) = (parameter.build)(p);
        let e = eigen(&k, &m)?;
        let phi = e.shapes.col(parameter.mode);
        let slope = (phi.transpose() * &dk * phi).to_owned();
        Ok((e.omega2[parameter.mode], slope))
    };
    newton(
        &parameter.what,
        parameter.mode,
        parameter.target_hz,
        parameter.initial,
        parameter.bounds,
        evaluate,
    )
}

/// Newton iteration on `ω²(p) = target`, kept inside `bounds` by bisection.
pub(crate) fn newton(
    what: &str,
    mode: usize,
    target_hz: f64,
    initial: f64,
    bounds: (f64, f64),
    evaluate: impl Fn(f64) -> Result<(f64, f64), SynthesisError>,
) -> Result<Solved, SynthesisError> {
    let target = (2.0 * PI * target_hz).powi(2);
    let (mut low, mut high) = bounds;
    let no_solution = |low_w: f64, high_w: f64| SynthesisError::NoSolution {
        what: what.to_string(),
        mode: mode + 1,
        target_hz,
        low: bounds.0,
        high: bounds.1,
        low_hz: low_w.max(0.0).sqrt() / (2.0 * PI),
        high_hz: high_w.max(0.0).sqrt() / (2.0 * PI),
    };
    let (w_low, _) = evaluate(low)?;
    let (w_high, _) = evaluate(high)?;
    if (w_low - target) * (w_high - target) > 0.0 {
        return Err(no_solution(w_low, w_high));
    }
    let increasing = w_high > w_low;
    let mut p = initial.clamp(low, high);
    for iteration in 1..=MAX_ITERATIONS {
        let (w, slope) = evaluate(p)?;
        let residual = w - target;
        if residual.abs() <= TOLERANCE * target {
            return Ok(Solved {
                value: p,
                frequency_hz: w.sqrt() / (2.0 * PI),
                iterations: iteration,
            });
        }
        if (residual < 0.0) == increasing {
            low = p;
        } else {
            high = p;
        }
        let step = p - residual / slope;
        p = if slope != 0.0 && step > low && step < high {
            step
        } else {
            0.5 * (low + high)
        };
    }
    let (w, _) = evaluate(p)?;
    Err(no_solution(w, w))
}

/// What an inverse solution on a model varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vary {
    /// The stiffness of the spring with this index in [`Model::springs`](crate::model::Model::springs).
    Spring(usize),
    /// The inertia of the joint with this index in [`Model::joints`](crate::model::Model::joints).
    Inertia(usize),
}

/// The value (in the consistent system: in·lb/rad or lb·in·s²) that gives elastic mode
/// `elastic_mode` (1-based) of `model` the frequency `target_hz`, and the updated model.
pub fn tune_model(
    model: &crate::model::Model,
    vary: Vary,
    elastic_mode: usize,
    target_hz: f64,
) -> Result<(Solved, crate::model::Model), SynthesisError> {
    // Through the model's own setters: the joint's inertia in the spec's unit follows
    // its mass moment of inertia (it was left stale when the field was set directly).
    let with = |p: f64| {
        match vary {
            Vary::Spring(s) => model.with_stiffness(s, p),
            Vary::Inertia(j) => model.with_mass_inertia(j, p),
        }
        .map_err(|e| SynthesisError::Model(e.to_string()))
    };
    let initial = match vary {
        Vary::Spring(s) => model.springs()[s].k,
        Vary::Inertia(j) => model.joints()[j].mass_inertia,
    };
    let rigid = model.components().len();
    let mode = rigid + elastic_mode - 1;
    let evaluate = |p: f64| -> Result<(f64, f64), SynthesisError> {
        let modes = modal::solve(&with(p)?).map_err(|e| SynthesisError::Eigen(e.to_string()))?;
        if mode >= modes.len() {
            return Err(SynthesisError::Lengths(format!(
                "the model has {} elastic modes, not {elastic_mode}",
                modes.len() - rigid
            )));
        }
        let phi = |i: usize| modes.shapes[(i, mode)];
        let slope = match vary {
            Vary::Spring(s) => (phi(model.springs()[s].a) - phi(model.springs()[s].b)).powi(2),
            Vary::Inertia(j) => -modes.omega2[mode] * phi(j).powi(2),
        };
        Ok((modes.omega2[mode], slope))
    };
    let what = match vary {
        Vary::Spring(s) => format!(
            "stiffness of spring {}-{}",
            model.joints()[model.springs()[s].a].id,
            model.joints()[model.springs()[s].b].id
        ),
        Vary::Inertia(j) => format!("inertia of joint {}", model.joints()[j].id),
    };
    let bounds = (initial * 1e-3, initial * 1e3);
    let solved = newton(&what, mode, target_hz, initial, bounds, evaluate)?;
    let tuned = with(solved.value)?;
    Ok((solved, tuned))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{LoadOptions, Model};

    #[test]
    fn a_tuned_inertia_leaves_no_stale_field() {
        let text = "name = \"pair\"\njoints = [{ id = 1, station = 0, inertia = 2e6 }, \
                    { id = 2, station = 1, inertia = 1e6 }]\nsprings = [{ between = [1, 2], k = 3e9 }]\n";
        let model = Model::from_spec_str(text, "pair.toml", LoadOptions::default()).unwrap();
        let (solved, tuned) = tune_model(&model, Vary::Inertia(1), 1, 200.0).unwrap();
        let joint = &tuned.joints()[1];
        assert_eq!(joint.mass_inertia, solved.value);
        // Two inertias on one spring: ω² = k (1/I₁ + 1/I₂) with I in lb·in·s².
        let i1 = 2e6 / 386.0;
        let omega2 = (2.0 * std::f64::consts::PI * 200.0).powi(2);
        let i2 = 1.0 / (omega2 / 3e9 - 1.0 / i1);
        assert!(
            (solved.value - i2).abs() < 1e-6 * i2,
            "{} vs {i2}",
            solved.value
        );
        assert!(
            (joint.inertia - i2 * 386.0).abs() < 1e-6 * i2 * 386.0,
            "inertia follows"
        );
    }
}
