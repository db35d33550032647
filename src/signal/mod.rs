//! Signal processing: real FFT plans, windows, and the regularized frequency-domain
//! deconvolution of [`deconvolve`].
//!
//! FFT convention (RustFFT's): the forward transform is unnormalized,
//! `X_k = Σ_n x_n e^{−2πikn/N}`; the inverse divides by `N` here, so a forward and an
//! inverse transform round-trip exactly. Real transforms keep bins `0..=N/2`, bin `k`
//! at `k/(N·dt)` Hz.

pub mod deconvolve;
pub mod identify;
pub mod window;

pub use window::tukey;

use faer::c64;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use std::sync::Arc;

/// Errors of signal processing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    #[error("{what} is {value}; it must be {requirement}")]
    Value {
        what: String,
        value: f64,
        requirement: &'static str,
    },
    #[error("{0}")]
    Lengths(String),
    #[error("the record has a non-finite sample at index {index}")]
    NonFinite { index: usize },
}

/// A forward and inverse real FFT of one length, planned once.
#[derive(Clone)]
pub struct RealFft {
    len: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
}

impl std::fmt::Debug for RealFft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RealFft({})", self.len)
    }
}

impl RealFft {
    pub fn new(len: usize) -> RealFft {
        let mut planner = RealFftPlanner::<f64>::new();
        RealFft {
            len,
            forward: planner.plan_fft_forward(len),
            inverse: planner.plan_fft_inverse(len),
        }
    }

    /// Transform length.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the length is zero.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of bins of the half spectrum, `N/2 + 1`.
    pub fn bins(&self) -> usize {
        self.len / 2 + 1
    }

    /// Forward transform of `x`, zero-padded (or truncated) to the plan's length.
    pub fn forward(&self, x: &[f64]) -> Vec<c64> {
        let mut input = vec![0.0; self.len];
        let used = x.len().min(self.len);
        input[..used].copy_from_slice(&x[..used]);
        let mut output = vec![c64::new(0.0, 0.0); self.bins()];
        self.forward
            .process(&mut input, &mut output)
            .expect("buffer lengths match the plan");
        output
    }

    /// Inverse transform of a half spectrum, normalized by `1/N`.
    pub fn inverse(&self, spectrum: &[c64]) -> Vec<f64> {
        let mut input = spectrum.to_vec();
        let mut output = vec![0.0; self.len];
        self.inverse_into(&mut input, &mut output, &mut Vec::new());
        output
    }

    /// [`Self::inverse`] of `spectrum` (a half spectrum, used as the transform's work
    /// space) into `output` (the plan's length), with `scratch` grown as needed: for
    /// many transforms that reuse the same buffers.
    pub fn inverse_into(&self, spectrum: &mut [c64], output: &mut [f64], scratch: &mut Vec<c64>) {
        // A real signal's DC and Nyquist bins are real; drop round-off imaginary parts.
        spectrum[0].im = 0.0;
        if self.len % 2 == 0 {
            let last = spectrum.len() - 1;
            spectrum[last].im = 0.0;
        }
        scratch.resize(self.inverse.get_scratch_len(), c64::new(0.0, 0.0));
        self.inverse
            .process_with_scratch(spectrum, output, scratch)
            .expect("buffer lengths match the plan");
        let scale = 1.0 / self.len as f64;
        output.iter_mut().for_each(|v| *v *= scale);
    }

    /// Frequency of each bin, Hz.
    pub fn frequencies_hz(&self, dt_s: f64) -> Vec<f64> {
        (0..self.bins())
            .map(|k| k as f64 / (self.len as f64 * dt_s))
            .collect()
    }

    /// Weight of each half-spectrum bin in a sum over the full spectrum (Parseval):
    /// 1 for DC (and Nyquist for even lengths), 2 for the others.
    pub fn bin_weights(&self) -> Vec<f64> {
        let bins = self.bins();
        (0..bins)
            .map(|k| {
                if k == 0 || (self.len % 2 == 0 && k == bins - 1) {
                    1.0
                } else {
                    2.0
                }
            })
            .collect()
    }
}

