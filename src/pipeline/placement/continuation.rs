//! What the chain's continuation of a record's end does to the in-band form's data.
//!
//! The in-band form takes a vehicle's prepared record to be its own response to the
//! torque held at its last value (`T̃`): past the record's end, each mode rings on at the
//! vehicle's frequency and damping. The chain instead continues the record's end by its
//! free-decay fit of the *model's* modes ([`EndContinuation`]), rolled off. Once the
//! torque holds its final value the record's end is exactly a level plus each mode's
//! free decay `Re(a_r e^{s_r τ})`; the fit is linear, so the chain's padding differs from
//! the in-band form's by `Σ_r c_r Re(a_r [roll·C(e^{s_r ·}) − e^{s_r ·}])` (`C` the fit's
//! continuation, `c_r` the place's modal coefficient). Its transform on the band's bins is
//! that sum over modes of each fitted basis function's transform (made once) weighted by
//! the fit's coefficients, less the vehicle's own decays' (geometric sums in closed
//! form). The model's own record already carries the model's share, so a vehicle's data
//! gains its share minus the model's ([`EndCorrection::place`]).

use super::super::recover::{roll_off, EndContinuation};
use super::super::PipelineError;
use crate::modal::Modes;
use crate::model::Model;
use crate::response::{modal_damping, ModeStep, Output};
use crate::signal::RealFft;
use faer::linalg::matmul::matmul;
use faer::{c64, Accum, MatMut, MatRef, Par};

/// A mode left out when its free decay over the record after the torque settles exceeds
/// this many e-folds: its ringing at the record's end is below 10⁻¹⁵ of its start.
const MAX_DECAY_E_FOLDS: f64 = 35.0;

/// The chain's end continuation against the vehicle's own, on the plan's in-band bins.
pub(super) struct EndCorrection {
    fit: EndContinuation,
    /// Column-major, 2·bins × fit coefficients (each in-band bin's real then imaginary
    /// part): each coefficient's basis function continued over the padding and rolled
    /// off, transformed.
    basis_spectra: Vec<f64>,
    /// The fit's tail lags ([`EndContinuation::tail_lags`]), descending to 0.
    lags: Vec<usize>,
    /// Per in-band bin `k` of the plan's length `n`: `Ω = e^{−2πik/n}`, `Ω^m`, `Ω^E`
    /// (`m` recorded samples, `E` padding).
    omega: Vec<c64>,
    omega_recorded: Vec<c64>,
    omega_extension: Vec<c64>,
    extension: usize,
    recorded: usize,
    dt_s: f64,
    /// The torque from the sample before it first moves (zero) to the first from which
    /// it holds its final value, and where that stretch starts in the record.
    forcing: Vec<f64>,
    forcing_start: usize,
}

/// One mode's ringing at the record's last sample: `Re(amplitude · e^{s τ})` of its
/// modal coordinate, `τ` after it.
#[derive(Debug, Clone, Copy)]
pub(super) struct FreeDecay {
    pub mode: usize,
    pub amplitude: c64,
    pub s: c64,
}

impl FreeDecay {
    /// The decay's amplitude in `output` (of the decays' model, modes `modes`) at the
    /// record's last sample.
    pub fn size_in(&self, output: &Output, modes: &Modes) -> f64 {
        let amplitude = match output {
            Output::Acceleration(_) => self.amplitude * self.s * self.s,
            _ => self.amplitude,
        };
        (output.modal_coefficient(modes, self.mode) * amplitude).norm()
    }
}

/// Per free decay, its share of the correction for a gauge (`Re(a e^{sτ})`) and for an
/// accelerometer (its second derivative), on every in-band bin.
pub(super) struct DecaySpectra {
    pub decays: Vec<FreeDecay>,
    bins: usize,
    /// Column-major, 2·bins × decays (each bin's real then imaginary part): each
    /// decay's share; empty when that kind was not asked for.
    strain: Vec<f64>,
    acceleration: Vec<f64>,
}

/// Per output, the sum of the free decays' shares weighted by its modal coefficients on
/// every in-band bin ([`DecaySpectra::corrections`]).
pub(super) struct Corrections {
    bins: usize,
    /// Column-major, 2·bins × outputs (each bin's real then imaginary part).
    values: Vec<f64>,
    /// Per output, its column in `values`.
    column: Vec<usize>,
}

