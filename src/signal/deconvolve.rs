//! Regularized frequency-domain deconvolution (M. R. Trubert's approach): from a
//! measured response `a` and the model transfer function `H(ω)` from the forcing to
//! it, the forcing
//!
//! `T̂(ω) = H*(ω) A(ω) / (|H(ω)|² + λ)`
//!
//! on the FFT grid of a zero-padded record, restricted to a band. λ is given, or chosen
//! by generalized cross-validation, the L-curve corner, or the discrepancy principle
//! (noise level known or estimated); the Wiener weighting replaces the constant λ by
//! the noise-to-signal ratio per frequency. A plan is made once per record length and
//! reused for every record of that length.
//!
//! Noise model: white measurement noise of standard deviation σ on the `m` recorded
//! samples. Its DFT has `E|N_k|² = m σ²` in every bin, so σ is estimated from the
//! median power of the bins where the forcing leaves no signal (above the band), and
//! propagated through the filter to a standard deviation of the recovered forcing.

use super::{RealFft, SignalError};
use faer::c64;

/// How λ is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lambda {
    /// Generalized cross-validation.
    Gcv,
    /// The corner (largest curvature) of the L-curve (log residual, log solution norm).
    LCurve,
    /// The discrepancy principle: the residual equals the noise, `‖r‖² = m σ²`.
    Discrepancy,
    /// Wiener weighting from the noise estimate (λ varies with frequency).
    Wiener,
    /// A given λ, in units of `max |H|²`.
    Relative(f64),
}

impl Lambda {
    /// Parses `gcv`, `lcurve`, `discrepancy`, `wiener`, `auto` (GCV) or a number
    /// (relative to `max |H|²`).
    pub fn parse(text: &str) -> Option<Lambda> {
        match text.trim().to_ascii_lowercase().as_str() {
            "auto" | "gcv" => Some(Lambda::Gcv),
            "lcurve" | "l-curve" => Some(Lambda::LCurve),
            "discrepancy" => Some(Lambda::Discrepancy),
            "wiener" => Some(Lambda::Wiener),
            other => other
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .map(Lambda::Relative),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Lambda::Gcv => "gcv",
            Lambda::LCurve => "lcurve",
            Lambda::Discrepancy => "discrepancy",
            Lambda::Wiener => "wiener",
            Lambda::Relative(_) => "given",
        }
    }
}

/// A deconvolution planned for one padded length, sampling step, transfer function
/// and band.
#[derive(Debug, Clone)]
pub struct DeconvolutionPlan {
    fft: RealFft,
    dt_s: f64,
    /// H on the half-spectrum bins.
    h: Vec<c64>,
    /// |H|² on the bins inside the band, 0 outside (no forcing is recovered there).
    power: Vec<f64>,
    weights: Vec<f64>,
    /// Bins used to estimate the noise (outside the band, above it).
    noise_bins: Vec<usize>,
    scale: f64,
}

/// The recovered forcing and what it cost.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Deconvolution {
    /// Recovered forcing, one sample per measured sample.
    pub forcing: Vec<f64>,
    /// The measurement re-predicted from the recovered forcing.
    pub predicted: Vec<f64>,
    pub criterion: &'static str,
    /// λ in units of `max |H|²` (for Wiener, the median over the band).
    pub lambda_relative: f64,
    /// RMS of measured minus re-predicted.
    pub residual_rms: f64,
    /// Noise standard deviation used (given, or estimated from the spectrum).
    pub noise_rms: f64,
    pub noise_estimated: bool,
    /// Standard deviation of the recovered forcing from the noise through the filter.
    pub forcing_std: f64,
    /// Effective degrees of freedom resolved, `Σ filter factors`.
    pub effective_dof: f64,
}

const GRID_POINTS: usize = 241;
/// Half-width, in bins, of the running median that estimates the forcing's power for
/// the Wiener weights.
const WIENER_BINS: usize = 8;
const LAMBDA_MIN: f64 = 1e-16;
const LAMBDA_MAX: f64 = 1e2;

