//! Maximum-likelihood refinement of the candidate modes and their covariance.
//!
//! The decimated free decay of `q` outputs is fitted, in weighted least squares
//! (weights `1/σ_a²`, σ_a each output's residual RMS), by
//!
//! `y_a(τ) = c_a + Σ_m e^{−α_m τ} (B_am cos ω_m τ + C_am sin ω_m τ)`
//!
//! with every parameter free (Levenberg–Marquardt from the realization's poles, with
//! Marquardt's diagonal scaling). For white Gaussian noise this is the maximum
//! likelihood estimate, and `s² (JᵀWJ)⁻¹` at the optimum (`s²` the weighted residual
//! variance) its first-order covariance, attained asymptotically (the Cramér–Rao
//! bound). Frequencies, damping ratios and amplitudes get their standard deviations
//! from it by first-order propagation.

use faer::linalg::solvers::DenseSolveCore;
use faer::prelude::*;
use faer::{Mat, Side};

/// A mode in the fit's parameters: decay rate α (1/s) and damped angular frequency ω
/// (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pole {
    pub alpha: f64,
    pub omega: f64,
}

/// The fitted model and its covariance.
#[derive(Debug, Clone)]
pub(crate) struct Fit {
    pub poles: Vec<Pole>,
    /// `(B, C)` of each mode at each output: `[mode][output]`.
    pub amplitudes: Vec<Vec<(f64, f64)>>,
    /// Residual RMS of each output.
    pub residual_rms: Vec<f64>,
    covariance: Mat<f64>,
    outputs: usize,
}

const MAX_ITERATIONS: usize = 100;
/// The iteration stops when a step lowers χ² by less than this, in units of the
/// residual variance: the parameters then move by about 10⁻³ of their standard
/// deviations (and on an exact record the cost has reached round-off).
const STOP_CHI2: f64 = 1e-6;
/// Relative level below which a residual is round-off, not noise: the noise floor of
/// an exact record (so that round-off fitted by a spurious pole is not significant).
const ROUND_OFF: f64 = 1e-12;

/// RMS deviation of the samples from their mean.
fn spread(y: &[f64]) -> f64 {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt()
}

impl Fit {
    fn modes(&self) -> usize {
        self.poles.len()
    }

    /// Index of `B_am` in the parameter vector (`C_am` follows it).
    fn amplitude_index(&self, mode: usize, output: usize) -> usize {
        self.outputs + 2 * (mode * self.outputs + output)
    }

    /// Index of `α_m` (`ω_m` follows it).
    fn pole_index(&self, mode: usize) -> usize {
        self.outputs + 2 * self.modes() * self.outputs + 2 * mode
    }

    fn cov(&self, i: usize, j: usize) -> f64 {
        self.covariance[(i, j)]
    }

    /// Natural frequency (Hz) and damping ratio of a mode, with their standard
    /// deviations: `(f, σ_f, ζ, σ_ζ)`.
    pub fn frequency_and_damping(&self, mode: usize) -> (f64, f64, f64, f64) {
        let Pole { alpha, omega } = self.poles[mode];
        let wn = alpha.hypot(omega);
        let tau = std::f64::consts::TAU;
        let grad_f = [alpha / wn / tau, omega / wn / tau];
        let grad_z = [omega * omega / wn.powi(3), -alpha * omega / wn.powi(3)];
        let p = self.pole_index(mode);
        let quad = |g: [f64; 2]| {
            let mut v = 0.0;
            for (i, gi) in g.iter().enumerate() {
                for (j, gj) in g.iter().enumerate() {
                    v += gi * gj * self.cov(p + i, p + j);
                }
            }
            v.max(0.0).sqrt()
        };
        (wn / tau, quad(grad_f), alpha / wn, quad(grad_z))
    }

