//! A flight record to the BECO torque at the gimbal block: the record's channels are
//! converted to the angular acceleration of the instrumented joint, prepared and
//! deconvolved on the model's transfer function.
//!
//! **Preparation.** The onset of the transient is located in the data (the first
//! sustained exceedance of `k·σ`, σ a robust noise estimate of the quiet start) and
//! taken from the record's metadata when it says when BECO was; both are reported, and
//! a disagreement beyond a tolerance is a warning. The bias is the mean of the quiet
//! part before the onset. The BECO forcing is a torque *step*: the record ends at a
//! non-zero rigid-body level plus decaying oscillation, so its end is not tapered to
//! zero. By default it is continued by the model's free response (the final level plus
//! the elastic modes, fitted to the record's last part, decaying at their modal
//! damping), rolled off smoothly inside the padding, which is discarded. The padding
//! is long enough for the slowest mode to decay to 10⁻³. The noise estimate, the
//! discrepancy target and the residual count the recorded samples only.
//!
//! **Several outputs.** The record's sensors can be deconvolved separately (each
//! channel through its own gain) or several instrumented joints at once: the torque is
//! then the noise-weighted least-squares solution over the outputs.

use super::{PipelineError, PlanCache};
use crate::flight::{convert, FlightRecord};
use crate::modal::{self, Modes};
use crate::model::{JointId, Model};
use crate::response::{Frf, Output};
use crate::schema;
use crate::signal::deconvolve::{Deconvolution, DeconvolutionPlan, Lambda};
use crate::signal::fast_len;
use crate::signal::window::{fade_in, fall, tukey};
use std::sync::Arc;

/// What to recover and how.
#[derive(Debug, Clone)]
pub struct RecoveryOptions {
    /// Where the torque acts (a point name or joint id): `gimbal_block` by default.
    pub input: String,
    /// The joint the record's sensors give: `adapter_accelerometers` by default.
    pub output: String,
    pub lambda: Lambda,
    /// Band of the recovered torque, Hz.
    pub band_hz: (f64, f64),
}

impl Default for RecoveryOptions {
    fn default() -> Self {
        RecoveryOptions {
            input: "gimbal_block".into(),
            output: "adapter_accelerometers".into(),
            lambda: Lambda::Gcv,
            band_hz: (0.0, 200.0),
        }
    }
}

/// How the end of the record is continued into the padding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndTreatment {
    /// The model's free response under the final constant torque, fitted to the
    /// record's last part (level plus decaying elastic modes), rolled off inside the
    /// padding. The default.
    FreeDecay,
    /// The mean level of the record's last part, rolled off inside the padding.
    Level,
    /// A 10 % Tukey taper over the whole record and zero padding (what earlier versions
    /// did; it distorts a step at the end).
    Taper,
}

impl EndTreatment {
    pub fn parse(text: &str) -> Option<EndTreatment> {
        match text.trim().to_ascii_lowercase().as_str() {
            "free-decay" | "free_decay" | "free" => Some(EndTreatment::FreeDecay),
            "level" => Some(EndTreatment::Level),
            "taper" => Some(EndTreatment::Taper),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            EndTreatment::FreeDecay => "free-decay",
            EndTreatment::Level => "level",
            EndTreatment::Taper => "taper",
        }
    }
}

/// Preparation of the record before deconvolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preprocessing {
    /// Onset threshold, in robust standard deviations of the quiet start.
    pub onset_k_sigma: f64,
    /// The detected onset and the metadata's event time may differ by this much
    /// before the recovery warns, s.
    pub onset_tolerance_s: f64,
    pub end: EndTreatment,
}

impl Default for Preprocessing {
    fn default() -> Self {
        Preprocessing {
            onset_k_sigma: 6.0,
            onset_tolerance_s: 0.02,
            end: EndTreatment::FreeDecay,
        }
    }
}

/// What the deconvolution is given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outputs {
    /// The outputs that [`RecoveryOptions::output`] names (comma-separated, see
    /// [`Outputs::Named`]): by default the adapter accelerometers' joint.
    Joint,
    /// Each sensor of the (first) output separately, through its own gain: the torque
    /// is their noise-weighted least-squares solution.
    PerChannel,
    /// Several outputs, deconvolved together by noise-weighted least squares; the first
    /// is the one a single-output report shows. Each name is a point name or joint id
    /// (the angular acceleration of the joint, from its accelerometers), a spring `A-B`
    /// (the torque `k·(θA − θB)` it carries, from its strain gauges), a sensor's name
    /// (that channel alone, through its gain), or `all` (every joint with
    /// accelerometers and every spring with strain gauges in the spec).
    Named(Vec<String>),
}

/// How one output of the deconvolution is read from the record.
#[derive(Debug, Clone, PartialEq)]
enum Read {
    /// A joint's accelerometers, combined.
    Joint(JointId),
    /// A spring's strain gauges, combined, oriented as given.
    Spring([JointId; 2]),
    /// One sensor alone (index into the spec's sensors).
    Channel(usize),
}

/// One output: how it is read, and its transfer function's output.
#[derive(Debug, Clone)]
struct OutputPlan {
    read: Read,
    output: Output,
}

/// Where the onset used came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnsetSource {
    /// The record's `flight` metadata (its event time).
    Metadata,
    /// Located in the data.
    Detected,
    /// Neither: the record's first sample.
    RecordStart,
}

impl OnsetSource {
    pub fn name(self) -> &'static str {
        match self {
            OnsetSource::Metadata => "metadata",
            OnsetSource::Detected => "detected",
            OnsetSource::RecordStart => "record start",
        }
    }
}

/// One output of a recovery: what was measured, and what the recovered torque
/// re-predicts through the model.
#[derive(Debug, Clone)]
pub struct RecoveredOutput {
    /// Column and topic stem: `theta43_ddot`, `torque_43_44`, or for one channel alone
    /// `theta43_ddot_ch12`.
    pub name: String,
    /// `acceleration` (rad/s²) or `torque` (the spec's torque unit).
    pub quantity: &'static str,
    /// The joint whose angular acceleration it is, or the spring (oriented, `[a, b]`:
    /// `k·(θa − θb)`) whose torque it is.
    pub joint: Option<JointId>,
    pub spring: Option<[JointId; 2]>,
    /// Unit label: `rad/s^2`, `in*lb` or `N*m`.
    pub unit: &'static str,
    /// The channels it was read from.
    pub sensors: Vec<String>,
    /// As converted from the record.
    pub measured: Vec<f64>,
    /// The bias removed before deconvolution (the mean of the quiet start).
    pub bias: f64,
    /// What the recovered torque produces through the model, bias added back.
    pub predicted: Vec<f64>,
    /// The level the record's end was continued at (bias removed).
    pub end_level: f64,
}

impl RecoveredOutput {
    /// The unit as a column-name suffix: `rad_s2`, `in_lb`, `n_m`.
    pub fn unit_suffix(&self) -> &'static str {
        match self.unit {
            "rad/s^2" => "rad_s2",
            "N*m" => "n_m",
            _ => "in_lb",
        }
    }

    /// The measured column: `theta43_ddot_rad_s2`, `torque_43_44_in_lb`.
    pub fn column_name(&self) -> String {
        schema::column(&self.name, self.unit_suffix())
    }

    /// The output as figures name it: `θ̈43`, `θ̈43 (ch12)`, `torque 43–44`.
    pub fn label(&self) -> String {
        match (self.joint, self.spring) {
            (Some(joint), _) => {
                let stem = schema::joint_acceleration(joint);
                match self
                    .name
                    .strip_prefix(&stem)
                    .and_then(|s| s.strip_prefix('_'))
                {
                    Some(channel) if !channel.is_empty() => format!("θ̈{joint} ({channel})"),
                    _ => format!("θ̈{joint}"),
                }
            }
            (None, Some([a, b])) => format!("torque {a}–{b}"),
            (None, None) => self.name.clone(),
        }
    }

    /// The unit as figures print it: `rad/s²`, `in·lb`, `N·m`.
    pub fn display_unit(&self) -> &'static str {
        match self.unit {
            "rad/s^2" => "rad/s²",
            "N*m" => "N·m",
            _ => "in·lb",
        }
    }

    /// The re-predicted column: `theta43_ddot_predicted_rad_s2`.
    pub fn predicted_column_name(&self) -> String {
        schema::column(&schema::predicted(&self.name), self.unit_suffix())
    }
}

/// The torque recovered from one record, with what it was recovered from.
#[derive(Debug, Clone)]
pub struct Recovery {
    /// Sample times of the record, ns (MCAP log time).
    pub times_ns: Vec<i64>,
    pub dt_s: f64,
    pub input_joint: JointId,
    /// Every output deconvolved, in order (the first is the one reports show).
    pub outputs: Vec<RecoveredOutput>,
    /// Recovered torque at the input joint (change from the state at the record's
    /// start), in the spec's torque unit (`units`: in·lb or N·m), one sample per record
    /// sample.
    pub torque: Vec<f64>,
    /// The unit system of the spec the torque was recovered with.
    pub units: crate::units::System,
    /// How the deconvolution went: λ, residual, noise, 1σ band.
    pub deconvolution: Deconvolution,
    /// Padded FFT length.
    pub padded_len: usize,
    /// The onset used for the bias (and the end fit), ns.
    pub onset_ns: i64,
    pub onset_source: OnsetSource,
    /// The onset located in the data (the earliest over the outputs), where it was.
    pub detected_onset_ns: Option<i64>,
    /// The event time of the record's metadata, where it has one.
    pub metadata_onset_ns: Option<i64>,
    /// How the end was continued.
    pub end_treatment: EndTreatment,
    /// What the user should know: the onsets disagree, the end is not a free decay.
    pub warnings: Vec<String>,
}

