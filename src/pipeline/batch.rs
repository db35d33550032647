//! Batches of flight records (`beco batch`): each record converted, its BECO torque
//! recovered, its shock response spectrum computed and, with a target spec, the
//! target's field-joint response, records in parallel, each failing alone.
//!
//! ## Output layout
//!
//! ```text
//! OUT/summary.json          one row per record (sorted by key), written last
//! OUT/summary.csv           the same, one line per record
//! OUT/records/KEY/          one folder per record (KEY: its path relative to the inputs' root)
//!     torque.csv            time_s, torque_I_in_lb, torque_I_lo_in_lb, torque_I_hi_in_lb (±1σ band; I the input joint, `_n_m` for an SI spec)
//!     accel.csv             time_s, thetaJ_ddot_rad_s2, thetaJ_ddot_predicted_rad_s2 (as qualify's flight CSV)
//!     srs.csv               frequency_hz, srs_thetaJ_{pos,neg,maximax}_rad_s2 [, srs_target_thetaF_...] (the `srs_` of summary.csv and qualify's srs.csv)
//!     target.csv            time_s, thetaF_ddot_rad_s2, torque in each field-joint spring (--target)
//!     record.json           the record's summary row, its hash, its files (written last)
//! ```
//!
//! A failed record's folder holds only `record.json`, with the reason.
//!
//! ## Atomicity and resume
//!
//! A record's folder is written under a temporary hidden name beside it and renamed
//! into place when whole, so a folder under its own name is complete. The summary of
//! the run before stays until this run's replaces it (atomically) when it ends. The
//! hash of a record is the SHA-256 of the program version, both specs' text, the
//! options and the record's bytes; a re-run skips a record whose folder holds a
//! `record.json` with that hash and all its files, and redoes it otherwise (changed
//! input or options, deleted or incomplete output). Failures that come from the record are
//! kept like results (the same bytes fail the same way); a record that cannot be
//! read at all, or whose output cannot be written, is tried again next time.
//!
//! A rerun removes the record folders that beco wrote (each known by its
//! `record.json`) for records no longer among the inputs ([`stale`]), and nothing else.
//!
//! ## Determinism
//!
//! Keys are relative to the deepest folder that holds all inputs, error messages name
//! the record by its key, and neither summary nor record folder holds a time stamp,
//! so the same inputs give the same bytes however they are sharded ([`merge`]).

mod inputs;
pub mod stale;
mod summary;

pub use inputs::{
    absolute, collect_inputs, is_manifest, links_not_followed_note, parse_map, parse_shard,
    read_manifest, record_files, select_shard, shard_of, Collected, Input, RecordOptions,
};
pub use summary::{
    merge, Counts, RecordRow, RowTorque, ShardInfo, SpecInfo, SrsInfo, Status, Summary,
    SUMMARY_CSV, SUMMARY_JSON,
};

use super::chain::{RecordChain, Recovered};
use super::deadline::{run_with_deadlines, Ended};
use super::{report, Carrier, PipelineError, Recoverer, RecoveryOptions};
use crate::flight::csv::Table;
use crate::flight::{read_record, FlightRecord, ProblemKind, ReadOptions};
use crate::io::{OutputError, OutputLock};
use crate::model::{JointId, Model};
use crate::schema;
use crate::shock::{ShockError, SrsSettings};
use crate::units::System;
use serde_json::json;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Version of the output layout; part of every hash (2: `accel.csv`'s columns named as
/// deconvolve's, `theta43_ddot_rad_s2`, where 1 had `theta43_measured_rad_s2`; 3:
/// `srs.csv`'s spectra named `srs_theta43_…` as summary.csv's and qualify's `srs_…`,
/// where 2 had `theta43_pos_rad_s2`).
pub const FORMAT_VERSION: u32 = 3;

/// Folder of the record folders inside the output folder.
pub const RECORDS_DIR: &str = "records";
/// The file of a record folder written last.
pub const RECORD_JSON: &str = "record.json";

/// What can stop a batch as a whole (a record's own failure never does).
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// Bad inputs or options: no records, an unreadable manifest, a bad `--shard`.
    #[error("{0}")]
    Usage(String),
    /// Summaries that do not merge, or a summary that cannot be read.
    #[error("{0}")]
    Data(String),
    /// The output folder cannot be used (an input, a file, locked by another run) or
    /// a file in it cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Shock(#[from] ShockError),
}

