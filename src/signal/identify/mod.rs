//! Modal identification of a free decay: the frequencies, damping ratios and
//! amplitudes of the modes a record shows, each with its standard deviation, from the
//! samples of one or several outputs after the forcing has ended.
//!
//! **Method.** (1) The record is low-pass filtered and decimated to about three times
//! the band's upper edge ([`Decimator`]: a linear-phase FIR whose valid outputs keep
//! every pole exactly). (2) The Eigensystem Realization Algorithm (Juang & Pappa,
//! 1985) on the multi-output block Hankel matrix gives the poles and amplitudes at
//! every model order from 2 to [`IdentifyOptions::max_order`] from one decomposition.
//! (3) A stabilization check over the orders keeps the poles whose frequency, damping
//! and amplitudes (and, with several outputs, shape) repeat from order to order
//! ([`StabilityCriteria`]); clusters of stable poles present at enough orders are the
//! candidate modes. (4) The candidates are refined jointly by maximum likelihood
//! (nonlinear least squares on the decimated samples, every parameter free, from the
//! realization's poles), whose inverse Fisher information gives each mode's
//! covariance. (5) A candidate whose amplitudes are not significantly non-zero (Wald
//! statistic below [`IdentifyOptions::min_significance`]) is noise that happened to
//! stabilize: it is dropped and the rest refitted. What is left inside the band is
//! reported; candidates outside it stay in the fit (so they do not bias the others)
//! but are not reported.
//!
//! **Conventions.** Time runs from the first sample given. A mode contributes
//! `A_a e^{−ζω(t)} cos(ω_d t + φ_a)` to output `a` (ω = 2πf the natural angular
//! frequency, `ω_d = ω√(1−ζ²)`), so `A_a` is its amplitude at the first sample, in the
//! output's unit, and `φ_a` its phase there. Frequencies are natural frequencies
//! `|s|/2π` and damping ratios `−Re s/|s|` of the continuous pole `s`, the quantities a
//! model with modal damping has. Each output also carries a constant (a rigid-body
//! acceleration, a bias), fitted and not reported. Standard deviations are first-order
//! (asymptotically exact for white noise); [`IdentifiedMode::order_spread_hz`] says
//! how much the realization itself moved over the stable orders.

mod decimate;
mod era;
mod hessenberg;
mod refine;
mod stabilization;

pub use decimate::Decimator;
pub use stabilization::{PoleStatus, StabilityCriteria, StabilizationPole};

use super::SignalError;
use era::{Realization, Spectrum};
use faer::c64;
use refine::{Data, Fit, Pole};
use stabilization::{Cluster, PhysicalPole};

/// How to identify.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IdentifyOptions {
    /// Modes are reported inside this band, Hz; its upper edge also sets the
    /// decimation. `(0, ∞)` reports everything up to 0.35 of the sample rate.
    pub band_hz: (f64, f64),
    /// Largest model order of the realization (states; two per mode).
    pub max_order: usize,
    /// Block rows of the Hankel matrix; `None`: a third of the decimated samples, at
    /// most 240 rows over all outputs.
    pub hankel_rows: Option<usize>,
    pub stability: StabilityCriteria,
    /// Poles with a damping ratio at or above this are not structural modes.
    pub max_damping: f64,
    /// Smallest Wald statistic (amplitude over its standard deviation, jointly over the
    /// outputs) of a reported mode.
    pub min_significance: f64,
    /// Fewest cycles of a mode inside the window.
    pub min_cycles: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            band_hz: (0.0, f64::INFINITY),
            max_order: 80,
            hankel_rows: None,
            stability: StabilityCriteria::default(),
            max_damping: 0.2,
            min_significance: 5.0,
            min_cycles: 1.5,
        }
    }
}

/// A mode's amplitude and phase at one output, at the window's first sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModeAmplitude {
    /// In the output's unit.
    pub amplitude: f64,
    pub amplitude_std: f64,
    pub phase_rad: f64,
    pub phase_std_rad: f64,
}

/// An identified mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct IdentifiedMode {
    pub frequency_hz: f64,
    pub frequency_std_hz: f64,
    pub damping_ratio: f64,
    pub damping_ratio_std: f64,
    /// One per output, in the order given.
    pub amplitudes: Vec<ModeAmplitude>,
    /// How many standard deviations the mode's amplitudes are from zero, jointly.
    pub significance: f64,
    /// Orders at which the realization had the mode stable.
    pub stable_orders: usize,
    /// Standard deviation of the realization's frequency and damping ratio over those
    /// orders (a diagnostic; the standard deviations above are the refined estimate's).
    pub order_spread_hz: f64,
    pub order_spread_damping: f64,
}

