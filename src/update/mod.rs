//! Model updating: chosen stiffnesses, inertias and damping ratios of a model adjusted
//! so that its modes match measured ones, regularized towards the spec by a prior.
//!
//! **Parameters** are the logarithms of factors on the spec's values,
//! `θ = ln(p / p_spec)`, so a value stays positive; the prior is `θ ~ N(0, s²)` with `s`
//! the spec's `[uncertainty]` σ (percent / 100), and each θ is kept within
//! `± ln(bound_factor)`.
//!
//! **Data** are [`ModalTarget`]s: a measured frequency and, where known, damping ratio,
//! each with its standard deviation, paired with one elastic mode of the model (as
//! identification pairs them). Several measurements of one mode (several flights) are
//! all used, each with its own σ.
//!
//! **Method.** Levenberg–Marquardt on `‖r(θ)‖² + ‖θ/s‖²`, `r` the data residuals in
//! units of their σ, in the prior-scaled parameters `θ/s` (the damping `μI` on their
//! normal equations), stopped when the Gauss–Newton step left is below 10⁻⁵ of the
//! posterior σ, with the analytic sensitivities of the unit-generalized-mass modes:
//! `∂ω²/∂k = (φ_a − φ_b)²` for a spring, `∂ω²/∂m_j = −ω² φ_j²` for an inertia, and
//! `∂f/∂θ = p ∂ω²/∂p / (4π ω)`; a damping ratio is its mode's ratio times the factors
//! on it: the common one ([`Parameter::DampingUniform`]) and the mode's own
//! ([`Parameter::DampingMode`]), either or both. With both, a mode no measurement
//! damps takes the common factor the measured modes share, instead of staying at the
//! spec's ratio.
//! Modes are followed through the iterations by mass-weighted shape overlap
//! ([`track`]), not by their order, so a target stays on its mode when a change makes
//! two modes swap places.
//!
//! **Result.** The posterior is the Gaussian at the optimum, covariance
//! `(JᵀJ/c + diag(1/s²))⁻¹`, where `c = max(1, χ²/ν)` inflates the data σ when the
//! measurements disagree with each other (or with any value of the model) by more than
//! their σ says (`ν` the data count less the parameters they determine). What the data
//! can see: the prior-scaled sensitivity `J·diag(s)` has singular values above 1 in the
//! directions the data know better than the prior (their number is the *data rank*);
//! the condition number of the column-normalized `J` says how well the parameters are
//! told apart; a parameter whose posterior σ stays above [`UpdateOptions::unseen_ratio`]
//! of its prior σ is reported as not seen by the data.

pub mod measured;
pub mod track;
pub mod write;

pub use crate::model::{apply, uncertain_parameters, Parameter};

use crate::modal::pairing::{self, Forcing};
use crate::modal::{self, Assembly, Eigen, ModalError};
use crate::model::{Model, ModelError};
use crate::signal::identify::{self, DecayWindow, ExpectedMode};
use faer::prelude::*;
use faer::{Mat, Side};
use std::f64::consts::PI;

/// A measured mode, paired with one elastic mode of the model being updated.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModalTarget {
    /// Where it was measured (a flight, a test).
    pub source: String,
    /// 1-based elastic index of the model mode it is paired with.
    pub elastic_mode: usize,
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    /// Measured damping ratio, where the measurement gives one.
    pub damping_ratio: Option<f64>,
    pub damping_std: Option<f64>,
}

/// A pole a record shows where it does not separate two or more model modes (one pole
/// fitted to their joint free decay), matched by the pole the same fit gives on the
/// model's decay of those modes, with the amplitudes that the record's forcing leaves
/// in them ([`crate::signal::identify::merged_pole`]): the data then see what moves
/// the pair's frequencies and the split of its amplitude between them, which a
/// frequency paired with one of the modes would misstate.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedTarget {
    /// Where it was measured (a flight).
    pub source: String,
    /// 1-based elastic indices of the spec's model's modes it merges.
    pub elastic_modes: Vec<usize>,
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_std: f64,
    /// The torque at `input` that left the decay: samples every `dt_s` from the
    /// record's start (the first taken as the state of rest), at least to the window.
    pub torque: Vec<f64>,
    /// The same torque recovered with another model (the spec's, where `torque` is an
    /// update's), where known: the change of the spec's model's merged pole between the
    /// two is the prediction's uncertainty from the forcing, added to the σ in
    /// quadrature.
    pub other_torque: Option<Vec<f64>>,
    pub dt_s: f64,
    /// The identification window's first sample, s from the record's start, and its
    /// samples.
    pub window_start_s: f64,
    pub window: DecayWindow,
    /// Row indices of the joint the torque acts at and of the identification's outputs.
    pub input: usize,
    pub outputs: Vec<usize>,
}

/// A merged pole against the model before and after.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MergedMatch {
    pub source: String,
    pub elastic_modes: Vec<usize>,
    pub measured_hz: f64,
    pub measured_std_hz: f64,
    pub measured_zeta: f64,
    pub measured_zeta_std: f64,
    /// The merged pole the model predicts, with the spec's values and updated.
    pub before_hz: f64,
    pub after_hz: f64,
    pub before_zeta: f64,
    pub after_zeta: f64,
}

/// One parameter and its prior 1σ (log-normal, percent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    pub parameter: Parameter,
    pub sigma_pct: f64,
}

impl Prior {
    /// The prior the spec's `[uncertainty]` gives `parameter`, if any.
    pub fn from_spec(model: &Model, parameter: Parameter) -> Option<Prior> {
        parameter.prior_sigma_pct(model).map(|sigma_pct| Prior {
            parameter,
            sigma_pct,
        })
    }
}

/// Settings of an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateOptions {
    pub max_iterations: usize,
    /// Each parameter stays within `[p/bound, p·bound]` of the spec's value.
    pub bound_factor: f64,
    /// Added in quadrature to every frequency σ, percent of the frequency: how closely
    /// a lumped model can be asked to match a measured frequency at all.
    pub frequency_floor_pct: f64,
    /// Added in quadrature to every damping σ, percent of the damping ratio.
    pub damping_floor_pct: f64,
    /// A parameter whose posterior σ is above this fraction of its prior σ is reported
    /// as not seen by the data.
    pub unseen_ratio: f64,
    /// A tracked mode whose shape overlap with its previous shape falls below this is
    /// lost: the step that lost it is refused.
    pub min_overlap: f64,
}

