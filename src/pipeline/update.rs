//! Model updating as `beco update` and `qualify --update-model` run it: what to vary
//! (named parameters, or what the spec's `[uncertainty]` lists), measured modes paired
//! with the model's, the update ([`crate::update`]), the updated spec written as an
//! edit of the original, and the report.
//!
//! An [`Updater`] is built once for a model and a choice of parameters, then run on
//! targets: a measured-mode table ([`Updater::pair_measured`]) or the modes identified
//! in flight records, pooled over the flights ([`targets_from_pooled`]).

use super::identify::{self, FlightIdentification, IdentificationOptions, Identifier};
use super::{PipelineError, Recoverer, Recovery, RecoveryOptions};
use crate::flight::FlightRecord;
use crate::modal::pairing::{self, Pairing, PooledMode, PredictedMode};
use crate::modal::{self, Modes};
use crate::model::{DampingScope, Model, Parameter, RecordHash};
use crate::signal::identify::{Identification, PooledEstimate};
use crate::update::measured::{self, MeasuredMode};
use crate::update::write::{self, Provenance};
use crate::update::{self, MergedTarget, ModalTarget, Prior, Update, UpdateError, UpdateOptions};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A measured mode pairs with the nearest model mode only within this distance, %.
pub const PAIRING_DISTANCE_PCT: f64 = 15.0;

/// What to do with the damping ratios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DampingChoice {
    /// As the spec's `[uncertainty]` says; not varied if it gives no damping σ.
    #[default]
    FromSpec,
    /// Not varied.
    Fixed,
    /// Varied: one factor, or each measured mode its own.
    Vary(DampingScope),
}

impl DampingChoice {
    /// `uniform`, `per-mode` or `none`.
    pub fn parse(text: &str) -> Option<DampingChoice> {
        match text.trim() {
            "none" => Some(DampingChoice::Fixed),
            other => DampingScope::parse(other).map(DampingChoice::Vary),
        }
    }
}

/// What an update varies, as the user names it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Vary {
    /// Springs `A-B` (joint ids or point names). With no springs and no inertias:
    /// every spring and inertia of the spec's `[uncertainty]`.
    pub springs: Vec<String>,
    /// Joints (ids or point names) whose inertia to vary.
    pub inertias: Vec<String>,
    pub damping: DampingChoice,
    /// Prior 1σ in percent for varied parameters the spec's `[uncertainty]` does not
    /// list.
    pub prior_pct: Option<f64>,
}

impl Vary {
    /// The springs and inertias from comma-separated lists (`44-45,43-44`, `45,46`).
    pub fn from_lists(springs: Option<&str>, inertias: Option<&str>) -> Vary {
        let split = |list: Option<&str>| -> Vec<String> {
            list.unwrap_or("")
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect()
        };
        Vary {
            springs: split(springs),
            inertias: split(inertias),
            ..Vary::default()
        }
    }
}

/// The spring `A-B` of `model` (either order), by joint ids or point names.
pub fn find_spring(model: &Model, text: &str) -> Result<usize, PipelineError> {
    let request = |problem: String| UpdateError::Request {
        origin: model.origin().to_string(),
        problem,
    };
    let (a, b) = text
        .split_once('-')
        .ok_or_else(|| request(format!("spring `{text}` is not of the form A-B")))?;
    let (a, b) = (model.resolve_point(a)?, model.resolve_point(b)?);
    model
        .springs()
        .iter()
        .position(|s| (s.a, s.b) == (a, b) || (s.a, s.b) == (b, a))
        .ok_or_else(|| {
            request(format!(
                "no spring between joints {} and {}",
                model.joints()[a].id,
                model.joints()[b].id
            ))
            .into()
        })
}

/// A model, its modes and the parameters to vary, ready to update against targets.
pub struct Updater {
    model: Model,
    modes: Modes,
    /// The springs and inertias to vary, and uniform damping if chosen.
    parameters: Vec<Parameter>,
    /// Whether each measured mode with a damping ratio gets its own damping parameter.
    per_mode_damping: bool,
    prior_pct: Option<f64>,
    options: UpdateOptions,
}

