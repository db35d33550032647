//! Shock response spectra (SRS) of base-excitation single-degree-of-freedom systems, and
//! Fourier amplitude spectra of transients.
//!
//! ## The SDOF and the spectra
//!
//! A mass on a spring and a viscous damper is driven by the acceleration `ÿ(t)` of its
//! base. With `z = x − y` the motion of the mass relative to the base,
//! `z̈ + 2ζω ż + ω² z = −ÿ`, `ω = 2π·frequency_hz`, `ζ = 1/(2Q)` (Q = 10 by default). The
//! spectra are the extremes over time, one value per natural frequency, of
//!
//! - **absolute acceleration** `ẍ = −(2ζω ż + ω² z)` ([`SrsType::AbsAcc`], the input's unit),
//! - **pseudo-velocity** `ω·z` ([`SrsType::PVel`], the input's unit × s),
//! - **relative displacement** `z` ([`SrsType::RelDisp`], the input's unit × s²).
//!
//! Each is given as *positive* (largest value), *negative* (magnitude of the most
//! negative value) and *maximax* (the larger of the two), over the *primary* interval
//! (the samples of the input) and the *residual* one (the free vibration after the last
//! sample, the input being zero from then on). The residual extremes are computed
//! exactly, in closed form, from the filter state at the last sample (the first positive
//! and negative peaks of the decaying free vibration), not by running on appended zeros.
//!
//! ## The filter
//!
//! Between samples the input is taken as linear (first-order hold): the recursion is the
//! ramp-invariant discretization of Smallwood (1981) and ISO 18431-4, written in state
//! form, `[z, ż]_{k+1} = Φ [z, ż]_k + g₀ ÿ_k + g₁ ÿ_{k+1}`, with `Φ`, `g₀`, `g₁` taken
//! from the exponential of the SDOF augmented by the input and its slope. It is exact at
//! the samples for a piecewise-linear input; it is the same filter as Smallwood's
//! second-order recursions for `ẍ` and `z`, in one state for all three spectra. The
//! system is at rest at the first sample.
//!
//! Peaks between samples are missed by up to `1 − cos(π/p)` at `p` points per cycle (4.9 %
//! at 10, 1.2 % at 20). When a frequency has fewer than [`SrsOptions::min_points_per_cycle`] points
//! per cycle the input is upsampled by an integer factor, by band-limited FFT
//! interpolation of the zero-padded record ([`upsample`]), or, with
//! [`SrsOptions::upsample`] off, the plan is refused.
//!
//! The inner loop runs over blocks of frequencies in structure-of-arrays form (every
//! frequency's state updated per sample, vectorized), blocks in parallel across cores.
//!
//! ## Test specifications and test transients
//!
//! [`Specification::new`] envelopes the maximax SRS of several flights at the same
//! frequencies ([`envelope`]: the maximum, or the P95/50 normal tolerance limit on the
//! log of the SRS), adds a margin (+3 dB by default) and smooths the result into the
//! straight lines on log-log axes a test spec is written as ([`smooth()`], at or above the
//! envelope everywhere, breakpoints listed). [`synthesize()`] builds a sum of wavelets whose
//! SRS meets the spec within a tolerance band (−1.5/+3 dB by default), at rest at both
//! ends, and reports its peaks, which [`Synthesis::check_limits`] compares with a
//! shaker's. `beco::plot::plot_spec` draws it all. Levels are in the unit of the signals the SRS
//! were taken of (rad/s² for a joint's angular acceleration); nothing assumes g.
//!
//! ```
//! use beco::shock::{self, SpecOptions, Specification, SrsOptions, SrsPlan, SynthesisOptions};
//!
//! let frequency_hz = shock::octave_frequencies(5.0, 100.0, 6)?;
//! // Each flight's maximax absolute-acceleration SRS (here: decaying sines, 1 kHz).
//! let plan = SrsPlan::new(&frequency_hz, 1e-3, &SrsOptions::default())?;
//! let flights = [20.0, 25.0, 30.0]
//!     .iter()
//!     .map(|&f| {
//!         let x: Vec<f64> = (0..1000)
//!             .map(|k| {
//!                 let t = k as f64 * 1e-3;
//!                 (-8.0 * t).exp() * (2.0 * std::f64::consts::PI * f * t).sin()
//!             })
//!             .collect();
//!         Ok(plan.run(&x)?.absacc.overall.maximax())
//!     })
//!     .collect::<Result<Vec<_>, shock::ShockError>>()?;
//! let spec = Specification::new(&frequency_hz, &flights, &SpecOptions::default())?;
//! for b in &spec.line.breakpoints {
//!     println!("{:8.2} Hz {:10.4}", b.frequency_hz, b.level);
//! }
//! let test = shock::synthesize(&frequency_hz, &spec.line_levels(), &SynthesisOptions::default())?;
//! assert!(test.within_band);
//! println!("peak {:.3}, after {} iterations", test.peak_accel, test.iterations);
//! # Ok::<(), shock::ShockError>(())
//! ```

