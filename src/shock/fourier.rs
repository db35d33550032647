//! Fourier amplitude spectra of transients.

use super::ShockError;
use crate::signal::RealFft;

/// The amplitude spectrum of a record: `frequency_hz[k] = k/(N·dt)` for `k = 0..=N/2`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FourierSpectrum {
    pub frequency_hz: Vec<f64>,
    /// Amplitude, in the signal's unit.
    pub amplitude: Vec<f64>,
}

/// The DFT magnitude of `signal` (rectangular window: the whole transient, no taper, no
/// padding), scaled to amplitude: `2|X_k|/N`, and `|X_k|/N` at DC and (even `N`) at
/// Nyquist, so that a sine of amplitude A at a bin frequency reads A and a constant
/// reads its value.
pub fn fourier_amplitude(signal: &[f64], dt_s: f64) -> Result<FourierSpectrum, ShockError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(ShockError::BadTimeStep { dt_s });
    }
    if signal.len() < 2 {
        return Err(ShockError::TooShort { len: signal.len() });
    }
    if let Some((index, &value)) = signal.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ShockError::NonFinite { index, value });
    }
    let fft = RealFft::new(signal.len());
    let n = signal.len() as f64;
    let amplitude = fft
        .forward(signal)
        .iter()
        .zip(fft.bin_weights())
        .map(|(x, weight)| weight * x.norm() / n)
        .collect();
    Ok(FourierSpectrum {
        frequency_hz: fft.frequencies_hz(dt_s),
        amplitude,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn a_sine_at_a_bin_reads_its_amplitude() {
        let (n, dt) = (200usize, 1e-3);
        // 25 Hz is bin 5 of 200 samples at 1 kHz.
        let x: Vec<f64> = (0..n)
            .map(|k| 0.5 + 3.0 * (2.0 * PI * 25.0 * k as f64 * dt + 0.4).sin())
            .collect();
        let s = fourier_amplitude(&x, dt).unwrap();
        assert_eq!(s.frequency_hz.len(), 101);
        assert!((s.frequency_hz[5] - 25.0).abs() < 1e-12);
        assert!((s.amplitude[5] - 3.0).abs() < 1e-12);
        assert!((s.amplitude[0] - 0.5).abs() < 1e-12);
        assert!(s.amplitude[7] < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(
            fourier_amplitude(&[1.0], 1e-3),
            Err(ShockError::TooShort { len: 1 })
        ));
        assert!(matches!(
            fourier_amplitude(&[1.0, f64::NAN], 1e-3),
            Err(ShockError::NonFinite { index: 1, .. })
        ));
    }
}