impl Recovery {
    /// Seconds from the record's first sample.
    pub fn time_s(&self, n: usize) -> f64 {
        (self.times_ns[n] - self.times_ns[0]) as f64 * 1e-9
    }

    /// The first output (the one a single-output report shows).
    pub fn primary(&self) -> &RecoveredOutput {
        &self.outputs[0]
    }

    /// The output names, in order.
    pub fn output_names(&self) -> Vec<&str> {
        self.outputs.iter().map(|o| o.name.as_str()).collect()
    }

    /// Largest |recovered torque|, in the spec's torque unit.
    pub fn torque_peak(&self) -> f64 {
        self.torque.iter().fold(0.0, |a, v| a.max(v.abs()))
    }

    /// The onset, seconds from the record's first sample.
    pub fn onset_s(&self) -> f64 {
        (self.onset_ns - self.times_ns[0]) as f64 * 1e-9
    }

    /// Writes measured against re-predicted outputs and the recovered torque with its
    /// ±1σ band, as SVG or PNG by the extension (a PNG at the figure's dpi).
    pub fn plot<'f>(
        &self,
        title: &str,
        figure: impl Into<crate::plot::FigureFile<'f>>,
    ) -> Result<(), crate::plot::PlotError> {
        plot_recovery(self, title, figure.into())
    }
}

/// One output's samples and what it is, ready for preparation.
struct Series {
    name: String,
    quantity: &'static str,
    joint: Option<JointId>,
    spring: Option<[JointId; 2]>,
    unit: &'static str,
    sensors: Vec<String>,
    times_ns: Vec<i64>,
    samples: Vec<f64>,
}

/// A record's outputs as the deconvolution takes them: the plan for the record's length
/// and step, each output's samples with its bias removed and its end continued into the
/// plan's padding (what [`Recoverer::recover`] deconvolves), and the recorded length.
pub struct Prepared {
    pub plan: Arc<DeconvolutionPlan>,
    pub samples: Vec<Vec<f64>>,
    pub recorded: usize,
}

/// What [`Recoverer::prepare_record`] gives [`Recoverer::recover_with`].
struct PreparedRecord {
    outputs: Vec<Series>,
    times_ns: Vec<i64>,
    dt_s: f64,
    plan: Arc<DeconvolutionPlan>,
    prepared: Vec<Vec<f64>>,
    biases: Vec<f64>,
    end_levels: Vec<f64>,
    onset_ns: i64,
    onset_source: OnsetSource,
    detected_onset_ns: Option<i64>,
    metadata_onset_ns: Option<i64>,
    warnings: Vec<String>,
}

/// Recovers torques from records of one vehicle: the modes and the transfer function
/// are computed once, the FFT plans once per record length and sampling step.
pub struct Recoverer {
    model: Model,
    modes: Modes,
    input: usize,
    options: RecoveryOptions,
    preprocessing: Preprocessing,
    outputs: Outputs,
    /// How each output is read and its transfer function's output.
    plans_of_outputs: Vec<OutputPlan>,
    /// Time after which the slowest elastic mode's impulse response has decayed to
    /// 1e-3, s: the record is padded by this much so the response does not wrap.
    decay_s: f64,
    plans: PlanCache<(usize, u64), DeconvolutionPlan>,
    /// The end fits' bases and factorizations, per (tail rows, stride, step, extension).
    end_bases: PlanCache<(usize, usize, u64, usize), EndBasis>,
}

impl Recoverer {
    pub fn new(model: &Model, options: RecoveryOptions) -> Result<Recoverer, PipelineError> {
        let modes = modal::solve(model)?;
        let plans_of_outputs = resolve_outputs(model, &split_names(&options.output))?;
        Recoverer::assemble(model, modes, options, plans_of_outputs)
    }

    fn assemble(
        model: &Model,
        modes: Modes,
        options: RecoveryOptions,
        plans_of_outputs: Vec<OutputPlan>,
    ) -> Result<Recoverer, PipelineError> {
        let input = model.resolve_point(&options.input)?;
        Ok(Recoverer {
            model: model.clone(),
            decay_s: decay_time_s(model, &modes),
            modes,
            input,
            options,
            preprocessing: Preprocessing::default(),
            outputs: Outputs::Joint,
            plans_of_outputs,
            plans: PlanCache::default(),
            end_bases: PlanCache::default(),
        })
    }

    /// The same recoverer (options, preparation, outputs) on another model of the same
    /// vehicle (same joints, points and sensors; other stiffnesses, inertias or
    /// damping), whose modes are `modes`: a sample of a Monte Carlo.
    pub fn with_model(&self, model: &Model, modes: Modes) -> Result<Recoverer, PipelineError> {
        let joints = |m: &Model| m.joints().iter().map(|j| j.id).collect::<Vec<_>>();
        let springs = |m: &Model| m.springs().iter().map(|s| (s.a, s.b)).collect::<Vec<_>>();
        if joints(model) != joints(&self.model)
            || springs(model) != springs(&self.model)
            || model.sensors() != self.model.sensors()
            || modes.joint_ids.len() < model.joints().len()
        {
            return Err(PipelineError::Record {
                record: model.origin().to_string(),
                problem: format!(
                    "not a model of the vehicle of {} (its joints, springs or sensors differ)",
                    self.model.origin()
                ),
            });
        }
        let mut recoverer = Recoverer::assemble(
            model,
            modes,
            self.options.clone(),
            self.plans_of_outputs.clone(),
        )?;
        recoverer.preprocessing = self.preprocessing;
        recoverer.outputs = self.outputs.clone();
        Ok(recoverer)
    }

    /// A realization of the recovered torque's noise part for `recovery` (made by this
    /// recoverer): white measurement noise at the σ the deconvolution found (per
    /// output), seeded by `seed` and `stream`, through the same filter (same λ), in·lb
    /// per record sample. Its standard deviation is the recovery's `forcing_std`.
    pub fn noise_realization(
        &self,
        recovery: &Recovery,
        seed: u64,
        stream: u64,
    ) -> Result<Vec<f64>, PipelineError> {
        use rand::SeedableRng;
        use rand_distr::{Distribution as _, Normal};
        let m = recovery.times_ns.len();
        let (band_hz, _) = self.usable_band(recovery.dt_s, "the recovery")?;
        let plan = self.plan(m, recovery.dt_s, band_hz)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let sigmas = &recovery.deconvolution.noise_rms_outputs;
        let noise: Vec<Vec<f64>> = sigmas
            .iter()
            .map(|&sigma| {
                let unit = Normal::new(0.0, 1.0).expect("unit normal");
                let mut n: Vec<f64> = (0..m).map(|_| sigma * unit.sample(&mut rng)).collect();
                n.resize(plan.len(), 0.0);
                n
            })
            .collect();
        let views: Vec<&[f64]> = noise.iter().map(|v| v.as_slice()).collect();
        Ok(plan.filter_outputs(&views, m, &recovery.deconvolution)?)
    }

    /// The same recoverer with another preparation.
    pub fn with_preprocessing(mut self, preprocessing: Preprocessing) -> Recoverer {
        self.preprocessing = preprocessing;
        self
    }

