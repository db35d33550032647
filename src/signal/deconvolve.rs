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
use std::sync::Arc;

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

/// A deconvolution planned for one padded length, sampling step, transfer function(s)
/// and band. With several outputs (the same forcing seen by several channels or
/// joints), the forcing is their weighted least-squares solution
/// `T̂ = Σ_i w_i H_i* A_i / (Σ_i w_i |H_i|² + λ)`, `w_i ∝ 1/σ_i²`.
#[derive(Debug, Clone)]
pub struct DeconvolutionPlan {
    fft: RealFft,
    dt_s: f64,
    /// H of each output on the half-spectrum bins (shared with the plan's subsets).
    h: Vec<Arc<[c64]>>,
    /// The bins inside the band where some H is non-zero (no forcing is recovered
    /// elsewhere), ascending.
    band_bins: Vec<usize>,
    weights: Arc<[f64]>,
    /// Bins used to estimate the noise (outside the band, above it).
    noise_bins: Arc<[usize]>,
}

/// The recovered forcing and what it cost.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Deconvolution {
    /// Recovered forcing, one sample per recorded sample.
    pub forcing: Vec<f64>,
    /// The (first) measurement re-predicted from the recovered forcing.
    pub predicted: Vec<f64>,
    /// Every output re-predicted (the first is [`Self::predicted`]).
    #[serde(skip)]
    pub predicted_outputs: Vec<Vec<f64>>,
    pub criterion: &'static str,
    /// λ in units of `max Σ w|H|²` (for Wiener, the median over the band).
    pub lambda_relative: f64,
    /// RMS of measured minus re-predicted over the recorded samples; with several
    /// outputs, of their weighted combination `Σ w_i (a_i − p_i)`.
    pub residual_rms: f64,
    /// RMS of measured minus re-predicted of each output.
    pub residual_rms_outputs: Vec<f64>,
    /// Noise standard deviation used (given, or estimated from the spectrum); with
    /// several outputs, that of their weighted combination, `√(Σ w_i² σ_i²)`.
    pub noise_rms: f64,
    /// Noise standard deviation of each output.
    pub noise_rms_outputs: Vec<f64>,
    /// Least-squares weight of each output (sum 1).
    pub output_weights: Vec<f64>,
    pub noise_estimated: bool,
    /// Standard deviation of the recovered forcing from the noise through the filter.
    pub forcing_std: f64,
    /// Effective degrees of freedom resolved, `Σ filter factors`.
    pub effective_dof: f64,
    /// The filter factors on the plan's in-band bins (what λ made of the data):
    /// [`DeconvolutionPlan::filter_outputs`] applies them to other data.
    #[serde(skip)]
    pub filter: Vec<f64>,
}

/// The forcing [`DeconvolutionPlan::expected_forcing`] expects.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectedForcing {
    /// Over the recorded samples.
    pub forcing: Vec<f64>,
    /// Standard deviation of the noise's part.
    pub forcing_std: f64,
    /// λ in units of `max Σ w|H|²`.
    pub lambda_relative: f64,
}

/// The forcing [`InBand::expected`] expects.
#[derive(Debug, Clone, PartialEq)]
pub struct BandForcing {
    /// Its spectrum on the plan's in-band bins ([`DeconvolutionPlan::band_bins`]).
    pub spectrum: Vec<c64>,
    /// Standard deviation of the noise's part, per recorded sample.
    pub forcing_std: f64,
    /// λ in units of `max |H|²`.
    pub lambda_relative: f64,
}

/// A one-output plan's problem on its in-band bins for one record length, noise level
/// and residual outside the band ([`DeconvolutionPlan::in_band`]).
#[derive(Debug, Clone)]
pub struct InBand {
    recorded: usize,
    /// `m σ²`, the noise's expected power in a bin.
    noise_power: f64,
    /// `H*` on the in-band bins.
    h_conj: Arc<[c64]>,
    power: Arc<[f64]>,
    forcing_noise: Arc<[f64]>,
    projected_noise: Arc<[f64]>,
    noise_variance: f64,
    len: f64,
    scale: f64,
    bin_weights: Arc<[f64]>,
    fixed_residual: f64,
}

impl InBand {
    /// The same problem for records with white noise of `noise_rms` and the residual
    /// `outside_residual` outside the band ([`DeconvolutionPlan::outside_residual`]):
    /// a record of another vehicle read through the same plan.
    pub fn with_noise(&self, outside_residual: f64, noise_rms: f64) -> Result<InBand, SignalError> {
        check_expected_noise(&[noise_rms])?;
        if !(outside_residual.is_finite() && outside_residual >= 0.0) {
            return Err(SignalError::Value {
                what: "the residual outside the band".into(),
                value: outside_residual,
                requirement: "finite and not negative",
            });
        }
        let noise_power = self.recorded as f64 * noise_rms * noise_rms;
        Ok(InBand {
            noise_power,
            forcing_noise: self.power.iter().map(|p| noise_power * p).collect(),
            projected_noise: vec![noise_power; self.power.len()].into(),
            noise_variance: noise_rms * noise_rms,
            fixed_residual: outside_residual,
            ..self.clone()
        })
    }

