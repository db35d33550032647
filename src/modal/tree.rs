//! Eigenvectors of a forest of springs with diagonal mass, by inverse iteration on the
//! tree itself.
//!
//! When the springs form a forest (no loop), `K − λM` has the tree's sparsity, and its
//! `LDLᵀ` factorization taken children before parents makes no fill: `O(n)` per
//! eigenvalue. Given the eigenvalues (from the dense values-only solve), each elastic
//! eigenvector is found by inverse iteration `(K − λM) x = M φ` on every joint, massless
//! ones included (their rows of `M` are zero, so the static condensation is implied and
//! their rotations come out of the same solve), as LAPACK's `dstein` does for a
//! tridiagonal matrix: a zero or tiny pivot replaced by `ε` times its row's scale,
//! a fixed pseudo-random start, a few steps, and Gram–Schmidt (in the `M` inner product)
//! against the exact rigid-body modes and against the vectors of the eigenvalues just
//! below (see [`CLUSTER_WIDTH`]). That is `O(n²)` for all the vectors where a
//! dense solver spends `O(n³)` accumulating and back-transforming them.

use faer::Mat;

/// Each vector is orthogonalized against the vectors of the eigenvalues below it within
/// a relative distance `CLUSTER_WIDTH · (λ_max/λ)^CLUSTER_GRADING` (at most 1) of its
/// own `λ`, plus [`CLUSTER_FLOOR`]. Inverse iteration alone leaves two vectors about
/// `e(λ) / relative gap` from orthogonal, with `e` measured on random trees of 900 to
/// 2,000 joints at 3×10⁻¹⁶ for `λ` near `λ_max`, growing to 2×10⁻¹⁴ at `λ = 10⁻⁶ λ_max`;
/// this window keeps `max |UᵀU − I|` at 2×10⁻¹⁴ there. LAPACK's `dstein` window of
/// `10⁻³·λ_max` would put half the modes of these graded spectra in one cluster.
const CLUSTER_WIDTH: f64 = 0.01;
/// See [`CLUSTER_WIDTH`].
const CLUSTER_GRADING: f64 = 0.35;
/// The absolute part of the window, as a fraction of `λ_max`: eigenvalues nearer than
/// this are not told apart by the dense values-only solve.
const CLUSTER_FLOOR: f64 = 1e-12;
/// Inverse-iteration steps at most per vector.
const MAX_STEPS: usize = 6;
/// A step whose growth `‖x‖_M / ‖φ‖_M` is at least this over `λ_max` has a residual
/// `‖Au − λu‖ ≤ λ_max / growth` below the bar; one more step follows it.
const CONVERGED_GROWTH: f64 = 1e12;

/// The structure of a forest of springs: joints in an order that visits every child
/// before its parent, and each joint's parent and the spring to it.
pub(crate) struct Forest {
    /// Joints, children before parents (each part's breadth-first order, reversed).
    order: Vec<usize>,
    /// Per joint: `(parent joint, spring index)`, `None` at the root of a part.
    parent: Vec<Option<(usize, usize)>>,
}

impl Forest {
    /// The forest of `joints` joints joined by `springs`, `None` when they close a loop.
    pub(crate) fn of(joints: usize, springs: &[(usize, usize)], parts: usize) -> Option<Forest> {
        if springs.len() + parts != joints {
            return None;
        }
        let mut starts = vec![0usize; joints + 1];
        for &(a, b) in springs {
            starts[a + 1] += 1;
            starts[b + 1] += 1;
        }
        for i in 0..joints {
            starts[i + 1] += starts[i];
        }
        let mut fill = starts.clone();
        let mut neighbours = vec![(0usize, 0usize); 2 * springs.len()];
        for (s, &(a, b)) in springs.iter().enumerate() {
            neighbours[fill[a]] = (b, s);
            fill[a] += 1;
            neighbours[fill[b]] = (a, s);
            fill[b] += 1;
        }
        let mut parent = vec![None; joints];
        let mut seen = vec![false; joints];
        let mut order = Vec::with_capacity(joints);
        for root in 0..joints {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            let first = order.len();
            order.push(root);
            let mut next = first;
            while next < order.len() {
                let i = order[next];
                next += 1;
                for &(j, s) in &neighbours[starts[i]..starts[i + 1]] {
                    if !seen[j] {
                        seen[j] = true;
                        parent[j] = Some((i, s));
                        order.push(j);
                    }
                }
            }
            order[first..].reverse();
        }
        (order.len() == joints).then_some(Forest { order, parent })
    }
}

/// The buffers of the inverse iterations of one forest.
pub(crate) struct TreeWork {
    /// `K_ii` per joint.
    stiffness_diagonal: Vec<f64>,
    /// `1/d_i` of `K − λM = L D Lᵀ`, per joint.
    pivot_inverse: Vec<f64>,
    /// `L_{parent(i), i}` per joint.
    multiplier: Vec<f64>,
    x: Vec<f64>,
}

impl TreeWork {
    pub(crate) fn new(joints: usize) -> TreeWork {
        TreeWork {
            stiffness_diagonal: vec![0.0; joints],
            pivot_inverse: vec![0.0; joints],
            multiplier: vec![0.0; joints],
            x: vec![0.0; joints],
        }
    }
}

/// What the inverse iterations need of one model of the forest's structure.
pub(crate) struct TreeProblem<'a> {
    pub forest: &'a Forest,
    /// Spring stiffnesses, in the order of the forest's springs.
    pub k: &'a [f64],
    /// Mass per joint (zero for a massless one).
    pub mass: &'a [f64],
    /// The connected parts (their uniform rotations are the rigid-body modes).
    pub parts: &'a [Vec<usize>],
}

