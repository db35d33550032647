//! Frequency response functions: the steady-state response of an output to a unit
//! harmonic torque at an input joint, by modal superposition (all modes, no truncation).

use super::{modal_damping, Output, ResponseError, MAX_SAMPLES};
use crate::modal::Modes;
use crate::model::{Damping, Model};
use faer::linalg::matmul::matmul;
use faer::{c64, Accum, MatMut, MatRef, Par};
use std::f64::consts::PI;

/// A frequency response function from a torque at one joint to one [`Output`], ready to
/// be evaluated at any frequency.
///
/// With modal gains `g_r = φ_in,r · c_out,r` (`c` the output's modal coefficient):
/// the angle is `−g_rigid/ω² + Σ_elastic g_r / (ω_r² − ω² + 2iζ_r ω_r ω)`, the velocity
/// `iω` times it, the acceleration `−ω²` times it (so the rigid-body term of the
/// acceleration is the constant `g_rigid`), and a spring's torque is the angle form with
/// the spring's coefficients `k·(φa − φb)` (zero in a rigid-body mode).
#[derive(Debug, Clone)]
pub struct Frf {
    output: Output,
    /// Σ over rigid-body modes of φ_in φ_out.
    rigid_gain: f64,
    omega2: Vec<f64>,
    two_zeta_omega: Vec<f64>,
    gain: Vec<f64>,
}

impl Frf {
    /// The FRF from a torque at joint index `input_joint` to `output`, with the modal
    /// damping of `damping`.
    pub fn new(
        model: &Model,
        modes: &Modes,
        input_joint: usize,
        output: Output,
        damping: &Damping,
    ) -> Result<Frf, ResponseError> {
        // Shapes have a row per joint, then one per modal coordinate of components.
        debug_assert!(model.len() <= modes.shapes.nrows());
        let zeta = modal_damping(modes, damping)?;
        let gain_of =
            |r: usize| modes.component(r, input_joint) * output.modal_coefficient(modes, r);
        let rigid_gain = (0..modes.rigid_count).map(gain_of).sum();
        let elastic = modes.rigid_count..modes.len();
        Ok(Frf {
            output,
            rigid_gain,
            omega2: elastic.clone().map(|r| modes.omega2[r]).collect(),
            two_zeta_omega: elastic
                .clone()
                .map(|r| 2.0 * zeta[r] * modes.omega2[r].sqrt())
                .collect(),
            gain: elastic.map(gain_of).collect(),
        })
    }

    /// The output this FRF is of.
    pub fn output(&self) -> Output {
        self.output
    }

    /// Whether the FRF is finite at 0 Hz (false for the angle and velocity of a joint
    /// that the rigid-body mode moves).
    pub fn is_finite_at_zero(&self) -> bool {
        matches!(self.output, Output::Acceleration(_) | Output::Torque(_)) || self.rigid_gain == 0.0
    }

    /// The complex response at `frequency_hz` (infinite at 0 Hz when
    /// [`Frf::is_finite_at_zero`] is false).
    pub fn eval(&self, frequency_hz: f64) -> c64 {
        let w = 2.0 * PI * frequency_hz;
        let w2 = w * w;
        let elastic: c64 = self
            .omega2
            .iter()
            .zip(&self.two_zeta_omega)
            .zip(&self.gain)
            .map(|((&wr2, &c), &g)| c64::new(g, 0.0) / c64::new(wr2 - w2, c * w))
            .sum();
        self.with_rigid(w, elastic)
    }

