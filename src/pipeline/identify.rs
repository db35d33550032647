//! Flight records against the model: the modes each record's free response shows
//! ([`crate::signal::identify`]), paired with the model's ([`crate::modal::pairing`]),
//! and the model check the chain runs on every record.
//!
//! **Outputs.** By default the identification sees the angular acceleration of each
//! instrumented joint, converted from its sensors as for the deconvolution: the
//! weighted channel sum cancels the lateral motion the channels carry (otherwise a
//! 9 Hz "mode" on the Ranger channels), averages the channels' noise, and is the
//! quantity whose amplitudes the model predicts. [`IdentifyOutputs::PerChannel`] sees
//! each sensor alone (through its own gain, in the joint's unit), which shows what a
//! single channel carries besides torsion.
//!
//! **Window.** The free response starts when the forcing is over. The torque is
//! recovered first (the nominal deconvolution); after its onset, the RMS of its
//! departure from its final level over 10 ms blocks falls from the forcing's level to
//! the noise's: the window starts after the last block above
//! `max(3σ, 5 % of the largest block)` (σ the recovered torque's 1σ band) and runs to the
//! record's end. A window can also be given.
//!
//! **The check.** Each record's identified modes are compared with the model's
//! ([`crate::modal::pairing::disagreements`]: frequency and damping beyond 4σ of the
//! identification, visible model modes missing, identified modes the model lacks),
//! and the recovered torque after the forcing (from one settling block into the
//! window), which is constant if the model explains the record, is compared with its
//! 1σ band: a model whose frequencies are not the
//! vehicle's leaves lines there at the vehicle's frequencies, while the re-predicted
//! acceleration matches the record whatever the model (the deconvolution fits it).

use super::chain::{ModelCheck, ModelCheckError};
use super::{torque_keys, PipelineError, Recoverer, Recovery, RecoveryOptions};
use crate::flight::{convert, FlightRecord};
use crate::modal::pairing::{
    self, Absence, CheckThresholds, Disagreement, Forcing, Pairing, PooledMode, PredictedMode,
};
use crate::modal::{self, Modes};
use crate::model::Model;
use crate::signal::identify::{self, Identification, IdentifyOptions};
use crate::signal::{RealFft, SignalError};
use crate::units::System;

/// The free-response window of a record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Window {
    /// From the settling of the recovered torque to the record's end.
    Detected,
    /// Seconds from the record's first sample.
    Given { start_s: f64, end_s: f64 },
}

/// What the identification sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdentifyOutputs {
    /// Each instrumented joint's angular acceleration (its sensors combined).
    Joints,
    /// Each sensor alone, through its own gain.
    PerChannel,
}

/// How records are identified and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentificationOptions {
    pub window: Window,
    pub outputs: IdentifyOutputs,
    pub identify: IdentifyOptions,
    pub thresholds: CheckThresholds,
    /// The recovered torque after the forcing may fluctuate this many times its 1σ band
    /// before the check says the model does not explain the record.
    pub torque_ratio_limit: f64,
}

impl Default for IdentificationOptions {
    fn default() -> Self {
        IdentificationOptions {
            window: Window::Detected,
            outputs: IdentifyOutputs::Joints,
            identify: IdentifyOptions {
                band_hz: (0.0, 200.0),
                ..IdentifyOptions::default()
            },
            thresholds: CheckThresholds::default(),
            torque_ratio_limit: 2.0,
        }
    }
}

/// How the window was found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum WindowSource {
    Given,
    /// From the onset and the settling of the recovered torque (s from the record's
    /// start).
    Detected {
        onset_s: f64,
        settled_s: f64,
    },
}

/// The recovered torque over the free-response window, less its first settling block
/// (where the forcing may end), in the spec's torque unit (`units`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(from = "AfterForcingJson", into = "AfterForcingJson")]
pub struct TorqueAfterForcing {
    pub units: System,
    /// RMS of the torque's departure from its mean over the window.
    pub rms: f64,
    /// The recovered torque's 1σ band.
    pub std: f64,
    /// `rms / std`: about 1 when the model explains the free response.
    pub ratio: f64,
    /// The strongest lines of its spectrum, Hz (strongest first).
    pub lines_hz: Vec<f64>,
}