/// A candidate mode that was not reported, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RejectedMode {
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub significance: f64,
    pub reason: String,
}

/// What a free decay shows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Identification {
    /// The modes inside the band, by frequency.
    pub modes: Vec<IdentifiedMode>,
    /// Stable candidates inside the band that were not reported.
    pub rejected: Vec<RejectedMode>,
    /// Every pole of every order (the stabilization diagram), up to the decimated
    /// Nyquist frequency.
    pub diagram: Vec<StabilizationPole>,
    /// The orders computed.
    pub orders: Vec<usize>,
    /// The band used, Hz (the upper edge limited by the sample rate).
    pub band_hz: (f64, f64),
    /// Samples given and their step, s.
    pub samples: usize,
    pub dt_s: f64,
    /// Decimation factor and the Hankel matrix's block rows.
    pub decimation: usize,
    pub hankel_rows: usize,
    /// RMS of each output's residual after the fit, in the output's unit.
    pub residual_rms: Vec<f64>,
    /// Singular values of the Hankel matrix relative to the largest, up to the largest
    /// order computed (the gap after the signal's part tells its order).
    pub singular_values: Vec<f64>,
}

impl Identification {
    /// Length of the window, s.
    pub fn duration_s(&self) -> f64 {
        self.samples.saturating_sub(1) as f64 * self.dt_s
    }

    /// The window's samples as this identification saw them.
    pub fn decay_window(&self) -> DecayWindow {
        DecayWindow {
            samples: self.samples,
            dt_s: self.dt_s,
            band_high_hz: self.band_hz.1,
        }
    }
}

/// A free-decay window as an identification sees it: its samples, their step and the
/// band's upper edge (which sets the decimation), enough to fit a model's decay on the
/// same decimated samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecayWindow {
    pub samples: usize,
    pub dt_s: f64,
    pub band_high_hz: f64,
}

impl DecayWindow {
    /// The decimator and the decimated samples' times, s from the window's first
    /// sample; `None` when the window is shorter than the decimating filter.
    fn decimated_times(&self) -> Option<(Decimator, Vec<f64>)> {
        let decimator = Decimator::new(1.0 / self.dt_s, self.band_high_hz);
        let times_s = decimator.output_times_s(self.samples, self.dt_s);
        (!times_s.is_empty()).then_some((decimator, times_s))
    }
}

/// One quantity estimated from several records: their inverse-variance weighted mean,
/// its standard deviation (inflated by the Birge ratio `√(χ²/dof)` when the records
/// disagree by more than their uncertainties, so that a real spread between flights is
/// not hidden), and the plain spread between the records.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PooledEstimate {
    pub value: f64,
    pub std: f64,
    /// Sample standard deviation of the records' values (0 for one record).
    pub spread: f64,
    /// `χ²/dof` of the records about the mean (0 for one record).
    pub chi2_per_dof: f64,
    pub count: usize,
}

impl PooledEstimate {
    /// Pools `(value, standard deviation)` pairs; an empty slice gives NaN.
    pub fn of(estimates: &[(f64, f64)]) -> PooledEstimate {
        let count = estimates.len();
        let n = count as f64;
        let exact = estimates.iter().any(|(_, s)| s.is_nan() || *s <= 0.0);
        let weight = |s: f64| if exact { 1.0 } else { 1.0 / (s * s) };
        let total: f64 = estimates.iter().map(|(_, s)| weight(*s)).sum();
        let value = estimates.iter().map(|(v, s)| weight(*s) * v).sum::<f64>() / total;
        let spread = if count > 1 {
            (estimates
                .iter()
                .map(|(v, _)| (v - value).powi(2))
                .sum::<f64>()
                / (n - 1.0))
                .sqrt()
        } else {
            0.0
        };
        let chi2_per_dof = if count > 1 && !exact {
            estimates
                .iter()
                .map(|(v, s)| ((v - value) / s).powi(2))
                .sum::<f64>()
                / (n - 1.0)
        } else {
            0.0
        };
        let std = if exact {
            spread / n.sqrt()
        } else {
            total.sqrt().recip() * chi2_per_dof.sqrt().max(1.0)
        };
        PooledEstimate {
            value,
            std,
            spread,
            chi2_per_dof,
            count,
        }
    }
}

