//! The batch summary (`summary.json`, `summary.csv`): one row per record, sorted by
//! key, with nothing that differs between runs of the same inputs (no time stamps, no
//! absolute paths, no shard of an unsharded or merged run), so that the same inputs
//! give the same summary byte for byte however they were sharded; and the merge of
//! shard summaries.

use super::BatchError;
use crate::io::csv::Writer;
use crate::model::JointId;
use crate::pipeline::identify::ModelCheckSummary;
use crate::pipeline::torque_keys;
use crate::schema;
use crate::units::System;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

/// How a record ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Recovered (and carried, with a target).
    Ok,
    /// Recovered from the part of a damaged record that could be read
    /// (`--allow-partial`); the notes say what was missing.
    Partial,
    /// Not recovered; `error` says why.
    Failed,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Partial => "partial",
            Status::Failed => "failed",
        }
    }
}

/// One record's line of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordRow {
    /// The record's key: its path relative to the inputs' root.
    pub record: String,
    pub status: Status,
    /// Why it failed.
    pub error: Option<String>,
    /// SHA-256 of the program version, specs, options and the record's bytes.
    pub hash: String,
    pub flight: Option<String>,
    pub samples: Option<usize>,
    pub dt_s: Option<f64>,
    /// Bias removed from the joint's angular acceleration before deconvolution, rad/s².
    pub bias_rad_s2: Option<f64>,
    /// Largest |θ̈ − bias| of the measured joint, rad/s².
    pub measured_peak_rad_s2: Option<f64>,
    /// Largest |θ̈ − bias| the recovered torque re-predicts, rad/s².
    pub predicted_peak_rad_s2: Option<f64>,
    /// The recovered torque's peak and 1σ (`torque_peak_in_lb`, `torque_std_in_lb`;
    /// `_n_m` for an SI spec).
    #[serde(flatten)]
    pub torque: RowTorque,
    pub lambda_relative: Option<f64>,
    pub criterion: Option<String>,
    pub residual_rms_rad_s2: Option<f64>,
    pub noise_rms_rad_s2: Option<f64>,
    /// Largest |θ̈| at the target's field joint, rad/s² (with a target).
    pub target_peak_rad_s2: Option<f64>,
    /// SRS (absolute acceleration, maximax over primary and residual) of the measured
    /// θ̈ − bias at the summary's frequencies, rad/s².
    pub srs_rad_s2: Vec<f64>,
    /// The same of the target's field-joint θ̈ (with a target).
    pub target_srs_rad_s2: Vec<f64>,
    /// The record's problems that did not stop it (saturation, reordering, ...), and
    /// the model check's warnings.
    pub notes: Vec<String>,
    /// The record against the model: identified against model modes, the torque
    /// after the forcing (absent when the check is off or could not be made).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_check: Option<ModelCheckSummary>,
}

impl RecordRow {
    /// Names its torques in `units`, without changing their values: a row read from a
    /// record folder written before the names followed the units says `_in_lb` for
    /// values in the spec's torque unit.
    pub fn label_torques(&mut self, units: System) {
        self.torque.units = units;
        if let Some(check) = &mut self.model_check {
            check.torque_after_forcing.units = units;
        }
    }

    /// A failed row: only the key, the hash and the reason (and the spec's units,
    /// which name its empty torque fields).
    pub fn failed(record: &str, hash: &str, error: String, units: System) -> RecordRow {
        RecordRow {
            record: record.to_string(),
            status: Status::Failed,
            error: Some(error),
            hash: hash.to_string(),
            flight: None,
            samples: None,
            dt_s: None,
            bias_rad_s2: None,
            measured_peak_rad_s2: None,
            predicted_peak_rad_s2: None,
            torque: RowTorque {
                units,
                peak: None,
                std: None,
            },
            lambda_relative: None,
            criterion: None,
            residual_rms_rad_s2: None,
            noise_rms_rad_s2: None,
            target_peak_rad_s2: None,
            srs_rad_s2: Vec::new(),
            target_srs_rad_s2: Vec::new(),
            notes: Vec::new(),
            model_check: None,
        }
    }
}

/// A record's recovered torque in the spec's torque unit: its largest |value| and its
/// 1σ from the noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowTorque {
    pub units: System,
    pub peak: Option<f64>,
    pub std: Option<f64>,
}

const ROW_TORQUE_STEMS: [&str; 2] = ["torque_peak", "torque_std"];

impl Serialize for RowTorque {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let [peak, std] = ROW_TORQUE_STEMS;
        torque_keys::serialize(
            serializer,
            self.units,
            &[(peak, &self.peak), (std, &self.std)],
        )
    }
}

impl<'de> Deserialize<'de> for RowTorque {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let (units, [peak, std]) =
            torque_keys::deserialize::<_, Option<f64>, 2>(deserializer, ROW_TORQUE_STEMS)?;
        Ok(RowTorque {
            units,
            peak: peak.flatten(),
            std: std.flatten(),
        })
    }
}