pub mod envelope;
mod filter;
mod fourier;
pub mod smooth;
pub mod synthesize;
mod upsample;

pub use envelope::{
    maximum_envelope, normal_tolerance_factor, tolerance_limit, Envelope, EnvelopeKind,
    SpecOptions, Specification,
};
pub use fourier::{fourier_amplitude, FourierSpectrum};
pub use smooth::{band_of, smooth, smooth_through, Breakpoint, LogLogLine, SmoothingOptions};
pub use synthesize::{
    round_rate_hz, synthesize, Basis, LimitCheck, ShakerLimits, Synthesis, SynthesisOptions,
    Wavelet,
};
pub use upsample::upsample;

use crate::response::MAX_SAMPLES;

/// Errors of shock spectra.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShockError {
    #[error("time step {dt_s} s: it must be finite and positive")]
    BadTimeStep { dt_s: f64 },
    #[error("Q = {q}: it must be finite and above 0.5 (an underdamped system)")]
    BadQ { q: f64 },
    #[error("natural frequency {frequency_hz} Hz: it must be finite and positive")]
    BadFrequency { frequency_hz: f64 },
    #[error("no natural frequency given")]
    NoFrequencies,
    #[error("frequency range {fmin_hz} Hz to {fmax_hz} Hz: it needs 0 < fmin ≤ fmax, both finite")]
    BadRange { fmin_hz: f64, fmax_hz: f64 },
    #[error("{per_octave} frequencies per octave: it must be from 1 to {limit}")]
    BadOctave { per_octave: u32, limit: u32 },
    #[error("{count} natural frequencies; the limit is {limit}")]
    TooManyFrequencies { count: usize, limit: usize },
    #[error("minimum points per cycle {points}: it must be finite and at least 2")]
    BadPointsPerCycle { points: f64 },
    #[error(
        "{frequency_hz} Hz has {points_per_cycle:.3} points per cycle at the record's time step, \
         below the minimum {minimum}; allow upsampling, lower the highest frequency or the minimum"
    )]
    TooFewPointsPerCycle {
        frequency_hz: f64,
        points_per_cycle: f64,
        minimum: f64,
    },
    #[error("upsampling by {factor} would need {count} samples; the limit is {limit}")]
    TooManySamples {
        factor: usize,
        count: f64,
        limit: usize,
    },
    #[error("the signal has {len} sample(s); a spectrum needs at least 2")]
    TooShort { len: usize },
    #[error("sample {index} is {value}; samples must be finite")]
    NonFinite { index: usize, value: f64 },
    #[error("{count} flight(s) given; this needs at least {needed}")]
    TooFewFlights { count: usize, needed: usize },
    #[error("{count} flights; the limit is {limit}")]
    TooManyFlights { count: usize, limit: usize },
    #[error(
        "spectrum {flight} has {len} value(s) where {expected} (one per frequency) are needed"
    )]
    FlightLength {
        flight: usize,
        len: usize,
        expected: usize,
    },
    #[error("spectrum {flight}, value {index} is {value}; levels must be finite and positive")]
    BadFlightLevel {
        flight: usize,
        index: usize,
        value: f64,
    },
    #[error("{name} {value}: it must lie strictly between 0 and 1")]
    BadProbability { name: &'static str, value: f64 },
    #[error("margin {margin_db} dB: it must be finite")]
    BadMargin { margin_db: f64 },
    #[error(
        "frequency {index} ({frequency_hz} Hz) is not above the one before; frequencies must increase"
    )]
    UnsortedFrequencies { index: usize, frequency_hz: f64 },
    #[error(
        "smoothing with {max_segments} segment(s), lift up to {max_lift_db} dB in steps of \
         {step_db} dB: it needs at least one segment, a step above 0 and at most {limit} levels",
        limit = smooth::MAX_LEVELS
    )]
    BadSmoothing {
        max_segments: usize,
        max_lift_db: f64,
        step_db: f64,
    },
    #[error(
        "no straight-line spec of {segments} segment(s) with breakpoints at most {max_lift_db} dB \
         above the envelope lies above it; allow more segments or more lift"
    )]
    SmoothingInfeasible { segments: usize, max_lift_db: f64 },
    #[error(
        "transient duration {duration_s} s: it must be finite and at least the lowest \
         frequency's wavelet, {shortest_s} s"
    )]
    BadDuration { duration_s: f64, shortest_s: f64 },
    #[error("breakpoint {frequency_hz} Hz: {problem}")]
    BadBreakpoint { frequency_hz: f64, problem: String },
    #[error(
        "tolerance band {low_db}/+{high_db} dB with guard {guard_db} dB: it needs low < 0 < high, \
         both finite, and a guard ≥ 0 narrower than half the band"
    )]
    BadTolerance {
        low_db: f64,
        high_db: f64,
        guard_db: f64,
    },
    #[error(
        "synthesis with gain exponent {gain_exponent}, {points_per_cycle} points per cycle, \
         {min_half_sines} to {max_half_sines} half-sines, {attempts} attempt(s): it needs \
         0 < γ ≤ 1, at least 10 points per cycle, odd half-sine counts, 3 ≤ min ≤ max, and \
         at least one attempt"
    )]
    BadSynthesis {
        gain_exponent: f64,
        points_per_cycle: f64,
        min_half_sines: u32,
        max_half_sines: u32,
        attempts: usize,
    },
}

