//! A test transient whose SRS meets a specification: a sum of wavelets.
//!
//! ## The transient
//!
//! One wavelet per spec frequency `f_k` (Smallwood; the NESC shock handbook):
//! `w_k(t) = a_k sin(2π f_k u / N_k) sin(2π f_k u)`, `u = t − τ_k`, for
//! `0 ≤ u ≤ N_k/(2 f_k)` and zero elsewhere, `N_k` odd ≥ 3 half-sines. Each has zero net
//! velocity and displacement, so the sum starts and ends at rest. The lowest frequency's
//! wavelet has [`SynthesisOptions::min_half_sines`] half-sines and sets the duration `T`;
//! the others have as many as fit in `T` (odd), up to
//! [`SynthesisOptions::max_half_sines`], with seeded delays `τ_k` uniform in
//! `[0, T − N_k/(2 f_k)]` and seeded signs (ChaCha8, [`SynthesisOptions::seed`]).
//! It is sampled at [`SynthesisOptions::points_per_cycle`] (≥ 10) times the highest
//! frequency.
//!
//! The amplitudes are iterated, `a_k ← a_k·(c·spec_k/srs_k)^γ`, `c` the centre of the
//! tolerance band, `srs` the maximax absolute-acceleration SRS (primary and residual, Q
//! of the spec) of the sampled sum, until every frequency lies inside the band narrowed
//! by [`SynthesisOptions::guard_db`] on each side, or the iterations run out. A
//! frequency can stay above the band with its own wavelet gone (its neighbours' phases
//! add there); the attempt is then repeated with new delays and signs, drawn on from the
//! same seeded stream, up to [`SynthesisOptions::attempts`]. The best iterate of all is
//! kept, and [`Synthesis::within_band`] tells whether it meets the band.
//!
//! The sampled sum does not have exactly zero final velocity and displacement; the
//! residue is removed, at every iteration (so the SRS reported is of the corrected
//! signal), by adding `c₁ sin(πt/T) + c₂ sin(2πt/T)`, the two coefficients solved so that
//! the final velocity and displacement of the record vanish. Velocity and displacement
//! are those of the input taken as linear between samples (the SRS filter's hold), at
//! rest at the first sample.
//!
//! Units: the transient is in the unit of the spec (rad/s² for the field-joint angular
//! acceleration, or g); velocity is that unit × s, displacement that unit × s².

use super::{ShockError, SrsOptions, SrsPlan};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// Options of [`synthesize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthesisOptions {
    /// Quality factor of the spec's SRS.
    pub q: f64,
    /// Lower edge of the tolerance band about the spec, dB (negative).
    pub tolerance_low_db: f64,
    /// Upper edge of the tolerance band, dB (positive).
    pub tolerance_high_db: f64,
    /// The iteration aims inside the band by this much on each side, dB.
    pub guard_db: f64,
    /// Amplitude iterations per attempt.
    pub max_iterations: usize,
    /// Attempts, each with new delays and signs from the seed's stream, until one meets
    /// the guarded band (the best is kept).
    pub attempts: usize,
    /// Exponent γ of the amplitude update (0 < γ ≤ 1; smaller is slower, steadier).
    pub gain_exponent: f64,
    /// Samples per cycle of the highest spec frequency (at least 10).
    pub points_per_cycle: f64,
    /// Half-sines of the lowest frequency's wavelet (odd, ≥ 3).
    pub min_half_sines: u32,
    /// Most half-sines of any wavelet (odd, ≥ `min_half_sines`).
    pub max_half_sines: u32,
    /// Seed of the delays and signs.
    pub seed: u64,
    /// Sample rate of the transient, Hz; `None`: the roundest rate of at least
    /// `points_per_cycle` samples per cycle of the highest frequency ([`round_rate_hz`]).
    pub sample_rate_hz: Option<f64>,
    /// Length of the transient, s; `None`: the lowest frequency's wavelet (or, for damped
    /// sines, the time its component takes to decay to 10⁻³).
    pub duration_s: Option<f64>,
    /// What the transient is a sum of.
    pub basis: Basis,
}