impl Default for UpdateOptions {
    fn default() -> Self {
        UpdateOptions {
            max_iterations: 100,
            bound_factor: 4.0,
            frequency_floor_pct: 0.05,
            damping_floor_pct: 2.0,
            unseen_ratio: 0.9,
            min_overlap: 0.5,
        }
    }
}

/// What can go wrong in an update.
#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    #[error("nothing to match: no measured mode given")]
    NoTargets,
    #[error("nothing to vary: no parameter given")]
    NoParameters,
    #[error("measured mode {index} ({source_name}, {frequency_hz} Hz): {problem}")]
    BadTarget {
        index: usize,
        source_name: String,
        frequency_hz: f64,
        problem: String,
    },
    #[error("{parameter}: {problem}")]
    BadParameter { parameter: String, problem: String },
    #[error(
        "mode tracking lost elastic mode {mode}: its shape overlap fell to {overlap:.2} at the spec's values"
    )]
    TrackingLost { mode: usize, overlap: f64 },
    /// Modes identified against another model than the one to update: their pairing
    /// names that model's modes.
    #[error(
        "{record}: identified with another model than {origin}: its elastic mode {elastic_mode} is at {identified_hz:.4} Hz, ζ {identified_zeta:.4}, this model's {}, ζ {model_zeta:.4}; identify the records with the spec to update",
        model_hz.map_or("absent".to_string(), |f| format!("at {f:.4} Hz"))
    )]
    OtherModel {
        record: String,
        origin: String,
        elastic_mode: usize,
        identified_hz: f64,
        identified_zeta: f64,
        model_hz: Option<f64>,
        model_zeta: f64,
    },
    /// The model's decay of merged modes could not be fitted with one pole.
    #[error(
        "{source_name}: the merged pole at {frequency_hz:.3} Hz (elastic modes {modes:?}) cannot be predicted: one pole does not fit the model's decay of those modes"
    )]
    MergedFit {
        source_name: String,
        frequency_hz: f64,
        modes: Vec<usize>,
    },
    /// What to vary was asked for in a way the model cannot meet.
    #[error("{origin}: {problem}")]
    Request { origin: String, problem: String },
    #[error(transparent)]
    Write(#[from] write::WriteError),
    #[error(transparent)]
    Modal(#[from] ModalError),
    #[error(transparent)]
    Model(#[from] ModelError),
}

impl UpdateError {
    /// Whether the error is the user's request (what to vary) rather than the data.
    pub fn is_usage(&self) -> bool {
        matches!(
            self,
            UpdateError::NoParameters
                | UpdateError::BadParameter { .. }
                | UpdateError::Request { .. }
                | UpdateError::OtherModel { .. }
                | UpdateError::Model(ModelError::UnknownPoint { .. })
        )
    }
}

/// One parameter before and after.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ParameterResult {
    pub name: String,
    #[serde(skip)]
    pub parameter: Parameter,
    pub unit: &'static str,
    /// The spec's value and the updated one, in the spec's unit.
    pub before: f64,
    pub after: f64,
    /// `100·(after/before − 1)`.
    pub change_pct: f64,
    /// The updated `θ`: `ln(after/before)`, except for a mode's damping when the
    /// common damping factor is varied too, where it is the mode's own factor on top
    /// of the common one (`after` and `change_pct` are the mode's ratio, both factors).
    pub theta: f64,
    pub prior_sigma_pct: f64,
    /// Posterior 1σ of `θ`, percent.
    pub posterior_sigma_pct: f64,
    /// Whether the data narrow it by less than [`UpdateOptions::unseen_ratio`].
    pub seen: bool,
    /// Whether it ended on its bound (the posterior there is not Gaussian).
    pub at_bound: bool,
}

/// One measured mode against the model before and after.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModeMatch {
    pub source: String,
    /// The paired mode's elastic index in the spec's model and in the updated one
    /// (they differ when the update reorders modes).
    pub elastic_mode_before: usize,
    pub elastic_mode_after: usize,
    pub measured_hz: f64,
    pub measured_std_hz: f64,
    pub before_hz: f64,
    pub after_hz: f64,
    pub measured_zeta: Option<f64>,
    pub measured_zeta_std: Option<f64>,
    pub before_zeta: f64,
    pub after_zeta: f64,
    /// Shape overlap of the paired mode before and after the update (1: unchanged).
    pub shape_overlap: f64,
}

impl ModeMatch {
    /// `100·(model/measured − 1)` before and after.
    pub fn frequency_error_pct(&self) -> (f64, f64) {
        let pct = |f: f64| 100.0 * (f / self.measured_hz - 1.0);
        (pct(self.before_hz), pct(self.after_hz))
    }
}

/// What the data can and cannot determine.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Identifiability {
    /// Singular values of the prior-scaled sensitivity `J·diag(s)`, descending: above 1,
    /// the data know that combination better than the prior does.
    pub scaled_singular_values: Vec<f64>,
    /// How many of them exceed 1.
    pub data_rank: usize,
    /// Condition number of the column-normalized sensitivity (∞ when some parameter
    /// moves no measured quantity or two move them alike).
    pub condition_number: f64,
    /// Names of the parameters the data cannot see (posterior σ ≈ prior σ).
    pub unseen: Vec<String>,
}

/// The result of an update.
#[derive(Debug, Clone)]
pub struct Update {
    pub parameters: Vec<ParameterResult>,
    /// Posterior correlation of the parameters (row-major, as [`Self::parameters`]).
    pub correlation: Vec<Vec<f64>>,
    /// Posterior covariance of θ.
    pub covariance: Vec<Vec<f64>>,
    pub identifiability: Identifiability,
    pub matches: Vec<ModeMatch>,
    /// The merged poles, as [`MergedTarget`]s give them.
    pub merged: Vec<MergedMatch>,
    /// χ² of the data (in their σ, floors included) at the spec's values and updated.
    pub chi2_before: f64,
    pub chi2_after: f64,
    pub data_count: usize,
    /// `c` of the module docs: the factor on the data variance (1 when the data agree
    /// within their σ).
    pub variance_scale: f64,
    pub iterations: usize,
    pub converged: bool,
    /// For each elastic mode of the spec's model (1-based, `mode_map[e − 1]`), its
    /// elastic index in the updated model.
    pub mode_map: Vec<usize>,
    /// The updated model (its spec text is still the original's; see
    /// `crate::update` writers).
    pub model: Model,
    pub warnings: Vec<String>,
}

