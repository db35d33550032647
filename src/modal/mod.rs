//! Free-free normal modes of a [`Model`].
//!
//! The generalized eigenproblem `K φ = ω² M φ` (`M = diag(I/g)`) is solved in its
//! symmetric form `D^{-1/2} K D^{-1/2} u = ω² u` with `faer`'s self-adjoint
//! eigen-solver. Joints of zero inertia are condensed out statically first (exactly:
//! `K_c = K_mm − K_m0 K_00⁻¹ K_0m`) and recovered from `φ_0 = −K_00⁻¹ K_0m φ_m`. A
//! larger model whose springs form a tree is solved on the tree itself instead
//! (`tree.rs`: eigenvalues by inertia counts and Rayleigh-quotient iteration, no dense
//! matrix).
//!
//! Conventions of the result ([`Modes`]):
//! - modes sorted by frequency; the first [`Modes::rigid_count`] are the rigid-body
//!   modes, one per connected part of the model (counted from connectivity), at exactly
//!   0 Hz, each the uniform rotation of its part;
//! - shapes normalized to unit generalized mass, `φᵀ M φ = 1`;
//! - sign rule: in every mode the component of largest magnitude is positive (on a tie
//!   within 1e-9, the one at the lowest joint id).

mod compare;
mod lanczos;
pub mod pairing;
mod plan;
mod tree;

pub use compare::{compare, ComparedMode, Comparison};
pub use lanczos::solve_lowest;
pub use plan::{ModalPlan, TREE_FROM_JOINTS};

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

/// Degrees of freedom beyond which the dense solve is refused: it holds about four
/// `n × n` matrices of `f64` (32·n² bytes, 2 GB at this limit).
pub const DENSE_MAX_DOFS: usize = 8000;
/// Degrees of freedom from which [`Method::Auto`] computes a requested number of lowest
/// modes by sparse Lanczos rather than all of them densely.
pub const LANCZOS_FROM_DOFS: usize = 1000;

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
         {found} eigenvalue(s) at its round-off level: the largest ω² is {largest:.3e}, and \
         below {threshold:.3e} (round-off of it) an ω² cannot be told from zero (the smallest \
         elastic one is {first_elastic:.6e}). The model is ill-conditioned: a spring many \
         orders of magnitude stiffer than the others (give a near-rigid connection a stiffness \
         some 10⁴ times its neighbours', not more) or a joint with a tiny inertia (give it zero \
         inertia so that it is condensed out exactly)"
    )]
    RigidCount {
        model: String,
        expected: usize,
        found: usize,
        first_elastic: f64,
        largest: f64,
        threshold: f64,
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
    #[error("{model}: {problem}")]
    Unsupported { model: String, problem: String },
    #[error("{model}: not of the modal plan's structure: {problem}")]
    PlanMismatch { model: String, problem: String },
    #[error(
        "{model}: all {dofs} modes by the dense solver would need about {gigabytes:.1} GB \
         (the limit is {limit} degrees of freedom); ask for the lowest modes instead \
         (`beco modes --count K`, `modal::solve_lowest`), which the sparse Lanczos solver computes"
    )]
    TooLarge {
        model: String,
        dofs: usize,
        gigabytes: f64,
        limit: usize,
    },
    #[error(
        "{model}: Lanczos did not converge to the lowest {count} modes within a basis of {basis} vectors"
    )]
    LanczosNoConvergence {
        model: String,
        count: usize,
        basis: usize,
    },
}

/// How modes are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Dense for all modes and small models; sparse Lanczos for a requested number of
    /// lowest modes from [`LANCZOS_FROM_DOFS`] degrees of freedom on.
    #[default]
    Auto,
    /// The dense eigen-solution (every mode).
    Dense,
    /// Shift-invert Lanczos on the sparse stiffness (the lowest modes only).
    Lanczos,
}

/// The modes of `model`: all of them (`count = None`) or the rigid-body modes and the
/// lowest `count` elastic modes, by `method`. The dense solution of all modes is then
/// cut to `count`.
pub fn solve_with(
    model: &Model,
    count: Option<usize>,
    method: Method,
) -> Result<Modes, ModalError> {
    let dofs = model.len()
        + model
            .attached()
            .iter()
            .map(|c| c.modal.omega2.len())
            .sum::<usize>();
    let sparse = match (method, count) {
        (Method::Lanczos, _) => true,
        (Method::Dense, _) | (Method::Auto, None) => false,
        (Method::Auto, Some(count)) => {
            dofs >= LANCZOS_FROM_DOFS && model.attached().is_empty() && 4 * count < dofs
        }
    };
    if sparse {
        let wanted = count.unwrap_or(dofs);
        return solve_lowest(model, wanted);
    }
    let mut modes = solve(model)?;
    if let Some(count) = count {
        modes.truncate(modes.rigid_count + count);
    }
    Ok(modes)
}

