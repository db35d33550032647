//! Test specifications from the maximax SRS of several flights: the maximum envelope or
//! a normal tolerance limit on the log of the SRS (P95/50 by default), a margin in dB,
//! and the straight-line (log-log) smoothing a test spec is written as.
//!
//! ## The tolerance limit
//!
//! At each frequency the n flight values are taken as samples of a lognormal variable:
//! with `m` and `s` the mean and sample standard deviation (divisor `n − 1`) of their
//! base-10 logarithms, the limit is `10^(m + k·s)`, `k` the exact one-sided normal
//! tolerance factor for coverage `p` (0.95) at confidence `γ` (0.50): the value that
//! `m + k·s` exceeds the population's `p` quantile with probability `γ`, that is
//! `k = t'_γ(n − 1, z_p·√n) / √n` with `t'_γ(ν, δ)` the `γ` quantile of the noncentral t
//! distribution (ν degrees of freedom, noncentrality δ), and `z_p` the standard normal
//! quantile ([`normal_tolerance_factor`]). It needs n ≥ 2; for one flight the statistic
//! is undefined and [`EnvelopeKind::Tolerance`] is refused ([`ShockError::TooFewFlights`]).
//! The tolerance limit is not forced above the maximum: with few flights it can lie
//! below it (n = 4: k ≈ 1.83).

use super::smooth::{smooth, LogLogLine, SmoothingOptions};
use super::ShockError;

/// How the flights are enveloped.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvelopeKind {
    /// The largest flight value at each frequency.
    Maximum,
    /// The normal tolerance limit on log10 of the SRS, `P(coverage)/(confidence)`.
    Tolerance { coverage: f64, confidence: f64 },
}

impl EnvelopeKind {
    /// P95/50: 95 % coverage at 50 % confidence.
    pub const P95_50: EnvelopeKind = EnvelopeKind::Tolerance {
        coverage: 0.95,
        confidence: 0.50,
    };

    /// From its name on a command line: `max` (`maximum`), `p95-50`, `p99-90`, or any
    /// `pβ/γ` or `pβ-γ` with β and γ in percent (`p97.5/50`).
    pub fn parse(text: &str) -> Option<EnvelopeKind> {
        let t = text.trim().to_ascii_lowercase();
        if t == "max" || t == "maximum" {
            return Some(EnvelopeKind::Maximum);
        }
        let (coverage, confidence) = t.strip_prefix('p')?.split_once(['/', '-'])?;
        let percent = |v: &str| {
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|p| *p > 0.0 && *p < 100.0)
                .map(|p| p / 100.0)
        };
        Some(EnvelopeKind::Tolerance {
            coverage: percent(coverage)?,
            confidence: percent(confidence)?,
        })
    }

    /// What the envelope is, in words: `maximum over flights`, or `P95/50 normal
    /// tolerance limit of log₁₀ SRS (lognormal)`.
    pub fn describe(&self) -> String {
        match self {
            EnvelopeKind::Maximum => "maximum over flights".into(),
            EnvelopeKind::Tolerance { .. } => format!(
                "{} normal tolerance limit of log₁₀ SRS (lognormal)",
                self.name()
            ),
        }
    }

    /// A short name: `maximum`, or `P95/50`.
    pub fn name(&self) -> String {
        match self {
            EnvelopeKind::Maximum => "maximum".into(),
            EnvelopeKind::Tolerance {
                coverage,
                confidence,
            } => format!("P{}/{}", coverage * 100.0, confidence * 100.0),
        }
    }
}

/// Options of a [`Specification`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecOptions {
    pub envelope: EnvelopeKind,
    /// Margin on the envelope, dB (20·log10 of the level ratio).
    pub margin_db: f64,
    pub smoothing: SmoothingOptions,
}

impl Default for SpecOptions {
    /// P95/50, +3 dB, the default smoothing.
    fn default() -> Self {
        SpecOptions {
            envelope: EnvelopeKind::P95_50,
            margin_db: 3.0,
            smoothing: SmoothingOptions::default(),
        }
    }
}

impl SpecOptions {
    /// Checks the options for `flights` flights, before any flight is processed: a finite
    /// margin, usable smoothing, and enough flights for the envelope.
    pub fn check(&self, flights: usize) -> Result<(), ShockError> {
        check_envelope(self.envelope, self.margin_db, flights)?;
        self.smoothing.check()
    }
}