impl Updater {
    /// Resolves `vary` on `model` and solves its modes once.
    pub fn new(
        model: &Model,
        vary: &Vary,
        options: UpdateOptions,
    ) -> Result<Updater, PipelineError> {
        let request = |problem: String| UpdateError::Request {
            origin: model.origin().to_string(),
            problem,
        };
        if let Some(p) = vary.prior_pct {
            if !(p.is_finite() && p > 0.0 && p <= 100.0) {
                return Err(request(format!("--prior-pct {p}: give 0 < PCT ≤ 100")).into());
            }
        }
        let mut parameters: Vec<Parameter> = Vec::new();
        if vary.springs.is_empty() && vary.inertias.is_empty() {
            let u = model.uncertainty();
            parameters.extend(u.springs().iter().map(|s| Parameter::Stiffness(s.index)));
            parameters.extend(u.inertias().iter().map(|s| Parameter::Inertia(s.index)));
        }
        for text in &vary.springs {
            parameters.push(Parameter::Stiffness(find_spring(model, text)?));
        }
        for text in &vary.inertias {
            parameters.push(Parameter::Inertia(model.resolve_point(text)?));
        }
        let damping = match vary.damping {
            DampingChoice::FromSpec => model
                .uncertainty()
                .damping_sigma_pct()
                .map(|_| model.uncertainty().damping_scope()),
            DampingChoice::Fixed => None,
            DampingChoice::Vary(scope) => Some(scope),
        };
        if damping == Some(DampingScope::Uniform) {
            parameters.push(Parameter::DampingUniform);
        }
        let per_mode_damping = damping == Some(DampingScope::PerMode);
        if parameters.is_empty() && !per_mode_damping {
            return Err(request(
                "nothing to vary: the spec's [uncertainty] lists nothing; name springs, inertias or the damping to vary".into(),
            )
            .into());
        }
        Ok(Updater {
            modes: modal::solve(model)?,
            model: model.clone(),
            parameters,
            per_mode_damping,
            prior_pct: vary.prior_pct,
            options,
        })
    }

    /// The model being updated.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Pairs a measured-mode table with the model's modes (the mode the table names,
    /// else the nearest within [`PAIRING_DISTANCE_PCT`]); the modes left out, with why.
    pub fn pair_measured(
        &self,
        measured: &[MeasuredMode],
    ) -> (Vec<ModalTarget>, Vec<(MeasuredMode, String)>) {
        measured::pair(measured, &self.modes, PAIRING_DISTANCE_PCT)
    }

    /// The parameters to vary with their priors. Per-mode damping is a common factor
    /// on every mode's ratio and a factor of its own on each mode that `targets`
    /// measure a damping ratio of, each with the damping σ over √2 (so a measured
    /// mode's ratio keeps the spec's σ, and the modes' ratios are correlated 0.5): the
    /// modes the records do not damp (the ones left out, those above the band) then
    /// move with the ones they do, rather than keep the spec's ratio.
    pub fn priors(&self, targets: &[ModalTarget]) -> Result<Vec<Prior>, UpdateError> {
        let mut parameters: Vec<(Parameter, f64)> =
            self.parameters.iter().map(|&p| (p, 1.0)).collect();
        if self.per_mode_damping {
            let mut modes: Vec<usize> = targets
                .iter()
                .filter(|t| t.damping_ratio.is_some())
                .map(|t| t.elastic_mode)
                .collect();
            modes.sort_unstable();
            modes.dedup();
            if !modes.is_empty() {
                let share = std::f64::consts::FRAC_1_SQRT_2;
                parameters.push((Parameter::DampingUniform, share));
                parameters.extend(
                    modes
                        .into_iter()
                        .map(|e| (Parameter::DampingMode(e), share)),
                );
            }
        }
        parameters
            .into_iter()
            .map(|(parameter, share)| {
                let sigma_pct = share
                    * parameter
                        .prior_sigma_pct(&self.model)
                        .or(self.prior_pct)
                        .ok_or_else(|| UpdateError::Request {
                        origin: self.model.origin().to_string(),
                        problem: format!(
                            "{} has no prior σ: list it in the spec's [uncertainty] or give --prior-pct",
                            parameter.name(&self.model)
                        ),
                    })?;
                Ok(Prior {
                    parameter,
                    sigma_pct,
                })
            })
            .collect()
    }

    /// Updates the model against `targets`.
    pub fn update(&self, targets: &[ModalTarget]) -> Result<Update, UpdateError> {
        let priors = self.priors(targets)?;
        update::update(&self.model, &priors, targets, &self.options)
    }
}

/// An update from flight records: the records' identifications, their modes pooled,
/// the targets those give, and the update.
#[derive(Debug, Clone)]
pub struct FlightUpdate {
    pub flights: Vec<FlightIdentification>,
    /// The record files that could not be identified, and why (left out).
    pub failed: Vec<(PathBuf, String)>,
    /// The modes the update used, pooled over the flights (paired ones only, those a
    /// record does not separate from a neighbouring model mode left out).
    pub pooled: Vec<PooledMode>,
    pub targets: Vec<ModalTarget>,
    /// The identified modes not matched one to one with a model mode, and why (a pole
    /// that merges model modes is left out, or matched by the model's merged pole).
    pub left_out: Vec<String>,
    pub update: Update,
}

