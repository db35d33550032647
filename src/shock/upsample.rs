//! Band-limited upsampling by FFT interpolation.

use crate::signal::{fast_len, RealFft};
use faer::c64;

/// `signal` upsampled by the integer `factor`: `(n − 1)·factor + 1` samples at
/// `dt/factor`, keeping the original samples where they were.
///
/// The record is zero-padded to at least twice its length (so that the periodic
/// interpolation does not wrap its end onto its start), transformed, its spectrum
/// placed in the low bins of a `factor` times longer one (an even length's Nyquist bin
/// split between ±Nyquist) and transformed back. The interpolant is the band-limited
/// one: exact for a signal with no content above the record's Nyquist frequency that
/// starts and ends at rest.
pub fn upsample(signal: &[f64], factor: usize) -> Vec<f64> {
    let n = signal.len();
    if factor <= 1 || n < 2 {
        return signal.to_vec();
    }
    let len = fast_len(2 * n);
    let spectrum = RealFft::new(len).forward(signal);
    let long = RealFft::new(len * factor);
    let mut wide = vec![c64::new(0.0, 0.0); long.bins()];
    wide[..spectrum.len()].copy_from_slice(&spectrum);
    if len % 2 == 0 {
        wide[len / 2] *= 0.5;
    }
    let scale = factor as f64;
    let mut out = long.inverse(&wide);
    out.truncate((n - 1) * factor + 1);
    out.iter_mut().for_each(|v| *v *= scale);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn keeps_the_samples_and_interpolates_a_band_limited_pulse() {
        // A Hann-windowed tone burst, well below Nyquist, starting and ending at rest.
        let (n, dt) = (400usize, 1e-3);
        let pulse = |t: f64| {
            let window = if (0.05..=0.35).contains(&t) {
                (PI * (t - 0.05) / 0.3).sin().powi(2)
            } else {
                0.0
            };
            window * (2.0 * PI * 60.0 * t).sin()
        };
        let x: Vec<f64> = (0..n).map(|k| pulse(k as f64 * dt)).collect();
        let y = upsample(&x, 4);
        assert_eq!(y.len(), (n - 1) * 4 + 1);
        for (k, v) in x.iter().enumerate() {
            assert!((y[4 * k] - v).abs() < 1e-12);
        }
        for (k, v) in y.iter().enumerate() {
            assert!((v - pulse(k as f64 * dt / 4.0)).abs() < 1e-3, "{k}");
        }
    }
}