    /// The elastic modes' factors `1/(ω_r² − ω² + 2iζ_r ω_r ω)` at `frequency_hz`, computed
    /// once for the FRFs of every output of one model and damping
    /// ([`Frf::eval_factored`]).
    pub fn pole_factors(&self, frequency_hz: &[f64]) -> PoleFactors {
        let (modes, bins) = (self.omega2.len(), frequency_hz.len());
        // Column-major, modes × 2·bins: the real parts, then the imaginary parts.
        let mut table = vec![0.0; modes * 2 * bins];
        let (re_part, im_part) = table.split_at_mut(modes * bins);
        for ((&f, re), im) in frequency_hz
            .iter()
            .zip(re_part.chunks_exact_mut(modes.max(1)))
            .zip(im_part.chunks_exact_mut(modes.max(1)))
        {
            let w = 2.0 * PI * f;
            // 1/(a + ib) = (a − ib)/(a² + b²), one division per mode (vectorized).
            for (((re, im), &wr2), &c) in re
                .iter_mut()
                .zip(im.iter_mut())
                .zip(&self.omega2)
                .zip(&self.two_zeta_omega)
            {
                let (a, b) = (wr2 - w * w, c * w);
                let scale = 1.0 / (a * a + b * b);
                *re = a * scale;
                *im = -b * scale;
            }
        }
        PoleFactors {
            frequency_hz: frequency_hz.to_vec(),
            omega2: self.omega2.clone(),
            two_zeta_omega: self.two_zeta_omega.clone(),
            table,
        }
    }

    /// [`Frf::eval`] of each of `frfs` at each of the factors' frequencies, by one
    /// matrix product of their modal gains with the factors (no division per mode,
    /// frequency and output). The FRFs must be of the factors' modes and damping (any
    /// outputs of one model and input), else `None`.
    pub fn eval_factored(frfs: &[Frf], factors: &PoleFactors) -> Option<Vec<Vec<c64>>> {
        if frfs
            .iter()
            .any(|f| f.omega2 != factors.omega2 || f.two_zeta_omega != factors.two_zeta_omega)
        {
            return None;
        }
        let (modes, bins) = (factors.omega2.len(), factors.frequency_hz.len());
        if bins == 0 {
            return Some(vec![Vec::new(); frfs.len()]);
        }
        // Column-major, modes × outputs: an output's gains are a column.
        let gains: Vec<f64> = frfs.iter().flat_map(|f| f.gain.iter().copied()).collect();
        // 2·bins × outputs = tableᵀ · gains: an output's sums are one contiguous column,
        // its real parts then its imaginary parts.
        let mut sums = vec![0.0; 2 * bins * frfs.len()];
        if modes > 0 {
            matmul(
                MatMut::from_column_major_slice_mut(&mut sums, 2 * bins, frfs.len()),
                Accum::Replace,
                MatRef::from_column_major_slice(&factors.table, modes, 2 * bins).transpose(),
                MatRef::from_column_major_slice(&gains, modes, frfs.len()),
                1.0,
                Par::Seq,
            );
        }
        let w: Vec<f64> = factors.frequency_hz.iter().map(|&f| 2.0 * PI * f).collect();
        Some(
            frfs.iter()
                .zip(sums.chunks_exact(2 * bins))
                .map(|(frf, column)| {
                    let (re, im) = column.split_at(bins);
                    w.iter()
                        .zip(re.iter().zip(im))
                        .map(|(&w, (&re, &im))| frf.with_rigid(w, c64::new(re, im)))
                        .collect()
                })
                .collect(),
        )
    }

    /// Each of `frfs` at each of `frequency_hz`: in blocks of `GRID_BLOCK` (4096)
    /// frequencies by [`Frf::eval_factored`] where they share their poles (outputs of
    /// one model, input and damping), else one [`Frf::eval`] at a time.
    pub fn eval_grid(frfs: &[Frf], frequency_hz: &[f64]) -> Vec<Vec<c64>> {
        let Some(first) = frfs.first() else {
            return Vec::new();
        };
        let mut values = vec![Vec::with_capacity(frequency_hz.len()); frfs.len()];
        for block in frequency_hz.chunks(GRID_BLOCK) {
            match Frf::eval_factored(frfs, &first.pole_factors(block)) {
                Some(factored) => {
                    for (v, f) in values.iter_mut().zip(factored) {
                        v.extend(f);
                    }
                }
                None => {
                    for (v, frf) in values.iter_mut().zip(frfs) {
                        v.extend(block.iter().map(|&f| frf.eval(f)));
                    }
                }
            }
        }
        values
    }