impl ShockError {
    /// Whether the error is in what the user asked for (Q, frequencies, options) rather
    /// than in the data (the record).
    pub fn is_usage(&self) -> bool {
        !matches!(
            self,
            ShockError::TooShort { .. }
                | ShockError::NonFinite { .. }
                | ShockError::FlightLength { .. }
                | ShockError::BadFlightLevel { .. }
        )
    }
}

/// Most frequencies per octave of [`octave_frequencies`].
pub const MAX_PER_OCTAVE: u32 = 1000;
/// Most natural frequencies of a plan.
pub const MAX_FREQUENCIES: usize = 100_000;
/// Largest upsampling factor: beyond it the frequency is far above the record's content.
pub const MAX_UPSAMPLING: usize = 64;

/// Natural frequencies `f_k = fmin_hz · 2^(k/per_octave)`, `k = 0, 1, …`, up to `fmax_hz`
/// (kept when within 10⁻⁹ relative, so that a whole number of octaves ends on `fmax_hz`).
/// They start at `fmin_hz`, not at the 1 kHz-referenced band centres.
pub fn octave_frequencies(
    fmin_hz: f64,
    fmax_hz: f64,
    per_octave: u32,
) -> Result<Vec<f64>, ShockError> {
    if !(fmin_hz.is_finite() && fmax_hz.is_finite() && fmin_hz > 0.0 && fmax_hz >= fmin_hz) {
        return Err(ShockError::BadRange { fmin_hz, fmax_hz });
    }
    if per_octave == 0 || per_octave > MAX_PER_OCTAVE {
        return Err(ShockError::BadOctave {
            per_octave,
            limit: MAX_PER_OCTAVE,
        });
    }
    let octaves = (fmax_hz / fmin_hz).log2();
    let count = (octaves * per_octave as f64 * (1.0 + 1e-9) + 1e-9).floor() + 1.0;
    if count > MAX_FREQUENCIES as f64 {
        return Err(ShockError::TooManyFrequencies {
            count: count as usize,
            limit: MAX_FREQUENCIES,
        });
    }
    Ok((0..count as usize)
        .map(|k| fmin_hz * (k as f64 / per_octave as f64).exp2())
        .collect())
}