/// A spec a batch ran with: its name and the SHA-256 of its text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpecInfo {
    pub name: String,
    pub sha256: String,
}

/// The spectra's frequencies and damping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SrsInfo {
    pub kind: String,
    pub q: f64,
    pub frequency_hz: Vec<f64>,
}

/// Which part of the inputs a shard's summary covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardInfo {
    pub index: usize,
    pub count: usize,
    /// Records of all shards together.
    pub of_records: usize,
}

/// Records by status.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub records: usize,
    pub ok: usize,
    pub partial: usize,
    pub failed: usize,
}

/// The summary of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub program: String,
    pub format: u32,
    pub spec: SpecInfo,
    pub target: Option<SpecInfo>,
    /// The options every record ran with (those that change results).
    pub options: serde_json::Value,
    /// SHA-256 of program, specs and options: shards of one batch share it.
    pub fingerprint: String,
    /// The joint whose angular acceleration the records give (the first among the
    /// outputs; none when they are all strain gauges).
    #[serde(default)]
    pub measured_joint: Option<JointId>,
    /// The target's field joint.
    pub target_joint: Option<JointId>,
    /// The spec's unit system, which names the torques (`torque_peak_n_m` for SI).
    #[serde(default = "inch_pound")]
    pub units: System,
    pub srs: SrsInfo,
    /// Only in a shard's summary.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardInfo>,
    pub counts: Counts,
    pub records: Vec<RecordRow>,
}

impl Summary {
    /// Sorts the rows by key and counts them.
    pub fn finish(&mut self) {
        self.records.sort_by(|a, b| a.record.cmp(&b.record));
        let count = |s: Status| self.records.iter().filter(|r| r.status == s).count();
        self.counts = Counts {
            records: self.records.len(),
            ok: count(Status::Ok),
            partial: count(Status::Partial),
            failed: count(Status::Failed),
        };
    }

    pub fn failed(&self) -> impl Iterator<Item = &RecordRow> {
        self.records.iter().filter(|r| r.status == Status::Failed)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a summary serializes") + "\n"
    }