    /// The same recoverer deconvolving other outputs (see [`Outputs`]); the plans are
    /// made again.
    pub fn with_outputs(mut self, outputs: Outputs) -> Result<Recoverer, PipelineError> {
        let named = split_names(&self.options.output);
        self.plans_of_outputs = match &outputs {
            Outputs::Joint => resolve_outputs(&self.model, &named)?,
            Outputs::PerChannel => {
                let first = resolve_outputs(&self.model, &named)?.remove(0);
                per_channel(&self.model, &first)?
            }
            Outputs::Named(names) => resolve_outputs(&self.model, names)?,
        };
        self.outputs = outputs;
        self.plans = PlanCache::default();
        Ok(self)
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn options(&self) -> &RecoveryOptions {
        &self.options
    }

    pub fn preprocessing(&self) -> &Preprocessing {
        &self.preprocessing
    }

    /// The joint of the first angular-acceleration output, if any.
    pub fn measured_joint(&self) -> Option<JointId> {
        self.plans_of_outputs.iter().find_map(|o| match o.output {
            Output::Acceleration(j) => Some(self.model.joints()[j].id),
            _ => None,
        })
    }

    /// The record's outputs, deconvolved.
    pub fn recover(&self, record: &FlightRecord) -> Result<Recovery, PipelineError> {
        self.recover_with(record, None)
    }

    /// What [`Self::recover`] is expected to give on `noise_free`, a record without
    /// noise, once its outputs carry white noise of `noise_rms` each (in the outputs'
    /// units, in the order of [`Recovery::output_names`]): the same chain, with λ chosen on
    /// the expected data (see [`DeconvolutionPlan::run_expected`]). The recovered torque
    /// is the noise-free one; `deconvolution.forcing_std` is the noise's part.
    pub fn recover_expected(
        &self,
        noise_free: &FlightRecord,
        noise_rms: &[f64],
    ) -> Result<Recovery, PipelineError> {
        if noise_rms.len() != self.plans_of_outputs.len() {
            return Err(PipelineError::Record {
                record: record_name(noise_free),
                problem: format!(
                    "{} noise levels given for {} outputs",
                    noise_rms.len(),
                    self.plans_of_outputs.len()
                ),
            });
        }
        self.recover_with(noise_free, Some(noise_rms))
    }

    /// The record's outputs as the deconvolution takes them (see [`Prepared`]).
    pub fn prepared(&self, record: &FlightRecord) -> Result<Prepared, PipelineError> {
        let p = self.prepare_record(record)?;
        Ok(Prepared {
            plan: p.plan,
            samples: p.prepared,
            recorded: p.times_ns.len(),
        })
    }

    fn recover_with(
        &self,
        record: &FlightRecord,
        expected_noise: Option<&[f64]>,
    ) -> Result<Recovery, PipelineError> {
        let PreparedRecord {
            outputs,
            times_ns,
            dt_s,
            plan,
            prepared,
            biases,
            end_levels,
            onset_ns,
            onset_source,
            detected_onset_ns,
            metadata_onset_ns,
            mut warnings,
        } = self.prepare_record(record)?;
        let m = times_ns.len();
        let pre = self.preprocessing;
        let views: Vec<&[f64]> = prepared.iter().map(|v| v.as_slice()).collect();
        let deconvolution = match expected_noise {
            Some(noise) => plan.run_expected(&views, m, self.options.lambda, noise)?,
            None => plan.run_outputs(&views, m, self.options.lambda, None)?,
        };
        let units = self.model.units().system;
        if expected_noise.is_none() {
            // The noise through the filter lies in the band: 2 values a bin are free.
            let per_sample = (2 * plan.band_bins().len()) as f64 / plan.len() as f64;
            warnings.extend(peak_lift_warning(
                &deconvolution.forcing,
                deconvolution.forcing_std,
                per_sample.min(1.0),
                dt_s,
                units.torque_display(),
            ));
        }
        let recovered = outputs
            .into_iter()
            .enumerate()
            .map(|(i, o)| RecoveredOutput {
                predicted: deconvolution.predicted_outputs[i]
                    .iter()
                    .map(|p| p + biases[i])
                    .collect(),
                name: o.name,
                quantity: o.quantity,
                joint: o.joint,
                spring: o.spring,
                unit: o.unit,
                sensors: o.sensors,
                measured: o.samples,
                bias: biases[i],
                end_level: end_levels[i],
            })
            .collect();
        Ok(Recovery {
            dt_s,
            input_joint: self.model.joints()[self.input].id,
            outputs: recovered,
            torque: deconvolution.forcing.clone(),
            units,
            times_ns,
            padded_len: plan.len(),
            deconvolution,
            onset_ns,
            onset_source,
            detected_onset_ns,
            metadata_onset_ns,
            end_treatment: pre.end,
            warnings,
        })
    }

    /// The outputs read, the onset found, each output with its bias removed and its end
    /// continued.
    fn prepare_record(&self, record: &FlightRecord) -> Result<PreparedRecord, PipelineError> {
        let name = record_name(record);
        let outputs = self.output_series(record)?;
        let times_ns = outputs[0].times_ns.clone();
        let m = times_ns.len();
        if m < 16 {
            return Err(PipelineError::Record {
                record: name,
                problem: format!("only {m} samples; at least 16 are needed"),
            });
        }
        let dt_s = (times_ns[m - 1] - times_ns[0]) as f64 / (m - 1) as f64 * 1e-9;
        let (band_hz, band_warning) = self.usable_band(dt_s, &name)?;
        let mut warnings: Vec<String> = band_warning.into_iter().collect();

        // The onset: metadata and data (the earliest over the outputs: an accelerometer
        // sees the cutoff at once, a strain gauge's quasi-static torque rises later).
        let pre = self.preprocessing;
        let metadata_onset_ns = record.flight.event_time_ns;
        let event_index = metadata_onset_ns.map(|t| times_ns.partition_point(|&s| s < t));
        let reference = match event_index {
            Some(i) if i >= 32 => i,
            _ => (m / 10).max(16),
        };
        let detected = outputs
            .iter()
            .filter_map(|o| detect_onset(&o.samples, reference, pre.onset_k_sigma))
            .min();
        let detected_onset_ns = detected.map(|i| times_ns[i]);
        let (onset_ns, onset_source) = match (metadata_onset_ns, detected_onset_ns) {
            (Some(t), _) => (t, OnsetSource::Metadata),
            (None, Some(t)) => (t, OnsetSource::Detected),
            (None, None) => (times_ns[0], OnsetSource::RecordStart),
        };
        if let (Some(meta), Some(found)) = (metadata_onset_ns, detected_onset_ns) {
            let apart = (meta - found) as f64 * 1e-9;
            if apart.abs() > pre.onset_tolerance_s {
                warnings.push(format!(
                    "the transient starts at {:.4} s in the data but the metadata's event time is {:.4} s ({:+.4} s apart, tolerance {} s)",
                    (found - times_ns[0]) as f64 * 1e-9,
                    (meta - times_ns[0]) as f64 * 1e-9,
                    apart,
                    pre.onset_tolerance_s
                ));
            }
        }
        if detected.is_none() {
            warnings.push(format!(
                "no transient found in the data above {} σ of the quiet start",
                pre.onset_k_sigma
            ));
        }
        // The quiet part ends at the earlier of the onsets (motion seen before the
        // metadata's event is not bias).
        let onset_index = times_ns.partition_point(|&s| s < onset_ns).min(m - 1);
        let quiet = detected
            .map_or(onset_index, |d| d.min(onset_index))
            .clamp(1, m);
        let bias_of = |x: &[f64]| x[..quiet].iter().sum::<f64>() / quiet as f64;

        let plan = self.plan(m, dt_s, band_hz)?;
        let tail = TailShape::of(m, onset_index);
        let end_basis = self.end_basis(pre.end, tail, dt_s, plan.len().saturating_sub(m));
        let mut prepared = Vec::with_capacity(outputs.len());
        let mut biases = Vec::with_capacity(outputs.len());
        let mut end_levels = Vec::with_capacity(outputs.len());
        for output in &outputs {
            let bias = bias_of(&output.samples);
            let (samples, fit) = prepare(
                &output.samples,
                bias,
                quiet,
                tail,
                plan.len(),
                pre.end,
                end_basis.as_deref(),
            );
            warnings.extend(fit.warnings.iter().map(|w| format!("{}: {w}", output.name)));
            if let Some(misfit) = fit.misfit {
                let sigma = robust_sigma(&output.samples[..reference.min(m)]);
                if sigma > 0.0 && misfit > 3.0 * sigma {
                    warnings.push(format!(
                        "{}: the record's end is not a free decay of the model (fit residual {misfit:.3e} against noise {sigma:.3e}): the end treatment may distort the last part",
                        output.name
                    ));
                }
            }
            prepared.push(samples);
            biases.push(bias);
            end_levels.push(fit.level);
        }
        Ok(PreparedRecord {
            outputs,
            times_ns,
            dt_s,
            plan,
            prepared,
            biases,
            end_levels,
            onset_ns,
            onset_source,
            detected_onset_ns,
            metadata_onset_ns,
            warnings,
        })
    }

    /// The series given to the deconvolution, one per output, on common time stamps.
    fn output_series(&self, record: &FlightRecord) -> Result<Vec<Series>, PipelineError> {
        let model = &self.model;
        let acceleration = |series: convert::JointSeries, name: String| Series {
            name,
            quantity: "acceleration",
            joint: Some(series.joint),
            spring: None,
            unit: "rad/s^2",
            sensors: series.sensors,
            times_ns: series.times_ns,
            samples: series.accel_rad_s2,
        };
        let torque = |series: convert::SpringSeries, name: String| Series {
            name,
            quantity: "torque",
            joint: None,
            spring: Some(series.spring),
            unit: model.units().system.torque_label(),
            sensors: series.sensors,
            times_ns: series.times_ns,
            samples: series.torque,
        };
        let series = self
            .plans_of_outputs
            .iter()
            .map(|plan| -> Result<Series, PipelineError> {
                Ok(match &plan.read {
                    Read::Joint(id) => {
                        let s = convert::joint_acceleration(record, model, *id)?;
                        let name = s.name.clone();
                        acceleration(s, name)
                    }
                    Read::Spring(spring) => {
                        let s = convert::spring_torque(record, model, *spring)?;
                        let name = s.name.clone();
                        torque(s, name)
                    }
                    Read::Channel(index) => {
                        // The channel alone, through its own gain.
                        let sensor = &model.sensors()[*index];
                        match (sensor.joint(), sensor.spring()) {
                            (Some(id), _) => {
                                let s =
                                    convert::joint_acceleration_from(record, model, id, &[sensor])?;
                                let name = format!("{}_{}", s.name, sensor.name);
                                acceleration(s, name)
                            }
                            (_, Some(spring)) => {
                                let gauge = [(sensor, 1.0)];
                                let s = convert::spring_torque_from(record, model, spring, &gauge)?;
                                let name = format!("{}_{}", s.name, sensor.name);
                                torque(s, name)
                            }
                            (None, None) => unreachable!("a sensor is an accelerometer or a gauge"),
                        }
                    }
                })
            })
            .collect::<Result<Vec<Series>, PipelineError>>()?;
        let times_ns = &series[0].times_ns;
        if let Some(other) = series[1..].iter().find(|s| s.times_ns != *times_ns) {
            return Err(PipelineError::Record {
                record: record_name(record),
                problem: format!(
                    "{} is not sampled at the times of {}; several outputs need common time stamps",
                    other.name, series[0].name
                ),
            });
        }
        Ok(series)
    }

    /// The elastic modes inside the band: the free response the end of a record is
    /// fitted with.
    fn fit_modes(&self) -> Vec<FreeMode> {
        let high = self.options.band_hz.1;
        (self.modes.rigid_count..self.modes.len())
            .filter(|&r| self.modes.frequency_hz[r] <= high)
            .map(|r| FreeMode {
                zeta: self.model.damping().zeta(r - self.modes.rigid_count + 1),
                omega_rad_s: self.modes.omega2[r].sqrt(),
            })
            .collect()
    }

    /// The free-decay fit that continues the end of records of `recorded` samples every
    /// `dt_s`, their transient starting at sample `onset`, padded to `padded` samples
    /// (as [`Self::prepared`] continues each output's end), as a linear map; `None` where
    /// such ends are not fitted by the modes.
    pub fn end_continuation(
        &self,
        recorded: usize,
        onset: usize,
        dt_s: f64,
        padded: usize,
    ) -> Option<EndContinuation> {
        if recorded == 0 {
            return None;
        }
        let tail = TailShape::of(recorded, onset);
        let basis = self.end_basis(
            self.preprocessing.end,
            tail,
            dt_s,
            padded.saturating_sub(recorded),
        )?;
        basis.fit.as_ref()?;
        Some(EndContinuation { basis, tail })
    }

    /// The free-decay fit for tails of `tail`'s shape, made on first use; `None` where
    /// the end is not fitted by the modes (another treatment, no mode in the band, too
    /// short a tail).
    fn end_basis(
        &self,
        end: EndTreatment,
        tail: TailShape,
        dt_s: f64,
        extension: usize,
    ) -> Option<Arc<EndBasis>> {
        let modes = self.fit_modes();
        if end != EndTreatment::FreeDecay || modes.is_empty() || tail.rows <= 2 + 4 * modes.len() {
            return None;
        }
        let key = (tail.rows, tail.stride, dt_s.to_bits(), extension);
        self.end_bases
            .get_or_make(key, || {
                Ok::<_, std::convert::Infallible>(EndBasis::new(
                    tail.rows,
                    dt_s,
                    tail.stride,
                    &modes,
                    extension,
                ))
            })
            .ok()
    }

    /// The band recovered from a record sampled every `dt_s`: the options' band, its
    /// top lowered to [`BAND_NYQUIST_FRACTION`] of the Nyquist frequency (the spectrum's
    /// top quarter estimates the noise; with no spectrum above the band the noise would
    /// be taken from the band itself and λ chosen on it, which turned a 100 Hz record's
    /// 10⁴ in·lb into 0.5), with a warning that gives the numbers; refused when nothing
    /// of the band is left.
    fn usable_band(
        &self,
        dt_s: f64,
        record: &str,
    ) -> Result<((f64, f64), Option<String>), PipelineError> {
        let (low, high) = self.options.band_hz;
        let nyquist_hz = 0.5 / dt_s;
        let top_hz = BAND_NYQUIST_FRACTION * nyquist_hz;
        let needed_hz = high / BAND_NYQUIST_FRACTION * 2.0;
        if high <= top_hz {
            return Ok(((low, high), None));
        }
        if low >= top_hz {
            return Err(PipelineError::Record {
                record: record.to_string(),
                problem: format!(
                    "sampled at {:.4} Hz (Nyquist frequency {nyquist_hz:.4} Hz), it cannot give \
                     the band {low}–{high} Hz: the band must lie below {top_hz:.4} Hz (3/4 of \
                     the Nyquist frequency; the rest estimates the noise); give a lower --band \
                     or a record sampled at {needed_hz:.4} Hz or more",
                    2.0 * nyquist_hz
                ),
            });
        }
        let lost: Vec<f64> = (self.modes.rigid_count..self.modes.len())
            .map(|r| self.modes.frequency_hz[r])
            .filter(|&f| f > top_hz && f <= high)
            .collect();
        let modes = match (lost.first(), lost.last()) {
            (Some(first), Some(last)) => format!(
                "; {} elastic mode(s) of the model in the band, {first:.2}–{last:.2} Hz, are \
                 not recovered",
                lost.len()
            ),
            _ => String::new(),
        };
        let warning = format!(
            "the band's top {high} Hz lies above {top_hz:.4} Hz, 3/4 of the record's Nyquist \
             frequency {nyquist_hz:.4} Hz (sampled at {:.4} Hz): the torque is recovered in \
             {low}–{top_hz:.4} Hz only{modes}; for the whole band, sample at {needed_hz:.4} Hz \
             or more",
            2.0 * nyquist_hz
        );
        Ok(((low, top_hz), Some(warning)))
    }

    /// The plan for records of `len` samples every `dt_s` in `band_hz` (a function of
    /// `dt_s`, [`Self::usable_band`]), made on first use.
    fn plan(
        &self,
        len: usize,
        dt_s: f64,
        band_hz: (f64, f64),
    ) -> Result<Arc<DeconvolutionPlan>, PipelineError> {
        let padded = padded_len(self.decay_s, len, dt_s);
        self.plans
            .get_or_make((padded, dt_s.to_bits()), || -> Result<_, PipelineError> {
                let frfs = self
                    .plans_of_outputs
                    .iter()
                    .map(|o| {
                        Frf::new(
                            &self.model,
                            &self.modes,
                            self.input,
                            o.output,
                            self.model.damping(),
                        )
                    })
                    .collect::<Result<Vec<Frf>, _>>()?;
                Ok(DeconvolutionPlan::from_grid(
                    padded,
                    dt_s,
                    band_hz,
                    |frequency_hz| Frf::eval_grid(&frfs, frequency_hz),
                )?)
            })
    }
}

/// When noise may have made the torque's peak: the peak of a noisy torque is the
/// largest of the noise values that lie near it, and the largest of `n` independent
/// normal values of deviation σ exceeds their mean by about σ·√(2 ln n). Where the
/// torque stays within that of its peak for long (a steady torque held to the end
/// of a record whose noise is amplified, as by heavy damping), `n` is large and the
/// peak is too high by several σ: a warning says by how much, and the torque's mean
/// there. `independent_per_sample` is the noise's independent values per sample
/// (its bandwidth over the Nyquist frequency); σ is the torque's 1σ band. `None`
/// when the lift is under 2σ or under 5 % of the peak.
fn peak_lift_warning(
    torque: &[f64],
    sigma: f64,
    independent_per_sample: f64,
    dt_s: f64,
    unit: &str,
) -> Option<String> {
    let lift_of = |n: f64| sigma * (2.0 * n.max(1.0).ln()).sqrt();
    let &peak = torque.iter().max_by(|a, b| a.abs().total_cmp(&b.abs()))?;
    let sign = peak.signum();
    // Near the peak: within twice the lift that the whole record's noise could give.
    let window = 2.0 * lift_of(independent_per_sample * torque.len() as f64);
    let near: Vec<f64> = torque
        .iter()
        .map(|v| sign * v)
        .filter(|v| *v >= peak.abs() - window)
        .collect();
    let independent = independent_per_sample * near.len() as f64;
    let lift = lift_of(independent);
    if !lift.is_finite() || lift < 2.0 * sigma || lift < PEAK_LIFT_FRACTION * peak.abs() {
        return None;
    }
    let mean = sign * near.iter().sum::<f64>() / near.len() as f64;
    Some(format!(
        "the torque's peak {peak:.0} {unit} lies among about {independent:.0} independent noise \
         values within {window:.0} {unit} of it ({:.2} s of the record): noise alone lifts the \
         largest of so many by about {lift:.0} {unit} ({:.1}× the 1σ band of {sigma:.0} {unit}), \
         so the peak is likely that much too large in magnitude; the torque averages \
         {mean:.0} {unit} there",
        near.len() as f64 * dt_s,
        lift / sigma,
    ))
}

/// The share of the peak below which the noise's lift of the peak is not warned about.
/// (The shipped flights' peaks are lifted by about 2.5 %, 3.4σ: ranger_vi's 9,855
/// in·lb against a truth of 9,677.)
const PEAK_LIFT_FRACTION: f64 = 0.05;

/// Most of the Nyquist frequency a recovered band may reach: the spectrum's top quarter
/// is kept to estimate the noise from.
pub const BAND_NYQUIST_FRACTION: f64 = 0.75;

/// Time after which the impulse response of the slowest elastic mode (damping at least
/// 0.1 %) has decayed to 10⁻³, s.
pub fn decay_time_s(model: &Model, modes: &Modes) -> f64 {
    let slowest = (modes.rigid_count..modes.len())
        .map(|r| {
            let zeta = model.damping().zeta(r - modes.rigid_count + 1).max(1e-3);
            zeta * modes.omega2[r].sqrt()
        })
        .fold(f64::INFINITY, f64::min);
    3.0 * 10f64.ln() / slowest
}

/// The padded FFT length of a record of `len` samples every `dt_s`: padding of
/// `decay_s` (at most 8 record lengths), rounded up to a fast length.
pub fn padded_len(decay_s: f64, len: usize, dt_s: f64) -> usize {
    let padding = ((decay_s / dt_s).ceil() as usize).min(8 * len);
    fast_len(len + padding)
}

/// The weight of the record's continuation at sample `j` of an `extension`: 1 up to
/// 40 % of it, a raised cosine down to 0 at 90 %, 0 after.
pub fn roll_off(j: usize, extension: usize) -> f64 {
    let (from, to) = (extension * 2 / 5, extension * 9 / 10);
    if j >= to {
        0.0
    } else {
        fall(j.saturating_sub(from) as f64 / (to - from) as f64)
    }
}

/// Splits a comma-separated list of output names.
fn split_names(text: &str) -> Vec<String> {
    text.split(',')
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// The outputs `names` stand for (see [`Outputs::Named`]).
fn resolve_outputs(model: &Model, names: &[String]) -> Result<Vec<OutputPlan>, PipelineError> {
    let problem = |problem: String| PipelineError::Record {
        record: model.origin().to_string(),
        problem,
    };
    if names.is_empty() {
        return Err(problem("no output given".into()));
    }
    let mut plans = Vec::new();
    for name in names {
        if name.eq_ignore_ascii_case("all") {
            for joint in convert::sensor_joints(model) {
                plans.push(joint_output(model, joint)?);
            }
            for spring in convert::sensor_springs(model) {
                plans.push(spring_output(model, spring)?);
            }
            if model.sensors().is_empty() {
                return Err(problem("`all`: the spec declares no [[sensors]]".into()));
            }
        } else if let Some(index) = model.sensors().iter().position(|s| s.name == *name) {
            plans.push(sensor_output(model, index)?);
        } else if let Ok(j) = model.resolve_point(name) {
            plans.push(joint_output(model, model.joints()[j].id)?);
        } else if let Ok((a, b)) = crate::response::SpringRef::split_name(name) {
            let id = |n: &str| model.resolve_point(n).map(|j| model.joints()[j].id);
            plans.push(spring_output(model, [id(a)?, id(b)?])?);
        } else {
            // The point's error, with its did-you-mean.
            model.resolve_point(name)?;
        }
    }
    Ok(plans)
}

fn joint_output(model: &Model, joint: JointId) -> Result<OutputPlan, PipelineError> {
    if !model.sensors().iter().any(|s| s.joint() == Some(joint)) {
        return Err(PipelineError::Record {
            record: model.origin().to_string(),
            problem: format!(
                "no accelerometer stands for joint {joint}{}",
                sensors_hint(model)
            ),
        });
    }
    let index = model.joint_index(joint).unwrap_or_default();
    Ok(OutputPlan {
        read: Read::Joint(joint),
        output: Output::Acceleration(index),
    })
}

fn spring_output(model: &Model, [a, b]: [JointId; 2]) -> Result<OutputPlan, PipelineError> {
    let on_spring =
        |s: &crate::model::Sensor| s.spring() == Some([a, b]) || s.spring() == Some([b, a]);
    if !model.sensors().iter().any(on_spring) {
        return Err(PipelineError::Record {
            record: model.origin().to_string(),
            problem: format!(
                "no strain gauge is on the spring {a}-{b}{}",
                sensors_hint(model)
            ),
        });
    }
    let index = |id: JointId| model.joint_index(id).unwrap_or_default();
    let spring = crate::response::SpringRef::find(model, index(a), index(b))?;
    Ok(OutputPlan {
        read: Read::Spring([a, b]),
        output: Output::Torque(spring),
    })
}

/// `; the spec's sensors: ch12 (joint 43), sg (spring 43-44)`.
fn sensors_hint(model: &Model) -> String {
    if model.sensors().is_empty() {
        return "; the spec declares no [[sensors]]".into();
    }
    let listed: Vec<String> = model
        .sensors()
        .iter()
        .map(|s| match (s.joint(), s.spring()) {
            (Some(j), _) => format!("{} (accelerometer, joint {j})", s.name),
            (_, Some([a, b])) => format!("{} (strain, spring {a}-{b})", s.name),
            _ => s.name.clone(),
        })
        .collect();
    format!("; the spec's sensors: {}", listed.join(", "))
}

/// One sensor alone, its output oriented as the sensor is declared.
fn sensor_output(model: &Model, index: usize) -> Result<OutputPlan, PipelineError> {
    let sensor = &model.sensors()[index];
    let mut plan = match (sensor.joint(), sensor.spring()) {
        (Some(joint), _) => joint_output(model, joint)?,
        (_, Some(spring)) => spring_output(model, spring)?,
        (None, None) => unreachable!("a sensor is an accelerometer or a gauge"),
    };
    plan.read = Read::Channel(index);
    Ok(plan)
}

/// Each sensor of `output` alone.
fn per_channel(model: &Model, output: &OutputPlan) -> Result<Vec<OutputPlan>, PipelineError> {
    let plans: Vec<OutputPlan> = (0..model.sensors().len())
        .filter(|&i| {
            let s = &model.sensors()[i];
            match &output.read {
                Read::Joint(joint) => s.joint() == Some(*joint),
                Read::Spring([a, b]) => {
                    s.spring() == Some([*a, *b]) || s.spring() == Some([*b, *a])
                }
                Read::Channel(index) => i == *index,
            }
        })
        .map(|i| sensor_output(model, i))
        .collect::<Result<_, _>>()?;
    if plans.is_empty() {
        return Err(PipelineError::Record {
            record: model.origin().to_string(),
            problem: "the output has no sensor".into(),
        });
    }
    Ok(plans)
}

fn record_name(record: &FlightRecord) -> String {
    match &record.flight.flight {
        Some(flight) => flight.clone(),
        None => "the record".into(),
    }
}

/// `1.4826 · median |x − median x|`: the standard deviation of Gaussian noise, robust
/// to a few outliers.
pub fn robust_sigma(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let center = median(x.to_vec());
    1.4826 * median(x.iter().map(|v| (v - center).abs()).collect())
}

/// By selection, not a sort (a record's quiet part is thousands of samples, and every
/// output of every record needs its median twice).
fn median(mut x: Vec<f64>) -> f64 {
    let n = x.len();
    let (below, middle, _) = x.select_nth_unstable_by(n / 2, f64::total_cmp);
    let middle = *middle;
    if n % 2 == 1 {
        middle
    } else {
        let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + middle)
    }
}

/// The onset of a transient: the first sample that leaves the quiet start's band
/// `median ± k·σ` (σ robust, from the first `reference` samples) and is followed by a
/// sustained exceedance (a quarter of the next 64 samples, at least 3, outside), moved
/// back to the change point of the signal's energy before it. `None` when no sample
/// qualifies.
pub fn detect_onset(samples: &[f64], reference: usize, k_sigma: f64) -> Option<usize> {
    let reference = reference.clamp(1, samples.len());
    let quiet = &samples[..reference];
    let center = median(quiet.to_vec());
    let mut sigma = robust_sigma(quiet);
    if sigma == 0.0 {
        // A quantized, constant start: the smallest step away from it.
        sigma = samples
            .iter()
            .map(|v| (v - center).abs())
            .filter(|d| *d > 0.0)
            .fold(f64::INFINITY, f64::min);
        if !sigma.is_finite() {
            return None;
        }
        sigma /= k_sigma;
    }
    let threshold = k_sigma * sigma;
    let outside: Vec<bool> = samples
        .iter()
        .map(|v| (v - center).abs() > threshold)
        .collect();
    const WINDOW: usize = 64;
    let need = (WINDOW / 4).max(3);
    let mut count = outside.iter().take(WINDOW).filter(|&&o| o).count();
    for n in 0..samples.len() {
        // `count` is the number outside in [n, n + WINDOW).
        let window = WINDOW.min(samples.len() - n);
        if outside[n] && count >= need.min(window) {
            // Refined by the energy change point: the minimum, up to the detection, of
            // the cumulative sum of (x − median)²/σ² − 2, which falls by 1 per sample
            // of noise and rises once the transient's energy exceeds the noise's.
            let (mut sum, mut lowest, mut start) = (0.0, 0.0, 0);
            for (i, v) in samples[..=n].iter().enumerate() {
                sum += ((v - center) / sigma).powi(2) - 2.0;
                if sum < lowest {
                    lowest = sum;
                    start = i + 1;
                }
            }
            return Some(start.min(n));
        }
        if outside[n] {
            count -= 1;
        }
        if n + WINDOW < samples.len() && outside[n + WINDOW] {
            count += 1;
        }
    }
    None
}

/// Where the end fit looks: the last third of the record after the onset, at least 32
/// samples, fitted on at most [`MAX_FIT_SAMPLES`] of them (every `stride`-th, ending
/// at the last).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct TailShape {
    segment: usize,
    stride: usize,
    rows: usize,
}

