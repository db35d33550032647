//! Eigenvalues and eigenvectors of a forest of springs with diagonal mass, on the tree
//! itself.
//!
//! When the springs form a forest (no loop), `K − σM` has the tree's sparsity, and its
//! `LDLᵀ` factorization taken children before parents makes no fill: `O(n)` per shift.
//! By Sylvester's law of inertia its number of negative pivots is the number of
//! eigenvalues below `σ` (massless joints included: their block `K_00` is positive
//! definite, so they add positive pivots only, and the count is that of the condensed
//! problem). The eigenvalues are isolated by bisection on these counts (geometric
//! splits, for the graded spectra of launch vehicles), then each one and its vector
//! come from Rayleigh-quotient iteration `(K − σM) x = M φ`, `σ ← φᵀKφ / φᵀMφ`, kept
//! inside the eigenvalue's bracket (each factorization's count narrows it; a quotient
//! outside it is replaced by a split), with Gram–Schmidt (in the `M` inner product)
//! against the exact rigid-body modes and the vectors of nearby eigenvalues (see
//! [`CLUSTER_WIDTH`]). A bracket that narrows to [`CLUSTER_TOLERANCE`] still holding
//! several eigenvalues is a repeated one: its vectors come from distinct starts, each
//! orthogonalized against those before. Pivots smaller than `ε` times their row's scale
//! are replaced by that, as LAPACK's `dstein` does. Everything is `O(n)` per shift and
//! `O(n²)` in all, where a dense solver spends `O(n³)`. One shift's elimination is a
//! chain of dependent divisions along the tree, so [`LANES`] shifts (bisection of
//! several brackets, the iterations of several eigenvalues) are eliminated together.

use faer::Mat;
use std::ops::Range;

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
/// The absolute part of the window, as a fraction of `λ_max`.
const CLUSTER_FLOOR: f64 = 1e-12;
/// A bracket narrower than this fraction of its upper end is not split further: the
/// eigenvalues in it are taken as one repeated eigenvalue.
const CLUSTER_TOLERANCE: f64 = 1e-14;
/// The relative width to which the largest eigenvalue is bracketed for the scale of the
/// residual tests (see [`largest_eigenvalue_floor`]).
const LARGEST_WIDTH: f64 = 1e-6;
/// Shifts at most per eigenvalue.
const MAX_STEPS: usize = 16;
/// A step whose growth `‖x‖_M / ‖φ‖_M` is at least this over `λ_max` has a residual
/// `‖Au − σu‖ ≤ λ_max / growth` below the bar; one more step follows it.
const CONVERGED_GROWTH: f64 = 1e12;

/// The structure of a forest of springs: its joints in positions that put every child
/// before its parent, each part's positions contiguous.
pub(crate) struct Forest {
    /// The joint at each position.
    joint: Vec<usize>,
    /// Per position: the parent's position and the spring to it; `None` at the root of
    /// a part (the last position of the part).
    parent: Vec<Option<(usize, usize)>>,
    /// The positions of each connected part.
    parts: Vec<Range<usize>>,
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
        let mut parent_joint = vec![None; joints];
        let mut seen = vec![false; joints];
        let mut order = Vec::with_capacity(joints);
        let mut ranges = Vec::new();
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
                        parent_joint[j] = Some((i, s));
                        order.push(j);
                    }
                }
            }
            order[first..].reverse();
            ranges.push(first..order.len());
        }
        if order.len() != joints || ranges.len() != parts {
            return None;
        }
        let mut position = vec![0usize; joints];
        for (p, &j) in order.iter().enumerate() {
            position[j] = p;
        }
        let parent = order
            .iter()
            .map(|&j| parent_joint[j].map(|(i, s)| (position[i], s)))
            .collect();
        Some(Forest {
            joint: order,
            parent,
            parts: ranges,
        })
    }
}

