//! Model uncertainty through the chain: a Monte Carlo over the models a
//! [`Distribution`] allows (the spec's `[uncertainty]` prior, or an update's posterior),
//! seeded, each sample through modes → deconvolution → carry → SRS → specification.
//!
//! The spread it reports is the model's part. The noise part is the deconvolution's own:
//! a constant σ on the torque from the measurement noise through the regularized filter,
//! and, for the specification, the spread of the specification over seeded noise
//! realizations pushed through the same filter (the same λ) and the rest of the chain.
//! The two are reported side by side and combined as independent
//! (`σ_total² = σ_model² + σ_noise²`).
//!
//! Each sample's modes come from a [`ModalPlan`] made once per worker (the general solve
//! where the model has components in modal form), its transfer functions and λ afresh.
//! Samples run in parallel in chunks of fixed size whose results are summed in sample
//! order, so a seed gives the same numbers whatever the number of threads. A sample
//! whose model cannot be solved or deconvolved is counted as failed and left out (the
//! result says how many and why).

use super::qualify::{FlightAnalysis, FlightChain};
use super::{torque_keys, Carrier, PipelineError, Recoverer, Recovery};
use crate::flight::FlightRecord;
use crate::modal::{self, ModalPlan, Modes};
use crate::model::Model;
use crate::shock::{SpecOptions, Specification};
use crate::units::System;
use crate::update::Distribution;
use rayon::prelude::*;

/// Samples evaluated in parallel before their results are summed (in order).
const CHUNK: usize = 64;

/// Tells of progress: samples done, samples in all.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// The modes of sampled models of one structure.
struct Solver {
    plan: Option<ModalPlan>,
}

impl Solver {
    fn new(model: &Model) -> Solver {
        Solver {
            plan: ModalPlan::new(model).ok(),
        }
    }

    fn modes(&mut self, model: &Model) -> Result<Modes, PipelineError> {
        match &mut self.plan {
            Some(plan) => Ok(plan.solve_model(model)?.clone()),
            None => Ok(modal::solve(model)?),
        }
    }
}

/// `f` of every sample index in `0..count`, in parallel by chunks, each worker with
/// its own `init()` state; the results are folded into `acc` in index order.
fn in_chunks<S, T, A>(
    count: usize,
    init: impl Fn() -> S + Sync + Send,
    f: impl Fn(&mut S, usize) -> T + Sync + Send,
    mut acc: A,
    mut add: impl FnMut(A, T) -> A,
    progress: Progress,
) -> A
where
    T: Send,
{
    let mut start = 0;
    while start < count {
        let end = (start + CHUNK).min(count);
        let results: Vec<T> = (start..end).into_par_iter().map_init(&init, &f).collect();
        for r in results {
            acc = add(acc, r);
        }
        progress(end, count);
        start = end;
    }
    acc
}

/// How many samples, from which seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MonteCarloOptions {
    pub samples: usize,
    pub seed: u64,
}

/// Running sums of samples of a series (per index), shifted by a reference series so
/// that the variance does not cancel digits.
#[derive(Debug, Clone)]
struct Moments {
    count: usize,
    sum: Vec<f64>,
    sum_squares: Vec<f64>,
}

impl Moments {
    fn new(len: usize) -> Moments {
        Moments {
            count: 0,
            sum: vec![0.0; len],
            sum_squares: vec![0.0; len],
        }
    }

    fn add(mut self, deviation: &[f64]) -> Moments {
        self.count += 1;
        for ((s, q), d) in self
            .sum
            .iter_mut()
            .zip(&mut self.sum_squares)
            .zip(deviation)
        {
            *s += d;
            *q += d * d;
        }
        self
    }

    /// Mean deviation and standard deviation per index (0 with fewer than 2 samples).
    fn mean_std(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.count as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n.max(1.0)).collect();
        let std = self
            .sum_squares
            .iter()
            .zip(&mean)
            .map(|(q, m)| {
                if self.count < 2 {
                    0.0
                } else {
                    ((q - n * m * m) / (n - 1.0)).max(0.0).sqrt()
                }
            })
            .collect();
        (mean, std)
    }
}

/// The spread of one recovered torque over model samples, in the torque's unit
/// (`units`, the spec's).
#[derive(Debug, Clone)]
pub struct TorqueSpread {
    /// Samples used and samples that failed (their model could not be solved or
    /// deconvolved); the first failure's reason.
    pub samples: usize,
    pub failed: usize,
    pub first_failure: Option<String>,
    pub units: System,
    /// Mean over the samples minus the nominal torque, per record sample.
    pub model_bias: Vec<f64>,
    /// Standard deviation over the samples, per record sample.
    pub model_std: Vec<f64>,
    /// The noise part (the deconvolution's constant σ).
    pub noise_std: f64,
    /// Largest model σ and its RMS over the record.
    pub model_std_peak: f64,
    pub model_std_rms: f64,
}