/// The natural frequencies of a band: [`octave_frequencies`] from `fmin_hz`, and
/// `fmax_hz` itself when the octave steps end below it (so that a specification derived
/// on them covers the whole band asked for: 5 to 200 Hz at 1/12 octave ends on 200 Hz,
/// not 190.27 Hz).
pub fn band_frequencies(
    fmin_hz: f64,
    fmax_hz: f64,
    per_octave: u32,
) -> Result<Vec<f64>, ShockError> {
    let mut frequency_hz = octave_frequencies(fmin_hz, fmax_hz, per_octave)?;
    let last = frequency_hz[frequency_hz.len() - 1];
    if fmax_hz > last * (1.0 + 1e-9) {
        if frequency_hz.len() >= MAX_FREQUENCIES {
            return Err(ShockError::TooManyFrequencies {
                count: frequency_hz.len() + 1,
                limit: MAX_FREQUENCIES,
            });
        }
        frequency_hz.push(fmax_hz);
    }
    Ok(frequency_hz)
}

/// The spectra every command takes (`srs`, `batch`, `qualify`: `--q`, `--octave`,
/// `--fmin`, `--fmax`, each with the default here): natural frequencies
/// [`band_frequencies`] (`fmin·2^(k/octave)` up to `fmax`, and `fmax` itself), the
/// filters' [`SrsOptions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SrsSettings {
    /// Lowest natural frequency, Hz.
    pub fmin_hz: f64,
    /// Highest natural frequency, Hz (always one of the frequencies).
    pub fmax_hz: f64,
    /// Frequencies per octave.
    pub per_octave: u32,
    pub options: SrsOptions,
}

impl SrsSettings {
    /// Q = 10, 1/12 octave from 5 to 200 Hz (65 frequencies): the band of the recovered
    /// BECO torque (its default 0–200 Hz, the memorandum's torsional modes from 24 Hz up)
    /// and of the qualification's specification.
    pub const DEFAULT: SrsSettings = SrsSettings {
        fmin_hz: 5.0,
        fmax_hz: 200.0,
        per_octave: 12,
        options: SrsOptions::DEFAULT,
    };

    /// The natural frequencies, Hz ([`band_frequencies`]).
    pub fn frequencies_hz(&self) -> Result<Vec<f64>, ShockError> {
        band_frequencies(self.fmin_hz, self.fmax_hz, self.per_octave)
    }

    /// Checks the frequencies and the filters' options (before any record is read).
    pub fn check(&self) -> Result<(), ShockError> {
        self.frequencies_hz()?;
        self.options.check()
    }

    /// The plan of these spectra for signals sampled every `dt_s` seconds.
    pub fn plan(&self, dt_s: f64) -> Result<SrsPlan, ShockError> {
        SrsPlan::new(&self.frequencies_hz()?, dt_s, &self.options)
    }
}

impl Default for SrsSettings {
    /// [`SrsSettings::DEFAULT`].
    fn default() -> Self {
        SrsSettings::DEFAULT
    }
}