/// The buffers of the tree solve of one forest, all by position.
pub(crate) struct TreeWork {
    /// Stiffness of the spring to the parent (0 at a root), and its square.
    k_up: Vec<f64>,
    k_up_squared: Vec<f64>,
    /// `K_ii`.
    diagonal: Vec<f64>,
    mass: Vec<f64>,
    /// `1/d_i` of `K − σM = L D Lᵀ`.
    pivot_inverse: Vec<f64>,
    /// `L_{parent(i), i}`.
    multiplier: Vec<f64>,
    x: Vec<f64>,
    /// The current vector of an iteration.
    phi: Vec<f64>,
    /// The elastic vectors found so far, one column per mode (rigid columns unused).
    vectors: Mat<f64>,
    /// The bracket of each eigenvalue, and whether it holds that eigenvalue alone.
    brackets: Vec<(f64, f64, bool)>,
    /// The brackets still to split: `(lo, hi, count at lo, count at hi)`.
    stack: Vec<(f64, f64, usize, usize)>,
    /// Per position, one value per lane: the elimination, `1/d`, `L` and the right-hand
    /// sides of [`LANES`] shifts at once.
    lane_x: Vec<[f64; LANES]>,
    lane_pivot_inverse: Vec<[f64; LANES]>,
    lane_multiplier: Vec<[f64; LANES]>,
    /// Per mode: the final shift of a vector whose last step is done but that is not yet
    /// orthogonalized against the modes below it (see [`commit`]).
    pending: Vec<Option<f64>>,
}

impl TreeWork {
    pub(crate) fn new(joints: usize, modes: usize) -> TreeWork {
        TreeWork {
            k_up: vec![0.0; joints],
            k_up_squared: vec![0.0; joints],
            diagonal: vec![0.0; joints],
            mass: vec![0.0; joints],
            pivot_inverse: vec![0.0; joints],
            multiplier: vec![0.0; joints],
            x: vec![0.0; joints],
            phi: vec![0.0; joints],
            vectors: Mat::zeros(joints, modes),
            brackets: Vec::with_capacity(modes),
            stack: Vec::new(),
            lane_x: vec![[0.0; LANES]; joints],
            lane_pivot_inverse: vec![[0.0; LANES]; joints],
            lane_multiplier: vec![[0.0; LANES]; joints],
            pending: vec![None; modes],
        }
    }

    /// The stiffness and mass of one model, by position.
    fn load(&mut self, forest: &Forest, k: &[f64], mass: &[f64]) {
        self.diagonal.fill(0.0);
        for (p, link) in forest.parent.iter().enumerate() {
            self.mass[p] = mass[forest.joint[p]];
            let k_up = link.map_or(0.0, |(_, s)| k[s]);
            self.k_up[p] = k_up;
            self.k_up_squared[p] = k_up * k_up;
            self.diagonal[p] += k_up;
            if let Some((parent, _)) = *link {
                self.diagonal[parent] += k_up;
            }
        }
    }

    /// The pivot `d` of a row of scale `K_ii + |σ| m_i`, kept away from zero.
    fn pivot(d: f64, scale: f64) -> f64 {
        let floor = (f64::EPSILON * scale).max(f64::MIN_POSITIVE);
        if d.abs() >= floor {
            d
        } else if d < 0.0 {
            -floor
        } else {
            floor
        }
    }

    /// The number of eigenvalues below `sigma`: the negative pivots of `K − σM`.
    fn count(&mut self, forest: &Forest, sigma: f64) -> usize {
        let k_up_squared = &self.k_up_squared;
        let (x, diagonal, mass) = (&mut self.x, &self.diagonal, &self.mass);
        Self::eliminate(x, diagonal, mass, forest, sigma, |p, d| k_up_squared[p] / d)
    }

    /// `K − σM = L D Lᵀ`, children first; returns the number of negative pivots.
    fn factor(&mut self, forest: &Forest, sigma: f64) -> usize {
        let (k_up, pivot_inverse, multiplier) =
            (&self.k_up, &mut self.pivot_inverse, &mut self.multiplier);
        let (x, diagonal, mass) = (&mut self.x, &self.diagonal, &self.mass);
        Self::eliminate(x, diagonal, mass, forest, sigma, |p, d| {
            pivot_inverse[p] = 1.0 / d;
            let l = -k_up[p] / d;
            multiplier[p] = l;
            -(k_up[p] * l)
        })
    }

    /// Gaussian elimination of `K − σM` on the tree, children first, into `x`: each
    /// row's pivot `d` goes to `eliminated(p, d)`, whose answer is taken from the parent's
    /// diagonal. Returns the number of negative pivots (eigenvalues below `σ`).
    fn eliminate(
        x: &mut [f64],
        diagonal: &[f64],
        mass: &[f64],
        forest: &Forest,
        sigma: f64,
        mut eliminated: impl FnMut(usize, f64) -> f64,
    ) -> usize {
        for (p, x) in x.iter_mut().enumerate() {
            *x = diagonal[p] - sigma * mass[p];
        }
        let mut negatives = 0;
        for (p, link) in forest.parent.iter().enumerate() {
            let d = Self::pivot(x[p], diagonal[p] + sigma.abs() * mass[p]);
            negatives += usize::from(d < 0.0);
            let fill = eliminated(p, d);
            if let Some((parent, _)) = *link {
                x[parent] -= fill;
            }
        }
        negatives
    }