/// The components of a test transient.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Basis {
    /// Smallwood's wavelets: zero net velocity and displacement each.
    Wavelets,
    /// Damped sines `a e^{−ζωu} sin(ωu)`, with damping ratio at least `zeta` (raised
    /// where needed so each decays to 10⁻³ of its peak by the end).
    DampedSines { zeta: f64 },
}

/// Decay of a damped sine by the end of the transient: 10⁻³, `ln(1000)` time constants.
const DECAY_LOG: f64 = 6.907755278982137;

/// The roundest sample rate of at least `minimum_hz`: the smallest `m·10^k` with `m` in
/// 1, 2, 2.5, 4, 5, 8.
pub fn round_rate_hz(minimum_hz: f64) -> f64 {
    let decade = 10f64.powf(minimum_hz.log10().floor());
    [1.0, 2.0, 2.5, 4.0, 5.0, 8.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .find(|rate| *rate >= minimum_hz * (1.0 - 1e-12))
        .unwrap_or(10.0 * decade)
}

impl Default for SynthesisOptions {
    /// Q = 10, band −1.5/+3 dB with 0.25 dB guard, 10 attempts of 100 iterations,
    /// γ = 1, 20 points per cycle (at a round rate), 3 to 21 half-sines, seed 0, wavelets.
    fn default() -> Self {
        SynthesisOptions {
            q: 10.0,
            tolerance_low_db: -1.5,
            tolerance_high_db: 3.0,
            guard_db: 0.25,
            max_iterations: 100,
            attempts: 10,
            gain_exponent: 1.0,
            points_per_cycle: 20.0,
            min_half_sines: 3,
            max_half_sines: 21,
            seed: 0,
            sample_rate_hz: None,
            duration_s: None,
            basis: Basis::Wavelets,
        }
    }
}

/// Most samples of a synthesized transient.
pub const MAX_SYNTHESIS_SAMPLES: usize = 10_000_000;

/// One component of the transient: a wavelet, or a damped sine (`zeta` given).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Wavelet {
    pub frequency_hz: f64,
    /// Odd number of half-sines, `N` (0 for a damped sine).
    pub half_sines: u32,
    pub delay_s: f64,
    /// Signed, in the spec's unit.
    pub amplitude: f64,
    /// Damping ratio of a damped sine.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta: Option<f64>,
}

impl Wavelet {
    fn duration_s(&self) -> f64 {
        match self.zeta {
            Some(zeta) => DECAY_LOG / (zeta * 2.0 * PI * self.frequency_hz),
            None => self.half_sines as f64 / (2.0 * self.frequency_hz),
        }
    }

    /// Adds the wavelet, scaled by `scale`, to `signal` sampled every `dt_s`.
    fn add_to(&self, signal: &mut [f64], dt_s: f64, scale: f64) {
        let first = (self.delay_s / dt_s).ceil() as usize;
        let end = self.delay_s + self.duration_s();
        let w = 2.0 * PI * self.frequency_hz;
        for (k, value) in signal.iter_mut().enumerate().skip(first) {
            let u = k as f64 * dt_s - self.delay_s;
            if k as f64 * dt_s > end {
                break;
            }
            let envelope = match self.zeta {
                Some(zeta) => (-zeta * w * u).exp(),
                None => (w * u / self.half_sines as f64).sin(),
            };
            *value += scale * envelope * (w * u).sin();
        }
    }
}