impl DeconvolutionPlan {
    /// Plans for records padded to `len` samples at step `dt_s`; `h` gives the
    /// transfer function at a frequency in Hz; `band_hz` limits the recovered forcing.
    pub fn new(
        len: usize,
        dt_s: f64,
        h: impl Fn(f64) -> c64,
        band_hz: (f64, f64),
    ) -> Result<DeconvolutionPlan, SignalError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(SignalError::Value {
                what: "the sampling step".into(),
                value: dt_s,
                requirement: "finite and positive",
            });
        }
        if len < 8 {
            return Err(SignalError::Lengths(format!(
                "a record of {len} samples is too short to deconvolve"
            )));
        }
        let (low, high) = band_hz;
        let nyquist = 0.5 / dt_s;
        if !(low >= 0.0 && high > low && low < nyquist) {
            return Err(SignalError::Lengths(format!(
                "the band {low}:{high} Hz must satisfy 0 ≤ low < high and low below the Nyquist frequency {nyquist} Hz"
            )));
        }
        let fft = RealFft::new(len);
        let frequencies = fft.frequencies_hz(dt_s);
        let h: Vec<c64> = frequencies.iter().map(|&f| h(f)).collect();
        let in_band: Vec<bool> = frequencies
            .iter()
            .zip(&h)
            .map(|(&f, hk)| f >= low && f <= high && hk.norm_sqr() > 0.0)
            .collect();
        let power: Vec<f64> = h
            .iter()
            .zip(&in_band)
            .map(|(hk, &inside)| if inside { hk.norm_sqr() } else { 0.0 })
            .collect();
        let scale = power.iter().copied().fold(0.0, f64::max);
        if scale == 0.0 {
            return Err(SignalError::Lengths(
                "the transfer function vanishes in the band".into(),
            ));
        }
        let mut noise_bins: Vec<usize> = (0..frequencies.len())
            .filter(|&k| frequencies[k] > high)
            .collect();
        if noise_bins.len() < 16 {
            // Too little spectrum above the band: use its top quarter.
            noise_bins = (frequencies.len() * 3 / 4..frequencies.len()).collect();
        }
        Ok(DeconvolutionPlan {
            weights: fft.bin_weights(),
            fft,
            dt_s,
            h,
            power,
            noise_bins,
            scale,
        })
    }

    /// Padded length of the plan.
    pub fn len(&self) -> usize {
        self.fft.len()
    }

    /// Whether the plan has zero length (never: plans are at least 8 samples).
    pub fn is_empty(&self) -> bool {
        self.fft.is_empty()
    }

    /// Sampling step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The transfer function on the plan's bins.
    pub fn transfer(&self) -> &[c64] {
        &self.h
    }

    /// Deconvolves `measured` (at most the plan's length; zero-padded), choosing λ by
    /// `lambda`; `noise_rms` is the measurement noise where known.
    pub fn run(
        &self,
        measured: &[f64],
        lambda: Lambda,
        noise_rms: Option<f64>,
    ) -> Result<Deconvolution, SignalError> {
        let m = measured.len();
        if m > self.len() {
            return Err(SignalError::Lengths(format!(
                "a record of {m} samples does not fit a plan of {}",
                self.len()
            )));
        }
        if let Some(index) = measured.iter().position(|v| !v.is_finite()) {
            return Err(SignalError::NonFinite { index });
        }
        let spectrum = self.fft.forward(measured);
        let (noise, estimated) = match noise_rms {
            Some(sigma) => (sigma, false),
            None => (self.estimate_noise(&spectrum, m), true),
        };
        let data = SpectralData::new(self, &spectrum);
        let (filter, lambda_relative) = match lambda {
            Lambda::Relative(value) => (data.tikhonov(value * self.scale), value),
            Lambda::Gcv => {
                let l = data.minimize_gcv(self.scale);
                (data.tikhonov(l), l / self.scale)
            }
            Lambda::LCurve => {
                let l = data.l_curve_corner(self.scale);
                (data.tikhonov(l), l / self.scale)
            }
            Lambda::Discrepancy => {
                let l = data.discrepancy(self.scale, m as f64 * noise * noise);
                (data.tikhonov(l), l / self.scale)
            }
            Lambda::Wiener => data.wiener(m as f64 * noise * noise, self.scale),
        };
        Ok(self.finish(
            measured,
            &spectrum,
            &filter,
            lambda,
            lambda_relative,
            noise,
            estimated,
        ))
    }

    /// σ from the median power of the noise bins: `|N_k|²` is exponential with mean
    /// `m σ²`, so its median is `m σ² ln 2`.
    fn estimate_noise(&self, spectrum: &[c64], m: usize) -> f64 {
        let mut power: Vec<f64> = self
            .noise_bins
            .iter()
            .map(|&k| spectrum[k].norm_sqr())
            .collect();
        power.sort_by(f64::total_cmp);
        let median = power[power.len() / 2];
        (median / (m as f64 * std::f64::consts::LN_2)).sqrt()
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        measured: &[f64],
        spectrum: &[c64],
        filter: &[f64],
        lambda: Lambda,
        lambda_relative: f64,
        noise: f64,
        estimated: bool,
    ) -> Deconvolution {
        let m = measured.len();
        let forcing_spectrum: Vec<c64> = (0..spectrum.len())
            .map(|k| {
                if filter[k] == 0.0 {
                    c64::new(0.0, 0.0)
                } else {
                    spectrum[k] * filter[k] / self.h[k]
                }
            })
            .collect();
        let predicted_spectrum: Vec<c64> = forcing_spectrum
            .iter()
            .zip(&self.h)
            .map(|(t, h)| t * h)
            .collect();
        let mut forcing = self.fft.inverse(&forcing_spectrum);
        let mut predicted = self.fft.inverse(&predicted_spectrum);
        forcing.truncate(m);
        predicted.truncate(m);
        // The noise's energy in the recovered forcing, (1/N) Σ w f² m σ² / |H|² by
        // Parseval, spread over the m recorded samples.
        let n = self.len() as f64;
        let variance: f64 = (0..spectrum.len())
            .filter(|&k| filter[k] > 0.0)
            .map(|k| self.weights[k] * filter[k].powi(2) * noise * noise / self.h[k].norm_sqr())
            .sum::<f64>()
            / n;
        let residual_rms = (predicted
            .iter()
            .zip(measured)
            .map(|(p, a)| (p - a).powi(2))
            .sum::<f64>()
            / m as f64)
            .sqrt();
        Deconvolution {
            forcing,
            predicted,
            criterion: lambda.name(),
            lambda_relative,
            residual_rms,
            noise_rms: noise,
            noise_estimated: estimated,
            forcing_std: variance.sqrt(),
            effective_dof: filter.iter().zip(&self.weights).map(|(f, w)| f * w).sum(),
        }
    }
}