    /// [`TreeWork::count`] at [`LANES`] shifts at once.
    fn count_lanes(&mut self, forest: &Forest, sigmas: [f64; LANES]) -> [usize; LANES] {
        let k_up_squared = &self.k_up_squared;
        let (x, diagonal, mass) = (&mut self.lane_x, &self.diagonal, &self.mass);
        Self::eliminate_lanes(x, diagonal, mass, forest, sigmas, |p, d| {
            d.map(|d| k_up_squared[p] / d)
        })
    }

    /// [`TreeWork::factor`] at [`LANES`] shifts at once, into the lane buffers.
    fn factor_lanes(&mut self, forest: &Forest, sigmas: [f64; LANES]) -> [usize; LANES] {
        let (k_up, k_up_squared, pivot_inverse, multiplier) = (
            &self.k_up,
            &self.k_up_squared,
            &mut self.lane_pivot_inverse,
            &mut self.lane_multiplier,
        );
        let (x, diagonal, mass) = (&mut self.lane_x, &self.diagonal, &self.mass);
        Self::eliminate_lanes(x, diagonal, mass, forest, sigmas, |p, d| {
            let inverse = d.map(|d| 1.0 / d);
            pivot_inverse[p] = inverse;
            multiplier[p] = inverse.map(|i| -k_up[p] * i);
            inverse.map(|i| k_up_squared[p] * i)
        })
    }

    /// [`TreeWork::eliminate`] at [`LANES`] shifts at once: the same operations per
    /// lane, interleaved so that the lanes' chains of divisions overlap (four counts
    /// cost about 1.5 of one on the 47-joint Ranger tree).
    fn eliminate_lanes(
        x: &mut [[f64; LANES]],
        diagonal: &[f64],
        mass: &[f64],
        forest: &Forest,
        sigmas: [f64; LANES],
        mut eliminated: impl FnMut(usize, [f64; LANES]) -> [f64; LANES],
    ) -> [usize; LANES] {
        for (p, x) in x.iter_mut().enumerate() {
            for l in 0..LANES {
                x[l] = diagonal[p] - sigmas[l] * mass[p];
            }
        }
        let mut negatives = [0; LANES];
        for (p, link) in forest.parent.iter().enumerate() {
            let mut d = [0.0; LANES];
            for l in 0..LANES {
                d[l] = Self::pivot(x[p][l], diagonal[p] + sigmas[l].abs() * mass[p]);
                negatives[l] += usize::from(d[l] < 0.0);
            }
            let fill = eliminated(p, d);
            if let Some((parent, _)) = *link {
                for l in 0..LANES {
                    x[parent][l] -= fill[l];
                }
            }
        }
        negatives
    }