/// [`TorqueAfterForcing`] as written: `rms_in_lb`, `std_in_lb` (`_n_m` for an SI
/// spec), `ratio`, `lines_hz`.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct AfterForcingJson {
    #[serde(flatten)]
    torque: AfterForcingTorque,
    ratio: f64,
    lines_hz: Vec<f64>,
}

#[derive(Clone, Copy)]
struct AfterForcingTorque {
    units: System,
    rms: f64,
    std: f64,
}

const AFTER_FORCING_STEMS: [&str; 2] = ["rms", "std"];

impl serde::Serialize for AfterForcingTorque {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let [rms, std] = AFTER_FORCING_STEMS;
        torque_keys::serialize(
            serializer,
            self.units,
            &[(rms, &self.rms), (std, &self.std)],
        )
    }
}

impl<'de> serde::Deserialize<'de> for AfterForcingTorque {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (units, [rms, std]) =
            torque_keys::deserialize::<_, f64, 2>(deserializer, AFTER_FORCING_STEMS)?;
        let required = |value: Option<f64>, stem: &str| {
            value.ok_or_else(|| {
                <D::Error as serde::de::Error>::custom(format!("no `{stem}_in_lb` or `{stem}_n_m`"))
            })
        };
        Ok(AfterForcingTorque {
            units,
            rms: required(rms, "rms")?,
            std: required(std, "std")?,
        })
    }
}

impl From<AfterForcingJson> for TorqueAfterForcing {
    fn from(json: AfterForcingJson) -> Self {
        let AfterForcingTorque { units, rms, std } = json.torque;
        TorqueAfterForcing {
            units,
            rms,
            std,
            ratio: json.ratio,
            lines_hz: json.lines_hz,
        }
    }
}

impl From<TorqueAfterForcing> for AfterForcingJson {
    fn from(t: TorqueAfterForcing) -> Self {
        AfterForcingJson {
            torque: AfterForcingTorque {
                units: t.units,
                rms: t.rms,
                std: t.std,
            },
            ratio: t.ratio,
            lines_hz: t.lines_hz,
        }
    }
}

/// One record's identification, paired with the model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlightIdentification {
    pub record: String,
    /// The outputs, as named in the deconvolution (`theta43_ddot`, or channels).
    pub outputs: Vec<String>,
    /// The window, s from the record's first sample.
    pub window_s: (f64, f64),
    pub window: WindowSource,
    pub identification: Identification,
    /// The model's modes inside the band, with the amplitudes it predicts.
    pub predicted: Vec<PredictedMode>,
    pub pairing: Pairing,
    pub disagreements: Vec<Disagreement>,
    pub torque_after_forcing: TorqueAfterForcing,
    /// The check's findings, with numbers (empty when the record agrees with the
    /// model).
    pub warnings: Vec<String>,
}

/// Checks records against the model they were deconvolved with: identification of
/// the free response, pairing, the torque after the forcing. The modes are computed
/// once.
pub struct ModelChecker {
    model: Model,
    modes: Modes,
    input: usize,
    options: IdentificationOptions,
}

/// Recovers and identifies records of one vehicle (`beco identify`).
pub struct Identifier {
    recoverer: Recoverer,
    checker: ModelChecker,
}

/// Length of the blocks over which the torque's settling is judged, s.
const SETTLE_BLOCK_S: f64 = 0.01;

impl Identifier {
    pub fn new(
        model: &Model,
        recovery: RecoveryOptions,
        options: IdentificationOptions,
    ) -> Result<Identifier, PipelineError> {
        let checker = ModelChecker::new(model, &recovery.input, options)?;
        Ok(Identifier {
            recoverer: Recoverer::new(model, recovery)?,
            checker,
        })
    }

    /// Recovers the torque of `record`, then identifies and checks it.
    pub fn identify(&self, record: &FlightRecord) -> Result<FlightIdentification, PipelineError> {
        Ok(self.recover_and_identify(record)?.1)
    }

    /// As [`Identifier::identify`], with the torque recovered on the way (for
    /// [`Identifier::identify_settled_by`]).
    pub fn recover_and_identify(
        &self,
        record: &FlightRecord,
    ) -> Result<(Recovery, FlightIdentification), PipelineError> {
        let recovery = self.recoverer.recover(record)?;
        let flight = self.checker.check(record, &recovery)?;
        Ok((recovery, flight))
    }

