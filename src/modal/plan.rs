//! A modal solve planned once for a structure and run for many stiffness and inertia
//! values (model updating, Monte Carlo), without allocating per solve.

use super::tree::{self, Forest, TreeWork};
use super::{
    apply_sign_rule, symmetric_eigen_into, EigenWork, ModalError, Modes, REFINED_RESIDUAL,
};
use crate::model::Model;
use faer::Mat;
use std::f64::consts::PI;

/// Joints with inertia from which [`ModalPlan::new`] solves a tree of springs on the
/// tree (`tree.rs`); smaller models take the dense eigen-solution with vectors. The tree
/// solve is the faster from about 45 joints on, but the shipped vehicles (47 and 66
/// joints) keep the dense solve and so their results to the last bit (the shipped
/// records regenerate byte for byte). Measured by `cargo bench --bench modes --
/// crossover` (CPU time, one core, load 9), tree against dense per plan solve: Ranger
/// 47 joints 113 against 151 µs, Surveyor 66 214 against 327 µs; random trees 30: 52
/// against 65 µs, 40: 125 against 105 µs, 60: 178 against 234 µs, 70: 294 against
/// 480 µs, 100: 447 against 770 µs, 150: 1.12 against 2.32 ms.
pub const TREE_FROM_JOINTS: usize = 70;

/// The dense modal solve of every model that shares one structure: the joints (which
/// of them are massless), the springs (which joints they join) and so the connected
/// parts. Build it once from a [`Model`], then [`ModalPlan::solve`] it for new spring
/// stiffnesses and joint inertias; every buffer (the mass-scaled stiffness, the
/// eigen-solver's workspace, the [`Modes`] returned) is reused, so a solve allocates
/// nothing when the model has no massless joint (their static condensation allocates).
///
/// ```
/// # use beco::model::{LoadOptions, Model};
/// # use beco::modal::ModalPlan;
/// # let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/specs/ranger_final.toml"), LoadOptions::default()).unwrap();
/// let mut plan = ModalPlan::new(&model)?;
/// let mut k: Vec<f64> = model.springs().iter().map(|s| s.k).collect();
/// let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
/// k[3] *= 1.05; // a stiffer fourth spring
/// let modes = plan.solve(&k, &mass)?;
/// assert_eq!(modes.rigid_count, 1);
/// # Ok::<(), beco::modal::ModalError>(())
/// ```
pub struct ModalPlan {
    origin: String,
    springs: Vec<(usize, usize)>,
    /// Joints with inertia, in model order, and each joint's row among them.
    massive: Vec<usize>,
    row: Vec<Option<usize>>,
    massless: Vec<usize>,
    parts: Vec<Vec<usize>>,
    sqrt_mass: Vec<f64>,
    standard: Mat<f64>,
    work: EigenWork,
    modes: Modes,
    /// The springs' forest, when they form no loop (and the model is large enough):
    /// the eigenvalues and vectors then come from the tree itself (`tree.rs`).
    forest: Option<Forest>,
    tree_work: TreeWork,
    /// The stiffness per spring and the mass per joint of the last solve.
    k: Vec<f64>,
    mass: Vec<f64>,
}

impl ModalPlan {
    /// The plan of `model`'s structure. Refused for a model with components in modal
    /// form (non-diagonal mass: use [`super::solve`]) and beyond the dense size limit.
    pub fn new(model: &Model) -> Result<ModalPlan, ModalError> {
        ModalPlan::with_tree_from(model, TREE_FROM_JOINTS)
    }