    /// Amplitude and phase of a mode at an output (`y = A e^{−ατ} cos(ωτ + φ)`), with
    /// their standard deviations: `(A, σ_A, φ, σ_φ)`.
    pub fn amplitude(&self, mode: usize, output: usize) -> (f64, f64, f64, f64) {
        let (b, c) = self.amplitudes[mode][output];
        let a = b.hypot(c);
        let i = self.amplitude_index(mode, output);
        let (vbb, vbc, vcc) = (self.cov(i, i), self.cov(i, i + 1), self.cov(i + 1, i + 1));
        if a == 0.0 {
            return (0.0, (vbb + vcc).max(0.0).sqrt(), 0.0, std::f64::consts::PI);
        }
        let (gb, gc) = (b / a, c / a);
        let var_a = gb * gb * vbb + 2.0 * gb * gc * vbc + gc * gc * vcc;
        // φ = atan2(−C, B).
        let (pb, pc) = (c / (a * a), -b / (a * a));
        let var_phi = pb * pb * vbb + 2.0 * pb * pc * vbc + pc * pc * vcc;
        (
            a,
            var_a.max(0.0).sqrt(),
            (-c).atan2(b),
            var_phi.max(0.0).sqrt(),
        )
    }

    /// Wald statistic of a mode's amplitudes at every output: `√(θᵀ Σ_θ⁻¹ θ)`, the
    /// number of standard deviations by which the mode is not zero.
    pub fn significance(&self, mode: usize) -> f64 {
        let q = self.outputs;
        let first = self.amplitude_index(mode, 0);
        let n = 2 * q;
        let block = Mat::from_fn(n, n, |i, j| self.cov(first + i, first + j));
        let theta = Mat::from_fn(n, 1, |i, _| {
            let (b, c) = self.amplitudes[mode][i / 2];
            if i % 2 == 0 {
                b
            } else {
                c
            }
        });
        let Ok(llt) = block.llt(Side::Lower) else {
            return 0.0;
        };
        let solved = llt.solve(&theta);
        let chi2: f64 = (0..n).map(|i| theta[(i, 0)] * solved[(i, 0)]).sum();
        chi2.max(0.0).sqrt()
    }
}

/// The samples' times (s from the window's start) and values of each output.
pub(crate) struct Data<'a> {
    pub times_s: &'a [f64],
    pub outputs: &'a [Vec<f64>],
}