impl Updater {
    /// Updates the model against the modes of `flights` (identified with this
    /// model), pooled over them ([`targets_from_pooled`]). An identified mode that the
    /// record does not separate from another model mode (a neighbour, see
    /// [`crate::modal::pairing`]) cannot say which of them it is, nor pin either's
    /// frequency: it is left out (see [`Updater::update_from_records`], which matches it
    /// by the model's merged pole where the merged modes are closer than its half
    /// bandwidth ζf). A flight identified with another model (its model modes not this
    /// model's) is refused: its pairing names another model's modes.
    pub fn update_from_flights(
        &self,
        flights: Vec<FlightIdentification>,
    ) -> Result<FlightUpdate, UpdateError> {
        self.update_from_forced_flights(flights, &[])
    }

    /// As [`Updater::update_from_flights`], with what forced each flight's free decay
    /// (`forcings[k]` of `flights[k]`, where known): an identified mode that merges model
    /// modes is then matched by the pole the model's decay of those modes shows as one
    /// ([`MergedTarget`]) instead of being left out.
    fn update_from_forced_flights(
        &self,
        flights: Vec<FlightIdentification>,
        forcings: &[Option<FlightForcing<'_>>],
    ) -> Result<FlightUpdate, UpdateError> {
        for flight in &flights {
            self.check_identified_with_this_model(flight)?;
        }
        let mut left_out = Vec::new();
        let mut merged = Vec::new();
        let resolved: Vec<Pairing> = flights
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let mut pairing = f.pairing.clone();
                pairing.pairs.retain(|p| {
                    if p.unresolved.is_empty() {
                        return true;
                    }
                    let modes: Vec<usize> = std::iter::once(p.model)
                        .chain(p.unresolved.iter().copied())
                        .collect();
                    let hz: Vec<String> = modes
                        .iter()
                        .map(|&m| format!("{:.2}", f.predicted[m].frequency_hz))
                        .collect();
                    let identified = &f.identification.modes[p.identified];
                    let span_hz = modes
                        .iter()
                        .map(|&m| f.predicted[m].frequency_hz)
                        .fold((f64::INFINITY, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
                    let as_one = span_hz.1 - span_hz.0
                        < identified.damping_ratio * identified.frequency_hz;
                    let what = match forcings.get(k).and_then(Option::as_ref) {
                        Some(forcing) if as_one => {
                            merged.push(forcing.merged_target(f, p.identified, &modes));
                            "matched by the model's merged pole of those modes"
                        }
                        _ => "left out of the update",
                    };
                    left_out.push(format!(
                        "{}: the mode at {:.2} Hz is not separated from the model's modes at {} Hz; {what}",
                        f.record,
                        f.identification.modes[p.identified].frequency_hz,
                        hz.join(" and ")
                    ));
                    false
                });
                pairing.unpaired_identified.clear();
                pairing
            })
            .collect();
        let records: Vec<(&Identification, &[PredictedMode], &Pairing)> = flights
            .iter()
            .zip(&resolved)
            .map(|(f, p)| (&f.identification, f.predicted.as_slice(), p))
            .collect();
        let pooled = pairing::pool(&records);
        let names: Vec<&str> = flights.iter().map(|f| f.record.as_str()).collect();
        let targets = targets_from_pooled(&pooled, &names);
        let priors = self.priors(&targets)?;
        let update =
            update::update_with_merged(&self.model, &priors, &targets, &merged, &self.options)?;
        Ok(FlightUpdate {
            flights,
            failed: Vec::new(),
            pooled,
            targets,
            left_out,
            update,
        })
    }
}

/// What forced a flight's free decay: the torque recovered from it and the joints it
/// acts at and is seen at.
struct FlightForcing<'a> {
    /// The torque recovered with the first update's model, and with the spec's.
    recovery: &'a Recovery,
    spec_recovery: &'a Recovery,
    input: usize,
    outputs: &'a [usize],
}