    /// [`ModalPlan::new`] with the tree solve taken from `joints` joints with inertia on
    /// (when the springs form no loop) instead of [`TREE_FROM_JOINTS`]: 0 for the tree
    /// solve at every size, `usize::MAX` for the dense solve always.
    pub fn with_tree_from(model: &Model, joints: usize) -> Result<ModalPlan, ModalError> {
        if !model.attached().is_empty() {
            return Err(ModalError::Unsupported {
                model: model.origin().to_string(),
                problem: "a modal plan takes joints and springs only; this model has components in modal form".into(),
            });
        }
        let n = model.len();
        super::check_dense_size(n, model.origin())?;
        let massive: Vec<usize> = (0..n)
            .filter(|&i| model.joints()[i].mass_inertia > 0.0)
            .collect();
        let massless: Vec<usize> = (0..n)
            .filter(|&i| model.joints()[i].mass_inertia <= 0.0)
            .collect();
        let mut row = vec![None; n];
        for (r, &i) in massive.iter().enumerate() {
            row[i] = Some(r);
        }
        let nm = massive.len();
        let parts = model.components();
        let dof_names = model
            .joints()
            .iter()
            .map(|j| format!("joint {}", j.id))
            .collect();
        let eigen = super::Eigen {
            omega2: vec![0.0; nm],
            shapes: Mat::zeros(n, nm),
            generalized_mass: vec![0.0; nm],
            rigid_count: parts.len(),
        };
        let springs: Vec<(usize, usize)> = model.springs().iter().map(|s| (s.a, s.b)).collect();
        let parts_count = parts.len();
        Ok(ModalPlan {
            origin: model.origin().to_string(),
            massive,
            row,
            massless,
            parts,
            sqrt_mass: vec![0.0; nm],
            standard: Mat::zeros(nm, nm),
            work: EigenWork::new(nm),
            modes: Modes::new(model, eigen, dof_names),
            forest: (nm >= joints)
                .then(|| Forest::of(n, &springs, parts_count))
                .flatten(),
            tree_work: TreeWork::new(n, nm),
            k: vec![0.0; springs.len()],
            mass: vec![0.0; n],
            springs,
        })
    }

    /// Number of springs (the length of the stiffness slice [`ModalPlan::solve`] takes).
    pub fn spring_count(&self) -> usize {
        self.springs.len()
    }

    /// Number of joints (the length of the mass slice).
    pub fn joint_count(&self) -> usize {
        self.row.len()
    }

    /// The modes of `model`, which must have this plan's structure.
    pub fn solve_model(&mut self, model: &Model) -> Result<&Modes, ModalError> {
        let same = model.len() == self.joint_count()
            && model.attached().is_empty()
            && model
                .springs()
                .iter()
                .zip(&self.springs)
                .all(|(s, &(a, b))| (s.a, s.b) == (a, b))
            && model.springs().len() == self.springs.len();
        if !same {
            return Err(ModalError::PlanMismatch {
                model: model.origin().to_string(),
                problem: "its joints or springs differ from the plan's".into(),
            });
        }
        self.fill(
            model.springs().iter().map(|s| s.k),
            model.joints().iter().map(|j| j.mass_inertia),
        )?;
        self.finish()
    }

    /// The modes for spring stiffnesses `k` (one per spring, in the model's order, as
    /// `Spring::k`) and joint mass inertias `mass_inertia` (one per joint, as
    /// `Joint::mass_inertia`, zero exactly where the plan's model had zero), both in the
    /// model's consistent unit system.
    pub fn solve(&mut self, k: &[f64], mass_inertia: &[f64]) -> Result<&Modes, ModalError> {
        if k.len() != self.springs.len() || mass_inertia.len() != self.joint_count() {
            return Err(ModalError::PlanMismatch {
                model: self.origin.clone(),
                problem: format!(
                    "{} stiffnesses and {} inertias given for {} springs and {} joints",
                    k.len(),
                    mass_inertia.len(),
                    self.springs.len(),
                    self.joint_count()
                ),
            });
        }
        self.fill(k.iter().copied(), mass_inertia.iter().copied())?;
        self.finish()
    }

