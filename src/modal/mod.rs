//! Free-free normal modes of a [`Model`].
//!
//! The generalized eigenproblem `K φ = ω² M φ` (`M = diag(I/g)`) is solved in its
//! symmetric form `D^{-1/2} K D^{-1/2} u = ω² u` with `faer`'s self-adjoint
//! eigen-solver. Joints of zero inertia are condensed out statically first (exactly:
//! `K_c = K_mm − K_m0 K_00⁻¹ K_0m`) and recovered from `φ_0 = −K_00⁻¹ K_0m φ_m`.
//!
//! Conventions of the result ([`Modes`]):
//! - modes sorted by frequency; the first [`Modes::rigid_count`] are the rigid-body
//!   modes, one per connected part of the model (counted from connectivity), at exactly
//!   0 Hz, each the uniform rotation of its part;
//! - shapes normalized to unit generalized mass, `φᵀ M φ = 1`;
//! - sign rule: in every mode the component of largest magnitude is positive (on a tie
//!   within 1e-9, the one at the lowest joint id).

mod compare;

pub use compare::{compare, ComparedMode, Comparison};

use crate::model::{JointId, Model};
use crate::units::System;
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors, SelfAdjointEvdParams};
use faer::prelude::*;
use faer::{Mat, Par, Side};
use std::f64::consts::PI;

/// An eigenvalue of the mass-scaled matrix is resolved only to about `n·ε·λ_max`;
/// below this many multiples of `n·λ_max` it counts as zero (rigid-body).
const ZERO_EIGENVALUE_PER_JOINT: f64 = 1e-12;

/// Errors of the modal solution.
#[derive(Debug, thiserror::Error)]
pub enum ModalError {
    #[error("{model}: the eigen-solver did not converge")]
    NoConvergence { model: String },
    #[error(
        "{model}: connectivity gives {expected} rigid-body mode(s) but the eigen-solution has \
         {found} eigenvalue(s) at its round-off level (smallest elastic ω² = {first_elastic:.6e}); \
         a joint with a tiny inertia makes the problem ill-conditioned: give it zero inertia so \
         that it is condensed out exactly"
    )]
    RigidCount {
        model: String,
        expected: usize,
        found: usize,
        first_elastic: f64,
    },
    #[error(
        "{model}: the computed rigid-body modes are not the uniform rotation (subspace error {error:.3e})"
    )]
    RigidShape { model: String, error: f64 },
    #[error(
        "{model}: the massless joints cannot be condensed (their stiffness block is singular)"
    )]
    Condensation { model: String },
}

/// Free-free normal modes of a model (see the module docs for conventions).
#[derive(Debug, Clone)]
pub struct Modes {
    /// Joint ids, in the row order of [`Modes::shapes`] (the model's joint order).
    pub joint_ids: Vec<JointId>,
    /// ω² per mode, rad²/s² (exactly 0 for rigid-body modes).
    pub omega2: Vec<f64>,
    /// Natural frequency per mode, Hz.
    pub frequency_hz: Vec<f64>,
    /// Mode shapes, one column per mode, one row per joint.
    pub shapes: Mat<f64>,
    /// `φᵀ M φ` per mode, as computed (1 to rounding).
    pub generalized_mass: Vec<f64>,
    /// Number of rigid-body modes (connected parts of the model).
    pub rigid_count: usize,
    /// Unit system of the shapes and generalized masses.
    pub system: System,
}

impl Modes {
    /// Number of modes (equal to the number of joints with inertia).
    pub fn len(&self) -> usize {
        self.omega2.len()
    }

    /// Whether there are no modes.
    pub fn is_empty(&self) -> bool {
        self.omega2.is_empty()
    }

    /// Whether mode `r` (0-based) is a rigid-body mode.
    pub fn is_rigid(&self, r: usize) -> bool {
        r < self.rigid_count
    }

    /// 1-based index of mode `r` among the elastic modes, `None` for a rigid-body mode.
    pub fn elastic_index(&self, r: usize) -> Option<usize> {
        (r >= self.rigid_count).then(|| r - self.rigid_count + 1)
    }

    /// Component of mode `r` at the joint with row index `joint`.
    pub fn component(&self, r: usize, joint: usize) -> f64 {
        self.shapes[(joint, r)]
    }
}

