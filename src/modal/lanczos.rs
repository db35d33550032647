//! The lowest modes of a large model by shift-invert Lanczos on its sparse stiffness.
//!
//! The pencil `K φ = ω² M φ` (`M = diag(I/g)`, joints of zero inertia included: they
//! are condensed implicitly, since every Lanczos vector is in the range of `B⁻¹M`) is
//! transformed with `B = K − σM`, `σ < 0`: `B` is positive definite even though `K` is
//! singular (the rigid-body modes), and is factored once by faer's sparse Cholesky (a
//! tree's stiffness factors without fill). Lanczos runs on `B⁻¹M` in the `M` inner
//! product, with full reorthogonalization, on the `M`-orthogonal complement of the
//! exact rigid-body vectors (known from connectivity), so that the largest
//! `θ = 1/(ω² − σ)` are the lowest elastic modes. Converged when every wanted Ritz
//! pair's residual bound `|β s|` is below [`RITZ_TOLERANCE`] of its `θ`.

use super::{apply_sign_rule, ModalError, Modes};
use crate::model::Model;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use rand::{Rng, SeedableRng};

/// Relative residual bound `|β s| / θ` at which a Ritz pair counts as converged (the
/// Ritz value's error is about its square).
const RITZ_TOLERANCE: f64 = 1e-11;
/// Memory the Lanczos basis may take, bytes.
const BASIS_BYTES: usize = 1 << 29;
/// The shift, relative to the mean `K_ii / M_ii`, is `−SHIFT_FRACTION / n²`: well below
/// the lowest elastic ω² of a chain of `n` joints (about `π²/n²` of it), so that the
/// wanted `θ` are well separated, yet `B` stays numerically definite.
const SHIFT_FRACTION: f64 = 1e-3;

/// The lowest `count` elastic modes of `model` (and its rigid-body modes), with the
/// conventions of [`Modes`]. A model with components in modal form is not supported
/// (its mass is not diagonal): use the dense solve.
pub fn solve_lowest(model: &Model, count: usize) -> Result<Modes, ModalError> {
    if !model.attached().is_empty() {
        return Err(ModalError::Unsupported {
            model: model.origin().to_string(),
            problem: "the sparse solver takes joints and springs only; this model has components in modal form (use the dense method)".into(),
        });
    }
    let n = model.len();
    let mass: Vec<f64> = model.joints().iter().map(|j| j.mass_inertia).collect();
    let parts = model.components();
    let massive = mass.iter().filter(|&&m| m > 0.0).count();
    let elastic_available = massive.saturating_sub(parts.len());
    let count = count.min(elastic_available);
    let rigid = rigid_vectors(n, &parts, &mass, model.origin())?;
    let (diagonal, off_diagonal) = stiffness(model);

    let mean_ratio = {
        let (k, m) = diagonal
            .iter()
            .zip(&mass)
            .fold((0.0, 0.0), |(k, m), (ki, mi)| (k + ki, m + mi));
        k / m
    };
    let mut shift = -SHIFT_FRACTION * mean_ratio / (n as f64 * n as f64).max(1.0);
    let factor = loop {
        match factorize(n, &diagonal, &off_diagonal, &mass, shift) {
            Some(factor) => break factor,
            None if shift.abs() < mean_ratio => shift *= 100.0,
            None => {
                return Err(ModalError::NoConvergence {
                    model: model.origin().to_string(),
                })
            }
        }
    };
    let (theta, vectors) = if count == 0 {
        (Vec::new(), Mat::zeros(n, 0))
    } else {
        lanczos(
            &factor,
            &mass,
            &rigid,
            count,
            elastic_available,
            model.origin(),
        )?
    };

    let rigid_count = rigid.ncols();
    let mut shapes = Mat::<f64>::zeros(n, rigid_count + count);
    shapes
        .as_mut()
        .subcols_mut(0, rigid_count)
        .copy_from(&rigid);
    shapes
        .as_mut()
        .subcols_mut(rigid_count, count)
        .copy_from(&vectors);
    let mut omega2 = vec![0.0; rigid_count];
    omega2.extend(theta.iter().map(|t| shift + 1.0 / t));
    apply_sign_rule(&mut shapes, n);
    let generalized_mass = (0..shapes.ncols())
        .map(|r| (0..n).map(|i| shapes[(i, r)].powi(2) * mass[i]).sum())
        .collect();
    let eigen = super::Eigen {
        omega2,
        shapes,
        generalized_mass,
        rigid_count,
    };
    let dof_names = model
        .joints()
        .iter()
        .map(|j| format!("joint {}", j.id))
        .collect();
    Ok(Modes::new(model, eigen, dof_names))
}