/// |A_k|², |H_k|² and the bin weights, for the λ criteria.
struct SpectralData<'a> {
    plan: &'a DeconvolutionPlan,
    data_power: Vec<f64>,
}

impl<'a> SpectralData<'a> {
    fn new(plan: &'a DeconvolutionPlan, spectrum: &[c64]) -> Self {
        SpectralData {
            plan,
            data_power: spectrum.iter().map(|a| a.norm_sqr()).collect(),
        }
    }

    /// Tikhonov filter factors `|H|²/(|H|² + λ)`, 0 outside the band.
    fn tikhonov(&self, lambda: f64) -> Vec<f64> {
        self.plan
            .power
            .iter()
            .map(|&p| if p > 0.0 { p / (p + lambda) } else { 0.0 })
            .collect()
    }

    /// (‖residual‖², ‖solution‖², Σ w f) for a λ, by Parseval on the half spectrum.
    fn norms(&self, lambda: f64) -> (f64, f64, f64) {
        self.norms_over(lambda, false)
    }

    /// As [`Self::norms`]; with `band_only`, the residual counts only the band (outside
    /// it the residual is the data whatever λ is).
    fn norms_over(&self, lambda: f64, band_only: bool) -> (f64, f64, f64) {
        let (mut residual, mut solution, mut trace) = (0.0, 0.0, 0.0);
        for k in 0..self.data_power.len() {
            let w = self.plan.weights[k];
            let p = self.plan.power[k];
            let f = if p > 0.0 { p / (p + lambda) } else { 0.0 };
            if p > 0.0 || !band_only {
                residual += w * (1.0 - f).powi(2) * self.data_power[k];
            }
            if p > 0.0 {
                solution += w * f * f * self.data_power[k] / p;
            }
            trace += w * f;
        }
        let n = self.plan.len() as f64;
        (residual / n, solution / n, trace)
    }

