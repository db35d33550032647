//! `beco modes SPEC`: free-free modes, their comparison with a published table, plots.

use super::{load_model, resolve_points, Format, UsageError};
use anyhow::{Context, Result};
use beco::modal::{self, Comparison, Modes};
use beco::model::{JointId, Model};
use serde_json::json;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Modes listed by the table format when `--count` is not given.
const TABLE_DEFAULT_COUNT: usize = 12;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML).
    spec: PathBuf,
    /// Number of elastic modes to list (the rigid-body modes are always listed).
    /// Default: all for json/csv, 12 for the table.
    #[arg(long)]
    count: Option<usize>,
    /// Joints whose mode-shape components to list: point names or joint ids, comma
    /// separated. Default: every joint for json/csv, the named points for the table.
    #[arg(long)]
    at: Option<String>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Compare with the spec's reference table (frequency, φ at its joints, % deviation).
    #[arg(long)]
    compare: bool,
    /// Draw the mode shapes against station, one panel per listed elastic mode (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Accept a model that falls apart into several parts.
    #[arg(long)]
    allow_disconnected: bool,
    /// Solution method: `auto` (dense for all modes and for models under 1000 degrees of
    /// freedom, sparse Lanczos for the lowest `--count` modes of larger ones), `dense`
    /// (all modes; `direct` is the same), `lanczos` (the lowest `--count` modes by
    /// shift-invert Lanczos on the sparse stiffness), or `cms`: Craig-Bampton component
    /// mode synthesis (`--split`, `--keep`), shown against the dense solution.
    #[arg(long, value_enum, default_value_t = Method::Auto)]
    method: Method,
    /// Joint (name or id) at which `--method cms` splits the model into substructures.
    #[arg(long, value_name = "POINT")]
    split: Option<String>,
    /// Fixed-interface modes kept per substructure by `--method cms`.
    #[arg(long, default_value_t = 20)]
    keep: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Method {
    Auto,
    #[value(alias = "direct")]
    Dense,
    Lanczos,
    Cms,
}

/// The Craig-Bampton solution beside the direct one.
struct Synthesis {
    split_id: JointId,
    keep: usize,
    kept: Vec<usize>,
    direct: Modes,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(plot) = &args.plot {
        super::check_outputs(
            &[(plot.clone(), "--plot".into())],
            std::slice::from_ref(&args.spec),
        )?;
    }
    let model = load_model(&args.spec, args.allow_disconnected)?;
    if args.compare && model.reference().is_none() {
        return Err(UsageError(format!(
            "{}: --compare needs a [reference] table in the spec, and it has none",
            model.origin()
        ))
        .into());
    }
    // The modes asked for: what the format lists by default, unless `--count` says.
    let wanted = args
        .count
        .or((args.format == Format::Table).then_some(TABLE_DEFAULT_COUNT));
    let solve = |method| modal::solve_with(&model, wanted, method);
    let (modes, synthesis) = match args.method {
        Method::Auto => (solve(modal::Method::Auto)?, None),
        Method::Dense => (solve(modal::Method::Dense)?, None),
        Method::Lanczos => (solve(modal::Method::Lanczos)?, None),
        Method::Cms => {
            let split = args
                .split
                .as_deref()
                .ok_or_else(|| UsageError("--method cms needs --split JOINT".into()))?;
            let split = model.resolve_point(split)?;
            let (modes, reduction) = beco::synthesis::cms::solve(&model, split, args.keep)
                .with_context(|| format!("{}: component mode synthesis", model.origin()))?;
            let synthesis = Synthesis {
                split_id: model.joints()[split].id,
                keep: args.keep,
                kept: reduction.kept,
                direct: modal::solve(&model)?,
            };
            (modes, Some(synthesis))
        }
    };
    let elastic = modes.len() - modes.rigid_count;
    let count = args
        .count
        .unwrap_or(match args.format {
            Format::Table => TABLE_DEFAULT_COUNT,
            _ => elastic,
        })
        .min(elastic);
    let listed: Vec<usize> = (0..modes.rigid_count + count).collect();
    let at = match &args.at {
        Some(list) => resolve_points(&model, list)?,
        None if args.format == Format::Table => default_table_joints(&model),
        None => (0..model.len()).collect(),
    };
    let comparison = model
        .reference()
        .as_ref()
        .filter(|_| args.compare)
        .map(|table| modal::compare(&model, &modes, table));

