//! Anti-aliased decimation that keeps a free decay a free decay.
//!
//! A record sampled far above the band of interest puts every pole of the band near
//! `z = 1`, where the shift-invariance of a Hankel matrix resolves them poorly; the
//! identification works at a rate of about three times the band's upper edge instead.
//! The low-pass is a linear-phase FIR (Kaiser-windowed sinc), and only its *valid*
//! outputs are kept (every tap on a recorded sample): applied to `Σ R z^n` it gives
//! exactly `Σ G(z) R z^n`, the same poles, each amplitude scaled by the filter's gain at
//! its pole ([`Decimator::gain`]), so neither the poles nor (after that correction) the
//! amplitudes are biased by the filter.

use faer::c64;

/// Stopband attenuation of the low-pass, dB.
const ATTENUATION_DB: f64 = 100.0;
/// The band's upper edge as a fraction of the decimated rate: the passband ends there
/// and the transition runs to its mirror image about the decimated Nyquist frequency,
/// so what aliases lands above the band.
const PASSBAND_FRACTION: f64 = 0.35;

/// A decimation by an integer factor, its low-pass designed once.
#[derive(Debug, Clone)]
pub struct Decimator {
    factor: usize,
    taps: Vec<f64>,
}

impl Decimator {
    /// The decimation of a record sampled at `sample_rate_hz` whose band of interest
    /// ends at `band_high_hz`: the largest factor that keeps the band's edge below
    /// 0.35 of the new rate (1, no filter, when the record is not oversampled).
    pub fn new(sample_rate_hz: f64, band_high_hz: f64) -> Decimator {
        let ratio = sample_rate_hz * PASSBAND_FRACTION / band_high_hz;
        let factor = if ratio.is_finite() && ratio >= 2.0 {
            ratio.floor() as usize
        } else {
            1
        };
        if factor == 1 {
            return Decimator {
                factor,
                taps: vec![1.0],
            };
        }
        Decimator {
            factor,
            taps: kaiser_lowpass(factor),
        }
    }

    /// The decimation factor.
    pub fn factor(&self) -> usize {
        self.factor
    }

    /// Number of filter taps (odd).
    pub fn len(&self) -> usize {
        self.taps.len()
    }

    /// Whether the filter is the identity.
    pub fn is_empty(&self) -> bool {
        self.taps.len() <= 1
    }

    /// Delay of each output behind the first input sample it uses, in input samples:
    /// output `k` is centred on input sample `k·factor + delay()`.
    pub fn delay(&self) -> usize {
        (self.taps.len() - 1) / 2
    }

    /// How many decimated samples `samples` input samples give: the filter's valid
    /// outputs, every `factor`-th (0 when the input is shorter than the filter).
    pub fn output_count(&self, samples: usize) -> usize {
        let taps = self.taps.len();
        if samples < taps {
            return 0;
        }
        (samples - taps) / self.factor + 1
    }

    /// The times of the decimated samples of `samples` input samples taken every
    /// `dt_s`, s from the first input sample (each output at the input it is centred on).
    pub fn output_times_s(&self, samples: usize, dt_s: f64) -> Vec<f64> {
        (0..self.output_count(samples))
            .map(|k| (k * self.factor + self.delay()) as f64 * dt_s)
            .collect()
    }

    /// The decimated samples of `x`: the filter's valid outputs, every `factor`-th.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let taps = self.taps.len();
        (0..self.output_count(x.len()))
            .map(|k| {
                let window = &x[k * self.factor..k * self.factor + taps];
                // The taps are symmetric: no reversal needed.
                window.iter().zip(&self.taps).map(|(a, b)| a * b).sum()
            })
            .collect()
    }

    /// The filter's gain at the pole `z` of the input rate, referred to the centre tap:
    /// `G(z) = Σ_j h_j z^{c−j}` (`c` the delay). The decimated free decay of a mode
    /// `R z^n` is `G(z) R z^n` at the centre times.
    pub fn gain(&self, z: c64) -> c64 {
        let centre = self.delay() as i32;
        self.taps
            .iter()
            .enumerate()
            .map(|(j, h)| z.powi(centre - j as i32) * *h)
            .sum()
    }
}