impl TailShape {
    fn of(m: usize, onset: usize) -> TailShape {
        let after = m - onset.min(m - 1);
        let segment = (after / 3).max(32).min(m);
        let stride = segment.div_ceil(MAX_FIT_SAMPLES);
        TailShape {
            segment,
            stride,
            rows: segment.div_ceil(stride),
        }
    }
}

/// The free-decay fit of a record's end ([`Recoverer::end_continuation`]) as the linear
/// map it is while the fit is trusted: the samples it reads, the coefficients it fits to
/// them, the continuation (before the roll-off, [`roll_off`]) that coefficients give.
/// (The fall-back to the end's mean level, where a continuation leaves the tail's range,
/// is not part of it.)
#[derive(Debug, Clone)]
pub struct EndContinuation {
    basis: Arc<EndBasis>,
    tail: TailShape,
}

impl EndContinuation {
    /// The samples the fit reads, as lags before the record's last sample, in the order
    /// [`Self::coefficients`] takes them (the last sample, lag 0, last).
    pub fn tail_lags(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.tail.rows).rev().map(|row| row * self.tail.stride)
    }

    /// How many coefficients a fit has: the constant, then two per oscillating mode (one
    /// per exponential of an overdamped one).
    pub fn columns(&self) -> usize {
        1 + self.basis.basis.iter().map(|b| b.columns()).sum::<usize>()
    }

    /// The coefficients fitted to the samples at [`Self::tail_lags`]; `None` when the
    /// fit is not finite.
    pub fn coefficients(&self, tail: &[f64]) -> Option<Vec<f64>> {
        if tail.len() != self.tail.rows {
            return None;
        }
        self.basis.coefficients(tail)
    }

    /// The fitted response continued over the padding, from the sample after the last.
    pub fn continuation(&self, coefficients: &[f64]) -> Vec<f64> {
        let mut full = coefficients.to_vec();
        full.resize(self.columns(), 0.0);
        self.basis.continue_fit(&full)
    }
}