    let text = match args.format {
        Format::Table => {
            let mut text = table(&model, &modes, &listed, &at, comparison.as_ref());
            if let Some(s) = &synthesis {
                text += &synthesis_table(s, &modes, &listed);
            }
            text
        }
        Format::Json => {
            let mut value = to_json(&model, &modes, &listed, &at, comparison.as_ref());
            if let Some(s) = &synthesis {
                value["synthesis"] = synthesis_json(s, &modes, &listed);
            }
            serde_json::to_string_pretty(&value)? + "\n"
        }
        Format::Csv => match &comparison {
            Some(c) => comparison_csv(c),
            None => modes_csv(&model, &modes, &listed, &at),
        },
    };
    print!("{text}");
    if let Some(path) = &args.plot {
        let elastic_listed: Vec<usize> = listed
            .iter()
            .copied()
            .filter(|&r| !modes.is_rigid(r))
            .collect();
        beco::plot::mode_shapes(
            &model,
            &modes,
            &elastic_listed,
            args.resolution.figure(path),
        )?;
        eprintln!("beco: wrote {}", path.display());
    }
    Ok(())
}

/// The named points, or the first joints when the spec names none.
fn default_table_joints(model: &Model) -> Vec<usize> {
    let mut joints: Vec<usize> = model
        .points()
        .values()
        .filter_map(|&id| model.joint_index(id))
        .collect();
    if let Some(reference) = &model.reference() {
        joints.extend(
            reference
                .joints
                .iter()
                .filter_map(|&id| model.joint_index(id)),
        );
    }
    joints.sort_unstable();
    joints.dedup();
    if joints.is_empty() {
        joints = (0..model.len().min(4)).collect();
    }
    joints
}

fn joint_heading(model: &Model, joint: usize) -> String {
    let id = model.joints()[joint].id;
    match model.point_name(id) {
        Some(name) => format!("φ{id} ({name})"),
        None => format!("φ{id}"),
    }
}

fn table(
    model: &Model,
    modes: &Modes,
    listed: &[usize],
    at: &[usize],
    comparison: Option<&Comparison>,
) -> String {
    let mut out = String::new();
    let units = &model.units();
    let _ = writeln!(out, "{} ({})", model.name(), model.origin());
    let _ = writeln!(
        out,
        "{} joints, {} springs, {} rigid-body mode(s); shapes normalized to φᵀ(I/g)φ = 1 ({}), \
         largest component positive",
        model.len(),
        model.springs().len(),
        modes.rigid_count,
        units.system.mass_inertia_label()
    );
    let massless = model
        .joints()
        .iter()
        .filter(|j| j.mass_inertia == 0.0)
        .count();
    if massless > 0 {
        let _ = writeln!(out, "{massless} massless joint(s) condensed out statically");
    }
    let _ = writeln!(out);
    let headings: Vec<String> = at.iter().map(|&j| joint_heading(model, j)).collect();
    let widths: Vec<usize> = headings.iter().map(|h| h.chars().count().max(12)).collect();
    let _ = write!(
        out,
        "{:>5} {:>8} {:>11} {:>10}",
        "mode", "elastic", "frequency_hz", "gen_mass"
    );
    for (h, width) in headings.iter().zip(&widths) {
        let _ = write!(out, "  {h:>width$}");
    }
    let _ = writeln!(out);
    for &r in listed {
        let elastic = modes
            .elastic_index(r)
            .map_or("rigid".to_string(), |e| e.to_string());
        let _ = write!(
            out,
            "{:>5} {:>8} {:>11.3} {:>10.6}",
            r + 1,
            elastic,
            modes.frequency_hz[r],
            modes.generalized_mass[r]
        );
        for (&j, width) in at.iter().zip(&widths) {
            let _ = write!(out, "  {:>width$.5e}", modes.component(r, j));
        }
        let _ = writeln!(out);
    }
    let elastic_total = modes.len() - modes.rigid_count;
    let shown = listed.len() - modes.rigid_count;
    if shown < elastic_total {
        let _ = writeln!(
            out,
            "({} more elastic modes up to {:.1} Hz; --count to list them)",
            elastic_total - shown,
            modes.frequency_hz[modes.len() - 1]
        );
    }
    if let Some(c) = comparison {
        out.push('\n');
        out.push_str(&comparison_table(c));
    }
    out
}

