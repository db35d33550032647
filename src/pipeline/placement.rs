//! Where to put flight sensors (`beco sensors`): for every candidate accelerometer joint
//! and strain-gauged spring, the error the recovered input torque is expected to have,
//! what each in-band mode shows the sensor and how far the sensor sits from the mode's
//! nodal points; the best single sensor, pair and set.
//!
//! The prediction runs the recovery chain itself ([`Recoverer::recover_expected`]) on
//! a noise-free record of the model's response to the synthetic BECO torque
//! ([`crate::synth::flight_torque`], the one `beco synth` applies): the torque it
//! recovers is the regularization's bias, and the noise, white at the given SNR against
//! each output's own RMS as `beco synth` adds it, enters through the regularized
//! inverse in closed form (`forcing_std`), with λ chosen by the same criterion on the
//! expected data. The predicted error is the band-L2 relative error
//! `√(‖T̂₀ − T_band‖² + m·σ_T²) / ‖T_band‖` ([`crate::signal::relative_band_error`]'s
//! measure, `m` recorded samples).
//!
//! A vehicle other than the model (the Monte Carlo's, the model floor's) is predicted
//! in the in-band form ([`Predictor::predict_vehicle`]): no record is made or
//! transformed. On the plan's in-band bins its noise-free data is the model's prepared
//! spectrum plus `(H_vehicle − H_model)·T̃` (`T̃` the BECO torque held at its last value
//! and rolled off as a record's end is continued, `H_vehicle` from the vehicle's modes
//! through [`Frf::eval_grid`]); λ is chosen by the same criterion on those bins
//! (GCV: the nearest minimum downhill from the model's λ at that place,
//! [`InBand::expected`]) with the vehicle's own noise level (set against the RMS of its
//! own record, from its modes' first-order-hold transient: `output_rms`) and the model's
//! record's residual outside the band with that noise; the error is summed
//! over the recorded samples from one short inverse transform of the band (every
//! `step`-th sample, the band's top at most 0.4 of that rate, so the squared error
//! aliases nothing). Where the
//! vehicle's record still rings at its end (a mode damped less than the model's), the
//! chain continues it with a fit of the model's modes, not as the vehicle rings on: that
//! difference is added to the vehicle's data in closed form (`continuation`:
//! `EndCorrection`), mode by mode from each mode's free decay at the record's end.
//! The nominal figures, the sets and the flown channels are the chain's own (above).
//!
//! Sets are chosen by error, not by a proxy: the best pair is searched exhaustively
//! among the [`PAIR_POOL`] best single sensors, the best set of `N` by greedy forward
//! selection (start from the best single sensor, add the one that lowers the predicted
//! error most).

mod continuation;

use super::recover::{Outputs, Recoverer, RecoveryOptions};
use super::PipelineError;
use crate::flight::{Channel, FlightMetadata, FlightRecord};
use crate::modal::{self, ModalPlan, Modes};
use crate::model::{JointId, Model, Sensor, SensorKind};
use crate::response::{modal_damping, Frf, ModeStep, Output, SpringRef, TransientPlan, Truncation};
use crate::signal::deconvolve::{BandForcing, DeconvolutionPlan, InBand, Lambda};
use crate::signal::{band_limited_step, RealFft};
use crate::units::TorqueUnit;
use crate::update::Distribution;
use continuation::EndCorrection;
use faer::linalg::matmul::matmul;
use faer::{c64, Accum, Mat, MatRef, Par};
use std::sync::Arc;

/// How many of the best single sensors the best pair is searched among.
pub const PAIR_POOL: usize = 16;

/// Which places are candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Candidates {
    /// An accelerometer (a diametral pair: lateral motion cancels) at every joint with
    /// inertia.
    Joints,
    /// A strain-gauge bridge on every spring.
    Springs,
    /// Both.
    All,
}

/// The record the prediction is made for, and the recovery's settings.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlacementOptions {
    /// Where the torque acts (point name or joint id).
    pub input: String,
    /// Band of the recovered torque, Hz.
    pub band_hz: (f64, f64),
    /// Signal-to-noise ratio of every sensor, dB (torsional RMS over noise RMS).
    pub snr_db: f64,
    pub candidates: Candidates,
    /// Size of the best set.
    pub count: usize,
    pub sample_rate_hz: f64,
    pub duration_s: f64,
    pub onset_s: f64,
    /// Seed of the BECO torque ([`crate::synth::flight_torque`]) and of the Monte Carlo.
    pub seed: u64,
    /// Vehicles drawn from the spec's `[uncertainty]` (its `[update]` posterior where it
    /// has one); 0: none.
    pub monte_carlo: usize,
    #[serde(skip)]
    pub lambda: Lambda,
}

impl Default for PlacementOptions {
    fn default() -> Self {
        let record = crate::synth::SynthOptions::default();
        PlacementOptions {
            input: "gimbal_block".into(),
            band_hz: (0.0, 200.0),
            snr_db: record.snr_db,
            candidates: Candidates::All,
            count: 3,
            sample_rate_hz: record.sample_rate_hz,
            duration_s: record.duration_s,
            onset_s: record.onset_s,
            seed: record.seed,
            monte_carlo: 0,
            lambda: Lambda::Gcv,
        }
    }
}

/// Where a sensor is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Place {
    /// An accelerometer pair giving a joint's angular acceleration.
    Accelerometer { joint: JointId },
    /// A strain-gauge bridge on a spring, reading `k·(θa − θb)`.
    Strain { spring: [JointId; 2] },
}

impl Place {
    /// `acc 43`, `sg 43-44`.
    pub fn label(&self) -> String {
        match self {
            Place::Accelerometer { joint } => format!("acc {joint}"),
            Place::Strain { spring: [a, b] } => format!("sg {a}-{b}"),
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Place::Accelerometer { .. } => "accelerometer",
            Place::Strain { .. } => "strain",
        }
    }
}

/// A candidate and what is predicted for it alone.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CandidateResult {
    pub place: Place,
    /// Station (a spring's: the middle of its joints'), in the spec's station unit.
    pub station: f64,
    /// Where along the vehicle: 0 on the main line ([`crate::plot::main_line`]), else
    /// the branch (from 1) off it; stations run monotone along each, not across them.
    pub branch: usize,
    /// Predicted band-L2 relative error of the recovered torque.
    pub predicted_error: f64,
    /// Its regularization (and end-treatment) part, and its noise part
    /// (`predicted² = bias² + noise²`).
    pub bias_error: f64,
    pub noise_error: f64,
    /// λ relative to `max |H|²` that the criterion takes on the expected data.
    pub lambda_relative: f64,
    /// Per in-band elastic mode: the sensor's modal coefficient (`φ_j`, or
    /// `k·(φ_a − φ_b)`, per unit generalized mass).
    pub modal_amplitude: Vec<f64>,
    /// Per in-band elastic mode: distance in station to the mode's nearest nodal point
    /// on the main line (`None`: the mode has none there).
    pub node_distance: Vec<Option<f64>>,
    /// Over the Monte Carlo's vehicles (records of each, recovered with the model).
    pub robustness: Option<Robustness>,
}