impl BatchError {
    /// Whether the error is the user's request rather than the data.
    pub fn is_usage(&self) -> bool {
        match self {
            BatchError::Usage(_) | BatchError::Output(_) => true,
            BatchError::Pipeline(e) => e.is_usage(),
            BatchError::Shock(e) => e.is_usage(),
            _ => false,
        }
    }

    /// Whether the error is in the data (a spec, a summary) rather than the machine.
    pub fn is_data(&self) -> bool {
        matches!(
            self,
            BatchError::Data(_) | BatchError::Pipeline(_) | BatchError::Shock(_)
        ) && !self.is_usage()
    }
}

/// Options of a batch.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    pub recovery: RecoveryOptions,
    /// The spectra of θ̈ and of the target's response.
    pub srs: SrsSettings,
    /// Where the torque acts on the target, and its field joint (point names or ids).
    pub target_input: String,
    pub target_field: String,
    /// Recover from the readable part of a truncated record (status `partial`) instead
    /// of failing it.
    pub allow_partial: bool,
    /// Worker threads (records in flight); 0: one per core.
    pub jobs: usize,
    /// Redo every record, even those whose outputs are complete.
    pub force: bool,
    /// Check each record against the model ([`RecordChain`]'s check): the findings go to the
    /// row's `model_check` and, as warnings, to its notes.
    pub model_check: bool,
    /// How long a record may run, plus 1 s per MB of its file, before it is failed as
    /// timed out and abandoned; `None`: no limit.
    pub record_timeout: Option<Duration>,
}

/// Default of [`BatchOptions::record_timeout`]: far above what a record takes (the
/// shipped ones take a few hundredths of a second, a 10-minute 10 kHz record seconds).
pub const DEFAULT_RECORD_TIMEOUT: Duration = Duration::from_secs(30);

/// 1 s per MB of the record's file (0 when its size cannot be read).
fn record_size_allowance(path: &Path) -> Duration {
    let bytes = fs::metadata(path).map_or(0, |m| m.len());
    Duration::from_secs_f64(bytes as f64 / 1e6)
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            recovery: RecoveryOptions::default(),
            srs: SrsSettings::DEFAULT,
            target_input: "gimbal_block".into(),
            target_field: "field_joint".into(),
            allow_partial: false,
            jobs: 0,
            force: false,
            record_timeout: Some(DEFAULT_RECORD_TIMEOUT),
            model_check: true,
        }
    }
}

/// One record done, for progress reports.
#[derive(Debug)]
pub struct Event<'a> {
    /// Records done so far (this one included) and in all.
    pub done: usize,
    pub total: usize,
    pub row: &'a RecordRow,
    /// Its outputs were complete and up to date: nothing was redone.
    pub skipped: bool,
}

/// What [`Batch::run`] did: the summary it wrote, and the keys of the records whose
/// folders of an earlier run it removed (no longer among the inputs).
#[derive(Debug)]
pub struct BatchRun {
    pub summary: Summary,
    pub removed: Vec<String>,
}

/// A batch planned once for a spec (and a target): the chain (recovery, model check,
/// SRS plans) and the carrier are shared by all records and threads.
pub struct Batch {
    chain: RecordChain,
    carrier: Option<Carrier>,
    options: BatchOptions,
    spec: SpecInfo,
    target: Option<SpecInfo>,
    options_json: serde_json::Value,
    fingerprint: String,
    measured_joint: Option<JointId>,
    target_joint: Option<JointId>,
    /// The spectra's natural frequencies ([`SrsSettings::frequencies_hz`]).
    srs_frequency_hz: Vec<f64>,
}

const _: () = {
    const fn shared<T: Send + Sync>() {}
    shared::<RecordChain>();
    shared::<Carrier>();
    shared::<Batch>();
};

use crate::io::{hex, sha256_hex};