/// Identifies the modes of the free decay `outputs` (one slice per output, equal
/// lengths, sampled every `dt_s`). See the module docs for the method.
pub fn identify(
    outputs: &[&[f64]],
    dt_s: f64,
    options: &IdentifyOptions,
) -> Result<Identification, SignalError> {
    let (band_hz, samples) = check(outputs, dt_s, options)?;
    let decimator = Decimator::new(1.0 / dt_s, band_hz.1);
    let decimated: Vec<Vec<f64>> = outputs.iter().map(|y| decimator.apply(y)).collect();
    let n = decimated[0].len();
    let q = outputs.len();
    let step_s = dt_s * decimator.factor() as f64;
    let rows = options
        .hankel_rows
        .unwrap_or((n / 3).min(240 / q))
        .min(n / 2);
    let max_order = options.max_order.min(q * (rows - 1)).min(n / 3);
    if rows < 4 || max_order < 2 {
        return Err(SignalError::Lengths(format!(
            "{samples} samples ({n} after decimation by {}) are too few to identify modes up to {:.1} Hz; give a longer window",
            decimator.factor(),
            band_hz.1
        )));
    }
    let realization = Realization::new(&decimated, rows)?;
    let orders: Vec<usize> = (1..=max_order / 2).map(|k| 2 * k).collect();
    let nyquist_hz = 0.5 / step_s;
    let spectra: Vec<Option<Spectrum>> = orders.iter().map(|&o| realization.spectrum(o)).collect();
    let mut poles: Vec<(usize, Vec<PhysicalPole>)> = orders
        .iter()
        .zip(&spectra)
        .map(|(&order, spectrum)| {
            let poles = spectrum
                .iter()
                .flat_map(|s| &s.poles)
                .map(|&z| PhysicalPole::of(z, order, step_s))
                .filter(|p| p.frequency_hz.is_finite() && p.frequency_hz < nyquist_hz)
                .collect();
            (order, poles)
        })
        .collect();
    stabilization::add_amplitudes(
        &mut poles,
        &options.stability,
        options.max_damping,
        |index, pole| {
            spectra[index]
                .as_ref()
                .map_or_else(Vec::new, |s| s.amplitudes(pole.z))
        },
    );
    let (diagram, clusters) =
        stabilization::stabilize(&poles, &options.stability, options.max_damping);

    let times_s = decimator.output_times_s(samples, dt_s);
    let data = Data {
        times_s: &times_s,
        outputs: &decimated,
    };
    let window_s = (samples - 1) as f64 * dt_s;
    let (fit, kept, mut rejected) = fit_significant(&data, clusters, options, window_s);
    let mut modes = Vec::new();
    let mut residual_rms = vec![f64::NAN; q];
    if let Some(fit) = fit {
        residual_rms = fit.residual_rms.clone();
        for (m, cluster) in kept.iter().enumerate() {
            let (f, f_std, zeta, zeta_std) = fit.frequency_and_damping(m);
            if f < band_hz.0 || f > band_hz.1 {
                continue;
            }
            let (order_spread_hz, order_spread_damping) = cluster.spread();
            let pole = fit.poles[m];
            let z = c64::from_polar((-pole.alpha * dt_s).exp(), pole.omega * dt_s);
            let gain = decimator.gain(z).norm();
            modes.push(IdentifiedMode {
                frequency_hz: f,
                frequency_std_hz: f_std,
                damping_ratio: zeta,
                damping_ratio_std: zeta_std,
                amplitudes: (0..q)
                    .map(|a| {
                        let (amplitude, amplitude_std, phase_rad, phase_std_rad) =
                            fit.amplitude(m, a);
                        let phase = decimator.gain(z).arg();
                        ModeAmplitude {
                            amplitude: amplitude / gain,
                            amplitude_std: amplitude_std / gain,
                            phase_rad: wrap(phase_rad - phase),
                            phase_std_rad,
                        }
                    })
                    .collect(),
                significance: fit.significance(m),
                stable_orders: cluster.poles.len(),
                order_spread_hz,
                order_spread_damping,
            });
        }
    }
    rejected.retain(|r| r.frequency_hz >= band_hz.0 && r.frequency_hz <= band_hz.1);
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Ok(Identification {
        modes,
        rejected,
        diagram,
        orders,
        band_hz,
        samples,
        dt_s,
        decimation: decimator.factor(),
        hankel_rows: rows,
        residual_rms,
        singular_values: relative_singular_values(&realization.singular_values, max_order),
    })
}