fn comparison_table(c: &Comparison) -> String {
    let mut out = String::new();
    let damped = c.rows.iter().any(|r| r.reference_zeta.is_some());
    let damping_tolerance = if damped {
        format!(", {} % in damping", c.damping_tolerance_pct)
    } else {
        String::new()
    };
    let _ = writeln!(
        out,
        "Compared with {} (tolerance {} % in frequency, {} % in shape{damping_tolerance}; computed φ signed to match)",
        c.source, c.frequency_tolerance_pct, c.shape_tolerance_pct
    );
    let _ = write!(
        out,
        "{:>5} {:>9} {:>11} {:>7}",
        "mode", "table_hz", "computed_hz", "dev_%"
    );
    for id in &c.joints {
        let _ = write!(
            out,
            "  {:>11} {:>11} {:>7}",
            format!("φ{id} table"),
            format!("φ{id} comp."),
            "dev_%"
        );
    }
    if damped {
        let _ = write!(out, "  {:>10} {:>10} {:>7}", "ζ table", "ζ comp.", "dev_%");
    }
    let _ = writeln!(out, "  status");
    let mut notes = Vec::new();
    for row in &c.rows {
        // A corrected misprint is marked `*`; its note says what the table prints.
        let printed = match row.printed_hz {
            Some(_) => format!("{:.2}*", row.reference_hz),
            None => format!("{:.2}", row.reference_hz),
        };
        let _ = write!(
            out,
            "{:>5} {:>9} {:>11} {:>7}",
            row.elastic_index,
            printed,
            row.computed_hz.map_or("-".into(), |f| format!("{f:.3}")),
            row.frequency_deviation_pct
                .map_or("-".into(), |d| format!("{d:+.2}"))
        );
        for k in 0..c.joints.len() {
            let computed = row.computed_shape.get(k);
            let deviation = row.shape_deviation_pct.get(k);
            let _ = write!(
                out,
                "  {:>11.4e} {:>11} {:>7}",
                row.reference_shape[k],
                computed.map_or("-".into(), |v| format!("{v:.4e}")),
                deviation
                    .filter(|_| !row.vanishing)
                    .map_or("-".into(), |d| format!("{d:+.1}"))
            );
        }
        if damped {
            let number = |v: Option<f64>, f: fn(f64) -> String| v.map_or("-".into(), f);
            let _ = write!(
                out,
                "  {:>10} {:>10} {:>7}",
                number(row.reference_zeta, |z| format!("{z:.4}")),
                number(row.computed_zeta, |z| format!("{z:.4}")),
                number(row.damping_deviation_pct, |d| format!("{d:+.1}"))
            );
        }
        let status = match (row.within(), row.known_discrepancy) {
            (true, _) if row.vanishing => "ok (vanishes)".to_string(),
            (true, _) => "ok".to_string(),
            (false, true) => "known discrepancy".to_string(),
            (false, false) => {
                let mut what = Vec::new();
                if !row.frequency_within {
                    what.push("frequency");
                }
                if !row.shape_within {
                    what.push("shape");
                }
                if !row.damping_within {
                    what.push("damping");
                }
                format!("BEYOND TOLERANCE ({})", what.join(", "))
            }
        };
        let _ = write!(out, "  {status}");
        if let Some(note) = &row.note {
            let number = match notes.iter().position(|n| n == note) {
                Some(i) => i + 1,
                None => {
                    notes.push(note.clone());
                    notes.len()
                }
            };
            let _ = write!(out, " [{number}]");
        }
        let _ = writeln!(out);
    }
    for (i, note) in notes.iter().enumerate() {
        let _ = writeln!(out, "  [{}] {}", i + 1, note);
    }
    out
}

fn to_json(
    model: &Model,
    modes: &Modes,
    listed: &[usize],
    at: &[usize],
    comparison: Option<&Comparison>,
) -> serde_json::Value {
    let rows: Vec<serde_json::Value> = listed
        .iter()
        .map(|&r| {
            let shape: serde_json::Map<String, serde_json::Value> = at
                .iter()
                .map(|&j| {
                    (
                        model.joints()[j].id.to_string(),
                        json!(modes.component(r, j)),
                    )
                })
                .collect();
            json!({
                "index": r + 1,
                "elastic_index": modes.elastic_index(r),
                "frequency_hz": modes.frequency_hz[r],
                "omega2_rad2_s2": modes.omega2[r],
                "generalized_mass": modes.generalized_mass[r],
                "rigid": modes.is_rigid(r),
                "shape": shape,
            })
        })
        .collect();
    let mut value = json!({
        "model": model.name(),
        "spec": model.origin(),
        "joints": model.len(),
        "springs": model.springs().len(),
        "rigid_body_modes": modes.rigid_count,
        "units": {
            "frequency": "Hz",
            "generalized_mass": model.units().system.mass_inertia_label(),
            "shape": "rad per unit modal coordinate (unit generalized mass)",
            "station": model.units().station.label(),
        },
        "sign_rule": "largest-magnitude component of each mode positive",
        "modes": rows,
    });
    if let Some(c) = comparison {
        value["comparison"] = serde_json::to_value(c).unwrap_or_default();
    }
    value
}

