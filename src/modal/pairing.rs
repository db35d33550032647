//! A model's modes against the modes identified from a record: which identified mode
//! is which model mode, by how much they differ, which are missing on either side,
//! and whether the difference is beyond the identification's uncertainty.
//!
//! **What the model predicts a record shows.** A torque `T(t)` at the input joint `i`
//! (zero before the record, constant once the forcing is over) leaves in mode `r` the
//! free acceleration `φ_o φ_i · 2 Re(c e^{p t})` at output joint `o`, with `p` the
//! model's pole (its frequency and modal damping),
//! `c = p D(p) / (p − p̄)` and `D(p) = ∫ Ṫ(τ) e^{−pτ} dτ` (the torque linear between
//! samples, as the rest of `beco` takes it). [`predicted_modes`] evaluates this at the
//! identification window's start, so the model's amplitudes are in the same unit and at
//! the same time as the identified ones. A mode is *visible* when that amplitude is
//! above what the record could detect: [`IdentifyOptions::min_significance`] times
//! the standard deviation an amplitude of that decay would have in the record's noise.
//! A visible mode the record does not show is *missing*; [`disagreements`] warns of it
//! only when the record would show it well above the threshold fitted together with
//! the model's other modes ([`PredictedMode::separate_visibility`]): the decay rate and
//! frequency, fitted too, and a neighbour the window does not separate take much of an
//! amplitude's precision (at 20 dB the Ranger's 171.3 and 177.6 Hz modes are each
//! 2–4× less significant beside the other than alone).
//!
//! **Pairing.** An optimal assignment (Hungarian algorithm) of identified to model
//! modes minimizes `Σ (ln(f_id/f_model)/0.02)² + (ln(A_id/A_model)/ln 3)²` (the
//! amplitude term capped at 9), with a penalty of 9 for a model mode the model says is
//! invisible at the outputs and a cost of 25 (a 10 % frequency difference) for leaving
//! an identified mode unpaired; no pair is more than 10 % apart in frequency. A visible
//! model mode left unpaired that is a neighbour of a paired model mode (closer than the
//! sum of their half-power bandwidths plus two frequency resolutions of the window,
//! [`identify::neighbours`], the paired one's bandwidth the wider of the model's and the
//! identified mode's) is reported as *unresolved* with it: the window cannot be relied
//! on to separate them (at 20 dB the Ranger's 171.3 and 177.6 Hz modes show as one
//! pole, the other left below the significance threshold, while the deconvolved torque's
//! noise makes the model predict the lost one several times above what the record could
//! detect), so the record is not asked to show it alone. The comparison then takes the
//! span of the model modes it merges, widened on each side by the paired model mode's
//! half bandwidth `ζf` (the one pole fitted to two modes the record does not separate
//! may sit that far outside them), and does not judge the merged pole's damping.
//!
//! [`IdentifyOptions::min_significance`]: crate::signal::identify::IdentifyOptions

use super::Modes;
use crate::model::Model;
use crate::signal::identify::{self, ExpectedMode, Identification, IdentifiedMode, PooledEstimate};
use faer::c64;

/// A model mode as the record's outputs should show it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PredictedMode {
    /// 1-based elastic mode number of the model.
    pub elastic_index: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    /// Amplitude of the mode's free decay at each output at the window's start, in
    /// the output's unit (rad/s² for a joint's angular acceleration).
    pub amplitudes: Vec<f64>,
    /// The smallest amplitude at each output the identification could have reported.
    pub detectable: Vec<f64>,
    /// The significance the record would give the mode, fitted with every other model
    /// mode of the band ([`identify::expected_significance`]), over the identification's
    /// threshold: what the record can show of it apart from its neighbours.
    pub separate_visibility: f64,
}

impl PredictedMode {
    /// Whether the model expects the record to show this mode at some output.
    pub fn visible(&self) -> bool {
        self.amplitudes
            .iter()
            .zip(&self.detectable)
            .any(|(a, d)| a >= d)
    }

    /// The largest ratio of predicted to detectable amplitude over the outputs.
    pub fn visibility(&self) -> f64 {
        self.amplitudes
            .iter()
            .zip(&self.detectable)
            .map(|(a, d)| if *d > 0.0 { a / d } else { f64::INFINITY })
            .fold(0.0, f64::max)
    }
}