fn relative_singular_values(values: &[f64], count: usize) -> Vec<f64> {
    let largest = values.first().copied().unwrap_or(0.0);
    values
        .iter()
        .take(count)
        .map(|v| if largest > 0.0 { v / largest } else { 0.0 })
        .collect()
}

/// The phase in (−π, π].
fn wrap(phase: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let wrapped = phase - tau * (phase / tau).round();
    if wrapped <= -std::f64::consts::PI {
        wrapped + tau
    } else {
        wrapped
    }
}

/// The band actually used and the number of samples, or what is wrong with the input.
fn check(
    outputs: &[&[f64]],
    dt_s: f64,
    options: &IdentifyOptions,
) -> Result<((f64, f64), usize), SignalError> {
    let value = |what: &str, value: f64, requirement: &'static str| SignalError::Value {
        what: what.to_string(),
        value,
        requirement,
    };
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(value("the sampling step", dt_s, "positive and finite"));
    }
    let Some(first) = outputs.first() else {
        return Err(SignalError::Lengths("no output to identify".into()));
    };
    if outputs.iter().any(|y| y.len() != first.len()) {
        return Err(SignalError::Lengths(
            "the outputs to identify have different lengths".into(),
        ));
    }
    for y in outputs {
        if let Some(index) = y.iter().position(|v| !v.is_finite()) {
            return Err(SignalError::NonFinite { index });
        }
    }
    let (lo, hi) = options.band_hz;
    if !(lo.is_finite() && lo >= 0.0) {
        return Err(value(
            "the band's lower edge",
            lo,
            "finite and not negative",
        ));
    }
    let top = 0.35 / dt_s;
    let hi = hi.min(top);
    if hi.is_nan() || hi <= lo {
        return Err(value(
            "the band's upper edge",
            options.band_hz.1,
            "above the lower edge and below 0.35 of the sample rate",
        ));
    }
    if !(options.min_significance.is_finite() && options.min_significance >= 0.0) {
        return Err(value(
            "the significance threshold",
            options.min_significance,
            "finite and not negative",
        ));
    }
    Ok(((lo, hi), first.len()))
}

/// Refines the clusters' poles jointly, dropping those that are not significant (or
/// not physical) until all are; returns the fit, the clusters it kept (in the fit's
/// order) and the rejected ones.
fn fit_significant(
    data: &Data<'_>,
    mut clusters: Vec<Cluster>,
    options: &IdentifyOptions,
    window_s: f64,
) -> (Option<Fit>, Vec<Cluster>, Vec<RejectedMode>) {
    let mut rejected = Vec::new();
    let reject = |rejected: &mut Vec<RejectedMode>, c: &Cluster, significance: f64, why: &str| {
        rejected.push(RejectedMode {
            frequency_hz: c.median_frequency_hz(),
            damping_ratio: c.median_damping_ratio(),
            significance,
            reason: why.to_string(),
        })
    };
    loop {
        if clusters.is_empty() {
            return (None, clusters, rejected);
        }
        let initial: Vec<Pole> = clusters
            .iter()
            .map(|c| {
                let omega = std::f64::consts::TAU * c.median_frequency_hz();
                let zeta = c.median_damping_ratio();
                Pole {
                    alpha: zeta * omega,
                    omega: omega * (1.0 - zeta * zeta).max(0.0).sqrt(),
                }
            })
            .collect();
        let Some(fit) = refine::refine(data, &initial) else {
            // Singular: the weakest-looking candidate (fewest stable orders) goes.
            let weakest = (0..clusters.len())
                .min_by_key(|&i| clusters[i].poles.len())
                .unwrap_or(0);
            let cluster = clusters.remove(weakest);
            reject(
                &mut rejected,
                &cluster,
                0.0,
                "its fit with the others is singular",
            );
            continue;
        };
        // The worst offender goes, with every other that fails clearly, then the fit is
        // redone (see `going`).
        let mut failing: Vec<Failing> = (0..clusters.len())
            .filter_map(|m| {
                let (f, _, zeta, _) = fit.frequency_and_damping(m);
                let significance = fit.significance(m);
                let (why, clear) = if !(zeta > 0.0 && zeta < options.max_damping) {
                    (
                        "its refined damping ratio is not that of a structural mode",
                        true,
                    )
                } else if f * window_s < options.min_cycles {
                    ("too few cycles inside the window", true)
                } else if significance < options.min_significance {
                    (
                        "its amplitude is not significantly above the noise",
                        significance < 0.5 * options.min_significance,
                    )
                } else {
                    return None;
                };
                Some(Failing {
                    mode: m,
                    significance,
                    why,
                    clear,
                })
            })
            .collect();
        if failing.is_empty() {
            return (Some(fit), clusters, rejected);
        }
        failing.sort_by(|a, b| a.significance.total_cmp(&b.significance));
        let mut going = going(&fit, &failing, options.max_damping, window_s);
        going.sort_by_key(|f| std::cmp::Reverse(f.mode));
        for f in going {
            let cluster = clusters.remove(f.mode);
            reject(&mut rejected, &cluster, f.significance, f.why);
        }
    }
}