/// The counts, then the torques under unit-named keys (`noise_std_in_lb`,
/// `model_std_peak_in_lb`, `model_std_rms_in_lb`; `_n_m` for an SI spec); not the
/// per-sample histories.
impl serde::Serialize for TorqueSpread {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(Some(6))?;
        map.serialize_entry("samples", &self.samples)?;
        map.serialize_entry("failed", &self.failed)?;
        map.serialize_entry("first_failure", &self.first_failure)?;
        torque_keys::serialize_entries(
            &mut map,
            self.units,
            &[
                ("noise_std", &self.noise_std),
                ("model_std_peak", &self.model_std_peak),
                ("model_std_rms", &self.model_std_rms),
            ],
        )?;
        map.end()
    }
}

/// The recovered torque of `record` over `options.samples` models drawn from
/// `distribution` (a distribution about `recoverer`'s model), each recovered as
/// `recoverer` does (same options); `nominal` is `recoverer`'s own recovery of the
/// record.
pub fn torque_spread(
    recoverer: &Recoverer,
    distribution: &Distribution,
    record: &FlightRecord,
    nominal: &Recovery,
    options: MonteCarloOptions,
    progress: Progress,
) -> TorqueSpread {
    let draws = distribution.sample(options.samples, options.seed);
    let len = nominal.torque.len();
    let sample = |solver: &mut Solver, i: usize| -> Result<Vec<f64>, PipelineError> {
        let model = distribution.model_at(&draws[i])?;
        let modes = solver.modes(&model)?;
        let recovery = recoverer.with_model(&model, modes)?.recover(record)?;
        Ok(deviation(&recovery.torque, &nominal.torque))
    };
    let (moments, failures) = in_chunks(
        options.samples,
        || Solver::new(recoverer.model()),
        sample,
        (Moments::new(len), Failures::default()),
        |(moments, failures), result| match result {
            Ok(d) => (moments.add(&d), failures),
            Err(e) => (moments, failures.add(e)),
        },
        progress,
    );
    torque_spread_of(&moments, &failures, nominal)
}

impl TorqueSpread {
    /// Largest |mean over the samples − nominal|.
    pub fn model_bias_peak(&self) -> f64 {
        self.model_bias.iter().fold(0.0, |a: f64, b| a.max(b.abs()))
    }
}

fn torque_spread_of(moments: &Moments, failures: &Failures, nominal: &Recovery) -> TorqueSpread {
    let (bias, std) = moments.mean_std();
    TorqueSpread {
        units: nominal.units,
        samples: moments.count,
        failed: failures.count,
        first_failure: failures.first.clone(),
        model_std_peak: std.iter().fold(0.0, |a: f64, &s| a.max(s)),
        model_std_rms: rms(&std),
        model_bias: bias,
        model_std: std,
        noise_std: nominal.deconvolution.forcing_std,
    }
}

fn deviation(sample: &[f64], nominal: &[f64]) -> Vec<f64> {
    sample.iter().zip(nominal).map(|(s, n)| s - n).collect()
}

fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len().max(1) as f64).sqrt()
}

/// Failed samples: how many, and the first reason.
#[derive(Debug, Default)]
struct Failures {
    count: usize,
    first: Option<String>,
}

impl Failures {
    fn add(mut self, error: PipelineError) -> Failures {
        self.count += 1;
        self.first.get_or_insert_with(|| error.to_string());
        self
    }
}

/// The spread of a specification's level (envelope plus margin) over samples, in dB
/// about the nominal level, per frequency.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LevelSpread {
    pub samples: usize,
    pub failed: usize,
    pub first_failure: Option<String>,
    /// Mean and standard deviation of `20·log10(level / nominal level)`, dB.
    pub mean_db: Vec<f64>,
    pub std_db: Vec<f64>,
    /// 5th and 95th percentiles, dB.
    pub p05_db: Vec<f64>,
    pub p95_db: Vec<f64>,
}

impl LevelSpread {
    /// Largest standard deviation over frequency, dB.
    pub fn worst_std_db(&self) -> f64 {
        self.std_db.iter().fold(0.0, |a: f64, &s| a.max(s))
    }