impl Update {
    /// The posterior as a distribution to sample (a Monte Carlo over the updated
    /// model's uncertainty).
    pub fn posterior(&self, original: &Model) -> Distribution {
        Distribution {
            base: original.clone(),
            parameters: self.parameters.iter().map(|p| p.parameter).collect(),
            mean: self.parameters.iter().map(|p| p.theta).collect(),
            covariance: self.covariance.clone(),
            mode_map: Some(self.mode_map.clone()),
        }
    }
}

/// A Gaussian distribution of θ about a model: the spec's `[uncertainty]` prior or an
/// update's posterior.
#[derive(Debug, Clone)]
pub struct Distribution {
    base: Model,
    parameters: Vec<Parameter>,
    mean: Vec<f64>,
    covariance: Vec<Vec<f64>>,
    mode_map: Option<Vec<usize>>,
}

impl Distribution {
    /// The prior of the spec's `[uncertainty]` (`None` when nothing is uncertain).
    /// Per-mode damping spreads cover the first `elastic_modes` modes.
    pub fn prior(model: &Model, elastic_modes: usize) -> Option<Distribution> {
        let parameters = uncertain_parameters(model, elastic_modes);
        if parameters.is_empty() {
            return None;
        }
        let n = parameters.len();
        let sigma: Vec<f64> = parameters
            .iter()
            .map(|p| p.prior_sigma_pct(model).unwrap_or(0.0) / 100.0)
            .collect();
        Some(Distribution {
            base: model.clone(),
            mean: vec![0.0; n],
            covariance: (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| if i == j { sigma[i].powi(2) } else { 0.0 })
                        .collect()
                })
                .collect(),
            parameters,
            mode_map: None,
        })
    }

    /// The model uncertainty a spec states: the posterior of its `[update]` (about the
    /// values it holds) where it has one, else its `[uncertainty]` prior; `None` when
    /// the spec states neither.
    pub fn of_spec(model: &Model, elastic_modes: usize) -> Option<Distribution> {
        let Some(posterior) = model.posterior() else {
            return Distribution::prior(model, elastic_modes);
        };
        if posterior.parameters.is_empty() {
            return None;
        }
        Some(Distribution {
            base: model.clone(),
            parameters: posterior.parameters.iter().map(|p| p.parameter).collect(),
            mean: vec![0.0; posterior.parameters.len()],
            covariance: posterior.covariance(),
            mode_map: None,
        })
    }

    pub fn parameters(&self) -> &[Parameter] {
        &self.parameters
    }

    /// Standard deviation of each θ (the marginal 1σ, as a fraction).
    pub fn sigma(&self) -> Vec<f64> {
        (0..self.parameters.len())
            .map(|i| self.covariance[i][i].max(0.0).sqrt())
            .collect()
    }

    /// The model at the distribution's mean (the updated model, or the spec's).
    pub fn mean_model(&self) -> Result<Model, ModelError> {
        self.model_at(&self.mean)
    }

    /// The model at `theta`.
    pub fn model_at(&self, theta: &[f64]) -> Result<Model, ModelError> {
        apply(
            &self.base,
            &self.parameters,
            theta,
            self.mode_map.as_deref(),
        )
    }

    /// `count` seeded draws of θ (ChaCha8 from `seed`), each a row. Draws are
    /// `mean + L z` with `L` the Cholesky factor of the covariance and `z` standard
    /// normal.
    pub fn sample(&self, count: usize, seed: u64) -> Vec<Vec<f64>> {
        use rand::SeedableRng;
        use rand_distr::{Distribution as _, StandardNormal};
        let n = self.parameters.len();
        let l = cholesky_lower(&self.covariance);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..count)
            .map(|_| {
                let z: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
                (0..n)
                    .map(|i| self.mean[i] + (0..=i).map(|j| l[(i, j)] * z[j]).sum::<f64>())
                    .collect()
            })
            .collect()
    }
}

/// The lower Cholesky factor of a covariance, with a tiny diagonal shift where round-off
/// leaves it semi-definite.
fn cholesky_lower(covariance: &[Vec<f64>]) -> Mat<f64> {
    let n = covariance.len();
    let c = Mat::from_fn(n, n, |i, j| covariance[i][j]);
    let largest = (0..n).map(|i| c[(i, i)]).fold(0.0f64, f64::max);
    let mut shift = 0.0;
    for _ in 0..8 {
        let shifted = Mat::from_fn(n, n, |i, j| c[(i, j)] + if i == j { shift } else { 0.0 });
        if let Ok(llt) = shifted.llt(Side::Lower) {
            return llt.L().to_owned();
        }
        shift = if shift == 0.0 {
            1e-14 * largest.max(1e-300)
        } else {
            shift * 100.0
        };
    }
    // Not positive semi-definite at all: the standard deviations alone.
    Mat::from_fn(n, n, |i, j| {
        if i == j {
            c[(i, i)].max(0.0).sqrt()
        } else {
            0.0
        }
    })
}

/// The model's modes at one θ, with the targets' residuals and sensitivities.
struct State {
    theta: Vec<f64>,
    eigen: Eigen,
    mass: Mat<f64>,
    /// Column of `eigen` of each elastic mode of the spec's model (0-based), with the
    /// shape overlap of the step that led here.
    track: Vec<(usize, f64)>,
    residual: Vec<f64>,
    jacobian: Mat<f64>,
}

impl State {
    fn data_cost(&self) -> f64 {
        self.residual.iter().map(|r| r * r).sum()
    }
}

/// The update problem: the spec's model assembled once, the parameters' patterns.
struct Problem<'a> {
    model: &'a Model,
    assembly: Assembly,
    parameters: Vec<Parameter>,
    /// Prior σ of θ.
    sigma: Vec<f64>,
    targets: &'a [ModalTarget],
    merged: Vec<MergedTarget>,
    /// Effective σ of each merged pole's frequency and damping ratio (floors and the
    /// forcing's spread included).
    merged_sigma: Vec<[f64; 2]>,
    /// Effective σ of each target's frequency and damping (floors included).
    frequency_sigma: Vec<f64>,
    damping_sigma: Vec<Option<f64>>,
    nominal_zeta: Vec<f64>,
    rigid: usize,
    options: UpdateOptions,
}