/// A candidate of a fit that fails a test of a structural mode.
#[derive(Debug, Clone, Copy)]
struct Failing {
    mode: usize,
    significance: f64,
    why: &'static str,
    /// It fails clearly: its refined damping or cycles are not a structural mode's, or
    /// its significance is below half the threshold.
    clear: bool,
}

/// A mode as a model predicts it in an identification's window: its natural
/// frequency, damping ratio and, at each output, its complex amplitude at the window's
/// first sample (`A e^{iφ}` of `A e^{−ζωτ} cos(ω_d τ + φ)`, in the output's unit).
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectedMode {
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub amplitudes: Vec<c64>,
}

/// The significance (as [`IdentifiedMode::significance`]) each of `modes` would have if
/// the window and noise of `identification` were fitted with all of them: the
/// refinement's Cramér–Rao covariance at the given poles and amplitudes, every
/// parameter free, on the decimated samples (each amplitude through the decimator's
/// gain), the noise each output's residual RMS. Unlike an amplitude over the noise of a
/// lone decay, it counts what the decay rate and the frequency, fitted too, take from
/// an amplitude's precision, and what a neighbour the window does not separate takes
/// (two modes closer than their bandwidths are each much less significant than either
/// alone). Zero for every mode when the identification has no noise estimate or the
/// modes cannot be told apart at all (singular information).
pub fn expected_significance(identification: &Identification, modes: &[ExpectedMode]) -> Vec<f64> {
    let mut significance = vec![0.0; modes.len()];
    let dt_s = identification.dt_s;
    let noise = &identification.residual_rms;
    let Some((decimator, times_s)) = identification.decay_window().decimated_times() else {
        return significance;
    };
    if !noise.iter().all(|s| s.is_finite() && *s > 0.0) {
        return significance;
    }
    // Each mode's amplitudes scaled to a largest of 1: the amplitudes' covariance does
    // not depend on their size (a mode's decay-rate and frequency columns scale with
    // it), so the statistic is that of the scaled mode times the scale.
    let mut present = Vec::new();
    let mut poles = Vec::new();
    let mut amplitudes = Vec::new();
    for (k, mode) in modes.iter().enumerate() {
        let pole = mode.pole();
        let z = c64::from_polar((-pole.alpha * dt_s).exp(), pole.omega * dt_s);
        let gain = decimator.gain(z);
        let decimated: Vec<c64> = mode.amplitudes.iter().map(|a| a * gain).collect();
        let scale = decimated.iter().map(|a| a.norm()).fold(0.0, f64::max);
        if !(scale > 0.0 && scale.is_finite() && pole.omega > 0.0) {
            continue;
        }
        // A cos(ωτ + φ) = B cos ωτ + C sin ωτ with B = A cos φ, C = −A sin φ.
        amplitudes.push(
            decimated
                .iter()
                .map(|a| (a.re / scale, -a.im / scale))
                .collect::<Vec<_>>(),
        );
        poles.push(pole);
        present.push((k, scale));
    }
    if let Some(fit) = refine::at(&times_s, &poles, &amplitudes, noise) {
        for (j, &(k, scale)) in present.iter().enumerate() {
            significance[k] = scale * fit.significance(j);
        }
    }
    significance
}

impl ExpectedMode {
    /// The mode's pole in the fit's parameters.
    fn pole(&self) -> Pole {
        let omega = std::f64::consts::TAU * self.frequency_hz;
        Pole {
            alpha: self.damping_ratio * omega,
            omega: omega * (1.0 - self.damping_ratio.powi(2)).max(0.0).sqrt(),
        }
    }
}