    /// As [`Identifier::identify`], but a detected window starts when the torque that
    /// `settling` recovers (another model's, e.g. an update's) settles. A model that is
    /// not the vehicle leaves its recovered torque ringing after the forcing, so the
    /// window its own torque gives starts late, up to 90 ms on the Ranger's flights,
    /// where the higher modes are strongest: a mode near the noise is then seen only in
    /// the flights whose noise happens to raise it, with their damping too high.
    /// `recovery` is the torque this identifier recovered from `record`
    /// ([`Identifier::recover_and_identify`]), `settling` the other model's.
    pub fn identify_settled_by(
        &self,
        record: &FlightRecord,
        recovery: &Recovery,
        settling: &Recovery,
    ) -> Result<FlightIdentification, PipelineError> {
        self.checker
            .check_settled(record, recovery, Some(settle_time(settling)))
    }

    /// The joint row the torque acts at, and the joint row of each output the
    /// identification sees (in the order of [`FlightIdentification::outputs`]).
    pub fn joints(&self) -> (usize, Vec<usize>) {
        (self.checker.input, self.checker.output_joints())
    }

    /// Reads and identifies each record file, in parallel, in the order given; a
    /// record without a flight name is named by its file stem.
    pub fn identify_files(
        &self,
        paths: &[std::path::PathBuf],
    ) -> Vec<Result<FlightIdentification, PipelineError>> {
        use rayon::prelude::*;
        paths
            .par_iter()
            .map(|path| {
                let record = read_named(path)?;
                self.identify(&record).map_err(|e| in_file(path, e))
            })
            .collect()
    }
}

/// The record file `path`, named by its file stem if it names no flight.
pub fn read_named(path: &std::path::Path) -> Result<FlightRecord, PipelineError> {
    let mut record = crate::flight::read_record(path, &Default::default())?;
    if record.flight.flight.is_none() {
        record.flight.flight = path
            .file_stem()
            .map(|stem| stem.to_string_lossy().into_owned());
    }
    Ok(record)
}

/// `error` of the record file `path`, named by the path.
pub fn in_file(path: &std::path::Path, error: PipelineError) -> PipelineError {
    PipelineError::Record {
        record: path.display().to_string(),
        problem: error.to_string(),
    }
}

impl ModelChecker {
    /// A checker of `model` for torques at `input` (a point name or joint id).
    pub fn new(
        model: &Model,
        input: &str,
        options: IdentificationOptions,
    ) -> Result<ModelChecker, PipelineError> {
        Ok(ModelChecker {
            input: model.resolve_point(input)?,
            model: model.clone(),
            modes: modal::solve(model)?,
            options,
        })
    }

    pub fn options(&self) -> &IdentificationOptions {
        &self.options
    }

    /// The chain's check of a recovered record: its summary, or why the check could
    /// not be made (a warning, never a failure of the record: a record too short for
    /// identification still gives its torque).
    pub fn check_summary(&self, record: &FlightRecord, recovery: &Recovery) -> ModelCheck {
        self.check(record, recovery)
            .map(|f| f.summary())
            .map_err(ModelCheckError::new)
    }

    /// Identifies and checks `record`, whose torque `recovery` is (by this model).
    pub fn check(
        &self,
        record: &FlightRecord,
        recovery: &Recovery,
    ) -> Result<FlightIdentification, PipelineError> {
        self.check_settled(record, recovery, None)
    }