/// A finite margin, and enough flights for a tolerance limit (its probabilities valid).
fn check_envelope(kind: EnvelopeKind, margin_db: f64, flights: usize) -> Result<(), ShockError> {
    if !margin_db.is_finite() {
        return Err(ShockError::BadMargin { margin_db });
    }
    if let EnvelopeKind::Tolerance {
        coverage,
        confidence,
    } = kind
    {
        check_tolerance_inputs(flights, coverage, confidence)?;
    }
    Ok(())
}

/// A test specification: the flights' envelope, the margin, and the straight-line spec.
/// Levels are in the unit of the flights' SRS (rad/s² for a field-joint angular
/// acceleration).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Specification {
    pub frequency_hz: Vec<f64>,
    /// Number of flights enveloped.
    pub flights: usize,
    /// The largest flight value at each frequency.
    pub maximum: Vec<f64>,
    /// The envelope chosen.
    pub kind: EnvelopeKind,
    /// Tolerance factor k (for [`EnvelopeKind::Tolerance`]).
    pub tolerance_factor: Option<f64>,
    /// The chosen envelope at each frequency.
    pub envelope: Vec<f64>,
    pub margin_db: f64,
    /// Envelope × margin at each frequency: what the line lies at or above.
    pub level: Vec<f64>,
    /// The straight-line spec (log-log), at or above `level` everywhere.
    pub line: LogLogLine,
}

/// The envelope of several flights' SRS at the same frequencies, with its margin: the
/// first stage of a specification (`beco envelope`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Envelope {
    pub frequency_hz: Vec<f64>,
    /// Number of flights enveloped.
    pub flights: usize,
    /// The largest flight value at each frequency.
    pub maximum: Vec<f64>,
    pub kind: EnvelopeKind,
    /// Tolerance factor k (for [`EnvelopeKind::Tolerance`]).
    pub tolerance_factor: Option<f64>,
    /// The chosen envelope at each frequency.
    pub envelope: Vec<f64>,
    pub margin_db: f64,
    /// Envelope × margin at each frequency.
    pub level: Vec<f64>,
}

impl Envelope {
    /// Envelopes the maximax SRS of each flight (`flights[i][j]` at `frequency_hz[j]`) and
    /// adds the margin.
    pub fn new(
        frequency_hz: &[f64],
        flights: &[Vec<f64>],
        kind: EnvelopeKind,
        margin_db: f64,
    ) -> Result<Envelope, ShockError> {
        check_envelope(kind, margin_db, flights.len().max(1))?;
        check_flights(frequency_hz, flights)?;
        let maximum = maximum_envelope(flights)?;
        let (envelope, tolerance_factor) = match kind {
            EnvelopeKind::Maximum => (maximum.clone(), None),
            EnvelopeKind::Tolerance {
                coverage,
                confidence,
            } => {
                let k = normal_tolerance_factor(flights.len(), coverage, confidence)?;
                (tolerance_limit_with(flights, k), Some(k))
            }
        };
        let gain = 10f64.powf(margin_db / 20.0);
        let level: Vec<f64> = envelope.iter().map(|v| v * gain).collect();
        Ok(Envelope {
            frequency_hz: frequency_hz.to_vec(),
            flights: flights.len(),
            maximum,
            kind,
            tolerance_factor,
            envelope,
            margin_db,
            level,
        })
    }
}

impl Specification {
    /// Envelopes the maximax SRS of each flight (`flights[i][j]` at `frequency_hz[j]`), adds
    /// the margin and smooths the result into straight lines.
    pub fn new(
        frequency_hz: &[f64],
        flights: &[Vec<f64>],
        options: &SpecOptions,
    ) -> Result<Specification, ShockError> {
        let envelope = Envelope::new(frequency_hz, flights, options.envelope, options.margin_db)?;
        let line = smooth(frequency_hz, &envelope.level, &options.smoothing)?;
        Ok(Specification::from_envelope(envelope, line))
    }

    /// An envelope and the straight-line spec drawn over it.
    pub fn from_envelope(envelope: Envelope, line: LogLogLine) -> Specification {
        Specification {
            frequency_hz: envelope.frequency_hz,
            flights: envelope.flights,
            maximum: envelope.maximum,
            kind: envelope.kind,
            tolerance_factor: envelope.tolerance_factor,
            envelope: envelope.envelope,
            margin_db: envelope.margin_db,
            level: envelope.level,
            line,
        }
    }