/// Bias removal and the end treatment: returns the samples to deconvolve (the record
/// continued into `padded` samples, or tapered), the end level (bias removed) and, for
/// the free-decay fit (`end_basis`, where the modes fit the end), its RMS misfit and
/// warnings.
fn prepare(
    samples: &[f64],
    bias: f64,
    quiet: usize,
    tail: TailShape,
    padded: usize,
    end: EndTreatment,
    end_basis: Option<&EndBasis>,
) -> (Vec<f64>, EndFit) {
    let m = samples.len();
    let mut x: Vec<f64> = samples.iter().map(|v| v - bias).collect();
    if end == EndTreatment::Taper {
        let window = tukey(m, 0.1);
        x.iter_mut().zip(&window).for_each(|(v, w)| *v *= w);
        let fit = EndFit {
            level: 0.0,
            continuation: Vec::new(),
            misfit: None,
            warnings: Vec::new(),
        };
        return (x, fit);
    }
    // A raised-cosine start over the quiet part's first half (it is noise about 0).
    let ramp = (quiet / 2).min(m / 20);
    fade_in(&mut x, ramp);
    let tail: Vec<f64> = x[m - tail.segment..]
        .iter()
        .rev()
        .step_by(tail.stride)
        .rev()
        .copied()
        .collect();
    let extension = padded.saturating_sub(m);
    let fit = match end_basis {
        Some(basis) => basis.fit(&tail),
        None => EndFit::level(&tail, extension, Vec::new()),
    };
    // Roll off from 40 % to 90 % of the extension; zeros after.
    x.extend(
        fit.continuation
            .iter()
            .enumerate()
            .map(|(j, v)| v * roll_off(j, extension)),
    );
    (x, fit)
}