/// A synthesized test transient and how its SRS meets the spec.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Synthesis {
    /// Quality factor of the SRS it was synthesized to.
    pub q: f64,
    pub dt_s: f64,
    /// The transient, in the spec's unit.
    pub accel: Vec<f64>,
    /// Its integral, the spec's unit × s (at rest at the first sample).
    pub velocity: Vec<f64>,
    /// The integral of that, the spec's unit × s².
    pub displacement: Vec<f64>,
    pub wavelets: Vec<Wavelet>,
    /// Coefficients of the drift correction `c₁ sin(πt/T) + c₂ sin(2πt/T)`.
    pub correction: [f64; 2],
    pub frequency_hz: Vec<f64>,
    /// The spec at each frequency.
    pub spec: Vec<f64>,
    /// Maximax absolute-acceleration SRS of `accel`.
    pub srs: Vec<f64>,
    /// `20·log10(srs/spec)` at each frequency.
    pub error_db: Vec<f64>,
    pub tolerance_low_db: f64,
    pub tolerance_high_db: f64,
    /// Whether every `error_db` is inside the tolerance band.
    pub within_band: bool,
    /// Attempts made (sets of delays and signs), and iterations of the one kept (SRS
    /// evaluations after its first).
    pub attempts: usize,
    pub iterations: usize,
    pub peak_accel: f64,
    pub peak_velocity: f64,
    pub peak_displacement: f64,
}

impl Synthesis {
    /// The peaks against the limits given.
    pub fn check_limits(&self, limits: &ShakerLimits) -> Vec<LimitCheck> {
        [
            ("acceleration", self.peak_accel, limits.accel),
            ("velocity", self.peak_velocity, limits.velocity),
            ("displacement", self.peak_displacement, limits.displacement),
        ]
        .into_iter()
        .filter_map(|(quantity, peak, limit)| {
            limit.map(|limit| LimitCheck {
                quantity,
                peak,
                limit,
                pass: peak <= limit,
            })
        })
        .collect()
    }

    /// The lowest and the highest `error_db`.
    pub fn error_range_db(&self) -> (f64, f64) {
        self.error_db
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &e| {
                (lo.min(e), hi.max(e))
            })
    }
}

/// Peak magnitudes a shaker can deliver, each optional: acceleration in the spec's unit,
/// velocity in that unit × s, displacement in that unit × s².
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ShakerLimits {
    pub accel: Option<f64>,
    pub velocity: Option<f64>,
    pub displacement: Option<f64>,
}

/// One peak against its limit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LimitCheck {
    pub quantity: &'static str,
    pub peak: f64,
    pub limit: f64,
    pub pass: bool,
}

/// Synthesizes a transient whose maximax absolute-acceleration SRS meets `spec` (at
/// `frequency_hz`, increasing) within the tolerance band (see the module docs).
pub fn synthesize(
    frequency_hz: &[f64],
    spec: &[f64],
    options: &SynthesisOptions,
) -> Result<Synthesis, ShockError> {
    check(frequency_hz, spec, options)?;
    let dt_s = 1.0 / sample_rate_hz(frequency_hz, options)?;
    let samples = (duration_s(frequency_hz, options)? / dt_s).ceil() + 2.0;
    if samples > MAX_SYNTHESIS_SAMPLES as f64 {
        return Err(ShockError::TooManySamples {
            factor: 1,
            count: samples,
            limit: MAX_SYNTHESIS_SAMPLES,
        });
    }
    let srs_options = SrsOptions {
        q: options.q,
        ..SrsOptions::default()
    };
    let plan = SrsPlan::new(frequency_hz, dt_s, &srs_options)?;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let run = |rng: &mut ChaCha8Rng| {
        let wavelets = plan_wavelets(frequency_hz, spec, options, samples as usize, dt_s, rng);
        iterate(&plan, wavelets, samples as usize, spec, options)
    };
    let mut best = run(&mut rng)?;
    for attempt in 2..=options.attempts {
        if violation(&best, options) == 0.0 {
            break;
        }
        let mut trial = run(&mut rng)?;
        trial.attempts = attempt;
        if violation(&trial, options) < violation(&best, options) {
            best = trial;
        }
    }
    Ok(best)
}