    /// The forcing expected from noise-free data given as its spectrum on the plan's
    /// in-band bins ([`DeconvolutionPlan::band_bins`]), λ chosen by the same criterion
    /// on the same expected data as [`DeconvolutionPlan::expected_forcing`] would; for
    /// GCV, from `near` (relative λ: the nearest minimum downhill from there, by
    /// Newton's method on ln GCV in ln λ with its exact derivatives) instead of the
    /// whole grid. Returns the forcing's spectrum on the band bins.
    pub fn expected(
        &self,
        band_spectrum: &[c64],
        lambda: Lambda,
        near: Option<f64>,
    ) -> Result<BandForcing, SignalError> {
        if band_spectrum.len() != self.h_conj.len() {
            return Err(SignalError::Lengths(format!(
                "{} in-band values for a plan of {} in-band bins",
                band_spectrum.len(),
                self.h_conj.len()
            )));
        }
        if let Some(index) = band_spectrum
            .iter()
            .position(|a| !(a.re.is_finite() && a.im.is_finite()))
        {
            return Err(SignalError::NonFinite { index });
        }
        let combined = Combined {
            cross: self
                .h_conj
                .iter()
                .zip(band_spectrum)
                .map(|(h, a)| h * a)
                .collect(),
            forcing_noise: self.forcing_noise.clone(),
            projected_noise: self.projected_noise.clone(),
            noise_variance: self.noise_variance,
            data: SpectralData {
                len: self.len,
                power: self.power.clone(),
                projected: band_spectrum
                    .iter()
                    .map(|a| a.norm_sqr() + self.noise_power)
                    .collect(),
                bin_weights: self.bin_weights.clone(),
                fixed_residual: self.fixed_residual,
                scale: self.scale,
            },
        };
        let (filter, lambda_relative) = combined.filter(lambda, self.recorded, near);
        let (spectrum, forcing_std) = combined.forcing(&filter, self.recorded);
        Ok(BandForcing {
            spectrum,
            forcing_std,
            lambda_relative,
        })
    }
}

/// What λ's choice makes of the outputs.
struct Chosen {
    sigmas: Vec<f64>,
    estimated: bool,
    output_weights: Vec<f64>,
    combined: Combined,
    filter: Vec<f64>,
    lambda_relative: f64,
}