/// Computes the free-free modes of `model`.
pub fn solve(model: &Model) -> Result<Modes, ModalError> {
    let n = model.len();
    let stiffness = assemble_stiffness(model);
    let massive: Vec<usize> = (0..n)
        .filter(|&i| model.joints[i].mass_inertia > 0.0)
        .collect();
    let massless: Vec<usize> = (0..n)
        .filter(|&i| model.joints[i].mass_inertia == 0.0)
        .collect();
    let condensed = Condensation::new(&stiffness, &massive, &massless).ok_or_else(|| {
        ModalError::Condensation {
            model: model.origin.clone(),
        }
    })?;

    let mass: Vec<f64> = massive
        .iter()
        .map(|&i| model.joints[i].mass_inertia)
        .collect();
    let inv_sqrt_mass: Vec<f64> = mass.iter().map(|m| 1.0 / m.sqrt()).collect();
    let m = massive.len();
    let scaled = Mat::from_fn(m, m, |i, j| {
        condensed.kc[(i, j)] * inv_sqrt_mass[i] * inv_sqrt_mass[j]
    });
    let (mut omega2, mut vectors) =
        symmetric_eigen(&scaled).ok_or_else(|| ModalError::NoConvergence {
            model: model.origin.clone(),
        })?;

    // Rigid-body modes: one per connected part, from connectivity.
    let parts = rigid_parts(model, &massive);
    let rigid_count = parts.len();
    let largest = omega2.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let threshold = ZERO_EIGENVALUE_PER_JOINT * m as f64 * largest.max(f64::MIN_POSITIVE);
    let near_zero = omega2.iter().filter(|w| w.abs() <= threshold).count();
    if near_zero != rigid_count {
        return Err(ModalError::RigidCount {
            model: model.origin.clone(),
            expected: rigid_count,
            found: near_zero,
            first_elastic: omega2.get(rigid_count).copied().unwrap_or(f64::NAN),
        });
    }
    let rigid = uniform_rotations(&parts, &mass);
    let subspace_error = subspace_error(&rigid, &vectors, rigid_count);
    if subspace_error > 1e-6 {
        return Err(ModalError::RigidShape {
            model: model.origin.clone(),
            error: subspace_error,
        });
    }
    for (r, w) in omega2.iter_mut().take(rigid_count).enumerate() {
        *w = 0.0;
        vectors.col_mut(r).copy_from(rigid.col(r));
    }

    // Back to physical coordinates: φ_m = D^{-1/2} u, then the massless joints.
    let phi_massive = Mat::from_fn(m, m, |i, r| vectors[(i, r)] * inv_sqrt_mass[i]);
    let mut shapes = condensed.expand(&phi_massive, n);
    apply_sign_rule(&mut shapes);

    let generalized_mass = (0..m)
        .map(|r| {
            (0..n)
                .map(|i| model.joints[i].mass_inertia * shapes[(i, r)].powi(2))
                .sum()
        })
        .collect();
    Ok(Modes {
        joint_ids: model.joints.iter().map(|j| j.id).collect(),
        frequency_hz: omega2
            .iter()
            .map(|w| w.max(0.0).sqrt() / (2.0 * PI))
            .collect(),
        omega2,
        shapes,
        generalized_mass,
        rigid_count,
        system: model.units.system,
    })
}

/// Eigenvalues (ascending) and orthonormal eigenvectors of a symmetric matrix.
///
/// faer's tridiagonal divide-and-conquer (its default above 128 rows) leaves residuals
/// `‖Au − λu‖/‖A‖` of 1e-9 to 1e-8 on the graded matrices of mass-scaled spring
/// models (300 to 1,000 joints); the implicit QR iteration keeps them near 1e-15 at
/// about twice the cost, so it is used at every size.
fn symmetric_eigen(a: &Mat<f64>) -> Option<(Vec<f64>, Mat<f64>)> {
    let n = a.nrows();
    let mut params: SelfAdjointEvdParams = faer::auto!(f64);
    params.recursion_threshold = usize::MAX;
    let par = if n >= 256 { Par::rayon(0) } else { Par::Seq };
    let mut vectors = Mat::<f64>::zeros(n, n);
    let mut values = Diag::<f64>::zeros(n);
    let mut scratch = MemBuffer::new(evd::self_adjoint_evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        par,
        params.into(),
    ));
    evd::self_adjoint_evd(
        a.as_ref(),
        values.as_mut(),
        Some(vectors.as_mut()),
        par,
        MemStack::new(&mut scratch),
        params.into(),
    )
    .ok()?;
    Some(((0..n).map(|i| values[i]).collect(), vectors))
}