/// The torque that produced the free decay: samples every `dt_s` from the record's
/// start (the first taken as the state of rest), and the window's start, s.
#[derive(Debug, Clone, Copy)]
pub struct Forcing<'a> {
    pub torque: &'a [f64],
    pub dt_s: f64,
    pub window_start_s: f64,
}

/// The elastic modes of `model` up to the top of the identification's band, with the
/// amplitudes they should have in the identification window at the joints `outputs`
/// (row indices) for the torque `forcing` at the joint `input`, and the amplitudes
/// `identification` could have detected there.
pub fn predicted_modes(
    model: &Model,
    modes: &Modes,
    input: usize,
    outputs: &[usize],
    forcing: Forcing<'_>,
    identification: &Identification,
    min_significance: f64,
) -> Vec<PredictedMode> {
    let max_frequency_hz = identification.band_hz.1;
    let elastic: Vec<usize> = (modes.rigid_count..modes.len())
        .filter(|&r| modes.frequency_hz[r] <= max_frequency_hz)
        .collect();
    let expected: Vec<ExpectedMode> = elastic
        .iter()
        .map(|&r| {
            let shape: Vec<f64> = outputs.iter().map(|&o| modes.component(r, o)).collect();
            expected_mode(
                modes.omega2[r],
                model.damping().zeta(r - modes.rigid_count + 1),
                modes.component(r, input),
                &shape,
                forcing,
            )
        })
        .collect();
    let significance = identify::expected_significance(identification, &expected);
    expected
        .into_iter()
        .zip(significance)
        .zip(elastic)
        .map(|((mode, significance), r)| {
            let decay_per_s = mode.damping_ratio * std::f64::consts::TAU * mode.frequency_hz;
            PredictedMode {
                elastic_index: r - modes.rigid_count + 1,
                frequency_hz: mode.frequency_hz,
                damping_ratio: mode.damping_ratio,
                amplitudes: mode.amplitudes.iter().map(|a| a.norm()).collect(),
                detectable: (0..outputs.len())
                    .map(|a| detectable_amplitude(identification, a, decay_per_s, min_significance))
                    .collect(),
                separate_visibility: significance / min_significance,
            }
        })
        .collect()
}

/// A mode of eigenvalue `omega2` (rad²/s², unit generalized mass) and damping ratio
/// `zeta` as the torque `forcing` leaves it in the window: at each output its complex
/// amplitude `2 φ_o φ_i c e^{p t_w}` (see the module docs), `phi_input` its shape at the
/// input joint and `phi_outputs` at the outputs.
pub fn expected_mode(
    omega2: f64,
    zeta: f64,
    phi_input: f64,
    phi_outputs: &[f64],
    forcing: Forcing<'_>,
) -> ExpectedMode {
    let omega = omega2.max(0.0).sqrt();
    let pole = c64::new(-zeta * omega, omega * (1.0 - zeta * zeta).max(0.0).sqrt());
    let free = free_amplitude(pole, forcing) * phi_input;
    ExpectedMode {
        frequency_hz: omega / std::f64::consts::TAU,
        damping_ratio: zeta,
        amplitudes: phi_outputs.iter().map(|&o| free * (2.0 * o)).collect(),
    }
}

/// `c e^{p t_w}` of a mode of unit participation: `c = p D(p)/(p − p̄)`, `D(p)` the
/// Laplace transform of the torque's derivative up to the window's start (the torque
/// linear between samples, constant after).
fn free_amplitude(pole: c64, forcing: Forcing<'_>) -> c64 {
    let dt = forcing.dt_s;
    let end = ((forcing.window_start_s / dt).floor() as usize + 1).min(forcing.torque.len());
    // ∫ over one step of e^{−pτ}: e^{−p t_{k−1}} (1 − e^{−p dt})/p.
    let step_integral = (c64::new(1.0, 0.0) - (-pole * dt).exp()) / pole;
    let mut transform = c64::new(0.0, 0.0);
    for k in 1..end {
        let slope = (forcing.torque[k] - forcing.torque[k - 1]) / dt;
        if slope != 0.0 {
            transform += (-pole * ((k - 1) as f64 * dt)).exp() * step_integral * slope;
        }
    }
    pole * transform / (pole - pole.conj()) * (pole * forcing.window_start_s).exp()
}