impl TreeProblem<'_> {
    /// `K − λM = L D Lᵀ` into `work`, children first; a pivot smaller than `ε` times its
    /// row's scale `K_ii + |λ| m_i` is replaced by that (with its sign).
    fn factor(&self, lambda: f64, work: &mut TreeWork) {
        let forest = self.forest;
        for &i in &forest.order {
            work.x[i] = work.stiffness_diagonal[i] - lambda * self.mass[i];
        }
        for &i in &forest.order {
            let scale = f64::EPSILON * (work.stiffness_diagonal[i] + lambda.abs() * self.mass[i]);
            let mut d = work.x[i];
            if d.abs() < scale {
                d = if d < 0.0 { -scale } else { scale };
            }
            let d = if d == 0.0 { f64::MIN_POSITIVE } else { d };
            work.pivot_inverse[i] = 1.0 / d;
            if let Some((p, s)) = forest.parent[i] {
                let off = -self.k[s];
                let l = off / d;
                work.multiplier[i] = l;
                work.x[p] -= off * l;
            }
        }
    }

    /// Solves `L D Lᵀ x = r` in place.
    fn solve_in_place(&self, work: &TreeWork, r: &mut [f64]) {
        let forest = self.forest;
        for &i in &forest.order {
            if let Some((p, _)) = forest.parent[i] {
                r[p] -= work.multiplier[i] * r[i];
            }
        }
        for &i in &forest.order {
            r[i] *= work.pivot_inverse[i];
        }
        for &i in forest.order.iter().rev() {
            if let Some((p, _)) = forest.parent[i] {
                r[i] -= work.multiplier[i] * r[p];
            }
        }
    }

    fn m_dot(&self, x: &[f64], y: &[f64]) -> f64 {
        self.mass
            .iter()
            .zip(x)
            .zip(y)
            .map(|((m, a), b)| m * a * b)
            .sum()
    }

    /// Removes from `x` its `M`-projection on the rigid-body modes (the uniform
    /// rotation of each part).
    fn remove_rigid(&self, x: &mut [f64]) {
        for part in self.parts {
            let (moment, mass) = part.iter().fold((0.0, 0.0), |(s, t), &i| {
                (s + self.mass[i] * x[i], t + self.mass[i])
            });
            let mean = moment / mass;
            part.iter().for_each(|&i| x[i] -= mean);
        }
    }
}

/// The mass-normalized elastic eigenvectors of `problem` for `values` (ascending, the
/// first `rigid_count` rigid-body ones skipped), into columns `rigid_count..` of
/// `shapes` (`joints × values.len()`). Returns `false` if a vector did not converge (its
/// growth never reached [`CONVERGED_GROWTH`]`/λ_max`).
pub(crate) fn elastic_vectors(
    problem: &TreeProblem,
    values: &[f64],
    rigid_count: usize,
    shapes: &mut Mat<f64>,
    work: &mut TreeWork,
) -> bool {
    work.stiffness_diagonal.fill(0.0);
    for (j, link) in problem.forest.parent.iter().enumerate() {
        if let Some((p, s)) = *link {
            work.stiffness_diagonal[j] += problem.k[s];
            work.stiffness_diagonal[p] += problem.k[s];
        }
    }
    let largest = values
        .last()
        .map_or(0.0, |v| v.abs())
        .max(f64::MIN_POSITIVE);
    let mut cluster_start = rigid_count;
    for c in rigid_count..values.len() {
        let lambda = values[c];
        let grading = largest / lambda.abs().max(f64::MIN_POSITIVE);
        let width = (CLUSTER_WIDTH * grading.powf(CLUSTER_GRADING)).min(1.0);
        let reach = width * lambda.abs() + CLUSTER_FLOOR * largest;
        while values[cluster_start] < lambda - reach {
            cluster_start += 1;
        }
        problem.factor(lambda, work);
        start_vector(c, column_mut(shapes, c));
        let mut x = std::mem::take(&mut work.x);
        let mut converged_at = None;
        for step in 0..MAX_STEPS {
            let phi = column(shapes, c);
            x.iter_mut()
                .zip(phi)
                .zip(problem.mass)
                .for_each(|((x, p), m)| *x = m * p);
            problem.solve_in_place(work, &mut x);
            problem.remove_rigid(&mut x);
            for previous in cluster_start..c {
                let column = column(shapes, previous);
                let dot = problem.m_dot(column, &x);
                x.iter_mut().zip(column).for_each(|(a, b)| *a -= dot * b);
            }
            let growth = problem.m_dot(&x, &x).sqrt();
            if !(growth.is_finite() && growth > 0.0) {
                break;
            }
            column_mut(shapes, c)
                .iter_mut()
                .zip(&x)
                .for_each(|(p, x)| *p = x / growth);
            if converged_at.is_none() && growth * largest >= CONVERGED_GROWTH {
                converged_at = Some(step);
            }
            if converged_at.is_some_and(|s| step > s) {
                break;
            }
        }
        work.x = x;
        if converged_at.is_none() {
            return false;
        }
    }
    true
}

fn column(shapes: &Mat<f64>, c: usize) -> &[f64] {
    shapes
        .col(c)
        .try_as_col_major()
        .expect("a column of a Mat")
        .as_slice()
}

fn column_mut(shapes: &mut Mat<f64>, c: usize) -> &mut [f64] {
    shapes
        .col_mut(c)
        .try_as_col_major_mut()
        .expect("a column of a Mat")
        .as_slice_mut()
}

/// A fixed pseudo-random start in [−½, ½) per component (xorshift, seeded by the mode).
fn start_vector(mode: usize, phi: &mut [f64]) {
    let mut state =
        0x9E37_79B9_7F4A_7C15u64 ^ (mode as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
    for p in phi {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        *p = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    }
}