    /// Solves `L D Lᵀ x = M x_l` for the lanes' columns `x_l` of `vectors`, removes
    /// the rigid-body part of each solution, and returns per lane its growth
    /// `‖x‖_M` and the Rayleigh quotient of `x / ‖x‖_M`; a converged lane's column gets
    /// the solution as it is (for [`commit`]), the others' the normalized one. What
    /// [`TreeWork::solve_in_place`], [`TreeWork::remove_rigid`], [`TreeWork::m_dot`] and
    /// [`TreeWork::k_dot`] do for one vector, in fewer passes.
    fn solve_lanes(
        &mut self,
        forest: &Forest,
        vectors: &mut Mat<f64>,
        lanes: &[Lane; LANES],
    ) -> [(f64, f64); LANES] {
        let r = &mut self.lane_x;
        let mass = &self.mass;
        for (l, lane) in lanes.iter().enumerate() {
            let x = column(vectors, lane.mode);
            for p in 0..x.len() {
                r[p][l] = mass[p] * x[p];
            }
        }
        let (multiplier, pivot_inverse) = (&self.lane_multiplier, &self.lane_pivot_inverse);
        for (p, link) in forest.parent.iter().enumerate() {
            if let Some((parent, _)) = *link {
                let (below, above) = r.split_at_mut(parent);
                for l in 0..LANES {
                    above[0][l] -= multiplier[p][l] * below[p][l];
                }
            }
        }
        for (p, link) in forest.parent.iter().enumerate().rev() {
            let above = link.map_or([0.0; LANES], |(parent, _)| r[parent]);
            for l in 0..LANES {
                r[p][l] = r[p][l] * pivot_inverse[p][l] - multiplier[p][l] * above[l];
            }
        }
        let mut growth = [0.0; LANES];
        let mut rho = [0.0; LANES];
        for part in &forest.parts {
            let (mut moment, mut total) = ([0.0; LANES], 0.0);
            for p in part.clone() {
                for l in 0..LANES {
                    moment[l] += mass[p] * r[p][l];
                }
                total += mass[p];
            }
            let mean = moment.map(|m| m / total);
            for p in part.clone() {
                for l in 0..LANES {
                    let x = r[p][l] - mean[l];
                    r[p][l] = x;
                    growth[l] += mass[p] * x * x;
                }
                if let Some((parent, _)) = forest.parent[p] {
                    for l in 0..LANES {
                        rho[l] += self.k_up[p] * (r[p][l] - (r[parent][l] - mean[l])).powi(2);
                    }
                }
            }
        }
        let growth = growth.map(f64::sqrt);
        let scale: [f64; LANES] = std::array::from_fn(|l| {
            if lanes[l].converged {
                1.0
            } else {
                1.0 / growth[l]
            }
        });
        let rho: [f64; LANES] = std::array::from_fn(|l| rho[l] * scale[l] * scale[l]);
        for (l, lane) in lanes.iter().enumerate() {
            if lane.active {
                let x = column(vectors, lane.mode);
                for p in 0..x.len() {
                    x[p] = r[p][l] * scale[l];
                }
            }
        }
        std::array::from_fn(|l| (growth[l], rho[l]))
    }