    /// As [`ModelChecker::check`], a detected window starting at `settled_s` when given
    /// (s from the record's start) rather than when `recovery`'s torque settles.
    fn check_settled(
        &self,
        record: &FlightRecord,
        recovery: &Recovery,
        settled_s: Option<f64>,
    ) -> Result<FlightIdentification, PipelineError> {
        let name = record_name(record);
        let OutputSeries {
            names,
            joints,
            series,
        } = self.output_series(record, recovery)?;
        let n = recovery.times_ns.len();
        let (window_s, window) = self.window(recovery, &name, settled_s)?;
        let first = ((window_s.0 / recovery.dt_s).ceil().max(0.0) as usize).min(n);
        let last = (((window_s.1 / recovery.dt_s).floor() as usize) + 1).min(n);
        // A detected window too short to identify is a recovered torque that settles
        // late, which is what a model that does not explain the free response recovers.
        let settling = match window {
            WindowSource::Detected { onset_s, settled_s } => format!(
                " (the recovered torque settles only at {settled_s:.3} s, {:.3} s after the onset and {:.3} s before the record's end: the model may not explain the record's free response)",
                settled_s - onset_s,
                window_s.1 - settled_s
            ),
            WindowSource::Given => String::new(),
        };
        if last <= first + 16 {
            return Err(PipelineError::Record {
                record: name,
                problem: format!(
                    "the free-response window {:.4}–{:.4} s holds {} samples; too few to identify modes{settling}",
                    window_s.0,
                    window_s.1,
                    last.saturating_sub(first)
                ),
            });
        }
        let views: Vec<&[f64]> = series.iter().map(|s| &s[first..last]).collect();
        let identification = identify::identify(&views, recovery.dt_s, &self.options.identify)
            .map_err(|e| PipelineError::Record {
                record: name.clone(),
                problem: match e {
                    SignalError::Lengths(_) => format!("identification: {e}{settling}"),
                    _ => format!("identification: {e}"),
                },
            })?;
        let window_start_s = first as f64 * recovery.dt_s;
        let predicted = pairing::predicted_modes(
            &self.model,
            &self.modes,
            self.input,
            &joints,
            Forcing {
                torque: &recovery.torque,
                dt_s: recovery.dt_s,
                window_start_s,
            },
            &identification,
            self.options.identify.min_significance,
        )
        .into_iter()
        .filter(|p| p.frequency_hz >= identification.band_hz.0)
        .collect::<Vec<_>>();
        let pairing = pairing::pair(&identification, &predicted);
        let disagreements = pairing::disagreements(
            &identification,
            &predicted,
            &pairing,
            &self.options.thresholds,
        );
        // The check starts one settling block into the window: the forcing's end can lie
        // in the first block below the settling threshold (a ramp's last 5 ms still
        // depart by ~4 % of the step), which the identification tolerates but a torque
        // held to its noise band does not.
        let checked_from = (first + settle_block(recovery)).min(last - 16);
        let torque_after_forcing = torque_after_forcing(recovery, checked_from, last);
        let mut warnings: Vec<String> = disagreements
            .iter()
            .map(|d| format!("model against record: {}", d.message))
            .collect();
        if torque_after_forcing.ratio > self.options.torque_ratio_limit {
            let lines: Vec<String> = torque_after_forcing
                .lines_hz
                .iter()
                .map(|f| format!("{f:.1}"))
                .collect();
            warnings.push(format!(
                "model against record: after the forcing ({:.3}–{:.3} s) the recovered torque fluctuates {:.1}× its 1σ band ({:.0} against {:.0} {}), with lines at {} Hz: the model does not explain the record's free response",
                checked_from as f64 * recovery.dt_s,
                window_s.1,
                torque_after_forcing.ratio,
                torque_after_forcing.rms,
                torque_after_forcing.std,
                recovery.units.torque_display(),
                lines.join(", ")
            ));
        }
        Ok(FlightIdentification {
            record: name,
            outputs: names,
            window_s: (window_s.0, (last - 1) as f64 * recovery.dt_s),
            window,
            identification,
            predicted,
            pairing,
            disagreements,
            torque_after_forcing,
            warnings,
        })
    }

    /// The outputs' names, model joint indices and samples.
    fn output_series(
        &self,
        record: &FlightRecord,
        recovery: &Recovery,
    ) -> Result<OutputSeries, PipelineError> {
        let mut names = Vec::new();
        let mut joints = Vec::new();
        let mut series = Vec::new();
        for id in convert::sensor_joints(&self.model) {
            let index = self
                .model
                .joint_index(id)
                .expect("sensor joints are validated");
            let parts: Vec<(String, convert::JointSeries)> = match self.options.outputs {
                IdentifyOutputs::Joints => {
                    let s = convert::joint_acceleration(record, &self.model, id)?;
                    vec![(s.name.clone(), s)]
                }
                IdentifyOutputs::PerChannel => self
                    .model
                    .sensors()
                    .iter()
                    .filter(|s| s.joint() == Some(id))
                    .map(|sensor| {
                        Ok((
                            sensor.name.clone(),
                            convert::joint_acceleration_from(record, &self.model, id, &[sensor])?,
                        ))
                    })
                    .collect::<Result<_, PipelineError>>()?,
            };
            for (name, s) in parts {
                if s.times_ns != recovery.times_ns {
                    return Err(PipelineError::Record {
                        record: record_name(record),
                        problem: format!(
                            "{name} is not sampled at the times of the deconvolved series; identification needs common time stamps"
                        ),
                    });
                }
                names.push(name);
                joints.push(index);
                series.push(s.accel_rad_s2);
            }
        }
        Ok(OutputSeries {
            names,
            joints,
            series,
        })
    }