/// The uniform rotation of each connected part, `M`-normalized.
fn rigid_vectors(
    n: usize,
    parts: &[Vec<usize>],
    mass: &[f64],
    origin: &str,
) -> Result<Mat<f64>, ModalError> {
    let mut rigid = Mat::<f64>::zeros(n, parts.len());
    for (p, part) in parts.iter().enumerate() {
        let total: f64 = part.iter().map(|&i| mass[i]).sum();
        if total.is_nan() || total <= 0.0 {
            return Err(ModalError::MassNotPositive {
                model: origin.to_string(),
            });
        }
        for &i in part {
            rigid[(i, p)] = 1.0 / total.sqrt();
        }
    }
    Ok(rigid)
}

/// The stiffness as its diagonal and its off-diagonal entries `(row > column, value)`,
/// parallel springs summed.
fn stiffness(model: &Model) -> (Vec<f64>, Vec<(usize, usize, f64)>) {
    let mut diagonal = vec![0.0; model.len()];
    let mut off: Vec<(usize, usize, f64)> = model
        .springs()
        .iter()
        .map(|s| {
            diagonal[s.a] += s.k;
            diagonal[s.b] += s.k;
            (s.a.max(s.b), s.a.min(s.b), -s.k)
        })
        .collect();
    off.sort_unstable_by_key(|&(i, j, _)| (j, i));
    off.dedup_by(|next, kept| {
        let same = (next.0, next.1) == (kept.0, kept.1);
        if same {
            kept.2 += next.2;
        }
        same
    });
    (diagonal, off)
}

/// The sparse Cholesky factor of `K − σM` (lower triangle), `None` if it is not
/// numerically positive definite.
fn factorize(
    n: usize,
    diagonal: &[f64],
    off_diagonal: &[(usize, usize, f64)],
    mass: &[f64],
    shift: f64,
) -> Option<faer::sparse::linalg::solvers::Llt<usize, f64>> {
    let mut triplets: Vec<Triplet<usize, usize, f64>> = (0..n)
        .map(|i| Triplet::new(i, i, diagonal[i] - shift * mass[i]))
        .collect();
    triplets.extend(off_diagonal.iter().map(|&(i, j, v)| Triplet::new(i, j, v)));
    let b = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets).ok()?;
    b.sp_cholesky(Side::Lower).ok()
}

/// `x ← x − V Vᵀ M x` for the `M`-orthonormal columns of `basis` (column-major, `n`
/// rows), by classical Gram–Schmidt as two matrix–vector products, repeated once when
/// the first pass cancelled much of `x` (the DGKS criterion).
fn project_out(x: &mut [f64], basis: &[f64], mass: &[f64], mx: &mut [f64]) {
    let n = x.len();
    if basis.is_empty() {
        return;
    }
    let v = faer::MatRef::from_column_major_slice(basis, n, basis.len() / n);
    for _ in 0..2 {
        let before = m_norm(x, mass);
        mx.iter_mut()
            .zip(x.iter().zip(mass))
            .for_each(|(y, (xi, mi))| *y = xi * mi);
        let h = v.transpose() * faer::ColRef::from_slice(mx);
        let vh = v * &h;
        x.iter_mut().zip(vh.iter()).for_each(|(xi, p)| *xi -= p);
        if m_norm(x, mass) > std::f64::consts::FRAC_1_SQRT_2 * before {
            break;
        }
    }
}

fn m_norm(x: &[f64], mass: &[f64]) -> f64 {
    x.iter()
        .zip(mass)
        .map(|(v, m)| v * v * m)
        .sum::<f64>()
        .sqrt()
}