/// A mode of the free response the end of a record is fitted with: damping ratio and
/// undamped circular frequency, rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FreeMode {
    pub zeta: f64,
    pub omega_rad_s: f64,
}

/// Largest decay, in e-folds over the fitted segment, of a basis function the fit keeps:
/// one that decays faster has died out before the end (after the onset the response has
/// decayed three times as long), and growing it back over the segment would overflow.
const MAX_DECAY_OVER_SEGMENT: f64 = 20.0;
/// Columns whose pivot falls below this fraction of the largest (unit-norm columns) are
/// dependent on the others and left out, as a truncated SVD would.
const RANK_TOLERANCE: f64 = 1e-10;
/// A continuation that leaves the fitted segment's range by more than this factor is
/// not trusted.
const MAX_CONTINUATION_GROWTH: f64 = 10.0;
/// Samples of the record's end the free-decay fit is made on, at most.
const MAX_FIT_SAMPLES: usize = 8192;
/// A basis function below this magnitude is taken as zero in the continuation (no
/// subnormal arithmetic on a long padding).
const NEGLIGIBLE: f64 = 1e-30;

/// One basis function of a mode's free response: `e^{−rate·τ}` times `cos, sin(ω_d τ)`
/// as two columns (an oscillating mode), or alone as one column (each exponential of an
/// overdamped mode, `wd_rad_s = 0`). Computed by its recurrence, `z = e^{(−rate + iω_d)Δt}`
/// per step.
#[derive(Debug, Clone, Copy)]
struct Basis {
    rate: f64,
    wd_rad_s: f64,
}

impl Basis {
    fn columns(self) -> usize {
        if self.wd_rad_s > 0.0 {
            2
        } else {
            1
        }
    }

    /// `z` for a step of `dt_s`, as (re, im).
    fn step(self, dt_s: f64) -> (f64, f64) {
        let r = (-self.rate * dt_s).exp();
        (
            r * (self.wd_rad_s * dt_s).cos(),
            r * (self.wd_rad_s * dt_s).sin(),
        )
    }
}

/// The end fit: level, continuation over the padding, RMS misfit (`None` when no mode was
/// fitted) and warnings (with numbers) about what could not be fitted.
#[derive(Debug, Clone)]
struct EndFit {
    level: f64,
    continuation: Vec<f64>,
    misfit: Option<f64>,
    warnings: Vec<String>,
}

impl EndFit {
    fn level(tail: &[f64], extension: usize, warnings: Vec<String>) -> EndFit {
        let level = tail.iter().sum::<f64>() / tail.len() as f64;
        EndFit {
            level,
            continuation: vec![level; extension],
            misfit: None,
            warnings,
        }
    }
}

/// The basis functions of the modes that a tail sampled every `dt_s` over `span_s` can
/// resolve (below its Nyquist frequency, not died out within it), and a warning for the
/// modes above the Nyquist frequency.
fn free_basis(modes: &[FreeMode], dt_s: f64, span_s: f64) -> (Vec<Basis>, Option<String>) {
    let mut basis = Vec::new();
    let mut aliased: Vec<f64> = Vec::new();
    let alive = |rate: f64| rate * span_s <= MAX_DECAY_OVER_SEGMENT;
    for mode in modes {
        let (zeta, w) = (mode.zeta, mode.omega_rad_s);
        if zeta < 1.0 {
            let (rate, wd) = (zeta * w, w * (1.0 - zeta * zeta).sqrt());
            if wd * dt_s >= std::f64::consts::PI {
                aliased.push(w / (2.0 * std::f64::consts::PI));
            } else if alive(rate) {
                basis.push(Basis { rate, wd_rad_s: wd });
            }
        } else {
            // Overdamped: e^{−s τ} for s = ω(ζ ∓ √(ζ² − 1)); a critically damped pair
            // merges into one.
            let root = (zeta * zeta - 1.0).sqrt();
            let rates = [w * (zeta - root), w * (zeta + root)];
            let count = if root < 1e-6 { 1 } else { 2 };
            for &rate in rates.iter().take(count).filter(|&&s| alive(s)) {
                basis.push(Basis {
                    rate,
                    wd_rad_s: 0.0,
                });
            }
        }
    }
    let warning = (!aliased.is_empty()).then(|| {
        format!(
            "{} mode(s) of the band, from {:.2} Hz, lie above the record's Nyquist frequency {:.2} Hz and are left out of the end fit",
            aliased.len(),
            aliased.iter().copied().fold(f64::INFINITY, f64::min),
            0.5 / dt_s
        )
    });
    (basis, warning)
}

/// Least-squares fit of `c + Σ` the modes' free responses (each as in [`Basis`], unit at
/// the last sample) to `tail` (every `stride`-th sample of the record up to its last,
/// samples `dt_s` apart), continued over `extension` samples past the end: the fit of
/// one tail by its [`EndBasis`].
#[cfg(test)]
fn fit_free_decay(
    tail: &[f64],
    dt_s: f64,
    stride: usize,
    modes: &[FreeMode],
    extension: usize,
) -> EndFit {
    EndBasis::new(tail.len(), dt_s, stride, modes, extension).fit(tail)
}