    /// The straight-line spec at each of the spec's frequencies.
    pub fn line_levels(&self) -> Vec<f64> {
        self.frequency_hz
            .iter()
            .map(|&f| self.line.eval(f))
            .collect()
    }
}

/// The largest value over flights at each frequency.
pub fn maximum_envelope(flights: &[Vec<f64>]) -> Result<Vec<f64>, ShockError> {
    let first = flights.first().ok_or(ShockError::TooFewFlights {
        count: 0,
        needed: 1,
    })?;
    check_lengths(flights, first.len())?;
    Ok((0..first.len())
        .map(|j| flights.iter().map(|f| f[j]).fold(f64::MIN, f64::max))
        .collect())
}

/// The normal tolerance limit `10^(m + k·s)` on log10 of the flights' values at each
/// frequency (see the module docs), for `coverage` at `confidence`.
pub fn tolerance_limit(
    flights: &[Vec<f64>],
    coverage: f64,
    confidence: f64,
) -> Result<Vec<f64>, ShockError> {
    let k = normal_tolerance_factor(flights.len(), coverage, confidence)?;
    check_lengths(flights, flights[0].len())?;
    check_positive(flights)?;
    Ok(tolerance_limit_with(flights, k))
}

fn tolerance_limit_with(flights: &[Vec<f64>], k: f64) -> Vec<f64> {
    let n = flights.len() as f64;
    (0..flights[0].len())
        .map(|j| {
            let logs: Vec<f64> = flights.iter().map(|f| f[j].log10()).collect();
            let mean = logs.iter().sum::<f64>() / n;
            let var = logs.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
            10f64.powf(mean + k * var.sqrt())
        })
        .collect()
}

fn check_flights(frequency_hz: &[f64], flights: &[Vec<f64>]) -> Result<(), ShockError> {
    if flights.is_empty() {
        return Err(ShockError::TooFewFlights {
            count: 0,
            needed: 1,
        });
    }
    check_lengths(flights, frequency_hz.len())?;
    check_positive(flights)
}

fn check_lengths(flights: &[Vec<f64>], expected: usize) -> Result<(), ShockError> {
    match flights.iter().position(|f| f.len() != expected) {
        Some(flight) => Err(ShockError::FlightLength {
            flight,
            len: flights[flight].len(),
            expected,
        }),
        None => Ok(()),
    }
}

fn check_positive(flights: &[Vec<f64>]) -> Result<(), ShockError> {
    for (flight, values) in flights.iter().enumerate() {
        if let Some((index, &value)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(ShockError::BadFlightLevel {
                flight,
                index,
                value,
            });
        }
    }
    Ok(())
}

/// Probabilities strictly inside (0, 1), and from 2 to [`MAX_TOLERANCE_SAMPLES`] samples.
fn check_tolerance_inputs(n: usize, coverage: f64, confidence: f64) -> Result<(), ShockError> {
    for (name, value) in [("coverage", coverage), ("confidence", confidence)] {
        if !(value > 0.0 && value < 1.0) {
            return Err(ShockError::BadProbability { name, value });
        }
    }
    if n < 2 {
        return Err(ShockError::TooFewFlights {
            count: n,
            needed: 2,
        });
    }
    if n > MAX_TOLERANCE_SAMPLES {
        return Err(ShockError::TooManyFlights {
            count: n,
            limit: MAX_TOLERANCE_SAMPLES,
        });
    }
    Ok(())
}

/// Most samples a tolerance factor is computed for.
pub const MAX_TOLERANCE_SAMPLES: usize = 100_000;

/// The exact one-sided normal tolerance factor `k` for `n` samples: `m + k·s` lies above
/// the `coverage` quantile of the population with probability `confidence`.
/// `k = t'_γ(n − 1, z_p·√n)/√n`, the noncentral t quantile found by bisection on its
/// distribution function, `P(T ≤ t) = ∫₀^∞ Φ(t·x/√ν − δ) f_χν(x) dx` (χ density with ν
/// degrees of freedom), integrated by Simpson's rule; Φ is good to about 10⁻⁷ relative,
/// so k is good to about six digits.
pub fn normal_tolerance_factor(
    n: usize,
    coverage: f64,
    confidence: f64,
) -> Result<f64, ShockError> {
    check_tolerance_inputs(n, coverage, confidence)?;
    let root_n = (n as f64).sqrt();
    let t = noncentral_t_quantile(confidence, n - 1, normal_quantile(coverage) * root_n);
    Ok(t / root_n)
}