/// Points of the λ grid over `LAMBDA_MIN..LAMBDA_MAX` (× max P) for the L-curve.
const GRID_POINTS: usize = 241;
/// Points of the coarser grid that brackets the GCV minimum (4 per decade) before the
/// golden-section refinement.
const GCV_GRID_POINTS: usize = 73;
/// Half-width, in bins, of the running median that estimates the forcing's power for
/// the Wiener weights.
const WIENER_BINS: usize = 8;
/// Largest step, in ln λ, of the GCV search from a given λ ([`InBand::expected`]): a
/// quarter decade.
const NEWTON_MAX_STEP: f64 = 0.25 * std::f64::consts::LN_10;
/// That search stops at a step below this in ln λ (λ to 0.1 %, where the error is flat
/// to second order).
const NEWTON_TOLERANCE: f64 = 1e-3;
/// At most this many GCV evaluations in that search.
const NEWTON_ITERATIONS: usize = 60;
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
        Self::new_multi(len, dt_s, &[&h], band_hz)
    }

    /// As [`Self::new`], for several outputs of the same forcing, one transfer function
    /// each (in the order the measurements will be given to [`Self::run_outputs`]).
    pub fn new_multi(
        len: usize,
        dt_s: f64,
        h: &[&dyn Fn(f64) -> c64],
        band_hz: (f64, f64),
    ) -> Result<DeconvolutionPlan, SignalError> {
        Self::from_grid(len, dt_s, band_hz, |frequencies| {
            h.iter()
                .map(|h| frequencies.iter().map(|&f| h(f)).collect())
                .collect()
        })
    }

    /// As [`Self::new_multi`], with every output's transfer function evaluated at once
    /// on the plan's frequency grid by `h` (one value per grid frequency, per output):
    /// for transfer functions that are cheaper evaluated together (one model's FRFs,
    /// [`crate::response::Frf::eval_grid`]).
    pub fn from_grid(
        len: usize,
        dt_s: f64,
        band_hz: (f64, f64),
        h: impl FnOnce(&[f64]) -> Vec<Vec<c64>>,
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
        let h = h(&frequencies);
        if h.is_empty() {
            return Err(SignalError::Lengths(
                "a deconvolution needs at least one output".into(),
            ));
        }
        if let Some(bad) = h.iter().find(|h| h.len() != frequencies.len()) {
            return Err(SignalError::Lengths(format!(
                "a transfer function of {} values for a grid of {}",
                bad.len(),
                frequencies.len()
            )));
        }
        let h: Vec<Arc<[c64]>> = h.into_iter().map(Arc::from).collect();
        let band_bins: Vec<usize> = (0..frequencies.len())
            .filter(|&k| {
                let f = frequencies[k];
                f >= low && f <= high && h.iter().any(|hi| hi[k].norm_sqr() > 0.0)
            })
            .collect();
        if band_bins.is_empty() {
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
            weights: fft.bin_weights().into(),
            fft,
            dt_s,
            h,
            band_bins,
            noise_bins: noise_bins.into(),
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

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.h.len()
    }

    /// The (first output's) transfer function on the plan's bins.
    pub fn transfer(&self) -> &[c64] {
        &self.h[0]
    }

    /// The transfer function of output `i` on the plan's bins.
    pub fn transfer_of(&self, i: usize) -> &[c64] {
        &self.h[i]
    }

    /// Deconvolves `measured` (at most the plan's length; zero-padded), choosing λ by
    /// `lambda`; `noise_rms` is the measurement noise where known.
    pub fn run(
        &self,
        measured: &[f64],
        lambda: Lambda,
        noise_rms: Option<f64>,
    ) -> Result<Deconvolution, SignalError> {
        let noise = noise_rms.map(|s| vec![s]);
        self.run_outputs(&[measured], measured.len(), lambda, noise.as_deref())
    }

    /// Deconvolves one measurement per output (each at most the plan's length,
    /// zero-padded beyond). Only the first `recorded` samples are measured: a longer
    /// input is the record extended by the caller (its end treatment); the noise
    /// (`E|N_k|² = recorded·σ²`), the discrepancy target, the residual and the returned
    /// series count the recorded samples only. `noise_rms` gives σ per output where
    /// known; else it is estimated per output from the spectrum above the band.
    pub fn run_outputs(
        &self,
        measured: &[&[f64]],
        recorded: usize,
        lambda: Lambda,
        noise_rms: Option<&[f64]>,
    ) -> Result<Deconvolution, SignalError> {
        self.solve(measured, recorded, lambda, noise_rms, false)
    }

    /// What [`Self::run_outputs`] is expected to give on `noise_free` measurements
    /// carrying white noise of `noise_rms` per output: λ is chosen by `lambda` on the
    /// expected data (each bin's noise-free power plus the noise's `recorded·σ²`), the
    /// forcing is that of the noise-free data (its error is the regularization's bias
    /// and the model's), and `forcing_std` is the noise's standard deviation through the
    /// filter. The expected squared error of a recovered sample is the square of the
    /// bias plus `forcing_std²`.
    pub fn run_expected(
        &self,
        noise_free: &[&[f64]],
        recorded: usize,
        lambda: Lambda,
        noise_rms: &[f64],
    ) -> Result<Deconvolution, SignalError> {
        check_expected_noise(noise_rms)?;
        self.solve(noise_free, recorded, lambda, Some(noise_rms), true)
    }

    fn solve(
        &self,
        measured: &[&[f64]],
        recorded: usize,
        lambda: Lambda,
        noise_rms: Option<&[f64]>,
        expected: bool,
    ) -> Result<Deconvolution, SignalError> {
        let q = self.outputs();
        if measured.len() != q {
            return Err(SignalError::Lengths(format!(
                "{} measurements given to a plan of {q} outputs",
                measured.len()
            )));
        }
        if let Some(noise) = noise_rms {
            if noise.len() != q {
                return Err(SignalError::Lengths(format!(
                    "{} noise levels given for {q} outputs",
                    noise.len()
                )));
            }
        }
        for samples in measured {
            let m = samples.len();
            if m > self.len() {
                return Err(SignalError::Lengths(format!(
                    "a record of {m} samples does not fit a plan of {}",
                    self.len()
                )));
            }
            if m < recorded || recorded == 0 {
                return Err(SignalError::Lengths(format!(
                    "a measurement of {m} samples, with {recorded} recorded"
                )));
            }
            if let Some(index) = samples.iter().position(|v| !v.is_finite()) {
                return Err(SignalError::NonFinite { index });
            }
        }
        let m = recorded;
        let spectra: Vec<Vec<c64>> = measured.iter().map(|x| self.fft.forward(x)).collect();
        let chosen = self.choose(&spectra, m, lambda, noise_rms, expected);
        Ok(self.finish(measured, m, &spectra, chosen, lambda))
    }

    /// The half spectrum of a measurement (at most the plan's length, zero-padded), as
    /// [`Self::expected_forcing`] takes it.
    pub fn spectrum(&self, measured: &[f64]) -> Result<Vec<c64>, SignalError> {
        if measured.len() > self.len() {
            return Err(SignalError::Lengths(format!(
                "a record of {} samples does not fit a plan of {}",
                measured.len(),
                self.len()
            )));
        }
        Ok(self.fft.forward(measured))
    }

    /// The plan of some of the outputs (indices, in the order they will be given).
    pub fn subset(&self, outputs: &[usize]) -> Result<DeconvolutionPlan, SignalError> {
        if outputs.is_empty() || outputs.iter().any(|&i| i >= self.outputs()) {
            return Err(SignalError::Lengths(format!(
                "outputs {outputs:?} of a plan of {}",
                self.outputs()
            )));
        }
        let h: Vec<Arc<[c64]>> = outputs.iter().map(|&i| self.h[i].clone()).collect();
        let band_bins: Vec<usize> = self
            .band_bins
            .iter()
            .copied()
            .filter(|&k| h.iter().any(|hi| hi[k].norm_sqr() > 0.0))
            .collect();
        if band_bins.is_empty() {
            return Err(SignalError::Lengths(
                "the transfer function vanishes in the band".into(),
            ));
        }
        Ok(DeconvolutionPlan {
            fft: self.fft.clone(),
            dt_s: self.dt_s,
            h,
            band_bins,
            weights: self.weights.clone(),
            noise_bins: self.noise_bins.clone(),
        })
    }

    /// What [`Self::run_expected`] gives of the forcing alone, from the outputs' half
    /// spectra ([`Self::spectrum`] of each noise-free measurement): the forcing over the
    /// `recorded` samples, `forcing_std` and `lambda_relative`, without re-predicting
    /// the outputs.
    pub fn expected_forcing(
        &self,
        spectra: &[&[c64]],
        recorded: usize,
        lambda: Lambda,
        noise_rms: &[f64],
    ) -> Result<ExpectedForcing, SignalError> {
        let q = self.outputs();
        let bins = self.len() / 2 + 1;
        if spectra.len() != q || noise_rms.len() != q || spectra.iter().any(|s| s.len() != bins) {
            return Err(SignalError::Lengths(format!(
                "{} spectra and {} noise levels given to a plan of {q} outputs and {bins} bins",
                spectra.len(),
                noise_rms.len()
            )));
        }
        if recorded == 0 || recorded > self.len() {
            return Err(SignalError::Lengths(format!(
                "{recorded} recorded samples for a plan of {}",
                self.len()
            )));
        }
        check_expected_noise(noise_rms)?;
        let chosen = self.choose(spectra, recorded, lambda, Some(noise_rms), true);
        let (spectrum, forcing_std) =
            self.forcing_spectrum(&chosen.combined, &chosen.filter, recorded);
        let mut forcing = self.fft.inverse(&spectrum);
        forcing.truncate(recorded);
        Ok(ExpectedForcing {
            forcing,
            forcing_std,
            lambda_relative: chosen.lambda_relative,
        })
    }

    /// The noise levels, the outputs' weights and combination, and the filter λ makes.
    fn choose<S: AsRef<[c64]>>(
        &self,
        spectra: &[S],
        m: usize,
        lambda: Lambda,
        noise_rms: Option<&[f64]>,
        expected: bool,
    ) -> Chosen {
        let (sigmas, estimated) = match noise_rms {
            Some(sigma) => (sigma.to_vec(), false),
            None => (
                spectra
                    .iter()
                    .map(|s| self.estimate_noise(s.as_ref(), m))
                    .collect(),
                true,
            ),
        };
        let output_weights = output_weights(&sigmas);
        let combined = Combined::new(self, spectra, &output_weights, &sigmas, m, expected);
        let (filter, lambda_relative) = combined.filter(lambda, m, None);
        Chosen {
            sigmas,
            estimated,
            output_weights,
            combined,
            filter,
            lambda_relative,
        }
    }

    /// The forcing's half spectrum from the combined outputs and the filter, and the
    /// standard deviation of its noise over `m` recorded samples.
    fn forcing_spectrum(&self, combined: &Combined, filter: &[f64], m: usize) -> (Vec<c64>, f64) {
        let mut forcing_spectrum = vec![c64::new(0.0, 0.0); self.len() / 2 + 1];
        let (in_band, std) = combined.forcing(filter, m);
        for (&k, t) in self.band_bins.iter().zip(in_band) {
            forcing_spectrum[k] = t;
        }
        (forcing_spectrum, std)
    }

    /// The plan's in-band bins (indices into the half spectrum), ascending.
    pub fn band_bins(&self) -> &[usize] {
        &self.band_bins
    }

    /// The frequency of each in-band bin, Hz.
    pub fn band_frequencies_hz(&self) -> Vec<f64> {
        let frequencies = self.fft.frequencies_hz(self.dt_s);
        self.band_bins.iter().map(|&k| frequencies[k]).collect()
    }

    /// The residual no λ changes (outside the band) of one output's noise-free half
    /// spectrum ([`Self::spectrum`]) expected with white noise of `noise_rms`: what
    /// [`Self::in_band`] is given beside the in-band data.
    pub fn outside_residual(
        &self,
        spectrum: &[c64],
        recorded: usize,
        noise_rms: f64,
    ) -> Result<f64, SignalError> {
        self.check_single(recorded, noise_rms)?;
        if spectrum.len() != self.len() / 2 + 1 {
            return Err(SignalError::Lengths(format!(
                "a spectrum of {} bins for a plan of {}",
                spectrum.len(),
                self.len() / 2 + 1
            )));
        }
        let combined = Combined::new(self, &[spectrum], &[1.0], &[noise_rms], recorded, true);
        Ok(combined.data.fixed_residual)
    }

    /// [`Self::expected_forcing`] of a one-output plan posed on the in-band bins alone,
    /// for records of `recorded` samples with white noise of `noise_rms` and the
    /// residual `outside_residual` outside the band ([`Self::outside_residual`], which
    /// no λ changes): what does not change with the in-band data, planned once for many
    /// records' ([`InBand::expected`]), so no record is transformed.
    pub fn in_band(
        &self,
        outside_residual: f64,
        recorded: usize,
        noise_rms: f64,
    ) -> Result<InBand, SignalError> {
        self.check_single(recorded, noise_rms)?;
        let h = &self.h[0];
        let power: Arc<[f64]> = self.band_bins.iter().map(|&k| h[k].norm_sqr()).collect();
        InBand {
            recorded,
            noise_power: 0.0,
            h_conj: self.band_bins.iter().map(|&k| h[k].conj()).collect(),
            forcing_noise: Arc::from([]),
            projected_noise: Arc::from([]),
            noise_variance: 0.0,
            len: self.len() as f64,
            scale: power.iter().copied().fold(0.0, f64::max),
            bin_weights: self.band_bins.iter().map(|&k| self.weights[k]).collect(),
            fixed_residual: 0.0,
            power,
        }
        .with_noise(outside_residual, noise_rms)
    }

    /// A one-output plan, a recorded length it can hold and a usable noise level.
    fn check_single(&self, recorded: usize, noise_rms: f64) -> Result<(), SignalError> {
        if self.outputs() != 1 {
            return Err(SignalError::Lengths(format!(
                "a plan of {} outputs: the in-band form takes one",
                self.outputs()
            )));
        }
        if recorded == 0 || recorded > self.len() {
            return Err(SignalError::Lengths(format!(
                "{recorded} recorded samples for a plan of {}",
                self.len()
            )));
        }
        check_expected_noise(&[noise_rms])
    }

    /// σ from the median power of the noise bins: `|N_k|²` is exponential with mean
    /// `m σ²`, so its median is `m σ² ln 2`.
    fn estimate_noise(&self, spectrum: &[c64], m: usize) -> f64 {
        let mut power: Vec<f64> = self
            .noise_bins
            .iter()
            .map(|&k| spectrum[k].norm_sqr())
            .collect();
        let middle = power.len() / 2;
        let (_, median, _) = power.select_nth_unstable_by(middle, f64::total_cmp);
        (*median / (m as f64 * std::f64::consts::LN_2)).sqrt()
    }

    fn finish(
        &self,
        measured: &[&[f64]],
        m: usize,
        spectra: &[Vec<c64>],
        chosen: Chosen,
        lambda: Lambda,
    ) -> Deconvolution {
        let Chosen {
            sigmas,
            estimated,
            output_weights,
            combined,
            filter,
            lambda_relative,
        } = chosen;
        debug_assert_eq!(spectra.len(), measured.len());
        let (forcing_spectrum, forcing_std) = self.forcing_spectrum(&combined, &filter, m);
        let mut forcing = self.fft.inverse(&forcing_spectrum);
        forcing.truncate(m);
        let mut combined_residual = vec![0.0; m];
        let mut residual_rms_outputs = Vec::with_capacity(measured.len());
        let predicted_outputs: Vec<Vec<f64>> = self
            .h
            .iter()
            .zip(measured)
            .zip(&output_weights)
            .map(|((h, x), w)| {
                let spectrum: Vec<c64> = forcing_spectrum
                    .iter()
                    .zip(h.iter())
                    .map(|(t, h)| t * h)
                    .collect();
                let mut predicted = self.fft.inverse(&spectrum);
                predicted.truncate(m);
                let mut squares = 0.0;
                for ((r, p), a) in combined_residual.iter_mut().zip(&predicted).zip(x.iter()) {
                    *r += w * (a - p);
                    squares += (a - p).powi(2);
                }
                residual_rms_outputs.push((squares / m as f64).sqrt());
                predicted
            })
            .collect();
        let trace: f64 = self
            .band_bins
            .iter()
            .zip(&filter)
            .map(|(&k, f)| self.weights[k] * f)
            .sum();
        Deconvolution {
            forcing,
            predicted: predicted_outputs[0].clone(),
            predicted_outputs,
            criterion: lambda.name(),
            lambda_relative,
            residual_rms: (combined_residual.iter().map(|r| r * r).sum::<f64>() / m as f64).sqrt(),
            residual_rms_outputs,
            noise_rms: combined.noise_variance.sqrt(),
            noise_rms_outputs: sigmas,
            output_weights,
            noise_estimated: estimated,
            forcing_std,
            effective_dof: trace,
            filter,
        }
    }

    /// The forcing that `measured` (one series per output, the first `recorded`
    /// samples measured) gives through the filter of `done`, a deconvolution made by
    /// this plan: the same λ, the same output weights. Linear in `measured`: measurement
    /// noise alone gives a realization of the forcing's noise part.
    pub fn filter_outputs(
        &self,
        measured: &[&[f64]],
        recorded: usize,
        done: &Deconvolution,
    ) -> Result<Vec<f64>, SignalError> {
        let q = self.outputs();
        if measured.len() != q
            || done.output_weights.len() != q
            || done.filter.len() != self.band_bins.len()
        {
            return Err(SignalError::Lengths(format!(
                "{} measurements and a deconvolution of {} outputs and {} filter bins given to a plan of {q} outputs and {} bins",
                measured.len(),
                done.output_weights.len(),
                done.filter.len(),
                self.band_bins.len()
            )));
        }
        if measured
            .iter()
            .any(|x| x.len() > self.len() || x.len() < recorded)
            || recorded == 0
        {
            return Err(SignalError::Lengths(format!(
                "measurements of {recorded} recorded samples for a plan of {}",
                self.len()
            )));
        }
        let spectra: Vec<Vec<c64>> = measured.iter().map(|x| self.fft.forward(x)).collect();
        let combined = Combined::new(
            self,
            &spectra,
            &done.output_weights,
            &done.noise_rms_outputs,
            recorded,
            false,
        );
        let (forcing_spectrum, _) = self.forcing_spectrum(&combined, &done.filter, recorded);
        let mut forcing = self.fft.inverse(&forcing_spectrum);
        forcing.truncate(recorded);
        Ok(forcing)
    }
}