/// The free-decay fit of tails of `rows` samples, made once for every output and record
/// of that shape: the basis functions of the modes (built by recurrence, a complex
/// rotation per step, backwards from the end), their column-pivoted thin QR on
/// unit-norm columns (dependent columns dropped), and each function continued past the
/// end until negligible.
///
/// Bounded: a mode that died out within the tail, or lies above the tail's Nyquist
/// frequency, is not fitted, and a fit whose continuation leaves the tail's range falls
/// back to the tail's mean level, with a warning.
#[derive(Debug)]
pub(crate) struct EndBasis {
    basis: Vec<Basis>,
    /// What could not be fitted, said on every fit.
    warnings: Vec<String>,
    /// The record's sampling step.
    dt_s: f64,
    /// How many samples past the record's end are continued.
    extension: usize,
    /// `None`: the level alone (no basis function left, or too few rows).
    fit: Option<EndFitPlan>,
}

#[derive(Debug)]
struct EndFitPlan {
    a: faer::Mat<f64>,
    /// `None`: the basis is not finite (every fit falls back, with a warning).
    solver: Option<LeastSquares>,
}

impl EndBasis {
    fn new(rows: usize, dt_s: f64, stride: usize, modes: &[FreeMode], extension: usize) -> Self {
        let dt_fit_s = dt_s * stride as f64;
        let (basis, aliased) =
            free_basis(modes, dt_fit_s, rows.saturating_sub(1) as f64 * dt_fit_s);
        let warnings: Vec<String> = aliased.into_iter().collect();
        let columns = 1 + basis.iter().map(|b| b.columns()).sum::<usize>();
        let fit = (!basis.is_empty() && rows > columns).then(|| {
            let mut a = faer::Mat::<f64>::zeros(rows, columns);
            a.col_mut(0).fill(1.0);
            let mut c = 1;
            for b in &basis {
                // z⁻¹ per step backwards.
                let (back_re, back_im) = b.step(-dt_fit_s);
                let (mut w_re, mut w_im) = (1.0, 0.0);
                for n in (0..rows).rev() {
                    a[(n, c)] = w_re;
                    if b.columns() == 2 {
                        a[(n, c + 1)] = w_im;
                    }
                    (w_re, w_im) = (
                        w_re * back_re - w_im * back_im,
                        w_re * back_im + w_im * back_re,
                    );
                }
                c += b.columns();
            }
            EndFitPlan {
                solver: LeastSquares::new(&a),
                a,
            }
        });
        EndBasis {
            basis,
            warnings,
            dt_s,
            extension,
            fit,
        }
    }

    /// The least-squares coefficients of `tail` (the constant first, then each basis
    /// function's); `None` without a fit by modes (the level alone) or when the fit is
    /// not finite.
    fn coefficients(&self, tail: &[f64]) -> Option<Vec<f64>> {
        self.fit.as_ref()?.solver.as_ref()?.solve(tail)
    }

    fn fit(&self, tail: &[f64]) -> EndFit {
        let mut warnings = self.warnings.clone();
        let Some(plan) = &self.fit else {
            return EndFit::level(tail, self.extension, warnings);
        };
        let Some(coefficients) = self.coefficients(tail) else {
            warnings.push("the free-decay fit of the record's end failed (non-finite); continued at its final mean level".into());
            return EndFit::level(tail, self.extension, warnings);
        };
        let rows = tail.len();
        let fitted = &plan.a * faer::ColRef::from_slice(&coefficients);
        let misfit = (tail
            .iter()
            .zip(fitted.iter())
            .map(|(y, f)| (y - f).powi(2))
            .sum::<f64>()
            / rows as f64)
            .sqrt();
        let continuation = self.continue_fit(&coefficients);
        let (low, high) = tail
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                (l.min(v), h.max(v))
            });
        let mid = 0.5 * (low + high);
        let allowed = MAX_CONTINUATION_GROWTH * (0.5 * (high - low)).max(f64::MIN_POSITIVE);
        let worst = continuation
            .iter()
            .fold(0.0f64, |m, v| m.max((v - mid).abs()));
        if !(worst <= allowed && misfit.is_finite()) {
            warnings.push(format!(
                "the free-decay fit of the record's end cannot be trusted (its continuation reaches {worst:.3e} from the tail's mid-level, {:.0}× the tail's half-range {:.3e}); continued at its final mean level instead",
                worst / (0.5 * (high - low)),
                0.5 * (high - low)
            ));
            return EndFit::level(tail, self.extension, warnings);
        }
        EndFit {
            level: coefficients[0],
            continuation,
            misfit: Some(misfit),
            warnings,
        }
    }

    /// The fitted response past the end: `c + Σ` coefficient × basis function, each
    /// function advanced by its recurrence until it is negligible. (Computed per fit,
    /// not kept with the plan: kept, the lightly damped modes of a long record at a
    /// high rate cost 16 bytes per sample per function, 2.5 GB at 1.5 × 10⁶ samples.)
    fn continue_fit(&self, coefficients: &[f64]) -> Vec<f64> {
        let mut continuation = vec![coefficients[0]; self.extension];
        let mut c = 1;
        for b in &self.basis {
            let ca = coefficients[c];
            let cb = if b.columns() == 2 {
                coefficients[c + 1]
            } else {
                0.0
            };
            let (re, im) = b.step(self.dt_s);
            let (mut w_re, mut w_im) = (re, im);
            for v in continuation.iter_mut() {
                *v += ca * w_re + cb * w_im;
                (w_re, w_im) = (w_re * re - w_im * im, w_re * im + w_im * re);
                if w_re.abs() + w_im.abs() < NEGLIGIBLE {
                    break;
                }
            }
            c += b.columns();
        }
        continuation
    }
}

/// The basic least-squares solution of `a x ≈ b` by a column-pivoted QR of `a` with
/// unit-norm columns; columns dependent on the others (pivot below
/// [`RANK_TOLERANCE`]) get zero. Factored once, solved for many `b`.
#[derive(Debug)]
struct LeastSquares {
    scale: Vec<f64>,
    q: faer::Mat<f64>,
    r: faer::Mat<f64>,
    rank: usize,
    /// `a P = Q R`: the k-th pivoted column is column `forward[k]` of `a`.
    forward: Vec<usize>,
}