impl<'a> Problem<'a> {
    fn assembly_at(&self, theta: &[f64]) -> Assembly {
        let mut a = self.assembly.clone();
        for (p, &t) in self.parameters.iter().zip(theta) {
            let change = t.exp() - 1.0;
            match *p {
                Parameter::Stiffness(s) => {
                    let spring = &self.model.springs()[s];
                    let dk = spring.k * change;
                    a.k[(spring.a, spring.a)] += dk;
                    a.k[(spring.b, spring.b)] += dk;
                    a.k[(spring.a, spring.b)] -= dk;
                    a.k[(spring.b, spring.a)] -= dk;
                }
                Parameter::Inertia(j) => {
                    a.m[(j, j)] += self.model.joints()[j].mass_inertia * change;
                }
                Parameter::DampingUniform | Parameter::DampingMode(_) => {}
            }
        }
        a
    }

    /// The damping factor of elastic mode `e` (1-based, spec's model) at θ.
    fn damping_factor(&self, theta: &[f64], e: usize) -> f64 {
        self.parameters
            .iter()
            .zip(theta)
            .filter(|(p, _)| **p == Parameter::DampingUniform || **p == Parameter::DampingMode(e))
            .map(|(_, t)| t.exp())
            .product()
    }

    /// Modes, tracking, residuals and sensitivities at θ; `previous` is the state the
    /// modes are tracked from (`None`: the spec's model, tracked by order).
    fn evaluate(&self, theta: &[f64], previous: Option<&State>) -> Result<State, UpdateError> {
        let assembly = self.assembly_at(theta);
        let eigen = modal::solve_assembly(&assembly, self.model.origin())?;
        let modes = eigen.omega2.len();
        let track = match previous {
            None => (self.rigid..modes).map(|c| (c, 1.0)).collect(),
            Some(prev) => {
                let columns: Vec<usize> = prev.track.iter().map(|t| t.0).collect();
                let shapes = Mat::from_fn(prev.eigen.shapes.nrows(), columns.len(), |i, j| {
                    prev.eigen.shapes[(i, columns[j])]
                });
                track::track(&shapes, &eigen.shapes, &assembly.m, self.rigid..modes)
            }
        };
        let n_param = self.parameters.len();
        let rows = self.targets.len()
            + self.damping_sigma.iter().flatten().count()
            + 2 * self.merged.len();
        let mut residual = Vec::with_capacity(rows);
        let mut jacobian = Mat::<f64>::zeros(rows, n_param);
        let mut damping_rows = Vec::new();
        for (t, target) in self.targets.iter().enumerate() {
            let column = track[target.elastic_mode - 1].0;
            let omega2 = eigen.omega2[column];
            let f = omega2.max(0.0).sqrt() / (2.0 * PI);
            let row = residual.len();
            residual.push((f - target.frequency_hz) / self.frequency_sigma[t]);
            let phi = |i: usize| eigen.shapes[(i, column)];
            for (j, (p, &th)) in self.parameters.iter().zip(theta).enumerate() {
                let d_omega2 = match *p {
                    Parameter::Stiffness(s) => {
                        let spring = &self.model.springs()[s];
                        spring.k * th.exp() * (phi(spring.a) - phi(spring.b)).powi(2)
                    }
                    Parameter::Inertia(i) => {
                        -omega2 * self.model.joints()[i].mass_inertia * th.exp() * phi(i).powi(2)
                    }
                    Parameter::DampingUniform | Parameter::DampingMode(_) => 0.0,
                };
                jacobian[(row, j)] = d_omega2
                    / (4.0 * PI * omega2.max(f64::MIN_POSITIVE).sqrt())
                    / self.frequency_sigma[t];
            }
            if let (Some(measured), Some(sigma)) = (target.damping_ratio, self.damping_sigma[t]) {
                damping_rows.push((t, measured, sigma));
            }
        }
        for (t, measured, sigma) in damping_rows {
            let e = self.targets[t].elastic_mode;
            let zeta = self.nominal_zeta[e - 1] * self.damping_factor(theta, e);
            let row = residual.len();
            residual.push((zeta - measured) / sigma);
            for (j, p) in self.parameters.iter().enumerate() {
                if *p == Parameter::DampingUniform || *p == Parameter::DampingMode(e) {
                    jacobian[(row, j)] = zeta / sigma;
                }
            }
        }
        self.merged_rows(theta, &eigen, &track, &mut residual, &mut jacobian)?;
        Ok(State {
            theta: theta.to_vec(),
            mass: assembly.m,
            eigen,
            track,
            residual,
            jacobian,
        })
    }

    /// The merged poles' residuals (appended to `residual`) and their rows of the
    /// sensitivity, by forward differences in θ: each stiffness or inertia stepped
    /// once for all of them, a damping factor changing only the poles.
    fn merged_rows(
        &self,
        theta: &[f64],
        eigen: &Eigen,
        track: &[(usize, f64)],
        residual: &mut Vec<f64>,
        jacobian: &mut Mat<f64>,
    ) -> Result<(), UpdateError> {
        if self.merged.is_empty() {
            return Ok(());
        }
        let first_row = residual.len();
        let at = |eigen: &Eigen, theta: &[f64]| -> Result<Vec<f64>, UpdateError> {
            let mut values = Vec::with_capacity(2 * self.merged.len());
            for m in &self.merged {
                values.extend(self.merged_pole(m, &m.torque, eigen, track, theta)?);
            }
            Ok(values)
        };
        let here = at(eigen, theta)?;
        let measured: Vec<f64> = self
            .merged
            .iter()
            .flat_map(|m| [m.frequency_hz, m.damping_ratio])
            .collect();
        let sigma: Vec<f64> = self.merged_sigma.iter().flatten().copied().collect();
        for k in 0..here.len() {
            residual.push((here[k] - measured[k]) / sigma[k]);
        }
        for (j, p) in self.parameters.iter().enumerate() {
            let mut stepped = theta.to_vec();
            stepped[j] += MERGED_STEP;
            let there = match p {
                Parameter::Stiffness(_) | Parameter::Inertia(_) => {
                    let eigen =
                        modal::solve_assembly(&self.assembly_at(&stepped), self.model.origin())?;
                    at(&eigen, &stepped)?
                }
                Parameter::DampingUniform | Parameter::DampingMode(_) => at(eigen, &stepped)?,
            };
            for k in 0..here.len() {
                jacobian[(first_row + k, j)] = (there[k] - here[k]) / MERGED_STEP / sigma[k];
            }
        }
        Ok(())
    }