/// The noise levels an expected deconvolution is given: each finite and positive.
fn check_expected_noise(noise_rms: &[f64]) -> Result<(), SignalError> {
    match noise_rms.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        Some(bad) => Err(SignalError::Value {
            what: "the expected noise level".into(),
            value: *bad,
            requirement: "finite and positive",
        }),
        None => Ok(()),
    }
}

/// Least-squares weights `∝ 1/σ²`, summing to 1 (equal when a σ is zero or all are).
fn output_weights(sigmas: &[f64]) -> Vec<f64> {
    let q = sigmas.len() as f64;
    if sigmas.iter().any(|s| !(*s > 0.0 && s.is_finite())) {
        return vec![1.0 / q; sigmas.len()];
    }
    let total: f64 = sigmas.iter().map(|s| 1.0 / (s * s)).sum();
    sigmas.iter().map(|s| 1.0 / (s * s) / total).collect()
}

/// The outputs combined per in-band bin: `P = Σ w|H|²`, `B = Σ w H* A`, the noise of
/// the combination, and the λ-criteria data.
struct Combined {
    cross: Vec<c64>,
    /// `m Σ w² |H|² σ²` per in-band bin: the noise power of `B`.
    forcing_noise: Arc<[f64]>,
    /// The noise power of the projected data `|B|²/P`: `forcing_noise / P`.
    projected_noise: Arc<[f64]>,
    /// `Σ w² σ²`: the noise variance of the weighted combination `Σ w a`.
    noise_variance: f64,
    data: SpectralData,
}