    fn from_levels(levels: &[Vec<f64>], nominal: &[f64], failures: Failures) -> LevelSpread {
        let k = nominal.len();
        let db: Vec<Vec<f64>> = levels
            .iter()
            .map(|l| {
                l.iter()
                    .zip(nominal)
                    .map(|(x, n)| 20.0 * (x / n).log10())
                    .collect()
            })
            .collect();
        let column = |j: usize| -> Vec<f64> {
            let mut c: Vec<f64> = db.iter().map(|d| d[j]).filter(|v| v.is_finite()).collect();
            c.sort_by(f64::total_cmp);
            c
        };
        let (mut mean_db, mut std_db, mut p05_db, mut p95_db) =
            (vec![0.0; k], vec![0.0; k], vec![0.0; k], vec![0.0; k]);
        for j in 0..k {
            let c = column(j);
            if c.is_empty() {
                continue;
            }
            let n = c.len() as f64;
            let mean = c.iter().sum::<f64>() / n;
            mean_db[j] = mean;
            std_db[j] = if c.len() > 1 {
                (c.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            p05_db[j] = percentile(&c, 0.05);
            p95_db[j] = percentile(&c, 0.95);
        }
        LevelSpread {
            samples: levels.len(),
            failed: failures.count,
            first_failure: failures.first,
            mean_db,
            std_db,
            p05_db,
            p95_db,
        }
    }
}

/// Linear interpolation between order statistics (`sorted` ascending, not empty).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let x = p * (sorted.len() - 1) as f64;
    let (i, frac) = (x.floor() as usize, x.fract());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] * (1.0 - frac) + sorted[j] * frac
}

/// The model and noise parts of the uncertainty of a qualification run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChainSpread {
    /// SRS frequencies, Hz.
    pub frequency_hz: Vec<f64>,
    /// Per flight (as given), the spread of its recovered torque over model samples.
    pub torque: Vec<TorqueSpread>,
    /// The specification level over model samples (the flown vehicle's and, where given,
    /// the target's model uncertainty).
    pub model: LevelSpread,
    /// The specification level over noise realizations (nominal models).
    pub noise: LevelSpread,
    /// `√(model² + noise²)` per frequency, dB.
    pub total_std_db: Vec<f64>,
    pub target_sampled: bool,
}

/// What the model samples of a qualification gather: per flight the torque moments,
/// per sample the specification level.
struct ChainSamples {
    torque: Vec<Moments>,
    levels: Vec<Vec<f64>>,
    failures: Failures,
}

impl ChainSamples {
    fn new(flights: &[FlightAnalysis]) -> ChainSamples {
        ChainSamples {
            torque: flights
                .iter()
                .map(|f| Moments::new(f.recovery.torque.len()))
                .collect(),
            levels: Vec::new(),
            failures: Failures::default(),
        }
    }

    fn add(mut self, result: Result<(Vec<Vec<f64>>, Vec<f64>), PipelineError>) -> ChainSamples {
        match result {
            Ok((deviations, level)) => {
                self.torque = self
                    .torque
                    .into_iter()
                    .zip(&deviations)
                    .map(|(m, d)| m.add(d))
                    .collect();
                self.levels.push(level);
            }
            Err(e) => self.failures = self.failures.add(e),
        }
        self
    }
}

/// The vehicles a qualification's Monte Carlo samples: the flown one (`source`, about
/// the chain's recoverer's model) and, where given, the target (about its carrier's).
pub struct ChainDistributions<'a> {
    pub source: &'a Distribution,
    pub target: Option<&'a Distribution>,
}