impl FlightForcing<'_> {
    /// The identified mode `identified` of `flight` as the merged pole of the model modes
    /// `modes` (indices into the flight's predicted modes).
    fn merged_target(
        &self,
        flight: &FlightIdentification,
        identified: usize,
        modes: &[usize],
    ) -> MergedTarget {
        let mode = &flight.identification.modes[identified];
        let dt_s = self.recovery.dt_s;
        MergedTarget {
            source: flight.record.clone(),
            elastic_modes: modes
                .iter()
                .map(|&m| flight.predicted[m].elastic_index)
                .collect(),
            frequency_hz: mode.frequency_hz,
            frequency_std_hz: mode.frequency_std_hz,
            damping_ratio: mode.damping_ratio,
            damping_std: mode.damping_ratio_std,
            torque: self.recovery.torque.clone(),
            other_torque: Some(self.spec_recovery.torque.clone()),
            dt_s,
            // The window's first sample, as the identification took it.
            window_start_s: (flight.window_s.0 / dt_s).ceil().max(0.0) * dt_s,
            window: flight.identification.decay_window(),
            input: self.input,
            outputs: self.outputs.to_vec(),
        }
    }
}

impl Updater {
    /// Whether `flight` was paired with this model's modes: each model mode it predicts
    /// has this model's frequency (to 1e-9) and damping ratio.
    fn check_identified_with_this_model(
        &self,
        flight: &FlightIdentification,
    ) -> Result<(), UpdateError> {
        let ours = |p: &PredictedMode| {
            let r = self.modes.rigid_count + p.elastic_index - 1;
            let zeta = self.model.damping().zeta(p.elastic_index);
            (self.modes.frequency_hz.get(r).copied(), zeta)
        };
        let Some(p) = flight.predicted.iter().find(|p| {
            let (frequency_hz, zeta) = ours(p);
            !frequency_hz.is_some_and(|f| (f - p.frequency_hz).abs() <= 1e-9 * f)
                || (zeta - p.damping_ratio).abs() > 1e-12
        }) else {
            return Ok(());
        };
        let (model_hz, model_zeta) = ours(p);
        Err(UpdateError::OtherModel {
            record: flight.record.clone(),
            origin: self.model.origin().to_string(),
            elastic_mode: p.elastic_index,
            identified_hz: p.frequency_hz,
            identified_zeta: p.damping_ratio,
            model_hz,
            model_zeta,
        })
    }

    /// Reads the record files and updates against their modes
    /// ([`Updater::update_from_records`]); records that cannot be read are left out
    /// and listed with those that cannot be identified.
    pub fn update_from_files(
        &self,
        paths: &[PathBuf],
        recovery: RecoveryOptions,
    ) -> Result<FlightUpdate, PipelineError> {
        use rayon::prelude::*;
        let read: Vec<_> = paths.par_iter().map(|p| identify::read_named(p)).collect();
        let mut records = Vec::new();
        let mut failed = Vec::new();
        for (path, result) in paths.iter().zip(read) {
            match result {
                Ok(record) => records.push((path.clone(), record)),
                Err(e) => failed.push((path.clone(), identify::in_file(path, e).to_string())),
            }
        }
        if records.is_empty() {
            return Err(none_identified(paths.first(), &failed));
        }
        let mut update = self.update_from_records(&records, recovery)?;
        failed.append(&mut update.failed);
        update.failed = failed;
        Ok(update)
    }

    /// Identifies `records` (each with the path errors name it by) with this model, as
    /// `beco identify` does (the torque recovered with `recovery` finds the end of the
    /// forcing), and updates against their pooled modes, in two passes: the records are
    /// identified again in the windows the first update's model detects, and the model
    /// updated from those (see [`Identifier::identify_settled_by`]; a record that the
    /// second pass cannot identify keeps the first's, and the update's warnings say
    /// which and why). In the second pass a pole that merges model modes closer than
    /// its half bandwidth `ζf` (the Ranger's 79–80 Hz pair) is matched by the model's
    /// merged pole ([`crate::update::MergedTarget`]), its amplitudes from the torque the
    /// first update's model recovers, the change from the spec's model's torque in its
    /// σ. Records that cannot be identified are left out and listed; none identified
    /// is an error.
    pub fn update_from_records(
        &self,
        records: &[(PathBuf, FlightRecord)],
        recovery: RecoveryOptions,
    ) -> Result<FlightUpdate, PipelineError> {
        use rayon::prelude::*;
        let identifier = Identifier::new(
            &self.model,
            recovery.clone(),
            IdentificationOptions::default(),
        )?;
        let first: Vec<_> = records
            .par_iter()
            .map(|(path, r)| {
                identifier
                    .recover_and_identify(r)
                    .map_err(|e| identify::in_file(path, e))
            })
            .collect();
        let mut identified = Vec::new();
        let mut failed = Vec::new();
        for ((path, record), result) in records.iter().zip(first) {
            match result {
                Ok((recovery, flight)) => identified.push((record, recovery, flight)),
                Err(e) => failed.push((path.clone(), e.to_string())),
            }
        }
        if identified.is_empty() {
            return Err(none_identified(records.first().map(|(p, _)| p), &failed));
        }
        let first =
            self.update_from_flights(identified.iter().map(|(_, _, f)| f.clone()).collect())?;
        let settling = Recoverer::new(&first.update.model, recovery)?;
        let second: Vec<_> = identified
            .into_par_iter()
            .map(
                |(record, recovery, flight)| match settling.recover(record) {
                    Ok(settled) => {
                        let again = identifier.identify_settled_by(record, &recovery, &settled);
                        (second_pass_or_first(flight, again), Some(settled), recovery)
                    }
                    Err(e) => (second_pass_or_first(flight, Err(e)), None, recovery),
                },
            )
            .collect();
        let (input, outputs) = identifier.joints();
        let forcings: Vec<Option<FlightForcing<'_>>> = second
            .iter()
            .map(|(_, settled, spec_recovery)| {
                settled.as_ref().map(|recovery| FlightForcing {
                    recovery,
                    spec_recovery,
                    input,
                    outputs: &outputs,
                })
            })
            .collect();
        let (flights, kept): (Vec<_>, Vec<_>) = second.iter().map(|(f, _, _)| f.clone()).unzip();
        let mut update = self.update_from_forced_flights(flights, &forcings)?;
        update.update.warnings.extend(kept.into_iter().flatten());
        update.failed = failed;
        Ok(update)
    }
}