impl Combined {
    fn new<S: AsRef<[c64]>>(
        plan: &DeconvolutionPlan,
        spectra: &[S],
        w: &[f64],
        sigmas: &[f64],
        m: usize,
        expected: bool,
    ) -> Combined {
        let spectra: Vec<&[c64]> = spectra.iter().map(|s| s.as_ref()).collect();
        let nb = plan.band_bins.len();
        let zero = c64::new(0.0, 0.0);
        let mut power = vec![0.0; nb];
        let mut cross = vec![zero; nb];
        let mut forcing_noise = vec![0.0; nb];
        let mut projected = vec![0.0; nb];
        let mut in_band = vec![false; spectra[0].len()];
        let mut fixed = 0.0;
        let single = spectra.len() == 1;
        for (j, &k) in plan.band_bins.iter().enumerate() {
            in_band[k] = true;
            let (mut p, mut b, mut sum, mut noise) = (0.0, zero, zero, 0.0);
            for i in 0..spectra.len() {
                let h = plan.h[i][k];
                let a = spectra[i][k];
                let h2 = h.norm_sqr();
                p += w[i] * h2;
                b += h.conj() * a * w[i];
                sum += a * w[i];
                noise += w[i] * w[i] * h2 * sigmas[i] * sigmas[i];
            }
            power[j] = p;
            cross[j] = b;
            forcing_noise[j] = m as f64 * noise;
            if p > 0.0 {
                // One output: |B|²/P is |A|² exactly (no round-off residue).
                projected[j] = if single {
                    spectra[0][k].norm_sqr()
                } else {
                    b.norm_sqr() / p
                };
            } else {
                fixed += plan.weights[k] * sum.norm_sqr();
            }
        }
        // Outside the band the residual is the data whatever λ is: that of the
        // weighted sum, the combination the criteria judge.
        for (k, &inside) in in_band.iter().enumerate() {
            if !inside {
                let sum: c64 = (0..spectra.len()).map(|i| spectra[i][k] * w[i]).sum();
                fixed += plan.weights[k] * sum.norm_sqr();
            }
        }
        let projected_noise: Vec<f64> = forcing_noise
            .iter()
            .zip(&power)
            .map(|(n, p)| if *p > 0.0 { n / p } else { 0.0 })
            .collect();
        let noise_variance: f64 = w.iter().zip(sigmas).map(|(w, s)| w * w * s * s).sum();
        if expected {
            // The noise's expected power: in the projected data, and, in the residual no
            // λ changes, that of the weighted sum `m Σ w²σ²` in every bin outside the
            // band (or where no H reaches).
            for (d, n) in projected.iter_mut().zip(&projected_noise) {
                *d += n;
            }
            let outside: f64 = (0..spectra[0].len())
                .filter(|&k| !in_band[k])
                .map(|k| plan.weights[k])
                .sum::<f64>()
                + plan
                    .band_bins
                    .iter()
                    .zip(&power)
                    .filter(|(_, p)| **p == 0.0)
                    .map(|(&k, _)| plan.weights[k])
                    .sum::<f64>();
            fixed += outside * m as f64 * noise_variance;
        }
        let bin_weights: Vec<f64> = plan.band_bins.iter().map(|&k| plan.weights[k]).collect();
        let scale = power.iter().copied().fold(0.0, f64::max);
        Combined {
            cross,
            forcing_noise: forcing_noise.into(),
            projected_noise: projected_noise.into(),
            noise_variance,
            data: SpectralData {
                len: plan.len() as f64,
                power: power.into(),
                projected,
                bin_weights: bin_weights.into(),
                fixed_residual: fixed,
                scale,
            },
        }
    }
}

