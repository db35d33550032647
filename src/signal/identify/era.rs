//! The Eigensystem Realization Algorithm (Juang & Pappa, 1985) on a free decay, at
//! every model order from one decomposition.
//!
//! The block Hankel matrix of the `q` outputs, `H[(i,a), j] = y_a[i + j]` (`r` block
//! rows, all samples as columns), is never formed: its Gram matrix `H Hᵀ` (`qr × qr`)
//! is summed directly for its first block row and along its diagonals by the
//! recurrence `G[i+1, k+1] = G[i, k] − y[i]y[k] + y[i+c]y[k+c]`, so the cost is
//! `O(q² r N)` for a record of `N` samples, whatever its length. The eigenvectors of the
//! Gram matrix are the left singular vectors `U` of `H`. At order `n` the observability
//! matrix is `U_n` (up to a similarity), the state matrix its shift-invariance
//! `A = U_up⁺ U_down` in least squares, the poles its eigenvalues, and the amplitudes
//! of each pole at each output `(C Ψ)_{a,i} (Ψ⁻¹ U_nᵀ h_0)_i`, with `C` the first block
//! row of `U_n`, `Ψ` the eigenvectors and `h_0` the Hankel matrix's first column. The
//! eigenvalues of every order are computed, the amplitudes only of the poles the
//! stabilization check compares ([`Spectrum::amplitudes`], `hessenberg.rs`).

use super::super::SignalError;
use super::hessenberg::Hessenberg;
use faer::prelude::*;
use faer::{c64, Mat, Side};

/// The left singular vectors and singular values of the block Hankel matrix.
pub(crate) struct Realization {
    outputs: usize,
    u: Mat<f64>,
    /// First block column of the Hankel matrix, `y[0..r]` interleaved by output.
    first_column: Vec<f64>,
    /// Singular values of `H`, descending.
    pub singular_values: Vec<f64>,
}

impl Realization {
    /// The realization of `outputs` (equal lengths) with `rows` block rows.
    pub fn new(outputs: &[Vec<f64>], rows: usize) -> Result<Realization, SignalError> {
        let q = outputs.len();
        let len = outputs[0].len();
        let columns = len + 1 - rows;
        let dim = q * rows;
        let mut gram = Mat::<f64>::zeros(dim, dim);
        // First block row, directly.
        for a in 0..q {
            for k in 0..rows {
                for b in 0..q {
                    let (ya, yb) = (&outputs[a][..columns], &outputs[b][k..k + columns]);
                    gram[(a, k * q + b)] = ya.iter().zip(yb).map(|(u, v)| u * v).sum();
                }
            }
        }
        // Along the diagonals, upper triangle.
        for i in 0..rows - 1 {
            for k in i..rows - 1 {
                for a in 0..q {
                    for b in 0..q {
                        if k == i && b < a {
                            continue;
                        }
                        let (ya, yb) = (&outputs[a], &outputs[b]);
                        let previous = gram[(i * q + a, k * q + b)];
                        gram[((i + 1) * q + a, (k + 1) * q + b)] =
                            previous - ya[i] * yb[k] + ya[i + columns] * yb[k + columns];
                    }
                }
            }
        }
        for r in 0..dim {
            for c in 0..r {
                gram[(r, c)] = gram[(c, r)];
            }
        }
        let eigen = gram
            .self_adjoint_eigen(Side::Upper)
            .map_err(|_| SignalError::Lengths("the Hankel eigen-solve did not converge".into()))?;
        // Ascending eigenvalues: reverse to descending singular values.
        let s = eigen.S().column_vector();
        let u_ascending = eigen.U();
        let u = Mat::from_fn(dim, dim, |r, c| u_ascending[(r, dim - 1 - c)]);
        let singular_values = (0..dim).map(|c| s[dim - 1 - c].max(0.0).sqrt()).collect();
        let first_column = (0..dim).map(|r| outputs[r % q][r / q]).collect();
        Ok(Realization {
            outputs: q,
            u,
            first_column,
            singular_values,
        })
    }

