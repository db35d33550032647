//! `beco batch INPUTS... --spec SPEC [--target SPEC] [--out DIR] [--jobs N] [--shard K/N|all]`
//! and `beco batch --merge DIRS... --out DIR` (see `beco::pipeline::batch`).
//!
//! Inside a Slurm job-array task the shard is the task's place in the array
//! ([`super::slurm`]); an explicit `--shard K/N` that disagrees with it is a usage error
//! (every task would run the same shard), and `--shard all` runs every record there.
//!
//! Exit codes ([`beco::error::ErrorKind`]): 0 every record recovered; 4 the batch ran
//! but some records failed (the summary lists them with their reasons); 2 usage (the
//! output folder an input, or in use by another run); 3 a spec or a summary that cannot
//! be used; 5 an output folder that cannot be written (a file, read-only).

use super::{load_model, slurm, UsageError};
use anyhow::{Context, Result};
use beco::pipeline::batch::{
    self, collect_inputs, merge, parse_map, parse_shard, Batch, BatchOptions, Event, RecordOptions,
    Status, Summary,
};
use beco::shock::SrsOptions;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Records (.mcap, .wav, .csv), folders (searched recursively) or manifests (CSV
    /// with a `path` column and optional `map`, `channels`, `full_scale_g`,
    /// `start_time_s`); with --merge, the shards' output folders.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Model spec with the records' sensors.
    #[arg(long, required_unless_present = "merge")]
    spec: Option<PathBuf>,
    /// Target spec: each recovered torque is applied at its gimbal block and the
    /// field-joint response (and its SRS) is written.
    #[arg(long)]
    target: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "batch_out")]
    out: PathBuf,
    /// Records processed at once (worker threads); 0: one per core.
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Process only shard K of N (deterministic, by a hash of each record's key). In a
    /// Slurm array task the default is the task's place in the array (from
    /// SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT); `all`: every record even there.
    #[arg(long, value_name = "K/N|all")]
    shard: Option<String>,
    /// Combine the summaries (and record folders) of the output folders INPUTS into --out.
    #[arg(long, conflicts_with_all = ["spec", "target", "shard"])]
    merge: bool,
    /// Redo every record, even those whose outputs are complete and up to date.
    #[arg(long)]
    force: bool,
    /// Recover from the readable part of a truncated record (status `partial`)
    /// instead of failing it.
    #[arg(long)]
    allow_partial: bool,
    /// Channel map for every record: SENSOR=CHANNEL,... (a manifest's `map` adds to it).
    #[arg(long, value_name = "SENSOR=CHANNEL,...")]
    map: Option<String>,
    /// WAV channel names in file order (default: the spec's sensor names).
    #[arg(long, value_delimiter = ',')]
    channels: Option<Vec<String>>,
    /// Full scale in g (WAV integer PCM; saturation).
    #[arg(long, value_name = "G")]
    full_scale: Option<f64>,
    #[command(flatten)]
    deconvolution: super::DeconvolutionArgs,
    /// What the records give, comma-separated (as `deconvolve --output`): joints
    /// (their accelerometers), springs `A-B` (their strain gauges), sensor names, `all`.
    #[arg(long, default_value = "adapter_accelerometers")]
    output: String,
    #[command(flatten)]
    srs: super::SrsArgs,
    /// Where the torque is applied on the target.
    #[arg(long, default_value = "gimbal_block")]
    target_input: String,
    /// The target's joint where the shaker drives the test article.
    #[arg(long = "field-joint", default_value = "field_joint")]
    target_field: String,
    /// Seconds a record may run (plus 1 s per MB of its file) before it fails as timed
    /// out and the batch goes on without it; 0: no limit.
    #[arg(long, value_name = "SECONDS", default_value_t = batch::DEFAULT_RECORD_TIMEOUT.as_secs_f64())]
    record_timeout: f64,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.record_timeout.is_finite() && args.record_timeout >= 0.0) {
        return Err(UsageError(format!(
            "--record-timeout {}: give seconds ≥ 0 (0: no limit)",
            args.record_timeout
        ))
        .into());
    }
    if args.merge {
        let summary = merge(&args.inputs, &args.out)?;
        eprintln!(
            "beco: merged {} folder(s): {} record(s) into {}",
            args.inputs.len(),
            summary.counts.records,
            args.out.display()
        );
        return finish(&args, &summary);
    }
    let spec = args
        .spec
        .as_ref()
        .expect("clap requires --spec without --merge");
    let model = load_model(spec, false)?;
    let target = args
        .target
        .as_ref()
        .map(|p| load_model(p, false))
        .transpose()?;
    let options = BatchOptions {
        recovery: args.deconvolution.options(&args.output)?,
        srs: args.srs.settings(SrsOptions::DEFAULT)?,
        target_input: args.target_input.clone(),
        target_field: args.target_field.clone(),
        allow_partial: args.allow_partial,
        jobs: args.jobs,
        force: args.force,
        record_timeout: (args.record_timeout > 0.0)
            .then(|| std::time::Duration::from_secs_f64(args.record_timeout)),
        model_check: !args.deconvolution.no_model_check,
    };
    if let Some(fs) = args.full_scale.filter(|fs| !(fs.is_finite() && *fs > 0.0)) {
        return Err(
            UsageError(format!("--full-scale {fs}: must be a positive number of g")).into(),
        );
    }
    let defaults = RecordOptions {
        map: match &args.map {
            Some(text) => parse_map(text)
                .map_err(|m| UsageError(format!("--map: {m}")))?
                .into_iter()
                .collect(),
            None => Default::default(),
        },
        channels: args.channels.clone().unwrap_or_default(),
        full_scale_g: args.full_scale,
        start_time_ns: 0,
    };
    let shard = choose_shard(args.shard.as_deref(), |name| std::env::var(name).ok())?;
    beco::io::check_output_folder(&args.out, &args.inputs)?;
    let collected = collect_inputs(&args.inputs, &defaults, Some(&args.out))?;
    if let Some(note) = batch::links_not_followed_note(&collected.links_not_followed) {
        eprintln!("beco: {note}");
    }
    let inputs = collected.inputs;
    let batch = std::sync::Arc::new(Batch::new(&model, target.as_ref(), options)?);
    let selected = match shard {
        Some((k, n)) => batch::select_shard(&inputs, k, n).len(),
        None => inputs.len(),
    };
    let reporter = Reporter::new(selected);
    let ran = batch
        .run(&inputs, &args.out, shard, &|event: &Event<'_>| {
            reporter.report(event)
        })
        .with_context(|| format!("{}: cannot write the batch", args.out.display()))?;
    reporter.finish();
    for key in &ran.removed {
        eprintln!(
            "beco: removed {}: the folder an earlier run wrote for {key}, which is no longer \
             among the inputs",
            batch::record_dir(&args.out, key).display()
        );
    }
    let summary = ran.summary;
    let skipped = reporter.skipped.lock().map(|s| *s).unwrap_or(0);
    eprintln!(
        "beco: {} record(s){}: {} ok, {} partial, {} failed ({} up to date, skipped); wrote {}",
        summary.counts.records,
        shard.map_or_else(String::new, |(k, n)| format!(
            " (shard {k}/{n} of {})",
            inputs.len()
        )),
        summary.counts.ok,
        summary.counts.partial,
        summary.counts.failed,
        skipped,
        args.out.join(batch::SUMMARY_CSV).display()
    );
    finish(&args, &summary)
}