/// The one pole, `(frequency_hz, damping_ratio)`, that the refinement fits to the
/// noise-free free decay of `modes` on `window`'s decimated samples (each amplitude
/// through the decimator's gain), started from their amplitude-weighted mean pole (the
/// merged pole to first order in their separation): what a record that does not
/// separate those modes shows of them as one pole. `None` when the window is too short
/// or the fit fails.
pub fn merged_pole(window: DecayWindow, modes: &[ExpectedMode]) -> Option<(f64, f64)> {
    let (decimator, times_s) = window.decimated_times()?;
    let outputs = modes.first()?.amplitudes.len();
    let poles: Vec<Pole> = modes.iter().map(ExpectedMode::pole).collect();
    let decimated: Vec<Vec<c64>> = modes
        .iter()
        .zip(&poles)
        .map(|(mode, pole)| {
            let z = c64::from_polar((-pole.alpha * window.dt_s).exp(), pole.omega * window.dt_s);
            let gain = decimator.gain(z);
            mode.amplitudes.iter().map(|a| a * gain).collect()
        })
        .collect();
    let samples: Vec<Vec<f64>> = (0..outputs)
        .map(|a| {
            times_s
                .iter()
                .map(|&t| {
                    poles
                        .iter()
                        .zip(&decimated)
                        .map(|(p, amplitudes)| {
                            (amplitudes[a] * c64::new(-p.alpha * t, p.omega * t).exp()).re
                        })
                        .sum()
                })
                .collect()
        })
        .collect();
    let weights: Vec<f64> = decimated
        .iter()
        .map(|amplitudes| amplitudes.iter().map(|a| a.norm()).sum())
        .collect();
    let total: f64 = weights.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mean = |part: fn(&Pole) -> f64| {
        poles
            .iter()
            .zip(&weights)
            .map(|(p, w)| w * part(p))
            .sum::<f64>()
            / total
    };
    let initial = Pole {
        alpha: mean(|p| p.alpha),
        omega: mean(|p| p.omega),
    };
    let data = Data {
        times_s: &times_s,
        outputs: &samples,
    };
    let fit = refine::refine(&data, &[initial])?;
    let (frequency_hz, _, damping_ratio, _) = fit.frequency_and_damping(0);
    (frequency_hz.is_finite() && damping_ratio.is_finite()).then_some((frequency_hz, damping_ratio))
}

/// Whether a free decay `window_s` long cannot be relied on to separate two modes,
/// each `(frequency_hz, damping_ratio)`: their frequencies are closer than the sum of
/// their half-power bandwidths (2ζf) plus two frequency resolutions of the window
/// (2/T). Such neighbours can share one identified pole, or split one mode between two
/// poles neither of which is significant alone.
pub fn neighbours(a: (f64, f64), b: (f64, f64), window_s: f64) -> bool {
    let bandwidth = |(frequency_hz, damping_ratio): (f64, f64)| 2.0 * damping_ratio * frequency_hz;
    (a.0 - b.0).abs() < bandwidth(a) + bandwidth(b) + 2.0 / window_s
}