    /// The state matrix of order `order` reduced for its poles; `None` when its
    /// eigenvalues do not converge.
    pub fn spectrum(&self, order: usize) -> Option<Spectrum> {
        let q = self.outputs;
        let dim = self.u.nrows();
        let un = self.u.subcols(0, order);
        let up = un.subrows(0, dim - q);
        let down = un.subrows(q, dim - q);
        let a: Mat<f64> = up.qr().solve_lstsq(down);
        let hessenberg = Hessenberg::of(order, |i, j| a[(i, j)]);
        let poles = hessenberg
            .eigenvalues()?
            .into_iter()
            .filter(|z| z.im > 0.0 && z.norm() > 0.0)
            .collect();
        // Modal coordinates of the first Hankel column, and C, in H's coordinates.
        let mut state: Vec<f64> = (0..order)
            .map(|i| {
                (0..dim)
                    .map(|r| un[(r, i)] * self.first_column[r])
                    .sum::<f64>()
            })
            .collect();
        hessenberg.to_hessenberg(&mut state);
        let outputs = (0..q)
            .map(|a| {
                let mut row: Vec<f64> = (0..order).map(|j| un[(a, j)]).collect();
                hessenberg.to_hessenberg(&mut row);
                row
            })
            .collect();
        Some(Spectrum {
            hessenberg,
            poles,
            state,
            outputs,
        })
    }
}

/// The realization at one order: its poles, and their amplitudes on demand.
pub(crate) struct Spectrum {
    hessenberg: Hessenberg,
    /// The discrete poles `z = e^{s·dt}` in the upper half plane.
    pub poles: Vec<c64>,
    /// `Qᵀ x₀`: the first Hankel column's state in the Hessenberg coordinates.
    state: Vec<f64>,
    /// `C Q`, one row per output.
    outputs: Vec<Vec<f64>>,
}

impl Spectrum {
    /// The complex amplitude of the pole `z` at each output at the first sample (the
    /// pole pair contributes `Re(R z^k)`): `2 (Cψ)(wᵀx₀)/(wᵀψ)` with `ψ`, `w` its right
    /// and left eigenvectors, which is `2 (Cψ)(Ψ⁻¹x₀)` for distinct eigenvalues.
    pub fn amplitudes(&self, z: c64) -> Vec<c64> {
        let (psi, w) = self.hessenberg.eigenvectors(z);
        let modal = w.iter().zip(&self.state).map(|(w, x)| w * x).sum::<c64>()
            / w.iter().zip(&psi).map(|(w, p)| w * p).sum::<c64>();
        self.outputs
            .iter()
            .map(|c| c.iter().zip(&psi).map(|(c, p)| p * c).sum::<c64>() * modal * 2.0)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two damped modes at two outputs, exactly.
    #[test]
    fn recovers_exact_poles_and_amplitudes() {
        let poles = [c64::from_polar(0.995, 0.3), c64::from_polar(0.99, 0.9)];
        let amps = [
            [c64::new(1.0, 0.5), c64::new(-0.4, 0.2)],
            [c64::new(0.3, -0.2), c64::new(0.7, 0.0)],
        ];
        let outputs: Vec<Vec<f64>> = (0..2)
            .map(|a| {
                (0..400)
                    .map(|k| {
                        (0..2)
                            .map(|m| (amps[m][a] * poles[m].powi(k)).re)
                            .sum::<f64>()
                    })
                    .collect()
            })
            .collect();
        let realization = Realization::new(&outputs, 30).unwrap();
        let spectrum = realization.spectrum(4).unwrap();
        let found = &spectrum.poles;
        assert_eq!(found.len(), 2);
        for (m, pole) in poles.iter().enumerate() {
            let hit = found
                .iter()
                .find(|z| (*z - pole).norm() < 1e-10)
                .unwrap_or_else(|| panic!("pole {pole} not found in {found:?}"));
            for (found, expected) in spectrum.amplitudes(*hit).iter().zip(&amps[m]) {
                assert!((found - expected).norm() < 1e-9);
            }
        }
    }
}