/// The amplitude at output `a` that `identification` would report at the threshold:
/// `min_significance · σ_a · √(2/N_eff)`, `N_eff = Σ e^{−2ατ_k}` over the decimated
/// samples, σ_a the output's residual RMS.
fn detectable_amplitude(
    identification: &Identification,
    output: usize,
    decay_per_s: f64,
    min_significance: f64,
) -> f64 {
    let step = identification.dt_s * identification.decimation as f64;
    let samples = (identification.samples / identification.decimation.max(1)).max(1) as f64;
    let ratio = (-2.0 * decay_per_s * step).exp();
    let effective = if ratio < 1.0 {
        (1.0 - ratio.powf(samples)) / (1.0 - ratio)
    } else {
        samples
    };
    let sigma = identification
        .residual_rms
        .get(output)
        .copied()
        .unwrap_or(f64::NAN);
    min_significance * sigma * (2.0 / effective).sqrt()
}

/// An identified mode and the model mode it is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModePair {
    /// Index into the identification's modes.
    pub identified: usize,
    /// Index into the predicted modes.
    pub model: usize,
    /// `100 (f_id − f_model)/f_model`.
    pub delta_frequency_pct: f64,
    /// `ζ_id − ζ_model`.
    pub delta_damping: f64,
    /// Identified over predicted amplitude at each output.
    pub amplitude_ratio: Vec<f64>,
    /// Other model modes (indices into the predicted modes), neighbours of this one,
    /// that the record does not show apart from it (see the module docs).
    pub unresolved: Vec<usize>,
}

/// Why a model mode has no identified partner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Absence {
    /// The model predicts it below what the record can show.
    Invisible,
    /// Merged with a paired mode the record cannot separate it from.
    Unresolved,
    /// Visible by the model's prediction, not in the record.
    Missing,
}

/// Identified modes paired with a model's modes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Pairing {
    pub pairs: Vec<ModePair>,
    /// Identified modes the model has no mode for (indices).
    pub unpaired_identified: Vec<usize>,
    /// Model modes the record does not show (indices into the predicted modes).
    pub unpaired_model: Vec<(usize, Absence)>,
}

const FREQUENCY_SCALE: f64 = 0.02;
const MAX_FREQUENCY_APART: f64 = 0.10;
const AMPLITUDE_FACTOR: f64 = 3.0;
const AMPLITUDE_COST_CAP: f64 = 9.0;
const INVISIBLE_PENALTY: f64 = 9.0;
const UNPAIRED_COST: f64 = 25.0;

/// Pairs `identified` with `predicted` (see the module docs).
pub fn pair(identified: &Identification, predicted: &[PredictedMode]) -> Pairing {
    let modes = &identified.modes;
    let columns = predicted.len() + modes.len();
    let cost: Vec<Vec<f64>> = modes
        .iter()
        .map(|m| {
            (0..columns)
                .map(|c| match predicted.get(c) {
                    Some(p) => pair_cost(m, p),
                    None => UNPAIRED_COST,
                })
                .collect()
        })
        .collect();
    let assignment = hungarian(&cost);
    let mut pairs = Vec::new();
    let mut unpaired_identified = Vec::new();
    for (i, &c) in assignment.iter().enumerate() {
        if c < predicted.len() && cost[i][c].is_finite() {
            let (m, p) = (&modes[i], &predicted[c]);
            pairs.push(ModePair {
                identified: i,
                model: c,
                delta_frequency_pct: 100.0 * (m.frequency_hz / p.frequency_hz - 1.0),
                delta_damping: m.damping_ratio - p.damping_ratio,
                amplitude_ratio: m
                    .amplitudes
                    .iter()
                    .zip(&p.amplitudes)
                    .map(|(a, b)| a.amplitude / b)
                    .collect(),
                unresolved: Vec::new(),
            });
        } else {
            unpaired_identified.push(i);
        }
    }
    let mut unpaired_model = Vec::new();
    for (r, p) in predicted.iter().enumerate() {
        if pairs.iter().any(|pair| pair.model == r) {
            continue;
        }
        if !p.visible() {
            unpaired_model.push((r, Absence::Invisible));
            continue;
        }
        let window_s = identified.duration_s().max(f64::MIN_POSITIVE);
        let merged = pairs.iter_mut().find(|pair| {
            let q = &predicted[pair.model];
            let zeta = q.damping_ratio.max(modes[pair.identified].damping_ratio);
            identify::neighbours(
                (q.frequency_hz, zeta),
                (p.frequency_hz, p.damping_ratio),
                window_s,
            )
        });
        match merged {
            Some(pair) => {
                pair.unresolved.push(r);
                unpaired_model.push((r, Absence::Unresolved));
            }
            None => unpaired_model.push((r, Absence::Missing)),
        }
    }
    pairs.sort_by_key(|p| p.identified);
    Pairing {
        pairs,
        unpaired_identified,
        unpaired_model,
    }
}