    /// Checks the values and keeps them (the mass-scaled stiffness is assembled by
    /// [`ModalPlan::assemble`] when the dense solve needs it).
    fn fill(
        &mut self,
        k: impl Iterator<Item = f64>,
        mass: impl Iterator<Item = f64>,
    ) -> Result<(), ModalError> {
        for (i, m) in mass.enumerate() {
            self.mass[i] = m;
            let ok = match self.row[i] {
                Some(r) => {
                    self.sqrt_mass[r] = m.sqrt();
                    m.is_finite() && m > 0.0
                }
                None => m == 0.0,
            };
            if !ok {
                return Err(ModalError::PlanMismatch {
                    model: self.origin.clone(),
                    problem: format!(
                        "joint {} has mass inertia {m}: it must be positive and finite where the plan's model had inertia, and zero where it had none",
                        self.modes.joint_ids[i]
                    ),
                });
            }
        }
        for (s, k) in k.enumerate() {
            self.k[s] = k;
            if !(k.is_finite() && k > 0.0) {
                return Err(ModalError::PlanMismatch {
                    model: self.origin.clone(),
                    problem: format!("a spring stiffness of {k}: it must be positive and finite"),
                });
            }
        }
        Ok(())
    }

    /// The mass-scaled stiffness of the kept values into `standard` (the massive
    /// part, when there are massless joints, by static condensation).
    fn assemble(&mut self) -> Result<(), ModalError> {
        self.standard.fill(0.0);
        let mut full = if self.massless.is_empty() {
            None
        } else {
            Some(Mat::<f64>::zeros(self.joint_count(), self.joint_count()))
        };
        for (&(a, b), &k) in self.springs.iter().zip(&self.k) {
            match (&mut full, self.row[a], self.row[b]) {
                (None, Some(ra), Some(rb)) => {
                    self.standard[(ra, ra)] += k;
                    self.standard[(rb, rb)] += k;
                    self.standard[(ra, rb)] -= k;
                    self.standard[(rb, ra)] -= k;
                }
                (Some(full), _, _) => {
                    full[(a, a)] += k;
                    full[(b, b)] += k;
                    full[(a, b)] -= k;
                    full[(b, a)] -= k;
                }
                _ => unreachable!("a massless joint makes the full stiffness"),
            }
        }
        if let Some(full) = full {
            let condensed = super::Condensation::new(&full, &self.massive, &self.massless)
                .ok_or_else(|| ModalError::Condensation {
                    model: self.origin.clone(),
                })?;
            let nm = self.massive.len();
            for i in 0..nm {
                for j in 0..nm {
                    self.standard[(i, j)] =
                        condensed.kc[(i, j)] / (self.sqrt_mass[i] * self.sqrt_mass[j]);
                }
            }
            self.work.recovery = Some(condensed);
        } else {
            // Scaled once assembled, as `K_ij / (√m_i √m_j)`: the same rounding as the
            // general path, so that both give the same bits.
            let nm = self.massive.len();
            for j in 0..nm {
                for i in 0..nm {
                    let kij = self.standard[(i, j)];
                    if kij != 0.0 {
                        self.standard[(i, j)] = kij / (self.sqrt_mass[i] * self.sqrt_mass[j]);
                    }
                }
            }
            self.work.recovery = None;
        }
        Ok(())
    }

    /// Eigen-solution (on the forest, else dense), exact rigid-body vectors, shapes,
    /// sign rule, generalized masses.
    fn finish(&mut self) -> Result<&Modes, ModalError> {
        if !self.solve_on_tree()? {
            self.solve_dense()?;
        }
        let rigid_count = self.parts.len();
        let modes = &mut self.modes;
        for (r, &value) in self.work.values.iter().enumerate() {
            let w = if r < rigid_count { 0.0 } else { value };
            modes.omega2[r] = w;
            modes.frequency_hz[r] = w.max(0.0).sqrt() / (2.0 * PI);
        }
        modes.rigid_count = rigid_count;
        let shapes = &mut modes.shapes;
        apply_sign_rule(shapes, self.row.len());
        for c in 0..self.massive.len() {
            modes.generalized_mass[c] = self
                .massive
                .iter()
                .enumerate()
                .map(|(r, &i)| (shapes[(i, c)] * self.sqrt_mass[r]).powi(2))
                .sum();
        }
        Ok(&self.modes)
    }