    /// The joint row of each output, as [`ModelChecker::output_series`] orders them.
    fn output_joints(&self) -> Vec<usize> {
        convert::sensor_joints(&self.model)
            .into_iter()
            .flat_map(|id| {
                let index = self
                    .model
                    .joint_index(id)
                    .expect("sensor joints are validated");
                let count = match self.options.outputs {
                    IdentifyOutputs::Joints => 1,
                    IdentifyOutputs::PerChannel => self
                        .model
                        .sensors()
                        .iter()
                        .filter(|s| s.joint() == Some(id))
                        .count(),
                };
                std::iter::repeat_n(index, count)
            })
            .collect()
    }

    /// The window, s from the record's start, and where it came from.
    fn window(
        &self,
        recovery: &Recovery,
        name: &str,
        settled_s: Option<f64>,
    ) -> Result<((f64, f64), WindowSource), PipelineError> {
        let end = recovery.time_s(recovery.times_ns.len() - 1);
        match self.options.window {
            Window::Given { start_s, end_s } => {
                if !(start_s >= 0.0 && end_s > start_s && start_s < end) {
                    return Err(PipelineError::Record {
                        record: name.to_string(),
                        problem: format!(
                            "the window {start_s}–{end_s} s is not inside the record (0–{end:.4} s)"
                        ),
                    });
                }
                Ok(((start_s, end_s.min(end)), WindowSource::Given))
            }
            Window::Detected => {
                let settled_s = settled_s.unwrap_or_else(|| settle_time(recovery));
                Ok((
                    (settled_s, end),
                    WindowSource::Detected {
                        onset_s: recovery.onset_s(),
                        settled_s,
                    },
                ))
            }
        }
    }
}

/// What the identification sees: each output's name, model joint index and samples.
struct OutputSeries {
    names: Vec<String>,
    joints: Vec<usize>,
    series: Vec<Vec<f64>>,
}

fn record_name(record: &FlightRecord) -> String {
    record
        .flight
        .flight
        .clone()
        .unwrap_or_else(|| "the record".into())
}

/// The samples of a settling block ([`SETTLE_BLOCK_S`]) of the recovered torque.
fn settle_block(recovery: &Recovery) -> usize {
    ((SETTLE_BLOCK_S / recovery.dt_s).round() as usize).max(4)
}

/// When the recovered torque has settled: the end of the last 10 ms block after the
/// onset whose RMS departure from the final level (the median of the last third)
/// exceeds `max(3σ, 5 % of the largest block's)`, s from the record's start.
pub fn settle_time(recovery: &Recovery) -> f64 {
    let torque = &recovery.torque;
    let n = torque.len();
    let onset = ((recovery.onset_s() / recovery.dt_s).round().max(0.0) as usize).min(n - 1);
    let block = settle_block(recovery);
    let after = &torque[onset..];
    let mut tail = after[after.len() * 2 / 3..].to_vec();
    tail.sort_by(f64::total_cmp);
    let level = tail.get(tail.len() / 2).copied().unwrap_or(0.0);
    let rms: Vec<f64> = after
        .chunks(block)
        .map(|c| (c.iter().map(|v| (v - level).powi(2)).sum::<f64>() / c.len() as f64).sqrt())
        .collect();
    let largest = rms.iter().copied().fold(0.0, f64::max);
    let threshold = (3.0 * recovery.deconvolution.forcing_std).max(0.05 * largest);
    let last_above = rms.iter().rposition(|&r| r > threshold);
    let settled = last_above
        .map_or(onset, |b| onset + (b + 1) * block)
        .min(n - 1);
    settled as f64 * recovery.dt_s
}