    /// The merged pole farthest from the model's at `state` and by how much, in its σ
    /// (the larger of its frequency's and damping's).
    fn worst_merged(&self, state: &State) -> Option<(usize, f64)> {
        let first = state.residual.len() - 2 * self.merged.len();
        (0..self.merged.len())
            .map(|k| {
                let r = &state.residual[first + 2 * k..first + 2 * k + 2];
                (k, r[0].abs().max(r[1].abs()))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Adds to each merged pole's σ the change of the spec's model's prediction
    /// (`nominal`) between its two torques ([`MergedTarget::other_torque`]).
    fn add_forcing_spread(&mut self, nominal: &Eigen) -> Result<(), UpdateError> {
        let track: Vec<(usize, f64)> = (self.rigid..nominal.omega2.len())
            .map(|c| (c, 1.0))
            .collect();
        let zero = vec![0.0; self.parameters.len()];
        for (k, m) in self.merged.iter().enumerate() {
            let Some(other) = &m.other_torque else {
                continue;
            };
            let pole = |torque: &[f64]| self.merged_pole(m, torque, nominal, &track, &zero);
            let (a, b) = (pole(&m.torque)?, pole(other)?);
            for (sigma, (a, b)) in self.merged_sigma[k].iter_mut().zip(a.iter().zip(b)) {
                *sigma = sigma.hypot(a - b);
            }
        }
        Ok(())
    }

    /// The merged pole, `[frequency_hz, damping_ratio]`, that the modes `eigen` holds at
    /// θ predict for `target` forced by `torque` (the merged modes' columns as `track`
    /// follows them).
    fn merged_pole(
        &self,
        target: &MergedTarget,
        torque: &[f64],
        eigen: &Eigen,
        track: &[(usize, f64)],
        theta: &[f64],
    ) -> Result<[f64; 2], UpdateError> {
        let forcing = Forcing {
            torque,
            dt_s: target.dt_s,
            window_start_s: target.window_start_s,
        };
        let modes: Vec<ExpectedMode> = target
            .elastic_modes
            .iter()
            .map(|&e| {
                let column = track[e - 1].0;
                let phi = |row: usize| eigen.shapes[(row, column)];
                let shape: Vec<f64> = target.outputs.iter().map(|&o| phi(o)).collect();
                let zeta = self.nominal_zeta[e - 1] * self.damping_factor(theta, e);
                pairing::expected_mode(
                    eigen.omega2[column],
                    zeta,
                    phi(target.input),
                    &shape,
                    forcing,
                )
            })
            .collect();
        identify::merged_pole(target.window, &modes)
            .map(|(frequency_hz, damping_ratio)| [frequency_hz, damping_ratio])
            .ok_or_else(|| UpdateError::MergedFit {
                source_name: target.source.clone(),
                frequency_hz: target.frequency_hz,
                modes: target.elastic_modes.clone(),
            })
    }

    fn prior_cost(&self, theta: &[f64]) -> f64 {
        theta
            .iter()
            .zip(&self.sigma)
            .map(|(t, s)| (t / s).powi(2))
            .sum()
    }

    fn cost(&self, state: &State) -> f64 {
        state.data_cost() + self.prior_cost(&state.theta)
    }

    /// The smallest overlap of a targeted mode in the step that led to `state`.
    fn worst_target_overlap(&self, state: &State) -> (usize, f64) {
        self.targets
            .iter()
            .map(|t| (t.elastic_mode, state.track[t.elastic_mode - 1].1))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
    }
}

/// The step in θ of the merged poles' forward differences: a change of 10⁻⁴ in a
/// parameter moves the Ranger's merged 79–80 Hz pole by about 10⁻³ Hz, a thousand
/// times the refinement's convergence on a noise-free decay.
const MERGED_STEP: f64 = 1e-4;

/// Updates `model`: the parameters of `priors` adjusted so that its modes match
/// `targets` (see the module docs).
pub fn update(
    model: &Model,
    priors: &[Prior],
    targets: &[ModalTarget],
    options: &UpdateOptions,
) -> Result<Update, UpdateError> {
    update_with_merged(model, priors, targets, &[], options)
}

/// As [`update`], with the merged poles `merged` as data too.
pub fn update_with_merged<'a>(
    model: &'a Model,
    priors: &[Prior],
    targets: &'a [ModalTarget],
    merged: &[MergedTarget],
    options: &UpdateOptions,
) -> Result<Update, UpdateError> {
    if targets.is_empty() {
        return Err(UpdateError::NoTargets);
    }
    if priors.is_empty() {
        return Err(UpdateError::NoParameters);
    }
    let assembly = Assembly::of(model);
    let nominal = modal::solve_assembly(&assembly, model.origin())?;
    let rigid = nominal.rigid_count;
    let elastic = nominal.omega2.len() - rigid;
    check_priors(model, priors, elastic)?;
    let (frequency_sigma, damping_sigma) = target_sigmas(targets, elastic, options)?;
    let problem_of = |merged: Vec<MergedTarget>| -> Result<Problem<'a>, UpdateError> {
        let merged_sigma = merged_sigmas(&merged, elastic, model.joints().len(), options)?;
        let mut problem = Problem {
            model,
            assembly: assembly.clone(),
            parameters: priors.iter().map(|p| p.parameter).collect(),
            sigma: priors.iter().map(|p| p.sigma_pct / 100.0).collect(),
            targets,
            merged,
            merged_sigma,
            frequency_sigma: frequency_sigma.clone(),
            damping_sigma: damping_sigma.clone(),
            nominal_zeta: (1..=elastic).map(|e| model.damping().zeta(e)).collect(),
            rigid,
            options: *options,
        };
        problem.add_forcing_spread(&nominal)?;
        Ok(problem)
    };
    let bound = options.bound_factor.max(1.0 + 1e-9).ln();
    let zero = vec![0.0; priors.len()];
    let separated = problem_of(Vec::new())?;
    let (near, mut iterations, mut converged) =
        minimize(&separated, separated.evaluate(&zero, None)?, bound)?;
    let (mut problem, mut state) = (separated, near);
    // A merged pole is far from linear in the parameters (the pair's modes veer and
    // trade their amplitudes): it joins the data once the separated modes alone have
    // brought the model near, so that the descent does not set off into another valley
    // from the spec's values. One the model cannot match within 3σ there is not what
    // the model's decay shows (the recovered forcing it is predicted from, regularized
    // where the transfer function is weak, misstates the merged modes' amplitudes): the
    // worst such goes, and the rest are fitted again.
    let mut kept = merged.to_vec();
    let mut dropped = Vec::new();
    while !kept.is_empty() {
        let with = problem_of(kept.clone())?;
        let from = with.evaluate(&state.theta, Some(&state))?;
        let (optimum, more, done) = minimize(&with, from, bound)?;
        iterations += more;
        let worst = with.worst_merged(&optimum);
        (problem, state, converged) = (with, optimum, done);
        match worst {
            Some((k, z)) if z > MERGED_OUTLIER => dropped.push((kept.remove(k), z)),
            _ => break,
        }
    }
    if kept.is_empty() && !dropped.is_empty() {
        problem = problem_of(Vec::new())?;
        let from = problem.evaluate(&state.theta, Some(&state))?;
        let more;
        (state, more, converged) = minimize(&problem, from, bound)?;
        iterations += more;
    }
    let start = problem.evaluate(&zero, None)?;
    let mut update = finish(&problem, &start, state, iterations, converged, bound)?;
    for (m, z) in dropped {
        update.warnings.push(format!(
            "{}: the pole at {:.2} Hz, ζ {:.4}, merging elastic modes {:?}, is {z:.1}σ from the model's merged pole at the optimum; left out",
            m.source, m.frequency_hz, m.damping_ratio, m.elastic_modes
        ));
    }
    Ok(update)
}

/// A merged pole farther than this from the model's, in its σ, is left out.
const MERGED_OUTLIER: f64 = 3.0;

/// Levenberg–Marquardt on `problem` from `state` (see the module docs): the optimum,
/// the iterations taken, and whether it converged.
fn minimize(
    problem: &Problem<'_>,
    mut state: State,
    bound: f64,
) -> Result<(State, usize, bool), UpdateError> {
    let options = &problem.options;
    let n = problem.parameters.len();
    let mut cost = problem.cost(&state);
    let mut mu = 1e-3;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < options.max_iterations {
        let (normal, gradient) = scaled_normal_equations(problem, &state, bound);
        let Some(newton) = solve_damped(&normal, &gradient, 0.0) else {
            break;
        };
        // The Gauss–Newton step's length in posterior σ: (Δθ)ᵀ(JᵀJ + P)(Δθ).
        let decrement: f64 = (0..n).map(|i| newton[i] * gradient[(i, 0)]).sum();
        if decrement <= CONVERGED_DECREMENT {
            converged = true;
            break;
        }
        let Some(step) = solve_damped(&normal, &gradient, mu) else {
            mu *= 10.0;
            continue;
        };
        iterations += 1;
        let theta: Vec<f64> = (0..n)
            .map(|i| (state.theta[i] - problem.sigma[i] * step[i]).clamp(-bound, bound))
            .collect();
        let trial = problem.evaluate(&theta, Some(&state))?;
        let lost = problem.worst_target_overlap(&trial).1 < options.min_overlap;
        let trial_cost = problem.cost(&trial);
        if !lost && trial_cost <= cost {
            state = trial;
            cost = trial_cost;
            mu = (mu / 10.0).max(1e-12);
        } else {
            mu *= 10.0;
            if mu > 1e12 {
                // No shorter step lowers the cost: a stationary point.
                converged = true;
                break;
            }
        }
    }
    Ok((state, iterations, converged))
}

/// The update has converged when the Gauss–Newton step left is this small, in the
/// squared posterior σ of the parameters (`ΔθᵀHΔθ`, `H` the cost's Hessian): a
/// hundred-thousandth of a σ. A test on the cost's decrease instead stops at whatever
/// last bits make the step along a flat valley (two parameters the data see only in
/// combination) lower the cost by less than round-off.
const CONVERGED_DECREMENT: f64 = 1e-10;

/// The normal equations in the prior-scaled parameters `z = θ/s`:
/// `(S JᵀJ S + I, S Jᵀr + z)`, `S = diag(s)`, so that every parameter's unit is its
/// prior σ and a Levenberg–Marquardt damping `μI` is the same for all of them. A
/// parameter on its bound with the descent pushing it further out is held there: its
/// row and column are the identity's and its gradient is zero.
fn scaled_normal_equations(
    problem: &Problem<'_>,
    state: &State,
    bound: f64,
) -> (Mat<f64>, Mat<f64>) {
    let n = problem.parameters.len();
    let s = &problem.sigma;
    let j = &state.jacobian;
    let r = Mat::from_fn(state.residual.len(), 1, |i, _| state.residual[i]);
    let jtj = j.transpose() * j;
    let jtr = j.transpose() * &r;
    let gradient: Vec<f64> = (0..n)
        .map(|i| s[i] * jtr[(i, 0)] + state.theta[i] / s[i])
        .collect();
    let held: Vec<bool> = (0..n)
        .map(|i| {
            let outward = -gradient[i] * state.theta[i].signum() > 0.0;
            state.theta[i].abs() >= bound * (1.0 - 1e-12) && outward
        })
        .collect();
    let normal = Mat::from_fn(n, n, |a, b| {
        if held[a] || held[b] {
            return if a == b { 1.0 } else { 0.0 };
        }
        s[a] * jtj[(a, b)] * s[b] + if a == b { 1.0 } else { 0.0 }
    });
    let gradient = Mat::from_fn(n, 1, |i, _| if held[i] { 0.0 } else { gradient[i] });
    (normal, gradient)
}

/// `(A + μI)⁻¹ b`, or `None` when round-off leaves it not positive definite.
fn solve_damped(a: &Mat<f64>, b: &Mat<f64>, mu: f64) -> Option<Vec<f64>> {
    let n = a.nrows();
    let damped = Mat::from_fn(n, n, |i, j| a[(i, j)] + if i == j { mu } else { 0.0 });
    let x = damped.llt(Side::Lower).ok()?.solve(b);
    Some((0..n).map(|i| x[(i, 0)]).collect())
}

fn check_priors(model: &Model, priors: &[Prior], elastic: usize) -> Result<(), UpdateError> {
    for (i, prior) in priors.iter().enumerate() {
        let bad = |problem: String| UpdateError::BadParameter {
            parameter: prior.parameter.name(model),
            problem,
        };
        if priors[..i].iter().any(|p| p.parameter == prior.parameter) {
            return Err(bad("given twice".into()));
        }
        if !(prior.sigma_pct.is_finite() && prior.sigma_pct > 0.0) {
            return Err(bad(format!(
                "its prior σ is {} %; it must be positive",
                prior.sigma_pct
            )));
        }
        match prior.parameter {
            Parameter::Inertia(j) if model.joints()[j].mass_inertia == 0.0 => {
                return Err(bad("the joint has no inertia to vary".into()))
            }
            Parameter::DampingMode(e) if e == 0 || e > elastic => {
                return Err(bad(format!("the model has {elastic} elastic modes")))
            }
            _ => {}
        }
    }
    Ok(())
}

/// The effective σ of each target's frequency and damping (floors added in quadrature).
fn target_sigmas(
    targets: &[ModalTarget],
    elastic: usize,
    options: &UpdateOptions,
) -> Result<(Vec<f64>, Vec<Option<f64>>), UpdateError> {
    let mut frequency = Vec::with_capacity(targets.len());
    let mut damping = Vec::with_capacity(targets.len());
    for (i, t) in targets.iter().enumerate() {
        let bad = |problem: String| UpdateError::BadTarget {
            index: i + 1,
            source_name: t.source.clone(),
            frequency_hz: t.frequency_hz,
            problem,
        };
        if t.elastic_mode == 0 || t.elastic_mode > elastic {
            return Err(bad(format!(
                "paired with elastic mode {}, but the model has {elastic}",
                t.elastic_mode
            )));
        }
        if !(t.frequency_hz.is_finite() && t.frequency_hz > 0.0) {
            return Err(bad("the frequency must be finite and positive".into()));
        }
        if !(t.frequency_std_hz.is_finite() && t.frequency_std_hz >= 0.0) {
            return Err(bad(format!(
                "the frequency σ is {}; it must be finite and not negative",
                t.frequency_std_hz
            )));
        }
        let floor = options.frequency_floor_pct / 100.0 * t.frequency_hz;
        let sigma = t.frequency_std_hz.hypot(floor);
        if sigma <= 0.0 {
            return Err(bad(
                "a zero frequency σ needs a positive frequency floor".into()
            ));
        }
        frequency.push(sigma);
        damping.push(match (t.damping_ratio, t.damping_std) {
            (Some(zeta), std) => {
                let std = std.unwrap_or(0.0);
                if !(zeta.is_finite() && zeta >= 0.0 && std.is_finite() && std >= 0.0) {
                    return Err(bad(format!(
                        "damping ratio {zeta} ± {std}: both must be finite and not negative"
                    )));
                }
                let sigma = std.hypot(options.damping_floor_pct / 100.0 * zeta);
                (sigma > 0.0).then_some(sigma)
            }
            (None, _) => None,
        });
    }
    Ok((frequency, damping))
}

/// The effective σ of each merged pole's frequency and damping ratio (the floors added
/// in quadrature).
fn merged_sigmas(
    merged: &[MergedTarget],
    elastic: usize,
    joints: usize,
    options: &UpdateOptions,
) -> Result<Vec<[f64; 2]>, UpdateError> {
    merged
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let bad = |problem: String| UpdateError::BadTarget {
                index: i + 1,
                source_name: m.source.clone(),
                frequency_hz: m.frequency_hz,
                problem,
            };
            if m.elastic_modes.is_empty() || m.elastic_modes.iter().any(|&e| e == 0 || e > elastic) {
                return Err(bad(format!(
                    "merges elastic modes {:?}, but the model has {elastic}",
                    m.elastic_modes
                )));
            }
            if m.outputs.is_empty() || m.outputs.iter().chain([&m.input]).any(|&r| r >= joints) {
                return Err(bad(format!(
                    "its input {} or outputs {:?} are not joint rows of the model ({joints} joints)",
                    m.input, m.outputs
                )));
            }
            if !(m.dt_s.is_finite() && m.dt_s > 0.0 && m.window_start_s.is_finite()) {
                return Err(bad(format!(
                    "its sampling step {} s and window start {} s must be finite, the step positive",
                    m.dt_s, m.window_start_s
                )));
            }
            let frequency = m
                .frequency_std_hz
                .hypot(options.frequency_floor_pct / 100.0 * m.frequency_hz);
            let damping = m
                .damping_std
                .hypot(options.damping_floor_pct / 100.0 * m.damping_ratio);
            let positive = |v: f64| v.is_finite() && v > 0.0;
            if ![m.frequency_hz, m.damping_ratio, frequency, damping]
                .into_iter()
                .all(positive)
            {
                return Err(bad(
                    "its frequency, damping ratio and their σ must be finite and positive".into(),
                ));
            }
            Ok([frequency, damping])
        })
        .collect()
}