fn pair_cost(mode: &IdentifiedMode, model: &PredictedMode) -> f64 {
    let ratio = mode.frequency_hz / model.frequency_hz;
    if !(ratio.is_finite() && (ratio - 1.0).abs() <= MAX_FREQUENCY_APART) {
        return f64::INFINITY;
    }
    let frequency = (ratio.ln() / FREQUENCY_SCALE).powi(2);
    let outputs = mode.amplitudes.len().max(1) as f64;
    let amplitude: f64 = mode
        .amplitudes
        .iter()
        .zip(&model.amplitudes)
        .map(|(a, b)| {
            let log_ratio = (a.amplitude / b).ln() / AMPLITUDE_FACTOR.ln();
            if log_ratio.is_finite() {
                log_ratio.powi(2).min(AMPLITUDE_COST_CAP)
            } else {
                AMPLITUDE_COST_CAP
            }
        })
        .sum::<f64>()
        / outputs;
    let penalty = if model.visible() {
        0.0
    } else {
        INVISIBLE_PENALTY
    };
    frequency + amplitude + penalty
}

/// The assignment of rows to distinct columns (rows ≤ columns) of least total cost
/// (Kuhn–Munkres with potentials, `O(n² m)`); infinite costs are never chosen while a
/// finite choice remains.
fn hungarian(cost: &[Vec<f64>]) -> Vec<usize> {
    let n = cost.len();
    if n == 0 {
        return Vec::new();
    }
    let m = cost[0].len();
    // Large but finite stands in for infinity, so potentials stay finite.
    let big = 1e12;
    let c = |i: usize, j: usize| {
        let v = cost[i][j];
        if v.is_finite() {
            v
        } else {
            big
        }
    };
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; m + 1]);
    let (mut p, mut way) = (vec![0usize; m + 1], vec![0usize; m + 1]);
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if used[j] {
                    continue;
                }
                let current = c(i0 - 1, j - 1) - u[i0] - v[j];
                if current < minv[j] {
                    minv[j] = current;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut assignment = vec![0; n];
    for j in 1..=m {
        if p[j] != 0 {
            assignment[p[j] - 1] = j - 1;
        }
    }
    assignment
}

/// Where the record and the model disagree beyond the identification's uncertainty.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Disagreement {
    /// The model's elastic mode number, where there is one.
    pub elastic_index: Option<usize>,
    pub model_frequency_hz: Option<f64>,
    pub identified_frequency_hz: Option<f64>,
    /// The difference over its standard deviation (frequency or damping).
    pub sigmas: f64,
    pub message: String,
}

/// How far the record may differ from the model before it is reported.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CheckThresholds {
    /// Standard deviations of the identified value.
    pub sigmas: f64,
    /// A frequency difference below this fraction is never reported (what the
    /// model's own arithmetic carries).
    pub frequency_floor: f64,
    /// A damping difference below this fraction of the model's damping ratio is never
    /// reported.
    pub damping_floor: f64,
    /// A missing model mode is reported when the record would show it this many times
    /// above the identification's threshold beside the model's other modes
    /// ([`PredictedMode::separate_visibility`]).
    pub missing_visibility: f64,
}

impl Default for CheckThresholds {
    fn default() -> Self {
        CheckThresholds {
            sigmas: 4.0,
            frequency_floor: 5e-4,
            damping_floor: 0.05,
            missing_visibility: 3.0,
        }
    }
}