/// The shard to run: `--shard` when given (`all`: none), else the Slurm array task's,
/// else none. A `--shard K/N` that disagrees with the array task's is a usage error.
fn choose_shard(
    flag: Option<&str>,
    var: impl Fn(&str) -> Option<String>,
) -> Result<Option<(usize, usize)>> {
    if flag == Some("all") {
        return Ok(None);
    }
    let task = slurm::array_task(var);
    let Some(text) = flag else {
        let task = task.map_err(|m| UsageError(format!("{m} (or --shard all)")))?;
        if let Some(task) = &task {
            eprintln!("beco: shard {}/{} from the {task}", task.index, task.count);
        }
        return Ok(task.map(|t| (t.index, t.count)));
    };
    let (k, n) = parse_shard(text)?;
    match task {
        Ok(Some(task)) if (task.index, task.count) != (k, n) => Err(UsageError(format!(
            "--shard {k}/{n} disagrees with the {task}, whose shard is {}/{}: \
             drop --shard to take the array's, or give --shard all",
            task.index, task.count
        ))
        .into()),
        // --shard wins over an environment that names no usable shard.
        _ => Ok(Some((k, n))),
    }
}

/// Lists the failures and turns them into the exit code.
fn finish(args: &Args, summary: &Summary) -> Result<()> {
    for row in summary.failed() {
        // The reason names the record.
        eprintln!(
            "beco: failed: {}",
            row.error.as_deref().unwrap_or(&row.record)
        );
    }
    if summary.counts.failed > 0 {
        return Err(super::PartialFailure(format!(
            "{} of {} record(s) failed; see {}",
            summary.counts.failed,
            summary.counts.records,
            args.out.join(batch::SUMMARY_CSV).display()
        ))
        .into());
    }
    Ok(())
}

/// A progress bar with ETA on a terminal, else one log line per record.
struct Reporter {
    bar: Option<indicatif::ProgressBar>,
    skipped: Mutex<usize>,
}

impl Reporter {
    fn new(total: usize) -> Reporter {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} records, {per_sec}, ETA {eta} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar
        });
        Reporter {
            bar,
            skipped: Mutex::new(0),
        }
    }

    fn report(&self, event: &Event<'_>) {
        if event.skipped {
            if let Ok(mut s) = self.skipped.lock() {
                *s += 1;
            }
        }
        let row = event.row;
        let what = match (row.status, event.skipped) {
            (_, true) => format!("up to date ({})", row.status.name()),
            (Status::Failed, _) => {
                format!("FAILED: {}", row.error.as_deref().unwrap_or(&row.record))
            }
            (status, _) => format!(
                "{}: torque peak {:.1} {}, λ {:.2e} ({})",
                status.name(),
                row.torque.peak.unwrap_or(f64::NAN),
                row.torque.units.torque_display(),
                row.lambda_relative.unwrap_or(f64::NAN),
                row.criterion.as_deref().unwrap_or("")
            ),
        };
        match &self.bar {
            Some(bar) => {
                if row.status == Status::Failed && !event.skipped {
                    bar.println(format!("beco: {what}"));
                }
                bar.set_position(event.done as u64);
                bar.set_message(row.record.clone());
            }
            None if row.status == Status::Failed && !event.skipped => {
                eprintln!("beco: [{}/{}] {what}", event.done, event.total)
            }
            None => eprintln!(
                "beco: [{}/{}] {}: {what}",
                event.done, event.total, row.record
            ),
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