impl LeastSquares {
    /// `None` when a column is zero or not finite.
    fn new(a: &faer::Mat<f64>) -> Option<LeastSquares> {
        let columns = a.ncols();
        let scale: Vec<f64> = (0..columns).map(|j| a.col(j).norm_l2()).collect();
        if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return None;
        }
        let scaled = faer::Mat::from_fn(a.nrows(), columns, |i, j| a[(i, j)] / scale[j]);
        let qr = scaled.col_piv_qr();
        let q = qr.compute_thin_Q();
        let r = qr.thin_R().to_owned();
        let largest = r[(0, 0)].abs();
        let rank = (0..columns)
            .take_while(|&k| r[(k, k)].abs() > RANK_TOLERANCE * largest)
            .count();
        let forward = qr.P().arrays().0.to_vec();
        Some(LeastSquares {
            scale,
            q,
            r,
            rank,
            forward,
        })
    }

    /// `None` when the solution is not finite.
    fn solve(&self, b: &[f64]) -> Option<Vec<f64>> {
        let (r, rank) = (&self.r, self.rank);
        let columns = self.scale.len();
        let qtb = self.q.transpose() * faer::ColRef::from_slice(b);
        // Back substitution on the leading rank × rank block.
        let mut y = vec![0.0; columns];
        for k in (0..rank).rev() {
            let sum: f64 = (k + 1..rank).map(|j| r[(k, j)] * y[j]).sum();
            y[k] = (qtb[k] - sum) / r[(k, k)];
        }
        let mut x = vec![0.0; columns];
        for (k, &j) in self.forward.iter().enumerate() {
            x[j] = y[k] / self.scale[j];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// Measured against re-predicted first output (bias included), the recovered torque
/// with its ±1σ band, and that band where it can be seen ([`band_panel`]).
fn plot_recovery(
    recovery: &Recovery,
    title: &str,
    figure: crate::plot::FigureFile<'_>,
) -> Result<(), crate::plot::PlotError> {
    use crate::plot::{plot_time_panels, TimePanel, Trace};
    let n = recovery.times_ns.len();
    let times: Vec<f64> = (0..n).map(|k| recovery.time_s(k)).collect();
    let std = recovery.deconvolution.forcing_std;
    let band = vec![std; n];
    let trace = |label: &str, values| Trace::new(label, &times, values);
    let output = recovery.primary();
    let panels = [
        TimePanel {
            title: format!(
                "{title}: {} measured and re-predicted (onset {:.4} s)",
                output.label(),
                recovery.onset_s()
            ),
            y_label: format!("{}, {}", output.quantity, output.display_unit()),
            traces: vec![
                trace("measured", &output.measured),
                trace("re-predicted", &output.predicted),
            ],
        },
        TimePanel {
            title: format!(
                "{title}: torque at joint {} (±1σ = {std:.0} {})",
                recovery.input_joint,
                recovery.units.torque_display()
            ),
            y_label: format!("torque change, {}", recovery.units.torque_display()),
            traces: vec![Trace {
                band: Some(&band),
                ..trace("recovered", &recovery.torque)
            }],
        },
        band_panel(recovery, &times, &band, None),
    ];
    plot_time_panels(figure, &panels)
}

/// The panel that shows the recovered torque's ±1σ band (`band`, at each of `times`)
/// at a scale where it can be seen, next to a torque step that dwarfs it: given the
/// recovery's error against the true torque, that error in the band; otherwise the
/// recovered torque over the last 40 % of the record, after the step.
pub(crate) fn band_panel<'a>(
    recovery: &'a Recovery,
    times: &'a [f64],
    band: &'a [f64],
    error: Option<&'a [f64]>,
) -> crate::plot::TimePanel<'a> {
    use crate::plot::{TimePanel, Trace};
    let input = recovery.input_joint;
    let std = recovery.deconvolution.forcing_std;
    let unit = recovery.units.torque_display();
    match error {
        Some(error) => TimePanel {
            title: format!("error of the torque at joint {input}, ±1σ = {std:.0} {unit}"),
            y_label: format!("recovered − true torque, {unit}"),
            traces: vec![Trace {
                band: Some(band),
                ..Trace::new("recovered − true", times, error)
            }],
        },
        None => {
            let from = times.len().min(band.len()) * 3 / 5;
            TimePanel {
                title: format!(
                    "torque at joint {input} after the step (last 40 %), ±1σ = {std:.0} {unit}"
                ),
                y_label: format!("torque change, {unit}"),
                traces: vec![Trace {
                    band: Some(&band[from..]),
                    ..Trace::new("recovered", &times[from..], &recovery.torque[from..])
                }],
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: a free decay of known level, amplitudes and phases (closed form, direct
    /// `exp`/`cos`), sampled past the record's end for the continuation.
    fn known_decay(modes: &[FreeMode], dt_s: f64, n: usize, extension: usize) -> Vec<f64> {
        (0..n + extension)
            .map(|k| {
                let t = k as f64 * dt_s;
                modes.iter().enumerate().fold(0.37, |sum, (i, m)| {
                    let amplitude = 0.2 / (i + 1) as f64;
                    let phase = 0.3 + i as f64;
                    if m.zeta < 1.0 {
                        let wd = m.omega_rad_s * (1.0 - m.zeta * m.zeta).sqrt();
                        sum + amplitude
                            * (-m.zeta * m.omega_rad_s * t).exp()
                            * (wd * t + phase).cos()
                    } else {
                        let root = (m.zeta * m.zeta - 1.0).sqrt();
                        let slow = m.omega_rad_s * (m.zeta - root);
                        sum + amplitude * (-slow * t).exp()
                    }
                })
            })
            .collect()
    }

    fn ranger_like(zeta: f64) -> Vec<FreeMode> {
        [12.57, 34.56, 55.27, 67.54]
            .iter()
            .map(|f| FreeMode {
                zeta,
                omega_rad_s: 2.0 * std::f64::consts::PI * f,
            })
            .collect()
    }

    #[test]
    fn recurrence_fit_recovers_a_known_free_decay() {
        let modes = ranger_like(0.02);
        let (dt, n, extension) = (1.0 / 4000.0, 1500, 3000);
        let truth = known_decay(&modes, dt, n, extension);
        for stride in [1, 3] {
            let tail: Vec<f64> = truth[..n]
                .iter()
                .rev()
                .step_by(stride)
                .rev()
                .copied()
                .collect();
            let fit = fit_free_decay(&tail, dt, stride, &modes, extension);
            assert!(
                (fit.level - 0.37).abs() < 1e-9,
                "stride {stride}: {}",
                fit.level
            );
            assert!(fit.misfit.unwrap() < 1e-10, "{:?}", fit.misfit);
            let worst = fit
                .continuation
                .iter()
                .zip(&truth[n..])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                worst < 1e-9,
                "stride {stride}: continuation off by {worst:e}"
            );
            assert!(fit.warnings.is_empty(), "{:?}", fit.warnings);
        }
    }

    #[test]
    fn overdamped_modes_are_fitted_by_their_exponentials() {
        let modes = ranger_like(3.0);
        // The tail is the last third after the onset, as `prepare` takes it.
        let (dt, n, extension) = (1.0 / 4000.0, 3600, 500);
        let truth = known_decay(&modes, dt, n, extension);
        let fit = fit_free_decay(&truth[2 * n / 3..n], dt, 1, &modes, extension);
        assert!(fit.misfit.unwrap() < 1e-9, "{:?}", fit.misfit);
        let worst = fit
            .continuation
            .iter()
            .zip(&truth[n..])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-8, "{worst:e}");
    }

    #[test]
    fn modes_that_died_out_or_alias_are_left_out_and_nothing_overflows() {
        // 8192 samples at 100 Hz: ζω·T ≈ 1000 for the fastest mode, whose basis grown back
        // over the tail from its end overflowed.
        let modes = ranger_like(0.05);
        let tail: Vec<f64> = (0..8192)
            .map(|k| 0.5 + 1e-3 * ((k * 7919) % 13) as f64)
            .collect();
        let fit = fit_free_decay(&tail, 0.01, 1, &modes, 20_000);
        assert!(fit.level.is_finite() && fit.continuation.iter().all(|v| v.is_finite()));
        assert!(
            fit.warnings.iter().any(|w| w.contains("Nyquist")),
            "{:?}",
            fit.warnings
        );
        // At 1 Hz every mode aliases: the level alone.
        let fit = fit_free_decay(&tail[..200], 1.0, 1, &modes, 100);
        assert!(fit.misfit.is_none());
        let mean = tail[..200].iter().sum::<f64>() / 200.0;
        assert!((fit.level - mean).abs() < 1e-12);
    }

    #[test]
    fn an_untrustworthy_fit_falls_back_to_the_level_with_numbers() {
        // Too short a tail for the modes: near-dependent columns, a wild continuation.
        let modes = ranger_like(0.001);
        let tail: Vec<f64> = (0..40).map(|k| ((k * 31) % 7) as f64 - 3.0).collect();
        let fit = fit_free_decay(&tail, 1e-6, 1, &modes, 200_000);
        let mean = tail.iter().sum::<f64>() / 40.0;
        assert!((fit.level - mean).abs() < 1e-12, "{}", fit.level);
        assert!(
            fit.warnings.iter().any(|w| w.contains("cannot be trusted")),
            "{:?}",
            fit.warnings
        );
    }

    /// White normal noise of deviation `sigma` (seeded) on `truth`.
    fn noisy(truth: &[f64], sigma: f64, seed: u64) -> Vec<f64> {
        use rand::SeedableRng;
        use rand_distr::{Distribution as _, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        truth
            .iter()
            .map(|t| {
                let z: f64 = StandardNormal.sample(&mut rng);
                t + sigma * z
            })
            .collect()
    }

    /// Oracle: a steady torque of −10,000 held for 20,000 samples under white noise of
    /// σ = 400. The largest of 20,000 normal values is about 3.9σ (√(2 ln n) = 4.45σ
    /// bounds it), so the peak is ~1,600 too large: warned, with the lift and the level.
    #[test]
    fn a_steady_torque_under_noise_warns_that_its_peak_is_lifted() {
        for seed in 1..=3 {
            let torque = noisy(&vec![-10_000.0; 20_000], 400.0, seed);
            let peak = torque.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
            let warning = peak_lift_warning(&torque, 400.0, 1.0, 1e-3, "in·lb")
                .expect("a lifted peak is warned about");
            let number_after = |words: &str| -> f64 {
                let at = warning.find(words).unwrap() + words.len();
                let rest = &warning[at..];
                rest[..rest.find(' ').unwrap()].parse().unwrap()
            };
            let lift = number_after("largest of so many by about ");
            let lifted = peak - 10_000.0;
            assert!(
                lifted > 0.7 * lift && lifted < 1.1 * lift,
                "seed {seed}: lifted {lifted} against {lift}: {warning}"
            );
            let mean = number_after("the torque averages ");
            assert!((mean + 10_000.0).abs() < 20.0, "seed {seed}: {warning}");
        }
    }

    /// A short pulse under the same noise: only a few values lie near its peak, the
    /// lift is under 2σ and nothing is said; nor for a quiet record's steady torque.
    #[test]
    fn a_pulse_or_a_quiet_record_has_no_lift_warning() {
        let pulse: Vec<f64> = (0..20_000)
            .map(|k| 10_000.0 * (1.0 - (k as f64 - 5_000.0).abs() / 5.0).max(0.0))
            .collect();
        assert_eq!(
            peak_lift_warning(&noisy(&pulse, 400.0, 4), 400.0, 1.0, 1e-3, "in·lb"),
            None
        );
        let steady = noisy(&vec![12_600.0; 20_000], 4.5, 5);
        assert_eq!(peak_lift_warning(&steady, 4.5, 1.0, 1e-3, "in·lb"), None);
    }
}