impl Combined {
    /// The filter factors on the in-band bins that `lambda` chooses, and λ relative to
    /// `max P`; `near` starts a GCV search there instead of the whole grid.
    fn filter(&self, lambda: Lambda, m: usize, near: Option<f64>) -> (Vec<f64>, f64) {
        let data = &self.data;
        let scale = data.scale;
        let chosen = |l: f64| (data.tikhonov(l), l / scale);
        match lambda {
            Lambda::Relative(value) => (data.tikhonov(value * scale), value),
            Lambda::Gcv => chosen(match near {
                Some(relative) => data.minimize_gcv_near(relative * scale),
                None => data.minimize_gcv(),
            }),
            Lambda::LCurve => chosen(data.l_curve_corner()),
            Lambda::Discrepancy => chosen(data.discrepancy(m as f64 * self.noise_variance)),
            Lambda::Wiener => data.wiener(&self.projected_noise),
        }
    }

    /// The forcing on the in-band bins through `filter`, and the standard deviation of
    /// its noise over `m` recorded samples.
    fn forcing(&self, filter: &[f64], m: usize) -> (Vec<c64>, f64) {
        let data = &self.data;
        // Noise variance of the forcing (per unit time-domain sample, by Parseval).
        let mut variance = 0.0;
        let forcing: Vec<c64> = (0..data.power.len())
            .map(|j| {
                let p = data.power[j];
                if filter[j] == 0.0 || p == 0.0 {
                    return c64::new(0.0, 0.0);
                }
                // var T_k = (f/P)² · (noise power of B), spread over the m samples.
                let gain = filter[j] / p;
                variance += data.bin_weights[j] * gain * gain * self.forcing_noise[j];
                self.cross[j] * gain
            })
            .collect();
        (forcing, (variance / (m as f64 * data.len)).sqrt())
    }
}

/// [`SpectralData::norm_sums`] compiled for the machine's widest vectors.
struct Norms<'a> {
    data: &'a SpectralData,
    lambda: f64,
}

impl pulp::WithSimd for Norms<'_> {
    type Output = [f64; 3];

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> [f64; 3] {
        self.data.norm_sums(self.lambda)
    }
}

/// [`SpectralData::gcv_sums`] compiled for the machine's widest vectors.
struct GcvSums<'a> {
    data: &'a SpectralData,
    lambda: f64,
}

impl pulp::WithSimd for GcvSums<'_> {
    type Output = [f64; 6];

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> [f64; 6] {
        self.data.gcv_sums(self.lambda)
    }
}

/// The λ criteria on the in-band bins: `P = Σ w|H|²`, the projected data power
/// `|B|²/P` (`|A|²` for one output), the bin weights, and the residual that no λ
/// changes (outside the band). With several outputs the criteria judge the reduced
/// problem, the sufficient statistic `B/√P` (for outputs that share a transfer function,
/// their weighted mean): what the outputs disagree on (noise, motion the model does not
/// have, such as lateral bending that cancels between channels) no λ can fit, and it
/// must not push λ up.
struct SpectralData {
    len: f64,
    power: Arc<[f64]>,
    projected: Vec<f64>,
    bin_weights: Arc<[f64]>,
    fixed_residual: f64,
    /// `max P` over the band: λ is given relative to it.
    scale: f64,
}

impl SpectralData {
    /// Tikhonov filter factors `P/(P + λ)` on the in-band bins.
    fn tikhonov(&self, lambda: f64) -> Vec<f64> {
        self.power
            .iter()
            .map(|&p| if p > 0.0 { p / (p + lambda) } else { 0.0 })
            .collect()
    }

    /// (‖residual‖², ‖solution‖², Σ w f) for a λ, by Parseval on the half spectrum.
    fn norms(&self, lambda: f64) -> (f64, f64, f64) {
        let [residual, solution, trace] = pulp::Arch::new().dispatch(Norms { data: self, lambda });
        (
            (residual + self.fixed_residual) / self.len,
            solution / self.len,
            trace,
        )
    }

