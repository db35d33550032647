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
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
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
    #[error(
        "{model}: the mass matrix is not positive definite (check the components' M_rr, M_re, M_ee)"
    )]
    MassNotPositive { model: String },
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
    /// Names of the rows of [`Modes::shapes`]: the joints, then the modal coordinates of
    /// components attached in modal form.
    pub dof_names: Vec<String>,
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
    let assembly = Assembly::of(model);
    let eigen = solve_assembly(&assembly, &model.origin)?;
    Ok(Modes::new(model, eigen, assembly.dof_names))
}

impl Modes {
    /// The modes of `model` from an eigen-solution whose shape rows are `dof_names`.
    pub fn new(model: &Model, eigen: Eigen, dof_names: Vec<String>) -> Modes {
        Modes {
            joint_ids: model.joints.iter().map(|j| j.id).collect(),
            frequency_hz: eigen
                .omega2
                .iter()
                .map(|w| w.max(0.0).sqrt() / (2.0 * PI))
                .collect(),
            omega2: eigen.omega2,
            shapes: eigen.shapes,
            generalized_mass: eigen.generalized_mass,
            rigid_count: eigen.rigid_count,
            dof_names,
            system: model.units.system,
        }
    }
}

/// The discrete eigenproblem `K x = ω² M x` of a model: joint rotations first, then the
/// modal coordinates of its components, with the rigid-body vectors known from
/// connectivity (uniform rotation of each connected part, components' elastic
/// coordinates at rest).
#[derive(Debug, Clone)]
pub struct Assembly {
    pub k: Mat<f64>,
    pub m: Mat<f64>,
    pub rigid: Mat<f64>,
    pub dof_names: Vec<String>,
    pub joint_count: usize,
}

impl Assembly {
    /// Assembles the stiffness, mass and rigid-body vectors of `model`.
    pub fn of(model: &Model) -> Assembly {
        let joints = model.len();
        let mut dof_names: Vec<String> = model
            .joints
            .iter()
            .map(|j| format!("joint {}", j.id))
            .collect();
        for c in &model.components {
            for r in 0..c.modal.omega2.len() {
                dof_names.push(format!("{} mode {}", c.name, r + 1));
            }
        }
        let n = dof_names.len();
        let mut k = Mat::<f64>::zeros(n, n);
        k.as_mut()
            .submatrix_mut(0, 0, joints, joints)
            .copy_from(assemble_stiffness(model));
        let mut m = Mat::<f64>::zeros(n, n);
        for (i, joint) in model.joints.iter().enumerate() {
            m[(i, i)] = joint.mass_inertia;
        }
        let mut offset = joints;
        for c in &model.components {
            let modal = &c.modal;
            let a = c.attach;
            m[(a, a)] += modal.m_rr;
            for r in 0..modal.omega2.len() {
                m[(a, offset + r)] += modal.m_re[r];
                m[(offset + r, a)] += modal.m_re[r];
                for s in 0..modal.omega2.len() {
                    m[(offset + r, offset + s)] = modal.m_ee[(r, s)];
                }
                k[(offset + r, offset + r)] = modal.omega2[r] * modal.m_ee[(r, r)];
            }
            offset += modal.omega2.len();
        }
        let parts = model.components();
        let mut rigid = Mat::<f64>::zeros(n, parts.len());
        for (p, part) in parts.iter().enumerate() {
            for &i in part {
                rigid[(i, p)] = 1.0;
            }
        }
        Assembly {
            k,
            m,
            rigid,
            dof_names,
            joint_count: joints,
        }
    }
}

/// The eigen-solution of an [`Assembly`]: ω² ascending, mass-normalized shapes (one
/// column per mode, one row per degree of freedom).
#[derive(Debug, Clone)]
pub struct Eigen {
    pub omega2: Vec<f64>,
    pub shapes: Mat<f64>,
    pub generalized_mass: Vec<f64>,
    pub rigid_count: usize,
}