impl Batch {
    pub fn new(
        model: &Model,
        target: Option<&Model>,
        options: BatchOptions,
    ) -> Result<Batch, BatchError> {
        // Checked here, so that a bad Q or frequency is a usage error, not every record's.
        options.srs.check()?;
        let srs_frequency_hz = options.srs.frequencies_hz()?;
        let recoverer = Recoverer::new(model, options.recovery.clone())?;
        let carrier = target
            .map(|t| Carrier::new(t, &options.target_input, &options.target_field))
            .transpose()?;
        let measured_joint = recoverer.measured_joint();
        let info = |m: &Model| SpecInfo {
            name: m.name().to_string(),
            sha256: sha256_hex(m.spec_text().as_bytes()),
        };
        let band = options.recovery.band_hz;
        let options_json = json!({
            "input": options.recovery.input,
            "output": options.recovery.output,
            "lambda": format!("{:?}", options.recovery.lambda),
            "band_hz": [band.0, band.1],
            "srs_q": options.srs.options.q,
            "target_input": target.map(|_| options.target_input.clone()),
            "target_field": target.map(|_| options.target_field.clone()),
            "allow_partial": options.allow_partial,
            "model_check": options.model_check,
        });
        let mut seed = format!(
            "beco {}\nbatch format {FORMAT_VERSION}\n{}\n",
            env!("CARGO_PKG_VERSION"),
            serde_json::to_string(&options_json).expect("options serialize")
        );
        for f in &srs_frequency_hz {
            let _ = write!(seed, "{:016x} ", f.to_bits());
        }
        seed += "\nspec\n";
        seed += model.spec_text();
        if let Some(t) = target {
            seed += "\0target\n";
            seed += t.spec_text();
        }
        Ok(Batch {
            chain: RecordChain::new(recoverer, options.model_check, options.srs)?,
            target_joint: carrier.as_ref().map(Carrier::field_joint),
            carrier,
            spec: info(model),
            target: target.map(info),
            options_json,
            fingerprint: sha256_hex(seed.as_bytes()),
            measured_joint,
            options,
            srs_frequency_hz,
        })
    }

    pub fn options(&self) -> &BatchOptions {
        &self.options
    }