/// A record's identification in the second pass of [`Updater::update_from_records`],
/// or, where that failed, its first pass's, with a warning that says so: which record,
/// why, and the window the first pass's identification is from.
fn second_pass_or_first(
    first: FlightIdentification,
    second: Result<FlightIdentification, PipelineError>,
) -> (FlightIdentification, Option<String>) {
    match second {
        Ok(flight) => (flight, None),
        Err(e) => {
            let warning = format!(
                "{}: not identified again in the window of the first update's model ({e}); its modes are those identified in the spec's model's window, {:.3}–{:.3} s",
                first.record, first.window_s.0, first.window_s.1
            );
            (first, Some(warning))
        }
    }
}

/// That no record (the first `first`) could be identified, and why the first failed.
fn none_identified(first: Option<&PathBuf>, failed: &[(PathBuf, String)]) -> PipelineError {
    PipelineError::Record {
        record: first
            .or(failed.first().map(|(p, _)| p))
            .map_or_else(|| "no records".into(), |p| p.display().to_string()),
        problem: match failed.first() {
            Some((_, why)) => format!("no record could be identified: {why}"),
            None => "no records to identify".into(),
        },
    }
}

/// An update of the flown vehicle's model from the flights, as a qualification run
/// reports it.
#[derive(Debug, Clone)]
pub struct ModelAgainstFlight {
    /// The spec updated, and the updated spec written (as given, e.g. `out/…`).
    pub spec: String,
    pub updated_spec: String,
    pub update: FlightUpdate,
}

impl ModelAgainstFlight {
    /// The pooled identification of the mode a match is of: (flights showing it).
    fn flights_showing(&self, elastic_mode: usize) -> usize {
        self.update
            .pooled
            .iter()
            .find(|m| m.elastic_index == Some(elastic_mode))
            .map_or(0, |m| m.records.len())
    }