/// The unit decay at the fit's lags is advanced by its one-stride factor and started
/// afresh from `exp` every this many lags (its round-off stays below 10⁻¹⁴).
const RESEED_LAGS: usize = 32;

impl EndCorrection {
    /// For records of `torque.len()` samples every `dt_s` padded to `fft.len()`, the
    /// chain's fit `fit`; `band_bins` the plan's in-band bins. `None` when the torque
    /// never settles inside the record (no free decay to continue).
    pub(super) fn new(
        fit: EndContinuation,
        fft: &RealFft,
        band_bins: &[usize],
        torque: &[f64],
        dt_s: f64,
    ) -> Option<EndCorrection> {
        let (n, m) = (fft.len(), torque.len());
        let last = *torque.last()?;
        let settled = torque.iter().rposition(|&t| t != last).map_or(0, |i| i + 1);
        if settled + 1 >= m {
            return None;
        }
        let start = torque.iter().position(|&t| t != 0.0)?.saturating_sub(1);
        let extension = n - m;
        let basis_spectra = (0..fit.columns())
            .flat_map(|b| {
                let mut unit = vec![0.0; fit.columns()];
                unit[b] = 1.0;
                let mut padded = vec![0.0; n];
                for (j, v) in fit.continuation(&unit).iter().enumerate() {
                    padded[m + j] = v * roll_off(j, extension);
                }
                let spectrum = fft.forward(&padded);
                band_bins
                    .iter()
                    .flat_map(|&k| [spectrum[k].re, spectrum[k].im])
                    .collect::<Vec<f64>>()
            })
            .collect();
        let angle = |k: usize, times: usize| {
            let phase = -2.0 * std::f64::consts::PI * ((k * times) % n) as f64 / n as f64;
            c64::new(phase.cos(), phase.sin())
        };
        Some(EndCorrection {
            lags: fit.tail_lags().collect(),
            fit,
            basis_spectra,
            omega: band_bins.iter().map(|&k| angle(k, 1)).collect(),
            omega_recorded: band_bins.iter().map(|&k| angle(k, m)).collect(),
            omega_extension: band_bins.iter().map(|&k| angle(k, extension)).collect(),
            extension,
            recorded: m,
            dt_s,
            forcing: torque[start..=settled].to_vec(),
            forcing_start: start,
        })
    }

    /// Each elastic mode's ringing at the record's last sample for the torque at joint
    /// index `input` of `model` (modes `modes`): the exact first-order-hold transient
    /// until the torque settles, its free decay after.
    pub(super) fn free_decays(
        &self,
        model: &Model,
        modes: &Modes,
        input: usize,
    ) -> Result<Vec<FreeDecay>, PipelineError> {
        let zeta = modal_damping(modes, model.damping())?;
        let settled = self.forcing_start + self.forcing.len() - 1;
        let after_s = (self.recorded - 1 - settled) as f64 * self.dt_s;
        let last = self.forcing[self.forcing.len() - 1];
        Ok((modes.rigid_count..modes.len())
            .filter_map(|r| {
                let (w2, z) = (modes.omega2[r], zeta[r]);
                let w = w2.sqrt();
                if !(w > 0.0 && z > 0.0 && z < 1.0) || z * w * after_s > MAX_DECAY_E_FOLDS {
                    return None;
                }
                let gain = modes.component(r, input);
                let step = ModeStep::new(w2, z, self.dt_s);
                let mut state = [0.0, 0.0];
                for pair in self.forcing.windows(2) {
                    state = step.advance(state, gain * pair[0], gain * pair[1]);
                }
                // The free part about the static deflection under the final torque.
                let (q, v) = (state[0] - gain * last / w2, state[1]);
                let s = c64::new(-z * w, w * (1.0 - z * z).sqrt());
                // Re(a) = q, Re(a s) = v.
                let a = c64::new(q, (q * s.re - v) / s.im);
                Some(FreeDecay {
                    mode: r,
                    amplitude: a * (s * after_s).exp(),
                    s,
                })
            })
            .collect())
    }