    /// One line per record; the SRS as one column per frequency
    /// (`srs_theta43_5.000hz_rad_s2`), notes joined by `; `.
    pub fn to_csv(&self) -> String {
        let j = self
            .measured_joint
            .map_or("theta".to_string(), schema::joint_rotation);
        let rad_s2 = |name: &str| schema::column(name, schema::ACCELERATION_SUFFIX);
        let mut header: Vec<String> = [
            "record",
            "status",
            "error",
            "flight",
            "samples",
            "dt_s",
            "bias_rad_s2",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        header.push(rad_s2(&schema::peak(&j)));
        header.push(rad_s2(&schema::peak(&schema::predicted(&j))));
        for stem in ROW_TORQUE_STEMS {
            header.push(self.units.torque_name(stem));
        }
        for name in [
            "lambda_relative",
            "criterion",
            "residual_rms_rad_s2",
            "noise_rms_rad_s2",
        ] {
            header.push(name.into());
        }
        let target = self
            .target_joint
            .map(|t| schema::prefixed(schema::TARGET, &schema::joint_rotation(t)));
        if let Some(target) = &target {
            header.push(rad_s2(&schema::peak(target)));
        }
        header.push("notes".into());
        for name in std::iter::once(&j).chain(&target) {
            for &f in &self.srs.frequency_hz {
                header.push(rad_s2(&schema::at_frequency(&schema::spectrum(name), f)));
            }
        }
        let mut w = Writer::new(header);
        for row in &self.records {
            w.text(&row.record)
                .text(row.status.name())
                .text(row.error.as_deref().unwrap_or(""))
                .text(row.flight.as_deref().unwrap_or(""));
            match row.samples {
                Some(n) => w.value(n),
                None => w.text(""),
            };
            w.optional(row.dt_s)
                .optional(row.bias_rad_s2)
                .optional(row.measured_peak_rad_s2)
                .optional(row.predicted_peak_rad_s2)
                .optional(row.torque.peak)
                .optional(row.torque.std)
                .optional(row.lambda_relative)
                .text(row.criterion.as_deref().unwrap_or(""))
                .optional(row.residual_rms_rad_s2)
                .optional(row.noise_rms_rad_s2);
            if self.target_joint.is_some() {
                w.optional(row.target_peak_rad_s2);
            }
            w.text(&row.notes.join("; "));
            let spectrum = |w: &mut Writer, values: &[f64]| {
                for k in 0..self.srs.frequency_hz.len() {
                    w.optional(values.get(k).copied());
                }
            };
            spectrum(&mut w, &row.srs_rad_s2);
            if self.target_joint.is_some() {
                spectrum(&mut w, &row.target_srs_rad_s2);
            }
            w.end_row();
        }
        w.finish()
    }

    /// Writes `summary.json` and `summary.csv` into `dir`, each atomically.
    pub fn write(&self, dir: &Path) -> Result<(), BatchError> {
        for (name, text) in [(SUMMARY_JSON, self.to_json()), (SUMMARY_CSV, self.to_csv())] {
            let path = dir.join(name);
            crate::io::write_bytes(&path, text.as_bytes())?;
        }
        Ok(())
    }

    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<Summary, BatchError> {
        let path = dir.join(SUMMARY_JSON);
        let text = fs::read_to_string(&path).map_err(|e| {
            BatchError::Data(format!(
                "{}: cannot read the batch summary ({e}); is {} a batch's output folder?",
                path.display(),
                dir.display()
            ))
        })?;
        serde_json::from_str(&text).map_err(|e| {
            BatchError::Data(format!("{}: not a beco batch summary: {e}", path.display()))
        })
    }
}

/// The units of a summary written before it said them (its torques were `_in_lb`).
fn inch_pound() -> System {
    System::InchPound
}

pub const SUMMARY_JSON: &str = "summary.json";
pub const SUMMARY_CSV: &str = "summary.csv";

/// Combines the summaries of the batch output folders `dirs` into `out`: the rows of
/// all, sorted by key, in a summary equal byte for byte to that of the unsharded run.
/// The shards must share the fingerprint (program, specs, options); when they are
/// shards, all `count` of them must be there, each once, with all their records.
/// Record folders (`records/KEY/`) not already in `out` are copied there, so that
/// `out` holds what an unsharded run would have written.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, BatchError> {
    if dirs.is_empty() {
        return Err(BatchError::Usage(
            "--merge needs the shards' output folders".into(),
        ));
    }
    let summaries = dirs
        .iter()
        .map(|d| Summary::read(d))
        .collect::<Result<Vec<_>, _>>()?;
    let first = &summaries[0];
    for (dir, summary) in dirs.iter().zip(&summaries).skip(1) {
        if summary.fingerprint != first.fingerprint || summary.format != first.format {
            return Err(BatchError::Data(format!(
                "{}: ran with other specs, options or program ({} {}) than {} ({} {})",
                dir.display(),
                summary.program,
                &summary.fingerprint[..12.min(summary.fingerprint.len())],
                dirs[0].display(),
                first.program,
                &first.fingerprint[..12.min(first.fingerprint.len())],
            )));
        }
    }
    let shards: Vec<&ShardInfo> = summaries.iter().filter_map(|s| s.shard.as_ref()).collect();
    if !shards.is_empty() {
        if shards.len() != summaries.len() {
            return Err(BatchError::Data(
                "some folders are shards and some are not: merge the shards of one batch".into(),
            ));
        }
        let count = shards[0].count;
        let of_records = shards[0].of_records;
        let mut seen = BTreeSet::new();
        for (dir, shard) in dirs.iter().zip(&shards) {
            if shard.count != count || shard.of_records != of_records {
                return Err(BatchError::Data(format!(
                    "{}: shard {}/{} of {} records does not belong with shard {}/{} of {} records",
                    dir.display(),
                    shard.index,
                    shard.count,
                    shard.of_records,
                    shards[0].index,
                    count,
                    of_records
                )));
            }
            if !seen.insert(shard.index) {
                return Err(BatchError::Data(format!(
                    "{}: shard {}/{} given twice",
                    dir.display(),
                    shard.index,
                    count
                )));
            }
        }
        let missing: Vec<String> = (1..=count)
            .filter(|k| !seen.contains(k))
            .map(|k| format!("{k}/{count}"))
            .collect();
        if !missing.is_empty() {
            return Err(BatchError::Data(format!(
                "shard(s) {} missing",
                missing.join(", ")
            )));
        }
        let rows: usize = summaries.iter().map(|s| s.records.len()).sum();
        if rows != of_records {
            return Err(BatchError::Data(format!(
                "the shards list {rows} records; the batch has {of_records}"
            )));
        }
    }
    let mut merged = first.clone();
    merged.shard = None;
    merged.records = summaries.iter().flat_map(|s| s.records.clone()).collect();
    merged.finish();
    if let Some(w) = merged
        .records
        .windows(2)
        .find(|w| w[0].record == w[1].record)
    {
        return Err(BatchError::Data(format!(
            "{} is in more than one of the folders",
            w[0].record
        )));
    }
    // The output may be one of the shards' folders (its records are already there).
    let _lock = crate::io::OutputLock::acquire(out, &[])?;
    let out_id = crate::io::FileId::of(out);
    for (dir, summary) in dirs.iter().zip(&summaries) {
        if crate::io::FileId::of(dir) == out_id {
            continue;
        }
        for row in &summary.records {
            let from = super::record_dir(dir, &row.record);
            let to = super::record_dir(out, &row.record);
            if from.is_dir() && super::complete_row(&to, &row.hash).is_none() {
                super::copy_record_dir(&from, &to)?;
            }
        }
    }
    merged.write(out)?;
    Ok(merged)
}