    /// Solves `L D Lᵀ x = r` in place.
    fn solve_in_place(&self, forest: &Forest, r: &mut [f64]) {
        for (p, link) in forest.parent.iter().enumerate() {
            if let Some((parent, _)) = *link {
                r[parent] -= self.multiplier[p] * r[p];
            }
        }
        for (r, d) in r.iter_mut().zip(&self.pivot_inverse) {
            *r *= d;
        }
        for (p, link) in forest.parent.iter().enumerate().rev() {
            if let Some((parent, _)) = *link {
                r[p] -= self.multiplier[p] * r[parent];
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

    /// `xᵀ K x`: the strain energy of the springs, doubled.
    fn k_dot(&self, forest: &Forest, x: &[f64]) -> f64 {
        forest
            .parent
            .iter()
            .enumerate()
            .filter_map(|(p, link)| {
                link.map(|(parent, _)| self.k_up[p] * (x[p] - x[parent]).powi(2))
            })
            .sum()
    }

    /// Removes from `x` its `M`-projection on the rigid-body modes (the uniform
    /// rotation of each part).
    fn remove_rigid(&self, forest: &Forest, x: &mut [f64]) {
        for part in &forest.parts {
            let (moment, mass) = part.clone().fold((0.0, 0.0), |(s, t), p| {
                (s + self.mass[p] * x[p], t + self.mass[p])
            });
            let mean = moment / mass;
            x[part.clone()].iter_mut().for_each(|x| *x -= mean);
        }
    }

    /// Whether `φ` (mass-normalized, by position) and `λ` leave a residual
    /// `‖M^{-1/2}(Kφ − λMφ)‖` on the joints with inertia of at most `bar · largest`, and
    /// on the massless ones (their static equilibrium) `|(Kφ)_i| ≤ bar · K_ii · max|φ|`.
    fn residual_ok(
        &mut self,
        forest: &Forest,
        phi: &[f64],
        lambda: f64,
        largest: f64,
        bar: f64,
    ) -> bool {
        let y = &mut self.x;
        for (p, y) in y.iter_mut().enumerate() {
            *y = (self.diagonal[p] - lambda * self.mass[p]) * phi[p];
        }
        for (p, link) in forest.parent.iter().enumerate() {
            if let Some((parent, _)) = *link {
                y[p] -= self.k_up[p] * phi[parent];
                y[parent] -= self.k_up[p] * phi[p];
            }
        }
        let peak = phi.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        let (mut massive, mut massless) = (0.0f64, 0.0f64);
        for (p, &r) in y.iter().enumerate() {
            if self.mass[p] > 0.0 {
                massive += r * r / self.mass[p];
            } else {
                massless = massless.max(r.abs() / (self.diagonal[p] * peak));
            }
        }
        massive.sqrt() <= bar * largest && massless <= bar
    }

    /// An upper bound of the eigenvalues: Gershgorin's on the mass-scaled stiffness of
    /// the joints with inertia (condensing the massless ones only lowers it).
    fn upper_bound(&mut self, forest: &Forest) -> f64 {
        let scaled = &mut self.x;
        for (p, s) in scaled.iter_mut().enumerate() {
            *s = if self.mass[p] > 0.0 {
                self.diagonal[p] / self.mass[p]
            } else {
                0.0
            };
        }
        for (p, link) in forest.parent.iter().enumerate() {
            if let Some((parent, _)) = *link {
                if self.mass[p] > 0.0 && self.mass[parent] > 0.0 {
                    let off = self.k_up[p] / (self.mass[p] * self.mass[parent]).sqrt();
                    scaled[p] += off;
                    scaled[parent] += off;
                }
            }
        }
        scaled.iter().fold(0.0, |a: f64, &b| a.max(b)) * (1.0 + 1e-12)
    }
}

/// A point inside `(lo, hi)`: geometric for a wide bracket above zero.
fn split(lo: f64, hi: f64) -> f64 {
    if lo <= 0.0 {
        hi / 16.0
    } else if hi > 4.0 * lo {
        (lo * hi).sqrt()
    } else {
        0.5 * (lo + hi)
    }
}

/// The eigenvalues `values` (ascending; the first `rigid_count` are the rigid-body
/// zeros, left as they are) and the mass-normalized elastic eigenvectors, into columns
/// `rigid_count..` of `shapes` (one row per joint) of the forest with spring stiffnesses
/// `k` and joint masses `mass` (zero for a massless joint). `false` if the counts do not
/// add up, a vector did not converge inside its eigenvalue's bracket, or a residual is
/// above `bar` (see [`residual_ok`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve(
    forest: &Forest,
    k: &[f64],
    mass: &[f64],
    rigid_count: usize,
    values: &mut [f64],
    shapes: &mut Mat<f64>,
    work: &mut TreeWork,
    bar: f64,
) -> bool {
    work.load(forest, k, mass);
    let modes = values.len();
    let upper = work.upper_bound(forest);
    if !(upper.is_finite() && upper > 0.0) || work.count(forest, upper) != modes {
        return false;
    }
    isolate(forest, work, upper, rigid_count, modes);
    let largest = largest_eigenvalue_floor(forest, work, modes).unwrap_or(upper);
    let mut vectors = std::mem::replace(&mut work.vectors, Mat::zeros(0, 0));
    let ok = eigenpairs(
        forest,
        work,
        &mut vectors,
        rigid_count,
        values,
        largest,
        bar,
    );
    if ok {
        for c in rigid_count..modes {
            for (p, &joint) in forest.joint.iter().enumerate() {
                shapes[(joint, c)] = vectors[(p, c)];
            }
        }
    }
    work.vectors = vectors;
    ok
}

/// Eigenvalues solved at once, their factorizations and solves interleaved.
const LANES: usize = 4;

/// The Rayleigh-quotient iteration of one eigenvalue in a lane ([`eigenpairs`]).
#[derive(Clone, Copy)]
struct Lane {
    active: bool,
    mode: usize,
    lo: f64,
    hi: f64,
    sigma: f64,
    converged: bool,
    steps: usize,
}

const IDLE: Lane = Lane {
    active: false,
    mode: 0,
    lo: 0.0,
    hi: 0.0,
    sigma: 0.0,
    converged: false,
    steps: 0,
};

/// Every elastic eigenpair, into `values` and the columns of `vectors`; `false` as
/// [`solve`]. The eigenvalues alone in their brackets are iterated [`LANES`] at a time
/// (one factorization and one solve for all of them: the chains of divisions and
/// substitutions along the tree, which bound the time of one, overlap), each by the
/// steps of [`eigenpair`] (no orthogonalization before its last step), their last
/// vectors orthogonalized against the modes below in ascending order ([`commit`]) once
/// those are final; a bracket holding several (a repeated eigenvalue) is solved by
/// [`eigenpair`] when every mode below it is final.
fn eigenpairs(
    forest: &Forest,
    work: &mut TreeWork,
    vectors: &mut Mat<f64>,
    rigid_count: usize,
    values: &mut [f64],
    largest: f64,
    bar: f64,
) -> bool {
    let modes = values.len();
    work.pending.iter_mut().for_each(|p| *p = None);
    let mut lanes = [IDLE; LANES];
    let (mut next, mut committed) = (rigid_count, rigid_count);
    loop {
        for lane in lanes.iter_mut().filter(|l| !l.active) {
            if next < modes && work.brackets[next - rigid_count].2 {
                *lane = start_lane(work, vectors, next, rigid_count);
                next += 1;
            }
        }
        let Some(first) = lanes.iter().find(|l| l.active).copied() else {
            if next == modes {
                return true;
            }
            // A repeated eigenvalue: every mode below it is final.
            let mut phi = std::mem::take(&mut work.phi);
            let value = eigenpair(
                forest,
                work,
                vectors,
                &mut phi,
                next,
                rigid_count,
                values,
                largest,
            );
            work.phi = phi;
            let Some(value) = value else { return false };
            values[next] = value.max(values[next - 1]);
            if !work.residual_ok(forest, column(vectors, next), values[next], largest, bar) {
                return false;
            }
            next += 1;
            committed = next;
            continue;
        };
        let sigmas = lanes.map(|l| if l.active { l.sigma } else { first.sigma });
        let negatives = work.factor_lanes(forest, sigmas);
        for lane in &mut lanes {
            if !lane.active {
                *lane = first; // the idle lanes repeat an active one, unread
                lane.active = false;
            }
        }
        let solved = work.solve_lanes(forest, vectors, &lanes);
        for ((lane, &negatives), &solved) in lanes.iter_mut().zip(&negatives).zip(&solved) {
            if lane.active && !lane_step(work, lane, negatives, solved, largest) {
                return false;
            }
        }
        while committed < next {
            let Some(sigma) = work.pending[committed] else {
                break;
            };
            if !commit(
                forest,
                work,
                vectors,
                committed,
                rigid_count,
                values,
                sigma,
                largest,
                bar,
            ) {
                return false;
            }
            committed += 1;
        }
    }
}

/// A lane on mode `j`: its bracket, its start vector in column `j`, the first shift.
fn start_lane(work: &TreeWork, vectors: &mut Mat<f64>, j: usize, rigid_count: usize) -> Lane {
    let (lo, hi, _) = work.brackets[j - rigid_count];
    start_vector(j, column(vectors, j));
    Lane {
        active: true,
        mode: j,
        lo,
        hi,
        sigma: split(lo, hi),
        converged: false,
        steps: 0,
    }
}

/// What [`eigenpair`] does after a solve, for a lane: the bracket narrowed by the
/// count, the next shift; its last step leaves the vector to [`commit`] (the lane then
/// idles). `false` if the vector is lost or the steps are spent.
fn lane_step(
    work: &mut TreeWork,
    lane: &mut Lane,
    negatives: usize,
    (growth, rho): (f64, f64),
    largest: f64,
) -> bool {
    let j = lane.mode;
    lane.steps += 1;
    if lane.converged {
        work.pending[j] = Some(lane.sigma);
        lane.active = false;
        return true;
    }
    if !(growth.is_finite() && growth > 0.0) || lane.steps == MAX_STEPS {
        return false;
    }
    let (lo, hi) = (lane.lo, lane.hi);
    lane.converged = growth * largest >= CONVERGED_GROWTH && rho > lo && rho < hi;
    if !lane.converged {
        if negatives <= j {
            lane.lo = lo.max(lane.sigma);
        } else {
            lane.hi = hi.min(lane.sigma);
        }
    }
    lane.sigma = if rho > lane.lo && rho < lane.hi {
        rho
    } else {
        split(lane.lo, lane.hi)
    };
    true
}

/// The last step of mode `j` (shift `sigma`), as [`eigenpair`] ends it: orthogonalized
/// against the modes below it, normalized, its Rayleigh quotient inside its first
/// bracket, its residual under `bar`.
#[allow(clippy::too_many_arguments)]
fn commit(
    forest: &Forest,
    work: &mut TreeWork,
    vectors: &mut Mat<f64>,
    j: usize,
    rigid_count: usize,
    values: &mut [f64],
    sigma: f64,
    largest: f64,
    bar: f64,
) -> bool {
    orthogonalize(work, vectors, j, rigid_count, values, sigma, largest);
    orthogonalize(work, vectors, j, rigid_count, values, sigma, largest);
    let x = column(vectors, j);
    let growth = work.m_dot(x, x).sqrt();
    if !(growth.is_finite() && growth > 0.0) {
        return false;
    }
    x.iter_mut().for_each(|x| *x /= growth);
    let rho = work.k_dot(forest, x);
    let (lo, hi, _) = work.brackets[j - rigid_count];
    let slack = CLUSTER_FLOOR * largest;
    if !(rho >= lo - slack && rho <= hi + slack) {
        return false;
    }
    values[j] = rho.max(values[j - 1]);
    work.residual_ok(forest, column(vectors, j), values[j], largest, bar)
}

/// Brackets of the elastic eigenvalues into `work.brackets` (index `j − rigid_count`),
/// by bisection on the counts of `(0, upper)`.
fn isolate(forest: &Forest, work: &mut TreeWork, upper: f64, rigid_count: usize, modes: usize) {
    work.brackets.clear();
    work.brackets.resize(modes - rigid_count, (0.0, 0.0, false));
    let mut stack = std::mem::take(&mut work.stack);
    stack.push((0.0, upper, rigid_count, modes));
    let mut splitting = [(0.0, 0.0, 0, 0); LANES];
    loop {
        // Up to LANES brackets to split, each as the one-at-a-time bisection splits it.
        let mut taken = 0;
        while taken < LANES {
            let Some((lo, hi, below, up_to)) = stack.pop() else {
                break;
            };
            if up_to == below {
                continue;
            }
            if up_to - below == 1 || hi - lo <= CLUSTER_TOLERANCE * hi {
                let alone = up_to - below == 1;
                work.brackets[below - rigid_count..up_to - rigid_count].fill((lo, hi, alone));
                continue;
            }
            splitting[taken] = (lo, hi, below, up_to);
            taken += 1;
        }
        if taken == 0 {
            break;
        }
        let sigmas: [f64; LANES] = std::array::from_fn(|l| {
            let (lo, hi, _, _) = splitting[l.min(taken - 1)];
            split(lo, hi)
        });
        let counts = work.count_lanes(forest, sigmas);
        for l in 0..taken {
            let (lo, hi, below, up_to) = splitting[l];
            let count = counts[l].clamp(below, up_to);
            stack.push((sigmas[l], hi, count, up_to));
            stack.push((lo, sigmas[l], below, count));
        }
    }
    work.stack = stack;
}

/// A lower bound of the largest eigenvalue `λ_max` within [`LARGEST_WIDTH`] of it, by
/// bisection of the top bracket; `None` without elastic modes.
///
/// `λ_max` is `‖A‖₂` of the mass-scaled stiffness `A` (positive semi-definite), the
/// scale every residual bar and convergence test here is relative to, as LAPACK's
/// residual tests and `benches/peers.py` measure it. Gershgorin's bound, which the
/// bisection starts from, can be well above it (1.4 λ_max on a 1,000-joint tree): a
/// bar relative to it would let residuals through that are above the bar by that
/// factor. A lower bound makes every test at least as strict as stated.
fn largest_eigenvalue_floor(forest: &Forest, work: &mut TreeWork, modes: usize) -> Option<f64> {
    let &(mut lo, mut hi, _) = work.brackets.last()?;
    let wide = |lo: f64, hi: f64| hi - lo > LARGEST_WIDTH * hi;
    // Two halvings per elimination: the split and both splits it may lead to.
    while wide(lo, hi) {
        let sigma = split(lo, hi);
        let (below, above) = (split(lo, sigma), split(sigma, hi));
        let counts = work.count_lanes(
            forest,
            std::array::from_fn(|l| [sigma, below, above][l.min(2)]),
        );
        let second = if counts[0] < modes {
            lo = sigma;
            (above, counts[2])
        } else {
            hi = sigma;
            (below, counts[1])
        };
        if wide(lo, hi) {
            if second.1 < modes {
                lo = second.0;
            } else {
                hi = second.0;
            }
        }
    }
    (lo > 0.0).then_some(lo)
}

/// Eigenvalue `j` and its vector (into column `j` of `vectors`, by position), by
/// Rayleigh-quotient iteration in its bracket; `None` if it did not converge there.
#[allow(clippy::too_many_arguments)]
fn eigenpair(
    forest: &Forest,
    work: &mut TreeWork,
    vectors: &mut Mat<f64>,
    phi: &mut [f64],
    j: usize,
    rigid_count: usize,
    values: &[f64],
    largest: f64,
) -> Option<f64> {
    let (mut lo, mut hi, alone) = work.brackets[j - rigid_count];
    let (lo0, hi0) = (lo, hi);
    start_vector(j, phi);
    let mut sigma = split(lo, hi);
    let mut converged = false;
    for _ in 0..MAX_STEPS {
        let negatives = work.factor(forest, sigma);
        let x = column(vectors, j);
        x.iter_mut()
            .zip(phi.iter())
            .zip(&work.mass)
            .for_each(|((x, p), m)| *x = m * p);
        work.solve_in_place(forest, x);
        work.remove_rigid(forest, x);
        if converged || !alone {
            // Twice: one pass leaves what the solve's growth amplified (Kahan's "twice is enough").
            orthogonalize(work, vectors, j, rigid_count, values, sigma, largest);
            orthogonalize(work, vectors, j, rigid_count, values, sigma, largest);
        }
        let x = column(vectors, j);
        let growth = work.m_dot(x, x).sqrt();
        if !(growth.is_finite() && growth > 0.0) {
            return None;
        }
        x.iter_mut().for_each(|x| *x /= growth);
        phi.copy_from_slice(x);
        let rho = work.k_dot(forest, phi);
        if converged {
            let slack = CLUSTER_FLOOR * largest;
            return (rho >= lo0 - slack && rho <= hi0 + slack).then_some(rho);
        }
        // Converged only to an eigenvalue of the bracket: a neighbour just outside it
        // also makes the growth large.
        converged = growth * largest >= CONVERGED_GROWTH && (!alone || (rho > lo && rho < hi));
        // Near convergence `σ` is within round-off of the eigenvalue and its count
        // may fall either side: the bracket is narrowed by earlier shifts only.
        if alone && !converged {
            if negatives <= j {
                lo = lo.max(sigma);
            } else {
                hi = hi.min(sigma);
            }
        }
        sigma = if rho > lo && rho < hi {
            rho
        } else {
            split(lo, hi)
        };
    }
    None
}

/// Gram–Schmidt (`M` inner product) of column `j` of `vectors` against the columns of
/// the eigenvalues below it within [`window`] of `sigma`.
fn orthogonalize(
    work: &TreeWork,
    vectors: &mut Mat<f64>,
    j: usize,
    rigid_count: usize,
    values: &[f64],
    sigma: f64,
    largest: f64,
) {
    let reach = window(sigma, largest);
    let first = rigid_count + values[rigid_count..j].partition_point(|&v| v < sigma - reach);
    for previous in first..j {
        let (before, x) = columns(vectors, previous, j);
        let dot = work.m_dot(before, x);
        x.iter_mut().zip(before).for_each(|(a, b)| *a -= dot * b);
    }
}

/// The half-width of the window of eigenvalues whose vectors a vector near `lambda` is
/// orthogonalized against (see [`CLUSTER_WIDTH`]).
fn window(lambda: f64, largest: f64) -> f64 {
    let grading = largest / lambda.abs().max(f64::MIN_POSITIVE);
    let width = (CLUSTER_WIDTH * grading.powf(CLUSTER_GRADING)).min(1.0);
    width * lambda.abs() + CLUSTER_FLOOR * largest
}

fn column(vectors: &mut Mat<f64>, c: usize) -> &mut [f64] {
    vectors
        .col_mut(c)
        .try_as_col_major_mut()
        .expect("a column of a Mat")
        .as_slice_mut()
}

/// Column `a` (read) and column `b > a` (written) of `vectors`.
fn columns(vectors: &mut Mat<f64>, a: usize, b: usize) -> (&[f64], &mut [f64]) {
    let (left, right) = vectors.as_mut().split_at_col_mut(b);
    let read = left
        .col(a)
        .try_as_col_major()
        .expect("a column of a Mat")
        .as_slice();
    let write = right
        .col_mut(0)
        .try_as_col_major_mut()
        .expect("a column of a Mat")
        .as_slice_mut();
    (read, write)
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
