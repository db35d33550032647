//! `beco qualify`: the main job, end to end. With no arguments it runs on the shipped
//! records (`flight_data/`) and specs (`specs/`) and writes `out/`.

use super::UsageError;
use anyhow::{Context, Result};
use beco::pipeline::batch::{links_not_followed_note, record_files};
use beco::pipeline::monte_carlo::{self, ChainDistributions, ChainSpread};
use beco::pipeline::qualify::{self, DerivationOptions, FlightChain};
use beco::pipeline::report::{self, RunInputs};
use beco::pipeline::update::{self, ModelAgainstFlight, Updater};
use beco::shock::{SpecOptions, SrsOptions};
use beco::update::UpdateOptions;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Flight records, or folders of them (.mcap, .wav, .csv; searched recursively,
    /// the output folder skipped).
    #[arg(default_value = "flight_data")]
    records: Vec<PathBuf>,
    /// Spec of the flown vehicle, whose sensors the records carry.
    #[arg(long, default_value = "specs/ranger_final.toml")]
    spec: PathBuf,
    /// Spec of the vehicle to qualify.
    #[arg(long, default_value = "specs/surveyor_final.toml")]
    target: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    #[command(flatten)]
    deconvolution: super::DeconvolutionArgs,
    #[command(flatten)]
    monte_carlo: super::MonteCarloArgs,
    /// What the records give, comma-separated (as `deconvolve --output`): joints
    /// (their accelerometers), springs `A-B` (their strain gauges), sensor names, `all`.
    #[arg(long, default_value = "adapter_accelerometers")]
    output: String,
    /// Where the torque is applied on the target.
    #[arg(long, default_value = "gimbal_block")]
    target_input: String,
    /// The target's joint where the shaker drives the test article.
    #[arg(long, default_value = "field_joint")]
    field_joint: String,
    #[command(flatten)]
    srs: super::SrsArgs,
    #[command(flatten)]
    envelope: super::stages::EnvelopeArgs,
    /// Most straight-line segments of the specification.
    #[arg(long, default_value_t = 6)]
    segments: usize,
    #[command(flatten)]
    transient: super::stages::TransientArgs,
    /// Figures: svg, png, or none (a headless run draws nothing).
    #[arg(long, default_value = "svg")]
    plots: beco::plot::PlotFormat,
    #[command(flatten)]
    resolution: super::Resolution,
    /// Before the recovery, identify the modes of every record (as `beco identify`),
    /// update the flown vehicle's model from them (as `beco update --records`; what
    /// varies: the spec's [uncertainty], or --vary), write it to OUT/updated_spec.toml
    /// and run the chain with it.
    #[arg(long)]
    update_model: bool,
    #[command(flatten)]
    vary: super::update::VaryArgs,
}

pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let (mut chain, derivation) = plan(&args)?;
    // Before any record is read: the output folder is no input, can be made, and no
    // other run is writing into it (the lock is held until the run ends).
    let _lock = beco::io::OutputLock::acquire(&args.out, &args.records)?;
    let found = record_files(&args.records, Some(&args.out))?;
    let paths = found.files;
    let unreadable_count = found.unreadable.len();
    for (path, why) in &found.unreadable {
        eprintln!("beco: {}: cannot be read, left out: {why}", path.display());
    }
    if let Some(note) = links_not_followed_note(&found.links_not_followed) {
        eprintln!("beco: {note}");
    }
    if paths.is_empty() {
        return Err(UsageError(format!(
            "no records (.mcap, .wav, .csv) in {}",
            display_list(&args.records)
        ))
        .into());
    }
    check_derivation(&derivation, paths.len())?;
    let model_update = if args.update_model {
        let (updated_chain, update) = update_model(&args, chain, &paths)?;
        chain = updated_chain;
        Some(update)
    } else {
        None
    };
    eprintln!(
        "beco: qualify: {} record(s); {} → {}",
        paths.len(),
        args.spec.display(),
        args.target.display()
    );
    let done = AtomicUsize::new(0);
    let results = chain.analyze_all(&paths, &|path, result| {
        let k = done.fetch_add(1, Ordering::Relaxed) + 1;
        match result {
            Ok(f) => {
                eprintln!(
                    "beco: [{k}/{}] {}: torque peak {:.0} {} (λ {:.2e}, {}), field joint peak {:.3} rad/s²",
                    paths.len(), path.display(), f.recovery.torque_peak(), f.recovery.units.torque_display(),
                    f.recovery.deconvolution.lambda_relative, f.recovery.deconvolution.criterion,
                    f.carried.accel_peak_rad_s2()
                );
                super::warn_problems(&f.record);
                match &f.model_check {
                    Some(Ok(check)) => {
                        for warning in &check.warnings {
                            eprintln!("beco: warning: {}: {warning}", path.display());
                        }
                    }
                    Some(Err(reason)) => eprintln!("beco: warning: {}: {reason}", path.display()),
                    None => {}
                }
            }
            Err(e) => eprintln!("beco: [{k}/{}] {}: FAILED: {e}", paths.len(), path.display()),
        }
    });
    let mut flights = Vec::new();
    let mut failures: Vec<(PathBuf, String)> = found
        .unreadable
        .into_iter()
        .map(|(path, why)| (path, format!("cannot be read: {why}")))
        .collect();
    for (path, result) in paths.iter().zip(results) {
        match result {
            Ok(flight) => flights.push(flight),
            Err(e) => failures.push((path.clone(), format!("{e}"))),
        }
    }
    flights.sort_by_key(|f| beco::pipeline::stages::flight_order_key(&f.name));
    if flights.is_empty() {
        anyhow::bail!(beco::pipeline::PipelineError::Record {
            record: display_list(&args.records),
            problem: "no record could be used".into()
        });
    }
    if let Err(e) = check_derivation(&derivation, flights.len()) {
        anyhow::bail!(beco::pipeline::PipelineError::Record {
            record: display_list(&args.records),
            problem: format!("{} record(s) failed, leaving too few: {e}", failures.len())
        });
    }
    let mut qualification = qualify::derive(chain.records.spectrum(), &flights, &derivation)?;
    qualification.model_update = model_update;
    report_progress(&qualification);
    qualification.model_uncertainty =
        model_uncertainty(&args, &chain, &flights, &derivation, &qualification)?;
    let inputs = RunInputs {
        source_spec: args.spec.clone(),
        target_spec: args.target.clone(),
        options: options_table(&args),
        failures: failures.clone(),
        plots: args.plots.with_dpi(args.resolution.dpi),
    };
    beco::io::create_dir_all(&args.out)?;
    let written = report::write_run(
        &args.out,
        &flights,
        &qualification,
        &inputs,
        chain.carrier.field_joint(),
    )?;
    eprintln!(
        "beco: wrote {} files to {} in {:.1} s; read {}",
        written.len(),
        args.out.display(),
        started.elapsed().as_secs_f64(),
        args.out.join("report.md").display()
    );
    args.transient
        .verdict(&qualification.transient, &qualification.limits)?;
    if !failures.is_empty() {
        return Err(super::PartialFailure(format!(
            "{} of {} records (or folders) could not be used; the specification is from the others",
            failures.len(),
            paths.len() + unreadable_count
        ))
        .into());
    }
    Ok(())
}