    /// Each free decay's share of the correction, for the kinds of output asked for.
    pub(super) fn spectra(
        &self,
        decays: Vec<FreeDecay>,
        strain: bool,
        acceleration: bool,
    ) -> DecaySpectra {
        let mut kept = Vec::new();
        let mut fitted = Vec::new();
        for decay in decays {
            if let Some(fit) = self.fitted(&decay) {
                fitted.push(fit);
                kept.push(decay);
            }
        }
        let shares = |wanted: bool, amplitude: &dyn Fn(&FreeDecay) -> c64| {
            if !wanted {
                return Vec::new();
            }
            let amplitudes: Vec<c64> = kept.iter().map(amplitude).collect();
            self.shares(&amplitudes, &fitted)
        };
        DecaySpectra {
            bins: self.omega.len(),
            strain: shares(strain, &|d| d.amplitude),
            acceleration: shares(acceleration, &|d| d.amplitude * d.s * d.s),
            decays: kept,
        }
    }

    /// The chain's fit of one decay's unit decay `e^{sτ}` (the coefficients of its real
    /// and imaginary parts) and the decay's own continuation (`e^{sτ}` and `e^{s̄τ}`, as
    /// the periodic response has it) on every in-band bin; `None` when the fit of it is
    /// not finite.
    fn fitted(&self, decay: &FreeDecay) -> Option<Fitted> {
        // The unit decay e^{sτ} at the fit's lags (τ = −lag), real and imaginary parts,
        // advanced lag by lag from lag 0 (the lags are a fixed stride apart).
        let rows = self.lags.len();
        let (mut re, mut im) = (vec![0.0; rows], vec![0.0; rows]);
        let unit = |lag: usize| (-decay.s * (lag as f64 * self.dt_s)).exp();
        let mut step = (0, c64::new(1.0, 0.0));
        let mut value = c64::new(1.0, 0.0);
        for (i, row) in (0..rows).rev().enumerate() {
            let lag = self.lags[row];
            if i % RESEED_LAGS == 0 {
                value = unit(lag);
            } else {
                let gap = lag - self.lags[row + 1];
                if gap != step.0 {
                    step = (gap, unit(gap));
                }
                value *= step.1;
            }
            (re[row], im[row]) = (value.re, value.im);
        }
        let (kr, ki) = (self.fit.coefficients(&re)?, self.fit.coefficients(&im)?);
        let z = (decay.s * self.dt_s).exp();
        Some(Fitted {
            kr,
            ki,
            own: self
                .own_of(z)
                .into_iter()
                .zip(self.own_of(z.conj()))
                .collect(),
        })
    }

    /// The decay `e^{sτ}` (`z = e^{sΔt}`), τ samples after the record's last, as the
    /// periodic response has it, on every in-band bin: over the padding (τ = j + 1) and
    /// wrapped onto the record from every later period (τ = E + 1 + t + p·n, summed over
    /// p ≥ 1... as 1/(1 − zⁿ)): Σ_{j<E} z^{j+1} Ω^{m+j} + z^{E+1} Σ_{t<m} (zΩ)^t / (1 − zⁿ).
    fn own_of(&self, z: c64) -> Vec<c64> {
        let one = c64::new(1.0, 0.0);
        let (e, m) = (self.extension as u32, self.recorded as u32);
        let (z_e, z_m) = (z.powu(e), z.powu(m));
        let wrap = z * z_e / (one - z_e * z_m);
        (0..self.omega.len())
            .map(|k| {
                let zw = z * self.omega[k];
                let padding = z * self.omega_recorded[k] * (one - z_e * self.omega_extension[k]);
                let record = wrap * (one - z_m * self.omega_recorded[k]);
                (padding + record) / (one - zw)
            })
            .collect()
    }