/// The spread of a predicted error over vehicles drawn from the model's uncertainty.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Robustness {
    pub p5: f64,
    pub median: f64,
    pub p95: f64,
    pub worst: f64,
}

impl Robustness {
    fn of(mut values: Vec<f64>) -> Robustness {
        values.sort_by(f64::total_cmp);
        let at = |q: f64| {
            values[((q * (values.len() - 1) as f64).round() as usize).min(values.len() - 1)]
        };
        Robustness {
            p5: at(0.05),
            median: at(0.5),
            p95: at(0.95),
            worst: values[values.len() - 1],
        }
    }
}

/// How far a nodal point moves when one uncertain parameter moves by its 1σ.
#[derive(Debug, Clone, serde::Serialize)]
pub struct NodeShift {
    /// The parameter (`k 44-45`, `I 45`).
    pub parameter: String,
    /// Per nodal point of the mode: its shift in station for +1σ (central difference
    /// of the station against the parameter's logarithm, times σ); `None` where the
    /// node is not found again.
    pub shift_per_sigma: Vec<Option<f64>>,
}

/// An elastic mode inside the band.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BandMode {
    /// Elastic mode number, from 1.
    pub number: usize,
    pub frequency_hz: f64,
    /// Stations of its nodal points on the main line (linear between joints).
    pub nodes: Vec<f64>,
    /// The nodes' sensitivity to each uncertain stiffness and inertia of the spec.
    pub node_shifts: Vec<NodeShift>,
}

/// A set of sensors and its predicted error.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SensorSet {
    /// Indices into [`Placement::candidates`].
    pub members: Vec<usize>,
    pub predicted_error: f64,
}

/// The spec's own sensors (the flown channels), predicted as they are.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlownSet {
    /// The sensors' names.
    pub sensors: Vec<String>,
    pub places: Vec<Place>,
    pub stations: Vec<f64>,
    pub predicted_error: f64,
}

/// The placement study of one model.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Placement {
    pub options: PlacementOptions,
    pub station_unit: &'static str,
    pub modes: Vec<BandMode>,
    pub candidates: Vec<CandidateResult>,
    pub best_single: usize,
    pub best_pair: Option<SensorSet>,
    pub best_set: SensorSet,
    /// How the sets were chosen.
    pub method: String,
    /// The spec's sensors, when it has some.
    pub flown: Option<FlownSet>,
    /// The best single sensor's error over vehicles drawn from the spec's model
    /// uncertainty (the Monte Carlo's, or [`FLOOR_VEHICLES`] drawn for this when none
    /// was asked for); `None` when the spec has no `[uncertainty]`.
    pub model_floor: Option<ModelFloor>,
    /// What the numbers do not include, with numbers.
    pub warnings: Vec<String>,
}

/// The error of one place over vehicles drawn from the model's uncertainty, the floor
/// under the nominal prediction that a better SNR cannot lower.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelFloor {
    pub place: Place,
    pub vehicles: usize,
    pub nominal: f64,
    pub spread: Robustness,
}

/// Vehicles drawn for the model floor when no Monte Carlo was asked for.
pub const FLOOR_VEHICLES: usize = 16;
/// The nominal prediction is flagged when the model floor's median exceeds it by this
/// factor.
const FLOOR_RATIO: f64 = 1.25;

/// Predicts the recovery error of sets of sensors on one model. The chain is
/// [`Recoverer::recover_expected`]'s, planned once: one recoverer reads every place (its
/// transfer functions on the FFT grid computed once), a set's deconvolution is that
/// plan's [`DeconvolutionPlan::subset`], and each place's noise-free output is prepared
/// (bias, end continued) and transformed once per vehicle. The records are those of
/// [`Predictor::with_truth`]'s vehicle, replaced by [`Predictor::set_truth`]. Other
/// vehicles, one sensor at a time, are predicted in the in-band form from the model's
/// own records ([`Predictor::predict_vehicle`]; a Monte Carlo draws many,
/// [`Predictor::over_vehicles`]).
pub struct Predictor {
    model: Model,
    options: PlacementOptions,
    places: Vec<Place>,
    /// The recoverer of every place, accelerometers first.
    all: Recoverer,
    /// Per place, its output in `all`.
    output_index: Vec<usize>,
    truth: Truth,
    /// The model's own records in the in-band form, for other vehicles.
    band: BandForm,
}

/// The in-band form of every place (see the module's doc), made from the model's own
/// noise-free records.
struct BandForm {
    /// The frequencies of the plan's in-band bins (every place's are among them), Hz.
    frequency_hz: Vec<f64>,
    /// The BECO torque at the recorded samples, and their step, s.
    recorded_torque: Vec<f64>,
    dt_s: f64,
    /// The torque `T̃` on those bins.
    torque: Vec<c64>,
    places: Vec<BandPlace>,
    recorded: usize,
    /// The error is summed over every `step`-th recorded sample (times `step`).
    step: usize,
    /// The inverse transform of `plan.len() / step` samples.
    inverse: RealFft,
    /// The band-limited truth at every `step`-th recorded sample, and its energy over
    /// every recorded sample.
    truth: Vec<f64>,
    truth_energy: f64,
    /// The chain's end continuation against each vehicle's own ([`EndCorrection`]);
    /// `None` where the chain does not fit the end by modes.
    end: Option<EndCorrection>,
}

/// One place's one-output plan and the model's record there, on the plan's bins.
struct BandPlace {
    plan: DeconvolutionPlan,
    /// The plan's in-band problem with the residual outside the band and the noise
    /// level of the model's record.
    problem: InBand,
    /// Per in-band bin of `plan`, its index in [`BandForm::frequency_hz`].
    at: Vec<usize>,
    /// The model's prepared record's spectrum less its own share of the end correction
    /// and less the model's FRF times `T̃`: a vehicle's data is this plus its own FRF
    /// times `T̃` and its own share.
    offset: Vec<c64>,
    /// The λ of the model's record.
    lambda_relative: f64,
    /// The RMS of the model's record, and its noise's.
    rms: f64,
    noise_rms: f64,
    /// The residual outside the band of the model's record without noise, and that of
    /// white noise of unit variance: a vehicle's is the first plus the second times its
    /// noise's variance.
    outside_signal: f64,
    outside_per_variance: f64,
}

/// A mode's ringing at the record's end is left out of a place's end correction below
/// this fraction of the place's RMS (on Ranger at 1e-3 no predicted error moves in its
/// fourth digit).
const END_FLOOR: f64 = 1e-4;

/// A vehicle's noise-free output at every place, as the deconvolution takes it, and
/// the torque as the measure takes it.
struct Truth {
    /// Per place, the half spectrum of its prepared output.
    spectra: Vec<Vec<c64>>,
    rms: Vec<f64>,
    truth_band: Vec<f64>,
    recorded: usize,
    plan: Arc<DeconvolutionPlan>,
}