    /// The output's response at `w` rad/s from the elastic modes' sum (of the angle form).
    fn with_rigid(&self, w: f64, elastic: c64) -> c64 {
        let w2 = w * w;
        // The rigid-body angle −g/ω², kept out of 0/0 when g = 0.
        let rigid = |power: i32| {
            if self.rigid_gain == 0.0 {
                0.0
            } else {
                -self.rigid_gain / w.powi(power)
            }
        };
        match self.output {
            Output::Angle(_) | Output::Torque(_) => elastic + rigid(2),
            Output::Velocity(_) => c64::new(0.0, w) * elastic + c64::new(0.0, rigid(1)),
            Output::Acceleration(_) => elastic * -w2 + self.rigid_gain,
        }
    }

    /// The response at each frequency, Hz; every frequency must be finite and not
    /// negative, and above 0 when the FRF is infinite there.
    pub fn eval_many(&self, frequency_hz: &[f64]) -> Result<Vec<c64>, ResponseError> {
        for &f in frequency_hz {
            if !(f.is_finite() && f >= 0.0) {
                return Err(ResponseError::BadFrequency { frequency_hz: f });
            }
            if f == 0.0 && !self.is_finite_at_zero() {
                return Err(ResponseError::ZeroFrequency {
                    quantity: self.output.quantity(),
                });
            }
        }
        Ok(frequency_hz.iter().map(|&f| self.eval(f)).collect())
    }
}

/// Frequencies per block of [`Frf::eval_grid`] (its pole factors and sums stay a few
/// MB whatever the grid).
const GRID_BLOCK: usize = 4096;

/// The elastic modes' factors of one model on a frequency grid (see
/// [`Frf::pole_factors`]), row by mode.
#[derive(Debug, Clone)]
pub struct PoleFactors {
    frequency_hz: Vec<f64>,
    omega2: Vec<f64>,
    two_zeta_omega: Vec<f64>,
    /// Column-major, modes × 2·bins: the factors' real parts, then their imaginary parts.
    table: Vec<f64>,
}

/// The frequencies of a real FFT of `len` samples at `dt_s`: `k / (len·dt)`,
/// `k = 0 ..= len/2`.
pub fn fft_grid_hz(len: usize, dt_s: f64) -> Result<Vec<f64>, ResponseError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(ResponseError::BadTimeStep { dt_s });
    }
    if len / 2 >= MAX_SAMPLES {
        return Err(ResponseError::TooManySamples {
            what: "the FFT grid",
            count: (len / 2 + 1) as f64,
            limit: MAX_SAMPLES,
        });
    }
    let df = 1.0 / (len as f64 * dt_s);
    Ok((0..=len / 2).map(|k| k as f64 * df).collect())
}

/// Parses a grid `START:STOP:STEP` (Hz, STOP included when on the grid).
pub fn parse_grid_hz(text: &str) -> Result<Vec<f64>, ResponseError> {
    let bad = |problem: &str| ResponseError::BadGrid {
        text: text.to_string(),
        problem: problem.to_string(),
    };
    let parts: Vec<&str> = text.split(':').map(str::trim).collect();
    let [start, stop, step] = parts[..] else {
        return Err(bad("write it as START:STOP:STEP, in Hz (e.g. 0:150:0.1)"));
    };
    let number = |s: &str, what: &str| {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(&format!("{what} `{s}` is not a finite number")))
    };
    let (start, stop, step) = (
        number(start, "START")?,
        number(stop, "STOP")?,
        number(step, "STEP")?,
    );
    if start < 0.0 || stop < start {
        return Err(bad("it needs 0 ≤ START ≤ STOP"));
    }
    if step <= 0.0 {
        return Err(bad("STEP must be positive"));
    }
    let count = ((stop - start) / step * (1.0 + 1e-12)).floor() + 1.0;
    if count > MAX_SAMPLES as f64 {
        return Err(bad(&format!(
            "{count:e} frequencies, more than the limit {MAX_SAMPLES}; use a coarser STEP"
        )));
    }
    let count = count as usize;
    Ok((0..count).map(|k| start + k as f64 * step).collect())
}