/// Lanczos on `B⁻¹M` in the `M` inner product, the rigid-body vectors deflated: the
/// largest `count` Ritz values `θ` (descending) and their `M`-normalized Ritz vectors.
fn lanczos(
    factor: &faer::sparse::linalg::solvers::Llt<usize, f64>,
    mass: &[f64],
    rigid: &Mat<f64>,
    count: usize,
    available: usize,
    origin: &str,
) -> Result<(Vec<f64>, Mat<f64>), ModalError> {
    use faer::linalg::solvers::Solve as _;
    let n = mass.len();
    let cap = (BASIS_BYTES / (8 * n).max(1)).max(2 * count + 8);
    let max_basis = available.min(cap);
    // The rigid-body vectors first, then the Lanczos vectors: one column-major matrix.
    let rigid_count = rigid.ncols();
    let mut basis: Vec<f64> =
        Vec::with_capacity(n * (rigid_count + (max_basis + 1).min(available + 1)).min(1 << 26));
    for p in 0..rigid_count {
        basis.extend(rigid.col(p).iter());
    }
    let (mut alpha, mut beta) = (Vec::<f64>::new(), Vec::<f64>::new());
    let mut mx = vec![0.0; n];

    // A seeded random start: no mode is missed by symmetry.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let mut v: Vec<f64> = (0..n).map(|_| rng.random::<f64>() - 0.5).collect();
    let mut w = vec![0.0; n];
    project_out(&mut v, &basis, mass, &mut mx);
    let norm = m_norm(&v, mass);
    v.iter_mut().for_each(|x| *x /= norm);
    basis.extend_from_slice(&v);

    let mut column = faer::Mat::<f64>::zeros(n, 1);
    loop {
        let j = alpha.len();
        let offset = (rigid_count + j) * n;
        let vj = &basis[offset..offset + n];
        for i in 0..n {
            column[(i, 0)] = mass[i] * vj[i];
        }
        factor.solve_in_place(column.as_mut());
        w.iter_mut()
            .enumerate()
            .for_each(|(i, x)| *x = column[(i, 0)]);
        let a: f64 = (0..n).map(|i| vj[i] * mass[i] * w[i]).sum();
        alpha.push(a);
        // Full reorthogonalization against the rigid vectors and the basis (which
        // removes α v_j and β v_{j−1} as well).
        project_out(&mut w, &basis, mass, &mut mx);
        let b = m_norm(&w, mass);
        let steps = j + 1;
        let check = steps >= count && (steps % 5 == 0 || steps == max_basis || b == 0.0);
        if check {
            let (theta, s) = tridiagonal_eigen(&alpha, &beta);
            // Largest θ first.
            let converged = (0..count).all(|r| {
                let k = steps - 1 - r;
                (b * s[(steps - 1, k)]).abs() <= RITZ_TOLERANCE * theta[k].abs()
            });
            if converged || steps == max_basis || b <= RITZ_TOLERANCE * theta[steps - 1].abs() {
                if !converged && steps == max_basis && steps < available {
                    return Err(ModalError::LanczosNoConvergence {
                        model: origin.to_string(),
                        count,
                        basis: steps,
                    });
                }
                let mut vectors = Mat::<f64>::zeros(n, count);
                let mut values = Vec::with_capacity(count);
                for r in 0..count {
                    let k = steps - 1 - r;
                    values.push(theta[k]);
                    let lanczos = faer::MatRef::from_column_major_slice(
                        &basis[rigid_count * n..(rigid_count + steps) * n],
                        n,
                        steps,
                    );
                    let mut x: Vec<f64> = (lanczos * s.col(k)).iter().copied().collect();
                    project_out(&mut x, &basis[..rigid_count * n], mass, &mut mx);
                    let norm = m_norm(&x, mass);
                    for i in 0..n {
                        vectors[(i, r)] = x[i] / norm;
                    }
                }
                return Ok((values, vectors));
            }
        }
        beta.push(b);
        w.iter_mut().for_each(|x| *x /= b);
        basis.extend_from_slice(&w);
    }
}

/// Eigenvalues (ascending) and eigenvectors of the symmetric tridiagonal matrix with
/// diagonal `alpha` and off-diagonal `beta`.
fn tridiagonal_eigen(alpha: &[f64], beta: &[f64]) -> (Vec<f64>, Mat<f64>) {
    let m = alpha.len();
    let t = Mat::from_fn(m, m, |i, j| {
        if i == j {
            alpha[i]
        } else if i == j + 1 {
            beta[j]
        } else if j == i + 1 {
            beta[i]
        } else {
            0.0
        }
    });
    match super::symmetric_eigen(&t) {
        Some(pair) => pair,
        None => (vec![0.0; m], Mat::zeros(m, m)),
    }
}