/// A linear-phase low-pass for decimation by `factor`: cutoff at the decimated Nyquist
/// frequency, transition ±0.15 of the decimated rate about it, Kaiser window for
/// [`ATTENUATION_DB`], unit gain at DC.
fn kaiser_lowpass(factor: usize) -> Vec<f64> {
    let d = factor as f64;
    let transition_rad = 2.0 * std::f64::consts::PI * (1.0 - 2.0 * PASSBAND_FRACTION) / d;
    // Kaiser's formulas (Oppenheim & Schafer, 7.2).
    let beta = 0.1102 * (ATTENUATION_DB - 8.7);
    let order = ((ATTENUATION_DB - 8.0) / (2.285 * transition_rad)).ceil() as usize;
    let order = order + order % 2;
    let half = order as f64 / 2.0;
    let norm = bessel_i0(beta);
    let mut taps: Vec<f64> = (0..=order)
        .map(|j| {
            let x = (j as f64 - half) / d;
            let sinc = if x == 0.0 {
                1.0
            } else {
                (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
            };
            let r = (j as f64 - half) / half;
            sinc * bessel_i0(beta * (1.0 - r * r).max(0.0).sqrt()) / norm
        })
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= sum);
    taps
}

/// The modified Bessel function I₀ by its power series (converges for every argument
/// the Kaiser window uses, β ≤ 20, to round-off).
fn bessel_i0(x: f64) -> f64 {
    let quarter = x * x / 4.0;
    let (mut term, mut sum) = (1.0, 1.0);
    for k in 1..200 {
        term *= quarter / (k * k) as f64;
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bessel_matches_tabulated_values() {
        // Abramowitz & Stegun, Table 9.8: I0(1) = 1.266065878, I0(5) = 27.23987182.
        assert!((bessel_i0(1.0) - 1.266_065_878).abs() < 1e-9);
        assert!((bessel_i0(5.0) - 27.239_871_82).abs() < 1e-7);
    }

    #[test]
    fn passband_is_flat_and_stopband_is_down_100_db() {
        let decimator = Decimator::new(4000.0, 200.0);
        assert_eq!(decimator.factor(), 7);
        let rate = 4000.0;
        let response = |f_hz: f64| {
            decimator
                .gain(c64::from_polar(
                    1.0,
                    2.0 * std::f64::consts::PI * f_hz / rate,
                ))
                .norm()
        };
        for f in [0.0, 50.0, 120.0, 200.0] {
            assert!((response(f) - 1.0).abs() < 1e-4, "{f} Hz: {}", response(f));
        }
        let new_rate = rate / 7.0;
        for f in [new_rate - 200.0, new_rate, 1000.0, 1999.0] {
            assert!(response(f) < 2e-5, "{f} Hz: {}", response(f));
        }
    }

    #[test]
    fn a_damped_exponential_keeps_its_pole() {
        // x_n = Re(R z^n): the decimated samples are Re(G(z) R z^{k·D + c}).
        let rate = 4000.0;
        let decimator = Decimator::new(rate, 150.0);
        let z = c64::from_polar(
            (-0.02 * 2.0 * std::f64::consts::PI * 40.0 / rate).exp(),
            0.0628,
        );
        let r = c64::new(0.3, -1.1);
        let x: Vec<f64> = (0..3000).map(|n| (r * z.powi(n)).re).collect();
        let y = decimator.apply(&x);
        let (d, c) = (decimator.factor(), decimator.delay());
        let g = decimator.gain(z);
        for (k, v) in y.iter().enumerate() {
            let expected = (g * r * z.powi((k * d + c) as i32)).re;
            assert!((v - expected).abs() < 1e-12, "{k}: {v} vs {expected}");
        }
    }

    #[test]
    fn no_decimation_when_not_oversampled() {
        let decimator = Decimator::new(500.0, 150.0);
        assert_eq!(decimator.factor(), 1);
        assert_eq!(decimator.apply(&[1.0, 2.0]), vec![1.0, 2.0]);
    }
}