/// Refuses a dense solve of `dofs` degrees of freedom beyond [`DENSE_MAX_DOFS`].
pub(crate) fn check_dense_size(dofs: usize, origin: &str) -> Result<(), ModalError> {
    if dofs > DENSE_MAX_DOFS {
        return Err(ModalError::TooLarge {
            model: origin.to_string(),
            dofs,
            gigabytes: 32.0 * (dofs as f64).powi(2) / 1e9,
            limit: DENSE_MAX_DOFS,
        });
    }
    Ok(())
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

    /// Keeps the first `count` modes.
    pub fn truncate(&mut self, count: usize) {
        let count = count.min(self.len());
        self.omega2.truncate(count);
        self.frequency_hz.truncate(count);
        self.generalized_mass.truncate(count);
        self.rigid_count = self.rigid_count.min(count);
        self.shapes = self.shapes.subcols(0, count).to_owned();
    }
}

/// Computes all the free-free modes of `model` densely (through a [`ModalPlan`] when its
/// mass is diagonal). Refused beyond [`DENSE_MAX_DOFS`]: see [`solve_lowest`].
pub fn solve(model: &Model) -> Result<Modes, ModalError> {
    if model.attached().is_empty() {
        return ModalPlan::new(model)?.solve_model(model).cloned();
    }
    let dofs = model.len()
        + model
            .attached()
            .iter()
            .map(|c| c.modal.omega2.len())
            .sum::<usize>();
    check_dense_size(dofs, model.origin())?;
    let assembly = Assembly::of(model);
    let eigen = solve_assembly(&assembly, model.origin())?;
    Ok(Modes::new(model, eigen, assembly.dof_names))
}