/// The disagreements of a pairing, with numbers.
pub fn disagreements(
    identified: &Identification,
    predicted: &[PredictedMode],
    pairing: &Pairing,
    thresholds: &CheckThresholds,
) -> Vec<Disagreement> {
    let mut found = Vec::new();
    for pair in &pairing.pairs {
        let m = &identified.modes[pair.identified];
        let p = &predicted[pair.model];
        // The span of the model modes this identified mode stands for.
        let span = std::iter::once(pair.model)
            .chain(pair.unresolved.iter().copied())
            .map(|r| predicted[r].frequency_hz);
        let (low, high) = span.fold((f64::INFINITY, 0.0f64), |(l, h), f| (l.min(f), h.max(f)));
        let outside = if m.frequency_hz < low {
            m.frequency_hz - low
        } else if m.frequency_hz > high {
            m.frequency_hz - high
        } else {
            0.0
        };
        // A single pole fitted to modes the record does not separate may sit outside
        // their span by a fraction of their bandwidth: that much is no disagreement.
        let outside = if pair.unresolved.is_empty() {
            outside
        } else {
            outside.signum() * (outside.abs() - p.damping_ratio * p.frequency_hz).max(0.0)
        };
        let z = outside / m.frequency_std_hz.max(f64::MIN_POSITIVE);
        let merged = if pair.unresolved.is_empty() {
            String::new()
        } else {
            format!(
                " (unresolved from {} model modes up to {high:.2} Hz)",
                pair.unresolved.len()
            )
        };
        if z.abs() > thresholds.sigmas
            && outside.abs() > thresholds.frequency_floor * p.frequency_hz
        {
            found.push(Disagreement {
                elastic_index: Some(p.elastic_index),
                model_frequency_hz: Some(p.frequency_hz),
                identified_frequency_hz: Some(m.frequency_hz),
                sigmas: z,
                message: format!(
                    "mode {} of the model at {:.2} Hz{merged}: the record shows {:.2} ± {:.2} Hz ({:+.2} %, {:.1} σ)",
                    p.elastic_index,
                    p.frequency_hz,
                    m.frequency_hz,
                    m.frequency_std_hz,
                    pair.delta_frequency_pct,
                    z.abs()
                ),
            });
        }
        let dz = pair.delta_damping / m.damping_ratio_std.max(f64::MIN_POSITIVE);
        if pair.unresolved.is_empty()
            && dz.abs() > thresholds.sigmas
            && pair.delta_damping.abs() > thresholds.damping_floor * p.damping_ratio
        {
            found.push(Disagreement {
                elastic_index: Some(p.elastic_index),
                model_frequency_hz: Some(p.frequency_hz),
                identified_frequency_hz: Some(m.frequency_hz),
                sigmas: dz,
                message: format!(
                    "mode {} at {:.2} Hz: the record's damping ratio is {:.4} ± {:.4}, the model's {:.4} ({:.1} σ)",
                    p.elastic_index,
                    m.frequency_hz,
                    m.damping_ratio,
                    m.damping_ratio_std,
                    p.damping_ratio,
                    dz.abs()
                ),
            });
        }
    }
    for &(r, absence) in &pairing.unpaired_model {
        let p = &predicted[r];
        if absence == Absence::Missing && p.separate_visibility >= thresholds.missing_visibility {
            found.push(Disagreement {
                elastic_index: Some(p.elastic_index),
                model_frequency_hz: Some(p.frequency_hz),
                identified_frequency_hz: None,
                sigmas: p.separate_visibility * 5.0,
                message: format!(
                    "mode {} of the model at {:.2} Hz should show with amplitude {:.3e} ({:.0}× what the record could detect beside the model's other modes) but the record has no mode within 10 %",
                    p.elastic_index,
                    p.frequency_hz,
                    p.amplitudes.iter().copied().fold(0.0, f64::max),
                    p.separate_visibility
                ),
            });
        }
    }
    for &i in &pairing.unpaired_identified {
        let m = &identified.modes[i];
        found.push(Disagreement {
            elastic_index: None,
            model_frequency_hz: None,
            identified_frequency_hz: Some(m.frequency_hz),
            sigmas: m.significance,
            message: format!(
                "the record shows a mode at {:.2} ± {:.2} Hz (ζ = {:.4}, {:.0} σ above the noise) that the model does not have",
                m.frequency_hz, m.frequency_std_hz, m.damping_ratio, m.significance
            ),
        });
    }
    found
}

/// A model mode (or an identified mode no model mode accounts for) over several
/// records: each record's estimate and their pooled value.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PooledMode {
    /// The model's elastic mode number, `None` for identified modes the model lacks.
    pub elastic_index: Option<usize>,
    pub model_frequency_hz: Option<f64>,
    pub model_damping_ratio: Option<f64>,
    /// Indices of the records that show the mode, and each one's mode index.
    pub records: Vec<(usize, usize)>,
    pub frequency: PooledEstimate,
    pub damping: PooledEstimate,
}

/// The records' modes that pool into one: the model mode they pair with (if any) and
/// `(record, mode)` indices.
struct Group {
    elastic_index: Option<usize>,
    model: Option<(f64, f64)>,
    members: Vec<(usize, usize)>,
}

