//! `beco update SPEC --modes MODES.csv --vary 44-45,43-44 --out updated.toml`, or
//! `--records RECORD...`: the spec's stiffnesses, inertias and damping adjusted so that
//! its modes match measured ones, or the ones identified in flight records (see
//! `beco::pipeline::update`), reported, and written as an updated spec.

use super::{load_model, DataError, Format, UsageError};
use anyhow::{Context, Result};
use beco::io::measured;
use beco::model::RecordHash;
use beco::pipeline::identify;
use beco::pipeline::update::{self, DampingChoice, Updater, Vary};
use beco::pipeline::RecoveryOptions;
use beco::update::{Update, UpdateOptions};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML) to update.
    spec: PathBuf,
    /// Measured modes: a CSV table with columns source, mode, frequency_hz,
    /// frequency_std_hz, damping_ratio, damping_std (only frequency_hz is required; a
    /// mode left empty is paired with the model mode nearest in frequency).
    #[arg(long, value_name = "CSV", required_unless_present = "records")]
    modes: Option<PathBuf>,
    /// Flight records (MCAP, CSV) of the vehicle: their modes are identified as
    /// `beco identify` does (the records' free response after the forcing, paired with
    /// the spec's modes), pooled over the records, their spread between records taken as
    /// the measurement's σ.
    #[arg(long, value_name = "RECORD", num_args = 1.., conflicts_with = "modes")]
    records: Vec<PathBuf>,
    #[command(flatten)]
    vary: VaryArgs,
    /// Write the updated spec here (.toml): the original's text with the new values,
    /// the measured modes as [reference], and the provenance and posterior as [update].
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

/// What an update varies, shared by `update` and `qualify --update-model`.
#[derive(Debug, Clone, clap::Args)]
pub struct VaryArgs {
    /// Springs to vary, `A-B,C-D` (joint ids or point names). Without --vary and
    /// --vary-inertia: every spring and inertia of the spec's [uncertainty].
    #[arg(long, value_name = "A-B,...")]
    pub vary: Option<String>,
    /// Joints whose inertia to vary, `J,K`.
    #[arg(long, value_name = "J,...")]
    pub vary_inertia: Option<String>,
    /// Damping: uniform (one factor on every mode), per-mode (a common factor and each
    /// measured mode its own on top), or none. Default: as the spec's [uncertainty] says, none if it gives no
    /// damping σ.
    #[arg(long)]
    pub damping: Option<String>,
    /// Prior 1σ in percent (log-normal) for varied parameters that the spec's
    /// [uncertainty] does not list.
    #[arg(long, value_name = "PCT")]
    pub prior_pct: Option<f64>,
}

impl VaryArgs {
    /// What to vary, as the library takes it.
    pub fn vary(&self) -> Result<Vary> {
        let damping = match self.damping.as_deref() {
            None => DampingChoice::FromSpec,
            Some(text) => DampingChoice::parse(text).ok_or_else(|| {
                UsageError(format!("--damping `{text}`: uniform, per-mode or none"))
            })?,
        };
        Ok(Vary {
            damping,
            prior_pct: self.prior_pct,
            ..Vary::from_lists(self.vary.as_deref(), self.vary_inertia.as_deref())
        })
    }
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    if let Some(out) = &args.out {
        check_output(&args.spec, out)?;
    }
    let updater = Updater::new(&model, &args.vary.vary()?, UpdateOptions::default())?;
    let (result, records) = match &args.modes {
        Some(modes) => from_table(&updater, modes)?,
        None => from_records(&updater, &args.records)?,
    };
    for warning in &result.warnings {
        eprintln!("beco: warning: {warning}");
    }
    match args.format {
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&update::to_json(&result))?
        ),
        _ => print!("{}", update::report(&model, &result)),
    }
    if let Some(out) = &args.out {
        update::write_spec(&model, &args.spec, &result, records, out)?;
        eprintln!("beco: wrote {}", out.display());
    }
    Ok(())
}

/// The update against a measured-mode table, and the table's hash.
fn from_table(updater: &Updater, modes: &Path) -> Result<(Update, Vec<RecordHash>)> {
    let text = std::fs::read_to_string(modes)
        .with_context(|| format!("{}: cannot read the measured modes", modes.display()))?;
    let measured = measured::from_csv_str(&text, &modes.display().to_string())?;
    let (targets, unpaired) = updater.pair_measured(&measured);
    for (m, reason) in &unpaired {
        eprintln!(
            "beco: warning: {}: measured mode {:.3} Hz ({}) is left out: {reason}",
            modes.display(),
            m.frequency_hz,
            m.source
        );
    }
    let result = updater
        .update(&targets)
        .with_context(|| format!("{}: update", updater.model().origin()))?;
    let hash = RecordHash {
        path: modes.display().to_string(),
        sha256: beco::io::sha256_hex(text.as_bytes()),
    };
    Ok((result, vec![hash]))
}

/// The update against the modes identified in flight records (in two passes, see
/// `Updater::update_from_records`), and their hashes; any record that cannot be
/// identified is an error.
fn from_records(updater: &Updater, paths: &[PathBuf]) -> Result<(Update, Vec<RecordHash>)> {
    let model = updater.model();
    let records = paths
        .iter()
        .map(|path| Ok((path.clone(), identify::read_named(path)?)))
        .collect::<Result<Vec<_>>>()?;
    let update = updater
        .update_from_records(&records, RecoveryOptions::default())
        .with_context(|| format!("{}: update", model.origin()))?;
    if let Some((_, why)) = update.failed.first() {
        return Err(DataError(why.clone()).into());
    }
    for (path, flight) in paths.iter().zip(&update.flights) {
        eprintln!(
            "beco: {}: {} modes identified in {:.3}–{:.3} s, {} paired with the spec's",
            path.display(),
            flight.identification.modes.len(),
            flight.window_s.0,
            flight.window_s.1,
            flight.pairing.pairs.len()
        );
    }
    for why in &update.left_out {
        eprintln!("beco: warning: {why}");
    }
    let result = update.update;
    let hashes = paths
        .iter()
        .map(|path| {
            let bytes =
                std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
            Ok(RecordHash {
                path: path.display().to_string(),
                sha256: beco::io::sha256_hex(&bytes),
            })
        })
        .collect::<Result<_>>()?;
    Ok((result, hashes))
}

/// Refuses to overwrite the input spec, and output that is not `.toml`.
pub fn check_output(spec: &Path, out: &Path) -> Result<()> {
    if out.extension().is_none_or(|e| e != "toml") {
        return Err(UsageError(format!(
            "{}: the updated spec must end in .toml",
            out.display()
        ))
        .into());
    }
    let same = match (spec.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Err(UsageError(format!(
            "{}: --out would overwrite the spec being updated; write the update elsewhere",
            out.display()
        ))
        .into());
    }
    Ok(())
}
