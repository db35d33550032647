//! Exact modal transients for piecewise-linear torque histories.
//!
//! Each mode obeys `q̈ + 2ζω q̇ + ω² q = f(t)`, `f = Σ_inputs φ_in T_in(t)`. With `f`
//! linear between samples (first-order hold) the state `[q, q̇]` is propagated exactly
//! over a step by `x_{k+1} = A x_k + b0 f_k + b1 f_{k+1}` ([`ModeStep`], the one
//! propagator, shared with the SRS filters of [`crate::shock`]). The acceleration is `q̈ = f − 2ζω q̇ − ω² q` at each
//! sample, so the three outputs are consistent.
//!
//! Outputs are recovered block by block as small matrix products `Φ_out · Q`. Modes
//! dropped by truncation can be replaced by their static (residual-flexibility)
//! contribution `Σ_dropped c_out φ_in / ω² · T(t)` on angles and spring torques.

use super::{modal_damping, ModeStep, Output, ResponseError, MAX_SAMPLES};
use crate::modal::Modes;
use crate::model::{Damping, Model};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use std::fmt::Write as _;

/// Time steps per block of output recovery.
const BLOCK: usize = 128;

/// Which elastic modes a transient keeps (the rigid-body modes are always kept).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModeSelection {
    All,
    /// The lowest `n` elastic modes.
    Count(usize),
    /// The elastic modes at or below a frequency, Hz.
    UpToHz(f64),
}

/// Mode truncation and whether to replace the dropped modes by their static contribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truncation {
    pub keep: ModeSelection,
    pub static_correction: bool,
}

impl Truncation {
    /// Every mode kept.
    pub fn none() -> Truncation {
        Truncation {
            keep: ModeSelection::All,
            static_correction: true,
        }
    }
}

/// What a truncation drops.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TruncationReport {
    pub kept_elastic: usize,
    pub total_elastic: usize,
    pub highest_kept_hz: Option<f64>,
    pub lowest_dropped_hz: Option<f64>,
    pub static_correction: bool,
    /// Per output, in the plan's order.
    pub outputs: Vec<OutputTruncation>,
}

/// What a truncation drops from one output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OutputTruncation {
    /// For angles and torques: the share of the output's elastic static flexibility to
    /// the inputs (`Σ c φ_in / ω²`) that the dropped modes carry (largest over inputs);
    /// with the static correction this part is restored, without it it is lost. It can
    /// exceed 1 when the kept modes overshoot the static value.
    /// `None` for velocities and accelerations, which the correction does not cover.
    pub dropped_static_share: Option<f64>,
}

/// Initial angles and angular velocities of every joint (in the model's joint order),
/// projected on the kept modes (`q0 = Φᵀ M θ0`).
#[derive(Debug, Clone, PartialEq)]
pub struct InitialConditions {
    pub angle_rad: Vec<f64>,
    pub velocity_rad_s: Vec<f64>,
}

/// Output time histories at `start_s + k·dt_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    pub start_s: f64,
    pub dt_s: f64,
    pub outputs: Vec<Output>,
    /// One history per output.
    pub values: Vec<Vec<f64>>,
}

impl Response {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.values.first().map_or(0, Vec::len)
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Time of sample `k`, s.
    pub fn time_s(&self, k: usize) -> f64 {
        self.start_s + k as f64 * self.dt_s
    }

    /// CSV text: a `time_s` column, then one column per output named by
    /// [`Output::column_name`].
    pub fn to_csv(&self, model: &Model) -> String {
        let mut out = String::from("time_s");
        for o in &self.outputs {
            let _ = write!(out, ",{}", o.column_name(model));
        }
        out.push('\n');
        for k in 0..self.len() {
            let _ = write!(out, "{}", self.time_s(k));
            for v in &self.values {
                let _ = write!(out, ",{:e}", v[k]);
            }
            out.push('\n');
        }
        out
    }

    /// Largest `|self − other|` per output (same outputs and samples expected).
    pub fn peak_difference(&self, other: &Response) -> Vec<f64> {
        self.values
            .iter()
            .zip(&other.values)
            .map(|(a, b)| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max)
            })
            .collect()
    }
}