/// The frequency of the mode in `column` of a state, Hz.
fn frequency_hz(state: &State, column: usize) -> f64 {
    state.eigen.omega2[column].max(0.0).sqrt() / (2.0 * PI)
}

/// The posterior, identifiability and matches at the optimum `state`; `start` is the
/// spec's model.
fn finish(
    problem: &Problem<'_>,
    start: &State,
    state: State,
    iterations: usize,
    converged: bool,
    bound: f64,
) -> Result<Update, UpdateError> {
    let chi2_before = start.data_cost();
    let model = problem.model;
    let n = problem.parameters.len();
    let data_count = state.residual.len();
    let chi2_after = state.data_cost();
    let j = &state.jacobian;
    let jtj = j.transpose() * j;
    let prior = |i: usize| 1.0 / problem.sigma[i].powi(2);
    let posterior_of = |scale: f64| -> Mat<f64> {
        let h = Mat::from_fn(n, n, |a, b| {
            jtj[(a, b)] / scale + if a == b { prior(a) } else { 0.0 }
        });
        invert_spd(&h)
    };
    let unscaled = posterior_of(1.0);
    // Parameters the data determine: tr(JᵀJ C).
    let determined: f64 = (0..n)
        .map(|a| (0..n).map(|b| jtj[(a, b)] * unscaled[(b, a)]).sum::<f64>())
        .sum();
    let dof = data_count as f64 - determined;
    let variance_scale = if dof > 0.5 {
        (chi2_after / dof).max(1.0)
    } else {
        1.0
    };
    let covariance = posterior_of(variance_scale);

    let mut warnings = Vec::new();
    if variance_scale > 4.0 {
        warnings.push(format!(
            "the measured modes disagree with the updated model by {:.1}× their σ (χ² = {chi2_after:.1} for {dof:.1} degrees of freedom); the posterior σ are widened by that factor",
            variance_scale.sqrt()
        ));
    }
    if !converged {
        warnings.push(format!(
            "the update stopped after {iterations} iterations without converging"
        ));
    }
    let parameters: Vec<ParameterResult> = problem
        .parameters
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let before = p.value(model);
            let theta = state.theta[i];
            let factor = match *p {
                Parameter::DampingMode(e) => problem.damping_factor(&state.theta, e),
                _ => theta.exp(),
            };
            let posterior = covariance[(i, i)].max(0.0).sqrt();
            let at_bound = (theta.abs() - bound).abs() < 1e-9;
            ParameterResult {
                name: p.name(model),
                parameter: *p,
                unit: p.unit(model),
                before,
                after: before * factor,
                change_pct: 100.0 * (factor - 1.0),
                theta,
                prior_sigma_pct: 100.0 * problem.sigma[i],
                posterior_sigma_pct: 100.0 * posterior,
                seen: posterior < problem.options.unseen_ratio * problem.sigma[i],
                at_bound,
            }
        })
        .collect();
    for p in parameters.iter().filter(|p| p.at_bound) {
        warnings.push(format!(
            "{} ended on its bound ({:+.1} %, a factor {} of the spec's value): the data ask for more than the bound allows",
            p.name, p.change_pct, problem.options.bound_factor
        ));
    }
    let correlation = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| {
                    covariance[(a, b)]
                        / (covariance[(a, a)] * covariance[(b, b)]).sqrt().max(1e-300)
                })
                .collect()
        })
        .collect();
    let identifiability = identifiability(problem, j, &parameters);

    let rigid = problem.rigid;
    let mode_map: Vec<usize> = state.track.iter().map(|&(c, _)| c - rigid + 1).collect();
    let updated = apply(model, &problem.parameters, &state.theta, Some(&mode_map))?;
    let matches = problem
        .targets
        .iter()
        .map(|t| {
            let e = t.elastic_mode;
            let (column, _) = state.track[e - 1];
            // Overlap of the paired mode's shape before and after, M-weighted.
            let shape = start.eigen.shapes.col(rigid + e - 1);
            let after = state.eigen.shapes.col(column);
            let overlap = (shape.transpose() * (&state.mass * after)).abs();
            ModeMatch {
                source: t.source.clone(),
                elastic_mode_before: e,
                elastic_mode_after: column - rigid + 1,
                measured_hz: t.frequency_hz,
                measured_std_hz: t.frequency_std_hz,
                before_hz: frequency_hz(start, rigid + e - 1),
                after_hz: frequency_hz(&state, column),
                measured_zeta: t.damping_ratio,
                measured_zeta_std: t.damping_std,
                before_zeta: problem.nominal_zeta[e - 1],
                after_zeta: problem.nominal_zeta[e - 1] * problem.damping_factor(&state.theta, e),
                shape_overlap: overlap,
            }
        })
        .collect();
    let covariance = (0..n)
        .map(|a| (0..n).map(|b| covariance[(a, b)]).collect())
        .collect();
    // The merged poles' rows come last (see `Problem::evaluate`).
    let first_merged = data_count - 2 * problem.merged.len();
    let merged = problem
        .merged
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let predicted = |s: &State, i: usize, measured: f64| {
                measured + s.residual[first_merged + 2 * k + i] * problem.merged_sigma[k][i]
            };
            MergedMatch {
                source: m.source.clone(),
                elastic_modes: m.elastic_modes.clone(),
                measured_hz: m.frequency_hz,
                measured_std_hz: m.frequency_std_hz,
                measured_zeta: m.damping_ratio,
                measured_zeta_std: m.damping_std,
                before_hz: predicted(start, 0, m.frequency_hz),
                after_hz: predicted(&state, 0, m.frequency_hz),
                before_zeta: predicted(start, 1, m.damping_ratio),
                after_zeta: predicted(&state, 1, m.damping_ratio),
            }
        })
        .collect();
    Ok(Update {
        parameters,
        correlation,
        covariance,
        identifiability,
        matches,
        merged,
        chi2_before,
        chi2_after,
        data_count,
        variance_scale,
        iterations,
        converged,
        mode_map,
        model: updated,
        warnings,
    })
}