/// The stiffness matrix `K` of the model (n × n, dense).
pub fn assemble_stiffness(model: &Model) -> Mat<f64> {
    let n = model.len();
    let mut k = Mat::<f64>::zeros(n, n);
    for s in &model.springs {
        k[(s.a, s.a)] += s.k;
        k[(s.b, s.b)] += s.k;
        k[(s.a, s.b)] -= s.k;
        k[(s.b, s.a)] -= s.k;
    }
    k
}

/// Static condensation of the massless joints.
struct Condensation {
    massive: Vec<usize>,
    massless: Vec<usize>,
    /// Condensed stiffness on the massive joints.
    kc: Mat<f64>,
    /// `K_00⁻¹ K_0m`: massless rotations per unit massive rotation (negated).
    recovery: Mat<f64>,
}

impl Condensation {
    fn new(k: &Mat<f64>, massive: &[usize], massless: &[usize]) -> Option<Self> {
        let pick = |rows: &[usize], cols: &[usize]| {
            Mat::from_fn(rows.len(), cols.len(), |i, j| k[(rows[i], cols[j])])
        };
        let kmm = pick(massive, massive);
        if massless.is_empty() {
            return Some(Condensation {
                massive: massive.to_vec(),
                massless: Vec::new(),
                kc: kmm,
                recovery: Mat::zeros(0, massive.len()),
            });
        }
        let k00 = pick(massless, massless);
        let k0m = pick(massless, massive);
        let recovery = k00.llt(Side::Lower).ok()?.solve(&k0m);
        let kc = &kmm - k0m.transpose() * &recovery;
        Some(Condensation {
            massive: massive.to_vec(),
            massless: massless.to_vec(),
            kc,
            recovery,
        })
    }

    /// Full-length shapes from shapes on the massive joints.
    fn expand(&self, phi_massive: &Mat<f64>, n: usize) -> Mat<f64> {
        let modes = phi_massive.ncols();
        let mut full = Mat::<f64>::zeros(n, modes);
        for (row, &i) in self.massive.iter().enumerate() {
            full.row_mut(i).copy_from(phi_massive.row(row));
        }
        if !self.massless.is_empty() {
            let phi0 = -(&self.recovery * phi_massive);
            for (row, &i) in self.massless.iter().enumerate() {
                full.row_mut(i).copy_from(phi0.row(row));
            }
        }
        full
    }
}

/// Connected parts of the model, as row indices into the massive joints.
fn rigid_parts(model: &Model, massive: &[usize]) -> Vec<Vec<usize>> {
    let mut row_of = vec![usize::MAX; model.len()];
    for (row, &i) in massive.iter().enumerate() {
        row_of[i] = row;
    }
    model
        .components()
        .into_iter()
        .map(|part| {
            part.into_iter()
                .filter(|&i| row_of[i] != usize::MAX)
                .map(|i| row_of[i])
                .collect::<Vec<_>>()
        })
        .filter(|rows| !rows.is_empty())
        .collect()
}

/// Uniform rotation of each part, in the scaled coordinates `u = D^{1/2} φ`, unit norm.
fn uniform_rotations(parts: &[Vec<usize>], mass: &[f64]) -> Mat<f64> {
    let mut rigid = Mat::<f64>::zeros(mass.len(), parts.len());
    for (c, part) in parts.iter().enumerate() {
        let total: f64 = part.iter().map(|&i| mass[i]).sum();
        for &i in part {
            rigid[(i, c)] = (mass[i] / total).sqrt();
        }
    }
    rigid
}

/// Largest `1 − ‖P v‖` over the first `count` computed vectors, `P` the projector on
/// the exact rigid subspace.
fn subspace_error(rigid: &Mat<f64>, vectors: &Mat<f64>, count: usize) -> f64 {
    (0..count)
        .map(|r| {
            let v = vectors.col(r);
            let projection = rigid.transpose() * v;
            1.0 - projection.norm_l2()
        })
        .fold(0.0, f64::max)
}

/// Makes the largest-magnitude component of each mode positive.
fn apply_sign_rule(shapes: &mut Mat<f64>) {
    for r in 0..shapes.ncols() {
        let col = shapes.col(r);
        let largest = col.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        let pivot = col
            .iter()
            .position(|&x| x.abs() >= largest * (1.0 - 1e-9))
            .unwrap_or(0);
        if col[pivot] < 0.0 {
            for x in shapes.col_mut(r).iter_mut() {
                *x = -*x;
            }
        }
    }
}