impl Predictor {
    /// Simulates the model's response to the BECO torque at every candidate place.
    pub fn new(
        model: &Model,
        options: &PlacementOptions,
        places: Vec<Place>,
    ) -> Result<Predictor, PipelineError> {
        Self::with_truth(model, model, options, places)
    }

    /// As [`Self::new`], for a vehicle that is not the model: the records are the
    /// response of `truth` (same joints and springs, other values), the recovery is made
    /// with `model`, so the prediction carries the model's error as well.
    pub fn with_truth(
        model: &Model,
        truth: &Model,
        options: &PlacementOptions,
        places: Vec<Place>,
    ) -> Result<Predictor, PipelineError> {
        check_options(model, options)?;
        let mut order: Vec<usize> = (0..places.len()).collect();
        order.sort_by_key(|&c| matches!(places[c], Place::Strain { .. }));
        let mut output_index = vec![0; places.len()];
        for (i, &c) in order.iter().enumerate() {
            output_index[c] = i;
        }
        let sensors: Vec<Sensor> = order
            .iter()
            .map(|&c| sensor_at(model, &places[c]))
            .collect();
        let recovery = RecoveryOptions {
            input: options.input.clone(),
            output: "all".into(),
            lambda: options.lambda,
            band_hz: options.band_hz,
        };
        let all = Recoverer::new(&model.with_sensors(sensors)?, recovery)?
            .with_outputs(Outputs::Named(vec!["all".into()]))?;
        let own = Truth::of(&all, model, model, options, &places)?;
        let band = BandForm::new(&own, options, &output_index, &all, model, &places)?;
        let truth = if std::ptr::eq(model, truth) {
            own
        } else {
            Truth::of(&all, model, truth, options, &places)?
        };
        Ok(Predictor {
            model: model.clone(),
            options: options.clone(),
            places,
            all,
            output_index,
            truth,
            band,
        })
    }

    /// Predictions from now on for records of `truth`.
    pub fn set_truth(&mut self, truth: &Model) -> Result<(), PipelineError> {
        self.truth = Truth::of(&self.all, &self.model, truth, &self.options, &self.places)?;
        Ok(())
    }

    /// The predicted (total, bias, noise, λ) of recovering with the sensors at
    /// `members` (indices into the places), each output's noise `rms / 10^(SNR/20)`
    /// over `√count` for `count` sensors on it.
    pub fn predict(&self, members: &[usize], count: &[usize]) -> Result<Prediction, PipelineError> {
        self.predict_on(&self.truth, members, count)
    }

    /// The predicted error of one sensor at each place of `which` (indices into the
    /// places) for records of `vehicles` vehicles drawn (seeded by the options' seed)
    /// from `distribution`, recovered with the model, in the in-band form: per place,
    /// one error per vehicle, in the order drawn. Vehicles run in parallel, each
    /// worker's modes from one [`ModalPlan`]; the numbers do not depend on the thread
    /// count.
    pub fn over_vehicles(
        &self,
        distribution: &Distribution,
        vehicles: usize,
        which: &[usize],
    ) -> Result<Vec<Vec<f64>>, PipelineError> {
        use rayon::prelude::*;
        let per_vehicle = distribution
            .sample(vehicles, self.options.seed)
            .into_par_iter()
            .map_init(
                || (ModalPlan::new(&self.model).ok(), BandScratch::default()),
                |(plan, scratch), theta| -> Result<Vec<f64>, PipelineError> {
                    let vehicle = distribution.model_at(&theta)?;
                    let modes = match plan {
                        Some(plan) => plan.solve_model(&vehicle)?.clone(),
                        None => modal::solve(&vehicle)?,
                    };
                    self.vehicle_errors(&vehicle, &modes, which, scratch)
                },
            )
            .collect::<Result<Vec<_>, PipelineError>>()?;
        Ok((0..which.len())
            .map(|s| per_vehicle.iter().map(|v| v[s]).collect())
            .collect())
    }

    /// The predicted error of one sensor at each place of `which` for records of
    /// `vehicle` (same joints and springs as the model, other values) recovered with
    /// the model, in the in-band form (see the module's doc).
    pub fn predict_vehicle(
        &self,
        vehicle: &Model,
        which: &[usize],
    ) -> Result<Vec<f64>, PipelineError> {
        self.vehicle_errors(
            vehicle,
            &modal::solve(vehicle)?,
            which,
            &mut BandScratch::default(),
        )
    }