    /// The sums of [`Self::norms`] ([`Self::lane_sums`]: the searches evaluate it over
    /// every in-band bin many times).
    #[inline(always)]
    fn norm_sums(&self, lambda: f64) -> [f64; 3] {
        self.lane_sums::<8, 3>(|p, d, w| {
            // 1 − f = λ/(P + λ); f = P/(P + λ).
            let inverse = 1.0 / (p + lambda);
            let f = p * inverse;
            let g = lambda * inverse;
            [w * g * g * d, w * f * inverse * d, w * f]
        })
    }

    /// Σ over the in-band bins of `K` terms, `term(P, d, w)` giving one bin's: added in
    /// `L` lanes of interleaved bins and the lanes summed at the end, so that the loop
    /// vectorizes.
    #[inline(always)]
    fn lane_sums<const L: usize, const K: usize>(
        &self,
        term: impl Fn(f64, f64, f64) -> [f64; K],
    ) -> [f64; K] {
        let mut sums = [[0.0; L]; K];
        let mut add = |lane: usize, p: f64, d: f64, w: f64| {
            for (sum, value) in sums.iter_mut().zip(term(p, d, w)) {
                sum[lane] += value;
            }
        };
        let chunks = self.power.len() / L * L;
        for start in (0..chunks).step_by(L) {
            let (p, d, w) = (
                &self.power[start..start + L],
                &self.projected[start..start + L],
                &self.bin_weights[start..start + L],
            );
            for lane in 0..L {
                add(lane, p[lane], d[lane], w[lane]);
            }
        }
        for j in chunks..self.power.len() {
            add(0, self.power[j], self.projected[j], self.bin_weights[j]);
        }
        sums.map(|lanes| lanes.iter().sum::<f64>())
    }

    /// Generalized cross-validation `(‖r‖²/n) / (1 − tr/n)²`, `n` the padded length.
    fn gcv(&self, lambda: f64) -> f64 {
        let (residual, _, trace) = self.norms(lambda);
        residual / (1.0 - trace / self.len).powi(2)
    }

    fn grid(&self, points: usize) -> Vec<f64> {
        let (lo, hi) = (LAMBDA_MIN.log10(), LAMBDA_MAX.log10());
        (0..points)
            .map(|i| self.scale * 10f64.powf(lo + (hi - lo) * i as f64 / (points - 1) as f64))
            .collect()
    }

    /// The grid minimum of GCV, refined by golden-section search between its neighbours.
    fn minimize_gcv(&self) -> f64 {
        let grid = self.grid(GCV_GRID_POINTS);
        let values: Vec<f64> = grid.iter().map(|&l| self.gcv(l)).collect();
        let best = (0..grid.len())
            .min_by(|&a, &b| values[a].total_cmp(&values[b]))
            .unwrap_or(0);
        self.golden(
            grid[best.saturating_sub(1)].ln(),
            grid[(best + 1).min(grid.len() - 1)].ln(),
            40,
        )
        .exp()
    }

    /// The GCV minimum searched from `lambda`: the nearest one downhill, by Newton's
    /// method on ln GCV in ln λ (its exact derivatives, [`Self::gcv_log_derivatives`]),
    /// each step at most [`NEWTON_MAX_STEP`], halved while it does not lower GCV,
    /// until a step is below [`NEWTON_TOLERANCE`]; within the grid's range.
    fn minimize_gcv_near(&self, lambda: f64) -> f64 {
        let (floor, ceiling) = (
            (self.scale * LAMBDA_MIN).ln(),
            (self.scale * LAMBDA_MAX).ln(),
        );
        let mut u = lambda.ln().clamp(floor, ceiling);
        let mut at = self.gcv_log_derivatives(u.exp());
        let mut limit = NEWTON_MAX_STEP;
        for _ in 0..NEWTON_ITERATIONS {
            let [_, slope, curvature] = at;
            let newton = if curvature > 0.0 {
                -slope / curvature
            } else {
                -slope.signum() * limit
            };
            if !newton.is_finite() {
                break;
            }
            let next = (u + newton.clamp(-limit, limit)).clamp(floor, ceiling);
            if (next - u).abs() < NEWTON_TOLERANCE {
                break;
            }
            let trial = self.gcv_log_derivatives(next.exp());
            if trial[0] <= at[0] {
                (u, at, limit) = (next, trial, NEWTON_MAX_STEP);
            } else {
                limit = 0.5 * (next - u).abs();
            }
        }
        u.exp()
    }

    /// ln GCV (up to a constant) and its first and second derivatives in ln λ, from
    /// `R = r₀ + Σ w g² d`, `T = Σ w f` (`f = P/(P + λ)`, `g = 1 − f`, `dg/du = fg`,
    /// `df/du = −fg` for `u = ln λ`): `ln GCV = ln R − 2 ln(n − T)`.
    fn gcv_log_derivatives(&self, lambda: f64) -> [f64; 3] {
        let [r, r1, r2, t, t1, t2] = pulp::Arch::new().dispatch(GcvSums { data: self, lambda });
        let r = r + self.fixed_residual;
        let free = self.len - t;
        [
            r.ln() - 2.0 * free.ln(),
            r1 / r + 2.0 * t1 / free,
            r2 / r - (r1 / r).powi(2) + 2.0 * t2 / free + 2.0 * (t1 / free).powi(2),
        ]
    }

    /// The sums of [`Self::gcv_log_derivatives`]: `Σ w g² d` and its two derivatives
    /// in ln λ, `Σ w f` and its two ([`Self::lane_sums`]).
    #[inline(always)]
    fn gcv_sums(&self, lambda: f64) -> [f64; 6] {
        self.lane_sums::<4, 6>(|p, d, w| {
            let inverse = 1.0 / (p + lambda);
            let f = p * inverse;
            let g = lambda * inverse;
            let residual = w * g * g * d;
            let trace = w * f;
            [
                residual,
                2.0 * residual * f,
                2.0 * residual * f * (2.0 * f - g),
                trace,
                -(trace * g),
                trace * g * (g - f),
            ]
        })
    }