/// `--update-model`: the flown vehicle's model updated from the records' modes, written
/// to OUT/updated_spec.toml, and the chain remade with it (read back from that file,
/// so that a Monte Carlo samples the update's posterior).
fn update_model(
    args: &Args,
    chain: FlightChain,
    paths: &[PathBuf],
) -> Result<(FlightChain, ModelAgainstFlight)> {
    let source = chain.records.recoverer().model().clone();
    let updater = Updater::new(&source, &args.vary.vary()?, UpdateOptions::default())?;
    let update = updater
        .update_from_files(paths, chain.records.recoverer().options().clone())
        .with_context(|| format!("{}: --update-model", args.spec.display()))?;
    for why in update.left_out.iter().chain(&update.update.warnings) {
        eprintln!("beco: warning: --update-model: {why}");
    }
    for (path, why) in &update.failed {
        eprintln!(
            "beco: warning: --update-model: {}: left out: {why}",
            path.display()
        );
    }
    let hashes = paths
        .iter()
        .map(|path| {
            let bytes =
                std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
            Ok(beco::model::RecordHash {
                path: path.display().to_string(),
                sha256: beco::io::sha256_hex(&bytes),
            })
        })
        .collect::<Result<_>>()?;
    beco::io::create_dir_all(&args.out)?;
    let out = args.out.join("updated_spec.toml");
    let text = update::write_spec(&source, &args.spec, &update.update, hashes, &out)?;
    let updated =
        beco::model::Model::from_spec_str(&text, &out.display().to_string(), Default::default())?;
    let changes: Vec<String> = update
        .update
        .parameters
        .iter()
        .map(|p| {
            format!(
                "{} {:+.1} ± {:.1} %",
                p.name, p.change_pct, p.posterior_sigma_pct
            )
        })
        .collect();
    eprintln!(
        "beco: --update-model: {} flight(s) identified; {}; wrote {}",
        update.flights.len(),
        changes.join(", "),
        out.display()
    );
    Ok((
        chain.with_source(&updated)?,
        ModelAgainstFlight {
            spec: args.spec.display().to_string(),
            updated_spec: out.display().to_string(),
            update,
        },
    ))
}

/// The derivation options checked for `flights` flights, with the way around too few.
fn check_derivation(derivation: &DerivationOptions, flights: usize) -> Result<()> {
    match derivation.check(flights) {
        Err(beco::shock::ShockError::TooFewFlights { count, needed }) => Err(UsageError(format!(
            "{count} record(s): the {} envelope needs at least {needed}; give more records, \
             or --envelope max to envelope fewer",
            derivation.spec.envelope.name()
        ))
        .into()),
        other => Ok(other?),
    }
}