/// Length of the lowest frequency's wavelet, s.
fn lowest_duration_s(frequency_hz: &[f64], options: &SynthesisOptions) -> f64 {
    options.min_half_sines as f64 / (2.0 * frequency_hz[0])
}

/// The transient's sample rate: as asked (at least 10 points per cycle of the highest
/// frequency), or the round default.
fn sample_rate_hz(frequency_hz: &[f64], options: &SynthesisOptions) -> Result<f64, ShockError> {
    let fmax = frequency_hz[frequency_hz.len() - 1];
    match options.sample_rate_hz {
        None => Ok(round_rate_hz(options.points_per_cycle * fmax)),
        Some(rate) if rate.is_finite() && rate >= 10.0 * fmax => Ok(rate),
        Some(rate) => Err(ShockError::TooFewPointsPerCycle {
            frequency_hz: fmax,
            points_per_cycle: rate / fmax,
            minimum: 10.0,
        }),
    }
}

/// The transient's length: as asked (long enough for the lowest frequency's wavelet),
/// or the default of the basis.
fn duration_s(frequency_hz: &[f64], options: &SynthesisOptions) -> Result<f64, ShockError> {
    let shortest = lowest_duration_s(frequency_hz, options);
    match (options.duration_s, options.basis) {
        (Some(d), _) if d.is_finite() && d >= shortest * (1.0 - 1e-12) => Ok(d),
        (Some(d), _) => Err(ShockError::BadDuration {
            duration_s: d,
            shortest_s: shortest,
        }),
        (None, Basis::Wavelets) => Ok(shortest),
        (None, Basis::DampedSines { zeta }) => {
            Ok(shortest.max(DECAY_LOG / (zeta * 2.0 * PI * frequency_hz[0])))
        }
    }
}

/// The amplitude iteration from the first amplitudes of `wavelets`: the best iterate.
fn iterate(
    plan: &SrsPlan,
    mut wavelets: Vec<Wavelet>,
    samples: usize,
    spec: &[f64],
    options: &SynthesisOptions,
) -> Result<Synthesis, ShockError> {
    let aim = 10f64.powf((options.tolerance_low_db + options.tolerance_high_db) / 40.0);
    let mut best = evaluate(plan, &wavelets, samples, spec, options, 0)?;
    let mut trial = best.clone();
    for iteration in 1..=options.max_iterations {
        if violation(&trial, options) == 0.0 {
            break;
        }
        for (w, (s, target)) in wavelets.iter_mut().zip(trial.srs.iter().zip(spec)) {
            w.amplitude *= (aim * target / s.max(f64::MIN_POSITIVE)).powf(options.gain_exponent);
        }
        trial = evaluate(plan, &wavelets, samples, spec, options, iteration)?;
        if violation(&trial, options) < violation(&best, options) {
            best = trial.clone();
        }
    }
    Ok(best)
}

fn check(frequency_hz: &[f64], spec: &[f64], options: &SynthesisOptions) -> Result<(), ShockError> {
    super::smooth::check_spectrum(frequency_hz, spec)?;
    options.check()
}