/// The Monte Carlo of a qualification: model samples of the flown vehicle and, where
/// given, of the target, each through every flight's recovery, carry and SRS to the
/// specification level; and as many noise realizations through the nominal chain.
/// `nominal_level` is the nominal run's specification level (envelope plus margin).
pub fn chain_spread(
    chain: &FlightChain,
    flights: &[FlightAnalysis],
    spec: &SpecOptions,
    distributions: ChainDistributions,
    nominal_level: &[f64],
    options: MonteCarloOptions,
    progress: Progress,
) -> Result<ChainSpread, PipelineError> {
    let frequency_hz = chain.records.spectrum().frequencies_hz()?;
    let ChainDistributions { source, target } = distributions;
    let draws = source.sample(options.samples, options.seed);
    let target_draws = target.map(|t| t.sample(options.samples, options.seed ^ TARGET_STREAM));
    let model_sample = |solvers: &mut (Solver, Solver),
                        i: usize|
     -> Result<(Vec<Vec<f64>>, Vec<f64>), PipelineError> {
        let model = source.model_at(&draws[i])?;
        let recoverer = chain
            .records
            .recoverer()
            .with_model(&model, solvers.0.modes(&model)?)?;
        let carrier = match (target, &target_draws) {
            (Some(t), Some(d)) => {
                let model = t.model_at(&d[i])?;
                Some(chain.carrier.with_model(&model, solvers.1.modes(&model)?)?)
            }
            _ => None,
        };
        let carrier = carrier.as_ref().unwrap_or(&chain.carrier);
        let mut deviations = Vec::with_capacity(flights.len());
        let mut spectra = Vec::with_capacity(flights.len());
        for f in flights {
            let recovery = recoverer.recover(&f.record)?;
            spectra.push(spectrum(chain, carrier, &recovery.torque, recovery.dt_s)?);
            deviations.push(deviation(&recovery.torque, &f.recovery.torque));
        }
        Ok((
            deviations,
            Specification::new(&frequency_hz, &spectra, spec)?.level,
        ))
    };
    let gathered = in_chunks(
        options.samples,
        || {
            (
                Solver::new(chain.records.recoverer().model()),
                Solver::new(chain.carrier.model()),
            )
        },
        model_sample,
        ChainSamples::new(flights),
        ChainSamples::add,
        &|done, all| progress(done, 2 * all),
    );
    let torque = gathered
        .torque
        .iter()
        .zip(flights)
        .map(|(moments, f)| torque_spread_of(moments, &gathered.failures, &f.recovery))
        .collect();
    let model = LevelSpread::from_levels(&gathered.levels, nominal_level, gathered.failures);

    let noise_sample = |_: &mut (), i: usize| -> Result<Vec<f64>, PipelineError> {
        let spectra = flights
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let stream = (i * flights.len() + k) as u64;
                let noise = chain.records.recoverer().noise_realization(
                    &f.recovery,
                    options.seed,
                    stream,
                )?;
                let torque: Vec<f64> = f
                    .recovery
                    .torque
                    .iter()
                    .zip(&noise)
                    .map(|(t, n)| t + n)
                    .collect();
                spectrum(chain, &chain.carrier, &torque, f.recovery.dt_s)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Specification::new(&frequency_hz, &spectra, spec)?.level)
    };
    let (levels, failures) = in_chunks(
        options.samples,
        || (),
        noise_sample,
        (Vec::new(), Failures::default()),
        |(mut levels, failures), result| match result {
            Ok(level) => {
                levels.push(level);
                (levels, failures)
            }
            Err(e) => (levels, failures.add(e)),
        },
        &|done, all| progress(all + done, 2 * all),
    );
    let noise = LevelSpread::from_levels(&levels, nominal_level, failures);
    let total_std_db = model
        .std_db
        .iter()
        .zip(&noise.std_db)
        .map(|(m, n)| m.hypot(*n))
        .collect();
    Ok(ChainSpread {
        frequency_hz,
        torque,
        model,
        noise,
        total_std_db,
        target_sampled: target.is_some(),
    })
}

/// Seed offset of the target's draws (so they are not the source's).
const TARGET_STREAM: u64 = 0x7461_7267_6574;

/// The maximax absolute-acceleration SRS of the target's field-joint response to
/// `torque`.
fn spectrum(
    chain: &FlightChain,
    carrier: &Carrier,
    torque: &[f64],
    dt_s: f64,
) -> Result<Vec<f64>, PipelineError> {
    let carried = carrier.carry(
        torque,
        chain.records.recoverer().model().units().system,
        dt_s,
    )?;
    chain.records.maximax(&carried.accel_rad_s2, dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torque_spread_is_written_under_its_units_names() {
        for (units, u) in [(System::InchPound, "in_lb"), (System::Si, "n_m")] {
            let spread = TorqueSpread {
                samples: 3,
                failed: 1,
                first_failure: Some("singular".into()),
                units,
                model_bias: vec![1.0, -4.0],
                model_std: vec![2.0, 1.0],
                noise_std: 0.5,
                model_std_peak: 2.0,
                model_std_rms: 1.5,
            };
            let text = serde_json::to_string(&spread).unwrap();
            assert_eq!(
                text,
                format!(
                    r#"{{"samples":3,"failed":1,"first_failure":"singular","noise_std_{u}":0.5,"model_std_peak_{u}":2.0,"model_std_rms_{u}":1.5}}"#
                )
            );
        }
    }
}