/// Options of an SRS plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SrsOptions {
    /// Quality factor, `Q = 1/(2ζ)`.
    pub q: f64,
    /// Fewest samples per cycle of the highest natural frequency before the input is
    /// upsampled (or the plan refused).
    pub min_points_per_cycle: f64,
    /// Whether to upsample when a frequency has too few points per cycle.
    pub upsample: bool,
}

impl SrsOptions {
    /// Q = 10, 10 points per cycle, upsampling on.
    pub const DEFAULT: SrsOptions = SrsOptions {
        q: 10.0,
        min_points_per_cycle: 10.0,
        upsample: true,
    };
}

impl Default for SrsOptions {
    /// [`SrsOptions::DEFAULT`].
    fn default() -> Self {
        SrsOptions::DEFAULT
    }
}

/// The kind of response a spectrum is taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SrsType {
    /// Absolute acceleration of the mass.
    AbsAcc,
    /// Pseudo-velocity, `ω` × relative displacement.
    PVel,
    /// Relative displacement of the mass to the base.
    RelDisp,
}

/// Extremes of one response, one value per natural frequency.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Peaks {
    /// Largest value (0 if the response is never positive).
    pub positive: Vec<f64>,
    /// Magnitude of the most negative value (0 if never negative).
    pub negative: Vec<f64>,
}

impl Peaks {
    /// The larger of positive and negative, per frequency.
    pub fn maximax(&self) -> Vec<f64> {
        self.positive
            .iter()
            .zip(&self.negative)
            .map(|(p, n)| p.max(*n))
            .collect()
    }

    /// Both scaled by `factor_per_freq` (positive factors).
    fn scaled(&self, factor_per_freq: &[f64]) -> Peaks {
        let scale = |v: &[f64]| v.iter().zip(factor_per_freq).map(|(a, f)| a * f).collect();
        Peaks {
            positive: scale(&self.positive),
            negative: scale(&self.negative),
        }
    }

    /// The extremes over both intervals.
    fn combined(&self, other: &Peaks) -> Peaks {
        let larger = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x.max(*y)).collect();
        Peaks {
            positive: larger(&self.positive, &other.positive),
            negative: larger(&self.negative, &other.negative),
        }
    }
}

/// The spectra of one response: primary, residual and over all time.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Spectra {
    /// During the input (its samples).
    pub primary: Peaks,
    /// After the input (free vibration from the last sample on).
    pub residual: Peaks,
    /// Over all time: the larger of primary and residual.
    pub overall: Peaks,
}

impl Spectra {
    fn new(primary: Peaks, residual: Peaks) -> Spectra {
        let overall = primary.combined(&residual);
        Spectra {
            primary,
            residual,
            overall,
        }
    }
}

/// Shock response spectra of one signal.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Srs {
    pub frequency_hz: Vec<f64>,
    pub q: f64,
    /// Integer factor the input was upsampled by (1: not upsampled).
    pub upsampling: usize,
    pub absacc: Spectra,
    pub pvel: Spectra,
    pub reldisp: Spectra,
}

impl Srs {
    /// The spectra of `kind`.
    pub fn spectra(&self, kind: SrsType) -> &Spectra {
        match kind {
            SrsType::AbsAcc => &self.absacc,
            SrsType::PVel => &self.pvel,
            SrsType::RelDisp => &self.reldisp,
        }
    }
}

/// An SRS computation planned once for a set of natural frequencies, a time step and a
/// Q (the filter coefficients of every frequency), and run on any number of signals.
#[derive(Debug, Clone)]
pub struct SrsPlan {
    frequency_hz: Vec<f64>,
    dt_s: f64,
    q: f64,
    upsampling: usize,
    bank: filter::Bank,
}

impl SrsOptions {
    /// Q finite and above 0.5; at least 2 points per cycle.
    pub fn check(&self) -> Result<(), ShockError> {
        if !(self.q.is_finite() && self.q > 0.5) {
            return Err(ShockError::BadQ { q: self.q });
        }
        let minimum = self.min_points_per_cycle;
        if !(minimum.is_finite() && minimum >= 2.0) {
            return Err(ShockError::BadPointsPerCycle { points: minimum });
        }
        Ok(())
    }
}