/// The `prob` quantile of the noncentral t distribution, by bracketing and bisection.
fn noncentral_t_quantile(prob: f64, nu: usize, delta: f64) -> f64 {
    let cdf = |t: f64| noncentral_t_cdf(t, nu, delta);
    let (mut lo, mut hi) = (-1.0f64, 1.0f64);
    while cdf(lo) > prob {
        lo *= 2.0;
    }
    while cdf(hi) < prob {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < prob {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi.abs().max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// `P(T ≤ t)` for `T = (Z + δ)/√(χ²_ν/ν)`: the expectation over `x = √χ²_ν` of
/// `Φ(t·x/√ν − δ)`, by Simpson's rule over the χ density's support (±12 about √ν).
fn noncentral_t_cdf(t: f64, nu: usize, delta: f64) -> f64 {
    const INTERVALS: usize = 4000;
    let nu_f = nu as f64;
    let lo = (nu_f.sqrt() - 12.0).max(0.0);
    let hi = nu_f.sqrt() + 12.0;
    let h = (hi - lo) / INTERVALS as f64;
    let log_norm = (nu_f / 2.0 - 1.0) * std::f64::consts::LN_2 + ln_gamma_half(nu);
    let integrand = |x: f64| {
        let density = if x > 0.0 {
            ((nu_f - 1.0) * x.ln() - 0.5 * x * x - log_norm).exp()
        } else if nu == 1 {
            (-log_norm).exp()
        } else {
            0.0
        };
        normal_cdf(t * x / nu_f.sqrt() - delta) * density
    };
    let sum: f64 = (0..=INTERVALS)
        .map(|i| {
            let weight = match i {
                0 => 1.0,
                i if i == INTERVALS => 1.0,
                i if i % 2 == 1 => 4.0,
                _ => 2.0,
            };
            weight * integrand(lo + i as f64 * h)
        })
        .sum();
    sum * h / 3.0
}

/// `ln Γ(ν/2)` for a whole ν ≥ 1, from Γ(1) = 1, Γ(1/2) = √π and Γ(x+1) = x·Γ(x).
fn ln_gamma_half(nu: usize) -> f64 {
    if nu % 2 == 0 {
        (1..nu / 2).map(|i| (i as f64).ln()).sum()
    } else {
        let start = 0.5 * std::f64::consts::PI.ln();
        start
            + (0..(nu - 1) / 2)
                .map(|j| (j as f64 + 0.5).ln())
                .sum::<f64>()
    }
}

/// The standard normal distribution function, `erfc(−x/√2)/2`.
pub(crate) fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// The standard normal quantile, by bisection on [`normal_cdf`].
pub(crate) fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-40.0, 40.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The complementary error function, Chebyshev fit of Numerical Recipes (`erfcc`),
/// relative error below 1.2·10⁻⁷ everywhere.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = [
        -1.26551223,
        1.00002368,
        0.37409196,
        0.09678418,
        -0.18628806,
        0.27886807,
        -1.13520398,
        1.48851587,
        -0.82215223,
        0.17087277,
    ]
    .iter()
    .rev()
    .fold(0.0, |acc, c| c + t * acc);
    let r = t * (-z * z + poly).exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_functions_match_known_values() {
        assert!((normal_cdf(1.959963985) - 0.975).abs() < 1e-7);
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_quantile(0.95) - 1.644853627).abs() < 1e-6);
        // ln Γ(5/2) = ln(3√π/4), ln Γ(3) = ln 2.
        assert!((ln_gamma_half(5) - (0.75 * std::f64::consts::PI.sqrt()).ln()).abs() < 1e-14);
        assert!((ln_gamma_half(6) - 2f64.ln()).abs() < 1e-14);
    }

    #[test]
    fn noncentral_t_with_zero_noncentrality_is_students_t() {
        // Student's t with 1 degree of freedom is Cauchy: P(T ≤ 1) = 3/4.
        assert!((noncentral_t_cdf(1.0, 1, 0.0) - 0.75).abs() < 1e-6);
        // t_{0.975}(10) = 2.228139.
        assert!((noncentral_t_cdf(2.228139, 10, 0.0) - 0.975).abs() < 1e-6);
    }
}