impl Modes {
    /// The modes of `model` from an eigen-solution whose shape rows are `dof_names`.
    pub fn new(model: &Model, eigen: Eigen, dof_names: Vec<String>) -> Modes {
        Modes {
            joint_ids: model.joints().iter().map(|j| j.id).collect(),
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
            system: model.units().system,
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
            .joints()
            .iter()
            .map(|j| format!("joint {}", j.id))
            .collect();
        for c in model.attached() {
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
        for (i, joint) in model.joints().iter().enumerate() {
            m[(i, i)] = joint.mass_inertia;
        }
        let mut offset = joints;
        for c in model.attached() {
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
    check_rigid_count(&omega2, rigid_count, origin)?;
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

/// Checks that exactly `rigid_count` eigenvalues (ascending) are zero to round-off.
pub(crate) fn check_rigid_count(
    omega2: &[f64],
    rigid_count: usize,
    origin: &str,
) -> Result<(), ModalError> {
    let largest = omega2.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let threshold =
        ZERO_EIGENVALUE_PER_JOINT * omega2.len() as f64 * largest.max(f64::MIN_POSITIVE);
    let near_zero = omega2.iter().filter(|w| w.abs() <= threshold).count();
    if near_zero != rigid_count {
        return Err(ModalError::RigidCount {
            model: origin.to_string(),
            expected: rigid_count,
            found: near_zero,
            first_elastic: omega2.get(rigid_count).copied().unwrap_or(f64::NAN),
            largest,
            threshold,
        });
    }
    Ok(())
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
fn symmetric_eigen(a: &Mat<f64>) -> Option<(Vec<f64>, Mat<f64>)> {
    let mut work = EigenWork::new(a.nrows());
    symmetric_eigen_into(a, &mut work)?;
    Some((work.values, work.vectors))
}

/// From this size on, the eigen-solution is faer's divide-and-conquer plus one
/// refinement step; below it, the implicit QR iteration.
const DIVIDE_AND_CONQUER_FROM: usize = 200;
/// Largest eigen-residual `‖Au − λu‖ / ‖A‖₂` a refined solution may keep; beyond it
/// the QR iteration is run instead (the tree solve holds its vectors to the same bar).
pub(crate) const REFINED_RESIDUAL: f64 = 1e-13;

/// The buffers of a symmetric eigen-solution of one size, reused across solves.
pub(crate) struct EigenWork {
    pub values: Vec<f64>,
    pub vectors: Mat<f64>,
    diagonal: Diag<f64>,
    scratch: MemBuffer,
    qr: SelfAdjointEvdParams,
    divide_and_conquer: SelfAdjointEvdParams,
    par: Par,
    /// The static condensation of the last solve, when it had massless joints.
    pub(crate) recovery: Option<Condensation>,
    /// One vector of the size, for the rigid-body vectors.
    pub(crate) exact: Vec<f64>,
}

impl EigenWork {
    pub(crate) fn new(n: usize) -> EigenWork {
        let mut qr: SelfAdjointEvdParams = faer::auto!(f64);
        qr.recursion_threshold = usize::MAX;
        let mut divide_and_conquer: SelfAdjointEvdParams = faer::auto!(f64);
        divide_and_conquer.recursion_threshold = DIVIDE_AND_CONQUER_FROM.min(128);
        let par = if n >= 256 { Par::rayon(0) } else { Par::Seq };
        let scratch = |params: SelfAdjointEvdParams| {
            evd::self_adjoint_evd_scratch::<f64>(n, ComputeEigenvectors::Yes, par, params.into())
        };
        EigenWork {
            values: vec![0.0; n],
            vectors: Mat::zeros(n, n),
            diagonal: Diag::zeros(n),
            scratch: MemBuffer::new(scratch(qr).or(scratch(divide_and_conquer))),
            qr,
            divide_and_conquer,
            par,
            recovery: None,
            exact: Vec::with_capacity(n),
        }
    }

    fn run(&mut self, a: &Mat<f64>, params: SelfAdjointEvdParams) -> Option<()> {
        evd::self_adjoint_evd(
            a.as_ref(),
            self.diagonal.as_mut(),
            Some(self.vectors.as_mut()),
            self.par,
            MemStack::new(&mut self.scratch),
            params.into(),
        )
        .ok()?;
        for (i, v) in self.values.iter_mut().enumerate() {
            *v = self.diagonal[i];
        }
        Some(())
    }
}

/// [`symmetric_eigen`] into reused buffers.
///
/// faer's tridiagonal divide-and-conquer returns vectors orthonormal to 1e-14 but mixed
/// with one another by 1e-10 to 1e-6 (residuals `‖Au − λu‖/‖A‖` of that size on these
/// models, with or without mass grading, growing with the size), while the QR iteration
/// reaches 1e-15 at two to four times the cost. From [`DIVIDE_AND_CONQUER_FROM`] rows
/// on, the divide-and-conquer result is refined by up to [`REFINE_STEPS`] first-order
/// Rayleigh–Ritz steps on the columns whose residual is above the bar ([`refine`]),
/// which restores residuals of 1e-15 to 1e-13; should one stay above
/// [`REFINED_RESIDUAL`], the QR iteration is run instead.
pub(crate) fn symmetric_eigen_into(a: &Mat<f64>, work: &mut EigenWork) -> Option<()> {
    if a.nrows() < DIVIDE_AND_CONQUER_FROM {
        return work.run(a, work.qr);
    }
    work.run(a, work.divide_and_conquer)?;
    if refine(a, &mut work.values, &mut work.vectors) <= REFINED_RESIDUAL {
        return Some(());
    }
    work.run(a, work.qr)
}

/// The nonzeros of a matrix by rows (a tree's mass-scaled stiffness has about 3 per row).
struct SparseRows {
    starts: Vec<usize>,
    columns: Vec<usize>,
    values: Vec<f64>,
}

impl SparseRows {
    fn of(a: &Mat<f64>) -> SparseRows {
        let n = a.nrows();
        let (mut starts, mut columns, mut values) = (vec![0], Vec::new(), Vec::new());
        for i in 0..n {
            for j in 0..n {
                let v = a[(i, j)];
                if v != 0.0 {
                    columns.push(j);
                    values.push(v);
                }
            }
            starts.push(columns.len());
        }
        SparseRows {
            starts,
            columns,
            values,
        }
    }

    /// Columns `columns` of `A X` into the same columns of `y`.
    fn times_columns_into(&self, x: &Mat<f64>, columns: &[usize], y: &mut Mat<f64>) {
        let n = self.starts.len() - 1;
        for &c in columns {
            let xc = x.col(c);
            for i in 0..n {
                let range = self.starts[i]..self.starts[i + 1];
                y[(i, c)] = self.columns[range.clone()]
                    .iter()
                    .zip(&self.values[range])
                    .map(|(&j, v)| v * xc[j])
                    .sum();
            }
        }
    }
}

/// At most this many refinement steps; each must cut the largest residual tenfold.
const REFINE_STEPS: usize = 3;

/// First-order Rayleigh–Ritz steps on nearly exact eigenvectors `U`, each on the
/// columns `J` whose residual is above a sixteenth of [`REFINED_RESIDUAL`] (the others
/// are kept as they are): with `S = Uᵀ A U_J`, `λ_j = S_jj` and
/// `u_j ← u_j + Σ_i u_i S_ij / (S_jj − S_ii)` (the term dropped within a pair too close
/// to separate, where any mixture is an eigenvector to the same accuracy), columns
/// renormalized. Two `n × n × |J|` products per step; `A U` uses the sparsity of `A`.
/// Stops when the largest residual is at most [`REFINED_RESIDUAL`] after a step, or a
/// step did not cut it tenfold. Returns the largest residual `‖Au − λu‖ / ‖A‖₂`, `‖A‖₂`
/// taken at its lower bound [`norm_floor`], so the bar is at least as strict as stated.
fn refine(a: &Mat<f64>, values: &mut [f64], vectors: &mut Mat<f64>) -> f64 {
    let n = a.nrows();
    let sparse = SparseRows::of(a);
    let mut av = Mat::<f64>::zeros(n, n);
    // Per column `‖Au − λu‖` (not scaled), kept for the columns no longer refined.
    let mut errors = vec![0.0; n];
    let mut active: Vec<usize> = (0..n).collect();
    let mut previous = f64::INFINITY;
    for step in 0..=REFINE_STEPS {
        sparse.times_columns_into(vectors, &active, &mut av);
        for &j in &active {
            let lambda = values[j];
            let error = (0..n)
                .map(|i| (av[(i, j)] - lambda * vectors[(i, j)]).powi(2))
                .sum::<f64>();
            errors[j] = error.sqrt();
        }
        let norm = norm_floor(values, &errors);
        let largest = errors.iter().fold(0.0f64, |a, &b| a.max(b)) / norm;
        active.retain(|&j| errors[j] > norm * REFINED_RESIDUAL / 16.0);
        let done = step > 0 && largest <= REFINED_RESIDUAL;
        if active.is_empty() || done || step == REFINE_STEPS || largest > 0.1 * previous {
            return largest;
        }
        previous = largest;
        let au = Mat::from_fn(n, active.len(), |i, c| av[(i, active[c])]);
        let s = vectors.transpose() * &au;
        let old_values = values.to_vec();
        for (c, &j) in active.iter().enumerate() {
            values[j] = s[(j, c)];
        }
        let e = Mat::from_fn(n, active.len(), |i, c| {
            let j = active[c];
            let gap = values[j] - old_values[i];
            if i == j || gap.abs() <= 1e3 * s[(i, c)].abs() {
                0.0
            } else {
                s[(i, c)] / gap
            }
        });
        let correction = &*vectors * &e;
        for (c, &j) in active.iter().enumerate() {
            let mut column = vectors.col_mut(j);
            column += correction.col(c);
            let length = column.norm_l2();
            column.iter_mut().for_each(|x| *x /= length);
        }
        if values.windows(2).any(|w| w[0] > w[1]) {
            return f64::INFINITY; // reordered: let the QR iteration decide
        }
    }
    unreachable!("the last step returns")
}

/// A lower bound of `‖A‖₂ = max |λ(A)|` from unit vectors `u_j` with residuals
/// `errors[j] = ‖Au_j − λ_j u_j‖`: an eigenvalue lies within `errors[j]` of each `λ_j`
/// (Krylov–Bogolyubov), so `‖A‖₂ ≥ max_j (|λ_j| − errors[j])`. The infinity norm, an upper
/// bound like Gershgorin's, would loosen a bar relative to it by up to its overestimate.
fn norm_floor(values: &[f64], errors: &[f64]) -> f64 {
    values
        .iter()
        .zip(errors)
        .map(|(v, e)| v.abs() - e)
        .fold(f64::MIN_POSITIVE, f64::max)
}

/// The stiffness matrix `K` of the model (n × n, dense).
pub fn assemble_stiffness(model: &Model) -> Mat<f64> {
    let n = model.len();
    let mut k = Mat::<f64>::zeros(n, n);
    for s in model.springs() {
        k[(s.a, s.a)] += s.k;
        k[(s.b, s.b)] += s.k;
        k[(s.a, s.b)] -= s.k;
        k[(s.b, s.a)] -= s.k;
    }
    k
}

/// Static condensation of the massless joints.
pub(crate) struct Condensation {
    massive: Vec<usize>,
    massless: Vec<usize>,
    /// Condensed stiffness on the massive joints.
    pub(crate) kc: Mat<f64>,
    /// `K_00⁻¹ K_0m`: massless rotations per unit massive rotation (negated).
    recovery: Mat<f64>,
}

impl Condensation {
    pub(crate) fn new(k: &Mat<f64>, massive: &[usize], massless: &[usize]) -> Option<Self> {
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
    pub(crate) fn expand(&self, phi_massive: &Mat<f64>, n: usize) -> Mat<f64> {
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