/// Solves an assembly: static condensation of the degrees of freedom without mass,
/// reduction to standard symmetric form (by `D^{-1/2}` for a diagonal mass, by the
/// Cholesky factor otherwise), eigen-solution, exact rigid-body vectors, sign rule.
pub fn solve_assembly(assembly: &Assembly, origin: &str) -> Result<Eigen, ModalError> {
    let n = assembly.k.nrows();
    let has_mass = |i: usize| (0..n).any(|j| assembly.m[(i, j)] != 0.0);
    let massive: Vec<usize> = (0..n).filter(|&i| has_mass(i)).collect();
    let massless: Vec<usize> = (0..n).filter(|&i| !has_mass(i)).collect();
    let condensed = Condensation::new(&assembly.k, &massive, &massless).ok_or_else(|| {
        ModalError::Condensation {
            model: origin.to_string(),
        }
    })?;
    let mass = Mat::from_fn(massive.len(), massive.len(), |i, j| {
        assembly.m[(massive[i], massive[j])]
    });
    let reduction = Reduction::new(&mass).ok_or_else(|| ModalError::MassNotPositive {
        model: origin.to_string(),
    })?;
    let standard = reduction.to_standard(&condensed.kc);
    let (mut omega2, mut vectors) =
        symmetric_eigen(&standard).ok_or_else(|| ModalError::NoConvergence {
            model: origin.to_string(),
        })?;

    let rigid_count = assembly.rigid.ncols();
    let largest = omega2.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let threshold =
        ZERO_EIGENVALUE_PER_JOINT * massive.len() as f64 * largest.max(f64::MIN_POSITIVE);
    let near_zero = omega2.iter().filter(|w| w.abs() <= threshold).count();
    if near_zero != rigid_count {
        return Err(ModalError::RigidCount {
            model: origin.to_string(),
            expected: rigid_count,
            found: near_zero,
            first_elastic: omega2.get(rigid_count).copied().unwrap_or(f64::NAN),
        });
    }
    let rigid_massive = Mat::from_fn(massive.len(), rigid_count, |i, p| {
        assembly.rigid[(massive[i], p)]
    });
    let rigid = reduction.rigid_to_standard(&rigid_massive);
    let subspace_error = subspace_error(&rigid, &vectors, rigid_count);
    if subspace_error > 1e-6 {
        return Err(ModalError::RigidShape {
            model: origin.to_string(),
            error: subspace_error,
        });
    }
    for (r, w) in omega2.iter_mut().take(rigid_count).enumerate() {
        *w = 0.0;
        vectors.col_mut(r).copy_from(rigid.col(r));
    }

    let phi_massive = reduction.to_physical(&vectors);
    let mut shapes = condensed.expand(&phi_massive, n);
    apply_sign_rule(&mut shapes, assembly.joint_count);
    let mphi = &assembly.m * &shapes;
    let generalized_mass = (0..shapes.ncols())
        .map(|r| (0..n).map(|i| shapes[(i, r)] * mphi[(i, r)]).sum())
        .collect();
    Ok(Eigen {
        omega2,
        shapes,
        generalized_mass,
        rigid_count,
    })
}

/// The change of variables `u = Lᵀ x` that turns `K x = ω² M x` into `A u = ω² u`,
/// `A = L⁻¹ K L⁻ᵀ`, with `M = L Lᵀ` (`L = D^{1/2}` when `M` is diagonal).
enum Reduction {
    Diagonal { sqrt_mass: Vec<f64> },
    Cholesky { l: Mat<f64> },
}

impl Reduction {
    fn new(mass: &Mat<f64>) -> Option<Reduction> {
        let n = mass.nrows();
        let diagonal = (0..n).all(|i| (0..n).all(|j| i == j || mass[(i, j)] == 0.0));
        if diagonal {
            let sqrt_mass: Vec<f64> = (0..n).map(|i| mass[(i, i)].sqrt()).collect();
            return sqrt_mass
                .iter()
                .all(|m| *m > 0.0)
                .then_some(Reduction::Diagonal { sqrt_mass });
        }
        let l = mass.llt(Side::Lower).ok()?.L().to_owned();
        Some(Reduction::Cholesky { l })
    }

    fn to_standard(&self, k: &Mat<f64>) -> Mat<f64> {
        match self {
            Reduction::Diagonal { sqrt_mass } => Mat::from_fn(k.nrows(), k.ncols(), |i, j| {
                k[(i, j)] / (sqrt_mass[i] * sqrt_mass[j])
            }),
            Reduction::Cholesky { l } => {
                let mut x = k.clone();
                solve_lower_triangular_in_place(l.as_ref(), x.as_mut(), Par::Seq);
                let mut a = x.transpose().to_owned();
                solve_lower_triangular_in_place(l.as_ref(), a.as_mut(), Par::Seq);
                // Symmetrize the round-off.
                Mat::from_fn(a.nrows(), a.ncols(), |i, j| 0.5 * (a[(i, j)] + a[(j, i)]))
            }
        }
    }

    /// Rigid-body vectors in standard coordinates, normalized.
    fn rigid_to_standard(&self, rigid: &Mat<f64>) -> Mat<f64> {
        let mut u = match self {
            Reduction::Diagonal { sqrt_mass } => {
                Mat::from_fn(rigid.nrows(), rigid.ncols(), |i, p| {
                    rigid[(i, p)] * sqrt_mass[i]
                })
            }
            Reduction::Cholesky { l } => l.transpose() * rigid,
        };
        for p in 0..u.ncols() {
            let norm = u.col(p).norm_l2();
            for x in u.col_mut(p).iter_mut() {
                *x /= norm;
            }
        }
        u
    }

    fn to_physical(&self, u: &Mat<f64>) -> Mat<f64> {
        match self {
            Reduction::Diagonal { sqrt_mass } => {
                Mat::from_fn(u.nrows(), u.ncols(), |i, r| u[(i, r)] / sqrt_mass[i])
            }
            Reduction::Cholesky { l } => {
                let mut x = u.clone();
                solve_upper_triangular_in_place(l.transpose(), x.as_mut(), Par::Seq);
                x
            }
        }
    }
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

/// Makes the largest-magnitude joint component of each mode positive.
pub(crate) fn apply_sign_rule(shapes: &mut Mat<f64>, joints: usize) {
    for r in 0..shapes.ncols() {
        let col = shapes.col(r).subrows(0, joints);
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