impl SynthesisOptions {
    /// A tolerance band about 0 dB wider than twice its guard, a convergent iteration,
    /// odd numbers of half-sines.
    pub fn check(&self) -> Result<(), ShockError> {
        let o = self;
        let band_ok = o.tolerance_low_db < 0.0
            && o.tolerance_high_db > 0.0
            && o.tolerance_high_db.is_finite()
            && o.tolerance_low_db.is_finite()
            && o.guard_db >= 0.0
            && 2.0 * o.guard_db < o.tolerance_high_db - o.tolerance_low_db;
        if !band_ok {
            return Err(ShockError::BadTolerance {
                low_db: o.tolerance_low_db,
                high_db: o.tolerance_high_db,
                guard_db: o.guard_db,
            });
        }
        let odd = |n: u32| n >= 3 && n % 2 == 1;
        let iteration_ok = o.gain_exponent > 0.0
            && o.gain_exponent <= 1.0
            && o.points_per_cycle >= 10.0
            && o.attempts >= 1;
        let waves_ok =
            odd(o.min_half_sines) && odd(o.max_half_sines) && o.max_half_sines >= o.min_half_sines;
        if let Basis::DampedSines { zeta } = o.basis {
            if !(zeta > 0.0 && zeta < 1.0) {
                return Err(ShockError::BadProbability {
                    name: "damped-sine damping ratio",
                    value: zeta,
                });
            }
        }
        if !(iteration_ok && waves_ok && o.points_per_cycle.is_finite()) {
            return Err(ShockError::BadSynthesis {
                gain_exponent: o.gain_exponent,
                points_per_cycle: o.points_per_cycle,
                min_half_sines: o.min_half_sines,
                max_half_sines: o.max_half_sines,
                attempts: o.attempts,
            });
        }
        Ok(())
    }
}