    /// The "Model against flight" section of `report.md`.
    pub fn markdown(&self) -> String {
        let u = &self.update.update;
        let mut md = String::new();
        let _ = writeln!(
            md,
            "## Model against flight
"
        );
        let _ = writeln!(
            md,
            "Before the torques were recovered, the modes of the {} flight(s)' free response after the forcing were identified with `{}` (as `beco identify`), pooled over the flights, and the model updated to match them (`beco update --records`; the spread between flights is the measurement's σ). The chain used the updated model, written to `{}`.
",
            self.update.flights.len(),
            self.spec,
            self.updated_spec
        );
        let _ = writeln!(
            md,
            "| mode | identified Hz | flights | model Hz | Δf % | updated Hz | Δf % | identified ζ | model ζ | Δζ | updated ζ |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
        for m in &u.matches {
            let delta = |model_hz: f64| 100.0 * (m.measured_hz / model_hz - 1.0);
            let zeta = match (m.measured_zeta, m.measured_zeta_std) {
                (Some(z), Some(s)) => format!("{z:.4} ± {s:.4}"),
                (Some(z), None) => format!("{z:.4}"),
                _ => "-".into(),
            };
            let delta_zeta = m
                .measured_zeta
                .map_or("-".into(), |z| format!("{:+.4}", z - m.before_zeta));
            let _ = writeln!(
                md,
                "| {} | {:.3} ± {:.3} | {} | {:.3} | {:+.2} | {:.3} | {:+.2} | {zeta} | {:.4} | {delta_zeta} | {:.4} |",
                m.elastic_mode_before,
                m.measured_hz,
                m.measured_std_hz,
                self.flights_showing(m.elastic_mode_before),
                m.before_hz,
                delta(m.before_hz),
                m.after_hz,
                delta(m.after_hz),
                m.before_zeta,
                m.after_zeta
            );
        }
        let _ = writeln!(
            md,
            "
Δf is the identified frequency against the model's, %, Δζ the identified damping ratio less the model's.
"
        );
        let _ = writeln!(
            md,
            "| parameter | spec | updated | change % | posterior σ % | prior σ % | seen by the data |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|");
        for p in &u.parameters {
            let _ = writeln!(
                md,
                "| {} | {:.5e} | {:.5e} | {:+.2} | {:.2} | {:.1} | {}{} |",
                p.name,
                p.before,
                p.after,
                p.change_pct,
                p.posterior_sigma_pct,
                p.prior_sigma_pct,
                if p.seen { "yes" } else { "no" },
                if p.at_bound { " (at its bound)" } else { "" }
            );
        }
        let id = &u.identifiability;
        let _ = writeln!(
            md,
            "
The data determine {} of {} parameter combinations better than the prior (condition number {:.3e}){}. χ² of the modes {:.1} with the spec, {:.1} updated, for {} values.",
            id.data_rank,
            u.parameters.len(),
            id.condition_number,
            if id.unseen.is_empty() {
                String::new()
            } else {
                format!("; not seen, left near the spec: {}", id.unseen.join(", "))
            },
            u.chi2_before,
            u.chi2_after,
            u.data_count
        );
        for line in self
            .update
            .left_out
            .iter()
            .chain(&u.warnings)
            .map(String::as_str)
            .chain(self.update.failed.iter().map(|(_, why)| why.as_str()))
        {
            let _ = writeln!(md, "- {line}");
        }
        md.push('\n');
        md
    }

    /// The same numbers for `summary.json`.
    pub fn json(&self) -> serde_json::Value {
        let mut value = to_json(&self.update.update);
        value["spec"] = self.spec.clone().into();
        value["updated_spec"] = self.updated_spec.clone().into();
        value["flights"] = self.update.flights.len().into();
        value["identified"] = serde_json::to_value(&self.update.pooled).unwrap_or_default();
        value["left_out"] = serde_json::to_value(&self.update.left_out).unwrap_or_default();
        value["failed"] = self
            .update
            .failed
            .iter()
            .map(|(p, why)| serde_json::json!({"record": p.display().to_string(), "error": why}))
            .collect();
        value
    }
}

/// The pooled modes of several flights as update targets: each mode paired with a
/// model mode, at its pooled value, its σ the larger of the pooled σ and the spread
/// between the flights (so that a scatter from flight to flight larger than each
/// identification's σ says is the measurement's uncertainty). `flights` names the
/// records the modes were pooled from; a target's source is the one flight that shows
/// it, or how many do.
pub fn targets_from_pooled(pooled: &[PooledMode], flights: &[&str]) -> Vec<ModalTarget> {
    pooled
        .iter()
        .filter_map(|m| {
            let elastic_mode = m.elastic_index?;
            let source = match m.records.as_slice() {
                [(r, _)] => flights.get(*r).copied().unwrap_or("a flight").to_string(),
                many => format!("{} flights", many.len()),
            };
            let sigma = |e: &PooledEstimate| e.std.max(e.spread);
            let damping_known = m.damping.value.is_finite() && m.damping.value >= 0.0;
            Some(ModalTarget {
                source,
                elastic_mode,
                frequency_hz: m.frequency.value,
                frequency_std_hz: sigma(&m.frequency),
                damping_ratio: damping_known.then_some(m.damping.value),
                damping_std: damping_known.then(|| sigma(&m.damping)),
            })
        })
        .collect()
}

/// The updated spec's text: the original's with the new values, the measured modes as
/// `[reference]` and the provenance and posterior as `[update]` (`spec_path` recorded as
/// where it came from, `records` as what it was updated from), checked to load back
/// (named `origin` in the error if it does not).
pub fn updated_spec_text(
    model: &Model,
    spec_path: &str,
    result: &Update,
    records: Vec<RecordHash>,
    origin: &str,
) -> Result<String, PipelineError> {
    let provenance = Provenance {
        by: format!("beco {}", env!("CARGO_PKG_VERSION")),
        date: crate::io::utc_date(),
        from_spec: spec_path.to_string(),
        from_spec_sha256: crate::io::sha256_hex(model.spec_text().as_bytes()),
        records,
    };
    let text = write::updated_spec(model.spec_text(), model, result, &provenance)
        .map_err(UpdateError::from)?;
    // A spec that does not load back is a bug of the writer, reported as such.
    crate::model::Model::from_spec_str(&text, origin, Default::default()).map_err(|e| {
        UpdateError::from(write::WriteError::Layout {
            origin: origin.to_string(),
            message: format!("the updated spec does not load back (a bug in beco update): {e}"),
        })
    })?;
    Ok(text)
}

/// Writes the updated spec ([`updated_spec_text`]) to `out`, atomically; returns its
/// text.
pub fn write_spec(
    model: &Model,
    spec_path: &Path,
    result: &Update,
    records: Vec<RecordHash>,
    out: &Path,
) -> Result<String, PipelineError> {
    let text = updated_spec_text(
        model,
        &spec_path.display().to_string(),
        result,
        records,
        &out.display().to_string(),
    )?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::io::create_dir_all(dir)?;
    }
    crate::io::write_bytes(out, text.as_bytes())?;
    Ok(text)
}