/// Fits the modes starting from `initial`; `None` when the normal equations are
/// singular (two candidates that are one mode, say).
pub(crate) fn refine(data: &Data<'_>, initial: &[Pole]) -> Option<Fit> {
    let q = data.outputs.len();
    let m = initial.len();
    let n = data.times_s.len();
    let parameters = q + 2 * m * q + 2 * m;
    if n * q <= parameters + 2 {
        return None;
    }
    // Amplitudes by linear least squares for the initial poles, then the weights.
    let mut theta = vec![0.0; parameters];
    let poles_at =
        |theta: &[f64]| -> Vec<Pole> { (0..m).map(|k| pole_at(theta, m, q, k)).collect() };
    for (k, p) in initial.iter().enumerate() {
        theta[q + 2 * m * q + 2 * k] = p.alpha;
        theta[q + 2 * m * q + 2 * k + 1] = p.omega;
    }
    linear_amplitudes(data, &poles_at(&theta), &mut theta)?;
    let rms = residual_rms(data, &theta, m);
    let weights: Vec<f64> = rms
        .iter()
        .map(|&r| if r > 0.0 { 1.0 / (r * r) } else { 1.0 })
        .collect();

    let mut cost = weighted_cost(data, &theta, m, &weights);
    let dof = (n * q - parameters) as f64;
    let mut mu = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let (jtj, jtr) = normal_equations(data, &theta, m, &weights);
        let scale: Vec<f64> = (0..parameters)
            .map(|i| jtj[(i, i)].max(1e-300).sqrt())
            .collect();
        let mut improved = false;
        while mu < 1e12 {
            let a = Mat::from_fn(parameters, parameters, |i, j| {
                let damping = if i == j { mu } else { 0.0 };
                jtj[(i, j)] / (scale[i] * scale[j]) + damping
            });
            let b = Mat::from_fn(parameters, 1, |i, _| jtr[i] / scale[i]);
            let Ok(llt) = a.llt(Side::Lower) else {
                mu *= 10.0;
                continue;
            };
            let step = llt.solve(&b);
            let trial: Vec<f64> = (0..parameters)
                .map(|i| theta[i] + step[(i, 0)] / scale[i])
                .collect();
            let trial_cost = weighted_cost(data, &trial, m, &weights);
            if trial_cost.is_finite() && trial_cost < cost {
                // In units of the residual variance, the fall of χ² is the squared
                // distance moved in standard deviations: stop when it is negligible.
                let fall = (cost - trial_cost) / (cost / dof);
                theta = trial;
                cost = trial_cost;
                mu = (mu / 10.0).max(1e-12);
                improved = fall > STOP_CHI2;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    // The covariance with each output's noise variance from the final residual (on
    // its degrees of freedom), never below the samples' round-off.
    let rms = residual_rms(data, &theta, m);
    let per_output = (parameters - 2 * m) / q + (2 * m).div_ceil(q);
    let noise: Vec<f64> = (0..q)
        .map(|a| {
            let floor = ROUND_OFF * spread(&data.outputs[a]);
            (rms[a] * (n as f64 / (n - per_output.min(n - 1)) as f64).sqrt()).max(floor)
        })
        .collect();
    let weights: Vec<f64> = noise
        .iter()
        .map(|&s| if s > 0.0 { 1.0 / (s * s) } else { 1.0 })
        .collect();
    let (jtj, _) = normal_equations(data, &theta, m, &weights);
    let covariance = invert_spd(&jtj)?;
    let poles = poles_at(&theta);
    let amplitudes = (0..m)
        .map(|k| {
            (0..q)
                .map(|a| {
                    let i = q + 2 * (k * q + a);
                    (theta[i], theta[i + 1])
                })
                .collect()
        })
        .collect();
    Some(Fit {
        poles,
        amplitudes,
        residual_rms: rms,
        covariance,
        outputs: q,
    })
}

/// The covariance a fit would have at the given parameters, without fitting: the
/// Cramér–Rao bound of the modes `poles` with `amplitudes` (`(B, C)`, `[mode][output]`)
/// and every parameter free, in white noise of `noise` per output at `times_s`; `None`
/// when the information is singular.
pub(crate) fn at(
    times_s: &[f64],
    poles: &[Pole],
    amplitudes: &[Vec<(f64, f64)>],
    noise: &[f64],
) -> Option<Fit> {
    let q = noise.len();
    let m = poles.len();
    let mut theta = vec![0.0; q + 2 * m * q + 2 * m];
    for (k, (pole, at_outputs)) in poles.iter().zip(amplitudes).enumerate() {
        theta[q + 2 * m * q + 2 * k] = pole.alpha;
        theta[q + 2 * m * q + 2 * k + 1] = pole.omega;
        for (a, &(b, c)) in at_outputs.iter().enumerate() {
            let i = q + 2 * (k * q + a);
            (theta[i], theta[i + 1]) = (b, c);
        }
    }
    let zeros = vec![vec![0.0; times_s.len()]; q];
    let data = Data {
        times_s,
        outputs: &zeros,
    };
    let weights: Vec<f64> = noise
        .iter()
        .map(|&s| if s > 0.0 { 1.0 / (s * s) } else { 1.0 })
        .collect();
    let (jtj, _) = normal_equations(&data, &theta, m, &weights);
    Some(Fit {
        poles: poles.to_vec(),
        amplitudes: amplitudes.to_vec(),
        residual_rms: noise.to_vec(),
        covariance: invert_spd(&jtj)?,
        outputs: q,
    })
}

/// `(JᵀWJ)⁻¹` of a symmetric positive definite matrix, by Cholesky after Jacobi
/// scaling (the parameters differ in scale by many decades).
fn invert_spd(a: &Mat<f64>) -> Option<Mat<f64>> {
    let n = a.nrows();
    let scale: Vec<f64> = (0..n).map(|i| a[(i, i)].max(1e-300).sqrt()).collect();
    let scaled = Mat::from_fn(n, n, |i, j| a[(i, j)] / (scale[i] * scale[j]));
    let llt = scaled.llt(Side::Lower).ok()?;
    let inverse = llt.inverse();
    let result = Mat::from_fn(n, n, |i, j| inverse[(i, j)] / (scale[i] * scale[j]));
    let finite = (0..n).all(|j| (0..n).all(|i| result[(i, j)].is_finite()));
    finite.then_some(result)
}

/// Samples between exact evaluations of a tabulated basis function; between them it
/// advances by its recurrence (one complex rotation per sample, whose round-off grows
/// by about an ulp per step).
const ANCHOR: usize = 64;

/// Every mode's basis at every sample time, `[mode][sample]`: `e^{−ατ} cos ωτ` and
/// `e^{−ατ} sin ωτ`. On uniformly spaced times (the decimated record's) by recurrence
/// from an exact value every [`ANCHOR`] samples, so that a fit costs few
/// transcendental functions; elsewhere each value directly.
struct Bases {
    /// Samples per basis (kept apart from `cos`, which is empty when there is no mode).
    samples: usize,
    cos: Vec<Vec<f64>>,
    sin: Vec<Vec<f64>>,
}

impl Bases {
    fn new(times: &[f64], poles: &[Pole]) -> Bases {
        let n = times.len();
        let m = poles.len();
        let (mut cos, mut sin) = (vec![vec![0.0; n]; m], vec![vec![0.0; n]; m]);
        let Some(h) = uniform_step(times) else {
            for (k, &pole) in poles.iter().enumerate() {
                for (i, &tau) in times.iter().enumerate() {
                    (cos[k][i], sin[k][i]) = basis(pole, tau);
                }
            }
            return Bases {
                samples: n,
                cos,
                sin,
            };
        };
        // Every mode advanced together (independent recurrences, no chain of latency).
        let steps: Vec<(f64, f64)> = poles.iter().map(|&p| basis(p, h)).collect();
        let mut w = vec![(0.0, 0.0); m];
        for start in (0..n).step_by(ANCHOR) {
            for (wk, &pole) in w.iter_mut().zip(poles) {
                *wk = basis(pole, times[start]);
            }
            for i in start..(start + ANCHOR).min(n) {
                for k in 0..m {
                    let ((wr, wi), (zr, zi)) = (w[k], steps[k]);
                    cos[k][i] = wr;
                    sin[k][i] = wi;
                    w[k] = (wr * zr - wi * zi, wr * zi + wi * zr);
                }
            }
        }
        Bases {
            samples: n,
            cos,
            sin,
        }
    }

    fn of(data: &Data<'_>, theta: &[f64], m: usize) -> Bases {
        let q = data.outputs.len();
        let poles: Vec<Pole> = (0..m).map(|k| pole_at(theta, m, q, k)).collect();
        Bases::new(data.times_s, &poles)
    }
}

/// The step of uniformly spaced times (to round-off), `None` otherwise.
fn uniform_step(times: &[f64]) -> Option<f64> {
    let n = times.len();
    if n < 2 {
        return None;
    }
    let h = (times[n - 1] - times[0]) / (n - 1) as f64;
    let tolerance = 1e-9 * h.abs().max(times[0].abs());
    let uniform = h > 0.0
        && times
            .iter()
            .enumerate()
            .all(|(k, &t)| (t - (times[0] + k as f64 * h)).abs() <= tolerance);
    uniform.then_some(h)
}

/// The modal basis at one time: `e^{−ατ} cos ωτ`, `e^{−ατ} sin ωτ`.
fn basis(pole: Pole, tau: f64) -> (f64, f64) {
    let envelope = (-pole.alpha * tau).exp();
    let (s, c) = (pole.omega * tau).sin_cos();
    (envelope * c, envelope * s)
}

/// Pole `k` of `theta`, laid out as `q` offsets, then `2·m·q` amplitudes (cosine and
/// sine per mode and output), then `α, ω` per mode.
fn pole_at(theta: &[f64], m: usize, q: usize, k: usize) -> Pole {
    let at = q + 2 * m * q + 2 * k;
    Pole {
        alpha: theta[at],
        omega: theta[at + 1],
    }
}

/// The model at output `a` at every sample.
fn model_values(theta: &[f64], m: usize, q: usize, a: usize, bases: &Bases) -> Vec<f64> {
    let mut values = vec![theta[a]; bases.samples];
    for k in 0..m {
        let i = q + 2 * (k * q + a);
        let (b, c) = (theta[i], theta[i + 1]);
        for ((v, x), y) in values.iter_mut().zip(&bases.cos[k]).zip(&bases.sin[k]) {
            *v += b * x + c * y;
        }
    }
    values
}

/// Per output, the sum of squared residuals of the model at `theta`.
fn squared_residuals(data: &Data<'_>, theta: &[f64], m: usize) -> Vec<f64> {
    let q = data.outputs.len();
    let bases = Bases::of(data, theta, m);
    (0..q)
        .map(|a| {
            model_values(theta, m, q, a, &bases)
                .iter()
                .zip(&data.outputs[a])
                .map(|(v, y)| (y - v).powi(2))
                .sum()
        })
        .collect()
}

fn weighted_cost(data: &Data<'_>, theta: &[f64], m: usize, weights: &[f64]) -> f64 {
    squared_residuals(data, theta, m)
        .iter()
        .zip(weights)
        .map(|(s, w)| w * s)
        .sum()
}

fn residual_rms(data: &Data<'_>, theta: &[f64], m: usize) -> Vec<f64> {
    let n = data.times_s.len() as f64;
    squared_residuals(data, theta, m)
        .iter()
        .map(|s| (s / n).sqrt())
        .collect()
}

/// `JᵀWJ` and `JᵀW r` of the model at `theta` (J the model's Jacobian, r the residual).
fn normal_equations(
    data: &Data<'_>,
    theta: &[f64],
    m: usize,
    weights: &[f64],
) -> (Mat<f64>, Vec<f64>) {
    let q = data.outputs.len();
    let n = data.times_s.len();
    let parameters = theta.len();
    let mut jtj = Mat::<f64>::zeros(parameters, parameters);
    let mut jtr = vec![0.0; parameters];
    let bases = Bases::of(data, theta, m);
    // One output at a time: its Jacobian rows touch its constant, its amplitudes and
    // the shared poles only.
    for (a, weight) in weights.iter().enumerate() {
        let columns: Vec<usize> = std::iter::once(a)
            .chain((0..m).flat_map(|k| {
                let i = q + 2 * (k * q + a);
                [i, i + 1]
            }))
            .chain(q + 2 * m * q..parameters)
            .collect();
        let width = columns.len();
        let sqrt_w = weight.sqrt();
        let values = model_values(theta, m, q, a, &bases);
        let r = Mat::<f64>::from_fn(n, 1, |row, _| sqrt_w * (data.outputs[a][row] - values[row]));
        // Column by column (contiguous in the column-major J).
        let mut j = Mat::<f64>::zeros(n, width);
        for row in 0..n {
            j[(row, 0)] = sqrt_w;
        }
        for k in 0..m {
            let i = q + 2 * (k * q + a);
            let (b, cc) = (theta[i], theta[i + 1]);
            let (cos, sin) = (&bases.cos[k], &bases.sin[k]);
            for row in 0..n {
                j[(row, 1 + 2 * k)] = sqrt_w * cos[row];
            }
            for row in 0..n {
                j[(row, 2 + 2 * k)] = sqrt_w * sin[row];
            }
            for (row, &tau) in data.times_s.iter().enumerate() {
                let (c, s) = (cos[row], sin[row]);
                j[(row, 1 + 2 * m + 2 * k)] = sqrt_w * (-tau) * (b * c + cc * s);
            }
            for (row, &tau) in data.times_s.iter().enumerate() {
                let (c, s) = (cos[row], sin[row]);
                j[(row, 2 + 2 * m + 2 * k)] = sqrt_w * tau * (-b * s + cc * c);
            }
        }
        let local = j.transpose() * &j;
        let local_r = j.transpose() * &r;
        for (x, &cx) in columns.iter().enumerate() {
            jtr[cx] += local_r[(x, 0)];
            for (y, &cy) in columns.iter().enumerate() {
                jtj[(cx, cy)] += local[(x, y)];
            }
        }
    }
    (jtj, jtr)
}

/// Sets the constants and amplitudes of `theta` to their least-squares values for the
/// given poles (each output separately).
fn linear_amplitudes(data: &Data<'_>, poles: &[Pole], theta: &mut [f64]) -> Option<()> {
    let q = data.outputs.len();
    let m = poles.len();
    let n = data.times_s.len();
    let width = 1 + 2 * m;
    let bases = Bases::new(data.times_s, poles);
    let x = Mat::from_fn(n, width, |row, col| {
        if col == 0 {
            1.0
        } else if col % 2 == 1 {
            bases.cos[(col - 1) / 2][row]
        } else {
            bases.sin[(col - 1) / 2][row]
        }
    });
    let qr = x.qr();
    for a in 0..q {
        let y = Mat::from_fn(n, 1, |row, _| data.outputs[a][row]);
        let coefficients: Mat<f64> = qr.solve_lstsq(&y);
        if !coefficients.col(0).iter().all(|v| v.is_finite()) {
            return None;
        }
        theta[a] = coefficients[(0, 0)];
        for k in 0..m {
            let i = q + 2 * (k * q + a);
            theta[i] = coefficients[(1 + 2 * k, 0)];
            theta[i + 1] = coefficients[(2 + 2 * k, 0)];
        }
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_covariance_of_no_mode_is_that_of_the_constants() {
        // A record whose model modes all drop out (beco.identify through Python hit this
        // with an index out of bounds): the fit is the outputs' constants alone.
        let times: Vec<f64> = (0..100).map(|k| k as f64 * 1e-3).collect();
        let fit = at(&times, &[], &[], &[0.5, 2.0]).expect("constants alone are identifiable");
        assert_eq!(fit.outputs, 2);
        let variance_of_mean = |sigma: f64| sigma * sigma / times.len() as f64;
        assert!((fit.covariance[(0, 0)] - variance_of_mean(0.5)).abs() < 1e-12);
        assert!((fit.covariance[(1, 1)] - variance_of_mean(2.0)).abs() < 1e-12);
    }

    #[test]
    fn converges_to_the_exact_modes_from_a_rough_start() {
        let times: Vec<f64> = (0..600).map(|k| k as f64 * 2e-3).collect();
        let truth = [
            (
                Pole {
                    alpha: 1.5,
                    omega: 75.0,
                },
                (0.8, -0.3),
            ),
            (
                Pole {
                    alpha: 4.0,
                    omega: 210.0,
                },
                (0.2, 0.5),
            ),
        ];
        let y: Vec<f64> = times
            .iter()
            .map(|&t| {
                0.1 + truth
                    .iter()
                    .map(|(p, (b, c))| {
                        let (bc, bs) = basis(*p, t);
                        b * bc + c * bs
                    })
                    .sum::<f64>()
            })
            .collect();
        let outputs = vec![y];
        let data = Data {
            times_s: &times,
            outputs: &outputs,
        };
        let start = [
            Pole {
                alpha: 1.0,
                omega: 75.5,
            },
            Pole {
                alpha: 5.0,
                omega: 209.0,
            },
        ];
        let fit = refine(&data, &start).expect("fit");
        for (k, (p, (b, c))) in truth.iter().enumerate() {
            assert!(
                (fit.poles[k].alpha - p.alpha).abs() < 1e-8,
                "{:?}",
                fit.poles[k]
            );
            assert!((fit.poles[k].omega - p.omega).abs() < 1e-8);
            assert!((fit.amplitudes[k][0].0 - b).abs() < 1e-8);
            assert!((fit.amplitudes[k][0].1 - c).abs() < 1e-8);
        }
    }
}