fn modes_csv(model: &Model, modes: &Modes, listed: &[usize], at: &[usize]) -> String {
    let mut out = String::from("index,elastic_index,rigid,frequency_hz,generalized_mass");
    for &j in at {
        let _ = write!(out, ",phi_{}", model.joints()[j].id);
    }
    out.push('\n');
    for &r in listed {
        let _ = write!(
            out,
            "{},{},{},{},{}",
            r + 1,
            modes
                .elastic_index(r)
                .map_or(String::new(), |e| e.to_string()),
            modes.is_rigid(r),
            modes.frequency_hz[r],
            modes.generalized_mass[r]
        );
        for &j in at {
            let _ = write!(out, ",{:e}", modes.component(r, j));
        }
        out.push('\n');
    }
    out
}

fn comparison_csv(c: &Comparison) -> String {
    let mut out =
        String::from("elastic_index,table_hz,printed_hz,computed_hz,frequency_deviation_pct");
    for id in &c.joints {
        let _ = write!(
            out,
            ",phi_{id}_table,phi_{id}_computed,phi_{id}_deviation_pct"
        );
    }
    let damped = c.rows.iter().any(|r| r.reference_zeta.is_some());
    if damped {
        out.push_str(",zeta_table,zeta_computed,zeta_deviation_pct");
    }
    out.push_str(",within_tolerance,known_discrepancy\n");
    let optional = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for row in &c.rows {
        let _ = write!(
            out,
            "{},{},{},{},{}",
            row.elastic_index,
            row.reference_hz,
            optional(row.printed_hz),
            optional(row.computed_hz),
            optional(row.frequency_deviation_pct)
        );
        for k in 0..c.joints.len() {
            let _ = write!(
                out,
                ",{:e},{},{}",
                row.reference_shape[k],
                optional(row.computed_shape.get(k).copied()),
                optional(row.shape_deviation_pct.get(k).copied())
            );
        }
        if damped {
            let _ = write!(
                out,
                ",{},{},{}",
                optional(row.reference_zeta),
                optional(row.computed_zeta),
                optional(row.damping_deviation_pct)
            );
        }
        let _ = writeln!(out, ",{},{}", row.within(), row.known_discrepancy);
    }
    out
}

/// Per mode: (index, CMS frequency, direct frequency, error per cent).
fn synthesis_errors(s: &Synthesis, modes: &Modes, listed: &[usize]) -> Vec<(usize, f64, f64, f64)> {
    listed
        .iter()
        .filter(|&&r| !modes.is_rigid(r) && r < s.direct.len())
        .map(|&r| {
            let (cms, direct) = (modes.frequency_hz[r], s.direct.frequency_hz[r]);
            (r + 1, cms, direct, 100.0 * (cms - direct) / direct)
        })
        .collect()
}

fn synthesis_table(s: &Synthesis, modes: &Modes, listed: &[usize]) -> String {
    let mut out = format!(
        "\nCraig-Bampton synthesis split at joint {}, {} fixed-interface modes kept per substructure \
         (kept: {:?}; {} degrees of freedom against {} direct)\n{:>5} {:>12} {:>12} {:>10}\n",
        s.split_id,
        s.keep,
        s.kept,
        modes.len(),
        s.direct.len(),
        "mode",
        "cms_hz",
        "direct_hz",
        "error_%"
    );
    for (index, cms, direct, error) in synthesis_errors(s, modes, listed) {
        let _ = writeln!(out, "{index:>5} {cms:>12.4} {direct:>12.4} {error:>10.2e}");
    }
    out
}

fn synthesis_json(s: &Synthesis, modes: &Modes, listed: &[usize]) -> serde_json::Value {
    let rows: Vec<serde_json::Value> = synthesis_errors(s, modes, listed)
        .into_iter()
        .map(|(index, cms, direct, error)| {
            json!({"index": index, "cms_hz": cms, "direct_hz": direct, "error_pct": error})
        })
        .collect();
    json!({
        "method": "craig-bampton",
        "split_joint": s.split_id,
        "keep": s.keep,
        "kept_per_substructure": s.kept,
        "modes": rows,
    })
}