    fn vehicle_errors(
        &self,
        vehicle: &Model,
        modes: &Modes,
        which: &[usize],
        scratch: &mut BandScratch,
    ) -> Result<Vec<f64>, PipelineError> {
        check_vehicle(&self.model, vehicle)?;
        let band = &self.band;
        let input = vehicle.resolve_point(&self.options.input)?;
        let places = which
            .iter()
            .map(|&c| {
                band.places.get(c).ok_or_else(|| PipelineError::Record {
                    record: vehicle.origin().to_string(),
                    problem: format!("no place {c} among {}", band.places.len()),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let outputs = which
            .iter()
            .map(|&c| output_of(vehicle, &self.places[c]))
            .collect::<Result<Vec<_>, _>>()?;
        let frfs = outputs
            .iter()
            .map(|&output| Frf::new(vehicle, modes, input, output, vehicle.damping()))
            .collect::<Result<Vec<_>, _>>()?;
        let frf_of = Frf::eval_grid(&frfs, &band.frequency_hz);
        let rms = output_rms(
            vehicle,
            modes,
            input,
            &band.recorded_torque,
            band.dt_s,
            &outputs,
        )?;
        let floors: Vec<f64> = places.iter().map(|p| END_FLOOR * p.rms).collect();
        let ends = match &band.end {
            Some(end) => {
                let decays = end
                    .free_decays(vehicle, modes, input)?
                    .into_iter()
                    .filter(|d| {
                        floors
                            .iter()
                            .zip(&outputs)
                            .any(|(floor, o)| d.size_in(o, modes) >= *floor)
                    })
                    .collect();
                let spectra = end.spectra(
                    decays,
                    outputs.iter().any(|o| matches!(o, Output::Torque(_))),
                    outputs.iter().any(|o| matches!(o, Output::Acceleration(_))),
                );
                let outputs: Vec<&Output> = outputs.iter().collect();
                Some(spectra.corrections(modes, &outputs, &floors))
            }
            None => None,
        };
        places
            .iter()
            .zip(&frf_of)
            .enumerate()
            .map(|(p, (place, h))| {
                let mut data: Vec<c64> = place
                    .at
                    .iter()
                    .zip(&place.offset)
                    .map(|(&i, x)| x + h[i] * band.torque[i])
                    .collect();
                if let Some(ends) = &ends {
                    ends.add(p, &place.at, 1.0, &mut data);
                }
                let forcing = place.vehicle_problem(rms[p])?.expected(
                    &data,
                    self.options.lambda,
                    Some(place.lambda_relative),
                )?;
                Ok(band.error(place, &forcing, scratch))
            })
            .collect()
    }

    fn predict_on(
        &self,
        truth: &Truth,
        members: &[usize],
        count: &[usize],
    ) -> Result<Prediction, PipelineError> {
        // Accelerometers first, as the recoverer of the set would order its outputs.
        let mut order: Vec<usize> = (0..members.len()).collect();
        order.sort_by_key(|&i| matches!(self.places[members[i]], Place::Strain { .. }));
        let outputs: Vec<usize> = order
            .iter()
            .map(|&i| self.output_index[members[i]])
            .collect();
        let plan = truth.plan.subset(&outputs)?;
        let snr = 10f64.powf(self.options.snr_db / 20.0);
        let noise: Vec<f64> = order
            .iter()
            .map(|&i| truth.rms[members[i]] / snr / (count[i] as f64).sqrt())
            .collect();
        let spectra: Vec<&[c64]> = order
            .iter()
            .map(|&i| truth.spectra[members[i]].as_slice())
            .collect();
        let expected =
            plan.expected_forcing(&spectra, truth.recorded, self.options.lambda, &noise)?;
        let norm: f64 = truth.truth_band.iter().map(|t| t * t).sum();
        let bias: f64 = expected
            .forcing
            .iter()
            .zip(&truth.truth_band)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        let m = truth.truth_band.len() as f64;
        let noise_energy = m * expected.forcing_std.powi(2);
        Ok(Prediction {
            error: ((bias + noise_energy) / norm).sqrt(),
            bias_error: (bias / norm).sqrt(),
            noise_error: (noise_energy / norm).sqrt(),
            lambda_relative: expected.lambda_relative,
        })
    }
}

impl Truth {
    /// The response of `truth` at every place, prepared by `all` (the recoverer of
    /// every place on `model`).
    fn of(
        all: &Recoverer,
        model: &Model,
        truth: &Model,
        options: &PlacementOptions,
        places: &[Place],
    ) -> Result<Truth, PipelineError> {
        check_vehicle(model, truth)?;
        let modes = modal::solve(truth)?;
        let input = truth.resolve_point(&options.input)?;
        let dt_s = 1.0 / options.sample_rate_hz;
        let samples = (options.duration_s * options.sample_rate_hz).round() as usize;
        let torque_shape = crate::synth::flight_torque(options.seed, options.onset_s);
        let torque: Vec<f64> = (0..samples)
            .map(|n| torque_shape.sample(n as f64 * dt_s))
            .collect();
        let outputs = places
            .iter()
            .map(|p| output_of(truth, p))
            .collect::<Result<Vec<_>, _>>()?;
        let plan = TransientPlan::new(
            truth,
            &modes,
            truth.damping(),
            dt_s,
            &[input],
            &outputs,
            Truncation::none(),
        )?;
        let response = plan.run(&[&torque])?.values;
        let times_ns: Vec<i64> = (0..samples)
            .map(|n| (n as f64 * dt_s * 1e9).round() as i64)
            .collect();
        let rms = response
            .iter()
            .map(|v| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt())
            .collect();
        let torque_unit = TorqueUnit::of(model.units().system).label();
        let channels = places
            .iter()
            .zip(response)
            .map(|(place, values)| {
                let sensor = sensor_at(model, place);
                let mut channel = Channel::new(sensor.name.clone(), "memory");
                channel.topic = Some(sensor.topic.clone());
                channel.unit = Some(match place {
                    Place::Accelerometer { .. } => "g".into(),
                    Place::Strain { .. } => torque_unit.into(),
                });
                // Sensors of unit gain (see `sensor_at`): the channel is the output.
                channel.values = values;
                channel.times_ns = times_ns.clone();
                channel
            })
            .collect();
        let flight = FlightMetadata {
            event_time_ns: Some((options.onset_s * 1e9).round() as i64),
            ..FlightMetadata::default()
        };
        let record = FlightRecord::from_channels("noise-free prediction", flight, channels, None);
        let prepared = all.prepared(&record)?;
        // The prepared outputs are in `all`'s order: accelerometers, then gauges.
        let mut order: Vec<usize> = (0..places.len()).collect();
        order.sort_by_key(|&c| matches!(places[c], Place::Strain { .. }));
        let mut spectra = vec![Vec::new(); places.len()];
        for (&c, samples) in order.iter().zip(&prepared.samples) {
            spectra[c] = prepared.plan.spectrum(samples)?;
        }
        Ok(Truth {
            spectra,
            rms,
            truth_band: band_limited_step(&torque, options.band_hz, dt_s),
            recorded: prepared.recorded,
            plan: prepared.plan,
        })
    }
}

/// A vehicle must have the model's joints and springs (other values).
fn check_vehicle(model: &Model, vehicle: &Model) -> Result<(), PipelineError> {
    if vehicle.joints().len() != model.joints().len()
        || vehicle.springs().len() != model.springs().len()
    {
        return Err(PipelineError::Record {
            record: vehicle.origin().to_string(),
            problem: format!(
                "the vehicle's {} joints and {} springs are not the model's {} and {}",
                vehicle.joints().len(),
                vehicle.springs().len(),
                model.joints().len(),
                model.springs().len()
            ),
        });
    }
    Ok(())
}

impl BandForm {
    /// From the model's own records (`truth` of the model), one place per output index.
    fn new(
        truth: &Truth,
        options: &PlacementOptions,
        output_index: &[usize],
        all: &Recoverer,
        model: &Model,
        places: &[Place],
    ) -> Result<BandForm, PipelineError> {
        let plan = &truth.plan;
        let (n, m) = (plan.len(), truth.recorded);
        let all_bins = plan.band_bins();
        let dt_s = 1.0 / options.sample_rate_hz;
        let shape = crate::synth::flight_torque(options.seed, options.onset_s);
        let mut torque: Vec<f64> = (0..m).map(|i| shape.sample(i as f64 * dt_s)).collect();
        let end = end_correction(all, options, &torque, n, all_bins);
        let modes = modal::solve(model)?;
        let input = model.resolve_point(&options.input)?;
        let own_ends = match &end {
            Some(end) => Some(
                end.spectra(
                    end.free_decays(model, &modes, input)?,
                    places.iter().any(|p| matches!(p, Place::Strain { .. })),
                    places
                        .iter()
                        .any(|p| matches!(p, Place::Accelerometer { .. })),
                ),
            ),
            None => None,
        };
        let last = torque[m - 1];
        torque.extend((0..n - m).map(|j| last * super::recover::roll_off(j, n - m)));
        let spectrum = plan.spectrum(&torque)?;
        // The error (band-limited) squared has content up to twice the band's top bin:
        // summed at every `step`-th sample it aliases nothing while that stays below
        // the decimated rate, kept above 2.5 times the top.
        let top = all_bins.last().copied().unwrap_or(0);
        let step = (1..=n)
            .rev()
            .find(|d| n % d == 0 && n / d >= 5 * top / 2 + 2)
            .unwrap_or(1);
        let snr = 10f64.powf(options.snr_db / 20.0);
        let places = output_index
            .iter()
            .enumerate()
            .map(|(c, &output)| -> Result<BandPlace, PipelineError> {
                let plan = plan.subset(&[output])?;
                let bins = plan.band_bins();
                let data: Vec<c64> = bins.iter().map(|&k| truth.spectra[c][k]).collect();
                let noise_rms = truth.rms[c] / snr;
                let outside = plan.outside_residual(&truth.spectra[c], m, noise_rms)?;
                // The noise's share of the residual is the residual of noise alone.
                let zeros = vec![c64::new(0.0, 0.0); truth.spectra[c].len()];
                let outside_per_variance = plan.outside_residual(&zeros, m, 1.0)?;
                let problem = plan.in_band(outside, m, noise_rms)?;
                let lambda_relative = problem
                    .expected(&data, options.lambda, None)?
                    .lambda_relative;
                let at: Vec<usize> = bins
                    .iter()
                    .map(|k| all_bins.binary_search(k).unwrap_or_default())
                    .collect();
                let mut offset = data;
                if let Some(own) = &own_ends {
                    let output = output_of(model, &places[c])?;
                    let floor = END_FLOOR * truth.rms[c];
                    own.corrections(&modes, &[&output], &[floor])
                        .add(0, &at, -1.0, &mut offset);
                }
                for (x, &k) in offset.iter_mut().zip(bins) {
                    *x -= plan.transfer()[k] * spectrum[k];
                }
                Ok(BandPlace {
                    rms: truth.rms[c],
                    noise_rms,
                    outside_signal: (outside - outside_per_variance * noise_rms * noise_rms)
                        .max(0.0),
                    outside_per_variance,
                    at,
                    offset,
                    problem,
                    lambda_relative,
                    plan,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(BandForm {
            frequency_hz: plan.band_frequencies_hz(),
            recorded_torque: torque[..m].to_vec(),
            dt_s,
            torque: all_bins.iter().map(|&k| spectrum[k]).collect(),
            places,
            recorded: m,
            step,
            inverse: RealFft::new(n / step),
            truth: truth.truth_band.iter().step_by(step).copied().collect(),
            truth_energy: truth.truth_band.iter().map(|t| t * t).sum(),
            end,
        })
    }

    /// The band-L2 relative error of `forcing` recovered at `place`: its bias summed
    /// over every `step`-th recorded sample (times `step`), its noise `m·σ²`.
    fn error(&self, place: &BandPlace, forcing: &BandForcing, scratch: &mut BandScratch) -> f64 {
        let BandScratch {
            spectrum,
            samples,
            fft,
        } = scratch;
        spectrum.clear();
        spectrum.resize(self.inverse.bins(), c64::new(0.0, 0.0));
        for (&k, &t) in place.plan.band_bins().iter().zip(&forcing.spectrum) {
            spectrum[k] = t;
        }
        samples.resize(self.inverse.len(), 0.0);
        self.inverse.inverse_into(spectrum, samples, fft);
        // The short transform of the band gives every `step`-th sample, times `step`.
        let step = self.step as f64;
        let bias = step
            * samples
                .iter()
                .zip(&self.truth)
                .map(|(t, b)| (t / step - b).powi(2))
                .sum::<f64>();
        let noise = self.recorded as f64 * forcing.forcing_std.powi(2);
        ((bias + noise) / self.truth_energy).sqrt()
    }
}

impl BandPlace {
    /// The problem of a vehicle's record of RMS `rms`: its noise set against that RMS,
    /// and the model's record's residual outside the band with that noise.
    fn vehicle_problem(&self, rms: f64) -> Result<InBand, PipelineError> {
        let noise_rms = self.noise_rms * rms / self.rms;
        let outside = self.outside_signal + self.outside_per_variance * noise_rms * noise_rms;
        Ok(self.problem.with_noise(outside, noise_rms)?)
    }
}

/// Per output of `outputs`, the RMS over the recorded samples of `vehicle`'s response
/// to `torque` (at joint index `input`, every `dt_s`) from rest: each mode's exact
/// first-order-hold transient ([`ModeStep`]), the Gram matrix of the modes' coordinates
/// (for torques) and of their accelerations (for accelerations) over the samples, and
/// one quadratic form of the output's modal coefficients per output.
fn output_rms(
    vehicle: &Model,
    modes: &Modes,
    input: usize,
    torque: &[f64],
    dt_s: f64,
    outputs: &[Output],
) -> Result<Vec<f64>, PipelineError> {
    let zeta = modal_damping(modes, vehicle.damping())?;
    let m = torque.len();
    // At rest until the sample before the torque first moves: those samples add nothing.
    let start = torque
        .iter()
        .position(|&t| t != 0.0)
        .unwrap_or(m)
        .saturating_sub(1);
    let (r_count, rows) = (modes.len(), m - start);
    // Column-major, samples from `start` × modes.
    let (mut q, mut qdd) = (vec![0.0; rows * r_count], vec![0.0; rows * r_count]);
    for r in 0..r_count {
        let (w2, z) = (modes.omega2[r].max(0.0), zeta[r]);
        let step = ModeStep::new(w2, z, dt_s);
        let gain = modes.component(r, input);
        let two_zeta_omega = 2.0 * z * w2.sqrt();
        let mut state = [0.0, 0.0];
        let (q_r, qdd_r) = (&mut q[r * rows..][..rows], &mut qdd[r * rows..][..rows]);
        for (i, t) in (start..m).enumerate() {
            if i > 0 {
                let (f0, f1) = (gain * torque[t - 1], gain * torque[t]);
                state = step.advance(state, f0, f1);
            }
            q_r[i] = state[0];
            qdd_r[i] = gain * torque[t] - two_zeta_omega * state[1] - w2 * state[0];
        }
    }
    let gram = |values: &[f64]| {
        let a = MatRef::from_column_major_slice(values, rows, r_count);
        let mut g = Mat::<f64>::zeros(r_count, r_count);
        matmul(g.as_mut(), Accum::Replace, a.transpose(), a, 1.0, Par::Seq);
        g
    };
    let any = |acceleration: bool| {
        outputs
            .iter()
            .any(|o| matches!(o, Output::Acceleration(_)) == acceleration)
    };
    let (g_q, g_qdd) = (any(false).then(|| gram(&q)), any(true).then(|| gram(&qdd)));
    Ok(outputs
        .iter()
        .map(|o| {
            let g = match o {
                Output::Acceleration(_) => g_qdd.as_ref(),
                _ => g_q.as_ref(),
            };
            let Some(g) = g else { return 0.0 };
            let c: Vec<f64> = (0..r_count)
                .map(|r| o.modal_coefficient(modes, r))
                .collect();
            let mut sum = 0.0;
            for i in 0..r_count {
                for j in 0..r_count {
                    sum += c[i] * g[(i, j)] * c[j];
                }
            }
            (sum.max(0.0) / m as f64).sqrt()
        })
        .collect())
}

/// The end correction for records of `torque`'s length (the record's torque) padded to
/// `padded` samples, as `all` prepares them, on the plan's in-band bins `band_bins`.
fn end_correction(
    all: &Recoverer,
    options: &PlacementOptions,
    torque: &[f64],
    padded: usize,
    band_bins: &[usize],
) -> Option<EndCorrection> {
    let dt_s = 1.0 / options.sample_rate_hz;
    // The onset as the chain takes it from the record's event time (see `Truth::of`).
    let onset_ns = (options.onset_s * 1e9).round() as i64;
    let onset = (0..torque.len())
        .position(|n| (n as f64 * dt_s * 1e9).round() as i64 >= onset_ns)
        .unwrap_or(torque.len());
    let fit = all.end_continuation(torque.len(), onset, dt_s, padded)?;
    EndCorrection::new(fit, &RealFft::new(padded), band_bins, torque, dt_s)
}

/// The buffers of [`BandForm::error`], reused from one place and vehicle to the next.
#[derive(Default)]
struct BandScratch {
    spectrum: Vec<c64>,
    samples: Vec<f64>,
    fft: Vec<c64>,
}

/// What [`Predictor::predict`] gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub error: f64,
    pub bias_error: f64,
    pub noise_error: f64,
    pub lambda_relative: f64,
}

/// The candidate places of `model`.
pub fn candidate_places(model: &Model, candidates: Candidates) -> Vec<Place> {
    let mut places = Vec::new();
    if matches!(candidates, Candidates::Joints | Candidates::All) {
        places.extend(
            model
                .joints()
                .iter()
                .filter(|j| j.mass_inertia > 0.0)
                .map(|j| Place::Accelerometer { joint: j.id }),
        );
    }
    if matches!(candidates, Candidates::Springs | Candidates::All) {
        let joints = model.joints();
        places.extend(model.springs().iter().map(|s| Place::Strain {
            spring: [joints[s.a].id, joints[s.b].id],
        }));
    }
    places
}

/// The study: every candidate alone, the best pair and set, the spec's own sensors.
pub fn study(model: &Model, options: &PlacementOptions) -> Result<Placement, PipelineError> {
    let places = candidate_places(model, options.candidates);
    if places.is_empty() {
        return Err(PipelineError::Record {
            record: model.origin().to_string(),
            problem: "the model has no candidate place for a sensor".into(),
        });
    }
    let flown = flown_places(model);
    let mut all_places = places.clone();
    for (place, _) in &flown {
        if !all_places.contains(place) {
            all_places.push(*place);
        }
    }
    let predictor = Predictor::new(model, options, all_places.clone())?;
    let modes = modal::solve(model)?;
    let band_modes = band_modes(model, &modes, options.band_hz);
    let branches = branches(model);
    let candidates = places
        .iter()
        .enumerate()
        .map(|(i, place)| {
            let p = predictor.predict(&[i], &[1])?;
            Ok(CandidateResult {
                place: *place,
                station: station_of(model, place),
                branch: branch_of(model, &branches, place),
                predicted_error: p.error,
                bias_error: p.bias_error,
                noise_error: p.noise_error,
                lambda_relative: p.lambda_relative,
                modal_amplitude: band_modes
                    .iter()
                    .map(|(r, _)| modal_amplitude(model, &modes, place, *r))
                    .collect::<Result<_, PipelineError>>()?,
                node_distance: band_modes
                    .iter()
                    .map(|(_, mode)| nearest(&mode.nodes, station_of(model, place)))
                    .collect(),
                robustness: None,
            })
        })
        .collect::<Result<Vec<_>, PipelineError>>()?;
    let mut band_modes = band_modes;
    let mut candidates = candidates;
    let distribution = Distribution::of_spec(model, modes.len() - modes.rigid_count);
    if options.monte_carlo > 0 {
        let distribution = uncertainty_of(model, &modes)?;
        node_shifts(model, &distribution, &mut band_modes)?;
        let singles: Vec<usize> = (0..candidates.len()).collect();
        let errors = predictor.over_vehicles(&distribution, options.monte_carlo, &singles)?;
        for (candidate, errors) in candidates.iter_mut().zip(errors) {
            candidate.robustness = Some(Robustness::of(errors));
        }
    }
    let mut study = finish(
        model,
        options,
        band_modes,
        candidates,
        &predictor,
        &flown,
        &all_places,
    )?;
    study.model_floor = match &distribution {
        Some(distribution) => Some(model_floor(&predictor, distribution, &study)?),
        None => None,
    };
    study.warnings = floor_warnings(&study);
    Ok(study)
}

/// The best single sensor's error over the Monte Carlo's vehicles, or over
/// [`FLOOR_VEHICLES`] drawn for it.
fn model_floor(
    predictor: &Predictor,
    distribution: &Distribution,
    study: &Placement,
) -> Result<ModelFloor, PipelineError> {
    let best = &study.candidates[study.best_single];
    let (vehicles, spread) = match best.robustness {
        Some(r) => (study.options.monte_carlo, r),
        None => {
            let errors =
                predictor.over_vehicles(distribution, FLOOR_VEHICLES, &[study.best_single])?;
            (
                FLOOR_VEHICLES,
                Robustness::of(errors.into_iter().flatten().collect()),
            )
        }
    };
    Ok(ModelFloor {
        place: best.place,
        vehicles,
        nominal: best.predicted_error,
        spread,
    })
}

/// Warnings, with numbers, that the nominal predictions leave the model's error out.
fn floor_warnings(study: &Placement) -> Vec<String> {
    let Some(floor) = &study.model_floor else {
        return vec![
            "the predicted errors take the model to be the vehicle, and the spec has no [uncertainty] to say how far off it may be: the model's own error (often larger than the noise's at 30 dB) is not in these numbers".into(),
        ];
    };
    if floor.spread.median <= FLOOR_RATIO * floor.nominal {
        return Vec::new();
    }
    let how = if study.options.monte_carlo > 0 {
        "compare places by the Monte Carlo columns, not by the nominal error"
    } else {
        "run with --monte-carlo N to see it at every place"
    };
    vec![format!(
        "the nominal predictions are optimistic: they take the model to be the vehicle. Over {} vehicles drawn from the spec's [uncertainty], the best single sensor ({}) recovers with a median error of {:.2} % (P95 {:.2} %, worst {:.2} %) against its nominal {:.2} %: the model's error sets the floor; {how}",
        floor.vehicles,
        floor.place.label(),
        100.0 * floor.spread.median,
        100.0 * floor.spread.p95,
        100.0 * floor.spread.worst,
        100.0 * floor.nominal,
    )]
}

/// The spec's model uncertainty, or why there is none to vary.
fn uncertainty_of(model: &Model, modes: &Modes) -> Result<Distribution, PipelineError> {
    Distribution::of_spec(model, modes.len() - modes.rigid_count).ok_or_else(|| {
        PipelineError::Record {
            record: model.origin().to_string(),
            problem:
                "--monte-carlo: the spec has no [uncertainty] (nor [update]) to draw vehicles from"
                    .into(),
        }
    })
}

/// Step of the central difference of a node's station, in the parameter's logarithm.
const NODE_STEP: f64 = 0.01;

/// Each band mode's node shifts for +1σ of each uncertain stiffness and inertia.
fn node_shifts(
    model: &Model,
    distribution: &Distribution,
    band_modes: &mut [(usize, BandMode)],
) -> Result<(), PipelineError> {
    let line = crate::plot::main_line(model);
    let n = distribution.parameters().len();
    let sigma = distribution.sigma();
    for (p, parameter) in distribution.parameters().iter().enumerate() {
        if parameter.is_damping() {
            continue;
        }
        let at = |step: f64| -> Result<Modes, PipelineError> {
            let mut theta = vec![0.0; n];
            theta[p] = step;
            Ok(modal::solve(&distribution.model_at(&theta)?)?)
        };
        let (up, down) = (at(NODE_STEP)?, at(-NODE_STEP)?);
        for (r, mode) in band_modes.iter_mut() {
            let (nodes_up, nodes_down) = (
                nodal_points(model, &up, *r, &line),
                nodal_points(model, &down, *r, &line),
            );
            let shift_per_sigma = mode
                .nodes
                .iter()
                .map(|&s| {
                    let moved = |nodes: &[f64]| {
                        nodes
                            .iter()
                            .copied()
                            .min_by(|a, b| (a - s).abs().total_cmp(&(b - s).abs()))
                    };
                    match (moved(&nodes_up), moved(&nodes_down)) {
                        (Some(u), Some(d)) => Some((u - d) / (2.0 * NODE_STEP) * sigma[p]),
                        _ => None,
                    }
                })
                .collect();
            mode.node_shifts.push(NodeShift {
                parameter: parameter.name(model),
                shift_per_sigma,
            });
        }
    }
    Ok(())
}

/// The sets, the spec's own sensors and the study.
fn finish(
    model: &Model,
    options: &PlacementOptions,
    band_modes: Vec<(usize, BandMode)>,
    candidates: Vec<CandidateResult>,
    predictor: &Predictor,
    flown: &[(Place, usize)],
    all_places: &[Place],
) -> Result<Placement, PipelineError> {
    let ranked = ranking(&candidates);
    let best_single = ranked[0];
    let set_error = |members: &[usize]| -> Result<f64, PipelineError> {
        Ok(predictor.predict(members, &vec![1; members.len()])?.error)
    };
    let best_pair = best_pair(&ranked, &set_error)?;
    let best_set = greedy_set(best_single, &candidates, options.count, &set_error)?;
    let flown = if flown.is_empty() {
        None
    } else {
        let members: Vec<usize> = flown
            .iter()
            .map(|(p, _)| all_places.iter().position(|q| q == p).unwrap_or_default())
            .collect();
        let counts: Vec<usize> = flown.iter().map(|(_, c)| *c).collect();
        let error = predictor.predict(&members, &counts)?.error;
        Some(FlownSet {
            sensors: model.sensors().iter().map(|s| s.name.clone()).collect(),
            places: flown.iter().map(|(p, _)| *p).collect(),
            stations: flown.iter().map(|(p, _)| station_of(model, p)).collect(),
            predicted_error: error,
        })
    };
    Ok(Placement {
        options: options.clone(),
        station_unit: model.units().station.label(),
        modes: band_modes.into_iter().map(|(_, m)| m).collect(),
        candidates,
        best_single,
        best_pair,
        best_set,
        method: format!(
            "predicted error of each set; best pair exhaustive among the {PAIR_POOL} best single sensors; set of N by greedy forward selection from the best single sensor"
        ),
        flown,
        model_floor: None,
        warnings: Vec::new(),
    })
}

/// Candidate indices from the lowest predicted error.
fn ranking(candidates: &[CandidateResult]) -> Vec<usize> {
    let mut ranked: Vec<usize> = (0..candidates.len()).collect();
    ranked.sort_by(|&a, &b| {
        candidates[a]
            .predicted_error
            .total_cmp(&candidates[b].predicted_error)
    });
    ranked
}

fn best_pair(
    ranked: &[usize],
    set_error: &dyn Fn(&[usize]) -> Result<f64, PipelineError>,
) -> Result<Option<SensorSet>, PipelineError> {
    let pool = &ranked[..ranked.len().min(PAIR_POOL)];
    let mut best: Option<SensorSet> = None;
    for (i, &a) in pool.iter().enumerate() {
        for &b in &pool[i + 1..] {
            let error = set_error(&[a, b])?;
            if best.as_ref().is_none_or(|s| error < s.predicted_error) {
                best = Some(SensorSet {
                    members: vec![a, b],
                    predicted_error: error,
                });
            }
        }
    }
    Ok(best)
}

fn greedy_set(
    first: usize,
    candidates: &[CandidateResult],
    count: usize,
    set_error: &dyn Fn(&[usize]) -> Result<f64, PipelineError>,
) -> Result<SensorSet, PipelineError> {
    let mut set = SensorSet {
        members: vec![first],
        predicted_error: candidates[first].predicted_error,
    };
    while set.members.len() < count.min(candidates.len()) {
        let mut best: Option<(usize, f64)> = None;
        for c in (0..candidates.len()).filter(|c| !set.members.contains(c)) {
            let mut trial = set.members.clone();
            trial.push(c);
            let error = set_error(&trial)?;
            if best.is_none_or(|(_, e)| error < e) {
                best = Some((c, error));
            }
        }
        let Some((c, error)) = best else { break };
        set.members.push(c);
        set.predicted_error = error;
    }
    Ok(set)
}

/// The places of the spec's sensors, each with how many sensors are on it.
fn flown_places(model: &Model) -> Vec<(Place, usize)> {
    let mut places: Vec<(Place, usize)> = Vec::new();
    for sensor in model.sensors() {
        let place = match (sensor.joint(), sensor.spring()) {
            (Some(joint), _) => Place::Accelerometer { joint },
            (_, Some(spring)) => Place::Strain { spring },
            _ => continue,
        };
        let same = |p: &Place| match (p, &place) {
            (Place::Strain { spring: [a, b] }, Place::Strain { spring: [c, d] }) => {
                [a, b] == [c, d] || [a, b] == [d, c]
            }
            _ => *p == place,
        };
        match places.iter_mut().find(|(p, _)| same(p)) {
            Some((_, count)) => *count += 1,
            None => places.push((place, 1)),
        }
    }
    places
}

/// The elastic modes inside the band: (mode index, description with nodal points).
fn band_modes(model: &Model, modes: &Modes, band_hz: (f64, f64)) -> Vec<(usize, BandMode)> {
    let line = crate::plot::main_line(model);
    (modes.rigid_count..modes.len())
        .filter(|&r| modes.frequency_hz[r] >= band_hz.0 && modes.frequency_hz[r] <= band_hz.1)
        .map(|r| {
            (
                r,
                BandMode {
                    number: r - modes.rigid_count + 1,
                    frequency_hz: modes.frequency_hz[r],
                    nodes: nodal_points(model, modes, r, &line),
                    node_shifts: Vec::new(),
                },
            )
        })
        .collect()
}

/// The stations where mode `r` crosses zero along the main-line springs (linear between
/// their joints), ascending.
pub fn nodal_points(model: &Model, modes: &Modes, r: usize, line: &[bool]) -> Vec<f64> {
    let joints = model.joints();
    let mut nodes: Vec<f64> = model
        .springs()
        .iter()
        .zip(line)
        .filter(|(_, on)| **on)
        .filter_map(|(s, _)| {
            let (pa, pb) = (modes.component(r, s.a), modes.component(r, s.b));
            let (sa, sb) = (joints[s.a].station, joints[s.b].station);
            if pa == 0.0 {
                Some(sa)
            } else if pa * pb < 0.0 {
                Some(sa + (sb - sa) * pa / (pa - pb))
            } else {
                None
            }
        })
        .collect();
    nodes.sort_by(f64::total_cmp);
    nodes.dedup();
    nodes
}

/// Per joint: 0 on the main line ([`crate::plot::main_line`]), else its branch, from
/// 1 (the joints off the main line that springs off it connect).
fn branches(model: &Model) -> Vec<usize> {
    let line = crate::plot::main_line(model);
    let springs = model.springs();
    let mut branch = vec![usize::MAX; model.joints().len()];
    for (s, _) in springs.iter().zip(&line).filter(|(_, on)| **on) {
        branch[s.a] = 0;
        branch[s.b] = 0;
    }
    let mut next = 1;
    for start in 0..branch.len() {
        if branch[start] != usize::MAX {
            continue;
        }
        let mut stack = vec![start];
        branch[start] = next;
        while let Some(j) = stack.pop() {
            for s in springs {
                let other = if s.a == j {
                    s.b
                } else if s.b == j {
                    s.a
                } else {
                    continue;
                };
                if branch[other] == usize::MAX {
                    branch[other] = next;
                    stack.push(other);
                }
            }
        }
        next += 1;
    }
    branch
}

/// A place's branch: its joint's, a spring's off-line joint's.
fn branch_of(model: &Model, branches: &[usize], place: &Place) -> usize {
    let of = |id: JointId| model.joint_index(id).map_or(0, |j| branches[j]);
    match place {
        Place::Accelerometer { joint } => of(*joint),
        Place::Strain { spring: [a, b] } => of(*a).max(of(*b)),
    }
}

fn nearest(nodes: &[f64], station: f64) -> Option<f64> {
    nodes
        .iter()
        .map(|n| (n - station).abs())
        .min_by(f64::total_cmp)
}

/// A place's station: the joint's, or the middle of the spring's joints'.
pub fn station_of(model: &Model, place: &Place) -> f64 {
    let station = |id: JointId| {
        model
            .joint_index(id)
            .map_or(f64::NAN, |j| model.joints()[j].station)
    };
    match place {
        Place::Accelerometer { joint } => station(*joint),
        Place::Strain { spring: [a, b] } => 0.5 * (station(*a) + station(*b)),
    }
}

fn output_of(model: &Model, place: &Place) -> Result<Output, PipelineError> {
    let index = |id: JointId| {
        model.joint_index(id).ok_or_else(|| PipelineError::Record {
            record: model.origin().to_string(),
            problem: format!("the model has no joint {id}"),
        })
    };
    Ok(match place {
        Place::Accelerometer { joint } => Output::Acceleration(index(*joint)?),
        Place::Strain { spring: [a, b] } => {
            Output::Torque(SpringRef::find(model, index(*a)?, index(*b)?)?)
        }
    })
}

fn modal_amplitude(
    model: &Model,
    modes: &Modes,
    place: &Place,
    r: usize,
) -> Result<f64, PipelineError> {
    Ok(output_of(model, place)?.modal_coefficient(modes, r))
}

/// A sensor of unit gain at `place`: an accelerometer whose radius is `g` (its reading
/// in g is the joint's angular acceleration), a bridge reading the spring's torque in
/// the system's unit.
pub fn sensor_at(model: &Model, place: &Place) -> Sensor {
    let (name, kind) = match *place {
        Place::Accelerometer { joint } => (
            format!("acc{joint}"),
            SensorKind::Accelerometer {
                joint,
                radius: model.units().g,
                ratio: 1.0,
            },
        ),
        Place::Strain { spring } => (
            format!("sg{}_{}", spring[0], spring[1]),
            SensorKind::Strain {
                spring,
                gain: 1.0,
                unit: TorqueUnit::of(model.units().system),
            },
        ),
    };
    Sensor {
        topic: format!("/candidate/{name}"),
        name,
        polarity: 1.0,
        kind,
    }
}

fn check_options(model: &Model, options: &PlacementOptions) -> Result<(), PipelineError> {
    let problem = |problem: String| {
        Err(PipelineError::Record {
            record: model.origin().to_string(),
            problem,
        })
    };
    let (low, high) = options.band_hz;
    if !(low >= 0.0 && high > low && high.is_finite()) {
        return problem(format!("the band {low}:{high} Hz must have 0 ≤ low < high"));
    }
    if !options.snr_db.is_finite() {
        return problem(format!("the SNR {} dB must be finite", options.snr_db));
    }
    let positive = [
        ("the sample rate", options.sample_rate_hz),
        ("the duration", options.duration_s),
    ];
    if let Some((what, value)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return problem(format!("{what} must be positive, not {value}"));
    }
    if high > 0.5 * options.sample_rate_hz {
        return problem(format!(
            "the band's top {high} Hz lies above the Nyquist frequency {} Hz",
            0.5 * options.sample_rate_hz
        ));
    }
    if !(options.onset_s >= 0.0 && options.onset_s < options.duration_s) {
        return problem(format!(
            "the onset {} s must lie inside the record (0 to {} s)",
            options.onset_s, options.duration_s
        ));
    }
    let samples = options.duration_s * options.sample_rate_hz;
    if !(16.0..=crate::response::MAX_SAMPLES as f64).contains(&samples) {
        return problem(format!(
            "a record of {samples:.0} samples: between 16 and {} are needed",
            crate::response::MAX_SAMPLES
        ));
    }
    if options.count == 0 {
        return problem("the set size must be at least 1".into());
    }
    Ok(())
}