/// The failing candidates (`failing`, weakest first) that leave the fit before it is
/// redone: the weakest, and each other that fails clearly and is not a [`neighbours`]
/// of one already going (ζ taken at most `max_damping`). Two candidates that share a
/// mode (a mode split between them) can both be insignificant while together they are
/// the mode: only one of them goes at a time, and the other is judged again without
/// it. Dropping the clearly failing together saves a refinement of the whole record per
/// candidate.
fn going(fit: &Fit, failing: &[Failing], max_damping: f64, window_s: f64) -> Vec<Failing> {
    let mode = |m: usize| {
        let (f, _, zeta, _) = fit.frequency_and_damping(m);
        (f, zeta.clamp(0.0, max_damping))
    };
    let mut going = vec![failing[0]];
    for &candidate in &failing[1..] {
        if candidate.clear
            && !going
                .iter()
                .any(|g| neighbours(mode(g.mode), mode(candidate.mode), window_s))
        {
            going.push(candidate);
        }
    }
    going
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decay(f_hz: f64, zeta: f64, amplitude: f64, phase: f64, t: f64) -> f64 {
        let w = std::f64::consts::TAU * f_hz;
        amplitude * (-zeta * w * t).exp() * (w * (1.0 - zeta * zeta).sqrt() * t + phase).cos()
    }

    #[test]
    fn exact_free_decay_at_two_outputs() {
        let dt = 1.0 / 2000.0;
        let modes = [
            (12.3, 0.015, 1.0, 0.3),
            (47.0, 0.02, 0.4, -1.0),
            (81.5, 0.01, 0.2, 2.0),
        ];
        let shapes = [[1.0, -0.5], [0.7, 0.9], [1.0, 0.2]];
        let outputs: Vec<Vec<f64>> = (0..2)
            .map(|a| {
                (0..4000)
                    .map(|k| {
                        let t = k as f64 * dt;
                        0.05 + modes
                            .iter()
                            .zip(&shapes)
                            .map(|(&(f, z, amp, ph), s)| decay(f, z, amp * s[a], ph, t))
                            .sum::<f64>()
                    })
                    .collect()
            })
            .collect();
        let views: Vec<&[f64]> = outputs.iter().map(|v| v.as_slice()).collect();
        let options = IdentifyOptions {
            band_hz: (1.0, 150.0),
            ..IdentifyOptions::default()
        };
        let id = identify(&views, dt, &options).unwrap();
        assert_eq!(id.modes.len(), 3, "{:#?}", id.modes);
        for (mode, (&(f, z, amp, ph), s)) in id.modes.iter().zip(modes.iter().zip(&shapes)) {
            assert!((mode.frequency_hz / f - 1.0).abs() < 1e-9, "{mode:?}");
            assert!((mode.damping_ratio / z - 1.0).abs() < 1e-7, "{mode:?}");
            for (got, shape) in mode.amplitudes.iter().zip(s) {
                let expected = amp * shape;
                let (expected_amp, expected_phase) = if expected < 0.0 {
                    (-expected, wrap(ph + std::f64::consts::PI))
                } else {
                    (expected, ph)
                };
                assert!((got.amplitude / expected_amp - 1.0).abs() < 1e-7, "{got:?}");
                assert!(
                    (wrap(got.phase_rad - expected_phase)).abs() < 1e-7,
                    "{got:?}"
                );
            }
        }
    }

    /// The significance a mode is expected to have, against what identification of
    /// noisy records of it gives (mean over six seeds): a lone mode (33.6 expected, 33.2
    /// found; an amplitude over the noise of a lone decay of known rate would say 40),
    /// and the same mode 6.3 Hz from a neighbour, their bandwidths 3.4 and 3.6 Hz
    /// (20.3 expected, 20.3 found).
    #[test]
    fn expected_significance_is_what_identification_finds() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let dt = 1.0 / 2000.0;
        let (f1, f2, zeta, amplitude, noise) = (171.3, 177.6, 0.01, 1.0, 0.12);
        let identified = |pair: bool, seed: u64| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let gauss = Normal::new(0.0, noise).unwrap();
            let y: Vec<f64> = (0..1000)
                .map(|k| {
                    let t = k as f64 * dt;
                    let second = if pair {
                        decay(f2, zeta, 0.6, 1.0, t)
                    } else {
                        0.0
                    };
                    decay(f1, zeta, amplitude, 0.3, t) + second + gauss.sample(&mut rng)
                })
                .collect();
            let options = IdentifyOptions {
                band_hz: (100.0, 250.0),
                max_order: 24,
                min_significance: 0.0,
                ..IdentifyOptions::default()
            };
            identify(&[&y], dt, &options).unwrap()
        };
        let mut alone = f64::NAN;
        for pair in [false, true] {
            let runs: Vec<Identification> = (1..=6).map(|seed| identified(pair, seed)).collect();
            let mut expected = ExpectedMode {
                frequency_hz: f1,
                damping_ratio: zeta,
                amplitudes: vec![c64::from_polar(amplitude, 0.3)],
            };
            let mut modes = vec![expected.clone()];
            if pair {
                expected.frequency_hz = f2;
                expected.amplitudes = vec![c64::from_polar(0.6, 1.0)];
                modes.push(expected);
            }
            let mean = |k: usize| {
                let found: Vec<f64> = runs
                    .iter()
                    .filter_map(|id| {
                        let f = modes[k].frequency_hz;
                        id.modes
                            .iter()
                            .find(|m| (m.frequency_hz / f - 1.0).abs() < 0.01)
                            .map(|m| m.significance)
                    })
                    .collect();
                assert_eq!(found.len(), runs.len(), "pair {pair}: {:#?}", runs[0].modes);
                found.iter().sum::<f64>() / found.len() as f64
            };
            let predicted: Vec<f64> = runs
                .iter()
                .map(|id| expected_significance(id, &modes)[0])
                .collect();
            let predicted = predicted.iter().sum::<f64>() / predicted.len() as f64;
            let found = mean(0);
            assert!(
                (predicted / found - 1.0).abs() < 0.15,
                "pair {pair}: expected {predicted:.2}, identified {found:.2}"
            );
            if pair {
                assert!(predicted < 0.8 * alone, "{predicted} beside, {alone} alone");
            } else {
                alone = predicted;
            }
        }
    }

    /// The merged pole of one mode is that mode (closed form); of two modes 0.75 Hz
    /// apart with 4 Hz half-power bandwidths (the Ranger's 79–80 Hz pair at ζ 0.025) it
    /// is the one pole identification finds in noisy records of their decay (mean over
    /// six seeds at about 40 dB): a second method on the same window.
    #[test]
    fn the_merged_pole_is_what_identification_shows_of_modes_it_does_not_separate() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let dt = 1.0 / 4000.0;
        let samples = 3760;
        let modes = [
            (79.18, 0.025, c64::from_polar(1.1, 1.73)),
            (79.93, 0.025, c64::from_polar(0.84, 1.99)),
        ];
        let expected = |k: usize| ExpectedMode {
            frequency_hz: modes[k].0,
            damping_ratio: modes[k].1,
            amplitudes: vec![modes[k].2],
        };
        let window = DecayWindow {
            samples,
            dt_s: dt,
            band_high_hz: 200.0,
        };
        let (f, zeta) = merged_pole(window, &[expected(0)]).unwrap();
        assert!((f / modes[0].0 - 1.0).abs() < 1e-9 && (zeta / modes[0].1 - 1.0).abs() < 1e-7);
        let (f, zeta) = merged_pole(window, &[expected(0), expected(1)]).unwrap();
        let mut found = (0.0, 0.0);
        for seed in 1..=6 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let noise = Normal::new(0.0, 0.01).unwrap();
            let y: Vec<f64> = (0..samples)
                .map(|k| {
                    let t = k as f64 * dt;
                    modes
                        .iter()
                        .map(|&(f, z, a)| decay(f, z, a.norm(), a.arg(), t))
                        .sum::<f64>()
                        + noise.sample(&mut rng)
                })
                .collect();
            let options = IdentifyOptions {
                band_hz: (0.0, 200.0),
                ..IdentifyOptions::default()
            };
            let id = identify(&[&y], dt, &options).unwrap();
            assert_eq!(id.modes.len(), 1, "seed {seed}: {:#?}", id.modes);
            found.0 += id.modes[0].frequency_hz / 6.0;
            found.1 += id.modes[0].damping_ratio / 6.0;
        }
        assert!(
            (f - found.0).abs() < 0.01,
            "{f} Hz against {} found",
            found.0
        );
        assert!(
            (zeta / found.1 - 1.0).abs() < 0.01,
            "ζ {zeta} against {} found",
            found.1
        );
        assert!(
            zeta > 0.026,
            "one pole for two is wider than either: {zeta}"
        );
    }

    #[test]
    fn bad_input_is_refused() {
        let y = vec![0.0; 100];
        let o = IdentifyOptions::default();
        assert!(identify(&[], 1e-3, &o).is_err());
        assert!(identify(&[&y], 0.0, &o).is_err());
        assert!(identify(&[&y, &y[..50]], 1e-3, &o).is_err());
        let mut bad = y.clone();
        bad[7] = f64::NAN;
        assert_eq!(
            identify(&[&bad], 1e-3, &o).unwrap_err(),
            SignalError::NonFinite { index: 7 }
        );
        assert!(identify(&[&y[..10]], 1e-3, &o).is_err());
    }

    #[test]
    fn pooling_weights_by_variance_and_inflates_for_disagreement() {
        let p = PooledEstimate::of(&[(10.0, 1.0), (12.0, 2.0)]);
        // Weights 1 and 1/4: (10 + 3)/1.25 = 10.4; χ² = 0.16 + 0.64 = 0.8 on 1 dof.
        assert!((p.value - 10.4).abs() < 1e-12);
        assert!((p.std - 1.25f64.sqrt().recip()).abs() < 1e-12);
        assert!((p.chi2_per_dof - 0.8).abs() < 1e-12);
        let apart = PooledEstimate::of(&[(10.0, 0.1), (12.0, 0.1)]);
        // χ²/dof = 200: the σ of the mean, 0.0707, grows by √200.
        assert!((apart.std - 0.1 / 2f64.sqrt() * 200f64.sqrt()).abs() < 1e-9);
        assert!((apart.spread - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn phase_wraps_into_the_half_open_interval() {
        assert!((wrap(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap(-0.5) + 0.5).abs() < 1e-15);
    }
}