    fn gcv(&self, lambda: f64) -> f64 {
        let n = self.plan.len() as f64;
        let (residual, _, trace) = self.norms(lambda);
        (residual / n) / (1.0 - trace / n).powi(2)
    }

    fn grid(scale: f64) -> impl Iterator<Item = f64> {
        let (lo, hi) = (LAMBDA_MIN.log10(), LAMBDA_MAX.log10());
        (0..GRID_POINTS)
            .map(move |i| scale * 10f64.powf(lo + (hi - lo) * i as f64 / (GRID_POINTS - 1) as f64))
    }

    /// The grid minimum of GCV, refined by golden-section search between its neighbours.
    fn minimize_gcv(&self, scale: f64) -> f64 {
        let grid: Vec<f64> = Self::grid(scale).collect();
        let values: Vec<f64> = grid.iter().map(|&l| self.gcv(l)).collect();
        let best = (0..grid.len())
            .min_by(|&a, &b| values[a].total_cmp(&values[b]))
            .unwrap_or(0);
        let (mut a, mut b) = (
            grid[best.saturating_sub(1)].ln(),
            grid[(best + 1).min(grid.len() - 1)].ln(),
        );
        let ratio = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let c = b - ratio * (b - a);
            let d = a + ratio * (b - a);
            if self.gcv(c.exp()) < self.gcv(d.exp()) {
                b = d;
            } else {
                a = c;
            }
        }
        (0.5 * (a + b)).exp()
    }

    /// The λ of largest curvature of (log ‖r‖, log ‖x‖) along the grid.
    fn l_curve_corner(&self, scale: f64) -> f64 {
        let grid: Vec<f64> = Self::grid(scale).collect();
        let points: Vec<(f64, f64)> = grid
            .iter()
            .map(|&l| {
                let (r, x, _) = self.norms_over(l, false);
                (
                    0.5 * r.max(f64::MIN_POSITIVE).ln(),
                    0.5 * x.max(f64::MIN_POSITIVE).ln(),
                )
            })
            .collect();
        let t: Vec<f64> = grid.iter().map(|l| l.ln()).collect();
        let speeds: Vec<f64> = (1..points.len() - 1)
            .map(|i| (points[i + 1].0 - points[i - 1].0).hypot(points[i + 1].1 - points[i - 1].1))
            .collect();
        let fastest = speeds.iter().copied().fold(0.0, f64::max);
        let mut best = (f64::NEG_INFINITY, grid[grid.len() / 2]);
        for i in 2..points.len() - 2 {
            // Where the curve stands still (λ far below every |H|², or far above) its
            // curvature is round-off; the corner lies where it moves.
            if speeds[i - 1] < 1e-3 * fastest {
                continue;
            }
            let h = t[i + 1] - t[i];
            let d = |f: &dyn Fn(usize) -> f64| (f(i + 1) - f(i - 1)) / (2.0 * h);
            let dd = |f: &dyn Fn(usize) -> f64| (f(i + 1) - 2.0 * f(i) + f(i - 1)) / (h * h);
            let rho = |j: usize| points[j].0;
            let eta = |j: usize| points[j].1;
            let (r1, e1, r2, e2) = (d(&rho), d(&eta), dd(&rho), dd(&eta));
            let speed = (r1 * r1 + e1 * e1).powf(1.5);
            if speed <= 0.0 {
                continue;
            }
            // Hansen's curvature of the L-curve; the corner is its maximum.
            let kappa = (r1 * e2 - r2 * e1) / speed;
            if kappa > best.0 {
                best = (kappa, grid[i]);
            }
        }
        best.1
    }

    /// λ with `‖r‖² = target` (the residual grows with λ), by bisection in log λ.
    fn discrepancy(&self, scale: f64, target: f64) -> f64 {
        let (mut lo, mut hi) = ((scale * LAMBDA_MIN).ln(), (scale * LAMBDA_MAX).ln());
        if self.norms(hi.exp()).0 <= target {
            return hi.exp();
        }
        if self.norms(lo.exp()).0 >= target {
            return lo.exp();
        }
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.norms(mid.exp()).0 < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (0.5 * (lo + hi)).exp()
    }

    /// Wiener filter factors `|H|²/(|H|² + S_n/S_t)`. The forcing's power `S_t` is
    /// estimated from the data as the running median, over ±`WIENER_BINS` bins, of
    /// `(|A|² − S_n)/|H|²` (a median, because that ratio is wild where `|H|` is small);
    /// returns the factors and the median λ over the band, relative to `max |H|²`.
    fn wiener(&self, noise_power: f64, scale: f64) -> (Vec<f64>, f64) {
        let bins = self.data_power.len();
        let raw: Vec<f64> = (0..bins)
            .map(|k| {
                let p = self.plan.power[k];
                if p > 0.0 {
                    (self.data_power[k] - noise_power) / p
                } else {
                    f64::NAN
                }
            })
            .collect();
        let mut lambdas = Vec::new();
        let factors = (0..bins)
            .map(|k| {
                let p = self.plan.power[k];
                if p == 0.0 {
                    return 0.0;
                }
                let mut window: Vec<f64> = raw
                    [k.saturating_sub(WIENER_BINS)..(k + WIENER_BINS + 1).min(bins)]
                    .iter()
                    .copied()
                    .filter(|v| !v.is_nan())
                    .collect();
                window.sort_by(f64::total_cmp);
                let signal = window[window.len() / 2].max(0.0);
                if signal == 0.0 {
                    lambdas.push(f64::INFINITY);
                    return 0.0;
                }
                let lambda = noise_power / signal;
                lambdas.push(lambda);
                p / (p + lambda)
            })
            .collect();
        lambdas.sort_by(f64::total_cmp);
        let median = lambdas.get(lambdas.len() / 2).copied().unwrap_or(f64::NAN);
        (factors, median / scale)
    }
}

/// The time-domain inverse the memorandum's foreword warns about: the convolution
/// `a_n = Σ_{k≤n} h_k T_{n−k}` solved for `T` by forward substitution (the lower
/// triangular Toeplitz system, i.e. the recursive inverse filter). Where the system's
/// zeros lie outside the unit circle, errors grow without bound.
pub fn time_domain_inverse(impulse: &[f64], measured: &[f64]) -> Vec<f64> {
    let h0 = impulse[0];
    let mut forcing: Vec<f64> = Vec::with_capacity(measured.len());
    for n in 0..measured.len() {
        let convolved: f64 = (1..=n.min(impulse.len() - 1))
            .map(|k| impulse[k] * forcing[n - k])
            .sum();
        forcing.push((measured[n] - convolved) / h0);
    }
    forcing
}
