//! `beco update SPEC --modes MODES.csv --vary 44-45,43-44 --out updated.toml`: the
//! spec's stiffnesses, inertias and damping adjusted so that its modes match measured
//! ones (see `beco::update`), reported, and written as an updated spec.

use super::{load_model, Format, UsageError};
use anyhow::{Context, Result};
use beco::modal;
use beco::model::{DampingScope, Model, Parameter, RecordHash};
use beco::update::measured;
use beco::update::write::{self, Provenance};
use beco::update::{self, ModalTarget, Prior, Update, UpdateOptions};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A measured mode pairs with the nearest model mode only within this distance, %.
const PAIRING_DISTANCE_PCT: f64 = 15.0;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML) to update.
    spec: PathBuf,
    /// Measured modes: a CSV table with columns source, mode, frequency_hz,
    /// frequency_std_hz, damping_ratio, damping_std (only frequency_hz is required; a
    /// mode left empty is paired with the model mode nearest in frequency).
    #[arg(long, value_name = "CSV")]
    modes: PathBuf,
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
    /// Damping: uniform (one factor on every mode), per-mode (each measured mode its
    /// own), or none. Default: as the spec's [uncertainty] says, none if it gives no
    /// damping σ.
    #[arg(long)]
    pub damping: Option<String>,
    /// Prior 1σ in percent (log-normal) for varied parameters that the spec's
    /// [uncertainty] does not list.
    #[arg(long, value_name = "PCT")]
    pub prior_pct: Option<f64>,
}

impl VaryArgs {
    /// The parameters to vary with their priors; per-mode damping covers the modes
    /// that `targets` measure.
    pub fn priors(&self, model: &Model, targets: &[ModalTarget]) -> Result<Vec<Prior>> {
        if let Some(p) = self.prior_pct {
            if !(p.is_finite() && p > 0.0 && p <= 100.0) {
                return Err(UsageError(format!("--prior-pct {p}: give 0 < PCT ≤ 100")).into());
            }
        }
        let mut parameters: Vec<Parameter> = Vec::new();
        if self.vary.is_none() && self.vary_inertia.is_none() {
            let u = model.uncertainty();
            parameters.extend(u.springs().iter().map(|s| Parameter::Stiffness(s.index)));
            parameters.extend(u.inertias().iter().map(|s| Parameter::Inertia(s.index)));
        }
        for text in split(self.vary.as_deref()) {
            parameters.push(Parameter::Stiffness(super::tune::find_spring(model, text)?));
        }
        for text in split(self.vary_inertia.as_deref()) {
            parameters.push(Parameter::Inertia(model.resolve_point(text)?));
        }
        let damping = match self.damping.as_deref() {
            None => model
                .uncertainty()
                .damping_sigma_pct()
                .map(|_| model.uncertainty().damping_scope()),
            Some("none") => None,
            Some(text) => Some(DampingScope::parse(text).ok_or_else(|| {
                UsageError(format!("--damping `{text}`: uniform, per-mode or none"))
            })?),
        };
        match damping {
            Some(DampingScope::Uniform) => parameters.push(Parameter::DampingUniform),
            Some(DampingScope::PerMode) => {
                let mut modes: Vec<usize> = targets
                    .iter()
                    .filter(|t| t.damping_ratio.is_some())
                    .map(|t| t.elastic_mode)
                    .collect();
                modes.sort_unstable();
                modes.dedup();
                parameters.extend(modes.into_iter().map(Parameter::DampingMode));
            }
            None => {}
        }
        if parameters.is_empty() {
            return Err(UsageError(format!(
                "{}: nothing to vary: the spec's [uncertainty] lists nothing; give --vary A-B, --vary-inertia J or --damping",
                model.origin()
            ))
            .into());
        }
        parameters
            .into_iter()
            .map(|parameter| {
                let sigma_pct = parameter
                    .prior_sigma_pct(model)
                    .or(self.prior_pct)
                    .ok_or_else(|| {
                        UsageError(format!(
                            "{}: {} has no prior σ: list it in the spec's [uncertainty] or give --prior-pct",
                            model.origin(),
                            parameter.name(model)
                        ))
                    })?;
                Ok(Prior {
                    parameter,
                    sigma_pct,
                })
            })
            .collect()
    }
}

fn split(list: Option<&str>) -> impl Iterator<Item = &str> {
    list.unwrap_or("")
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    if let Some(out) = &args.out {
        check_output(&args.spec, out)?;
    }
    let text = std::fs::read_to_string(&args.modes)
        .with_context(|| format!("{}: cannot read the measured modes", args.modes.display()))?;
    let measured = measured::read_csv(&text, &args.modes.display().to_string())?;
    let modes = modal::solve(&model)?;
    let (targets, unpaired) = measured::pair(&measured, &modes, PAIRING_DISTANCE_PCT);
    for (m, reason) in &unpaired {
        eprintln!(
            "beco: warning: {}: measured mode {:.3} Hz ({}) is left out: {reason}",
            args.modes.display(),
            m.frequency_hz,
            m.source
        );
    }
    let priors = args.vary.priors(&model, &targets)?;
    let result = update::update(&model, &priors, &targets, &UpdateOptions::default())
        .with_context(|| format!("{}: update", model.origin()))?;
    for warning in &result.warnings {
        eprintln!("beco: warning: {warning}");
    }
    let records = vec![RecordHash {
        path: args.modes.display().to_string(),
        sha256: beco::io::sha256_hex(text.as_bytes()),
    }];
    match args.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&to_json(&result))?),
        _ => print!("{}", report(&model, &result)),
    }
    if let Some(out) = &args.out {
        write_spec(&model, &args.spec, &result, records, out)?;
        eprintln!("beco: wrote {}", out.display());
    }
    Ok(())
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

/// Writes the updated spec (atomically) and checks that it loads back as the updated
/// model; returns its text.
pub fn write_spec(
    model: &Model,
    spec_path: &Path,
    result: &Update,
    records: Vec<RecordHash>,
    out: &Path,
) -> Result<String> {
    let provenance = Provenance {
        by: format!("beco {}", env!("CARGO_PKG_VERSION")),
        date: beco::io::utc_date(),
        from_spec: spec_path.display().to_string(),
        from_spec_sha256: beco::io::sha256_hex(model.spec_text().as_bytes()),
        records,
    };
    let text = write::updated_spec(model.spec_text(), model, result, &provenance)?;
    // Components are found relative to the spec: the written one must load from `out`.
    let reloaded = Model::from_spec_str(&text, &out.display().to_string(), Default::default())
        .with_context(|| "the updated spec does not load back (a bug in beco update)")?;
    debug_assert_eq!(reloaded.springs().len(), result.model.springs().len());
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create the folder", dir.display()))?;
    }
    beco::io::write_bytes(out, text.as_bytes())
        .with_context(|| format!("{}: cannot write", out.display()))?;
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