/// Modal state and block buffers of a running transient.
struct State {
    q: Vec<f64>,
    v: Vec<f64>,
    /// Modal forces at the last and the next sample.
    f_prev: Vec<f64>,
    f_next: Vec<f64>,
    /// q, q̇, q̈ of the block's samples, modes × samples, column-major.
    blocks: [Vec<f64>; 3],
}

/// One block of steps, run with the best SIMD instruction set of the machine (pulp picks
/// it at run time), so that the loop over modes vectorizes beyond the baseline SSE2.
struct BlockStep<'a> {
    plan: &'a TransientPlan,
    torques: &'a [&'a [f64]],
    start: usize,
    len: usize,
    state: &'a mut State,
}

impl pulp::WithSimd for BlockStep<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        self.plan
            .step_block(self.torques, self.start, self.len, self.state);
    }
}

/// The outputs read from one modal state vector (`q`, `q̇` or `q̈`).
#[derive(Debug, Clone)]
struct StateReadout {
    /// Indices into the plan's outputs.
    rows: Vec<usize>,
    /// Modal coefficients, rows × kept modes, column-major without padding. faer's gemm
    /// kernels compute whole SIMD panels; with the row padding of a `Mat` (left
    /// uninitialized, presumably holding denormals at times) the 70-mode benchmark ran
    /// 4–5 times slower.
    coefficients: Vec<f64>,
}

/// Per-mode recursion coefficients, structure of arrays over the kept modes.
#[derive(Debug, Clone, Default)]
struct Recursion {
    a00: Vec<f64>,
    a01: Vec<f64>,
    a10: Vec<f64>,
    a11: Vec<f64>,
    b0q: Vec<f64>,
    b1q: Vec<f64>,
    b0v: Vec<f64>,
    b1v: Vec<f64>,
    two_zeta_omega: Vec<f64>,
    omega2: Vec<f64>,
}

/// A modal transient prepared for one model, time step, set of inputs and outputs and
/// truncation; [`TransientPlan::run`] applies it to torque histories.
#[derive(Debug, Clone)]
pub struct TransientPlan {
    dt_s: f64,
    inputs: Vec<usize>,
    outputs: Vec<Output>,
    recursion: Recursion,
    /// φ of each input in each kept mode, `[input][mode]`.
    input_gain: Vec<Vec<f64>>,
    /// Recoveries from q (angles, torques), q̇ (velocities) and q̈ (accelerations).
    readouts: [StateReadout; 3],
    /// Static correction per output and input, `[output][input]`.
    residual: Vec<Vec<f64>>,
    /// `φ_r,j · m_j` for the kept modes, `[mode][joint]`, to project initial conditions.
    projection: Vec<Vec<f64>>,
    joints: usize,
    report: TruncationReport,
}