/// The recovered torque over samples `first..last`: its RMS departure from its mean
/// against its 1σ band, and the strongest lines of its spectrum.
fn torque_after_forcing(recovery: &Recovery, first: usize, last: usize) -> TorqueAfterForcing {
    let part = &recovery.torque[first..last];
    let n = part.len();
    let mean = part.iter().sum::<f64>() / n as f64;
    let rms = (part.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    let std = recovery.deconvolution.forcing_std;
    // Lines: local maxima of the Hann-windowed periodogram (zero-padded ×4), above
    // ten times its median, strongest first.
    let fft = RealFft::new(crate::signal::fast_len(4 * n));
    let window = crate::signal::tukey(n, 1.0);
    let tapered: Vec<f64> = part
        .iter()
        .zip(&window)
        .map(|(v, w)| (v - mean) * w)
        .collect();
    let power: Vec<f64> = fft.forward(&tapered).iter().map(|c| c.norm_sqr()).collect();
    let frequencies = fft.frequencies_hz(recovery.dt_s);
    let mut sorted = power.clone();
    sorted.sort_by(f64::total_cmp);
    let floor = 10.0 * sorted[sorted.len() / 2];
    let mut peaks: Vec<(f64, f64)> = (1..power.len() - 1)
        .filter(|&k| power[k] > power[k - 1] && power[k] >= power[k + 1] && power[k] > floor)
        .map(|k| (power[k], frequencies[k]))
        .collect();
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    TorqueAfterForcing {
        units: recovery.units,
        rms,
        std,
        ratio: if std > 0.0 { rms / std } else { f64::INFINITY },
        lines_hz: peaks.iter().take(4).map(|p| p.1).collect(),
    }
}

/// The modes of several records of one vehicle pooled (see
/// [`crate::modal::pairing::pool`]).
pub fn pool(flights: &[FlightIdentification]) -> Vec<PooledMode> {
    let records: Vec<(&Identification, &[PredictedMode], &Pairing)> = flights
        .iter()
        .map(|f| (&f.identification, f.predicted.as_slice(), &f.pairing))
        .collect();
    pairing::pool(&records)
}

/// What a row of the model-against-record table says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ComparisonStatus {
    /// An identified mode and the model mode it is.
    Paired,
    /// An identified mode the model has no mode for.
    NotInModel,
    /// A model mode the model predicts below what the record can show.
    Invisible,
    /// A model mode the record does not separate from a paired neighbour.
    Unresolved,
    /// A model mode that should show and does not.
    Missing,
}

/// One row of the model-against-record table: an identified mode, a model mode, or
/// both.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModeComparison {
    pub status: ComparisonStatus,
    pub elastic_index: Option<usize>,
    pub model_frequency_hz: Option<f64>,
    pub model_damping_ratio: Option<f64>,
    /// The model's predicted amplitude at the first output, window start.
    pub model_amplitude: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub frequency_std_hz: Option<f64>,
    pub damping_ratio: Option<f64>,
    pub damping_ratio_std: Option<f64>,
    /// Identified amplitude at the first output, window start.
    pub amplitude: Option<f64>,
    pub amplitude_std: Option<f64>,
    pub significance: Option<f64>,
    pub delta_frequency_pct: Option<f64>,
    pub delta_damping: Option<f64>,
    /// Model modes merged into this identified mode, Hz.
    pub unresolved_hz: Vec<f64>,
}

/// A record's model check without the stabilization diagram: what `summary.json`
/// and `record.json` carry.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModelCheckSummary {
    pub window_s: (f64, f64),
    pub outputs: Vec<String>,
    pub modes: Vec<ModeComparison>,
    pub torque_after_forcing: TorqueAfterForcing,
    pub warnings: Vec<String>,
}