    /// SHA-256 of program version, specs and options.
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }

    /// The record's hash: the fingerprint, its per-record options and its bytes (read
    /// in pieces, not held).
    pub fn record_hash(&self, input: &Input) -> io::Result<String> {
        let mut hasher = Sha256::new();
        hasher.update(self.fingerprint.as_bytes());
        hasher.update(
            serde_json::to_string(&input.options)
                .expect("options serialize")
                .as_bytes(),
        );
        hasher.update(b"\0");
        let mut file = io::BufReader::new(fs::File::open(&input.path)?);
        io::copy(&mut file, &mut hasher)?;
        Ok(hex(&hasher.finalize()))
    }

    /// An empty summary of this batch.
    fn summary(&self) -> Summary {
        Summary {
            program: format!("beco {}", env!("CARGO_PKG_VERSION")),
            format: FORMAT_VERSION,
            spec: self.spec.clone(),
            target: self.target.clone(),
            options: self.options_json.clone(),
            fingerprint: self.fingerprint.clone(),
            measured_joint: self.measured_joint,
            units: self.units(),
            target_joint: self.target_joint,
            srs: SrsInfo {
                kind: "absolute acceleration, maximax over primary and residual".into(),
                q: self.options.srs.options.q,
                frequency_hz: self.srs_frequency_hz.clone(),
            },
            shard: None,
            counts: Counts::default(),
            records: Vec::new(),
        }
    }

    /// Runs the batch on `inputs` (all of them; with `shard = Some((k, n))`, only
    /// shard k of n) into `out`, calling `progress` as each record ends, writes the
    /// summary, and removes the record folders of an earlier run for records that are
    /// not among `inputs` ([`stale::remove_stale`]). Fails only when the output folder
    /// cannot be used: it is locked first ([`OutputLock`]: a second run into it is
    /// refused), the summaries of the run before stay in place until the new ones
    /// replace them (atomically), and a record folder that cannot be written (a full
    /// disk) fails the run once the summary, which lists it as failed, is written.
    pub fn run(
        self: &Arc<Self>,
        inputs: &[Input],
        out: &Path,
        shard: Option<(usize, usize)>,
        progress: &(dyn Fn(&Event<'_>) + Sync),
    ) -> Result<BatchRun, BatchError> {
        let paths: Vec<PathBuf> = inputs.iter().map(|i| i.path.clone()).collect();
        let _lock = OutputLock::acquire(out, &paths)?;
        let selected = match shard {
            Some((k, n)) => select_shard(inputs, k, n),
            None => inputs.to_vec(),
        };
        crate::io::create_dir_all(&out.join(RECORDS_DIR))?;
        let (rows, unwritten) = self.run_records(&selected, out, progress);
        let mut summary = self.summary();
        summary.records = rows;
        summary.shard = shard.map(|(index, count)| ShardInfo {
            index,
            count,
            of_records: inputs.len(),
        });
        summary.finish();
        summary.write(out)?;
        if let Some(error) = unwritten {
            return Err(error.into());
        }
        let removed = stale::remove_stale(out, inputs)?;
        Ok(BatchRun { summary, removed })
    }

    /// Runs every record, `jobs` at a time, each on a thread of its own. A record still
    /// running past its deadline ([`BatchOptions::record_timeout`]) is failed as timed
    /// out and abandoned (it writes nothing once abandoned), so a record that hangs
    /// cannot hold up the batch. Rows come back in the order of `selected`, with the
    /// first record folder that could not be written.
    fn run_records(
        self: &Arc<Self>,
        selected: &[Input],
        out: &Path,
        progress: &(dyn Fn(&Event<'_>) + Sync),
    ) -> (Vec<RecordRow>, Option<OutputError>) {
        let jobs = match self.options.jobs {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        let inputs: Arc<Vec<Input>> = Arc::new(selected.to_vec());
        let work = {
            let (batch, inputs, out) = (Arc::clone(self), Arc::clone(&inputs), out.to_path_buf());
            Arc::new(move |index: usize, abandoned: &AtomicBool| {
                batch.run_one(&inputs[index], &out, abandoned)
            })
        };
        let total = selected.len();
        let mut rows: Vec<Option<RecordRow>> = vec![None; total];
        let mut done = 0;
        let mut unwritten = None;
        run_with_deadlines(
            total,
            jobs,
            |index| self.record_deadline(&selected[index]),
            work,
            |index, ended| {
                let input = &selected[index];
                let (row, skipped) = match ended {
                    Ended::Done((row, skipped, failed_write)) => {
                        unwritten = unwritten.take().or(failed_write);
                        (row, skipped)
                    }
                    Ended::TimedOut => (self.timed_out(input), false),
                    Ended::NoThread(e) => {
                        let message = format!("{}: no thread to run it: {e}", input.key);
                        (self.failed_row(&input.key, "", message), false)
                    }
                };
                done += 1;
                progress(&Event {
                    done,
                    total,
                    row: &row,
                    skipped,
                });
                rows[index] = Some(row);
            },
        );
        let rows = rows
            .into_iter()
            .map(|r| r.expect("every record has a row"))
            .collect();
        (rows, unwritten)
    }

    /// The spec's unit system: the recovered torques' unit.
    fn units(&self) -> System {
        self.chain.recoverer().model().units().system
    }

    /// A failed row of this batch.
    fn failed_row(&self, key: &str, hash: &str, message: String) -> RecordRow {
        RecordRow::failed(key, hash, message, self.units())
    }

    /// When a record's run is given up: the timeout plus 1 s per MB of its file.
    fn record_deadline(&self, input: &Input) -> Option<Instant> {
        let timeout = self.options.record_timeout?;
        Some(Instant::now() + timeout + record_size_allowance(&input.path))
    }

    fn timed_out(&self, input: &Input) -> RecordRow {
        let limit =
            self.options.record_timeout.unwrap_or_default() + record_size_allowance(&input.path);
        let message =
            format!(
            "{}: timed out: still running after {:.0} s ({} s, `--record-timeout`, plus 1 s per \
             MB of the record); its processing was abandoned, and it is tried again on the \
             next run",
            input.key,
            limit.as_secs_f64(),
            self.options.record_timeout.unwrap_or_default().as_secs_f64()
        );
        self.failed_row(&input.key, "", message)
    }

    /// One record: skipped when up to date, else processed and its folder written. Its
    /// row, whether it was skipped, and why its folder could not be written.
    fn run_one(
        &self,
        input: &Input,
        out: &Path,
        abandoned: &AtomicBool,
    ) -> (RecordRow, bool, Option<OutputError>) {
        if let Some(why) = &input.unreadable {
            // No folder is written: the key is a folder of the inputs, whose records'
            // folders (from a run that could read it) must stay.
            let message = format!("{}: folder cannot be read: {why}", input.key);
            return (self.failed_row(&input.key, "", message), false, None);
        }
        let hash = match self.record_hash(input) {
            Ok(hash) => hash,
            Err(e) => {
                let message = format!("{}: cannot read: {e}", input.key);
                return (self.failed_row(&input.key, "", message), false, None);
            }
        };
        let dir = record_dir(out, &input.key);
        if !self.options.force {
            if let Some(mut row) = complete_row(&dir, &hash) {
                row.label_torques(self.units());
                return (row, true, None);
            }
        }
        let processed =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.process(input, &hash)));
        let (row, files) = match processed {
            Ok(Ok(Processed { row, files })) => (row, files),
            Ok(Err(message)) => (self.failed_row(&input.key, &hash, message), Vec::new()),
            Err(panic) => {
                let what = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown".into());
                let message = format!("{}: internal error (panic): {what}", input.key);
                return (self.failed_row(&input.key, &hash, message), false, None);
            }
        };
        if abandoned.load(Ordering::SeqCst) {
            return (row, false, None); // timed out: the batch has moved on without it
        }
        match write_record(&dir, &row, files) {
            Ok(()) => (row, false, None),
            Err(e) => {
                let message = format!("{}: cannot write {}: {e}", input.key, dir.display());
                let row = self.failed_row(&input.key, "", message);
                (row, false, Some(OutputError::unwritable(&dir, e)))
            }
        }
    }

    /// Reads, converts, recovers and carries one record: its summary row and the files
    /// of its folder, or why it failed (naming the record by its key).
    pub fn process(&self, input: &Input, hash: &str) -> Result<Processed, String> {
        let key = &input.key;
        let path_text = input.path.display().to_string();
        let message = |e: &dyn std::fmt::Display| {
            let text = e.to_string().replace(&path_text, key);
            if text.starts_with(key.as_str()) {
                text
            } else {
                format!("{key}: {text}")
            }
        };
        let model = self.chain.recoverer().model();
        let sensors = ReadOptions::for_sensors(model);
        let read_options = ReadOptions {
            channel_names: if input.options.channels.is_empty() {
                sensors.channel_names
            } else {
                input.options.channels.clone()
            },
            full_scale_g: input.options.full_scale_g,
            start_time_ns: input.options.start_time_ns,
            dataset_names: input.options.channels.clone(),
        };
        let mut record = read_record(&input.path, &read_options).map_err(|e| message(&e))?;
        record.source = key.clone();
        apply_map(&mut record, model, &input.options.map).map_err(|e| message(&e))?;
        let mut status = Status::Ok;
        if record.partial {
            let damage = record
                .problems
                .iter()
                .find(|p| p.kind == ProblemKind::Truncated)
                .map_or_else(|| "the file is damaged".to_string(), |p| p.to_string());
            if !self.options.allow_partial {
                return Err(message(&format!(
                    "{damage} (only the data before the damage could be read; \
                     --allow-partial recovers from it)"
                )));
            }
            status = Status::Partial;
        }
        let notes: Vec<String> = record
            .problems
            .iter()
            .map(|p| p.to_string().replace(&path_text, key))
            .collect();
        let Recovered {
            recovery,
            model_check,
        } = self.chain.recover(&record).map_err(|e| {
            // A sensor's channel that is there but not readable (another schema or
            // encoding), or a file cut short, says why the data are missing.
            let mut text = message(&e);
            for p in &record.problems {
                let about_sensor = p.kind == ProblemKind::Truncated
                    || (p.kind == ProblemKind::Skipped
                        && p.channel.as_ref().is_some_and(|c| {
                            model
                                .sensors()
                                .iter()
                                .any(|s| s.topic == *c || s.name == *c)
                        }));
                if about_sensor {
                    text += &format!("; {}", p.to_string().replace(&path_text, key));
                }
            }
            text
        })?;
        let mut notes = notes;
        let model_check = match model_check {
            None => None,
            Some(Ok(summary)) => {
                notes.extend(summary.warnings.iter().cloned());
                Some(summary)
            }
            Some(Err(reason)) => {
                notes.push(reason.to_string().replace(&path_text, key));
                None
            }
        };
        // The SRS and the peaks are of the first angular acceleration among the outputs
        // (of the first output, a torque, when there is none).
        let measured_output = recovery
            .outputs
            .iter()
            .find(|o| o.quantity == "acceleration")
            .unwrap_or(recovery.primary());
        let is_acceleration = measured_output.quantity == "acceleration";
        let all_accelerations = recovery
            .outputs
            .iter()
            .all(|o| o.quantity == "acceleration");
        let bias = measured_output.bias;
        let measured: Vec<f64> = measured_output.measured.iter().map(|v| v - bias).collect();
        let srs = |accel: &[f64]| {
            self.chain
                .srs(accel, recovery.dt_s)
                .map_err(|e| message(&e))
        };
        let measured_srs = srs(&measured)?;
        let carried = match &self.carrier {
            Some(carrier) => Some(
                carrier
                    .carry(&recovery.torque, recovery.units, recovery.dt_s)
                    .map_err(|e| message(&e))?,
            ),
            None => None,
        };
        let target_srs = match &carried {
            Some(c) => Some(srs(&c.accel_rad_s2)?),
            None => None,
        };
        let peak = |v: &[f64]| v.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
        let d = &recovery.deconvolution;
        let row = RecordRow {
            record: key.clone(),
            status,
            error: None,
            hash: hash.to_string(),
            flight: record.flight.flight.clone(),
            samples: Some(recovery.times_ns.len()),
            dt_s: Some(recovery.dt_s),
            bias_rad_s2: is_acceleration.then_some(bias),
            measured_peak_rad_s2: is_acceleration.then(|| peak(&measured)),
            predicted_peak_rad_s2: is_acceleration.then(|| {
                measured_output
                    .predicted
                    .iter()
                    .fold(0.0_f64, |a, x| a.max((x - bias).abs()))
            }),
            torque: RowTorque {
                units: recovery.units,
                peak: Some(recovery.torque_peak()),
                std: Some(d.forcing_std),
            },
            lambda_relative: Some(d.lambda_relative),
            criterion: Some(d.criterion.to_string()),
            residual_rms_rad_s2: all_accelerations.then_some(d.residual_rms),
            noise_rms_rad_s2: all_accelerations.then_some(d.noise_rms),
            target_peak_rad_s2: carried.as_ref().map(|c| c.accel_peak_rad_s2()),
            srs_rad_s2: if is_acceleration {
                measured_srs.absacc.overall.maximax()
            } else {
                Vec::new()
            },
            target_srs_rad_s2: target_srs
                .as_ref()
                .map(|s| s.absacc.overall.maximax())
                .unwrap_or_default(),
            notes,
            model_check,
        };

        let times = &recovery.times_ns;
        let table = |columns: Vec<(String, &[f64])>| {
            Table {
                times_ns: times,
                origin_ns: times[0],
                columns,
            }
            .to_csv()
        };
        let std = d.forcing_std;
        let lo: Vec<f64> = recovery.torque.iter().map(|t| t - std).collect();
        let hi: Vec<f64> = recovery.torque.iter().map(|t| t + std).collect();
        let name = |part| report::torque_column(recovery.input_joint, part, recovery.units);
        let torque = table(vec![
            (name(None), &recovery.torque),
            (name(Some("lo")), &lo),
            (name(Some("hi")), &hi),
        ]);
        // As qualify's flight CSV (`report::recovery_columns`) names them:
        // `theta43_ddot_rad_s2`, `theta43_ddot_predicted_rad_s2`, `torque_43_44_in_lb`,
        // `torque_43_44_predicted_in_lb`.
        let mut columns = Vec::new();
        for o in &recovery.outputs {
            columns.push((o.column_name(), o.measured.as_slice()));
            columns.push((o.predicted_column_name(), o.predicted.as_slice()));
        }
        let accel = table(columns);
        let stem = |o: &super::RecoveredOutput| o.name.replacen("_ddot", "", 1);
        let (j, unit) = (stem(measured_output), measured_output.unit_suffix());
        let spectra = |stem: String, unit: &str, s: &crate::shock::Srs| {
            let o = &s.absacc.overall;
            let [pos, neg, maximax] = schema::SPECTRUM_PARTS
                .map(|part| schema::column(&schema::spectrum(&format!("{stem}_{part}")), unit));
            [
                (pos, o.positive.clone()),
                (neg, o.negative.clone()),
                (maximax, o.maximax()),
            ]
        };
        let mut srs_columns = spectra(j, unit, &measured_srs).to_vec();
        if let (Some(f), Some(t)) = (self.target_joint, &target_srs) {
            let target = schema::prefixed(schema::TARGET, &schema::joint_rotation(f));
            srs_columns.extend(spectra(target, schema::ACCELERATION_SUFFIX, t));
        }
        let srs_columns: Vec<(&str, &[f64])> = srs_columns
            .iter()
            .map(|(n, v)| (n.as_str(), v.as_slice()))
            .collect();
        let srs_csv = crate::io::csv::table(
            schema::FREQUENCY_COLUMN,
            &measured_srs.frequency_hz,
            &srs_columns,
        );
        let mut files = vec![
            ("torque.csv".to_string(), torque.into_bytes()),
            ("accel.csv".to_string(), accel.into_bytes()),
            ("srs.csv".to_string(), srs_csv.into_bytes()),
        ];
        if let (Some(c), Some(f)) = (&carried, self.target_joint) {
            let mut columns = vec![(
                crate::schema::joint_acceleration_column(f),
                c.accel_rad_s2.as_slice(),
            )];
            columns.extend(
                c.spring_torques
                    .iter()
                    .map(|(n, v)| (n.clone(), v.as_slice())),
            );
            files.push(("target.csv".to_string(), table(columns).into_bytes()));
        }
        Ok(Processed { row, files })
    }
}

/// What [`Batch::process`] makes of a record: its row and its folder's files.
#[derive(Debug, Clone)]
pub struct Processed {
    pub row: RecordRow,
    pub files: Vec<(String, Vec<u8>)>,
}

/// Makes the channels named in `map` stand for their sensors: each mapped channel
/// takes its sensor's name and topic, and a channel that stood for a mapped sensor
/// before (by the spec's topic or name) is set aside as `NAME (not mapped)`. The
/// record's problems follow their channels' new names.
pub fn apply_map(
    record: &mut FlightRecord,
    model: &Model,
    map: &BTreeMap<String, String>,
) -> Result<(), String> {
    if map.is_empty() {
        return Ok(());
    }
    let available = || {
        record
            .channels
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut assignments = Vec::new();
    for (sensor_name, channel_name) in map {
        let sensor = model
            .sensors()
            .iter()
            .find(|s| s.name == *sensor_name)
            .ok_or_else(|| {
                let names: Vec<&str> = model.sensors().iter().map(|s| s.name.as_str()).collect();
                format!(
                    "channel map {sensor_name}={channel_name}: the spec has no sensor \
                     `{sensor_name}` (it has: {})",
                    names.join(", ")
                )
            })?;
        let index = record
            .channels
            .iter()
            .position(|c| c.name == *channel_name || c.topic.as_deref() == Some(channel_name))
            .ok_or_else(|| {
                format!(
                    "channel map {sensor_name}={channel_name}: no channel `{channel_name}`; \
                     the record has: {}",
                    available()
                )
            })?;
        if let Some((other, _)) = assignments.iter().find(|(_, i)| *i == index) {
            return Err(format!(
                "channel map: `{channel_name}` is mapped to both {other} and {sensor_name}"
            ));
        }
        assignments.push((sensor.name.clone(), index));
    }
    let mut renames: HashMap<String, String> = HashMap::new();
    for (i, channel) in record.channels.iter_mut().enumerate() {
        if let Some((name, _)) = assignments.iter().find(|(_, index)| *index == i) {
            let sensor = model.sensors().iter().find(|s| s.name == *name).unwrap();
            renames.insert(channel.name.clone(), sensor.name.clone());
            channel.name = sensor.name.clone();
            channel.topic = Some(sensor.topic.clone());
        } else if assignments.iter().any(|(name, _)| {
            let sensor = model.sensors().iter().find(|s| s.name == *name).unwrap();
            channel.matches(sensor)
        }) {
            let new_name = format!("{} (not mapped)", channel.name);
            renames.insert(channel.name.clone(), new_name.clone());
            channel.name = new_name;
            channel.topic = channel.topic.as_ref().map(|t| format!("{t} (not mapped)"));
        }
    }
    for problem in &mut record.problems {
        if let Some(new) = problem.channel.as_ref().and_then(|c| renames.get(c)) {
            problem.channel = Some(new.clone());
        }
    }
    Ok(())
}

/// The folder of the record `key` in the output folder `out`.
pub fn record_dir(out: &Path, key: &str) -> PathBuf {
    key.split('/')
        .fold(out.join(RECORDS_DIR), |dir, part| dir.join(part))
}

/// The contents of `record.json`.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct RecordFile {
    format: u32,
    program: String,
    hash: String,
    files: Vec<String>,
    row: RecordRow,
}

/// The row of a complete, up-to-date record folder: its `record.json` has `hash` and
/// every file it lists is there.
pub fn complete_row(dir: &Path, hash: &str) -> Option<RecordRow> {
    let text = fs::read_to_string(dir.join(RECORD_JSON)).ok()?;
    let file: RecordFile = serde_json::from_str(&text).ok()?;
    let whole = file.format == FORMAT_VERSION
        && !hash.is_empty()
        && file.hash == hash
        && file.files.iter().all(|f| dir.join(f).is_file());
    whole.then_some(file.row)
}

fn write_record(dir: &Path, row: &RecordRow, files: Vec<(String, Vec<u8>)>) -> io::Result<()> {
    let record = RecordFile {
        format: FORMAT_VERSION,
        program: format!("beco {}", env!("CARGO_PKG_VERSION")),
        hash: row.hash.clone(),
        files: files.iter().map(|(n, _)| n.clone()).collect(),
        row: row.clone(),
    };
    let json = serde_json::to_string_pretty(&record).map_err(io::Error::other)? + "\n";
    let mut files = files;
    files.push((RECORD_JSON.to_string(), json.into_bytes()));
    write_dir_atomically(dir, &files)
}

/// Copies a complete record folder (the files its `record.json` lists) to `to`.
pub(crate) fn copy_record_dir(from: &Path, to: &Path) -> Result<(), BatchError> {
    let json_path = from.join(RECORD_JSON);
    let unreadable =
        |path: &Path, e: io::Error| BatchError::Data(format!("{}: {e}", path.display()));
    let text = fs::read_to_string(&json_path).map_err(|e| unreadable(&json_path, e))?;
    let record: RecordFile = serde_json::from_str(&text)
        .map_err(|e| BatchError::Data(format!("{}: {e}", json_path.display())))?;
    let mut files = Vec::new();
    for name in record.files.iter().chain([&RECORD_JSON.to_string()]) {
        let path = from.join(name);
        files.push((
            name.clone(),
            fs::read(&path).map_err(|e| unreadable(&path, e))?,
        ));
    }
    write_dir_atomically(to, &files).map_err(|e| OutputError::unwritable(to, e).into())
}

/// Writes `files` into a hidden temporary folder beside `dir`, then puts it in
/// `dir`'s place (removing an older `dir`): `dir` is whole or absent, never half.
fn write_dir_atomically(dir: &Path, files: &[(String, Vec<u8>)]) -> io::Result<()> {
    let parent = dir.parent().unwrap_or_else(|| Path::new(""));
    let leaf = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    fs::create_dir_all(parent)?;
    let prefix = format!(".{leaf}.tmp-");
    // Left over from an interrupted run.
    for entry in fs::read_dir(parent)?.flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = fs::remove_dir_all(entry.path());
        }
    }
    let temporary = parent.join(format!("{prefix}{}", std::process::id()));
    let result = (|| {
        fs::create_dir(&temporary)?;
        for (name, bytes) in files {
            fs::write(temporary.join(name), bytes)?;
        }
        if dir.exists() {
            fs::remove_dir_all(dir)?;
        }
        fs::rename(&temporary, dir)
    })();
    if result.is_err() {
        let _ = fs::remove_dir_all(&temporary);
    }
    result
}