fn identifiability(
    problem: &Problem<'_>,
    j: &Mat<f64>,
    parameters: &[ParameterResult],
) -> Identifiability {
    let n = problem.parameters.len();
    let rows = j.nrows();
    let scaled = Mat::from_fn(rows, n, |r, c| j[(r, c)] * problem.sigma[c]);
    let mut scaled_singular_values = singular_values(&scaled);
    scaled_singular_values.sort_by(|a, b| b.total_cmp(a));
    let norms: Vec<f64> = (0..n)
        .map(|c| (0..rows).map(|r| j[(r, c)].powi(2)).sum::<f64>().sqrt())
        .collect();
    let condition_number = if norms.contains(&0.0) {
        f64::INFINITY
    } else {
        let normalized = Mat::from_fn(rows, n, |r, c| j[(r, c)] / norms[c]);
        let s = singular_values(&normalized);
        let max = s.iter().copied().fold(0.0f64, f64::max);
        let min = s.iter().copied().fold(f64::INFINITY, f64::min);
        if rows < n || min <= max * 1e-15 {
            f64::INFINITY
        } else {
            max / min
        }
    };
    Identifiability {
        data_rank: scaled_singular_values.iter().filter(|&&s| s > 1.0).count(),
        scaled_singular_values,
        condition_number,
        unseen: parameters
            .iter()
            .filter(|p| !p.seen)
            .map(|p| p.name.clone())
            .collect(),
    }
}

fn singular_values(a: &Mat<f64>) -> Vec<f64> {
    if a.nrows() == 0 || a.ncols() == 0 {
        return vec![0.0; a.ncols()];
    }
    let mut s = a.singular_values().unwrap_or_default();
    s.resize(a.ncols(), 0.0);
    s
}

/// The inverse of a symmetric positive definite matrix (a Hessian with a prior).
fn invert_spd(h: &Mat<f64>) -> Mat<f64> {
    let n = h.nrows();
    match h.llt(Side::Lower) {
        Ok(llt) => llt.solve(Mat::<f64>::identity(n, n)),
        // The prior keeps it definite; should round-off not, fall back to the diagonal.
        Err(_) => Mat::from_fn(n, n, |i, j| if i == j { 1.0 / h[(i, i)] } else { 0.0 }),
    }
}