/// The update as a readable report.
pub fn report(model: &Model, u: &Update) -> String {
    let mut out = String::new();
    let sources: std::collections::BTreeSet<&str> =
        u.matches.iter().map(|m| m.source.as_str()).collect();
    let _ =
        writeln!(
        out,
        "Update of {} against {} measured modes from {} source(s): {} parameters, {} iterations{}",
        model.origin(),
        u.matches.len(),
        sources.len(),
        u.parameters.len(),
        u.iterations,
        if u.converged { " (converged)" } else { " (NOT converged)" }
    );
    let _ = writeln!(
        out,
        "\n{:<18} {:>13} {:>13} {:>9} {:>9} {:>11}  seen",
        "parameter", "before", "after", "change_%", "prior_σ%", "posterior_σ%"
    );
    for p in &u.parameters {
        let _ = writeln!(
            out,
            "{:<18} {:>13} {:>13} {:>+9.2} {:>9.1} {:>11.2}  {}{}",
            p.name,
            format!("{:.5e}", p.before),
            format!("{:.5e}", p.after),
            p.change_pct,
            p.prior_sigma_pct,
            p.posterior_sigma_pct,
            if p.seen { "yes" } else { "NO" },
            if p.at_bound { " (at bound)" } else { "" }
        );
    }
    if let Some(unit) = u.parameters.iter().map(|p| p.unit).find(|u| !u.is_empty()) {
        let _ = writeln!(
            out,
            "(stiffness in {unit}; inertia in the spec's unit; σ of the logarithm)"
        );
    }
    if u.parameters.len() > 1 {
        let _ = writeln!(out, "\nposterior correlation");
        let _ = write!(out, "{:<18}", "");
        for i in 0..u.parameters.len() {
            let _ = write!(out, " {:>7}", format!("[{}]", i + 1));
        }
        let _ = writeln!(out);
        for (i, row) in u.correlation.iter().enumerate() {
            let _ = write!(
                out,
                "{:<18}",
                format!("[{}] {}", i + 1, u.parameters[i].name)
            );
            for c in row {
                let _ = write!(out, " {c:>+7.3}");
            }
            let _ = writeln!(out);
        }
    }
    let id = &u.identifiability;
    let values: Vec<String> = id
        .scaled_singular_values
        .iter()
        .map(|s| format!("{s:.3}"))
        .collect();
    let _ = writeln!(
        out,
        "\nidentifiability: the data determine {} of {} parameter combinations better than the prior \
         (prior-scaled singular values {}); condition number of the sensitivity {:.3e}",
        id.data_rank,
        u.parameters.len(),
        values.join(", "),
        id.condition_number
    );
    if id.unseen.is_empty() {
        let _ = writeln!(
            out,
            "every parameter is seen by the data (posterior σ below 0.9 of the prior σ)"
        );
    } else {
        let _ = writeln!(
            out,
            "not seen by the data (posterior σ ≈ prior σ; they stay near the spec's values): {}",
            id.unseen.join(", ")
        );
    }
    let _ = writeln!(
        out,
        "\n{:<14} {:>4} {:>4} {:>16} {:>10} {:>7} {:>10} {:>7} {:>13} {:>8} {:>8}",
        "source",
        "mode",
        "→",
        "measured_hz",
        "before_hz",
        "Δ%",
        "after_hz",
        "Δ%",
        "measured_ζ",
        "before_ζ",
        "after_ζ"
    );
    for m in &u.matches {
        let (before, after) = m.frequency_error_pct();
        let zeta = match (m.measured_zeta, m.measured_zeta_std) {
            (Some(z), Some(s)) => format!("{z:.4}±{s:.4}"),
            (Some(z), None) => format!("{z:.4}"),
            _ => "-".into(),
        };
        let _ = writeln!(
            out,
            "{:<14} {:>4} {:>4} {:>16} {:>10.3} {:>+7.2} {:>10.3} {:>+7.2} {:>13} {:>8.4} {:>8.4}",
            m.source,
            m.elastic_mode_before,
            m.elastic_mode_after,
            format!("{:.3}±{:.3}", m.measured_hz, m.measured_std_hz),
            m.before_hz,
            before,
            m.after_hz,
            after,
            zeta,
            m.before_zeta,
            m.after_zeta
        );
    }
    for m in &u.merged {
        let modes: Vec<String> = m.elastic_modes.iter().map(|e| e.to_string()).collect();
        let _ = writeln!(
            out,
            "{:<14} {:>9} {:>16} {:>10.3} {:>+7.2} {:>10.3} {:>+7.2} {:>13} {:>8.4} {:>8.4}  (one pole of merged modes: the model's merged pole)",
            m.source,
            modes.join("+"),
            format!("{:.3}±{:.3}", m.measured_hz, m.measured_std_hz),
            m.before_hz,
            100.0 * (m.before_hz / m.measured_hz - 1.0),
            m.after_hz,
            100.0 * (m.after_hz / m.measured_hz - 1.0),
            format!("{:.4}±{:.4}", m.measured_zeta, m.measured_zeta_std),
            m.before_zeta,
            m.after_zeta,
        );
    }
    let _ = writeln!(
        out,
        "\nχ² of the measurements {:.1} → {:.1} for {} values; posterior σ scaled by {:.2}",
        u.chi2_before,
        u.chi2_after,
        u.data_count,
        u.variance_scale.sqrt()
    );
    out
}