impl SrsPlan {
    /// Plans spectra at `frequency_hz` for signals sampled every `dt_s` seconds.
    pub fn new(
        frequency_hz: &[f64],
        dt_s: f64,
        options: &SrsOptions,
    ) -> Result<SrsPlan, ShockError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ShockError::BadTimeStep { dt_s });
        }
        options.check()?;
        if frequency_hz.is_empty() {
            return Err(ShockError::NoFrequencies);
        }
        if frequency_hz.len() > MAX_FREQUENCIES {
            return Err(ShockError::TooManyFrequencies {
                count: frequency_hz.len(),
                limit: MAX_FREQUENCIES,
            });
        }
        if let Some(&bad) = frequency_hz.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
            return Err(ShockError::BadFrequency { frequency_hz: bad });
        }
        let highest_hz = frequency_hz.iter().copied().fold(0.0, f64::max);
        let upsampling = upsampling_factor(highest_hz, dt_s, options)?;
        let zeta = 1.0 / (2.0 * options.q);
        let bank = filter::Bank::new(frequency_hz, dt_s / upsampling as f64, zeta);
        Ok(SrsPlan {
            frequency_hz: frequency_hz.to_vec(),
            dt_s,
            q: options.q,
            upsampling,
            bank,
        })
    }

    pub fn frequency_hz(&self) -> &[f64] {
        &self.frequency_hz
    }

    /// Time step of the signals the plan takes, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Integer factor signals are upsampled by (1: not upsampled).
    pub fn upsampling(&self) -> usize {
        self.upsampling
    }

    /// The spectra of the base acceleration `signal`, sampled at the plan's time step.
    pub fn run(&self, signal: &[f64]) -> Result<Srs, ShockError> {
        if signal.len() < 2 {
            return Err(ShockError::TooShort { len: signal.len() });
        }
        if let Some((index, &value)) = signal.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ShockError::NonFinite { index, value });
        }
        let raw = if self.upsampling > 1 {
            let count = (signal.len() - 1) as f64 * self.upsampling as f64 + 1.0;
            if count > MAX_SAMPLES as f64 {
                return Err(ShockError::TooManySamples {
                    factor: self.upsampling,
                    count,
                    limit: MAX_SAMPLES,
                });
            }
            self.bank.run(&upsample(signal, self.upsampling))
        } else {
            self.bank.run(signal)
        };
        let omega: Vec<f64> = self
            .frequency_hz
            .iter()
            .map(|f| 2.0 * std::f64::consts::PI * f)
            .collect();
        let pvel = Spectra::new(
            raw.reldisp_primary.scaled(&omega),
            raw.reldisp_residual.scaled(&omega),
        );
        Ok(Srs {
            frequency_hz: self.frequency_hz.clone(),
            q: self.q,
            upsampling: self.upsampling,
            absacc: Spectra::new(raw.absacc_primary, raw.absacc_residual),
            pvel,
            reldisp: Spectra::new(raw.reldisp_primary, raw.reldisp_residual),
        })
    }
}

/// The integer factor that gives the highest frequency at least the minimum points per
/// cycle, or an error when upsampling is off (or would exceed [`MAX_UPSAMPLING`]).
fn upsampling_factor(
    highest_hz: f64,
    dt_s: f64,
    options: &SrsOptions,
) -> Result<usize, ShockError> {
    let points_per_cycle = 1.0 / (highest_hz * dt_s);
    let minimum = options.min_points_per_cycle;
    if points_per_cycle >= minimum {
        return Ok(1);
    }
    let factor = (minimum / points_per_cycle).ceil();
    if !options.upsample || factor > MAX_UPSAMPLING as f64 {
        return Err(ShockError::TooFewPointsPerCycle {
            frequency_hz: highest_hz,
            points_per_cycle,
            minimum,
        });
    }
    Ok(factor as usize)
}

#[cfg(test)]
mod tests;