    /// Golden-section search of GCV over `a..b` in log λ, `steps` steps; the middle of
    /// the last bracket.
    fn golden(&self, mut a: f64, mut b: f64, steps: usize) -> f64 {
        let ratio = 0.5 * (5f64.sqrt() - 1.0);
        let mut c = b - ratio * (b - a);
        let mut d = a + ratio * (b - a);
        let (mut fc, mut fd) = (self.gcv(c.exp()), self.gcv(d.exp()));
        for _ in 0..steps {
            if fc < fd {
                b = d;
                d = c;
                fd = fc;
                c = b - ratio * (b - a);
                fc = self.gcv(c.exp());
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + ratio * (b - a);
                fd = self.gcv(d.exp());
            }
        }
        0.5 * (a + b)
    }

    /// The λ of largest curvature of (log ‖r‖, log ‖x‖) along the grid.
    fn l_curve_corner(&self) -> f64 {
        let grid = self.grid(GRID_POINTS);
        let points: Vec<(f64, f64)> = grid
            .iter()
            .map(|&l| {
                let (r, x, _) = self.norms(l);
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
    fn discrepancy(&self, target: f64) -> f64 {
        let (mut lo, mut hi) = (
            (self.scale * LAMBDA_MIN).ln(),
            (self.scale * LAMBDA_MAX).ln(),
        );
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

    /// Wiener filter factors `P/(P + S_n/S_t)`. The forcing's power `S_t` is
    /// estimated from the data as the running median, over ±`WIENER_BINS` bins, of
    /// `(|B|²/P − S_n)/P` (a median, because that ratio is wild where `P` is small);
    /// `noise_power` is `S_n` per in-band bin. Returns the factors and the median λ
    /// over the band, relative to `max P`.
    fn wiener(&self, noise_power: &[f64]) -> (Vec<f64>, f64) {
        let bins = self.power.len();
        let raw: Vec<f64> = (0..bins)
            .map(|j| {
                let p = self.power[j];
                if p > 0.0 {
                    (self.projected[j] - noise_power[j]) / p
                } else {
                    f64::NAN
                }
            })
            .collect();
        let mut lambdas = Vec::new();
        let factors = (0..bins)
            .map(|j| {
                let p = self.power[j];
                if p == 0.0 {
                    return 0.0;
                }
                let mut window: Vec<f64> = raw
                    [j.saturating_sub(WIENER_BINS)..(j + WIENER_BINS + 1).min(bins)]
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
                let lambda = noise_power[j] / signal;
                lambdas.push(lambda);
                p / (p + lambda)
            })
            .collect();
        lambdas.sort_by(f64::total_cmp);
        let median = lambdas.get(lambdas.len() / 2).copied().unwrap_or(f64::NAN);
        (factors, median / self.scale)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A band of `|H|²` over eight decades, data `P·|T|² + noise` with `|T|²` falling
    /// off, and a residual outside the band.
    fn data() -> SpectralData {
        let bins = 2001;
        let power: Vec<f64> = (0..bins)
            .map(|j| {
                10f64.powf(-8.0 * j as f64 / bins as f64) * (1.0 + 0.5 * (0.05 * j as f64).sin())
            })
            .collect();
        let projected = power
            .iter()
            .enumerate()
            .map(|(j, p)| p / (1.0 + 1e-3 * j as f64).powi(4) + 1e-6)
            .collect();
        SpectralData {
            len: 16_000.0,
            scale: power.iter().copied().fold(0.0, f64::max),
            bin_weights: (0..bins).map(|j| if j == 0 { 1.0 } else { 2.0 }).collect(),
            fixed_residual: 5e-3,
            power: power.into(),
            projected,
        }
    }

    /// The derivatives against central differences of [`SpectralData::gcv`].
    #[test]
    fn gcv_log_derivatives_are_those_of_the_gcv() {
        let data = data();
        let h = 1e-4;
        for lambda in [1e-9, 1e-7, 1e-5, 1e-3] {
            let g = |u: f64| data.gcv(u.exp()).ln();
            let u = f64::ln(lambda);
            let [value, slope, curvature] = data.gcv_log_derivatives(lambda);
            let shift = g(u) - value;
            let slope_fd = (g(u + h) - g(u - h)) / (2.0 * h);
            let curvature_fd = (g(u + h) - 2.0 * g(u) + g(u - h)) / (h * h);
            assert!(
                (g(u + 0.3) - data.gcv_log_derivatives((u + 0.3).exp())[0] - shift).abs() < 1e-12
            );
            assert!(
                (slope - slope_fd).abs() < 1e-6 * (1.0 + slope.abs()),
                "{lambda}: {slope} against {slope_fd}"
            );
            assert!(
                (curvature - curvature_fd).abs() < 1e-4 * (1.0 + curvature.abs()),
                "{lambda}: {curvature} against {curvature_fd}"
            );
        }
    }

    /// From a decade either side, the search lands on the minimum of a dense scan.
    #[test]
    fn the_gcv_search_from_a_start_finds_the_scanned_minimum() {
        let data = data();
        let scan: Vec<f64> = (0..=40_000)
            .map(|i| (data.scale * 1e-12 * 10f64.powf(10.0 * i as f64 / 40_000.0)).ln())
            .collect();
        let best = scan
            .iter()
            .copied()
            .min_by(|a, b| data.gcv(a.exp()).total_cmp(&data.gcv(b.exp())))
            .unwrap();
        assert!(
            best > scan[0] && best < scan[scan.len() - 1],
            "the scan brackets it"
        );
        for start in [best - 2.3, best - 0.5, best, best + 0.7, best + 2.3] {
            let found = data.minimize_gcv_near(start.exp()).ln();
            assert!(
                (found - best).abs() < 2e-3,
                "from {start}: {found} against {best}"
            );
        }
    }
}