    /// Column-major, 2·bins × decays: per decay of amplitude `amplitudes[d]` (its fit
    /// `fitted[d]`), the chain's continuation of `Re(a e^{s·})` less the decay's own,
    /// on every in-band bin: the fit's basis spectra times its coefficients, one matrix
    /// product for every decay.
    fn shares(&self, amplitudes: &[c64], fitted: &[Fitted]) -> Vec<f64> {
        let (bins, columns) = (self.omega.len(), self.fit.columns());
        // C(Re(a e^{s·})) = Re(a)·C(Re) − Im(a)·C(Im).
        let weights: Vec<f64> = amplitudes
            .iter()
            .zip(fitted)
            .flat_map(|(a, f)| f.kr.iter().zip(&f.ki).map(|(r, i)| a.re * r - a.im * i))
            .collect();
        let mut shares = vec![0.0; 2 * bins * amplitudes.len()];
        if amplitudes.is_empty() {
            return shares;
        }
        matmul(
            MatMut::from_column_major_slice_mut(&mut shares, 2 * bins, amplitudes.len()),
            Accum::Replace,
            MatRef::from_column_major_slice(&self.basis_spectra, 2 * bins, columns),
            MatRef::from_column_major_slice(&weights, columns, amplitudes.len()),
            1.0,
            Par::Seq,
        );
        for ((column, a), f) in shares
            .chunks_exact_mut(2 * bins)
            .zip(amplitudes)
            .zip(fitted)
        {
            for (bin, (u, ubar)) in column.chunks_exact_mut(2).zip(&f.own) {
                let own = (a * u + a.conj() * ubar) * 0.5;
                bin[0] -= own.re;
                bin[1] -= own.im;
            }
        }
        shares
    }
}

/// One decay's fit by the chain and its own continuation ([`EndCorrection::fitted`]).
struct Fitted {
    kr: Vec<f64>,
    ki: Vec<f64>,
    own: Vec<(c64, c64)>,
}

impl DecaySpectra {
    /// The correction of each of `outputs` (of the decays' model, modes `modes`) on
    /// every in-band bin, decays of less than the output's `floors` entry in it left
    /// out: per kind of output, one matrix product of the shares with the outputs'
    /// modal coefficients.
    pub(super) fn corrections(
        &self,
        modes: &Modes,
        outputs: &[&Output],
        floors: &[f64],
    ) -> Corrections {
        let (bins, count) = (self.bins, self.decays.len());
        let mut values = Vec::new();
        let mut column = vec![0; outputs.len()];
        for acceleration in [false, true] {
            let members: Vec<usize> = (0..outputs.len())
                .filter(|&p| matches!(outputs[p], Output::Acceleration(_)) == acceleration)
                .collect();
            let shares = if acceleration {
                &self.acceleration
            } else {
                &self.strain
            };
            if members.is_empty() {
                continue;
            }
            let start = values.len() / (2 * bins).max(1);
            for (j, &p) in members.iter().enumerate() {
                column[p] = start + j;
            }
            let coefficients: Vec<f64> = members
                .iter()
                .flat_map(|&p| {
                    self.decays.iter().map(move |decay| {
                        let c = outputs[p].modal_coefficient(modes, decay.mode);
                        if decay.size_in(outputs[p], modes) < floors[p] {
                            0.0
                        } else {
                            c
                        }
                    })
                })
                .collect();
            let from = values.len();
            values.resize(from + 2 * bins * members.len(), 0.0);
            if count > 0 && shares.len() == 2 * bins * count {
                matmul(
                    MatMut::from_column_major_slice_mut(
                        &mut values[from..],
                        2 * bins,
                        members.len(),
                    ),
                    Accum::Replace,
                    MatRef::from_column_major_slice(shares, 2 * bins, count),
                    MatRef::from_column_major_slice(&coefficients, count, members.len()),
                    1.0,
                    Par::Seq,
                );
            }
        }
        Corrections {
            bins,
            values,
            column,
        }
    }
}

impl Corrections {
    /// Output `output`'s correction on the in-band bins `at` (indices into the plan's
    /// in-band bins), times `sign`, added to `data`.
    pub(super) fn add(&self, output: usize, at: &[usize], sign: f64, data: &mut [c64]) {
        let width = 2 * self.bins;
        let column = &self.values[width * self.column[output]..][..width];
        for (d, &i) in data.iter_mut().zip(at) {
            *d += c64::new(column[2 * i], column[2 * i + 1]) * sign;
        }
    }
}