impl TransientPlan {
    /// Prepares the transient of `model` (with its `modes`) for torques at joint indices
    /// `inputs`, sampled every `dt_s`, and the given outputs.
    pub fn new(
        model: &Model,
        modes: &Modes,
        damping: &Damping,
        dt_s: f64,
        inputs: &[usize],
        outputs: &[Output],
        truncation: Truncation,
    ) -> Result<TransientPlan, ResponseError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(ResponseError::BadTimeStep { dt_s });
        }
        let zeta = modal_damping(modes, damping)?;
        let kept = kept_modes(modes, truncation.keep);
        let dropped: Vec<usize> = (modes.rigid_count..modes.len())
            .filter(|r| !kept.contains(r))
            .collect();

        let recursion = Recursion::new(modes, &zeta, &kept, dt_s);
        let input_gain = inputs
            .iter()
            .map(|&i| kept.iter().map(|&r| modes.component(r, i)).collect())
            .collect();
        let readouts = [0, 1, 2].map(|state| readout(modes, &kept, outputs, state));
        let residual = outputs
            .iter()
            .map(|o| {
                inputs
                    .iter()
                    .map(|&i| {
                        if truncation.static_correction && corrected(o) {
                            static_flexibility(modes, o, i, &dropped)
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        let report = truncation_report(modes, &kept, &dropped, inputs, outputs, truncation);
        let projection = kept
            .iter()
            .map(|&r| {
                (0..model.len())
                    .map(|j| modes.component(r, j) * model.joints()[j].mass_inertia)
                    .collect()
            })
            .collect();
        Ok(TransientPlan {
            dt_s,
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            recursion,
            input_gain,
            readouts,
            residual,
            projection,
            joints: model.len(),
            report,
        })
    }

    /// Time step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Number of modes integrated (rigid-body modes included).
    pub fn mode_count(&self) -> usize {
        self.recursion.omega2.len()
    }

    /// The outputs, in the order of [`Response::values`].
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    /// What the truncation drops.
    pub fn truncation_report(&self) -> &TruncationReport {
        &self.report
    }

    /// The response from rest to `torques` (one history per input, samples every
    /// [`TransientPlan::dt_s`] from t = 0, linear between samples).
    pub fn run(&self, torques: &[&[f64]]) -> Result<Response, ResponseError> {
        let m = self.mode_count();
        self.check(torques)?;
        Ok(self.integrate(torques, vec![0.0; m], vec![0.0; m]))
    }

    /// The response to `torques` from the given initial angles and velocities.
    pub fn run_from(
        &self,
        torques: &[&[f64]],
        initial: &InitialConditions,
    ) -> Result<Response, ResponseError> {
        self.check(torques)?;
        let joints = self.joints;
        for given in [initial.angle_rad.len(), initial.velocity_rad_s.len()] {
            if given != joints {
                return Err(ResponseError::InitialLength { given, joints });
            }
        }
        let project = |x: &[f64]| -> Vec<f64> {
            self.projection
                .iter()
                .map(|row| row.iter().zip(x).map(|(p, v)| p * v).sum())
                .collect()
        };
        Ok(self.integrate(
            torques,
            project(&initial.angle_rad),
            project(&initial.velocity_rad_s),
        ))
    }

    fn check(&self, torques: &[&[f64]]) -> Result<(), ResponseError> {
        if torques.len() != self.inputs.len() {
            return Err(ResponseError::InputCount {
                expected: self.inputs.len(),
                count: torques.len(),
            });
        }
        let lengths: Vec<usize> = torques.iter().map(|t| t.len()).collect();
        if lengths.iter().any(|&n| n == 0 || n != lengths[0]) {
            return Err(ResponseError::InputLength { lengths });
        }
        let values = lengths
            .first()
            .map_or(0, |&n| n.saturating_mul(self.outputs.len()));
        if values > MAX_SAMPLES {
            return Err(ResponseError::TooManySamples {
                what: "the response (samples × outputs)",
                count: values as f64,
                limit: MAX_SAMPLES,
            });
        }
        for (input, t) in torques.iter().enumerate() {
            if let Some(index) = t.iter().position(|v| !v.is_finite()) {
                return Err(ResponseError::NonFiniteTorque {
                    input,
                    index,
                    value: t[index],
                });
            }
        }
        Ok(())
    }

    fn integrate(&self, torques: &[&[f64]], q: Vec<f64>, v: Vec<f64>) -> Response {
        let n = torques.first().map_or(0, |t| t.len());
        let m = self.mode_count();
        let mut values = vec![vec![0.0; n]; self.outputs.len()];
        let mut state = State {
            q,
            v,
            f_prev: vec![0.0; m],
            f_next: vec![0.0; m],
            // A state no output reads gets one column, rewritten every step (in L1).
            blocks: self.readouts.each_ref().map(|r| {
                let columns = if r.rows.is_empty() { 1 } else { BLOCK };
                vec![0.0; m * columns]
            }),
        };
        self.modal_force(torques, 0, &mut state.f_prev);
        let arch = pulp::Arch::new();
        let mut start = 0;
        while start < n {
            let len = BLOCK.min(n - start);
            arch.dispatch(BlockStep {
                plan: self,
                torques,
                start,
                len,
                state: &mut state,
            });
            self.recover(&state.blocks, start, len, torques, &mut values);
            start += len;
        }
        Response {
            start_s: 0.0,
            dt_s: self.dt_s,
            outputs: self.outputs.clone(),
            values,
        }
    }

    /// Advances every mode over samples `start .. start + len`, filling the block buffers.
    #[inline(always)]
    fn step_block(&self, torques: &[&[f64]], start: usize, len: usize, state: &mut State) {
        let m = self.mode_count();
        let [qb, vb, ab] = &mut state.blocks;
        for j in 0..len {
            // Column j of a block buffer, or its only column when no output reads it.
            let column = |block: &[f64]| {
                let c = if block.len() > m { j } else { 0 };
                c * m..(c + 1) * m
            };
            let (cq, cv, ca) = (column(qb), column(vb), column(ab));
            let out = [&mut qb[cq], &mut vb[cv], &mut ab[ca]];
            let k = start + j;
            if k == 0 {
                self.recursion
                    .initial(&state.q, &state.v, &state.f_prev, out);
                continue;
            }
            self.modal_force(torques, k, &mut state.f_next);
            self.recursion.advance(
                &mut state.q,
                &mut state.v,
                &state.f_prev,
                &state.f_next,
                out,
            );
            std::mem::swap(&mut state.f_prev, &mut state.f_next);
        }
    }

    /// `f_r = Σ_inputs φ_in,r T_in[k]` into `force` (the first input assigns, so that no
    /// clearing pass stalls the loads that follow).
    #[inline(always)]
    fn modal_force(&self, torques: &[&[f64]], k: usize, force: &mut [f64]) {
        for (i, (gain, t)) in self.input_gain.iter().zip(torques).enumerate() {
            let tk = t[k];
            let force = &mut force[..gain.len()];
            if i == 0 {
                for (f, g) in force.iter_mut().zip(gain) {
                    *f = g * tk;
                }
            } else {
                for (f, g) in force.iter_mut().zip(gain) {
                    *f += g * tk;
                }
            }
        }
    }

    /// Writes the outputs of samples `start .. start + len` from the block buffers.
    fn recover(
        &self,
        blocks: &[Vec<f64>; 3],
        start: usize,
        len: usize,
        torques: &[&[f64]],
        values: &mut [Vec<f64>],
    ) {
        let m = self.mode_count();
        for (readout, block) in self.readouts.iter().zip(blocks) {
            if readout.rows.is_empty() {
                continue;
            }
            let states = MatRef::from_column_major_slice(&block[..m * len], m, len);
            let mut y = Mat::<f64>::zeros(readout.rows.len(), len);
            matmul(
                y.as_mut(),
                Accum::Replace,
                MatRef::from_column_major_slice(&readout.coefficients, readout.rows.len(), m),
                states,
                1.0,
                Par::Seq,
            );
            for (row, &o) in readout.rows.iter().enumerate() {
                let out = &mut values[o][start..start + len];
                for (j, value) in out.iter_mut().enumerate() {
                    *value = y[(row, j)];
                }
                for (&d, t) in self.residual[o].iter().zip(torques) {
                    if d != 0.0 {
                        for (value, &tk) in out.iter_mut().zip(&t[start..start + len]) {
                            *value += d * tk;
                        }
                    }
                }
            }
        }
    }
}

impl Recursion {
    /// The recursion of the `kept` modes over `dt_s`.
    fn new(modes: &Modes, zeta: &[f64], kept: &[usize], dt_s: f64) -> Recursion {
        let mut recursion = Recursion::default();
        for &r in kept {
            let step = ModeStep::new(modes.omega2[r], zeta[r], dt_s);
            recursion.a00.push(step.a[0][0]);
            recursion.a01.push(step.a[0][1]);
            recursion.a10.push(step.a[1][0]);
            recursion.a11.push(step.a[1][1]);
            recursion.b0q.push(step.b0[0]);
            recursion.b1q.push(step.b1[0]);
            recursion.b0v.push(step.b0[1]);
            recursion.b1v.push(step.b1[1]);
            recursion
                .two_zeta_omega
                .push(2.0 * zeta[r] * modes.omega2[r].sqrt());
            recursion.omega2.push(modes.omega2[r]);
        }
        recursion
    }

    /// Writes the state and acceleration of sample 0.
    fn initial(&self, q: &[f64], v: &[f64], f: &[f64], out: [&mut [f64]; 3]) {
        let [qo, vo, ao] = out;
        qo.copy_from_slice(q);
        vo.copy_from_slice(v);
        for r in 0..q.len() {
            ao[r] = f[r] - self.two_zeta_omega[r] * v[r] - self.omega2[r] * q[r];
        }
    }

    /// One exact step of every mode; writes the new q, q̇, q̈ into `out`. A tight loop
    /// over arrays of equal length, which the compiler vectorizes.
    #[inline(always)]
    fn advance(&self, q: &mut [f64], v: &mut [f64], f0: &[f64], f1: &[f64], out: [&mut [f64]; 3]) {
        let m = q.len();
        let [qo, vo, ao] = out;
        let (qo, vo, ao) = (&mut qo[..m], &mut vo[..m], &mut ao[..m]);
        let (v, f0, f1) = (&mut v[..m], &f0[..m], &f1[..m]);
        let (a00, a01, a10, a11) = (
            &self.a00[..m],
            &self.a01[..m],
            &self.a10[..m],
            &self.a11[..m],
        );
        let (b0q, b1q, b0v, b1v) = (
            &self.b0q[..m],
            &self.b1q[..m],
            &self.b0v[..m],
            &self.b1v[..m],
        );
        let (c, w2) = (&self.two_zeta_omega[..m], &self.omega2[..m]);
        for r in 0..m {
            let qn = a00[r] * q[r] + a01[r] * v[r] + b0q[r] * f0[r] + b1q[r] * f1[r];
            let vn = a10[r] * q[r] + a11[r] * v[r] + b0v[r] * f0[r] + b1v[r] * f1[r];
            q[r] = qn;
            v[r] = vn;
            qo[r] = qn;
            vo[r] = vn;
            ao[r] = f1[r] - c[r] * vn - w2[r] * qn;
        }
    }
}

/// Whether the static correction covers an output (angles and spring torques).
fn corrected(output: &Output) -> bool {
    matches!(output, Output::Angle(_) | Output::Torque(_))
}

/// `Σ_r c_out,r φ_in,r / ω_r²` over the elastic modes `set`: the output per unit static
/// torque at joint `input` that those modes carry.
fn static_flexibility(modes: &Modes, output: &Output, input: usize, set: &[usize]) -> f64 {
    set.iter()
        .map(|&r| output.modal_coefficient(modes, r) * modes.component(r, input) / modes.omega2[r])
        .sum()
}

fn truncation_report(
    modes: &Modes,
    kept: &[usize],
    dropped: &[usize],
    inputs: &[usize],
    outputs: &[Output],
    truncation: Truncation,
) -> TruncationReport {
    let elastic: Vec<usize> = (modes.rigid_count..modes.len()).collect();
    let share = |o: &Output| {
        inputs
            .iter()
            .map(|&i| {
                let total = static_flexibility(modes, o, i, &elastic);
                let lost = static_flexibility(modes, o, i, dropped);
                if total == 0.0 {
                    0.0
                } else {
                    (lost / total).abs()
                }
            })
            .fold(0.0, f64::max)
    };
    TruncationReport {
        kept_elastic: kept.len() - modes.rigid_count,
        total_elastic: elastic.len(),
        highest_kept_hz: kept
            .last()
            .filter(|&&r| !modes.is_rigid(r))
            .map(|&r| modes.frequency_hz[r]),
        lowest_dropped_hz: dropped.first().map(|&r| modes.frequency_hz[r]),
        static_correction: truncation.static_correction,
        outputs: outputs
            .iter()
            .map(|o| OutputTruncation {
                dropped_static_share: corrected(o).then(|| share(o)),
            })
            .collect(),
    }
}

/// Indices of the kept modes: the rigid-body modes, then the selected elastic ones.
fn kept_modes(modes: &Modes, keep: ModeSelection) -> Vec<usize> {
    (0..modes.len())
        .filter(|&r| match (modes.elastic_index(r), keep) {
            (None, _) | (Some(_), ModeSelection::All) => true,
            (Some(e), ModeSelection::Count(n)) => e <= n,
            (Some(_), ModeSelection::UpToHz(f)) => modes.frequency_hz[r] <= f,
        })
        .collect()
}

/// The readout of the outputs that read state `state` (0: q, 1: q̇, 2: q̈).
fn readout(modes: &Modes, kept: &[usize], outputs: &[Output], state: usize) -> StateReadout {
    let reads = |o: &Output| match o {
        Output::Angle(_) | Output::Torque(_) => 0,
        Output::Velocity(_) => 1,
        Output::Acceleration(_) => 2,
    };
    let rows: Vec<usize> = (0..outputs.len())
        .filter(|&o| reads(&outputs[o]) == state)
        .collect();
    let coefficients = kept
        .iter()
        .flat_map(|&r| {
            rows.iter()
                .map(move |&o| outputs[o].modal_coefficient(modes, r))
        })
        .collect();
    StateReadout { rows, coefficients }
}