/// The smallest `2^a 3^b 5^c` not below `n` (fast FFT lengths).
pub fn fast_len(n: usize) -> usize {
    let mut best = n.max(1).next_power_of_two();
    let mut p5 = 1usize;
    while p5 < best {
        let mut p35 = p5;
        while p35 < best {
            let mut candidate = p35;
            while candidate < n {
                candidate *= 2;
            }
            best = best.min(candidate);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

/// A step-like history (one that ends at a level and stays there, as the BECO torque
/// does) restricted to a band: `x` extended by its final value over 8 record lengths
/// (rolled off by a raised cosine over the last half of the extension), with its
/// content outside `band_hz` removed; the record's part. Band-limiting a zero-padded
/// step would put Gibbs ringing at the record's end that is not in the history.
pub fn band_limited_step(x: &[f64], band_hz: (f64, f64), dt_s: f64) -> Vec<f64> {
    let m = x.len();
    if m == 0 {
        return Vec::new();
    }
    let padded = fast_len(9 * m);
    let last = x[m - 1];
    let extension = padded - m;
    let mut extended = x.to_vec();
    extended.resize(padded, last);
    window::roll_off(&mut extended[m..], extension / 2, extension);
    let fft = RealFft::new(padded);
    let mut spectrum = fft.forward(&extended);
    for (bin, f) in spectrum.iter_mut().zip(fft.frequencies_hz(dt_s)) {
        if f < band_hz.0 || f > band_hz.1 {
            *bin = c64::new(0.0, 0.0);
        }
    }
    let mut y = fft.inverse(&spectrum);
    y.truncate(m);
    y
}

/// The relative L2 error in a band of a recovered step-like history against the truth:
/// `‖x̂ − x_band‖ / ‖x_band‖` over the record, `x_band` from [`band_limited_step`]
/// (the recovered history has no content outside the band).
pub fn relative_band_error(estimate: &[f64], truth: &[f64], band_hz: (f64, f64), dt_s: f64) -> f64 {
    let reference = band_limited_step(truth, band_hz, dt_s);
    let error: f64 = estimate
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).powi(2))
        .sum();
    let norm: f64 = reference.iter().map(|b| b * b).sum();
    (error / norm).sqrt()
}

/// The relative L2 error in a band of the dynamic part of a recovered step-like history:
/// [`relative_band_error`] of the estimate and the truth each less `quasi_static` (the
/// step without its dynamics, e.g. [`crate::response::BecoTorque::ramp`]), the estimate
/// limited to the band as the truth is. With `band_hz` from the lowest frequency a
/// shock spectrum looks at, it is the error of what drives the spectrum, which the
/// whole-record error (dominated by the step) hides.
pub fn relative_dynamic_error(
    estimate: &[f64],
    truth: &[f64],
    quasi_static: &[f64],
    band_hz: (f64, f64),
    dt_s: f64,
) -> f64 {
    let less = |x: &[f64]| -> Vec<f64> { x.iter().zip(quasi_static).map(|(a, b)| a - b).collect() };
    let estimate = band_limited_step(&less(estimate), band_hz, dt_s);
    relative_band_error(&estimate, &less(truth), band_hz, dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_round_trip_and_parseval() {
        let x: Vec<f64> = (0..30).map(|n| ((n * 7 % 11) as f64 - 5.0) * 0.3).collect();
        let fft = RealFft::new(30);
        let spectrum = fft.forward(&x);
        let back = fft.inverse(&spectrum);
        for (a, b) in x.iter().zip(&back) {
            assert!((a - b).abs() < 1e-13);
        }
        let energy: f64 = x.iter().map(|v| v * v).sum();
        let spectral: f64 = spectrum
            .iter()
            .zip(fft.bin_weights())
            .map(|(c, w)| w * c.norm_sqr())
            .sum::<f64>()
            / 30.0;
        assert!((energy - spectral).abs() < 1e-10 * energy);
        // A plain DFT at one bin.
        let k = 4;
        let dft: c64 = x
            .iter()
            .enumerate()
            .map(|(n, v)| c64::from_polar(*v, -2.0 * std::f64::consts::PI * (k * n) as f64 / 30.0))
            .sum();
        assert!((dft - spectrum[k]).norm() < 1e-12);
    }

    #[test]
    fn the_dynamic_error_sees_the_pulsation_not_the_step() {
        // A ramp-down step with a 60 Hz burst on it; the estimate has the step exactly, a
        // burst 10 % too large and a 1 Hz drift (below the band). Band-limiting is linear,
        // so the dynamic error is 0.1 whatever the band does to the burst, and the drift
        // counts only by the little of it the record's end leaks into the band.
        let dt_s = 1.0 / 2000.0;
        let t = |n: usize| n as f64 * dt_s;
        let ramp: Vec<f64> = (0..3000).map(|n| -(t(n) / 0.1).min(1.0)).collect();
        let burst: Vec<f64> = (0..3000)
            .map(|n| 0.05 * (-t(n) / 0.05).exp() * (2.0 * std::f64::consts::PI * 60.0 * t(n)).sin())
            .collect();
        let truth: Vec<f64> = ramp.iter().zip(&burst).map(|(r, b)| r + b).collect();
        let estimate: Vec<f64> = (0..3000)
            .map(|n| ramp[n] + 1.1 * burst[n] + 0.01 * (2.0 * std::f64::consts::PI * t(n)).sin())
            .collect();
        let dynamic = relative_dynamic_error(&estimate, &truth, &ramp, (5.0, 200.0), dt_s);
        assert!((dynamic - 0.1).abs() < 0.01, "{dynamic}");
        // The whole-record error is the step's: far smaller.
        let whole = relative_band_error(&estimate, &truth, (0.0, 200.0), dt_s);
        assert!(whole < 0.3 * dynamic, "{whole}");
    }

    #[test]
    fn fast_lengths() {
        assert_eq!(fast_len(1000), 1000);
        assert_eq!(fast_len(1001), 1024);
        assert_eq!(fast_len(1025), 1080);
        assert_eq!(fast_len(7), 8);
    }
}