/// Half-sines (or damping), delays, signs and first amplitudes (the spec level) of the
/// components, each fitting in the transient's `samples` at `dt_s`.
fn plan_wavelets(
    frequency_hz: &[f64],
    spec: &[f64],
    options: &SynthesisOptions,
    samples: usize,
    dt_s: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Wavelet> {
    let duration_s = match options.duration_s {
        Some(_) => (samples - 2) as f64 * dt_s,
        None => lowest_duration_s(frequency_hz, options),
    };
    let span_s = (samples - 1) as f64 * dt_s;
    frequency_hz
        .iter()
        .zip(spec)
        .map(|(&f, &level)| match options.basis {
            Basis::Wavelets => {
                let fit = (2.0 * f * duration_s).floor() as u32;
                let odd = if fit % 2 == 1 {
                    fit
                } else {
                    fit.saturating_sub(1)
                };
                let half_sines = odd.clamp(options.min_half_sines, options.max_half_sines);
                let length_s = half_sines as f64 / (2.0 * f);
                let delay_s = rng.random::<f64>() * (duration_s - length_s).max(0.0);
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                Wavelet {
                    frequency_hz: f,
                    half_sines,
                    delay_s,
                    amplitude: sign * level,
                    zeta: None,
                }
            }
            Basis::DampedSines { zeta } => {
                let delay_s = rng.random::<f64>() * 0.1 * span_s;
                let zeta = zeta.max(DECAY_LOG / (2.0 * PI * f * (span_s - delay_s)));
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                Wavelet {
                    frequency_hz: f,
                    half_sines: 0,
                    delay_s,
                    amplitude: sign * level,
                    zeta: Some(zeta),
                }
            }
        })
        .collect()
}

/// The transient of `wavelets`, drift-corrected, and its SRS against the spec.
fn evaluate(
    plan: &SrsPlan,
    wavelets: &[Wavelet],
    samples: usize,
    spec: &[f64],
    options: &SynthesisOptions,
    iterations: usize,
) -> Result<Synthesis, ShockError> {
    let dt_s = plan.dt_s();
    let mut accel = vec![0.0; samples];
    for w in wavelets {
        w.add_to(&mut accel, dt_s, w.amplitude);
    }
    let correction = remove_drift(&mut accel, dt_s);
    let srs = plan.run(&accel)?.absacc.overall.maximax();
    let error_db: Vec<f64> = srs
        .iter()
        .zip(spec)
        .map(|(s, t)| 20.0 * (s / t).log10())
        .collect();
    let (velocity, displacement) = integrate(&accel, dt_s);
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    Ok(Synthesis {
        q: options.q,
        dt_s,
        within_band: inside(&error_db, options, 0.0),
        peak_accel: peak(&accel),
        peak_velocity: peak(&velocity),
        peak_displacement: peak(&displacement),
        accel,
        velocity,
        displacement,
        wavelets: wavelets.to_vec(),
        correction,
        frequency_hz: plan.frequency_hz().to_vec(),
        spec: spec.to_vec(),
        srs,
        error_db,
        tolerance_low_db: options.tolerance_low_db,
        tolerance_high_db: options.tolerance_high_db,
        attempts: 1,
        iterations,
    })
}

/// Whether every error lies inside the band narrowed by `guard_db` on each side.
fn inside(error_db: &[f64], options: &SynthesisOptions, guard_db: f64) -> bool {
    let (lo, hi) = (
        options.tolerance_low_db + guard_db,
        options.tolerance_high_db - guard_db,
    );
    error_db.iter().all(|e| (lo..=hi).contains(e))
}

/// How far, in dB, the worst frequency lies outside the guarded band (0 inside).
fn violation(s: &Synthesis, options: &SynthesisOptions) -> f64 {
    let (lo, hi) = (
        options.tolerance_low_db + options.guard_db,
        options.tolerance_high_db - options.guard_db,
    );
    s.error_db
        .iter()
        .map(|e| (lo - e).max(e - hi).max(0.0))
        .fold(0.0, f64::max)
}

/// Velocity and displacement of the piecewise-linear input, at rest at the first sample.
pub fn integrate(accel: &[f64], dt_s: f64) -> (Vec<f64>, Vec<f64>) {
    let mut velocity = vec![0.0; accel.len()];
    let mut displacement = vec![0.0; accel.len()];
    for k in 1..accel.len() {
        let (a0, a1) = (accel[k - 1], accel[k]);
        velocity[k] = velocity[k - 1] + 0.5 * (a0 + a1) * dt_s;
        displacement[k] =
            displacement[k - 1] + velocity[k - 1] * dt_s + (2.0 * a0 + a1) * dt_s * dt_s / 6.0;
    }
    (velocity, displacement)
}

/// Adds `c₁ sin(πt/T) + c₂ sin(2πt/T)` so that the final velocity and displacement
/// vanish; returns `[c₁, c₂]`.
fn remove_drift(accel: &mut [f64], dt_s: f64) -> [f64; 2] {
    let n = accel.len();
    let span = (n - 1) as f64 * dt_s;
    let shape = |m: f64| -> Vec<f64> {
        (0..n)
            .map(|k| (m * PI * k as f64 * dt_s / span).sin())
            .collect()
    };
    let (g1, g2) = (shape(1.0), shape(2.0));
    let end = |v: &[f64]| {
        let (vel, disp) = integrate(v, dt_s);
        (vel[n - 1], disp[n - 1])
    };
    let ((v0, d0), (v1, d1), (v2, d2)) = (end(accel), end(&g1), end(&g2));
    let det = v1 * d2 - v2 * d1;
    let c1 = (-v0 * d2 + v2 * d0) / det;
    let c2 = (-v1 * d0 + v0 * d1) / det;
    for (a, (x, y)) in accel.iter_mut().zip(g1.iter().zip(&g2)) {
        *a += c1 * x + c2 * y;
    }
    [c1, c2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sampled_wavelet_nearly_has_zero_net_motion_and_drift_removal_makes_it_exact() {
        let dt = 1e-4;
        let w = Wavelet {
            frequency_hz: 50.0,
            half_sines: 5,
            delay_s: 0.00123,
            amplitude: 1.0,
            zeta: None,
        };
        let mut x = vec![0.0; 700];
        w.add_to(&mut x, dt, 1.0);
        let (v, d) = integrate(&x, dt);
        // Continuous wavelet: zero; sampled: a small residue.
        assert!(v[699].abs() < 1e-4 * 0.05 && d[699].abs() < 1e-4 * 0.05 * 0.07);
        remove_drift(&mut x, dt);
        let (v, d) = integrate(&x, dt);
        assert!(
            v[699].abs() < 1e-15 && d[699].abs() < 1e-16,
            "{} {}",
            v[699],
            d[699]
        );
    }
}
