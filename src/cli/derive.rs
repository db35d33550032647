//! `beco derive COMPONENT_FILE`: the derivation of a component (modal-survey data,
//! engine models) step by step beside the memorandum's values, and its equivalent
//! branches as a spec fragment.

use super::{Format, UsageError};
use anyhow::Result;
use beco::model::JointId;
use beco::synthesis::Component;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Component file (TOML: kind = "modal", "survey", "atlas_engine" or "centaur_engine").
    component: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Write the equivalent branches as a spec fragment (TOML) to this file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Joint id of the attachment, for --out.
    #[arg(long)]
    attach: Option<JointId>,
    /// Joint ids of the new branch joints, comma separated, for --out.
    #[arg(long, value_delimiter = ',')]
    branch_ids: Vec<JointId>,
    /// Identical components at the attachment (their branches are combined).
    #[arg(long, default_value_t = 1)]
    count: usize,
}

pub fn run(args: Args) -> Result<()> {
    let component = Component::load(&args.component)?;
    let text = match args.format {
        Format::Table => table(&component),
        Format::Json => serde_json::to_string_pretty(&component.derivation)? + "\n",
        Format::Csv => csv(&component),
    };
    print!("{text}");
    if let Some(path) = &args.out {
        let attach = args
            .attach
            .ok_or_else(|| UsageError("--out needs --attach JOINT".into()))?;
        let fragment = component
            .branch_fragment(attach, &args.branch_ids, args.count)
            .map_err(|e| UsageError(e.to_string()))?;
        beco::io::write_bytes(path, fragment.as_bytes())?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

fn table(component: &Component) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} ({})",
        component.name,
        component.source.as_deref().unwrap_or("no source given")
    );
    if let Some(d) = &component.derivation.description {
        let _ = writeln!(out, "{d}");
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "{:<22} {:>14} {:<11} {:>14} {:>8}  what",
        "quantity", "computed", "unit", "memorandum", "dev_%"
    );
    let mut notes = Vec::new();
    for step in &component.derivation.steps {
        let mark = match &step.note {
            Some(note) => {
                notes.push(note.as_str());
                format!(" [{}]", notes.len())
            }
            None => String::new(),
        };
        let _ = writeln!(
            out,
            "{:<22} {:>14.6e} {:<11} {:>14} {:>8}  {}{mark}",
            step.key,
            step.value,
            step.unit,
            step.memorandum.map_or("-".into(), |m| format!("{m:.6e}")),
            step.deviation_pct()
                .map_or("-".into(), |d| format!("{d:+.2}")),
            step.description
        );
    }
    for (i, note) in notes.iter().enumerate() {
        let _ = writeln!(out, "  [{}] {note}", i + 1);
    }
    out
}

fn csv(component: &Component) -> String {
    let mut out = String::from("quantity,computed,unit,memorandum,deviation_pct,description\n");
    for s in &component.derivation.steps {
        let _ = writeln!(
            out,
            "{},{},{},{},{},\"{}\"",
            s.key,
            s.value,
            s.unit,
            s.memorandum.map_or(String::new(), |m| m.to_string()),
            s.deviation_pct().map_or(String::new(), |d| d.to_string()),
            s.description.replace('"', "'")
        );
    }
    out
}