impl FlightIdentification {
    /// The table of identified against model modes: identified modes by frequency
    /// (paired or not), then the model modes the record does not show.
    pub fn comparisons(&self) -> Vec<ModeComparison> {
        let modes = &self.identification.modes;
        let mut rows: Vec<ModeComparison> = modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let pair = self.pairing.pairs.iter().find(|p| p.identified == i);
                let model = pair.map(|p| &self.predicted[p.model]);
                let amplitude = m.amplitudes.first();
                ModeComparison {
                    status: if pair.is_some() {
                        ComparisonStatus::Paired
                    } else {
                        ComparisonStatus::NotInModel
                    },
                    elastic_index: model.map(|p| p.elastic_index),
                    model_frequency_hz: model.map(|p| p.frequency_hz),
                    model_damping_ratio: model.map(|p| p.damping_ratio),
                    model_amplitude: model.and_then(|p| p.amplitudes.first().copied()),
                    frequency_hz: Some(m.frequency_hz),
                    frequency_std_hz: Some(m.frequency_std_hz),
                    damping_ratio: Some(m.damping_ratio),
                    damping_ratio_std: Some(m.damping_ratio_std),
                    amplitude: amplitude.map(|a| a.amplitude),
                    amplitude_std: amplitude.map(|a| a.amplitude_std),
                    significance: Some(m.significance),
                    delta_frequency_pct: pair.map(|p| p.delta_frequency_pct),
                    delta_damping: pair.map(|p| p.delta_damping),
                    unresolved_hz: pair.map_or(Vec::new(), |p| {
                        p.unresolved
                            .iter()
                            .map(|&r| self.predicted[r].frequency_hz)
                            .collect()
                    }),
                }
            })
            .collect();
        for &(r, absence) in &self.pairing.unpaired_model {
            let p = &self.predicted[r];
            rows.push(ModeComparison {
                status: match absence {
                    Absence::Invisible => ComparisonStatus::Invisible,
                    Absence::Unresolved => ComparisonStatus::Unresolved,
                    Absence::Missing => ComparisonStatus::Missing,
                },
                elastic_index: Some(p.elastic_index),
                model_frequency_hz: Some(p.frequency_hz),
                model_damping_ratio: Some(p.damping_ratio),
                model_amplitude: p.amplitudes.first().copied(),
                frequency_hz: None,
                frequency_std_hz: None,
                damping_ratio: None,
                damping_ratio_std: None,
                amplitude: None,
                amplitude_std: None,
                significance: None,
                delta_frequency_pct: None,
                delta_damping: None,
                unresolved_hz: Vec::new(),
            });
        }
        rows
    }

    /// The check without the diagram.
    pub fn summary(&self) -> ModelCheckSummary {
        ModelCheckSummary {
            window_s: self.window_s,
            outputs: self.outputs.clone(),
            modes: self.comparisons(),
            torque_after_forcing: self.torque_after_forcing.clone(),
            warnings: self.warnings.clone(),
        }
    }

    /// Draws the stabilization diagram and the identified against the model's modes
    /// (SVG or PNG by the extension).
    pub fn plot(&self, path: &std::path::Path) -> Result<(), crate::plot::PlotError> {
        crate::plot::plot_identification(
            &self.identification,
            &self.predicted,
            &self.pairing,
            &self.record,
            path,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn after_forcing(units: System) -> TorqueAfterForcing {
        TorqueAfterForcing {
            units,
            rms: 120.5,
            std: 60.25,
            ratio: 2.0,
            lines_hz: vec![21.5, 44.0],
        }
    }

    #[test]
    fn the_torque_after_the_forcing_is_written_under_its_units_names_and_read_back() {
        for (units, u) in [(System::InchPound, "in_lb"), (System::Si, "n_m")] {
            let t = after_forcing(units);
            let text = serde_json::to_string(&t).unwrap();
            assert_eq!(
                text,
                format!(
                    r#"{{"rms_{u}":120.5,"std_{u}":60.25,"ratio":2.0,"lines_hz":[21.5,44.0]}}"#
                )
            );
            assert_eq!(
                serde_json::from_str::<TorqueAfterForcing>(&text).unwrap(),
                t
            );
        }
        // Written before the keys followed the units: read as in·lb-named (a batch
        // relabels its rows with the spec's units).
        let old = r#"{"rms_in_lb":120.5,"std_in_lb":60.25,"ratio":2.0,"lines_hz":[21.5,44.0]}"#;
        assert_eq!(
            serde_json::from_str::<TorqueAfterForcing>(old).unwrap(),
            after_forcing(System::InchPound)
        );
        let torn = r#"{"rms_in_lb":120.5,"ratio":2.0,"lines_hz":[]}"#;
        let error = serde_json::from_str::<TorqueAfterForcing>(torn).unwrap_err();
        assert!(error.to_string().contains("std_in_lb"), "{error}");
    }
}