/// The Monte Carlo of `--monte-carlo`: the flown vehicle's model uncertainty, and the
/// target's where its spec states one.
fn model_uncertainty(
    args: &Args,
    chain: &FlightChain,
    flights: &[qualify::FlightAnalysis],
    derivation: &DerivationOptions,
    qualification: &qualify::Qualification,
) -> Result<Option<ChainSpread>> {
    let Some((source, options)) = args.monte_carlo.plan(chain.records.recoverer().model())? else {
        return Ok(None);
    };
    let target = match args.monte_carlo.plan(chain.carrier.model()) {
        Ok(plan) => plan.map(|(d, _)| d),
        Err(_) => None,
    };
    let started = Instant::now();
    let spread = monte_carlo::chain_spread(
        chain,
        flights,
        &derivation.spec,
        ChainDistributions {
            source: &source,
            target: target.as_ref(),
        },
        &qualification.specification.level,
        options,
        &super::monte_carlo_progress("qualify"),
    )?;
    eprintln!(
        "beco: Monte Carlo: {} samples in {:.1} s{}; specification level 1σ: model up to {:.2} dB, noise up to {:.2} dB",
        options.samples,
        started.elapsed().as_secs_f64(),
        if target.is_some() { " (flown vehicle and target)" } else { " (flown vehicle; the target's spec states no uncertainty)" },
        spread.model.worst_std_db(),
        spread.noise.worst_std_db()
    );
    if spread.model.failed + spread.noise.failed > 0 {
        eprintln!(
            "beco: warning: {} model and {} noise samples failed and are left out; the first: {}",
            spread.model.failed,
            spread.noise.failed,
            spread
                .model
                .first_failure
                .as_deref()
                .or(spread.noise.first_failure.as_deref())
                .unwrap_or("")
        );
    }
    Ok(Some(spread))
}

fn report_progress(q: &qualify::Qualification) {
    let spec = &q.specification;
    eprintln!(
        "beco: specification: {} envelope {:+.1} dB, {} breakpoints",
        spec.kind.name(),
        spec.margin_db,
        spec.line.breakpoints.len()
    );
    let (low, high) = q.transient.error_range_db();
    eprintln!(
        "beco: test transient: {} wavelets, SRS {low:+.2}..{high:+.2} dB of the spec ({})",
        q.transient.wavelets.len(),
        if q.transient.within_band {
            "within tolerance"
        } else {
            "NOT within tolerance"
        }
    );
    if let Some(truth) = &q.truth {
        eprintln!(
            "beco: spec from recovered torques vs true torques: worst {:.2} dB",
            truth.worst_db()
        );
    }
}

/// The chain and derivation options from the flags.
fn plan(args: &Args) -> Result<(FlightChain, DerivationOptions)> {
    let source = super::load_model(&args.spec, false)?;
    let target = super::load_model(&args.target, false)?;
    let recovery = args.deconvolution.options(&args.output)?;
    let spectrum = args.srs.settings(SrsOptions::DEFAULT)?;
    let mut chain = FlightChain::new(
        &source,
        &target,
        recovery,
        &args.target_input,
        &args.field_joint,
        spectrum,
    )?;
    if args.deconvolution.no_model_check {
        chain = chain.without_model_check();
    }
    let mut spec = SpecOptions {
        envelope: args.envelope.kind()?,
        margin_db: args.envelope.margin_db,
        ..SpecOptions::default()
    };
    spec.smoothing.max_segments = args.segments;
    Ok((
        chain,
        DerivationOptions {
            spec,
            synthesis: args.transient.synthesis(args.srs.q)?,
            shaker: args.transient.shaker()?,
            transient_octave: args.srs.octave,
        },
    ))
}

fn options_table(args: &Args) -> Vec<(String, String)> {
    let mut rows: Vec<(String, String)> = [
        ("records", display_list(&args.records)),
        ("spec", args.spec.display().to_string()),
        ("target", args.target.display().to_string()),
        ("input", args.deconvolution.input.clone()),
        ("output", args.output.clone()),
        ("target_input", args.target_input.clone()),
        ("field_joint", args.field_joint.clone()),
        ("lambda", args.deconvolution.lambda.clone()),
        ("band_hz", args.deconvolution.band.clone()),
        ("q", args.srs.q.to_string()),
        ("octave", format!("1/{}", args.srs.octave)),
        ("fmin_hz", args.srs.fmin.to_string()),
        ("fmax_hz", args.srs.fmax.to_string()),
        ("envelope", args.envelope.method.clone()),
        ("margin_db", args.envelope.margin_db.to_string()),
        ("segments", args.segments.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    if args.update_model {
        rows.push(("update_model".into(), "yes".into()));
    }
    if args.monte_carlo.monte_carlo > 0 {
        rows.push((
            "monte_carlo".into(),
            args.monte_carlo.monte_carlo.to_string(),
        ));
        rows.push(("mc_seed".into(), args.monte_carlo.mc_seed.to_string()));
    }
    rows.extend(
        args.transient
            .options_table(&beco::pipeline::stages::LevelUnit::rad_s2()),
    );
    rows
}

fn display_list(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