/// Pools the identifications of several records of one vehicle, each paired with the
/// same model: by model mode, then the unpaired identified modes by frequency (within
/// 2 %). Modes are sorted by frequency.
pub fn pool(records: &[(&Identification, &[PredictedMode], &Pairing)]) -> Vec<PooledMode> {
    let mut groups: Vec<Group> = Vec::new();
    for (k, (_, predicted, pairing)) in records.iter().enumerate() {
        for pair in &pairing.pairs {
            let p = &predicted[pair.model];
            match groups
                .iter_mut()
                .find(|g| g.elastic_index == Some(p.elastic_index))
            {
                Some(g) => g.members.push((k, pair.identified)),
                None => groups.push(Group {
                    elastic_index: Some(p.elastic_index),
                    model: Some((p.frequency_hz, p.damping_ratio)),
                    members: vec![(k, pair.identified)],
                }),
            }
        }
    }
    for (k, (identification, _, pairing)) in records.iter().enumerate() {
        for &i in &pairing.unpaired_identified {
            let f = identification.modes[i].frequency_hz;
            let home = groups.iter_mut().find(|g| {
                g.elastic_index.is_none()
                    && g.members.iter().all(|&(r, m)| {
                        r != k && (records[r].0.modes[m].frequency_hz / f - 1.0).abs() < 0.02
                    })
            });
            match home {
                Some(g) => g.members.push((k, i)),
                None => groups.push(Group {
                    elastic_index: None,
                    model: None,
                    members: vec![(k, i)],
                }),
            }
        }
    }
    let mut pooled: Vec<PooledMode> = groups
        .into_iter()
        .map(|group| {
            let modes: Vec<&IdentifiedMode> = group
                .members
                .iter()
                .map(|&(r, m)| &records[r].0.modes[m])
                .collect();
            let frequency: Vec<(f64, f64)> = modes
                .iter()
                .map(|m| (m.frequency_hz, m.frequency_std_hz))
                .collect();
            let damping: Vec<(f64, f64)> = modes
                .iter()
                .map(|m| (m.damping_ratio, m.damping_ratio_std))
                .collect();
            PooledMode {
                elastic_index: group.elastic_index,
                model_frequency_hz: group.model.map(|m| m.0),
                model_damping_ratio: group.model.map(|m| m.1),
                records: group.members,
                frequency: PooledEstimate::of(&frequency),
                damping: PooledEstimate::of(&damping),
            }
        })
        .collect();
    pooled.sort_by(|a, b| a.frequency.value.total_cmp(&b.frequency.value));
    pooled
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hungarian_finds_the_cheapest_assignment() {
        let cost = vec![
            vec![4.0, 1.0, 3.0, 9.0],
            vec![2.0, 0.0, 5.0, 9.0],
            vec![3.0, 2.0, 2.0, 9.0],
        ];
        // Exhaustively: rows → (1, 0, 2) costs 1 + 2 + 2 = 5.
        assert_eq!(hungarian(&cost), vec![1, 0, 2]);
        let with_infinity = vec![vec![f64::INFINITY, 1.0], vec![f64::INFINITY, 2.0]];
        let a = hungarian(&with_infinity);
        assert_ne!(a[0], a[1]);
    }

    #[test]
    fn a_step_leaves_the_modal_acceleration_amplitude_of_its_size() {
        // A unit step: q̈ = φ_i T e^{−ζωt}(cos ω_d t − ζ/√(1−ζ²) sin ω_d t), amplitude
        // |T| / √(1−ζ²) at t = 0⁺ and e^{−ζω t_w} of that at the window's start.
        let zeta: f64 = 0.02;
        let omega = 2.0 * std::f64::consts::PI * 10.0;
        let pole = c64::new(-zeta * omega, omega * (1.0 - zeta * zeta).sqrt());
        let dt = 1e-4;
        let torque: Vec<f64> = (0..2000)
            .map(|k| if k >= 100 { -5.0 } else { 0.0 })
            .collect();
        let forcing = Forcing {
            torque: &torque,
            dt_s: dt,
            window_start_s: 0.15,
        };
        let amplitude = 2.0 * free_amplitude(pole, forcing).norm();
        // The step rises over one sample (linear between samples) at t = 0.0099–0.01 s.
        let elapsed = 0.15 - 0.00995;
        let expected = 5.0 / (1.0 - zeta * zeta).sqrt() * (-zeta * omega * elapsed).exp();
        assert!(
            (amplitude / expected - 1.0).abs() < 1e-3,
            "{amplitude} vs {expected}"
        );
    }
}