/// The update as JSON (every number of the report).
pub fn to_json(u: &Update) -> serde_json::Value {
    serde_json::json!({
        "parameters": u.parameters,
        "correlation": u.correlation,
        "identifiability": u.identifiability,
        "matches": u.matches,
        "merged": u.merged,
        "chi2_before": u.chi2_before,
        "chi2_after": u.chi2_after,
        "data_count": u.data_count,
        "variance_scale": u.variance_scale,
        "iterations": u.iterations,
        "converged": u.converged,
        "mode_map": u.mode_map,
        "warnings": u.warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modal::pairing::Pairing;
    use crate::pipeline::identify::{TorqueAfterForcing, WindowSource};
    use crate::units::System;

    /// An identification of `record` in `window_s` that found no mode.
    fn identified(record: &str, window_s: (f64, f64)) -> FlightIdentification {
        FlightIdentification {
            record: record.into(),
            outputs: vec!["theta43_ddot".into()],
            window_s,
            window: WindowSource::Given,
            identification: Identification {
                modes: Vec::new(),
                rejected: Vec::new(),
                diagram: Vec::new(),
                orders: Vec::new(),
                band_hz: (0.0, 200.0),
                samples: 0,
                dt_s: 2.5e-4,
                decimation: 1,
                hankel_rows: 0,
                residual_rms: Vec::new(),
                singular_values: Vec::new(),
            },
            predicted: Vec::new(),
            pairing: Pairing {
                pairs: Vec::new(),
                unpaired_identified: Vec::new(),
                unpaired_model: Vec::new(),
            },
            disagreements: Vec::new(),
            torque_after_forcing: TorqueAfterForcing {
                units: System::InchPound,
                rms: 0.0,
                std: 1.0,
                ratio: 0.0,
                lines_hz: Vec::new(),
            },
            warnings: Vec::new(),
        }
    }

    #[test]
    fn a_record_the_second_pass_cannot_identify_keeps_the_first_and_says_so() {
        let first = identified("flight 2", (0.69, 1.5));
        let second = identified("flight 2", (0.6, 1.5));
        assert_eq!(
            second_pass_or_first(first.clone(), Ok(second.clone())),
            (second, None)
        );
        let error = PipelineError::Record {
            record: "flight 2".into(),
            problem: "the free-response window 1.4950–1.5000 s holds 20 samples; too few to identify modes".into(),
        };
        let (kept, warning) = second_pass_or_first(first.clone(), Err(error));
        assert_eq!(kept, first);
        let warning = warning.unwrap();
        for part in [
            "flight 2: not identified again",
            "holds 20 samples; too few",
            "0.690–1.500 s",
        ] {
            assert!(warning.contains(part), "{warning}");
        }
    }
}
