//! `beco tune SPEC --mode R --target-hz F --vary A-B`: the inverse solution (model
//! updating) of one stiffness or inertia for a measured frequency.

use super::{load_model, UsageError};
use anyhow::{Context, Result};
use beco::modal;
use beco::synthesis::tune::{tune_model, Vary};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model spec (TOML).
    spec: PathBuf,
    /// Elastic mode to place (1-based).
    #[arg(long)]
    mode: usize,
    /// Its measured frequency, Hz.
    #[arg(long)]
    target_hz: f64,
    /// The spring to vary, as `A-B` (joint ids or point names).
    #[arg(long, value_name = "A-B", conflicts_with = "vary_inertia")]
    vary: Option<String>,
    /// Or the joint whose inertia to vary (name or id).
    #[arg(long, value_name = "JOINT")]
    vary_inertia: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    let model = load_model(&args.spec, false)?;
    if args.mode == 0 || !(args.target_hz.is_finite() && args.target_hz > 0.0) {
        return Err(UsageError("--mode is 1-based and --target-hz must be positive".into()).into());
    }
    let vary = match (&args.vary, &args.vary_inertia) {
        (Some(spring), None) => Vary::Spring(beco::pipeline::update::find_spring(&model, spring)?),
        (None, Some(joint)) => Vary::Inertia(model.resolve_point(joint)?),
        _ => return Err(UsageError("give --vary A-B or --vary-inertia JOINT".into()).into()),
    };
    let before = modal::solve(&model)?;
    let (solved, updated) = tune_model(&model, vary, args.mode, args.target_hz)
        .with_context(|| format!("{}: inverse solution", model.origin()))?;
    let after = modal::solve(&updated)?;
    let units = &model.units();
    match vary {
        Vary::Spring(s) => {
            let factor = units.stiffness.to_consistent();
            let spring = &model.springs()[s];
            println!(
                "spring {}-{}: k = {:.6e} {} (was {:.6e}), after {} Newton iterations",
                model.joints()[spring.a].id,
                model.joints()[spring.b].id,
                solved.value / factor,
                units.stiffness.label(),
                spring.k / factor,
                solved.iterations
            );
        }
        Vary::Inertia(j) => {
            let factor = units.inertia.to_mass_inertia(units.system, model.g_in_s2());
            println!(
                "joint {}: inertia = {:.6e} (was {:.6e}) in the spec's inertia unit, after {} Newton iterations",
                model.joints()[j].id,
                solved.value / factor,
                model.joints()[j].inertia,
                solved.iterations
            );
        }
    }
    println!("{:>8} {:>12} {:>12}", "elastic", "before_hz", "after_hz");
    let rigid = before.rigid_count;
    let shown = (args.mode + 3).min(before.len() - rigid);
    for e in 1..=shown {
        let mark = if e == args.mode { "  <- target" } else { "" };
        println!(
            "{e:>8} {:>12.4} {:>12.4}{mark}",
            before.frequency_hz[rigid + e - 1],
            after.frequency_hz[rigid + e - 1]
        );
    }
    Ok(())
}