    /// The eigenvalues and the elastic vectors on the springs' forest (`tree.rs`), and
    /// the exact rigid-body vectors, into the shapes. `Ok(false)` when the springs close
    /// a loop (or the model is small), or the tree solve failed its checks (a count, a
    /// vector not converged, a residual `‖Au − λu‖ / ‖A‖₂` above [`REFINED_RESIDUAL`]:
    /// `A` the mass-scaled stiffness, `u = √m φ` on the joints with inertia).
    fn solve_on_tree(&mut self) -> Result<bool, ModalError> {
        let Some(forest) = &self.forest else {
            return Ok(false);
        };
        let rigid_count = self.parts.len();
        let values = &mut self.work.values;
        values[..rigid_count].fill(0.0);
        let shapes = &mut self.modes.shapes;
        let solved = tree::solve(
            forest,
            &self.k,
            &self.mass,
            rigid_count,
            values,
            shapes,
            &mut self.tree_work,
            REFINED_RESIDUAL,
        );
        if !solved {
            return Ok(false);
        }
        super::check_rigid_count(values, rigid_count, &self.origin)?;
        for (p, part) in self.parts.iter().enumerate() {
            let total: f64 = part.iter().map(|&i| self.mass[i]).sum();
            shapes.col_mut(p).fill(0.0);
            part.iter()
                .for_each(|&i| shapes[(i, p)] = 1.0 / total.sqrt());
        }
        Ok(true)
    }

    /// The dense eigen-solution with vectors, its rigid-body vectors replaced by the
    /// exact ones, into the shapes (the massless joints by the static recovery).
    fn solve_dense(&mut self) -> Result<(), ModalError> {
        self.assemble()?;
        let origin = &self.origin;
        let nm = self.massive.len();
        symmetric_eigen_into(&self.standard, &mut self.work).ok_or_else(|| {
            ModalError::NoConvergence {
                model: origin.clone(),
            }
        })?;
        let rigid_count = self.parts.len();
        let values = &self.work.values;
        super::check_rigid_count(values, rigid_count, origin)?;
        // Exact rigid-body vectors, in standard coordinates: √m on the part, normalized;
        // first how far the computed ones are from their span, then put in their place.
        let vectors = &mut self.work.vectors;
        let exact = &mut self.work.exact;
        let mut subspace_error: f64 = 0.0;
        for replace in [false, true] {
            for (p, part) in self.parts.iter().enumerate() {
                exact.clear();
                exact.resize(nm, 0.0);
                for &i in part {
                    if let Some(r) = self.row[i] {
                        exact[r] = self.sqrt_mass[r];
                    }
                }
                let norm = faer::ColRef::from_slice(exact).norm_l2();
                exact.iter_mut().for_each(|x| *x /= norm);
                if replace {
                    for (r, &x) in exact.iter().enumerate() {
                        vectors[(r, p)] = x;
                    }
                } else {
                    let captured: f64 = (0..rigid_count)
                        .map(|q| {
                            (0..nm)
                                .map(|r| exact[r] * vectors[(r, q)])
                                .sum::<f64>()
                                .powi(2)
                        })
                        .sum();
                    subspace_error = subspace_error.max(1.0 - captured.sqrt());
                }
            }
            if !replace && subspace_error > 1e-6 {
                break;
            }
        }
        if subspace_error > 1e-6 {
            return Err(ModalError::RigidShape {
                model: origin.clone(),
                error: subspace_error,
            });
        }
        // φ = u / √m on the massive joints; the massless by the static recovery.
        let shapes = &mut self.modes.shapes;
        for (r, &i) in self.massive.iter().enumerate() {
            let s = self.sqrt_mass[r];
            for c in 0..nm {
                shapes[(i, c)] = vectors[(r, c)] / s;
            }
        }
        if let Some(condensed) = &self.work.recovery {
            let phi_massive = Mat::from_fn(nm, nm, |r, c| vectors[(r, c)] / self.sqrt_mass[r]);
            let full = condensed.expand(&phi_massive, self.row.len());
            for &i in &self.massless {
                for c in 0..nm {
                    shapes[(i, c)] = full[(i, c)];
                }
            }
        }
        Ok(())
    }
}
